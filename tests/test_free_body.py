"""A free body guided by an example keeps its momenta (issue 10's spinning gorilla).

A coarse bar with no prescribed vertex, no gravity and no contact follows a bent example.
The example control of a free body is the Green-strain form (``strain = "auto"``): an
internal force, so no net force, no net torque about the current positions, a centre of
mass that stays, and a trajectory that turns with its initial placement. Backward Euler
changes the angular momentum :math:`\\mathbf L = \\sum_i\\mathbf x_i\\times(\\mathbf M\\mathbf v)_i`
of torque-free forces by exactly :math:`h\\sum_i\\mathbf v^{n+1}_i\\times(\\mathbf M\\mathbf v^n)_i`
per step (from :math:`\\mathbf M(\\mathbf v^{n+1} - \\mathbf v^n) = h\\mathbf f^{n+1}` and
:math:`\\mathbf x^{n+1} = \\mathbf x^n + h\\mathbf v^{n+1}`); the tests check that identity,
which an external torque breaks, and the rest-frame (paper's) control is shown to break it.
Collective: serially and under ``mpiexec -n 2``.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest
from mpi4py import MPI

from fem_lb.body import SoftBody
from fem_lb.geometry import tet_mass
from fem_lb.meshes.bars import cuboid_bar
from fem_lb.scene import parse_scene
from fem_lb.simulation import Simulation

COMM = MPI.COMM_WORLD
RHO = 1000.0
STEPS = 25
H = 0.01


def bar_scene(initial: str = "", steps: int = STEPS) -> str:
    """A free 4 x 1 x 1 bar following a bar bent by 90 degrees (no gravity, no contact)."""
    size = "length = 4.0, width = 1.0, height = 1.0"
    return (
        f'[object]\ngenerator = "cuboid_bar"\nparams = {{ {size}, h = 0.6 }}\n'
        f'[material]\nmodel = "stable_neo_hookean"\nE = 1.0e5\nrho = {RHO}\n'
        "[shape_space]\nm = 8\nalpha = 1.0\n"
        f'[[examples]]\ngenerator = "cuboid_bar"\nparams = {{ {size}, h = 0.55 }}\n'
        'deform = { type = "bend", angle = 90.0 }\n'
        f"[time]\nh = {H}\nsteps = {steps}\n"
        '[solver]\nvelocity_tol = "none"\n' + initial
    )


def simulate(initial: str = "", strain: str | None = None, steps: int = STEPS):
    """Run the bar; per step the positions, velocities and control force."""
    text = bar_scene(initial, steps)
    sim = Simulation(parse_scene(tomllib.loads(text), Path("free.toml")), COMM, cache_dir=False,
                     progress=False)  # fmt: skip
    assert "dirichlet" not in sim.body_terms() and "gravity" not in sim.body_terms()
    if strain is not None:
        sim.body.add_control(sim.scene.shape_space.alpha, strain=strain)
    mass = RHO * tet_mass(sim.points, sim.tets)
    xs, vs, fs = [sim.positions().copy()], [sim.body.velocity().copy()], []
    for _ in range(steps):
        sim.step()
        xs.append(sim.positions().copy())
        vs.append(sim.body.velocity().copy())
        fs.append(sim.body.control_force())
    return sim, mass, np.array(xs), np.array(vs), np.array(fs)


def momenta(mass, x: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Linear and angular momentum (about the origin) and the latter's scale."""
    mv = mass @ v
    c = np.asarray(mass.sum(axis=1)).ravel() @ x / mass.sum()
    scale = float(np.sum(np.linalg.norm(x - c, axis=1) * np.linalg.norm(mv, axis=1)))
    return mv.sum(axis=0), np.cross(x, mv).sum(axis=0), scale


def euler_identity_gap(mass, xs, vs) -> float:
    """Largest :math:`|\\Delta\\mathbf L - h\\sum\\mathbf v^{n+1}\\times\\mathbf M\\mathbf v^n|`
    over the steps, relative to the largest angular-momentum scale."""
    gaps, scales = [], []
    for n in range(len(xs) - 1):
        _, l0, _ = momenta(mass, xs[n], vs[n])
        _, l1, s1 = momenta(mass, xs[n + 1], vs[n + 1])
        drift = H * np.cross(vs[n + 1], mass @ vs[n]).sum(axis=0)
        gaps.append(np.linalg.norm(l1 - l0 - drift))
        scales.append(s1)
    return max(gaps) / max(scales)


@pytest.fixture(scope="module")
def at_rest():
    return simulate()


def test_free_body_uses_the_green_control(at_rest):
    sim = at_rest[0]
    assert sim.body.potential.green_control


def test_control_force_has_no_net_force_or_torque(at_rest):
    _, mass, xs, _, fs = at_rest
    m = np.asarray(mass.sum(axis=1)).ravel()
    for x, f in zip(xs[1:], fs, strict=True):
        scale = np.abs(f).sum()
        assert scale > 1.0  # the example pulls (N)
        c = m @ x / m.sum()
        assert np.linalg.norm(f.sum(axis=0)) < 1e-10 * scale
        r = np.linalg.norm(x - c, axis=1)
        torque = np.cross(x - c, f).sum(axis=0)
        assert np.linalg.norm(torque) < 1e-10 * np.sum(r * np.linalg.norm(f, axis=1))


def test_momenta_and_centre_of_mass_stay(at_rest):
    _, mass, xs, vs, _ = at_rest
    m = np.asarray(mass.sum(axis=1)).ravel()
    c0 = m @ xs[0] / m.sum()
    moved = np.abs(xs[-1] - xs[0]).max()
    assert moved > 0.02  # it bends towards the example
    for x, v in zip(xs, vs, strict=True):
        p, _, _ = momenta(mass, x, v)
        assert np.linalg.norm(p) < 1e-9 * RHO * np.abs(v).max() * m.sum() + 1e-12
        assert np.linalg.norm(m @ x / m.sum() - c0) < 1e-10
    assert euler_identity_gap(mass, xs, vs) < 1e-7


def test_rest_frame_control_would_spin_it():
    """The paper's linear control on the same free body: a torque of a few per cent and an
    angular momentum that Backward Euler alone does not explain."""
    _, mass, xs, vs, fs = simulate(strain="linear", steps=12)
    x, f = xs[-1], fs[-1]
    m = np.asarray(mass.sum(axis=1)).ravel()
    c = m @ x / m.sum()
    torque = np.linalg.norm(np.cross(x - c, f).sum(axis=0))
    assert torque > 1e-4 * np.sum(np.linalg.norm(x - c, axis=1) * np.linalg.norm(f, axis=1))
    assert euler_identity_gap(mass, xs, vs) > 1e-5


def test_spinning_body_keeps_its_angular_momentum():
    _, mass, xs, vs, _ = simulate("[initial]\nangular_velocity = [0.3, 0.0, 1.5]\n")
    _, l0, _ = momenta(mass, xs[0], vs[0])
    _, l1, _ = momenta(mass, xs[-1], vs[-1])
    assert np.linalg.norm(l0) > 1e3
    assert euler_identity_gap(mass, xs, vs) < 1e-7
    # Backward Euler's own drift over 0.25 s, the direction kept
    assert np.linalg.norm(l1 - l0) < 0.03 * np.linalg.norm(l0)
    assert np.dot(l1, l0) / (np.linalg.norm(l1) * np.linalg.norm(l0)) > 1.0 - 1e-4


def test_rotated_start_gives_the_rotated_trajectory(at_rest):
    _, mass, xs, _, _ = at_rest
    axis, deg = np.array([1.0, 2.0, 2.0]) / 3.0, 70.0
    turned = simulate(
        f"[initial]\nrotate = {{ axis = {axis.tolist()}, degrees = {deg} }}\n"
        "translate = [0.5, -1.0, 2.0]\n"
    )[2]
    m = np.asarray(mass.sum(axis=1)).ravel()
    c, c_t = m @ xs[0] / m.sum(), m @ turned[0] / m.sum()
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    t = np.radians(deg)
    q = np.eye(3) + np.sin(t) * k + (1 - np.cos(t)) * (k @ k)
    np.testing.assert_allclose(turned[0], (xs[0] - c) @ q.T + c_t, atol=1e-12)
    moved = np.abs(xs[-1] - xs[0]).max()
    for a, b in zip(xs, turned, strict=True):
        assert np.abs(b - ((a - c) @ q.T + c_t)).max() < 1e-5 * moved


# ---------------------------------------------------------------------------------------
# the Green-strain form on a small free bar (SoftBody directly)
# ---------------------------------------------------------------------------------------
def small_free_bar(**kwargs) -> SoftBody:
    mesh = cuboid_bar(1.0, 0.3, 0.3, h=0.15, volume=True)
    args = {"material": "stable_neo_hookean", "E": 1e5, "nu": 0.3, "rho": RHO} | kwargs
    return SoftBody(COMM, mesh.points, mesh.cells[0].data, **args)


def smooth_target(x: np.ndarray) -> np.ndarray:
    return np.column_stack([x[:, 0] ** 2, x[:, 0] * x[:, 1], np.sin(2.0 * x[:, 0])])


def test_green_control_is_the_paper_s_to_first_order_at_rest():
    """At u = 0 the Green-strain force of a target eps * t differs from the linear one by
    O(eps^2): the relative difference halves with eps."""
    forces = {}
    for strain in ("green", "linear"):
        body = small_free_bar().add_control(3.0, strain=strain)
        assert body.potential.green_control == (strain == "green")
        for eps in (1e-2, 5e-3):
            body.set_target_displacement(eps * smooth_target(body.points))
            forces[strain, eps] = body.control_force()
    rel = {
        eps: np.abs(forces["green", eps] - forces["linear", eps]).max()
        / np.abs(forces["linear", eps]).max()
        for eps in (1e-2, 5e-3)
    }
    assert rel[1e-2] < 0.05
    assert rel[1e-2] / rel[5e-3] == pytest.approx(2.0, rel=0.1)


def test_green_control_fast_assembly_matches_ufl_reference():
    results = {}
    for assembly in ("fast", "ufl"):
        body = small_free_bar(assembly=assembly, velocity_tol=None, options={"snes_rtol": 1e-11})
        x = body.points
        body.add_control(2.0).add_gravity((0.0, 0.0, -9.81))
        assert body.potential.green_control
        body.set_target_displacement(0.2 * smooth_target(x))
        body.set_state(velocity=np.cross([0.0, 0.0, 2.0], x - x.mean(axis=0)))
        for _ in range(6):
            body.step(0.005)
        results[assembly] = (body.displacement(), body.energies())
    (u_fast, e_fast), (u_ufl, e_ufl) = results["fast"], results["ufl"]
    assert np.abs(u_fast - u_ufl).max() < 1e-9 * np.abs(u_ufl).max()
    assert e_fast.control > 0
    assert e_fast.control == pytest.approx(e_ufl.control, rel=1e-8)
