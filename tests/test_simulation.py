"""Tests of :mod:`fem_lb.simulation` (a scene, simulated) and ``fem-lb run`` / ``fem-lb demo``.

Scenes are TOML text parsed with :func:`fem_lb.scene.parse_scene` (small coarse bars, a few
seconds each). The file runs serially and under ``mpiexec -n 2``: every simulation on
``COMM_WORLD`` is collective; temporary files are per rank, except output directories (the
VTX writer is collective and needs one path on every rank: rank 0's, broadcast).
"""

from __future__ import annotations

import csv
import json
import tomllib
from pathlib import Path

import numpy as np
import pytest
from mpi4py import MPI
from petsc4py import PETSc

from fem_lb.body import StepError
from fem_lb.cli import main
from fem_lb.control import ExampleControl
from fem_lb.scene import parse_scene
from fem_lb.simulation import CSV_COLUMNS, Simulation, twist_angle

from _mpi_helpers import rank_dir, shared_dir

COMM = MPI.COMM_WORLD
CLAMP = "[[dirichlet]]\nregion = { box = [[-0.01, -1.0, -1.0], [0.01, 1.0, 1.0]] }\n"


def scene_from(text: str, name: str = "test_scene"):
    return parse_scene(tomllib.loads(text), Path(f"{name}.toml"))


def bar(h: float = 0.35) -> str:
    return (
        '[object]\ngenerator = "cuboid_bar"\n'
        f"params = {{ length = 4.0, width = 1.0, height = 1.0, h = {h} }}\n"
    )


def twisted_example(h: float = 0.3, angle: float = 90.0, set_name: str = "default") -> str:
    return (
        '[[examples]]\ngenerator = "cuboid_bar"\n'
        f"params = {{ length = 4.0, width = 1.0, height = 1.0, h = {h} }}\n"
        f'deform = {{ type = "twist", angle = {angle} }}\nset = "{set_name}"\n'
    )


def vtx_frames(path: Path) -> int:
    """Steps in a BP4 directory (``md.idx``: a 64-byte header and 64 bytes per step)."""
    return (path.joinpath("md.idx").stat().st_size - 64) // 64


# ---------------------------------------------------------------------------------------
# terms
# ---------------------------------------------------------------------------------------
def test_only_listed_terms_are_assembled(tmp_path):
    plain = Simulation(scene_from(bar(0.5) + '[material]\nmodel = "linear"\n'), COMM)
    assert plain.body_terms() == ("elasticity", "inertia")
    assert plain.terms == []
    assert plain.interpolator is None and plain.basis is None
    assert plain.body.u_target is None  # no control term
    rec = plain.step()  # at rest, nothing moves
    assert rec.t_interp_ms == 0.0 and rec.example_set == ""
    assert np.abs(plain.displacement()).max() == 0.0

    full = scene_from(
        bar(0.5)
        + "[shape_space]\nm = 6\n"
        + twisted_example(0.45)
        + "[gravity]\n[ground]\nheight = -2.0\n"
        + "[[walls]]\nnormal = [-1.0, 0.0, 0.0]\noffset = -6.0\n"
        + '[[spheres]]\nradius = 0.2\npath = { type = "linear", start = [2.0, 0.0, 2.0] }\n'
        + "[[forces]]\nregion = { box = [[3.9, -1.0, -1.0], [4.1, 1.0, 1.0]] }\n"
        + "force = [0.0, 100.0, 0.0]\n"
        + CLAMP
    )
    sim = Simulation(full, COMM, cache_dir=rank_dir(tmp_path))
    assert (
        sim.body_terms()
        == sim.body.terms
        == (
            "elasticity",
            "inertia",
            "gravity",
            "ground",
            "walls",
            "spheres",
            "forces",
            "dirichlet",
            "control",
        )
    )
    assert sim.terms == ["gravity", "ground", "walls", "spheres", "forces", "dirichlet", "control"]
    assert len(sim.body.potential.planes) == 2  # ground + one wall
    rec = sim.step()
    assert rec.t_interp_ms > 0.0 and rec.example_set == "default"
    assert sim.body.damping is None  # no [material] damping: no damping term


def test_damping_friction_moving_clamp_and_refresh_ratio_reach_the_body():
    text = (
        bar(0.5)
        + '[material]\nmodel = "linear"\nE = 1e6\nmass_damping = 0.5\nstiffness_damping = 1e-3\n'
        + "[gravity]\n[ground]\nheight = -0.5\nfriction = 0.4\nslip_velocity = 0.01\n"
        + "[[dirichlet]]\nregion = { box = [[3.99, -1.0, -1.0], [4.01, 1.0, 1.0]] }\n"
        + "value = [0.0, 0.0, 0.05]\nvelocity = [0.2, 0.0, 0.0]\n"
        + "[solver]\nrefresh_ratio = 0.3\nvelocity_tol = 1e-4\ntime_error_ratio = 0.05\n"
        + "snes_max_it = 20\n"
        + "[time]\nh = 0.01\nsteps = 5\n"
    )
    sim = Simulation(scene_from(text), COMM)
    body = sim.body
    assert body.terms == (
        "elasticity", "inertia", "damping", "gravity", "ground", "friction", "dirichlet"
    )  # fmt: skip
    assert sim.terms == ["damping", "gravity", "ground", "friction", "dirichlet"]
    assert body.damping == (0.5, 1e-3) and body.refresh_ratio == 0.3
    assert body.velocity_tol == 1e-4 and body.time_error_ratio == 0.05
    (ground,) = body.potential.planes
    assert (ground.friction, ground.slip_velocity) == (0.4, 0.01)
    assert body.snes.getTolerances()[3] == 20
    end = sim.points[:, 0] > 4.0 - 1e-9
    assert np.all(sim.displacement()[end] == [0.0, 0.0, 0.05])  # at t = 0
    for _ in range(5):
        sim.step()
    expected = np.array([0.2 * body.t, 0.0, 0.05])
    assert np.abs(sim.displacement()[end] - expected).max() < 1e-15
    full = scene_from(bar(0.5) + "[solver]\nrefresh_ratio = 'none'\n")
    assert Simulation(full, COMM).body.refresh_ratio is None


# ---------------------------------------------------------------------------------------
# example control
# ---------------------------------------------------------------------------------------
def twist_scene(alpha: float) -> str:
    return (
        bar(0.35)
        + '[material]\nmodel = "stable_neo_hookean"\nE = 1.0e6\n'
        + f"[shape_space]\nm = 14\nalpha = {alpha}\n"
        + twisted_example(0.3, 90.0)
        + "[time]\nh = 0.01\nsteps = 200\n"
        + CLAMP
    )


@pytest.fixture(scope="module")
def twist_angles(tmp_path_factory):
    """Free-end twist (degrees) after 200 steps of 0.01 s, for alpha = 0.1, 1, 10."""
    cache = rank_dir(tmp_path_factory.mktemp("twist_cache"))
    out = {}
    for alpha in (0.1, 1.0, 10.0):
        sim = Simulation(scene_from(twist_scene(alpha)), COMM, cache_dir=cache)
        end = np.flatnonzero(sim.points[:, 0] > 4.0 - 1e-9)
        history = []
        for _ in range(sim.scene.time.n_steps):
            sim.step()
            history.append(twist_angle(sim.points, sim.positions(), end))
        out[alpha] = (history[-1], max(abs(a - history[-1]) for a in history[-50:]))
    if COMM.rank == 0:
        print("free-end twist angle (deg) vs alpha:", out)
    return out


def test_bar_twists_in_the_example_direction(twist_angles):
    for alpha, (angle, _) in twist_angles.items():
        assert 0.0 < angle < 95.0, (alpha, angle)


def test_twist_approaches_the_example_as_alpha_grows(twist_angles):
    gaps = [abs(90.0 - twist_angles[a][0]) for a in (0.1, 1.0, 10.0)]
    assert gaps[0] > gaps[1] > gaps[2], twist_angles
    assert gaps[2] < 10.0, twist_angles
    for alpha, (_, spread) in twist_angles.items():  # settled over the last 50 steps
        assert spread < 1.0, (alpha, twist_angles)


def test_example_control_is_the_step_pipeline(tmp_path):
    """:meth:`ExampleControl.update` is what :meth:`Simulation.step` hands the body: the
    interpolation of the sampled surface, spread into the volume, added to ``u`` (kernel
    transfer), or the volume displacement at every vertex (volumetric)."""
    cache = rank_dir(tmp_path)
    for text in (twist_scene(1.0), volumetric_scene(2)):
        sim = Simulation(scene_from(text), COMM, cache_dir=cache)
        control = sim.control
        assert isinstance(control, ExampleControl) and control.result is None
        assert control.interpolator is sim.interpolator and control.coupling is sim.coupling
        assert control.volumetric == sim.volumetric
        rec = sim.step()
        assert rec.weights == tuple(float(w) for w in control.result.weights)
        assert rec.t_interp_ms == 1e3 * control.seconds > 0.0
        u = sim.displacement()
        sim.interpolator.warm_start = False
        target = control.update(u)
        res = control.result
        if sim.volumetric:
            direct = sim.interpolator.step(sim.points + u)
            expected = u + direct.displacement
        else:
            direct = sim.interpolator.step(sim.coupling.sample(u))
            expected = u + sim.coupling.spread(direct.displacement)
        np.testing.assert_array_equal(res.displacement, direct.displacement)
        np.testing.assert_array_equal(target, expected)
        assert target.shape == sim.points.shape
    assert Simulation(scene_from(bar(0.5)), COMM).control is None  # no examples


def test_example_kinds_scale_relative_identity(tmp_path):
    """A scaled example is the unscaled one (Sec. 5.2); a relative example without
    deformation is the object's rest; the object's own mesh needs no registration."""
    cache = rank_dir(tmp_path)

    def example(extra: str, h: float = 0.45) -> str:
        return (
            '[[examples]]\ngenerator = "cuboid_bar"\n'
            f"params = {{ length = 4.0, width = 1.0, height = 1.0, h = {h} }}\n" + extra
        )

    rest = 'rest = { generator = "cuboid_bar", params = { h = 0.45 } }\nmode = "relative"\n'
    text = (
        bar(0.5)
        + "[shape_space]\nm = 6\n"
        + example("")
        + example('deform = { type = "scale", factor = 2.0 }\n')
        + example('deform = { type = "scale", factor = [1.5, 0.5, 0.5] }\n')
        + example(rest.replace("h = 0.45", "length = 4.0, width = 1.0, height = 1.0, h = 0.45"))
        + example('deform = { type = "twist", angle = 45.0 }\n', h=0.5)
    )
    sim = Simulation(scene_from(text), COMM, cache_dir=cache)
    ex = sim.interpolator.examples
    c_rest = sim.basis.rest_coefficients
    scale = float(np.abs(c_rest).max())
    # uniform scale: removed exactly, to the eigensolver's and registration's reproducibility
    # (2.5e-10 of the scale on 2 ranks with the bar weights)
    assert np.abs(ex[1] - ex[0]).max() <= 1e-8 * scale
    assert np.abs(ex[2] - ex[0]).max() > 1e-2 * scale  # a stretch is a shape change
    assert np.abs(ex[3] - c_rest).max() <= 1e-12 * scale  # relative, no deformation
    assert sim.registrations[4] is None  # the object's own mesh: its own basis
    assert sim.examples[4].basis is sim.basis
    assert all(r is not None and r.method == "coupled" for r in sim.registrations[:4])


# ---------------------------------------------------------------------------------------
# MPI
# ---------------------------------------------------------------------------------------
def demo_like(h_obj: float = 0.35) -> str:
    return (
        bar(h_obj)
        + "[material]\nE = 1.0e7\n"
        + "[shape_space]\nm = 10\nalpha = 0.5\n"
        + twisted_example(0.3)
        + "[time]\nh = 0.005\nsteps = 20\n[gravity]\n"
        + CLAMP
    )


def test_parallel_trajectory_matches_serial(tmp_path):
    scene = scene_from(demo_like())
    cache = rank_dir(tmp_path)
    par = Simulation(scene, COMM, cache_dir=cache)
    ser = Simulation(scene, MPI.COMM_SELF, cache_dir=cache)
    for _ in range(scene.time.n_steps):
        par.step()
        ser.step()
    diff = float(np.abs(par.positions() - ser.positions()).max())
    moved = float(np.abs(ser.displacement()).max())
    size = par.size
    if COMM.rank == 0:
        print(
            f"{COMM.size} ranks vs 1: max vertex difference {diff:.3e} "
            f"(size {size}, moved {moved:.3g})"
        )
    assert moved > 1e-3  # the bar really moved
    assert diff <= 1e-6 * size
    # every rank holds the same trajectory
    assert (
        COMM.allreduce(float(np.abs(par.positions() - COMM.bcast(par.positions())).max()), MPI.MAX)
        == 0.0
    )


# ---------------------------------------------------------------------------------------
# run: output files, failure
# ---------------------------------------------------------------------------------------
def test_run_writes_csv_vtx_png_and_no_frame_of_a_failed_step(tmp_path, monkeypatch):
    out = shared_dir(tmp_path, "run")
    text = demo_like(0.5).replace("m = 10", "m = 6").replace("h = 0.3 }", "h = 0.45 }")
    text += "[output]\nevery = 2\n"
    sim = Simulation(scene_from(text), COMM, cache_dir=rank_dir(tmp_path), progress=False)
    summary = sim.run(steps=5, out_dir=out)
    assert summary.steps == 5 and summary.error is None
    COMM.barrier()
    with open(out / "steps.csv") as f:
        rows = list(csv.DictReader(f))
    assert tuple(rows[0]) == CSV_COLUMNS
    for key in ("t", "t_interp_ms", "t_tot_ms", "newton_its"):
        assert key in rows[0]
    assert [int(r["step"]) for r in rows] == [1, 2, 3, 4, 5]
    assert float(rows[-1]["t"]) == pytest.approx(0.025)
    assert all(float(r["t_tot_ms"]) >= float(r["t_interp_ms"]) > 0 for r in rows)
    assert vtx_frames(out / "displacement.bp") == 1 + 5 // 2
    assert (out / "frames.png").stat().st_size > 1000
    assert json.loads((out / "summary.json").read_text())["steps"] == 5

    # a run that fails at its 4th step: files hold steps 1-3 only, the error is raised
    real_step, calls = sim.body.step, []

    def failing_step(h):
        calls.append(h)
        if len(calls) == 4:
            raise StepError("injected failure")
        return real_step(h)

    monkeypatch.setattr(sim.body, "step", failing_step)
    out2 = shared_dir(tmp_path, "failed")
    t_before = sim.t
    with pytest.raises(StepError, match="injected"):
        sim.run(steps=6, out_dir=out2)
    COMM.barrier()
    with open(out2 / "steps.csv") as f:
        rows = list(csv.DictReader(f))
    assert [int(r["step"]) for r in rows] == [6, 7, 8]
    assert vtx_frames(out2 / "displacement.bp") == 1 + 3 // 2  # t0, after steps 2
    assert sim.t == pytest.approx(t_before + 3 * 0.005)
    summary = json.loads((out2 / "summary.json").read_text())
    assert summary["steps"] == 3 and "injected" in summary["error"]


def test_trigger_switches_the_example_set(tmp_path):
    # a free bar falls: when its centroid passes z = -0.004 the twist set gives way to the bend
    text = (
        bar(0.5)
        + '[shape_space]\nm = 6\ninitial_set = "twist"\n'
        + twisted_example(0.45, 90.0, "twist")
        + '[[examples]]\ngenerator = "cuboid_bar"\n'
        + "params = { length = 4.0, width = 1.0, height = 1.0, h = 0.45 }\n"
        + 'deform = { type = "bend", angle = 40.0, axis = "y" }\nset = "bend"\n'
        + "[time]\nh = 0.01\nsteps = 6\n[gravity]\n"
        + '[[triggers]]\nwhen = { centroid_axis = "z", crosses = -0.004, direction = "down" }\n'
        + 'then = { example_set = "bend" }\n'
    )
    sim = Simulation(scene_from(text), COMM, cache_dir=rank_dir(tmp_path))
    assert sim.interpolator.current_set == "twist"
    recs = [sim.step() for _ in range(6)]
    # backward-Euler free fall of the centroid (the control force has no resultant):
    # z_n = -g h^2 n (n + 1) / 2 = -0.00098, -0.00294, -0.00589, ... : crosses at step 3
    z = [-9.81 * 0.01**2 * n * (n + 1) / 2 for n in range(1, 7)]
    np.testing.assert_allclose(sim.centroid()[2], z[-1], rtol=1e-6)
    assert [r.switched_to for r in recs] == [None, None, "bend", None, None, None]
    assert recs[2].example_set == "twist" and recs[3].example_set == "bend"
    assert sim.switches == [(3, "bend")]


def test_separate_eigen_surface_is_exact_at_rest(tmp_path):
    text = (
        bar(0.5).replace("[object]\n", "[object]\nsurface_h = 0.3\n")
        + "[shape_space]\nm = 6\n"
        + twisted_example(0.45)
    )
    sim = Simulation(scene_from(text), COMM, cache_dir=rank_dir(tmp_path))
    c = sim.coupling
    assert not c.identity and sim.surface.n_vertices != sim.body.surface.n_vertices
    zero = np.zeros_like(sim.points)
    assert np.array_equal(c.sample(zero), sim.surface.vertices)
    shift = np.array([0.1, -0.2, 0.3])
    np.testing.assert_allclose(c.sample(zero + shift), sim.surface.vertices + shift, atol=1e-12)
    spread = c.spread(np.tile(shift, (sim.surface.n_vertices, 1)))
    np.testing.assert_allclose(spread, np.tile(shift, (len(sim.points), 1)), atol=1e-12)
    # a rigid translation of the body gives the same control displacement
    sim.interpolator.warm_start = False
    res = sim.interpolator.step(c.sample(zero + shift))
    res0 = sim.interpolator.step(c.sample(zero))
    np.testing.assert_allclose(res.displacement, res0.displacement, atol=1e-9)


# ---------------------------------------------------------------------------------------
# command line
# ---------------------------------------------------------------------------------------
def test_cli_run_scene_file(tmp_path):
    base = shared_dir(tmp_path, "cli")
    scene = base / "s.toml"
    if COMM.rank == 0:
        scene.write_text(bar(0.5) + "[material]\nE = 1.0e6\n[gravity]\n" + CLAMP)
    COMM.barrier()
    out = base / "out"
    argv = ["run", str(scene), "--out", str(out), "--steps", "3"]
    try:
        rc = main([*argv, "-fem_lb_snes_snes_max_it", "40"])
    finally:  # the CLI leaves its PETSc options in the database, as a program would
        PETSc.Options().delValue("fem_lb_snes_snes_max_it")
    assert rc == 0
    COMM.barrier()
    with open(out / "steps.csv") as f:
        assert len(list(csv.DictReader(f))) == 3
    assert (out / "displacement.bp").is_dir()


def test_demo_smoke(tmp_path):
    out = shared_dir(tmp_path, "demo")
    assert main(["demo", "--out", str(out), "--steps", "4"]) == 0
    COMM.barrier()
    for name in ("bar_eigenfunctions.png", "frames.png", "steps.csv", "summary.json"):
        assert (out / name).stat().st_size > 0, name
    assert vtx_frames(out / "displacement.bp") >= 1
    with open(out / "steps.csv") as f:
        assert len(list(csv.DictReader(f))) == 4


# ---------------------------------------------------------------------------------------
# transfer = "volumetric" (Sec. 5.3, last paragraph: volume eigenfunctions, no transfer)
# ---------------------------------------------------------------------------------------
def volumetric_scene(steps: int = 60, angle: float = 90.0) -> str:
    return (
        bar(0.5)
        + '[material]\nmodel = "stable_neo_hookean"\nE = 1.0e6\n'
        + '[shape_space]\nm = 10\nalpha = 2.0\ntransfer = "volumetric"\n'
        + twisted_example(0.5, angle)
        + f"[time]\nh = 0.01\nsteps = {steps}\n"
        + CLAMP
    )


def test_volumetric_transfer_twists_the_free_end(tmp_path):
    from fem_lb.geometry import tet_mass
    from fem_lb.shape_space import VolumeBasis

    sim = Simulation(scene_from(volumetric_scene()), COMM, cache_dir=rank_dir(tmp_path))
    assert sim.volumetric and sim.coupling is None
    assert isinstance(sim.basis, VolumeBasis)
    assert sim.basis.eigenvectors.shape == (len(sim.points), 10)
    np.testing.assert_allclose(  # M-orthonormal in the P1 volume mass
        sim.basis.eigenvectors.T @ tet_mass(sim.points, sim.tets) @ sim.basis.eigenvectors,
        np.eye(10), atol=1e-8,
    )  # fmt: skip
    assert sim.registrations == [None] and sim.examples[0].basis is sim.basis
    end = np.flatnonzero(sim.points[:, 0] > 4.0 - 1e-9)
    for _ in range(sim.scene.time.n_steps):
        rec = sim.step()
    angle = twist_angle(sim.points, sim.positions(), end)
    if COMM.rank == 0:
        print(f"volumetric transfer: free-end twist {angle:.2f} deg")
    assert rec.t_interp_ms > 0.0
    assert 5.0 < angle < 95.0, angle
    # the opposite example twists the other way
    neg = Simulation(scene_from(volumetric_scene(20, -90.0)), COMM, cache_dir=rank_dir(tmp_path))
    for _ in range(20):
        neg.step()
    assert twist_angle(neg.points, neg.positions(), end) < -1.0


def test_volumetric_fixed_point_and_rest(tmp_path):
    sim = Simulation(scene_from(volumetric_scene()), COMM, cache_dir=rank_dir(tmp_path))
    interp = sim.interpolator
    interp.warm_start = False
    pose = sim.examples[0].positions
    res = interp.step(pose)  # current = example: the target is the current shape
    assert res.weights[0] == pytest.approx(1.0)
    assert np.abs(res.displacement).max() <= 1e-6 * sim.size
    assert res.displacement.shape == sim.points.shape  # at every volume vertex
    # and the rest state of a scene whose example is the rest shape stays at rest
    rest = Simulation(scene_from(volumetric_scene(3, 0.0)), COMM, cache_dir=rank_dir(tmp_path))
    for _ in range(3):
        rest.step()
    assert np.abs(rest.displacement()).max() <= 1e-8 * rest.size


def test_volumetric_examples_on_another_mesh(tmp_path):
    """Registered (the default) or, with registration = "none", unregistered; the twist
    direction is tested in tests/test_volumetric.py."""
    text = volumetric_scene().replace("h = 0.5 }\ndeform", "h = 0.45 }\ndeform")
    sim = Simulation(scene_from(text), COMM, cache_dir=rank_dir(tmp_path))
    assert sim.examples[0].basis is not sim.basis and sim.registrations[0] is not None
    sim.step()
    text = text.replace('transfer = "volumetric"', 'transfer = "volumetric"\nregistration = "none"')
    sim = Simulation(scene_from(text), COMM, cache_dir=rank_dir(tmp_path))
    assert sim.examples[0].basis is not sim.basis and sim.registrations == [None]
    sim.step()


def test_volumetric_parallel_trajectory_matches_serial(tmp_path):
    scene = scene_from(volumetric_scene(10))
    par = Simulation(scene, COMM, cache_dir=rank_dir(tmp_path))
    ser = Simulation(scene, MPI.COMM_SELF, cache_dir=rank_dir(tmp_path))
    for _ in range(scene.time.n_steps):
        par.step()
        ser.step()
    diff = float(np.abs(par.positions() - ser.positions()).max())
    assert float(np.abs(ser.displacement()).max()) > 1e-3
    assert diff <= 1e-6 * par.size, diff


# ---------------------------------------------------------------------------------------
# local examples: [[regions]] (Sec. 7)
# ---------------------------------------------------------------------------------------
def own_mesh_example(deform: str, h: float = 0.35, relative: bool = False) -> str:
    params = f"params = {{ length = 4.0, width = 1.0, height = 1.0, h = {h} }}"
    out = f'[[examples]]\ngenerator = "cuboid_bar"\n{params}\ndeform = {deform}\n'
    if relative:
        out += f'mode = "relative"\nrest = {{ generator = "cuboid_bar", {params} }}\n'
    return out


def two_regions_scene(
    steps: int = 120, local: bool = True, h: float = 0.35, relative: bool = False
) -> str:
    """The two-half bar (left: twisted example, right: bent one); examples of mesh size
    ``h`` (0.35: the object's own mesh), absolute or relative to their undeformed mesh."""
    flag = "true" if local else "false"
    return (
        bar(0.35)
        + '[material]\nmodel = "stable_neo_hookean"\nE = 1.0e6\n'
        + "[shape_space]\nm = 14\nalpha = 2.0\n"
        + own_mesh_example('{ type = "twist", angle = 90.0 }', h, relative)
        + own_mesh_example('{ type = "bend", angle = 60.0, axis = "y" }', h, relative)
        + '[[regions]]\nname = "left"\nbox = [[-0.01, -1.0, -1.0], [2.01, 1.0, 1.0]]\n'
        + f"examples = [0]\nlocal_eigenfunctions = {flag}\n"
        + '[[regions]]\nname = "right"\nbox = [[1.99, -1.0, -1.0], [4.01, 1.0, 1.0]]\n'
        + f"examples = [1]\nlocal_eigenfunctions = {flag}\n"
        + f"[time]\nh = 0.01\nsteps = {steps}\n"
        + CLAMP
    )


def section_centroid(x0: np.ndarray, p: np.ndarray, a: float) -> np.ndarray:
    xs = np.unique(np.round(x0[:, 0], 9))
    s = xs[np.argmin(np.abs(xs - a))]
    return p[np.abs(x0[:, 0] - s) < 1e-9].mean(axis=0)


def sagitta(x0: np.ndarray, p: np.ndarray, a: float, b: float) -> np.ndarray:
    """Deviation of the centre line's midpoint (between x = a and b) from the chord."""
    ca, cm, cb = (section_centroid(x0, p, s) for s in (a, 0.5 * (a + b), b))
    chord = cb - ca
    sag = cm - 0.5 * (ca + cb)
    return sag - chord * (sag @ chord) / (chord @ chord)


@pytest.mark.parametrize("local", [True, False], ids=["local", "masked"])
def test_two_region_bar_follows_each_halfs_example(tmp_path, local):
    """Left half guided by a twisted example, right half by a bent one (Fig. 9 idea): the
    left half twists with the example's sign and does not bend, the right half bends.
    Local eigenfunctions per half or the halves masked on the global basis; measured after
    120 steps (local / masked): twist at x = 1 19.9 / 19.7 deg, at x = 2 41.3 / 41.5 (the
    example's 22.5, 45); sagitta left 0.015 / 0.034, right 0.099 / 0.100."""
    from fem_lb.shape_space import LocalRegion, MaskedRegion

    sim = Simulation(scene_from(two_regions_scene(local=local)), COMM, cache_dir=False)
    assert set(sim.regions) == {"left", "right"} and sim.basis is not None
    kind = LocalRegion if local else MaskedRegion
    assert all(isinstance(r, kind) for r in sim.regions.values())
    assert sim.region_registrations == []
    x0 = sim.points
    for _ in range(sim.scene.time.n_steps):
        rec = sim.step()
    assert rec.weights == (1.0, 1.0) and rec.example_set == "left:default;right:default"
    p = sim.positions()
    xs = np.unique(np.round(x0[:, 0], 9))
    quarter = np.flatnonzero(np.abs(x0[:, 0] - xs[np.argmin(np.abs(xs - 1.0))]) < 1e-9)
    half = np.flatnonzero(np.abs(x0[:, 0] - xs[np.argmin(np.abs(xs - 2.0))]) < 1e-9)
    tw_quarter, tw_half = twist_angle(x0, p, quarter), twist_angle(x0, p, half)
    sag_left, sag_right = sagitta(x0, p, 0.0, 2.0), sagitta(x0, p, 2.0, 4.0)
    if COMM.rank == 0:
        print(
            f"two regions: twist at x=1 {tw_quarter:.1f}, x=2 {tw_half:.1f} deg; sagitta "
            f"left {np.linalg.norm(sag_left):.3f}, right {np.linalg.norm(sag_right):.3f}"
        )
    assert 5.0 < tw_quarter < tw_half < 60.0  # the example's twist: +22.5 and +45 deg
    assert tw_quarter > 15.0 and tw_half > 35.0  # measured 19.7..19.9, 41.3..41.5
    # the right half bends (60 deg over the whole bar: sagitta ~0.13 over a half), far more
    # than the (twist-only) left half
    assert np.linalg.norm(sag_right) > 0.03
    assert np.linalg.norm(sag_right) > 2.0 * np.linalg.norm(sag_left)
    # towards -z of the bend, carried by the twist (a rotation about x of the half)
    th = np.radians(tw_half)
    convex = np.array([0.0, -np.sin(th), np.cos(th)])  # R_x(th) e_z: away from the centre
    assert sag_right @ convex > 0.8 * np.linalg.norm(sag_right)
    # every rank holds the same trajectory
    assert COMM.allreduce(float(np.abs(p - COMM.bcast(p)).max()), MPI.MAX) == 0.0


@pytest.mark.parametrize("local", [True, False], ids=["local", "masked"])
def test_two_region_bar_with_examples_on_another_mesh(local):
    """The region examples on a bar of another resolution (h = 0.3, relative to their
    undeformed mesh): the counterpart halves are registered (local: the submesh bases,
    correspondences restricted to the halves; masked: the global bases) and the left half
    still twists the example's way. Measured after 120 steps (local / masked), with the
    smooth bar weights as correspondences: twist at x = 1 19.8 / 18.6 deg, at x = 2 43.4 /
    48.8; sagitta right 0.097 / 0.120, left 0.023 / 0.035, close to the examples on the
    object's own mesh (19.9 / 19.7, 41.3 / 41.5; right 0.099 / 0.100). The vertex-set bar
    slabs and sectors gave 21.1 / 14.3, 51.2 / 56.4 and right 0.158 / 0.180: registration
    errors inside the square section's degenerate bending pairs turned and amplified the
    bend."""
    text = two_regions_scene(local=local, h=0.3, relative=True)
    sim = Simulation(scene_from(text), COMM, cache_dir=False)
    regs = sim.region_registrations
    assert [(name, i) for name, i, _ in regs] == [("left", 0), ("right", 1)]
    assert all(reg is not None and reg.converged for _, _, reg in regs)
    assert min(reg.correlation.min() for _, _, reg in regs) > (0.85 if local else 0.6)
    x0 = sim.points
    for _ in range(sim.scene.time.n_steps):
        sim.step()
    p = sim.positions()
    xs = np.unique(np.round(x0[:, 0], 9))

    def sec(a):
        return np.flatnonzero(np.abs(x0[:, 0] - xs[np.argmin(np.abs(xs - a))]) < 1e-9)

    tw1, tw2 = twist_angle(x0, p, sec(1.0)), twist_angle(x0, p, sec(2.0))
    s_left = np.linalg.norm(sagitta(x0, p, 0.0, 2.0))
    s_right = np.linalg.norm(sagitta(x0, p, 2.0, 4.0))
    if COMM.rank == 0:
        print(f"other mesh: twist {tw1:.1f}, {tw2:.1f} deg; sagitta {s_left:.3f}, {s_right:.3f}")
    assert 8.0 < tw1 < tw2 < 75.0
    assert s_right > 0.08 and s_right > 2.0 * s_left  # the own mesh's: 0.099 / 0.100
    assert COMM.allreduce(float(np.abs(p - COMM.bcast(p)).max()), MPI.MAX) == 0.0


def test_regions_refusals(tmp_path):
    text = two_regions_scene(h=0.3).replace(
        "box = [[-0.01, -1.0, -1.0], [2.01, 1.0, 1.0]]", 'vertices = "left.txt"'
    )
    from fem_lb.geometry import boundary_of_tetrahedra
    from fem_lb.simulation import object_mesh

    d = shared_dir(tmp_path)
    if COMM.rank == 0:
        points, tets = object_mesh(scene_from(text.replace('vertices = "left.txt"', "box = "
                                   "[[0, 0, 0], [1, 1, 1]]")).object.source)  # fmt: skip
        rows = boundary_of_tetrahedra(points, tets).volume_vertices  # surface vertices only
        left = np.sort(rows[points[rows, 0] <= 2.01])
        (d / "left.txt").write_text(" ".join(map(str, left)) + "\n")
    COMM.barrier()
    scene = parse_scene(tomllib.loads(text), d / "regions.toml")
    with pytest.raises(ValueError, match="vertex-file region needs 'example_region'"):
        Simulation(scene, COMM, cache_dir=False)
    trig = two_regions_scene() + (
        '[[triggers]]\nwhen = { centroid_axis = "x", crosses = 9.0 }\n'
        'then = { example_set = "default" }\n'
    )
    with pytest.raises(ValueError, match="triggers"):
        Simulation(scene_from(trig), COMM, cache_dir=False)


@pytest.mark.parametrize("name", ["bar_two_regions", "bar_two_regions_masked"])
def test_two_regions_scene_file_runs(name):
    from fem_lb.scene import load_scene

    scene = load_scene(Path(__file__).resolve().parents[1] / "scenes" / f"{name}.toml")
    assert [r.name for r in scene.regions] == ["left", "right"]
    assert all(r.local_eigenfunctions == (name == "bar_two_regions") for r in scene.regions)
    sim = Simulation(scene, COMM, cache_dir=False)
    assert sim.terms == ["dirichlet", "control"]
    for _ in range(3):
        rec = sim.step()
    assert rec.t_interp_ms > 0.0 and len(rec.weights) == 2
    assert np.abs(sim.displacement()).max() > 0.0


def test_indicator_file_correspondences_equal_boxes(tmp_path):
    """Correspondences given as indicator files (.npy: 1 inside a box, 0 outside, one
    value per vertex of the object's tet mesh / of the example mesh) register exactly like
    the same boxes (rotation to 1e-10 serially, 5e-8 in parallel); a file of the wrong
    length is refused by name."""
    from fem_lb.geometry import from_meshio
    from fem_lb.meshes import bars
    from fem_lb.simulation import object_mesh

    edges = np.linspace(-0.01, 4.01, 9)
    boxes = [([a, -1.0, -1.0], [b, 1.0, 1.0]) for a, b in zip(edges[:-1], edges[1:], strict=True)]
    boxes += [
        ([0.0, 0.2, -1.0], [2.0, 1.0, 1.0]),
        ([0.0, -1.0, 0.2], [2.0, 1.0, 1.0]),
        ([2.0, -1.0, -1.0], [4.0, -0.2, 1.0]),
        ([2.0, -1.0, -1.0], [4.0, 1.0, -0.2]),
    ]

    def as_box(lo, hi):
        return f"{{box = [{[float(v) for v in lo]}, {[float(v) for v in hi]}]}}"

    def scene(pairs):
        corr = ", ".join(f"{{object = {a}, example = {b}}}" for a, b in pairs)
        return (
            bar(0.35) + "[shape_space]\nm = 10\n" + twisted_example(0.3)
            + f"correspondences = [{corr}]\n[time]\nh = 0.01\nsteps = 1\n" + CLAMP
        )  # fmt: skip

    d = shared_dir(tmp_path)
    sc_box = scene([(as_box(lo, hi), as_box(lo, hi)) for lo, hi in boxes])
    if COMM.rank == 0:
        points, _ = object_mesh(scene_from(sc_box).object.source)
        ex = from_meshio(bars.cuboid_bar(4.0, 1.0, 1.0, h=0.3)).vertices
        for j, (lo, hi) in enumerate(boxes):
            for name, x in (("obj", points), ("ex", ex)):
                inside = np.all((x >= lo) & (x <= hi), axis=1)
                np.save(d / f"{name}{j}.npy", inside.astype(np.float64))
        np.save(d / "short.npy", np.ones(len(points) - 1))
    COMM.barrier()
    files = [(f'{{indicator = "obj{j}.npy"}}', f'{{indicator = "ex{j}.npy"}}') for j in range(12)]
    a = Simulation(scene_from(sc_box), COMM, cache_dir=False).registrations[0]
    text = scene(files)
    b = Simulation(parse_scene(tomllib.loads(text), d / "ind.toml"), COMM, cache_dir=False)
    b = b.registrations[0]
    # each Simulation solves its own eigenproblems: serially bit-identical, in parallel
    # MUMPS's distributed reductions differ between the two solves at ~1e-10..1e-9, which the
    # registration passes on (measured up to 1.2e-8 on 2 ranks over repeated runs, on the
    # tree before the layout change too)
    assert np.abs(a.rotation - b.rotation).max() <= (1e-10 if COMM.size == 1 else 5e-8)
    assert a.key != b.key  # (the cache tells the two forms apart)
    short = parse_scene(tomllib.loads(text.replace("obj3.npy", "short.npy")), d / "s.toml")
    with pytest.raises(ValueError, match=r"correspondences\[3\]: object indicator short.npy: "
                       r"\d+ values, but the object's tet mesh has \d+ vertices"):  # fmt: skip
        Simulation(short, COMM, cache_dir=False)
