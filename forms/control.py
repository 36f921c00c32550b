"""Example-control energy :math:`W_p` (Zhu, Li, Wang, Sec. 3.1 and 5.3).

The target configuration :math:`\\mathbf X_{target} = \\mathbf X + \\mathbf u_{target}`
on the example manifold is reconstructed from the Laplace--Beltrami shape space
(Sec. 5.3) as a displacement of the volumetric mesh vertices. The paper then pulls the
object towards it with "an elastic energy [...] a simple linear elastic model suffices
[...] The material stiffness is scaled by a scaling factor :math:`\\alpha`":

.. math:: W_p(\\mathbf u) = \\alpha\\int_\\Omega
    \\psi_{lin}(\\mathbf u - \\mathbf u_{target})\\,dX, \\qquad
    \\psi_{lin}(\\mathbf w) = \\mu\\,\\varepsilon(\\mathbf w):\\varepsilon(\\mathbf w)
    + \\frac{\\lambda}{2}(\\operatorname{tr}\\varepsilon(\\mathbf w))^2 .

:math:`W_p` is quadratic in :math:`\\mathbf u`, so its residual is affine in
:math:`\\mathbf u` and its Hessian is the constant linear-elastic stiffness scaled by
:math:`\\alpha`,

.. math:: a_p(\\delta\\mathbf u,\\mathbf v) = \\alpha\\int_\\Omega
    \\sigma(\\delta\\mathbf u):\\varepsilon(\\mathbf v)\\,dX, \\qquad
    \\sigma(\\mathbf w) = 2\\mu\\varepsilon(\\mathbf w)
    + \\lambda\\operatorname{tr}\\varepsilon(\\mathbf w)\\,\\mathbf I,

which the caller may assemble once (:func:`control_hessian`) and reuse: the residual is
:math:`\\mathbf K_p\\mathbf u - \\mathbf b_p` with :math:`\\mathbf b_p` from
:func:`control_rhs` (only :math:`\\mathbf u_{target}` changes per step). Because
:math:`\\psi_{lin}` only sees :math:`\\operatorname{sym}\\nabla`, :math:`W_p` is
invariant under translating :math:`\\mathbf u` and/or :math:`\\mathbf u_{target}`
(but, being linear elasticity, not under finite rotations of the difference).

Frame-indifferent variant (:func:`green_control_energy`, for free bodies): the same density
of the difference of the Green strains,

.. math:: W_p^G(\\mathbf u) = \\alpha\\int_\\Omega
    \\psi(\\mathbf E(\\mathbf u) - \\mathbf E(\\mathbf u_{target}))\\,dX, \\qquad
    \\mathbf E(\\mathbf w) = \\tfrac12(\\mathbf F^T\\mathbf F - \\mathbf I),\\
    \\mathbf F = \\mathbf I + \\nabla\\mathbf w,

with :math:`\\psi(\\mathbf A) = \\mu\\mathbf A:\\mathbf A + \\frac\\lambda2(\\operatorname{tr}
\\mathbf A)^2`. It depends on the current shape only through its strain, so it is
unchanged by any rigid motion of the current configuration: its forces have no net force
and no net torque about the current positions, and a free body keeps its momenta. It
agrees with :math:`W_p` to second order at the rest state (same Hessian there) and is not
quadratic (its Hessian goes with the body's nonlinear part).

Quadrature: degree 0 is exact when :math:`\\mathbf u` and :math:`\\mathbf u_{target}`
are P1 on affine tetrahedra (all gradients cell-wise constant).

This file imports only :mod:`ufl` and :mod:`basix.ufl` and compiles stand-alone with
``ffcx forms/control.py``.
"""

import basix.ufl
import ufl
from ufl.core.expr import Expr

#: A parameter: a number or a UFL scalar expression (e.g. a Constant).
ScalarLike = Expr | float

__all__ = [
    "control_energy",
    "control_hessian",
    "control_residual",
    "control_rhs",
    "green_control_energy",
    "green_strain",
    "psi_linear",
    "strain",
    "stress",
]


def strain(w: Expr) -> Expr:
    """Small strain :math:`\\varepsilon(\\mathbf w) = \\operatorname{sym}\\nabla\\mathbf w`.

    Args:
        w: Vector field (displacement, test or trial function).

    Returns:
        Symmetric rank-2 UFL tensor.
    """
    return ufl.sym(ufl.grad(w))


def stress(w: Expr, mu: ScalarLike, lmbda: ScalarLike) -> Expr:
    """Linear-elastic stress.

    .. math:: \\sigma = 2\\mu\\varepsilon + \\lambda\\operatorname{tr}(\\varepsilon)\\mathbf I .

    Args:
        w: Vector field.
        mu: Shear modulus.
        lmbda: First Lame parameter.

    Returns:
        Symmetric rank-2 UFL tensor.
    """
    eps = strain(w)
    return 2.0 * mu * eps + lmbda * ufl.tr(eps) * ufl.Identity(w.ufl_shape[0])


def psi_linear(w: Expr, mu: ScalarLike, lmbda: ScalarLike) -> Expr:
    """Linear-elastic density.

    .. math:: \\psi_{lin}(\\mathbf w) = \\mu\\,\\varepsilon:\\varepsilon
        + \\tfrac{\\lambda}{2}(\\operatorname{tr}\\varepsilon)^2 .

    Identical to :func:`fem_lb.forms.elasticity.psi_linear` (duplicated so that this
    file depends on :mod:`ufl` only).

    Args:
        w: Vector field, here :math:`\\mathbf u - \\mathbf u_{target}`.
        mu: Shear modulus.
        lmbda: First Lame parameter.

    Returns:
        Scalar UFL expression.
    """
    eps = strain(w)
    return mu * ufl.inner(eps, eps) + 0.5 * lmbda * ufl.tr(eps) ** 2


def green_strain(w: Expr) -> Expr:
    """Green--Lagrange strain :math:`\\tfrac12(\\mathbf F^T\\mathbf F - \\mathbf I)`,
    :math:`\\mathbf F = \\mathbf I + \\nabla\\mathbf w`.

    Args:
        w: Displacement.

    Returns:
        Symmetric rank-2 UFL tensor.
    """
    F = ufl.Identity(w.ufl_shape[0]) + ufl.grad(w)
    return 0.5 * (F.T * F - ufl.Identity(w.ufl_shape[0]))


def _cell_measure(
    domain_of: Expr, quadrature_degree: int | None, dx: ufl.Measure | None
) -> ufl.Measure:
    if dx is None:
        dx = ufl.Measure("dx", domain=ufl.domain.extract_unique_domain(domain_of))
    if quadrature_degree is None:
        return dx
    return dx(metadata={"quadrature_degree": quadrature_degree})


def control_energy(
    u: Expr,
    u_target: Expr,
    mu: ScalarLike,
    lmbda: ScalarLike,
    alpha: ScalarLike,
    *,
    quadrature_degree: int | None = 0,
    dx: ufl.Measure | None = None,
) -> ufl.Form:
    """Example-control energy.

    .. math:: W_p = \\alpha\\int_\\Omega\\psi_{lin}(\\mathbf u - \\mathbf u_{target})\\,dX .

    Args:
        u: Displacement Function (the unknown).
        u_target: Displacement of the target configuration (a Function, updated by the
            caller after each shape-space interpolation).
        mu: Shear modulus of the control material.
        lmbda: First Lame parameter of the control material.
        alpha: Example strength :math:`\\alpha \\ge 0` (Constant).
        quadrature_degree: Quadrature degree (0 is exact for P1); ``None``: UFL estimate.
        dx: Cell measure (default: ``dx`` over the domain of ``u``), e.g. restricted to a
            region for local examples (paper Sec. 7).

    Returns:
        A rank-0 UFL form.
    """
    measure = _cell_measure(u, quadrature_degree, dx)
    return alpha * psi_linear(u - u_target, mu, lmbda) * measure


def green_control_energy(
    u: Expr,
    u_target: Expr,
    mu: ScalarLike,
    lmbda: ScalarLike,
    alpha: ScalarLike,
    *,
    quadrature_degree: int | None = 0,
    dx: ufl.Measure | None = None,
) -> ufl.Form:
    """Frame-indifferent example-control energy.

    .. math:: W_p^G = \\alpha\\int_\\Omega\\psi(\\mathbf E(\\mathbf u)
        - \\mathbf E(\\mathbf u_{target}))\\,dX

    (module docstring). Its residual and Hessian are ``ufl.derivative`` of it.

    Args:
        u: Displacement Function (the unknown).
        u_target: Target displacement.
        mu: Shear modulus of the control material.
        lmbda: First Lame parameter of the control material.
        alpha: Example strength :math:`\\alpha \\ge 0`.
        quadrature_degree: Quadrature degree (0 is exact for P1).
        dx: Cell measure, see :func:`control_energy`.

    Returns:
        A rank-0 UFL form.
    """
    measure = _cell_measure(u, quadrature_degree, dx)
    a = green_strain(u) - green_strain(u_target)
    return alpha * (mu * ufl.inner(a, a) + 0.5 * lmbda * ufl.tr(a) ** 2) * measure


def control_residual(
    u: Expr,
    u_target: Expr,
    mu: ScalarLike,
    lmbda: ScalarLike,
    alpha: ScalarLike,
    *,
    v: ufl.Argument | None = None,
    quadrature_degree: int | None = 0,
    dx: ufl.Measure | None = None,
) -> ufl.Form:
    """Residual of :func:`control_energy`.

    .. math:: R_p(\\mathbf u;\\mathbf v) = \\alpha\\int_\\Omega
        \\sigma(\\mathbf u - \\mathbf u_{target}):\\varepsilon(\\mathbf v)\\,dX .

    Written explicitly (affine in ``u``); it equals ``ufl.derivative`` of
    :func:`control_energy`. ``u`` may be any expression linear in the unknowns.

    Args:
        u: Displacement.
        u_target: Target displacement.
        mu: Shear modulus.
        lmbda: First Lame parameter.
        alpha: Example strength.
        v: Test function; default ``ufl.TestFunction`` of the space of ``u``.
        quadrature_degree: Quadrature degree (0 is exact for P1).
        dx: Cell measure, see :func:`control_energy`.

    Returns:
        A rank-1 UFL form.
    """
    if v is None:
        v = ufl.TestFunction(u.ufl_function_space())
    measure = _cell_measure(u, quadrature_degree, dx)
    return alpha * ufl.inner(stress(u - u_target, mu, lmbda), strain(v)) * measure


def control_hessian(
    V: ufl.FunctionSpace,
    mu: ScalarLike,
    lmbda: ScalarLike,
    alpha: ScalarLike,
    *,
    quadrature_degree: int | None = 0,
    dx: ufl.Measure | None = None,
) -> ufl.Form:
    """Constant Hessian of :func:`control_energy`.

    .. math:: a_p(\\delta\\mathbf u,\\mathbf v) = \\alpha\\int_\\Omega
        \\sigma(\\delta\\mathbf u):\\varepsilon(\\mathbf v)\\,dX .

    Independent of ``u`` and ``u_target``: assemble it once (it changes only through the
    Constants ``mu``, ``lmbda``, ``alpha``).

    Args:
        V: Displacement function space.
        mu: Shear modulus.
        lmbda: First Lame parameter.
        alpha: Example strength.
        quadrature_degree: Quadrature degree (0 is exact for P1).
        dx: Cell measure (default ``dx`` over the mesh of ``V``).

    Returns:
        A rank-2 UFL form (trial ``du``, test ``v``).
    """
    du, v = ufl.TrialFunction(V), ufl.TestFunction(V)
    measure = _cell_measure(v, quadrature_degree, dx)
    return alpha * ufl.inner(stress(du, mu, lmbda), strain(v)) * measure


def control_rhs(
    u_target: Expr,
    mu: ScalarLike,
    lmbda: ScalarLike,
    alpha: ScalarLike,
    V: ufl.FunctionSpace,
    *,
    quadrature_degree: int | None = 0,
    dx: ufl.Measure | None = None,
) -> ufl.Form:
    """Target load of the control residual.

    .. math:: b_p(\\mathbf v) = \\alpha\\int_\\Omega
        \\sigma(\\mathbf u_{target}):\\varepsilon(\\mathbf v)\\,dX .

    With :math:`\\mathbf K_p` from :func:`control_hessian`, the control residual is
    :math:`\\mathbf K_p\\mathbf u - \\mathbf b_p` and the control force
    :math:`-\\mathbf K_p\\mathbf u + \\mathbf b_p`.

    Args:
        u_target: Target displacement.
        mu: Shear modulus.
        lmbda: First Lame parameter.
        alpha: Example strength.
        V: Displacement function space (for the test function).
        quadrature_degree: Quadrature degree (0 is exact for P1).
        dx: Cell measure (default ``dx`` over the mesh of ``V``).

    Returns:
        A rank-1 UFL form.
    """
    v = ufl.TestFunction(V)
    measure = _cell_measure(v, quadrature_degree, dx)
    return alpha * ufl.inner(stress(u_target, mu, lmbda), strain(v)) * measure


# ---------------------------------------------------------------------------------------
# Stand-alone section for ``ffcx forms/control.py`` (generic P1 vector tetrahedra).
# ---------------------------------------------------------------------------------------
_p1 = basix.ufl.element("Lagrange", "tetrahedron", 1, shape=(3,))
_mesh = ufl.Mesh(basix.ufl.element("Lagrange", "tetrahedron", 1, shape=(3,)))
_V = ufl.FunctionSpace(_mesh, _p1)
_u = ufl.Coefficient(_V)
_u_target = ufl.Coefficient(_V)
_mu = ufl.Constant(_mesh)
_lmbda = ufl.Constant(_mesh)
_alpha = ufl.Constant(_mesh)
_R = control_residual(_u, _u_target, _mu, _lmbda, _alpha)
_K = control_hessian(_V, _mu, _lmbda, _alpha)
_b = control_rhs(_u_target, _mu, _lmbda, _alpha, _V)
_W_G = green_control_energy(_u, _u_target, _mu, _lmbda, _alpha)
_R_G = ufl.derivative(_W_G, _u, ufl.TestFunction(_V))
forms = [_R, _K, _b, _R_G, ufl.derivative(_R_G, _u, ufl.TrialFunction(_V))]
