"""Pre-run checks of registered examples (issue 9 item 3): an example of the object's own
shape, from a mesh file or a generator, must keep the body at rest (its rest shape's
reconstructed displacement within 2 % of the body size, falling as both meshes are refined;
else refused before the run: the coarse volumetric transfer), and a single posed file with
automatic correspondences is refused (its pose would be undone) while the same pose with
its rest file keeps it. Serial and ``mpiexec -n 2`` (simulations on ``COMM_WORLD``; files
written by rank 0 into a shared folder).
"""

from __future__ import annotations

import tomllib

import meshio
import numpy as np
import pytest
from _reg_pairs import rigid
from mpi4py import MPI

from fem_lb.geometry import from_arrays, from_meshio
from fem_lb.meshes import bars
from fem_lb.scene import Deform, parse_scene
from fem_lb.simulation import Simulation, twist_angle
from fem_lb.simulation.checks import (
    REST_DRIFT_BOUND,
    check_rest_drift,
    rest_drift,
    shape_gap,
    spectrum_difference,
)
from fem_lb.spectra import eigenpairs

from _mpi_helpers import shared_dir

COMM = MPI.COMM_WORLD
CLAMP = "[[dirichlet]]\nregion = { box = [[-0.01, -1.0, -1.0], [0.01, 1.0, 1.0]] }\n"


def _bar_text(example: str, h_obj: float, extra: str = "", steps: int = 20) -> str:
    return (
        '[object]\ngenerator = "cuboid_bar"\n'
        f"params = {{ length = 4.0, width = 1.0, height = 1.0, h = {h_obj} }}\n"
        f"[material]\nE = 1.0e7\n[shape_space]\nm = 10\nalpha = 0.5\n{extra}"
        f"[[examples]]\n{example}\n[time]\nh = 0.005\nsteps = {steps}\n" + CLAMP
    )


def _write(path, points, cells) -> None:
    if COMM.rank == 0:
        meshio.write_points_cells(str(path), points, cells)
    COMM.barrier()


def test_gap_and_spectrum_are_similarity_invariant():
    """A bar and its copy rotated by 70 degrees, x1.7 and moved: no gap (< 1e-6 of the size)
    and the same normalised spectrum (< 1e-6); a cylinder is another shape (gap and
    spectrum above the thresholds of :func:`check_rest_drift` and the posed-file check)."""
    bar = from_meshio(bars.cuboid_bar(4.0, 1.0, 1.0, h=0.4))
    moved = from_arrays(rigid(bar.vertices), bar.triangles)
    assert shape_gap(bar, moved) < 1e-6
    s1, s2 = (eigenpairs(s, 10, comm=COMM) for s in (bar, moved))
    l1, l2 = s1.eigenvalues * bar.area(), s2.eigenvalues * moved.area()
    assert spectrum_difference(l1, l2) < 1e-6
    cyl = from_meshio(bars.cylinder_bar(4.0, 0.5, h=0.3))
    s3 = eigenpairs(cyl, 10, comm=COMM)
    assert shape_gap(bar, cyl) > 0.03
    assert spectrum_difference(l1, s3.eigenvalues * cyl.area()) > 0.05


def _volumetric_rest(d, h_obj: float, h_ex: float) -> str:
    """The clamped bar with its rest shape as a tet mesh file of another mesh, at half size,
    ``transfer = "volumetric"``."""
    name = f"rest_{h_ex}.vtu"
    m = bars.cuboid_bar(4.0, 1.0, 1.0, h=h_ex, volume=True)
    tets = np.concatenate([c.data for c in m.cells if c.type == "tetra"])
    _write(d / name, 0.5 * np.asarray(m.points)[:, :3] + 1.0, [("tetra", tets)])
    return _bar_text(f'mesh = "{name}"', h_obj, 'transfer = "volumetric"\n')


def test_rest_shape_example_volumetric_refused_where_the_bound_cannot_hold(tmp_path):
    """``transfer = "volumetric"``: at h 0.5 / 0.4 the rest-shape example's reconstructed
    displacement is 2.6 % of the body size (the run moved the body 2.8 %): refused before
    the run in one line; at 0.35 / 0.25 it is 1.3 % and the body moves at most 2 % (1.6 %);
    the surface transfer at 0.5 / 0.4: 1.0 %, passes (the two meshes differ by 0.3 % after
    alignment, so the example is the object's shape)."""
    d = shared_dir(tmp_path)
    with pytest.raises(
        ValueError,
        match=r"^\S+rest\.toml: \[examples\[0\]\]: the example has the object's shape \(they "
        r"differ by 0\.\d+ % of the size after alignment\), but its rest shape would move the "
        r"body 2\.\d % \(bound 2 %\): .*refine both tet meshes",
    ):
        Simulation(parse_scene(tomllib.loads(_volumetric_rest(d, 0.5, 0.4)), d / "rest.toml"),
                   COMM, cache_dir=False)  # fmt: skip
    sim = Simulation(parse_scene(tomllib.loads(_volumetric_rest(d, 0.35, 0.25)), d / "rest.toml"),
                     COMM, cache_dir=False, progress=False)  # fmt: skip
    basis, example = sim.space.basis, sim.space.examples[0].basis
    drift, gap = check_rest_drift(basis, example, "x")
    assert drift == rest_drift(basis, example) and 0.005 < drift <= REST_DRIFT_BOUND
    assert gap < 0.01
    worst = 0.0
    for _ in range(sim.scene.time.n_steps):
        sim.step()
        worst = max(worst, float(np.abs(sim.displacement()).max()) / 4.0)
    if COMM.rank == 0:
        print(f"\nvolumetric rest-shape example h 0.35/0.25: drift {drift:.4f}, moves {worst:.4f}")
    assert worst <= REST_DRIFT_BOUND
    s = from_meshio(bars.cuboid_bar(4.0, 1.0, 1.0, h=0.4))
    _write(d / "rest.obj", 0.5 * s.vertices + 1.0, [("triangle", s.corner_triangles)])
    text = _bar_text('mesh = "rest.obj"', 0.5)
    sim = Simulation(parse_scene(tomllib.loads(text), d / "rest.toml"), COMM, cache_dir=False)
    drift, gap = check_rest_drift(sim.space.basis, sim.space.examples[0].basis, "x")
    assert 0.005 < drift < REST_DRIFT_BOUND and gap < 0.01


def test_a_single_posed_file_is_refused_and_its_rest_file_keeps_the_pose(tmp_path):
    """A bar twisted by 120 degrees given as one OBJ (half size, another mesh), automatic
    correspondences: refused in one line asking for the rest shape (its spectrum is the
    object's within 1 %, its shape 5.4 % off); the same OBJ as the ``pose`` of its rest
    file twists the clamped bar's free end the same way, to 80..125 degrees in 40 steps
    (measured 100)."""
    d = shared_dir(tmp_path)
    s = from_meshio(bars.cuboid_bar(4.0, 1.0, 1.0, h=0.3))
    twisted = Deform("twist", angle=120.0, axis="x").apply(s.vertices, 4.0)
    _write(d / "rest.obj", 0.5 * s.vertices + 1.0, [("triangle", s.corner_triangles)])
    _write(d / "twisted.obj", 0.5 * twisted + 1.0, [("triangle", s.corner_triangles)])

    def text(example: str) -> str:
        t = _bar_text(example, 0.35, steps=40).replace("alpha = 0.5", "alpha = 10.0")
        t = t.replace("m = 10", "m = 14")
        return t.replace("E = 1.0e7", 'model = "stable_neo_hookean"\nE = 1.0e6').replace(
            "h = 0.005", "h = 0.01"
        )

    with pytest.raises(
        ValueError,
        match=r"^\S+s\.toml: \[examples\[0\]\]: \S+twisted\.obj looks like the object posed "
        r"\(its spectrum is the object's within [\d.]+ %, its shape differs by 5\.\d % of the "
        r"size after alignment\): .*give its rest shape \(mesh = the rest file, pose = this "
        r"file\) or correspondences$",
    ):
        Simulation(parse_scene(tomllib.loads(text('mesh = "twisted.obj"')), d / "s.toml"), COMM,
                   cache_dir=False)  # fmt: skip
    scene = parse_scene(
        tomllib.loads(text('mesh = "rest.obj"\npose = "twisted.obj"')), d / "s.toml"
    )
    sim = Simulation(scene, COMM, cache_dir=False, progress=False)
    end = np.flatnonzero(sim.points[:, 0] > 4.0 - 1e-9)
    for _ in range(sim.scene.time.n_steps):
        sim.step()
    angle = twist_angle(sim.points, sim.positions(), end)
    if COMM.rank == 0:
        print(f"\nrest + pose file, 120 deg: the free end turns {angle:.1f} deg in 40 steps")
    assert 80.0 < angle < 125.0, angle


def _generator_rest(h_obj: float, h_ex: float) -> str:
    """The clamped bar with its rest shape as a generator example of another resolution
    (no ``correspondences``: the smooth bar weights)."""
    example = (
        'generator = "cuboid_bar"\n'
        f"params = {{ length = 4.0, width = 1.0, height = 1.0, h = {h_ex} }}"
    )
    return _bar_text(example, h_obj)


def test_rest_shape_generator_example_keeps_the_body_at_rest_and_converges(tmp_path):
    """The rest-shape bar as a generator example of another resolution (the bar weights):
    at h 0.5 / 0.4 its predicted drift and the body's motion in 20 steps are within 2 % of
    the size (measured 0.54 % and 0.29 %; the former vertex-set slabs and sectors: 2.5 %);
    both meshes halved (0.25 / 0.2), both fall by more than half (0.10 % and 0.075 %)."""
    d = shared_dir(tmp_path)
    out = {}
    for h_obj, h_ex in ((0.5, 0.4), (0.25, 0.2)):
        scene = parse_scene(tomllib.loads(_generator_rest(h_obj, h_ex)), d / "gen.toml")
        sim = Simulation(scene, COMM, cache_dir=False, progress=False)
        assert sim.registrations[0] is not None
        drift, gap = check_rest_drift(sim.space.basis, sim.space.examples[0].basis, "x")
        assert gap < 0.01
        worst = 0.0
        for _ in range(sim.scene.time.n_steps):
            sim.step()
            worst = max(worst, float(np.abs(sim.displacement()).max()) / 4.0)
        out[h_obj] = drift, worst
    if COMM.rank == 0:
        print("\ngenerator rest-shape example (drift, moves): " + ", ".join(
            f"h {h}: {a:.4f}, {b:.4f}" for h, (a, b) in out.items()))  # fmt: skip
    (d0, w0), (d1, w1) = out[0.5], out[0.25]
    assert max(d0, w0) <= REST_DRIFT_BOUND, out
    assert d1 <= 0.5 * d0 and w1 <= 0.5 * w0, out


def _bear_rest(h_obj: float, h_ex: float) -> str:
    return (
        f'[object]\ngenerator = "gummy_bear"\nparams = {{ h = {h_obj} }}\n'
        "[shape_space]\nm = 14\n"
        f'[[examples]]\ngenerator = "gummy_bear"\nparams = {{ h = {h_ex} }}\n'
        "[time]\nh = 0.005\nsteps = 2\n"
    )


def test_rest_shape_generator_example_refused_where_the_bound_cannot_hold(tmp_path):
    """The gummy bear's rest shape as a generator example on another mesh, automatic
    regions, m = 14: at h 0.16 / 0.12 it would move the body 2.4 % of its size: refused
    before the run in one line. The two coarse meshes differ by 3.5 % after alignment, more
    than the 1 % under which two meshes are taken for one shape, but one generator with the
    same parameters is that shape by construction. Both refined (0.12 / 0.1): 1.5 %,
    accepted."""
    d = shared_dir(tmp_path)
    with pytest.raises(
        ValueError,
        match=r"^\S+bear\.toml: \[examples\[0\]\]: the example has the object's shape \(the "
        r"object's generator on another mesh; they differ by 3\.\d % of the size after "
        r"alignment\), but its rest shape would move the body 2\.\d % \(bound 2 %\): .*refine "
        r"both meshes or give correspondences$",
    ):
        Simulation(parse_scene(tomllib.loads(_bear_rest(0.16, 0.12)), d / "bear.toml"), COMM,
                   cache_dir=False)  # fmt: skip
    sim = Simulation(parse_scene(tomllib.loads(_bear_rest(0.12, 0.1)), d / "bear.toml"), COMM,
                     cache_dir=False, progress=False)  # fmt: skip
    basis, example = sim.space.basis, sim.space.examples[0].basis
    assert check_rest_drift(basis, example, "x") is None  # by the gap alone: another shape
    drift, _ = check_rest_drift(basis, example, "x", known=True)
    assert 0.005 < drift <= REST_DRIFT_BOUND, drift
