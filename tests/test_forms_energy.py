"""Energies of the soft body (fem_lb.forms.{elasticity,control,inertia,contact}).

Serial and MPI safe: every mesh is created on COMM_WORLD, scalars are summed with
``allreduce`` and vectors are reduced over owned dofs only.
"""

import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest
import ufl
from mpi4py import MPI

import fem_lb  # noqa: F401  (imports dolfinx_solver before dolfinx)

# isort: split
from dolfinx import fem, la
from dolfinx import mesh as dmesh

from fem_lb.forms import contact, control, damping, elasticity, inertia

COMM = MPI.COMM_WORLD
LX, LY, LZ = 2.0, 1.0, 1.5
VOL = LX * LY * LZ
CENTROID = np.array([LX, LY, LZ]) / 2
MU, LMBDA = 1.3, 2.1
FORMS_DIR = Path(__file__).resolve().parents[1] / "forms"


# ---------------------------------------------------------------------------------------
# numpy reference densities (written independently from the UFL code)
# ---------------------------------------------------------------------------------------
def np_lin(H, mu=MU, lam=LMBDA):
    e = 0.5 * (H + H.T)
    return mu * np.sum(e * e) + 0.5 * lam * np.trace(e) ** 2


def np_stvk(F, mu=MU, lam=LMBDA):
    E = 0.5 * (F.T @ F - np.eye(3))
    return mu * np.sum(E * E) + 0.5 * lam * np.trace(E) ** 2


def np_snh(F, mu=MU, lam=LMBDA):
    """Smith et al. (2018) energy with alpha, reparametrised Lame, minus Psi(I)."""
    mu_s, lam_s = 4.0 / 3.0 * mu, lam + 5.0 / 6.0 * mu
    alpha = 1.0 + mu_s / lam_s - mu_s / (4.0 * lam_s)

    def raw(G):
        ic, J = np.sum(G * G), np.linalg.det(G)
        return 0.5 * mu_s * (ic - 3) + 0.5 * lam_s * (J - alpha) ** 2 - 0.5 * mu_s * np.log(ic + 1)

    return raw(F) - raw(np.eye(3))


NP_PSI = {
    "linear": lambda F: np_lin(F - np.eye(3)),
    "stvk": np_stvk,
    "stable_neo_hookean": np_snh,
}
MODELS = list(NP_PSI)


def rotation(axis, angle):
    a = np.asarray(axis, dtype=float)
    a /= np.linalg.norm(a)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


STRETCH = np.diag([1.2, 0.9, 1.1])
DEFORMATIONS = {
    "stretch": STRETCH,
    "shear": np.array([[1.0, 0.3, 0.0], [0.0, 1.0, 0.1], [0.0, 0.0, 1.0]]),
    "rot90": rotation([0, 0, 1], np.pi / 2),
    "inversion": np.diag([-1.0, 1.0, 1.0]) @ STRETCH,
    "general": np.array([[1.1, 0.2, -0.1], [0.05, 0.95, 0.15], [-0.2, 0.1, 1.05]]),
}


# ---------------------------------------------------------------------------------------
# fixtures and helpers
# ---------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def msh():
    return dmesh.create_box(
        COMM, [[0.0, 0.0, 0.0], [LX, LY, LZ]], [2, 2, 2], dmesh.CellType.tetrahedron
    )


@pytest.fixture(scope="module")
def V(msh):
    return fem.functionspace(msh, ("Lagrange", 1, (3,)))


@pytest.fixture(scope="module")
def lame(msh):
    return fem.Constant(msh, MU), fem.Constant(msh, LMBDA)


@pytest.fixture(scope="module")
def elastic_forms(V, lame):
    """Compiled energy, residual and Jacobian per model, all sharing one Function u."""
    u = fem.Function(V)
    mu, lmbda = lame
    out = {}
    for model in MODELS:
        Pi = elasticity.elastic_energy(u, mu, lmbda, model)
        R = elasticity.residual(Pi, u)
        out[model] = (fem.form(Pi), fem.form(R), fem.form(elasticity.jacobian(R, u)))
    return u, out


@pytest.fixture(scope="module")
def bottom_top_tags(msh):
    """Facet tags: 1 = bottom (z = 0), 2 = top (z = LZ)."""
    fdim = msh.topology.dim - 1
    msh.topology.create_connectivity(fdim, msh.topology.dim)
    bottom = dmesh.locate_entities_boundary(msh, fdim, lambda x: np.isclose(x[2], 0.0))
    top = dmesh.locate_entities_boundary(msh, fdim, lambda x: np.isclose(x[2], LZ))
    facets = np.concatenate([bottom, top])
    values = np.concatenate([np.full_like(bottom, 1), np.full_like(top, 2)]).astype(np.int32)
    order = np.argsort(facets)
    return dmesh.meshtags(msh, fdim, facets[order], values[order])


def gsum(form) -> float:
    return COMM.allreduce(fem.assemble_scalar(form), op=MPI.SUM)


def homogeneous(u, F, shift=(0.0, 0.0, 0.0)):
    """Set u = (F - I) X + shift (exact in P1)."""
    A = np.asarray(F) - np.eye(3)
    s = np.asarray(shift, dtype=float)[:, None]
    u.interpolate(lambda x: A @ x + s)
    return u


def smooth_field(x, amp=0.15):
    return amp * np.vstack(
        [
            np.sin(1.3 * x[0] + 0.4 * x[1]),
            np.cos(0.7 * x[1] - 0.5 * x[2]) * x[0],
            np.sin(x[2] + x[0] * x[1]),
        ]
    )


def direction(x):
    return np.vstack(
        [np.cos(2 * x[0] - x[2]), np.sin(1.7 * x[1] + x[0]), np.cos(x[0] + x[1] + x[2]) * x[1]]
    )


def n_owned(V):
    return V.dofmap.index_map.size_local * V.dofmap.index_map_bs


def owned_vector(form, V) -> np.ndarray:
    b = fem.assemble_vector(form)
    b.scatter_reverse(la.InsertMode.add)
    return b.array[: n_owned(V)].copy()


def gdot(a: np.ndarray, b: np.ndarray) -> float:
    return COMM.allreduce(float(a @ b), op=MPI.SUM)


def gnorm(a: np.ndarray) -> float:
    return np.sqrt(gdot(a, a))


def matvec(form, w: fem.Function) -> np.ndarray:
    """Owned part of A w for the assembled bilinear form.

    The matrix column map carries more ghosts than the function space, so ``w`` is copied
    into a vector on ``A.index_map(1)`` before ``mult``.
    """
    A = fem.assemble_matrix(form)
    A.scatter_reverse()
    n = n_owned(w.function_space)
    x = la.vector(A.index_map(1), A.block_size[1])
    x.array[:] = 0.0
    x.array[:n] = w.x.array[:n]
    x.scatter_forward()
    y = la.vector(A.index_map(0), A.block_size[0])
    y.array[:] = 0.0
    A.mult(x, y)
    return y.array[:n].copy()


def check_derivatives(u, Pi, R, J, w, t=1e-5, rtol=1e-6, check_jacobian=True):
    """Residual vs central FD of the energy along w; Jacobian vs FD of the residual."""
    V = u.function_space
    u0 = u.x.array.copy()

    def at(s):
        u.x.array[:] = u0 + s * w.x.array

    at(0.0)
    r0 = owned_vector(R, V)
    w_owned = w.x.array[: n_owned(V)]
    dPi = gdot(r0, w_owned)
    at(t)
    Pi_p, R_p = gsum(Pi), owned_vector(R, V)
    at(-t)
    Pi_m, R_m = gsum(Pi), owned_vector(R, V)
    at(0.0)
    fd = (Pi_p - Pi_m) / (2 * t)
    assert abs(fd - dPi) <= rtol * max(abs(dPi), 1e-300), (fd, dPi)
    if check_jacobian:
        Jw = matvec(J, w)
        fd_r = (R_p - R_m) / (2 * t)
        assert gnorm(fd_r - Jw) <= rtol * gnorm(Jw), (gnorm(fd_r - Jw), gnorm(Jw))


# ---------------------------------------------------------------------------------------
# elasticity
# ---------------------------------------------------------------------------------------
def test_lame_from_youngs():
    mu, lmbda = elasticity.lame_from_youngs(1.0e5, 0.3)
    assert np.isclose(mu, 1.0e5 / 2.6, rtol=1e-14)
    assert np.isclose(lmbda, 1.0e5 * 0.3 / (1.3 * 0.4), rtol=1e-14)
    mu_s, lmbda_s = elasticity.stable_neo_hookean_lame(3.0, 2.0)
    assert np.isclose(mu_s, 4.0) and np.isclose(lmbda_s, 4.5)


@pytest.mark.parametrize("name", list(DEFORMATIONS))
@pytest.mark.parametrize("model", MODELS)
def test_density_homogeneous(elastic_forms, model, name):
    u, forms = elastic_forms
    F = DEFORMATIONS[name]
    homogeneous(u, F, shift=(0.3, -0.2, 0.1))
    value = gsum(forms[model][0])
    expected = NP_PSI[model](F) * VOL
    assert np.isfinite(value)
    if model != "linear" and name == "rot90":
        assert abs(value) < 1e-12
        assert abs(expected) < 1e-12
    else:
        assert value == pytest.approx(expected, rel=1e-12, abs=1e-14)


@pytest.mark.parametrize("model", ["stvk", "stable_neo_hookean"])
def test_rotation_invariance(elastic_forms, model):
    u, forms = elastic_forms
    for axis, angle in [([1, 2, 3], 1.1), ([0, 1, 0], np.pi / 2), ([1, -1, 0.5], 2.9)]:
        homogeneous(u, rotation(axis, angle), shift=(1.0, 2.0, -3.0))
        assert abs(gsum(forms[model][0])) < 1e-12
        # a rigid motion is also force free
        assert gnorm(owned_vector(forms[model][1], u.function_space)) < 1e-12


def test_linear_not_rotation_invariant(elastic_forms):
    u, forms = elastic_forms
    theta = 0.1
    homogeneous(u, rotation([0, 0, 1], theta))
    value = gsum(forms["linear"][0])
    expected = 2 * (MU + LMBDA) * (1 - np.cos(theta)) ** 2 * VOL
    assert expected > 0
    assert value == pytest.approx(expected, rel=1e-10)
    assert value == pytest.approx(np_lin(rotation([0, 0, 1], theta) - np.eye(3)) * VOL, rel=1e-12)


def test_stable_neo_hookean_degenerate_and_inverted(elastic_forms):
    u, forms = elastic_forms
    Pi, R, _ = forms["stable_neo_hookean"]
    for F in [np.diag([0.0, 1.0, 1.0]), np.zeros((3, 3)), np.diag([-1.0, 1.0, 1.0]), -np.eye(3)]:
        homogeneous(u, F)
        value = gsum(Pi)
        assert np.isfinite(value)
        assert value == pytest.approx(np_snh(F) * VOL, rel=1e-12)
        assert np.all(np.isfinite(owned_vector(R, u.function_space)))
        assert value > 0  # degenerate / inverted states cost energy


def test_rest_state_stress_free(elastic_forms):
    u, forms = elastic_forms
    u.x.array[:] = 0.0
    for model in MODELS:
        Pi, R, _ = forms[model]
        assert abs(gsum(Pi)) < 1e-14
        assert gnorm(owned_vector(R, u.function_space)) < 1e-13


@pytest.mark.parametrize("model", ["stvk", "stable_neo_hookean"])
def test_small_strain_consistency(elastic_forms, model):
    """psi(I + eps G) - psi_lin(eps G) = O(eps^3): fitted log-log slope ~ 3."""
    u, forms = elastic_forms
    G = np.array([[0.3, -1.0, 0.4], [0.7, -0.5, 0.2], [-0.6, 0.9, 0.8]])
    eps = np.array([0.04, 0.02, 0.01, 0.005])
    diffs, lin = [], []
    for e in eps:
        homogeneous(u, np.eye(3) + e * G)
        Pi_model, Pi_lin = gsum(forms[model][0]), gsum(forms["linear"][0])
        diffs.append(abs(Pi_model - Pi_lin))
        lin.append(Pi_lin)
    slope = np.polyfit(np.log(eps), np.log(diffs), 1)[0]
    assert 2.8 < slope < 3.2, slope
    assert diffs[-1] / lin[-1] < 0.05


@pytest.mark.parametrize(
    "model, state",
    [
        ("linear", "smooth"),
        ("stvk", "smooth"),
        ("stable_neo_hookean", "smooth"),
        ("stable_neo_hookean", "inverted"),
    ],
)
def test_elastic_derivatives_fd(elastic_forms, V, model, state):
    u, forms = elastic_forms
    if state == "inverted":
        A = np.diag([-2.0, 0.0, 0.0])
        u.interpolate(lambda x: A @ x + smooth_field(x, 0.1))
    else:
        u.interpolate(smooth_field)
    w = fem.Function(V)
    w.interpolate(direction)
    check_derivatives(u, *forms[model], w)


def test_first_piola_kirchhoff_rest(V, lame):
    """P(I) = 0 and P = sigma for the linear model (evaluated via an Expression)."""
    u = fem.Function(V)
    homogeneous(u, DEFORMATIONS["general"])
    Q = fem.functionspace(V.mesh, ("DG", 0, (3, 3)))
    P = fem.Function(Q)
    for model in MODELS:
        expr = elasticity.first_piola_kirchhoff(u, *lame, model)
        P.interpolate(fem.Expression(expr, Q.element.interpolation_points))
        F = DEFORMATIONS["general"]
        if model == "linear":
            e = 0.5 * (F + F.T) - np.eye(3)
            ref = 2 * MU * e + LMBDA * np.trace(e) * np.eye(3)
        else:  # P = dpsi/dF by central differences of the numpy density
            ref, h = np.zeros((3, 3)), 1e-6
            for i in range(3):
                for j in range(3):
                    dF = np.zeros((3, 3))
                    dF[i, j] = h
                    ref[i, j] = (NP_PSI[model](F + dF) - NP_PSI[model](F - dF)) / (2 * h)
        vals = P.x.array.reshape(-1, 3, 3)
        assert np.allclose(vals, ref[None], rtol=1e-7, atol=1e-8)


# ---------------------------------------------------------------------------------------
# control energy
# ---------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def control_forms(V, lame):
    u, ut = fem.Function(V), fem.Function(V)
    mu, lmbda = lame
    alpha = fem.Constant(V.mesh, 2.5)
    Pi = control.control_energy(u, ut, mu, lmbda, alpha)
    R = control.control_residual(u, ut, mu, lmbda, alpha)
    forms = {
        "Pi": fem.form(Pi),
        "R": fem.form(R),
        "dPi": fem.form(ufl.derivative(Pi, u, ufl.TestFunction(V))),
        "K": fem.form(control.control_hessian(V, mu, lmbda, alpha)),
        "b": fem.form(control.control_rhs(ut, mu, lmbda, alpha, V)),
    }
    return u, ut, alpha, forms


def test_control_zero_at_target(control_forms):
    u, ut, _, forms = control_forms
    u.interpolate(smooth_field)
    ut.interpolate(smooth_field)
    assert abs(gsum(forms["Pi"])) < 1e-14
    assert gnorm(owned_vector(forms["R"], u.function_space)) < 1e-14


def test_control_translation_invariance(control_forms):
    u, ut, _, forms = control_forms
    V = u.function_space
    u.interpolate(smooth_field)
    ut.interpolate(lambda x: smooth_field(x, 0.05) + 0.1 * x)
    Pi0, R0 = gsum(forms["Pi"]), owned_vector(forms["R"], V)
    assert Pi0 > 0
    c = np.array([0.7, -1.2, 0.4])
    bs = V.dofmap.index_map_bs
    for arr in (u.x.array, ut.x.array):  # rigid translation of both
        arr.reshape(-1, bs)[:] += c
    assert gsum(forms["Pi"]) == pytest.approx(Pi0, rel=1e-12)
    assert gnorm(owned_vector(forms["R"], V) - R0) <= 1e-12 * gnorm(R0)
    u.x.array.reshape(-1, bs)[:] -= 2 * c  # translating u alone changes no strain either
    assert gsum(forms["Pi"]) == pytest.approx(Pi0, rel=1e-12)


def test_control_homogeneous_value(control_forms):
    u, ut, alpha, forms = control_forms
    F1, F2 = DEFORMATIONS["general"], DEFORMATIONS["shear"]
    homogeneous(u, F1, shift=(0.1, 0.2, 0.3))
    homogeneous(ut, F2, shift=(-0.4, 0.0, 0.2))
    expected = alpha.value * np_lin(F1 - F2) * VOL
    assert gsum(forms["Pi"]) == pytest.approx(expected, rel=1e-12)


def test_control_hessian_and_residual(control_forms):
    """R = dPi/du = K u - b, and K is the (constant) Hessian."""
    u, ut, _, forms = control_forms
    V = u.function_space
    u.interpolate(smooth_field)
    ut.interpolate(lambda x: smooth_field(x, -0.1) + 0.05 * x**2)
    R = owned_vector(forms["R"], V)
    assert gnorm(R - owned_vector(forms["dPi"], V)) <= 1e-12 * gnorm(R)
    Ku = matvec(forms["K"], u)
    assert gnorm(Ku - owned_vector(forms["b"], V) - R) <= 1e-12 * gnorm(R)
    w = fem.Function(V)
    w.interpolate(direction)
    check_derivatives(u, forms["Pi"], forms["R"], forms["K"], w)


# ---------------------------------------------------------------------------------------
# inertia, gravity and drag
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("lumped", [False, True])
def test_inertia_and_gravity_constant_fields(V, lumped):
    msh = V.mesh
    u, u_n, v_n = fem.Function(V), fem.Function(V), fem.Function(V)
    a, b, c = np.array([0.3, -0.1, 0.2]), np.array([0.1, 0.4, -0.3]), np.array([2.0, -1.0, 0.5])
    for f, val in ((u, a), (u_n, b), (v_n, c)):
        f.x.array.reshape(-1, 3)[:] = val
    rho, h = fem.Constant(msh, 1100.0), fem.Constant(msh, 0.005)
    g = fem.Constant(msh, np.array([0.0, 0.0, -9.81]))
    E_in = fem.form(inertia.inertia_energy(u, u_n, v_n, rho, h, lumped=lumped))
    r = a - b - 0.005 * c
    assert gsum(E_in) == pytest.approx(1100.0 / (2 * 0.005**2) * (r @ r) * VOL, rel=1e-12)
    # gravity on an affine field u = A X + a: -rho g . (A xbar + a) vol
    E_g = fem.form(inertia.gravity_energy(u, rho, g, lumped=lumped))
    A = DEFORMATIONS["general"] - np.eye(3)
    homogeneous(u, DEFORMATIONS["general"], shift=a)
    expected = -1100.0 * (g.value @ (A @ CENTROID + a)) * VOL
    assert gsum(E_g) == pytest.approx(expected, rel=1e-12)


def test_lumped_mass_is_diagonal(V):
    msh = V.mesh
    u, u_n, v_n = fem.Function(V), fem.Function(V), fem.Function(V)
    rho, h = fem.Constant(msh, 2.0), fem.Constant(msh, 0.5)
    Pi = inertia.inertia_energy(u, u_n, v_n, rho, h, lumped=True)
    M = elasticity.jacobian(elasticity.residual(Pi, u), u)
    A = fem.assemble_matrix(fem.form(M), block_mode=la.BlockMode.expanded)
    A.scatter_reverse()
    nrow = n_owned(V)
    indptr, indices, data = A.indptr, A.indices, A.data
    diag_sum, off = 0.0, 0.0
    for i in range(nrow):
        cols, vals = indices[indptr[i] : indptr[i + 1]], data[indptr[i] : indptr[i + 1]]
        diag_sum += vals[cols == i].sum()
        off = max(off, np.abs(vals[cols != i]).max(initial=0.0))
    assert COMM.allreduce(off, op=MPI.MAX) < 1e-12
    assert COMM.allreduce(diag_sum, op=MPI.SUM) == pytest.approx(3 * 2.0 / 0.25 * VOL, rel=1e-12)


def test_drag_forces_region_and_window(V, bottom_top_tags):
    msh = V.mesh
    u = fem.Function(V)
    a = np.array([0.3, -0.1, 0.2])
    u.x.array.reshape(-1, 3)[:] = a
    f = fem.Constant(msh, np.array([1.0, 2.0, -0.5]))
    scale = fem.Constant(msh, 1.0)
    # region x <= 1 (half the box, volume 1.5): by cell tags and by a DG0 indicator
    cells = dmesh.locate_entities(msh, 3, lambda x: x[0] <= 1.0 + 1e-12)
    ctags = dmesh.meshtags(msh, 3, cells, 7)
    chi = fem.Function(fem.functionspace(msh, ("DG", 0)))
    chi.interpolate(lambda x: (x[0] < 1.0).astype(float))
    E_tag = fem.form(
        inertia.body_force_energy(u, f, scale=scale, subdomain_data=ctags, subdomain_id=7)
    )
    E_chi = fem.form(inertia.body_force_energy(u, f, scale=scale, indicator=chi))
    E_t = fem.form(
        inertia.traction_energy(u, f, scale=scale, subdomain_data=bottom_top_tags, subdomain_id=2)
    )
    expected = -(f.value @ a) * 1.5
    assert gsum(E_tag) == pytest.approx(expected, rel=1e-12)
    assert gsum(E_chi) == pytest.approx(expected, rel=1e-12)
    assert gsum(E_t) == pytest.approx(-(f.value @ a) * LX * LY, rel=1e-12)
    scale.value = 0.0  # outside the drag window
    for E in (E_tag, E_chi, E_t):
        assert gsum(E) == 0.0


def test_inertia_derivatives_fd(V):
    msh = V.mesh
    u, u_n, v_n = fem.Function(V), fem.Function(V), fem.Function(V)
    u.interpolate(smooth_field)
    u_n.interpolate(lambda x: smooth_field(x, 0.1))
    v_n.interpolate(lambda x: 0.3 * direction(x))
    rho, h = fem.Constant(msh, 3.0), fem.Constant(msh, 0.1)
    g = fem.Constant(msh, np.array([0.0, 0.0, -9.81]))
    Pi = inertia.inertia_energy(u, u_n, v_n, rho, h) + inertia.gravity_energy(u, rho, g)
    R = elasticity.residual(Pi, u)
    J = elasticity.jacobian(R, u)
    w = fem.Function(V)
    w.interpolate(direction)
    check_derivatives(u, fem.form(Pi), fem.form(R), fem.form(J), w)


def test_velocity_update(V):
    u, u_n = fem.Function(V), fem.Function(V)
    u.interpolate(smooth_field)
    u_n.interpolate(direction)
    v = fem.Function(V)
    v.interpolate(
        fem.Expression(inertia.velocity_update(u, u_n, 0.01), V.element.interpolation_points)
    )
    assert np.allclose(v.x.array, (u.x.array - u_n.x.array) / 0.01, rtol=1e-12)


# ---------------------------------------------------------------------------------------
# Rayleigh damping
# ---------------------------------------------------------------------------------------
def test_rayleigh_damping_values(V, lame):
    msh = V.mesh
    mu, lmbda = lame
    u, u_n = fem.Function(V), fem.Function(V)
    rho, a_m, a_k, h = (fem.Constant(msh, v) for v in (1100.0, 0.7, 2e-3, 0.01))
    c = np.array([0.3, -0.1, 0.2])
    u_n.interpolate(lambda x: smooth_field(x, 0.05))
    u.x.array[:] = u_n.x.array + np.tile(c, len(u.x.array) // 3)  # u - u_n = c
    D = fem.form(damping.rayleigh_damping_energy(u, u_n, rho, mu, lmbda, a_m, a_k, h))
    assert gsum(D) == pytest.approx(0.7 * 1100.0 / (2 * 0.01) * (c @ c) * VOL, rel=1e-12)
    # u - u_n = A X: the stiffness part is a_k/h psi_lin(A) vol
    F = DEFORMATIONS["general"]
    homogeneous(u, F)
    u.x.array[:] += u_n.x.array
    K = fem.form(damping.stiffness_damping_energy(u, u_n, mu, lmbda, a_k, h))
    assert gsum(K) == pytest.approx(2e-3 / 0.01 * np_lin(F - np.eye(3)) * VOL, rel=1e-12)
    a_m.value, a_k.value = 0.0, 0.0  # switched off
    assert gsum(D) == 0.0


def test_rayleigh_damping_derivatives_fd(V, lame):
    msh = V.mesh
    mu, lmbda = lame
    u, u_n = fem.Function(V), fem.Function(V)
    u.interpolate(smooth_field)
    u_n.interpolate(lambda x: smooth_field(x, 0.1))
    rho, a_m, a_k, h = (fem.Constant(msh, v) for v in (3.0, 0.5, 0.2, 0.1))
    Pi = damping.rayleigh_damping_energy(u, u_n, rho, mu, lmbda, a_m, a_k, h)
    R = elasticity.residual(Pi, u)
    J = elasticity.jacobian(R, u)
    w = fem.Function(V)
    w.interpolate(direction)
    check_derivatives(u, fem.form(Pi), fem.form(R), fem.form(J), w)
    # the Hessian is (a_m M + a_k K) / h with the mass and linear stiffness of the inputs
    v_n = fem.Function(V)
    M = elasticity.jacobian(
        elasticity.residual(inertia.inertia_energy(u, u_n, v_n, rho, 1.0), u), u
    )
    Kl = control.control_hessian(V, mu, lmbda, 1.0)
    expected = (0.5 * matvec(fem.form(M), w) + 0.2 * matvec(fem.form(Kl), w)) / 0.1
    assert gnorm(matvec(fem.form(J), w) - expected) <= 1e-12 * gnorm(expected)


# ---------------------------------------------------------------------------------------
# contact
# ---------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def contact_setup(V, bottom_top_tags):
    msh = V.mesh
    u = fem.Function(V)
    c = {
        "n": fem.Constant(msh, np.array([0.0, 0.0, 2.0])),  # not unit on purpose
        "d": fem.Constant(msh, 0.0),
        "kappa": fem.Constant(msh, 1.0e4),
        "eps": fem.Constant(msh, 0.01),
        "center": fem.Constant(msh, np.array([1.0, 0.5, 10.0])),
        "r": fem.Constant(msh, 0.3),
    }
    kw = {"subdomain_data": bottom_top_tags, "subdomain_id": 1}
    E = {
        "plane": contact.plane_contact_energy(u, c["n"], c["d"], c["kappa"], **kw),
        "plane_c2": contact.plane_contact_energy(
            u, c["n"], c["d"], c["kappa"], smoothing_width=c["eps"], **kw
        ),
        "plane_vertex": contact.plane_contact_energy(
            u, c["n"], c["d"], c["kappa"], vertex_quadrature=True, **kw
        ),
        "ground_all": contact.ground_contact_energy(u, c["d"], c["kappa"]),
        "sphere": contact.sphere_contact_energy(u, c["center"], c["r"], c["kappa"]),
    }
    forms = {k: (fem.form(v), fem.form(elasticity.residual(v, u))) for k, v in E.items()}
    return u, c, forms


def test_contact_zero_without_penetration(contact_setup):
    u, c, forms = contact_setup
    u.interpolate(lambda x: smooth_field(x, 0.01))
    c["d"].value = -0.1  # plane below the body
    c["center"].value = [1.0, 0.5, 10.0]  # sphere far above
    for Pi, R in forms.values():
        assert gsum(Pi) == 0.0
        assert gnorm(owned_vector(R, u.function_space)) == 0.0


@pytest.mark.parametrize("delta", [0.004, 0.03])
def test_plane_uniform_penetration(contact_setup, delta):
    """Bottom face pushed uniformly delta below the plane: energy and net force by hand."""
    u, c, forms = contact_setup
    V = u.function_space
    u.x.array.reshape(-1, 3)[:] = [0.05, -0.02, -delta]  # tangential shift is irrelevant
    c["d"].value = 0.0
    kappa, eps, area = c["kappa"].value, c["eps"].value, LX * LY
    quad = 0.5 * kappa * delta**2 * area
    if delta < eps:
        c2 = kappa * delta**3 / (6 * eps) * area
        f_c2 = kappa * delta**2 / (2 * eps) * area
    else:
        c2 = 0.5 * kappa * (delta**2 - eps * delta + eps**2 / 3) * area
        f_c2 = kappa * (delta - eps / 2) * area
    ez = fem.Function(V)
    ez.x.array.reshape(-1, 3)[:] = [0.0, 0.0, 1.0]
    ez_owned = ez.x.array[: n_owned(V)]
    for key, energy, force in [
        ("plane", quad, kappa * delta * area),
        ("plane_vertex", quad, kappa * delta * area),
        ("plane_c2", c2, f_c2),
    ]:
        Pi, R = forms[key]
        assert gsum(Pi) == pytest.approx(energy, rel=1e-12)
        # R(e_z) = dPi/du_z = -(upward contact force)
        assert gdot(owned_vector(R, V), ez_owned) == pytest.approx(-force, rel=1e-12)


def test_penetration_tolerance_relation(contact_setup, V):
    """At rest on the ground, delta = rho g H / kappa balances the weight exactly."""
    u, c, forms = contact_setup
    rho, grav = 1000.0, 9.81
    delta = rho * grav * LZ / c["kappa"].value
    u.x.array.reshape(-1, 3)[:] = [0.0, 0.0, -delta]
    c["d"].value = 0.0
    g = fem.Constant(V.mesh, np.array([0.0, 0.0, -grav]))
    R_g = fem.form(elasticity.residual(inertia.gravity_energy(u, rho, g), u))
    ez = fem.Function(V)
    ez.x.array.reshape(-1, 3)[:] = [0.0, 0.0, 1.0]
    ez_owned = ez.x.array[: n_owned(V)]
    weight = gdot(owned_vector(R_g, V), ez_owned)
    assert weight == pytest.approx(rho * grav * VOL, rel=1e-12)
    net = weight + gdot(owned_vector(forms["plane"][1], V), ez_owned)
    assert abs(net) < 1e-10 * weight


def test_ground_all_facets_rigid_drop(contact_setup):
    """A rigid drop of -delta penetrates the bottom face and the lowest strip of the sides."""
    u, c, forms = contact_setup
    delta = 0.02
    u.x.array.reshape(-1, 3)[:] = [0.0, 0.0, -delta]
    c["d"].value = 0.0
    value = gsum(forms["ground_all"][0])
    bottom = 0.5 * c["kappa"].value * delta**2 * LX * LY
    assert value > bottom  # side faces add a positive contribution
    c["d"].value = -delta - 1e-9  # lowest point just above the plane: nothing penetrates
    assert gsum(forms["ground_all"][0]) == 0.0


def test_sphere_gap_sign_and_force(contact_setup, V):
    u, c, forms = contact_setup
    shift = np.array([0.1, 0.0, -0.05])
    u.x.array.reshape(-1, 3)[:] = shift
    r = c["r"].value
    c["center"].value = [1.0, 0.5, LZ - 0.05 + r - 0.02]  # 0.02 into the top face
    S = fem.functionspace(V.mesh, ("Lagrange", 1))
    gap = fem.Function(S)
    expr = contact.sphere_gap(u, c["center"], c["r"])
    gap.interpolate(fem.Expression(expr, S.element.interpolation_points))
    X = S.tabulate_dof_coordinates()
    ref = np.linalg.norm(X + shift - c["center"].value, axis=1) - r
    assert np.allclose(gap.x.array, ref, rtol=1e-12, atol=1e-14)
    assert COMM.allreduce(int(np.any(ref < 0)), op=MPI.SUM) > 0  # some vertices inside
    Pi, R = forms["sphere"]
    assert gsum(Pi) > 0
    ez = fem.Function(V)
    ez.x.array.reshape(-1, 3)[:] = [0.0, 0.0, 1.0]
    # the sphere pushes the top face down: force -R(e_z) < 0
    assert gdot(owned_vector(R, V), ez.x.array[: n_owned(V)]) > 0
    # outside: positive gap
    c["center"].value = [1.0, 0.5, 10.0]
    gap.interpolate(fem.Expression(expr, S.element.interpolation_points))
    assert np.all(gap.x.array > 0)


def test_plane_friction_value(V, bottom_top_tags):
    msh = V.mesh
    u, u_n = fem.Function(V), fem.Function(V)
    delta, slip = 0.01, 0.003
    u.x.array.reshape(-1, 3)[:] = [slip, 0.0, -delta]
    n = fem.Constant(msh, np.array([0.0, 0.0, 1.0]))
    d, kappa = fem.Constant(msh, 0.0), fem.Constant(msh, 1.0e4)
    mu_f, eps_s = fem.Constant(msh, 0.4), fem.Constant(msh, 1.0e-3)
    D = contact.plane_friction_energy(
        u, u_n, u, n, d, kappa, mu_f, eps_s, subdomain_data=bottom_top_tags, subdomain_id=1
    )
    area, lam = LX * LY, 1.0e4 * delta
    expected = 0.4 * lam * (np.sqrt(slip**2 + 1e-6) - 1e-3) * area
    assert gsum(fem.form(D)) == pytest.approx(expected, rel=1e-12)
    # tangential force: magnitude mu lam A s/sqrt(s^2+eps^2) <= Coulomb bound mu lam A
    R = owned_vector(fem.form(elasticity.residual(D, u)), V)
    ex = fem.Function(V)
    ex.x.array.reshape(-1, 3)[:] = [1.0, 0.0, 0.0]
    fx = gdot(R, ex.x.array[: n_owned(V)])
    assert fx == pytest.approx(0.4 * lam * area * slip / np.sqrt(slip**2 + 1e-6), rel=1e-12)
    assert fx < 0.4 * lam * area


def test_contact_derivatives_fd(V):
    msh = V.mesh
    u, u_n = fem.Function(V), fem.Function(V)
    u.interpolate(lambda x: smooth_field(x, 0.05))
    n = fem.Constant(msh, np.array([0.1, 0.0, 1.0]))
    d, kappa, eps = fem.Constant(msh, 0.03), fem.Constant(msh, 50.0), fem.Constant(msh, 0.02)
    center, r = fem.Constant(msh, np.array([1.0, 0.5, LZ + 0.25])), fem.Constant(msh, 0.3)
    mu_f, eps_s = fem.Constant(msh, 0.5), fem.Constant(msh, 0.01)
    Pi = (
        contact.plane_contact_energy(u, n, d, kappa, smoothing_width=eps)
        + contact.sphere_contact_energy(u, center, r, kappa, smoothing_width=eps)
        + contact.plane_friction_energy(u, u_n, u_n, n, d, kappa, mu_f, eps_s)
    )
    u_n.interpolate(lambda x: smooth_field(x, 0.03))  # some contact at the lagged state too
    assert gsum(fem.form(Pi)) > 0
    R = elasticity.residual(Pi, u)
    J = elasticity.jacobian(R, u)
    w = fem.Function(V)
    w.interpolate(direction)
    check_derivatives(u, fem.form(Pi), fem.form(R), fem.form(J), w, t=1e-6)


def test_summed_default_energies_match_separate_assembly(V, lame, bottom_top_tags):
    """Regression for the FFCx 0.11 one-point-rule scope sharing: the default degrees of
    all terms must give the same total whether assembled as one form or term by term."""
    msh = V.mesh
    u, u_n, v_n, ut = (fem.Function(V) for _ in range(4))
    u.interpolate(smooth_field)
    u_n.interpolate(lambda x: smooth_field(x, 0.1))
    v_n.interpolate(direction)
    ut.interpolate(lambda x: smooth_field(x, -0.05))
    chi = fem.Function(fem.functionspace(msh, ("Lagrange", 1)))
    chi.interpolate(lambda x: x[0] / LX)
    mu, lmbda = lame
    C = lambda v: fem.Constant(msh, np.asarray(v, dtype=float))  # noqa: E731
    f, n = C([1.0, 2.0, -0.5]), C([0.0, 0.0, 1.0])
    terms = [
        elasticity.elastic_energy(u, mu, lmbda),
        control.control_energy(u, ut, mu, lmbda, C(3.0)),
        inertia.inertia_energy(u, u_n, v_n, C(2.0), C(0.1)),
        inertia.gravity_energy(u, C(2.0), C([0.0, 0.0, -9.81])),
        inertia.body_force_energy(u, f, scale=C(1.0), indicator=chi),
        inertia.traction_energy(u, f, subdomain_data=bottom_top_tags, subdomain_id=2),
        contact.plane_contact_energy(u, n, C(0.1), C(100.0)),
        contact.sphere_contact_energy(u, C([1.0, 0.5, 1.7]), C(0.3), C(100.0)),
        contact.plane_friction_energy(u, u_n, u_n, n, C(0.1), C(100.0), C(0.3), C(1e-2)),
        damping.rayleigh_damping_energy(u, u_n, C(2.0), mu, lmbda, C(0.4), C(0.01), C(0.1)),
    ]
    separate = [gsum(fem.form(t)) for t in terms]
    assert all(abs(v) > 0 for v in separate)
    total = gsum(fem.form(sum(terms[1:], terms[0])))
    assert total == pytest.approx(sum(separate), rel=1e-12)
    R_sum = owned_vector(fem.form(elasticity.residual(sum(terms[1:], terms[0]), u)), V)
    R_sep = sum(owned_vector(fem.form(elasticity.residual(t, u)), V) for t in terms)
    assert gnorm(R_sum - R_sep) <= 1e-12 * gnorm(R_sep)


# ---------------------------------------------------------------------------------------
# stand-alone compilation of each form file
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "name", ["laplace_beltrami", "elasticity", "control", "inertia", "contact", "damping"]
)
def test_ffcx_standalone(name):
    result = None
    if COMM.rank == 0:
        with tempfile.TemporaryDirectory() as tmp:
            proc = subprocess.run(
                [sys.executable, "-m", "ffcx", str(FORMS_DIR / f"{name}.py"), "-d", tmp],
                capture_output=True,
                text=True,
                timeout=300,
            )
            has_c = (Path(tmp) / f"{name}.c").is_file()
            result = (proc.returncode, has_c, proc.stderr[-2000:])
    COMM.barrier()
    rc, has_c, err = COMM.bcast(result, root=0)
    assert rc == 0, err
    assert has_c
