"""Soft body and backward-Euler stepping (fem_lb.body).

Every test runs serially and under ``mpiexec -n 2`` with the same assertions: meshes are
generated identically on every rank, results are gathered in input order on all ranks.
"""

import functools

import numpy as np
import pytest
import ufl
from mpi4py import MPI

import fem_lb  # noqa: F401  (imports dolfinx_solver before dolfinx)

# isort: split
from petsc4py import PETSc

from fem_lb.body import MATERIALS, SNES_PREFIX, SoftBody, StepError
from fem_lb.forms import elasticity
from fem_lb.meshes.bars import cuboid_bar

COMM = MPI.COMM_WORLD
G = 9.81
RHO = 1000.0


@functools.cache
def bar(length: float, width: float, height: float, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Tet mesh of ``[0, L] x [-W/2, W/2] x [-H/2, H/2]`` (points, tets)."""
    mesh = cuboid_bar(length, width, height, h=h, volume=True)
    return mesh.points, mesh.cells[0].data


def small_bar(**kwargs) -> SoftBody:
    points, tets = bar(1.0, 0.3, 0.3, 0.15)
    args = {"material": "linear", "E": 1e5, "nu": 0.3, "rho": RHO} | kwargs
    return SoftBody(COMM, points, tets, **args)


def no_fem_lb_options_left() -> bool:
    return not any(k.startswith(SNES_PREFIX) for k in PETSc.Options().getAll())


# ---------------------------------------------------------------------------------------
# 1. free fall
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("material", ["linear", "stable_neo_hookean"])
def test_free_fall_matches_discrete_and_continuous_solution(material):
    body = small_bar(material=material).add_gravity((0.0, 0.0, -G))
    points = body.points
    assert np.array_equal(body.positions(), points)  # input order on every rank
    z0 = points[:, 2].mean()
    h = 0.005
    for n in range(1, 41):
        body.step(h)
        x = body.positions()
        t = n * h
        # backward Euler: v_n = -g h n, z_n = z0 - g h^2 n (n + 1) / 2 (exact discrete)
        z_discrete = z0 - G * h**2 * n * (n + 1) / 2
        assert abs(x[:, 2].mean() - z_discrete) < 1e-10
        assert np.abs(x - points - (x - points).mean(axis=0)).max() < 1e-10  # rigid
        assert np.abs(body.velocity()[:, 2] + G * h * n).max() < 1e-10
        z_exact = z0 - G * t**2 / 2
        assert abs(x[:, 2].mean() - z_exact) <= G * h * t / 2 * (1 + 1e-9)
    assert body.t == pytest.approx(40 * h, rel=1e-14)
    assert no_fem_lb_options_left()


# ---------------------------------------------------------------------------------------
# 2. cantilever vs Euler-Bernoulli
# ---------------------------------------------------------------------------------------
def test_cantilever_tip_deflection_matches_euler_bernoulli():
    length, a, E = 4.0, 0.4, 1e7
    points, tets = bar(length, a, a, 0.045)
    body = SoftBody(COMM, points, tets, material="linear", E=E, nu=0.0, rho=RHO)
    body.add_gravity((0.0, 0.0, -G)).add_dirichlet(lambda x: x[:, 0] < 1e-9)
    stats = body.solve_static()
    assert stats.newton_iterations == 1  # linear: one factorised solve
    u = body.displacement()
    tip = np.isclose(points[:, 0], length)
    q = RHO * G * a * a
    w_eb = q * length**4 / (8 * E * a**4 / 12)
    # P1 tetrahedra are slightly stiff in bending (about 3 % at this mesh size)
    assert -u[tip, 2].mean() == pytest.approx(w_eb, rel=0.05)
    assert np.all(u[points[:, 0] < 1e-9] == 0.0)


# ---------------------------------------------------------------------------------------
# 3. example control
# ---------------------------------------------------------------------------------------
def test_control_force_vanishes_at_target_and_ignores_translations():
    body = small_bar(material="stable_neo_hookean").add_control(10.0)
    x = body.points
    rng = np.random.default_rng(3)
    u = 0.01 * rng.standard_normal(x.shape)
    body.set_state(displacement=u)
    body.set_target_displacement(u)
    scale = 10.0 * body.E * 0.01 * 1.0  # alpha E |grad u| * area: force scale
    assert np.abs(body.control_force()).max() < 1e-12 * scale
    shift = np.array([0.3, -0.2, 0.7])
    body.set_state(displacement=u + shift)
    body.set_target_displacement(u + shift)
    assert np.abs(body.control_force()).max() < 1e-12 * scale
    # u != u_target: a translation of u, of u_target, or of both changes nothing
    target = 0.02 * np.column_stack([x[:, 0] ** 2, x[:, 0] * x[:, 1], np.sin(x[:, 0])])
    body.set_state(displacement=u)
    body.set_target_displacement(target)
    f0 = body.control_force()
    assert np.abs(f0).max() > 1e-3 * scale
    for du, dt in [(shift, 0.0), (0.0, shift), (shift, shift)]:
        body.set_state(displacement=u + du)
        body.set_target_displacement(target + dt)
        assert np.abs(body.control_force() - f0).max() < 1e-10 * np.abs(f0).max()
    # the nodal forces of W_p sum to zero (no net force)
    assert np.abs(f0.sum(axis=0)).max() < 1e-10 * np.abs(f0).max()


def without_rigid_motion(x: np.ndarray, d: np.ndarray) -> np.ndarray:
    """``d`` minus its least-squares infinitesimal rigid motion ``a + w x (x - x_c)``."""
    r = x - x.mean(axis=0)
    basis = [np.tile(e, (len(x), 1)) for e in np.eye(3)] + [np.cross(e, r) for e in np.eye(3)]
    A = np.column_stack([b.ravel() for b in basis])
    coef, *_ = np.linalg.lstsq(A, d.ravel(), rcond=None)
    return (d.ravel() - A @ coef).reshape(d.shape)


def test_large_alpha_pulls_the_body_to_the_target_shape():
    x = bar(1.0, 0.3, 0.3, 0.15)[0]
    # a bend of 5 cm; W_p does not see (infinitesimal) rigid motions, which momentum
    # conservation keeps small but not zero, so compare up to one
    target = np.zeros_like(x)
    target[:, 2] = 0.2 * (x[:, 0] - 0.5) ** 2
    errors = []
    for alpha in (1e2, 1e3, 1e4):
        body = small_bar(material="stable_neo_hookean", E=1e5).add_control(alpha)
        body.set_target_displacement(target)
        for _ in range(30):
            body.step(0.005)
        diff = without_rigid_motion(x, body.displacement() - target)
        errors.append(np.linalg.norm(diff) / np.linalg.norm(target))
    assert errors[0] > 5 * errors[1] > 25 * errors[2]  # error ~ 1 / alpha
    assert errors[2] < 2e-4
    e = body.energies()
    assert e.control < 1e-3 * e.elastic


# ---------------------------------------------------------------------------------------
# 4. ground contact
# ---------------------------------------------------------------------------------------
def test_ground_penetration_stays_within_penalty_tolerance():
    height, kappa = 0.3, 1e6
    body = small_bar(material="stable_neo_hookean", E=1e6)
    ground = -height / 2 - 0.02  # the bar starts 2 cm above the ground
    body.add_gravity((0.0, 0.0, -G)).add_ground(ground, kappa)
    delta = RHO * G * height / kappa  # static penetration of a column of height H
    worst = 0.0
    for n in range(300):
        body.step(0.005)
        if n >= 200:  # settled
            worst = max(worst, ground - body.positions()[:, 2].min())
    assert 0.5 * delta < worst < 1.1 * delta
    e = body.energies()
    assert e.contact > 0 and e.kinetic < 1e-6 * abs(e.gravity)


# ---------------------------------------------------------------------------------------
# 5. energy of 1000 undamped steps
# ---------------------------------------------------------------------------------------
def test_backward_euler_energy_never_grows_over_1000_steps():
    # linear material (convex energy: backward Euler dissipates), dropped 5 cm, bouncing
    body = small_bar(material="linear", E=1e5)
    ground = -0.2
    body.add_gravity((0.0, 0.0, -G)).add_ground(ground, 1e6)
    scale = RHO * 0.09 * G * (0.0 - ground)  # m g (z_c - ground): the energy available
    prev = e0 = body.energies().total
    growth, contact = -np.inf, 0.0
    for _ in range(1000):
        body.step(0.005)
        e = body.energies()
        growth = max(growth, (e.total - prev) / scale)
        contact = max(contact, e.contact)
        prev = e.total
    assert growth <= 1e-8
    assert contact > 0.05 * scale  # it did bounce
    assert prev < e0 - 0.05 * scale  # and lost energy doing so


# ---------------------------------------------------------------------------------------
# 6. step halving
# ---------------------------------------------------------------------------------------
def stretched_snh_bar(**kwargs) -> SoftBody:
    body = small_bar(material="stable_neo_hookean", E=1e6, **kwargs)
    x = body.points
    body.set_state(displacement=np.column_stack([x[:, 0], 0 * x[:, 1], 0 * x[:, 2]]))  # 2 x L
    return body


def test_failed_step_is_retried_with_halves():
    # released from twice its length, one 0.02 s step needs about 10 Newton iterations
    body = stretched_snh_bar(options={"snes_max_it": 6})
    stats = body.step(0.02)
    assert stats.halvings >= 1 and stats.failed_solves >= 1
    assert stats.substeps >= 2
    assert stats.reasons[0].startswith("DIVERGED") and stats.reasons[-1].startswith("CONVERGED")
    assert body.t == pytest.approx(0.02, rel=1e-14)
    assert np.isfinite(body.positions()).all()
    assert no_fem_lb_options_left()


def test_step_that_never_converges_raises_and_restores_state():
    body = stretched_snh_bar(options={"snes_max_it": 1})
    u0, v0 = body.displacement(), body.velocity()
    with pytest.raises(StepError, match="halvings"):
        body.step(0.02)
    assert np.array_equal(body.displacement(), u0)
    assert np.array_equal(body.u.x.array, body.u_n.x.array)
    assert np.array_equal(body.velocity(), v0)
    assert body.t == 0.0
    assert no_fem_lb_options_left()
    body.set_options(None)  # with the default options the same step goes through
    body.step(0.02)
    assert body.t == pytest.approx(0.02)


# ---------------------------------------------------------------------------------------
# 7. Dirichlet
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("material", ["linear", "stable_neo_hookean"])
def test_clamped_vertices_do_not_move(material):
    points, tets = bar(2.0, 0.3, 0.3, 0.15)
    body = SoftBody(COMM, points, tets, material=material, E=1e5, nu=0.3, rho=RHO)
    clamped = points[:, 0] < 1e-9
    body.add_gravity((0.0, 0.0, -G)).add_dirichlet(clamped)
    for _ in range(20):
        body.step(0.005)
    x = body.positions()
    assert np.array_equal(x[clamped], points[clamped])
    assert np.all(body.velocity()[clamped] == 0.0)
    assert (x[~clamped, 2] - points[~clamped, 2]).min() < -1e-3  # the rest swings down


def test_prescribed_end_displacement_stretches_a_bar_uniaxially():
    length, a, E, stretch = 1.0, 0.3, 1e5, 0.02
    points, tets = bar(length, a, a, 0.15)
    body = SoftBody(COMM, points, tets, material="linear", E=E, nu=0.0, rho=RHO)
    left, right = points[:, 0] < 1e-9, points[:, 0] > length - 1e-9
    body.add_dirichlet(left).add_dirichlet(right, value=(stretch, 0.0, 0.0))
    body.solve_static()
    # nu = 0: u = (d x / L, 0, 0) is the exact solution, and P1 holds it exactly
    u = body.displacement()
    exact = np.column_stack([stretch * points[:, 0] / length, 0 * points[:, 0], 0 * points[:, 0]])
    assert np.abs(u - exact).max() < 1e-12 * stretch
    assert np.all(u[right] == [stretch, 0.0, 0.0])
    energy = body.energies().elastic  # E A d^2 / (2 L)
    assert energy == pytest.approx(E * a * a * stretch**2 / (2 * length), rel=1e-10)


@pytest.mark.parametrize("material", ["linear", "stable_neo_hookean"])
def test_moving_dirichlet_reaches_its_prescribed_position(material):
    points, tets = bar(1.0, 0.3, 0.3, 0.15)
    body = SoftBody(COMM, points, tets, material=material, E=1e5, nu=0.3, rho=RHO)
    left, right = points[:, 0] < 1e-9, points[:, 0] > 1.0 - 1e-9
    g0, w = np.array([0.01, 0.0, -0.02]), np.array([0.5, 0.0, 0.2])
    body.add_dirichlet(left).add_dirichlet(right, value=g0, velocity=w)
    for _ in range(40):
        body.step(0.005)
    t = body.t
    assert t == pytest.approx(0.2, rel=1e-14)
    u, v = body.displacement(), body.velocity()
    assert np.abs(u[right] - (g0 + w * t)).max() < 1e-15
    assert np.abs(v[right] - w).max() < 1e-12
    assert np.all(u[left] == 0.0) and np.all(v[left] == 0.0)
    assert (u[~left & ~right, 0] > 0).mean() > 0.9  # the bar follows, stretched
    body.solve_static()  # at the current time, the end is still at g(t)
    assert np.abs(body.displacement()[right] - (g0 + w * t)).max() < 1e-15
    body.set_state(displacement=np.zeros_like(u))  # prescribed vertices keep g(t), w
    assert np.abs(body.displacement()[right] - (g0 + w * t)).max() < 1e-15
    assert np.abs(body.velocity()[right] - w).max() < 1e-12


# ---------------------------------------------------------------------------------------
# the fast callbacks agree with DOLFINx's assembly of the full UFL residual
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("material", ["linear", "stvk", "stable_neo_hookean"])
def test_fast_assembly_matches_ufl_reference(material):
    results = {}
    for assembly in ("fast", "ufl"):
        # the same equations, both solved tightly (rtol 1e-11, no increment test)
        body = small_bar(
            material=material, assembly=assembly, velocity_tol=None, options={"snes_rtol": 1e-11}
        )
        x = body.points
        body.add_gravity((0.0, 0.0, -G)).add_ground(-0.16, 1e7, friction=0.3)
        body.add_wall([-1.0, 0.0, 0.0], -1.02, 1e6)
        body.add_damping(mass=0.5, stiffness=2e-3)
        body.add_sphere_obstacle(lambda t: np.array([0.5, 0.0, 0.35 - 2.0 * t]), 0.2, 1e6)
        body.add_drag(lambda p: p[:, 0] > 0.8, [3e4, 0.0, 0.0], 0.0, 0.02)
        body.add_drag(lambda p: p[:, 1] > 0.14, [0.0, 1e3, 0.0], 0.01, 0.03, kind="traction")
        body.add_dirichlet(lambda p: p[:, 0] < 1e-9)
        body.add_control(0.5)
        body.set_target_displacement(0.05 * np.column_stack([x[:, 0] ** 2, 0 * x[:, 0], x[:, 0]]))
        body.set_state(velocity=np.tile([0.3, 0.2, -1.0], (len(x), 1)))
        for _ in range(8):
            body.step(0.005)
        results[assembly] = (body.displacement(), body.energies())
    (u_fast, e_fast), (u_ufl, e_ufl) = results["fast"], results["ufl"]
    assert np.abs(u_fast - u_ufl).max() < 1e-9 * np.abs(u_ufl).max()
    for name in ("kinetic", "elastic", "gravity", "contact", "control"):
        assert getattr(e_fast, name) == pytest.approx(getattr(e_ufl, name), rel=1e-8)
    assert e_fast.contact > 0 and e_fast.control > 0


def test_drag_impulse_gives_exact_momentum():
    body = small_bar(material="stable_neo_hookean")
    force = np.array([2.0e3, 0.0, -1.0e3])  # N/m^3 on the whole body
    body.add_drag(lambda p: np.ones(len(p), dtype=bool), force, 0.0, 0.05)
    for _ in range(20):
        body.step(0.005)
    # 10 active steps: v = f T / rho for a uniform force density
    v = body.velocity()
    assert np.abs(v - force * 0.05 / RHO).max() < 1e-10


def test_options_precedence_defaults_caller_command_line():
    assert small_bar().snes.getLineSearch().getType() == "bt"  # library default
    body = small_bar(options={"snes_linesearch_type": "basic", "snes_max_it": 7})
    assert body.snes.getLineSearch().getType() == "basic"  # caller beats default
    assert body.snes.getTolerances()[3] == 7
    opts = PETSc.Options()
    opts[SNES_PREFIX + "snes_linesearch_type"] = "l2"  # as if on the command line
    try:
        body = small_bar(options={"snes_linesearch_type": "basic"})
        assert body.snes.getLineSearch().getType() == "l2"  # command line beats caller
    finally:
        opts.delValue(SNES_PREFIX + "snes_linesearch_type")
    body.step()
    assert no_fem_lb_options_left()


def test_kinematic_sphere_pushes_the_body():
    body = small_bar(material="stable_neo_hookean", E=1e6)
    radius, kappa, speed = 0.3, 1e8, 1.0
    z0 = -0.15 - radius - 0.05  # 5 cm below the bar's bottom face, moving up at 1 m/s
    body.add_sphere_obstacle(lambda t: np.array([0.5, 0.0, z0 + speed * t]), radius, kappa)
    worst, contact = 0.0, 0.0
    for _ in range(60):
        body.step(0.005)
        centre = np.array([0.5, 0.0, z0 + speed * body.t])
        worst = max(worst, radius - np.linalg.norm(body.positions() - centre, axis=1).min())
        contact = max(contact, body.energies().contact)
    assert body.velocity()[:, 2].mean() > speed  # knocked up (elastic rebound)
    assert 0.0 < worst < 0.01 * radius  # vertices stay (nearly) outside the sphere
    assert contact > 0.0


# ---------------------------------------------------------------------------------------
# 8. Rayleigh damping
# ---------------------------------------------------------------------------------------
def p1_stiffness_and_mass(points, tets, E, nu, rho):
    """Independent numpy assembly of the P1 linear-elastic ``K`` and consistent ``M``.

    Dof ``3 v + i`` is component ``i`` of input vertex ``v`` (as ``displacement().ravel()``).
    """
    import scipy.sparse as sp

    mu, lam = E / (2 * (1 + nu)), E * nu / ((1 + nu) * (1 - 2 * nu))
    x = points[tets]  # (C, 4, 3)
    J = np.transpose(x[:, 1:] - x[:, :1], (0, 2, 1))  # columns x_k - x_0
    vol = np.abs(np.linalg.det(J)) / 6.0
    g = np.linalg.inv(J)  # rows: grad lambda_1..3
    grads = np.concatenate([-g.sum(axis=1, keepdims=True), g], axis=1)  # (C, 4, 3)
    eye = np.eye(3)
    # K[(a,i),(b,j)] = V (mu (d_ij ga.gb + ga_j gb_i) + lam ga_i gb_j)
    gg = np.einsum("cak,cbk->cab", grads, grads)
    Ke = mu * np.einsum("cab,ij->caibj", gg, eye)
    Ke += mu * np.einsum("caj,cbi->caibj", grads, grads)
    Ke += lam * np.einsum("cai,cbj->caibj", grads, grads)
    Ke *= vol[:, None, None, None, None]
    Me = (
        rho
        * vol[:, None, None, None, None]
        / 20.0
        * np.einsum("ab,ij->aibj", np.ones((4, 4)) + np.eye(4), eye)
    )
    dofs = (3 * tets[:, :, None] + np.arange(3)).reshape(len(tets), 12)
    rows = np.repeat(dofs, 12, axis=1).ravel()
    cols = np.tile(dofs, (1, 12)).ravel()
    n = 3 * len(points)
    K = sp.coo_matrix((Ke.reshape(len(tets), -1).ravel(), (rows, cols)), shape=(n, n)).toarray()
    M = sp.coo_matrix((Me.reshape(len(tets), -1).ravel(), (rows, cols)), shape=(n, n)).toarray()
    return K, M


def test_damped_first_bending_mode_decays_by_the_discrete_amplification_factor():
    import scipy.linalg

    points, tets = bar(2.0, 0.3, 0.2, 0.15)  # rectangular: the bending modes are distinct
    E, nu, h = 1e7, 0.3, 0.02
    a_m, a_k = 0.5, 1e-3
    clamped = points[:, 0] < 1e-9
    K, M = p1_stiffness_and_mass(points, tets, E, nu, RHO)
    free = np.flatnonzero(np.repeat(~clamped, 3))
    Kf, Mf = K[np.ix_(free, free)], M[np.ix_(free, free)]
    omega2, modes = scipy.linalg.eigh(Kf, Mf)
    mode = modes[:, 0]
    for _ in range(2):  # inverse iteration: the dense eigh leaves ~1e-9 of other modes
        mode = scipy.linalg.solve(Kf - omega2[0] * (1 - 1e-6) * Mf, Mf @ mode, assume_a="sym")
        mode /= np.sqrt(mode @ Mf @ mode)
    omega2[0] = mode @ Kf @ mode
    phi = np.zeros(3 * len(points))
    phi[free] = mode  # M-normalised
    omega = np.sqrt(omega2[0])
    assert np.abs(phi[2::3]).max() > 5 * np.abs(phi[1::3]).max()  # bending in z (thin)
    # modal backward Euler: q' = A q for q = (amplitude, h * velocity)
    zeta = a_m + a_k * omega**2
    d = 1 + h * zeta + h**2 * omega**2
    A = np.array([[1 + h * zeta, 1.0], [-(h**2) * omega**2, 1.0]]) / d
    lam, W = np.linalg.eig(A)
    k = int(np.argmax(lam.imag))
    assert abs(abs(lam[k]) - 1 / np.sqrt(d)) < 1e-14  # |lambda|^2 = det A = 1/d
    Winv = np.linalg.inv(W)

    def run(damping):
        body = SoftBody(COMM, points, tets, material="linear", E=E, nu=nu, rho=RHO)
        body.add_dirichlet(clamped)
        if damping:
            body.add_damping(mass=a_m, stiffness=a_k)
        body.set_state(displacement=0.01 * phi.reshape(-1, 3) / np.abs(phi).max())
        states, energies = [], [body.energies().total]
        for _ in range(30):
            body.step(h)
            u, v = body.displacement().ravel(), body.velocity().ravel()
            states.append((u, v))
            energies.append(body.energies().total)
        return body, states, np.array(energies)

    body, states, e_damped = run(True)
    assert body.terms == ("elasticity", "inertia", "damping", "dirichlet")
    ratios, residual = [], 0.0
    u0 = 0.01 * phi / np.abs(phi).max()
    z_prev = (Winv @ np.array([phi @ M @ u0, 0.0]))[k]
    for u, v in states:
        q = phi @ M @ u
        residual = max(residual, np.abs(u - q * phi).max() / np.abs(u).max())
        z = (Winv @ np.array([q, h * (phi @ M @ v)]))[k]
        ratios.append(z / z_prev)
        z_prev = z
    ratios = np.array(ratios)
    assert np.abs(ratios / lam[k] - 1).max() < 1e-9  # decay and phase of every step
    assert np.abs(np.abs(ratios) * np.sqrt(d) - 1).max() < 1e-9
    assert residual < 1e-9  # the trajectory stays in the mode
    # discrete energy balance of damped backward Euler (quadratic energy, exact):
    # E_{n+1} - E_n = -|dv|_M^2/2 - |du|_K^2/2 - h v_{n+1}^T D v_{n+1}, D = a_m M + a_k K
    D = a_m * M + a_k * K
    prev = (u0, np.zeros_like(u0))
    balance, dissipated = 0.0, []
    for n, (u, v) in enumerate(states):
        du, dv = u - prev[0], v - prev[1]
        damping_loss = h * v @ D @ v
        dE = -0.5 * dv @ M @ dv - 0.5 * du @ K @ du - damping_loss
        balance = max(balance, abs(e_damped[n + 1] - e_damped[n] - dE) / e_damped[0])
        dissipated.append(damping_loss)
        prev = (u, v)
    assert balance < 1e-9
    assert min(dissipated[1:]) > 0
    # so with damping the energy drops strictly, and faster than backward Euler's own
    _, _, e_plain = run(False)
    assert np.all(np.diff(e_damped) < 0) and np.all(np.diff(e_plain) < 0)
    assert np.all(e_damped[3:] < e_plain[3:])
    assert e_damped[-1] < 0.8 * e_plain[-1]


# ---------------------------------------------------------------------------------------
# 9. ground friction
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("mu_f", [0.5, 0.0])
def test_block_sliding_on_the_ground_stops_after_v0_squared_over_2_mu_g(mu_f):
    points, tets = bar(0.4, 0.4, 0.2, 0.1)  # block, bottom face at z = -0.1
    x = points[tets]
    vol = np.abs(np.linalg.det(x[:, 1:] - x[:, :1])) / 6.0
    mass = np.bincount(tets.ravel(), np.repeat(vol / 4.0, 4), minlength=len(points))
    mass /= mass.sum()  # (consistent-mass momentum = lumped nodal masses . velocities)
    kappa, v0, h = 1e7, 1.0, 0.002
    body = SoftBody(COMM, points, tets, material="linear", E=1e7, nu=0.3, rho=RHO)
    delta = RHO * G * 0.2 / kappa  # start at the static penetration of the block
    body.add_gravity((0.0, 0.0, -G)).add_ground(-0.1 + delta, kappa, friction=mu_f)
    body.set_state(velocity=np.tile([v0, 0.0, 0.0], (len(points), 1)))
    a = mu_f * G
    t_stop = v0 / a if mu_f > 0 else 0.2
    steps = int(round(1.5 * t_stop / h))
    for _ in range(steps):
        body.step(h)
    distance = mass @ body.displacement()[:, 0]
    vx = mass @ body.velocity()[:, 0]
    if mu_f == 0.0:
        assert "friction" not in body.terms
        assert abs(vx - v0) < 1e-10  # no tangential force at all
        assert distance == pytest.approx(v0 * body.t, rel=1e-10)
        return
    assert body.terms == ("elasticity", "inertia", "gravity", "ground", "friction")
    # constant deceleration mu g under backward Euler: v_k = v0 - k h a, so the distance
    # is h sum_k v_k = v0^2/(2a) - h v0/2 (+ O(h^2)); measured 0.09 % below that
    # (normal force lagged by one step and oscillating vertically, elastic shear of the
    # block; the regularisation adds only eps_v^2/(mu g) = 2e-7 m)
    n_stop = int(v0 // (h * a))
    discrete = h * sum(v0 - k * h * a for k in range(1, n_stop + 1))
    assert distance == pytest.approx(discrete, rel=5e-3)
    assert abs(distance - v0**2 / (2 * a)) < h * v0 / 2 + 5e-3 * distance
    assert abs(vx) < 0.01 * v0  # stopped (up to the block's elastic vibration)


# ---------------------------------------------------------------------------------------
# 10. the terms a body assembles
# ---------------------------------------------------------------------------------------
def test_terms_name_only_what_was_added():
    body = small_bar()
    assert body.terms == ("elasticity", "inertia")
    body.add_damping(0.0, 0.0)  # zero damping: no term
    assert body.terms == ("elasticity", "inertia") and body.damping is None
    body.add_ground(-1.0, 1e6)  # frictionless
    assert body.terms == ("elasticity", "inertia", "ground")
    body.add_wall([1.0, 0.0, 0.0], -1.0, 1e6, friction=0.2)
    body.add_damping(stiffness=1e-3).add_gravity()
    assert body.terms == ("elasticity", "inertia", "damping", "gravity", "ground", "walls",
                          "friction")  # fmt: skip
    assert body.damping == (0.0, 1e-3)
    body.add_torus_obstacle((5.0, 0.0, 0.0), (0.0, 0.0, 1.0), 0.5, 0.1, 1e6)
    body.add_spring(lambda p: p[:, 0] > 0.9, (1.0, 0.0, 0.0), 10.0)
    assert body.terms[-3:] == ("friction", "tori", "springs")
    body.add_box_obstacle((0.0, 0.0, -5.0), (1.0, 1.0, 0.1), 1e6)
    assert body.terms == ("elasticity", "inertia", "damping", "gravity", "ground", "walls",
                          "friction", "tori", "boxes", "springs")  # fmt: skip
    body.add_dirichlet(lambda p: p[:, 0] < 1e-9).add_control(1.0)
    assert body.terms[-3:] == ("springs", "dirichlet", "control")
    body.step(0.005)
    with pytest.raises(AttributeError):
        body.terms = ()
    for bad in ({"mass": -1.0}, {"stiffness": float("nan")}):
        with pytest.raises(ValueError, match="damping coefficients"):
            body.add_damping(**bad)
    with pytest.raises(ValueError, match="friction must be >= 0"):
        body.add_ground(0.0, 1e6, friction=-0.1)
    with pytest.raises(ValueError, match="slip_velocity must be > 0"):
        body.add_ground(0.0, 1e6, friction=0.1, slip_velocity=0.0)
    with pytest.raises(ValueError, match="velocity must be a finite 3-vector"):
        body.add_dirichlet([0], velocity=[1.0, 2.0])


@pytest.mark.parametrize("material", ["stvk", "stable_neo_hookean"])
def test_serial_csr_jacobian_equals_dolfinx_petsc_assembly(material):
    """In serial the nonlinear Jacobian goes through a DOLFINx block CSR matrix copied into
    PETSc's (the fast path); it must equal DOLFINx's own PETSc assembly entry by entry, with
    Dirichlet rows, contact and friction terms present. In parallel the PETSc path is used."""
    body = small_bar(material=material, E=1e6)
    x = body.points
    body.add_gravity((0.0, 0.0, -G)).add_ground(-0.02, 1e7, friction=0.3)
    body.add_dirichlet(lambda p: p[:, 0] < 1e-9)
    body.add_control(0.5)
    body.set_state(velocity=np.tile([0.3, 0.2, -1.0], (len(x), 1)))
    for _ in range(3):
        body.step(0.005)
    operator = body.stepper.operator
    A = operator.A
    assert (operator.block_csr is not None) == (COMM.size == 1)
    operator.assemble_jacobian(A)
    fast = A.copy()
    operator.assemble_jacobian(A, block_csr=False)  # DOLFINx's PETSc assembly
    fast.axpy(-1.0, A)
    assert fast.norm(PETSc.NormType.NORM_INFINITY) <= 1e-13 * A.norm(PETSc.NormType.NORM_INFINITY)
    fast.destroy()


# ---------------------------------------------------------------------------------------
# the default Newton stopping rule and initial guess
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("material", ["linear", "stable_neo_hookean"])
def test_extrapolated_predictor_is_exact_in_free_fall(material):
    """In free fall backward Euler gives u_{n+1} = u_n + h v_n + h^2 g: from the second step
    on the extrapolated guess u_n + h v_n + h^2 a_n is the solution itself, so the solve
    stops before its first iteration; the constant-velocity guess needs one."""
    its = {}
    for predictor in ("extrapolated", "constant_velocity"):
        body = small_bar(material=material, predictor=predictor).add_gravity((0.0, 0.0, -G))
        counts = [body.step(0.005).newton_iterations for _ in range(6)]
        its[predictor] = counts
        z = body.positions()[:, 2].mean() - body.points[:, 2].mean()
        assert abs(z + G * 0.005**2 * 6 * 7 / 2) < 1e-10  # the discrete solution either way
    assert its["extrapolated"][0] >= 1 and its["extrapolated"][2:] == [0, 0, 0, 0]
    assert min(its["constant_velocity"][2:]) >= 1
    with pytest.raises(ValueError, match="predictor must be one of"):
        small_bar(predictor="quadratic")


@pytest.mark.parametrize("vtol", [1e-3, 1e-5])
def test_increment_test_bounds_the_step_error(vtol):
    """With ``velocity_tol`` a step stops once the Newton update is at most vtol * L * h
    (max norm); the modified Newton iteration contracts by at least the refresh ratio 0.5,
    so the accepted step is within that bound of a tight solve of the same step. Checked
    from six states of a swinging stable neo-Hookean cantilever."""
    h = 0.005

    def swung(**kw):
        body = small_bar(material="stable_neo_hookean", E=2e5, **kw)
        return body.add_gravity((0.0, 0.0, -G)).add_dirichlet(lambda p: p[:, 0] < 1e-9)

    tight = swung(velocity_tol=None, options={"snes_rtol": 1e-12})
    loose = swung(velocity_tol=vtol, time_error_ratio=None)
    assert loose.size == pytest.approx(np.sqrt(1.0 + 0.3**2 + 0.3**2))
    bound = vtol * loose.size * h
    worst, its = 0.0, []
    for k in range(30):
        u, v, a = tight.displacement(), tight.velocity(), tight.state.acceleration
        tight.step(h)
        if k % 5 == 4:  # the same step from the same state (and acceleration history)
            loose.set_state(u, v)
            loose.state.acceleration = None if a is None else a.copy()
            loose.step(h)
            worst = max(worst, float(np.abs(loose.displacement() - tight.displacement()).max()))
            its.append((loose.last_stats.newton_iterations, tight.last_stats.newton_iterations))
    print(f"vtol {vtol}: worst step error {worst:.2e} <= bound {bound:.2e}; its {its}")
    assert worst <= bound, (worst, bound)
    assert all(1 <= a <= b for a, b in its) and sum(a for a, _ in its) < sum(b for _, b in its)


@pytest.mark.parametrize("ratio", [0.01, 0.1])
def test_time_error_ratio_bounds_the_newton_error_by_the_time_error(ratio):
    """With ``time_error_ratio`` theta (and no velocity floor) a step stops once the Newton
    update is at most theta of the backward-Euler local error estimate
    e = |u - u_n - h v_n|_inf / 2 (~ h^2 |a| / 2): the accepted step is within
    theta e / (1 - theta / 2) of a tight solve of the same step (modified Newton contracts
    by at least 0.5), in fewer iterations. Checked from six states of a swinging stable
    neo-Hookean cantilever; a step of a body in free fall from rest (a = g exactly) too."""
    h = 0.005

    def swung(**kw):
        body = small_bar(material="stable_neo_hookean", E=2e5, **kw)
        return body.add_gravity((0.0, 0.0, -G)).add_dirichlet(lambda p: p[:, 0] < 1e-9)

    tight = swung(velocity_tol=None, options={"snes_rtol": 1e-12})
    loose = swung(velocity_tol=0.0, time_error_ratio=ratio)
    assert loose.time_error_ratio == ratio
    worst, its = 0.0, []
    for k in range(30):
        u, v, a = tight.displacement(), tight.velocity(), tight.state.acceleration
        tight.step(h)
        if k % 5 == 4:  # the same step from the same state (and acceleration history)
            e = 0.5 * float(np.abs(tight.displacement() - u - h * v).max())
            loose.set_state(u, v)
            loose.state.acceleration = None if a is None else a.copy()
            loose.step(h)
            err = float(np.abs(loose.displacement() - tight.displacement()).max())
            worst = max(worst, err / (ratio * e / (1 - ratio / 2)))
            its.append((loose.last_stats.newton_iterations, tight.last_stats.newton_iterations))
    print(f"theta {ratio}: worst error / bound {worst:.2f}; its {its}")
    assert 5e-3 <= worst <= 1.0, worst  # stopped early (an rtol stop is ~1e-4 of the bound)
    assert all(1 <= a <= b for a, b in its) and sum(a for a, _ in its) < sum(b for _, b in its)
    with pytest.raises(ValueError, match="time_error_ratio must be in"):
        small_bar(time_error_ratio=1.5)


def test_newton_iterations_of_a_swinging_cantilever_stay_few():
    """Regression on counts with the default stopping rule and refresh rules: after a
    transient of 20 steps a swinging stable neo-Hookean cantilever takes at most 3 Newton
    iterations per step (the tight solve of the same steps takes more) and assembles at
    most one Jacobian every other step, and stays within 1e-4 of its size of the tight
    trajectory."""
    h = 0.005

    def swung(**kw):
        body = small_bar(material="stable_neo_hookean", E=2e5, **kw)
        return body.add_gravity((0.0, 0.0, -G)).add_dirichlet(lambda p: p[:, 0] < 1e-9)

    body = swung()
    tight = swung(velocity_tol=None, options={"snes_rtol": 1e-12})
    for _ in range(20):
        body.step(h)
        tight.step(h)
    stats = [body.step(h) for _ in range(10)]
    tight_its = [tight.step(h).newton_iterations for _ in range(10)]
    its = [s.newton_iterations for s in stats]
    jac = sum(s.jacobian_assemblies for s in stats)
    err = float(np.abs(body.displacement() - tight.displacement()).max())
    print(f"its {its} (tight {tight_its}), Jacobians {jac}, error {err / body.size:.1e} x size")
    assert max(its) <= 3 and sum(its) < sum(tight_its), (its, tight_its)
    assert jac <= 5, jac
    assert err <= 1e-4 * body.size, err


def test_count_rule_refreshes_a_stale_jacobian_and_keeps_the_trajectory():
    """The count rule of the Jacobian refresh (``refresh_excess``): a step starts with a
    fresh Jacobian once the steps since the last refresh took ``refresh_excess`` Newton
    iterations in excess of one above the refreshing step's. Replayed from the per-step
    counts of a swinging stable neo-Hookean cantilever: every step where the budget was
    spent assembles, the budget is never overspent by more than one step's excess, and
    the rule saves iterations over the ratio rule alone (whose Jacobian goes stale while
    contracting better than 0.5) with the same trajectory to the increment test's bound."""
    h, n, budget = 0.005, 60, 4

    def swung(**kw):
        kw = {"velocity_tol": 1e-5, "time_error_ratio": None} | kw
        body = small_bar(material="stable_neo_hookean", E=2e5, **kw)
        return body.add_gravity((0.0, 0.0, -G)).add_dirichlet(lambda p: p[:, 0] < 1e-9)

    runs = {}
    for excess in (budget, None):
        body = swung(refresh_excess=excess)
        assert body.refresh_excess == excess
        runs[excess] = (body, [body.step(h) for _ in range(n)])
    tight = swung(velocity_tol=None, options={"snes_rtol": 1e-12})
    for _ in range(n):
        tight.step(h)
    counted, stats = runs[budget]
    base, spent, worst, due_steps = 0, 0, 0, 0
    for s in stats:
        if spent >= budget:  # due: this step must assemble
            assert s.jacobian_assemblies >= 1
            due_steps += 1
        if s.jacobian_assemblies:
            base, spent = s.newton_iterations, 0
        else:
            spent += max(0, s.newton_iterations - base - 1)
            worst = max(worst, spent)
    its = [s.newton_iterations for s in stats]
    its_ratio = [s.newton_iterations for s in runs[None][1]]
    jac_ratio = sum(s.jacobian_assemblies for s in runs[None][1])
    print(f"count rule: its {sum(its)} (max {max(its)}), Jacobians "
          f"{sum(s.jacobian_assemblies for s in stats)}, due {due_steps}; ratio rule alone: "
          f"its {sum(its_ratio)} (max {max(its_ratio)}), Jacobians {jac_ratio}")  # fmt: skip
    assert due_steps >= 2 and worst < budget + max(its)
    assert sum(its) < 0.85 * sum(its_ratio) and max(its) < max(its_ratio)
    bound = 1e-5 * counted.size * h  # the increment test's bound of one step
    for body, _ in runs.values():  # after 60 steps, both within it of the tight run
        err = float(np.abs(body.displacement() - tight.displacement()).max())
        print(f"error vs tight {err:.2e} (bound {bound:.2e})")
        assert err <= bound, err
    with pytest.raises(ValueError, match="refresh_excess must be >= 0"):
        small_bar(refresh_excess=-1)


# ---------------------------------------------------------------------------------------
# 11. the material registry: one density psi(F, mu, lmbda) is a new material
# ---------------------------------------------------------------------------------------
def scaled_stvk(F, mu, lmbda):
    return 2.0 * elasticity.psi_stvk(F, mu, lmbda)


def prestressed_linear(F, mu, lmbda):
    """Quadratic in F with a stress and an energy at rest (a constant Jacobian)."""
    H = elasticity.displacement_gradient(F)
    return elasticity.psi_linear(F, mu, lmbda) + 0.1 * mu * ufl.tr(H) + 1e-3 * mu


@pytest.fixture
def toy_materials():
    added = {"toy_stvk": scaled_stvk, "toy_prestressed": prestressed_linear}
    elasticity.MODELS.update(added)
    yield
    for name in added:
        del elasticity.MODELS[name]


def test_a_registered_density_is_a_body_material(toy_materials):
    assert "toy_stvk" in elasticity.model_names() and "toy_stvk" not in MATERIALS
    assert not elasticity.is_quadratic("toy_stvk") and elasticity.is_quadratic("toy_prestressed")
    E, nu = 1e5, 0.3
    mu, lam = E / (2 * (1 + nu)), E * nu / ((1 + nu) * (1 - 2 * nu))
    F = np.array([[1.1, 0.05, 0.0], [0.0, 0.95, 0.02], [0.01, 0.0, 1.05]])
    H = F - np.eye(3)
    strain = 0.5 * (F.T @ F - np.eye(3))
    eps = 0.5 * (H + H.T)
    volume = 1.0 * 0.3 * 0.3
    expected = {
        "toy_stvk": 2 * (mu * np.sum(strain**2) + 0.5 * lam * np.trace(strain) ** 2),
        "toy_prestressed": mu * np.sum(eps**2) + 0.5 * lam * np.trace(eps) ** 2
        + 0.1 * mu * np.trace(H) + 1e-3 * mu,
    }  # fmt: skip
    for material, psi in expected.items():
        body = small_bar(material=material, E=E, nu=nu)
        body.set_state(displacement=body.points @ H.T)  # homogeneous: u = H X
        assert body.energies().elastic == pytest.approx(psi * volume, rel=1e-12)
    # the constant-Jacobian path keeps the rest stress: fast and UFL assembly agree
    results = []
    for assembly in ("fast", "ufl"):
        body = small_bar(material="toy_prestressed", assembly=assembly, velocity_tol=None,
                         options={"snes_rtol": 1e-11}).add_gravity()  # fmt: skip
        for _ in range(3):
            body.step(0.005)
        results.append(body.displacement())
    assert np.abs(results[0] - results[1]).max() < 1e-9 * np.abs(results[1]).max()
    with pytest.raises(ValueError, match="unknown material"):
        small_bar(material="snh_typo")
