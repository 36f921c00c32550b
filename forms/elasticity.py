"""Hyperelastic energy densities of the tetrahedral soft body (internal potential :math:`W_i`).

This is the physical part of the equations of motion of Zhu, Li, Wang, Sec. 3.1,

.. math:: \\mathbf M\\ddot{\\mathbf x} + \\partial_{\\mathbf x} W_i + \\partial_{\\mathbf x} W_p
    = \\mathbf f_{ext},

with :math:`W_i = \\int_\\Omega \\psi(\\mathbf F)\\,dX` written in the displacement
:math:`\\mathbf u` (:math:`\\mathbf x = \\mathbf X + \\mathbf u`,
:math:`\\mathbf F = \\mathbf I + \\nabla\\mathbf u`, gradients w.r.t. the rest
configuration :math:`\\mathbf X`).

Three densities are provided:

* :func:`psi_linear` -- small-strain linear elasticity,
  :math:`\\psi = \\mu\\,\\varepsilon:\\varepsilon
  + \\tfrac{\\lambda}{2}(\\operatorname{tr}\\varepsilon)^2`,
  :math:`\\varepsilon = \\operatorname{sym}(\\mathbf F - \\mathbf I)` (not rotation
  invariant);
* :func:`psi_stvk` -- St. Venant--Kirchhoff,
  :math:`\\psi = \\mu\\,\\mathbf E:\\mathbf E
  + \\tfrac{\\lambda}{2}(\\operatorname{tr}\\mathbf E)^2`,
  :math:`\\mathbf E = \\tfrac12(\\mathbf F^T\\mathbf F - \\mathbf I)`;
* :func:`psi_stable_neo_hookean` -- Smith, de Goes, Kim (2018), "Stable Neo-Hookean
  Flesh Simulation", ACM TOG 37(2), with their Lame reparametrisation (see the function).

The registry :data:`MODELS` maps a name to a density :math:`\\psi(\\mathbf F, \\mu, \\lambda)`
(:data:`Density`); a new material is one more entry, and everything that takes a model name
(:func:`elastic_energy`, :func:`first_piola_kirchhoff`, the soft body of
:mod:`fem_lb.body`) accepts it. :func:`model_names` lists the canonical names (aliases
excluded), :func:`is_quadratic` tells whether a model's Jacobian is constant.

The energy :math:`\\Pi = \\int\\psi\\,dx` is a UFL functional; residual and Jacobian come
from :func:`ufl.derivative` (:func:`residual`, :func:`jacobian`). All material parameters
may be floats or UFL expressions (typically ``dolfinx.fem.Constant``), so that they can be
changed without recompiling.

Quadrature: for P1 displacements on an affine mesh :math:`\\mathbf F` is constant per
cell, so *any* density :math:`\\psi(\\mathbf F)` -- and its first and second derivatives
contracted with P1 test/trial gradients -- is integrated exactly by the one-point rule,
hence the default ``quadrature_degree=0``. For P2 displacements use at least
:math:`2(k-1)=2` for the linear model (4 for StVK); for neo-Hookean (non-polynomial) any
degree is an approximation; ``None`` lets UFL estimate the degree.

Summing with other energies: FFCx 0.11 shares values computed for a one-point rule with
the other quadrature loops of the same kernel (see :mod:`fem_lb.forms.inertia`). The
elastic densities depend on :math:`\\nabla\\mathbf u` only, which is cell-wise constant for
P1, so ``elastic_energy(...) + inertia_energy(...)`` (degree 0 + degree 2) is exact; for P2
displacements do not combine degree 0 here with other degrees in one form.

This file imports only :mod:`ufl` and :mod:`basix.ufl`; it compiles stand-alone with
``ffcx forms/elasticity.py`` (see the section at the end).
"""

import functools
from collections.abc import Callable

import basix.ufl
import ufl
from ufl.algorithms.apply_algebra_lowering import apply_algebra_lowering
from ufl.algorithms.apply_derivatives import apply_derivatives
from ufl.classes import Identity, Sum, Zero
from ufl.core.expr import Expr

#: A material parameter: a number or a UFL scalar expression (e.g. a Constant).
ScalarLike = Expr | float

__all__ = [
    "MODELS",
    "Density",
    "deformation_gradient",
    "density",
    "displacement_gradient",
    "elastic_energy",
    "elastic_jacobian",
    "elastic_residual",
    "first_piola_kirchhoff",
    "is_quadratic",
    "jacobian",
    "lame_from_youngs",
    "model_names",
    "psi_linear",
    "psi_stable_neo_hookean",
    "psi_stvk",
    "residual",
    "stable_neo_hookean_lame",
]


# ---------------------------------------------------------------------------------------
# Parameters and kinematics
# ---------------------------------------------------------------------------------------
def lame_from_youngs(E: ScalarLike, nu: ScalarLike) -> tuple[ScalarLike, ScalarLike]:
    """Lame constants from Young's modulus and Poisson's ratio.

    .. math:: \\mu = \\frac{E}{2(1+\\nu)}, \\qquad
        \\lambda = \\frac{E\\nu}{(1+\\nu)(1-2\\nu)}.

    Args:
        E: Young's modulus :math:`E > 0`.
        nu: Poisson's ratio, :math:`-1 < \\nu < 1/2`.

    Returns:
        ``(mu, lmbda)`` of the same kind as the inputs (floats or UFL expressions).
    """
    mu = E / (2.0 * (1.0 + nu))
    lmbda = E * nu / ((1.0 + nu) * (1.0 - 2.0 * nu))
    return mu, lmbda


def stable_neo_hookean_lame(mu: ScalarLike, lmbda: ScalarLike) -> tuple[ScalarLike, ScalarLike]:
    """Reparametrised Lame constants of the stable neo-Hookean model (Smith et al. 2018).

    .. math:: \\mu_s = \\tfrac43\\mu, \\qquad \\lambda_s = \\lambda + \\tfrac56\\mu .

    With these, the second-order expansion of :func:`psi_stable_neo_hookean` about
    :math:`\\mathbf F = \\mathbf I` equals the linear-elastic density with the given
    :math:`(\\mu,\\lambda)` (the :math:`-\\tfrac{\\mu}{2}\\log(I_C+1)` term would otherwise
    change the small-strain shear modulus and Poisson ratio).

    Args:
        mu: Linear-elastic shear modulus :math:`\\mu`.
        lmbda: Linear-elastic first Lame parameter :math:`\\lambda`.

    Returns:
        ``(mu_s, lmbda_s)`` to be used inside the stable neo-Hookean formula.
    """
    return 4.0 / 3.0 * mu, lmbda + 5.0 / 6.0 * mu


def deformation_gradient(u: Expr) -> Expr:
    """Deformation gradient :math:`\\mathbf F = \\mathbf I + \\nabla\\mathbf u`.

    Args:
        u: Displacement (vector Coefficient/Function or expression).

    Returns:
        The UFL tensor :math:`\\mathbf F`.
    """
    return ufl.Identity(u.ufl_shape[0]) + ufl.grad(u)


# ---------------------------------------------------------------------------------------
# Densities
# ---------------------------------------------------------------------------------------
def displacement_gradient(F: Expr) -> Expr:
    """Displacement gradient :math:`\\mathbf H = \\mathbf F - \\mathbf I`.

    For :math:`\\mathbf F = \\mathbf I + \\mathbf H` as built by
    :func:`deformation_gradient` this is :math:`\\mathbf H` itself (no rounding of
    :math:`(1 + h) - 1` at small strains); otherwise the UFL difference.

    Args:
        F: Deformation gradient.

    Returns:
        The UFL tensor :math:`\\mathbf H`.
    """
    if isinstance(F, Sum):
        a, b = F.ufl_operands
        if isinstance(a, Identity):
            return b
        if isinstance(b, Identity):
            return a
    return F - ufl.Identity(F.ufl_shape[0])


def psi_linear(F: Expr, mu: ScalarLike, lmbda: ScalarLike) -> Expr:
    """Small-strain linear-elastic energy density.

    .. math:: \\psi_{lin}(\\mathbf F) = \\mu\\,\\varepsilon:\\varepsilon
        + \\frac{\\lambda}{2}(\\operatorname{tr}\\varepsilon)^2, \\qquad
        \\varepsilon = \\operatorname{sym}(\\mathbf F - \\mathbf I)
        = \\tfrac12(\\nabla\\mathbf u + \\nabla\\mathbf u^T).

    Quadratic in :math:`\\mathbf F` (constant Hessian, see :func:`is_quadratic`). Not
    invariant under finite rotations: a rotation by :math:`\\theta` about an axis gives
    :math:`\\psi = 2(\\mu+\\lambda)(1-\\cos\\theta)^2`.

    Args:
        F: Deformation gradient (:math:`\\mathbf F - \\mathbf I` by
            :func:`displacement_gradient`).
        mu: Shear modulus :math:`\\mu`.
        lmbda: First Lame parameter :math:`\\lambda`.

    Returns:
        The scalar density (UFL expression).
    """
    eps = ufl.sym(displacement_gradient(F))
    return mu * ufl.inner(eps, eps) + 0.5 * lmbda * ufl.tr(eps) ** 2


def psi_stvk(F: Expr, mu: ScalarLike, lmbda: ScalarLike) -> Expr:
    """St. Venant--Kirchhoff energy density.

    .. math:: \\psi_{StVK}(\\mathbf F) = \\mu\\,\\mathbf E:\\mathbf E
        + \\frac{\\lambda}{2}(\\operatorname{tr}\\mathbf E)^2, \\qquad
        \\mathbf E = \\tfrac12(\\mathbf F^T\\mathbf F - \\mathbf I).

    Rotation invariant and stress free at rest, but it softens under strong compression
    and does not resist inversion (:math:`\\psi(\\mathbf 0)` is finite and the stress
    vanishes at :math:`\\mathbf F = \\mathbf 0`).

    Args:
        F: Deformation gradient.
        mu: Shear modulus :math:`\\mu`.
        lmbda: First Lame parameter :math:`\\lambda`.

    Returns:
        The scalar density (UFL expression).
    """
    Id = ufl.Identity(F.ufl_shape[0])
    E = 0.5 * (F.T * F - Id)
    return mu * ufl.inner(E, E) + 0.5 * lmbda * ufl.tr(E) ** 2


def psi_stable_neo_hookean(
    F: Expr, mu: ScalarLike, lmbda: ScalarLike, *, reparametrize: bool = True
) -> Expr:
    """Stable neo-Hookean energy density of Smith, de Goes, Kim (2018).

    Variant implemented (3-D), with :math:`I_C = \\operatorname{tr}(\\mathbf F^T\\mathbf F)`
    and :math:`J = \\det\\mathbf F`:

    .. math:: \\Psi(\\mathbf F) = \\frac{\\mu_s}{2}(I_C - 3)
        + \\frac{\\lambda_s}{2}(J - \\alpha)^2 - \\frac{\\mu_s}{2}\\log(I_C + 1)
        - \\Psi_0, \\qquad
        \\alpha = 1 + \\frac{\\mu_s}{\\lambda_s} - \\frac{\\mu_s}{4\\lambda_s}
        = 1 + \\frac{3\\mu_s}{4\\lambda_s},

    where :math:`\\Psi_0 = \\frac{\\lambda_s}{2}(1-\\alpha)^2 - \\frac{\\mu_s}{2}\\log 4`
    is the (constant) value of the paper's formula at :math:`\\mathbf F = \\mathbf I`,
    subtracted so that :math:`\\Psi(\\mathbf R) = 0` for every rotation. This choice of
    :math:`\\alpha` makes the rest state stress free,
    :math:`\\mathbf P(\\mathbf I) = \\mu_s\\mathbf I + \\lambda_s(1-\\alpha)\\mathbf I
    - \\tfrac{\\mu_s}{4}\\mathbf I = \\mathbf 0`. It is evaluated in the algebraically
    identical, cancellation-free form

    .. math:: \\Psi = \\frac{\\mu_s}{2}(I_C - 3) - \\frac{\\mu_s}{2}\\log\\frac{I_C+1}{4}
        + \\frac{\\lambda_s}{2}(J-1)^2 - \\frac{3\\mu_s}{4}(J-1),

    which needs no division by :math:`\\lambda_s`. With ``reparametrize=True`` (default)
    :math:`(\\mu_s, \\lambda_s)` = :func:`stable_neo_hookean_lame` ``(mu, lmbda)``
    (:math:`\\mu_s = \\tfrac43\\mu`, :math:`\\lambda_s = \\lambda + \\tfrac56\\mu`), so that
    :math:`\\Psi(\\mathbf I + \\epsilon\\mathbf G) = \\psi_{lin}(\\epsilon\\mathbf G)
    + O(\\epsilon^3)` with the *given* :math:`(\\mu, \\lambda)`; with ``False`` the
    arguments are used as :math:`(\\mu_s, \\lambda_s)` directly.

    The density is a polynomial in :math:`\\mathbf F` plus :math:`\\log(I_C+1)` with
    :math:`I_C + 1 \\ge 1`; it is therefore finite and :math:`C^\\infty` for all
    :math:`\\mathbf F`, including degenerate (:math:`J = 0`) and inverted (:math:`J < 0`)
    elements, where the volume term keeps pushing towards :math:`J = \\alpha > 0`.

    Args:
        F: Deformation gradient.
        mu: Shear modulus (linear-elastic :math:`\\mu`, or :math:`\\mu_s` if not
            reparametrised).
        lmbda: First Lame parameter (linear-elastic :math:`\\lambda`, or
            :math:`\\lambda_s`).
        reparametrize: Apply the Lame reparametrisation of Smith et al.

    Returns:
        The scalar density (UFL expression).
    """
    mu_s, lmbda_s = stable_neo_hookean_lame(mu, lmbda) if reparametrize else (mu, lmbda)
    I_C = ufl.inner(F, F)
    Jm1 = ufl.det(F) - 1.0
    return (
        0.5 * mu_s * (I_C - 3.0)
        - 0.5 * mu_s * ufl.ln((I_C + 1.0) / 4.0)
        + 0.5 * lmbda_s * Jm1**2
        - 0.75 * mu_s * Jm1
    )


#: An energy density :math:`\\psi(\\mathbf F, \\mu, \\lambda)` of the deformation gradient.
Density = Callable[[Expr, ScalarLike, ScalarLike], Expr]

#: The material registry: name -> density :math:`\\psi(\\mathbf F, \\mu, \\lambda)`. A name
#: whose density is registered under an earlier name is an alias (``"snh"``).
MODELS: dict[str, Density] = {
    "stable_neo_hookean": psi_stable_neo_hookean,
    "linear": psi_linear,
    "stvk": psi_stvk,
}
MODELS["snh"] = MODELS["stable_neo_hookean"]


def model_names() -> tuple[str, ...]:
    """Canonical names of :data:`MODELS` in registration order (aliases excluded)."""
    seen: set[int] = set()
    names = []
    for name, psi in MODELS.items():
        if id(psi) not in seen:
            seen.add(id(psi))
            names.append(name)
    return tuple(names)


def density(model: str) -> Density:
    """The registered density of a model.

    Args:
        model: A name (or alias) in :data:`MODELS`.

    Raises:
        ValueError: Unknown model.
    """
    try:
        return MODELS[model]
    except KeyError:
        msg = f"unknown elastic model {model!r}; choose from {sorted(MODELS)}"
        raise ValueError(msg) from None


def is_quadratic(model: str) -> bool:
    """Whether a model's density is quadratic in :math:`\\mathbf F` (constant Jacobian).

    Decided symbolically: :math:`\\partial^3\\psi/\\partial\\mathbf F^3` simplifies to zero
    in UFL. A density for which UFL does not show it counts as not quadratic (correct, only
    slower where the caller exploits a constant Jacobian).

    Args:
        model: A name (or alias) in :data:`MODELS`.
    """
    return _third_derivative_vanishes(density(model))


@functools.cache
def _third_derivative_vanishes(psi: Density) -> bool:
    element = basix.ufl.element("Lagrange", "tetrahedron", 1, shape=(3,))
    mesh = ufl.Mesh(element)
    F = ufl.variable(deformation_gradient(ufl.Coefficient(ufl.FunctionSpace(mesh, element))))
    d3 = ufl.diff(ufl.diff(ufl.diff(psi(F, ufl.Constant(mesh), ufl.Constant(mesh)), F), F), F)
    return isinstance(apply_derivatives(apply_algebra_lowering(d3)), Zero)


def _cell_measure(u: Expr, quadrature_degree: int | None, dx: ufl.Measure | None) -> ufl.Measure:
    if dx is None:
        dx = ufl.Measure("dx", domain=ufl.domain.extract_unique_domain(u))
    if quadrature_degree is None:
        return dx
    return dx(metadata={"quadrature_degree": quadrature_degree})


# ---------------------------------------------------------------------------------------
# Forms
# ---------------------------------------------------------------------------------------
def elastic_energy(
    u: Expr,
    mu: ScalarLike,
    lmbda: ScalarLike,
    model: str = "stable_neo_hookean",
    *,
    quadrature_degree: int | None = 0,
    dx: ufl.Measure | None = None,
) -> ufl.Form:
    """Internal elastic energy :math:`W_i = \\int_\\Omega \\psi\\,dX`.

    Args:
        u: Displacement Function (the unknown).
        mu: Shear modulus (Constant or float).
        lmbda: First Lame parameter (Constant or float).
        model: A name of :data:`MODELS`: ``"linear"``, ``"stvk"``,
            ``"stable_neo_hookean"`` (alias ``"snh"``) or any registered model.
        quadrature_degree: Quadrature degree; 0 is exact for P1 on affine tetrahedra
            (F is cell-wise constant). ``None``: let UFL estimate.
        dx: Cell measure to use (e.g. with ``subdomain_data`` for per-region materials);
            default ``dx`` over the domain of ``u``.

    Returns:
        A rank-0 UFL form.
    """
    psi = density(model)(deformation_gradient(u), mu, lmbda)
    return psi * _cell_measure(u, quadrature_degree, dx)


def residual(energy: ufl.Form, u: ufl.Coefficient, v: ufl.Argument | None = None) -> ufl.Form:
    """Residual (first variation) :math:`R(\\mathbf u;\\mathbf v) = D\\Pi[\\mathbf u]\\,\\mathbf v`.

    Works for any energy (sums of elastic, control, inertia, contact energies).

    Args:
        energy: Rank-0 form :math:`\\Pi(\\mathbf u)`.
        u: The Coefficient to differentiate with respect to.
        v: Test function; default ``ufl.TestFunction`` of the space of ``u``.

    Returns:
        A rank-1 form (linear in ``v``).
    """
    if v is None:
        v = ufl.TestFunction(u.ufl_function_space())
    return ufl.derivative(energy, u, v)


def jacobian(res: ufl.Form, u: ufl.Coefficient, du: ufl.Argument | None = None) -> ufl.Form:
    """Jacobian (Hessian of the energy) :math:`D R[\\mathbf u]\\,\\delta\\mathbf u`.

    Args:
        res: Rank-1 residual form.
        u: The Coefficient to differentiate with respect to.
        du: Trial function; default ``ufl.TrialFunction`` of the space of ``u``.

    Returns:
        A rank-2 form (symmetric when ``res`` derives from an energy).
    """
    if du is None:
        du = ufl.TrialFunction(u.ufl_function_space())
    return ufl.derivative(res, u, du)


def elastic_residual(
    u: ufl.Coefficient,
    mu: ScalarLike,
    lmbda: ScalarLike,
    model: str = "stable_neo_hookean",
    *,
    quadrature_degree: int | None = 0,
    dx: ufl.Measure | None = None,
) -> ufl.Form:
    """Residual of :func:`elastic_energy`, :math:`\\int \\mathbf P(\\mathbf F):\\nabla\\mathbf v`.

    Args:
        u: Displacement Function.
        mu: Shear modulus.
        lmbda: First Lame parameter.
        model: See :func:`elastic_energy`.
        quadrature_degree: See :func:`elastic_energy`.
        dx: See :func:`elastic_energy`.

    Returns:
        A rank-1 form.
    """
    energy = elastic_energy(u, mu, lmbda, model, quadrature_degree=quadrature_degree, dx=dx)
    return residual(energy, u)


def elastic_jacobian(
    u: ufl.Coefficient,
    mu: ScalarLike,
    lmbda: ScalarLike,
    model: str = "stable_neo_hookean",
    *,
    quadrature_degree: int | None = 0,
    dx: ufl.Measure | None = None,
) -> ufl.Form:
    """Jacobian (tangent stiffness) of :func:`elastic_energy`.

    Args:
        u: Displacement Function.
        mu: Shear modulus.
        lmbda: First Lame parameter.
        model: See :func:`elastic_energy`.
        quadrature_degree: See :func:`elastic_energy`.
        dx: See :func:`elastic_energy`.

    Returns:
        A rank-2 form.
    """
    res = elastic_residual(u, mu, lmbda, model, quadrature_degree=quadrature_degree, dx=dx)
    return jacobian(res, u)


def first_piola_kirchhoff(
    u: Expr, mu: ScalarLike, lmbda: ScalarLike, model: str = "stable_neo_hookean"
) -> Expr:
    """First Piola--Kirchhoff stress :math:`\\mathbf P = \\partial\\psi/\\partial\\mathbf F`.

    For ``"linear"`` this is the Cauchy stress
    :math:`\\sigma = 2\\mu\\varepsilon + \\lambda\\operatorname{tr}(\\varepsilon)\\mathbf I`.
    Useful for post-processing (interpolate into a DG0 tensor space).

    Args:
        u: Displacement.
        mu: Shear modulus.
        lmbda: First Lame parameter.
        model: See :func:`elastic_energy`.

    Returns:
        A rank-2 UFL tensor expression.
    """
    H = ufl.variable(ufl.grad(u))  # dpsi/dF = dpsi/dH for F = I + H
    return ufl.diff(density(model)(ufl.Identity(u.ufl_shape[0]) + H, mu, lmbda), H)


# ---------------------------------------------------------------------------------------
# Stand-alone section for ``ffcx forms/elasticity.py`` (generic P1 vector tetrahedra).
# ---------------------------------------------------------------------------------------
_p1 = basix.ufl.element("Lagrange", "tetrahedron", 1, shape=(3,))
_mesh = ufl.Mesh(basix.ufl.element("Lagrange", "tetrahedron", 1, shape=(3,)))
_V = ufl.FunctionSpace(_mesh, _p1)
_u = ufl.Coefficient(_V)
_mu = ufl.Constant(_mesh)
_lmbda = ufl.Constant(_mesh)
_R_snh = elastic_residual(_u, _mu, _lmbda, "stable_neo_hookean")
_J_snh = jacobian(_R_snh, _u)
_R_lin = elastic_residual(_u, _mu, _lmbda, "linear")
_J_lin = jacobian(_R_lin, _u)
forms = [_R_snh, _J_snh, _R_lin, _J_lin]
