"""Rayleigh (mass- and stiffness-proportional) material damping for backward Euler.

The damped equations of motion :math:`\\mathbf M\\ddot{\\mathbf x} + \\mathbf D\\dot{\\mathbf x}
+ \\nabla W = \\mathbf f_{ext}` with the Rayleigh damping matrix :math:`\\mathbf D = a_m
\\mathbf M + a_k\\mathbf K` (:math:`\\mathbf M` the consistent mass, :math:`\\mathbf K` the
linear-elastic stiffness of the material's Lame parameters at rest) become, with one
backward-Euler step :math:`\\mathbf v_{n+1} = (\\mathbf u - \\mathbf u_n)/h`, the
minimisation of the incremental potential of :mod:`fem_lb.forms.inertia` plus the
dissipation potential

.. math:: \\Pi_D(\\mathbf u) = \\frac{1}{2h}(\\mathbf u - \\mathbf u_n)^T\\mathbf D
    (\\mathbf u - \\mathbf u_n) = \\int_\\Omega \\frac{a_m\\rho}{2h}|\\mathbf u - \\mathbf u_n|^2
    + \\frac{a_k}{h}\\psi_{lin}(\\mathbf u - \\mathbf u_n)\\,dX,

whose gradient is :math:`\\mathbf D\\mathbf v_{n+1}` (:func:`rayleigh_damping_energy`).
:math:`a_m` (1/s) damps low frequencies, :math:`a_k` (s) high ones: a mode of angular
frequency :math:`\\omega` has the damping ratio :math:`\\zeta = a_m/(2\\omega) +
a_k\\omega/2`. The stiffness part uses the *linear* (rest) stiffness for every material
model, so :math:`\\Pi_D` is quadratic in :math:`\\mathbf u` with the constant Hessian
:math:`\\mathbf D/h` (a caller may assemble it once); for a nonlinear material this is the
usual rest-state Rayleigh model, not a tangent-stiffness one.

Quadrature: the mass part evaluates :math:`\\mathbf u` and uses degree 2 (exact for P1,
the consistent mass; see the FFCx caveat in :mod:`fem_lb.forms.inertia`), the stiffness
part only :math:`\\nabla\\mathbf u` at degree 0 (exact for P1 on affine tetrahedra).

This file imports only :mod:`ufl` and :mod:`basix.ufl` and compiles stand-alone with
``ffcx forms/damping.py``.
"""

import basix.ufl
import ufl
from ufl.core.expr import Expr

#: A parameter: a number or a UFL scalar expression (e.g. a Constant).
ScalarLike = Expr | float

__all__ = ["mass_damping_energy", "rayleigh_damping_energy", "stiffness_damping_energy"]


def _dx(u: Expr, quadrature_degree: int | None) -> ufl.Measure:
    metadata = {} if quadrature_degree is None else {"quadrature_degree": quadrature_degree}
    return ufl.Measure("dx", domain=ufl.domain.extract_unique_domain(u), metadata=metadata)


def _psi_linear(w: Expr, mu: ScalarLike, lmbda: ScalarLike) -> Expr:
    """:math:`\\mu\\,\\varepsilon:\\varepsilon + \\frac{\\lambda}{2}(\\operatorname{tr}
    \\varepsilon)^2` (as :func:`fem_lb.forms.elasticity.psi_linear`; ufl only here)."""
    eps = ufl.sym(ufl.grad(w))
    return mu * ufl.inner(eps, eps) + 0.5 * lmbda * ufl.tr(eps) ** 2


def mass_damping_energy(
    u: Expr,
    u_n: Expr,
    rho: ScalarLike,
    mass_coefficient: ScalarLike,
    dt: ScalarLike,
    *,
    quadrature_degree: int | None = 2,
) -> ufl.Form:
    """Mass-proportional part :math:`\\int_\\Omega\\frac{a_m\\rho}{2h}|\\mathbf u -
    \\mathbf u_n|^2\\,dX` (Hessian :math:`a_m\\mathbf M/h`).

    Args:
        u: Displacement Function at :math:`t_{n+1}` (the unknown).
        u_n: Displacement at :math:`t_n`.
        rho: Mass density.
        mass_coefficient: :math:`a_m \\ge 0` (1/s; a Constant set to 0 switches it off).
        dt: Time step :math:`h` (Constant).
        quadrature_degree: Degree (2 is exact for P1).

    Returns:
        A rank-0 UFL form.
    """
    w = u - u_n
    return mass_coefficient * rho / (2.0 * dt) * ufl.dot(w, w) * _dx(u, quadrature_degree)


def stiffness_damping_energy(
    u: Expr,
    u_n: Expr,
    mu: ScalarLike,
    lmbda: ScalarLike,
    stiffness_coefficient: ScalarLike,
    dt: ScalarLike,
    *,
    quadrature_degree: int | None = 0,
) -> ufl.Form:
    """Stiffness-proportional part :math:`\\int_\\Omega\\frac{a_k}{h}\\psi_{lin}(\\mathbf u -
    \\mathbf u_n)\\,dX` (Hessian :math:`a_k\\mathbf K/h`).

    Args:
        u: Displacement Function at :math:`t_{n+1}` (the unknown).
        u_n: Displacement at :math:`t_n`.
        mu: Shear modulus of the material.
        lmbda: First Lame parameter of the material.
        stiffness_coefficient: :math:`a_k \\ge 0` (s).
        dt: Time step :math:`h` (Constant).
        quadrature_degree: Degree (0 is exact for P1 on affine tetrahedra).

    Returns:
        A rank-0 UFL form.
    """
    psi = _psi_linear(u - u_n, mu, lmbda)
    return stiffness_coefficient / dt * psi * _dx(u, quadrature_degree)


def rayleigh_damping_energy(
    u: Expr,
    u_n: Expr,
    rho: ScalarLike,
    mu: ScalarLike,
    lmbda: ScalarLike,
    mass_coefficient: ScalarLike,
    stiffness_coefficient: ScalarLike,
    dt: ScalarLike,
) -> ufl.Form:
    """Rayleigh dissipation potential :math:`\\Pi_D` of one backward-Euler step.

    .. math:: \\Pi_D(\\mathbf u) = \\int_\\Omega \\frac{a_m\\rho}{2h}|\\mathbf u -
        \\mathbf u_n|^2 + \\frac{a_k}{h}\\psi_{lin}(\\mathbf u - \\mathbf u_n)\\,dX .

    Its residual is :math:`\\mathbf D(\\mathbf u - \\mathbf u_n)/h = \\mathbf D
    \\mathbf v_{n+1}` with :math:`\\mathbf D = a_m\\mathbf M + a_k\\mathbf K`.

    Args:
        u: Displacement Function at :math:`t_{n+1}` (the unknown).
        u_n: Displacement at :math:`t_n`.
        rho: Mass density.
        mu: Shear modulus of the material.
        lmbda: First Lame parameter of the material.
        mass_coefficient: :math:`a_m \\ge 0` (1/s).
        stiffness_coefficient: :math:`a_k \\ge 0` (s).
        dt: Time step :math:`h`.

    Returns:
        A rank-0 UFL form (degree 2 mass part + degree 0 stiffness part).
    """
    return mass_damping_energy(u, u_n, rho, mass_coefficient, dt) + stiffness_damping_energy(
        u, u_n, mu, lmbda, stiffness_coefficient, dt
    )


# ---------------------------------------------------------------------------------------
# Stand-alone section for ``ffcx forms/damping.py`` (generic P1 vector tetrahedra).
# ---------------------------------------------------------------------------------------
_p1 = basix.ufl.element("Lagrange", "tetrahedron", 1, shape=(3,))
_mesh = ufl.Mesh(basix.ufl.element("Lagrange", "tetrahedron", 1, shape=(3,)))
_V = ufl.FunctionSpace(_mesh, _p1)
_u, _u_n = ufl.Coefficient(_V), ufl.Coefficient(_V)
_rho, _mu, _lmbda = ufl.Constant(_mesh), ufl.Constant(_mesh), ufl.Constant(_mesh)
_a_m, _a_k, _dt = ufl.Constant(_mesh), ufl.Constant(_mesh), ufl.Constant(_mesh)
_Pi = rayleigh_damping_energy(_u, _u_n, _rho, _mu, _lmbda, _a_m, _a_k, _dt)
_R = ufl.derivative(_Pi, _u, ufl.TestFunction(_V))
_J = ufl.derivative(_R, _u, ufl.TrialFunction(_V))
forms = [_R, _J]
