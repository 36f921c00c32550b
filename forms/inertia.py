"""Backward-Euler incremental potential: inertia, gravity and user drag forces.

One implicit (backward) Euler step of :math:`\\mathbf M\\ddot{\\mathbf x} + \\nabla W
= \\mathbf f_{ext}` (Zhu, Li, Wang, eq. (1)) with step :math:`h` is the minimisation of

.. math:: E(\\mathbf x) = \\frac{1}{2h^2}\\|\\mathbf x - \\mathbf x_n
    - h\\mathbf v_n\\|_{\\mathbf M}^2 + W(\\mathbf x) - \\Pi_{ext}(\\mathbf x),
    \\qquad \\mathbf v_{n+1} = (\\mathbf x_{n+1} - \\mathbf x_n)/h .

Written in the displacement :math:`\\mathbf u` (:math:`\\mathbf x = \\mathbf X +
\\mathbf u`, so :math:`\\mathbf x - \\mathbf x_n = \\mathbf u - \\mathbf u_n`) the inertia
term is :math:`\\int_\\Omega \\frac{\\rho}{2h^2}|\\mathbf u - \\mathbf u_n -
h\\mathbf v_n|^2\\,dX` (:func:`inertia_energy`). External forces enter as potentials
whose negative gradient is the force: gravity :math:`-\\int\\rho\\,\\mathbf g\\cdot
\\mathbf u` (:func:`gravity_energy`) and user drag forces on a region
(:func:`body_force_energy`, :func:`traction_energy`).

Drag time window: the drag potentials carry a ``scale`` factor, meant to be a
``dolfinx.fem.Constant`` that the *caller* sets to 1 while the drag is active
(:math:`t_0 \\le t < t_1`) and to 0 otherwise, so the compiled form never changes.

Quadrature: the inertia term is quadratic in P1 fields, so degree 2 is exact (consistent
mass matrix); ``lumped=True`` uses the vertex rule (degree 1), i.e. the row-sum lumped
mass matrix. Gravity with constant :math:`\\rho, \\mathbf g` is linear (degree 1 would be
exact) and the drag terms are exact at degree 2 for a P1 indicator or force density; all
default to degree 2 because of the FFCx caveat below.

FFCx 0.11 caveat (found while testing this module): inside *one* compiled form, FFCx 0.11
keeps the values it computes for a one-point rule (degree 0 or 1 on simplices) in a scope
shared by all quadrature loops of that kernel, so a term at another degree that evaluates
the same coefficient quantity (here the value of :math:`\\mathbf u`) may silently reuse
the one-point (centroid) value. E.g. ``inertia(degree 2) + gravity(degree 1)`` summed into
one form gives a wrong energy. Therefore every term here that evaluates :math:`\\mathbf u`
itself uses degree 2; the elastic/control terms use degree 0 but only involve
:math:`\\nabla\\mathbf u`, which is cell-wise constant for P1, so mixing them is safe.
With custom degrees, do not put a term of degree <= 1 that evaluates ``u`` into a sum with
other degrees (assemble it as a separate form instead).

This file imports only :mod:`ufl` and :mod:`basix.ufl` and compiles stand-alone with
``ffcx forms/inertia.py``.
"""

import basix.ufl
import ufl
from ufl.core.expr import Expr

#: A parameter: a number or a UFL scalar expression (e.g. a Constant).
ScalarLike = Expr | float

__all__ = [
    "body_force_energy",
    "gravity_energy",
    "inertia_energy",
    "patch_indicator",
    "traction_energy",
    "velocity_update",
]


def _measure(
    integral_type: str,
    u: Expr,
    quadrature_degree: int | None,
    *,
    lumped: bool = False,
    subdomain_data: object | None = None,
    subdomain_id: int | tuple[int, ...] | None = None,
) -> ufl.Measure:
    metadata: dict = {}
    if lumped:
        metadata = {"quadrature_rule": "vertex", "quadrature_degree": 1}
    elif quadrature_degree is not None:
        metadata = {"quadrature_degree": quadrature_degree}
    measure = ufl.Measure(
        integral_type,
        domain=ufl.domain.extract_unique_domain(u),
        subdomain_data=subdomain_data,
        metadata=metadata,
    )
    return measure if subdomain_id is None else measure(subdomain_id)


def inertia_energy(
    u: Expr,
    u_n: Expr,
    v_n: Expr,
    rho: ScalarLike,
    dt: ScalarLike,
    *,
    quadrature_degree: int | None = 2,
    lumped: bool = False,
) -> ufl.Form:
    """Inertia part of the backward-Euler incremental potential.

    .. math:: \\Pi_M(\\mathbf u) = \\int_\\Omega \\frac{\\rho}{2h^2}
        |\\mathbf u - \\tilde{\\mathbf u}|^2\\,dX .

    Here :math:`\\tilde{\\mathbf u} = \\mathbf u_n + h\\mathbf v_n` is the inertial
    prediction. Its Hessian is :math:`\\mathbf M/h^2`.

    Args:
        u: Displacement Function at :math:`t_{n+1}` (the unknown).
        u_n: Displacement at :math:`t_n`.
        v_n: Velocity at :math:`t_n`.
        rho: Mass density (Constant, or a Function for heterogeneous bodies; then raise
            the degree by that Function's degree).
        dt: Time step :math:`h` (Constant).
        quadrature_degree: Degree (2 is exact for P1, i.e. the consistent mass).
        lumped: Use the vertex quadrature rule (lumped mass; ignores
            ``quadrature_degree``).

    Returns:
        A rank-0 UFL form.
    """
    r = u - u_n - dt * v_n
    dx = _measure("dx", u, quadrature_degree, lumped=lumped)
    return rho / (2.0 * dt**2) * ufl.dot(r, r) * dx


def velocity_update(u: Expr, u_n: Expr, dt: ScalarLike) -> Expr:
    """Backward-Euler velocity :math:`\\mathbf v_{n+1} = (\\mathbf u_{n+1} - \\mathbf u_n)/h`.

    Args:
        u: Converged displacement at :math:`t_{n+1}`.
        u_n: Displacement at :math:`t_n`.
        dt: Time step :math:`h`.

    Returns:
        A UFL vector expression (e.g. for ``dolfinx.fem.Expression`` / interpolation;
        for P1 a plain nodal ``(u.x - u_n.x)/h`` is identical).
    """
    return (u - u_n) / dt


def gravity_energy(
    u: Expr,
    rho: ScalarLike,
    g: Expr,
    *,
    quadrature_degree: int | None = 2,
    lumped: bool = False,
) -> ufl.Form:
    """Gravity potential :math:`-\\int_\\Omega\\rho\\,\\mathbf g\\cdot\\mathbf u\\,dX`.

    Its negative gradient is the nodal weight :math:`\\int\\rho\\,\\mathbf g\\cdot
    \\mathbf v`. (Measured from the rest configuration, i.e. it omits the constant
    :math:`-\\int\\rho\\,\\mathbf g\\cdot\\mathbf X`.)

    Args:
        u: Displacement Function.
        rho: Mass density.
        g: Gravitational acceleration, a vector Constant such as ``(0, 0, -9.81)``.
        quadrature_degree: Degree (1 is already exact for constant ``rho``, ``g`` and P1
            ``u``; the default 2 avoids the FFCx one-point-rule caveat of this module).
        lumped: Use the vertex rule (same result for P1 with constant ``rho``).

    Returns:
        A rank-0 UFL form.
    """
    dx = _measure("dx", u, quadrature_degree, lumped=lumped)
    return -rho * ufl.dot(g, u) * dx


def body_force_energy(
    u: Expr,
    force: Expr,
    *,
    scale: ScalarLike = 1.0,
    indicator: Expr | None = None,
    subdomain_data: object | None = None,
    subdomain_id: int | tuple[int, ...] | None = None,
    quadrature_degree: int | None = 2,
) -> ufl.Form:
    """User drag as a (dead) body force on a region.

    .. math:: \\Pi_f(\\mathbf u) = -s\\int_{\\omega}\\chi\\,\\mathbf f\\cdot\\mathbf u\\,dX .

    The region :math:`\\omega` is given either by cell tags (``subdomain_data`` = a
    ``dolfinx.mesh.MeshTags`` of cells, ``subdomain_id`` = tag value(s)) or by an
    indicator/weight Function :math:`\\chi` (``indicator``; e.g. DG0 0/1 or a P1
    fall-off), or both; with neither it acts on the whole body.

    Args:
        u: Displacement Function.
        force: Force density per unit rest volume :math:`\\mathbf f` (vector Constant or
            Function).
        scale: Time-window switch :math:`s` -- a Constant the caller sets to 1 inside the
            drag window and 0 outside (may also ramp).
        indicator: Optional scalar weight :math:`\\chi`.
        subdomain_data: Cell MeshTags marking the region.
        subdomain_id: Tag value(s) of the region in ``subdomain_data``.
        quadrature_degree: Degree (2 is exact for P1 ``u`` and a P1 ``indicator``).

    Returns:
        A rank-0 UFL form.
    """
    dx = _measure(
        "dx", u, quadrature_degree, subdomain_data=subdomain_data, subdomain_id=subdomain_id
    )
    density = ufl.dot(force, u) if indicator is None else indicator * ufl.dot(force, u)
    return -scale * density * dx


def patch_indicator(indicator: Expr, tol: float = 1e-9) -> Expr:
    """1 on the boundary facets whose vertices all have the P1 ``indicator`` 1, else 0.

    A P1 indicator of selected vertices is below 1 inside every facet that has an
    unselected vertex, so at the (interior) facet quadrature points this is exactly the
    patch of fully selected facets: a traction on it integrates to traction times the
    patch's area.

    Args:
        indicator: Scalar P1 Function, 1 at the selected vertices, 0 elsewhere.
        tol: How far below 1 still counts as 1.

    Returns:
        A scalar UFL expression (use it as the ``indicator`` of :func:`traction_energy`).
    """
    return ufl.conditional(ufl.gt(indicator, 1.0 - tol), 1.0, 0.0)


def traction_energy(
    u: Expr,
    traction: Expr,
    *,
    scale: ScalarLike = 1.0,
    indicator: Expr | None = None,
    subdomain_data: object | None = None,
    subdomain_id: int | tuple[int, ...] | None = None,
    quadrature_degree: int | None = 2,
) -> ufl.Form:
    """User drag as a (dead) surface traction on a boundary patch.

    .. math:: \\Pi_t(\\mathbf u) = -s\\int_{\\gamma}\\chi\\,\\mathbf t\\cdot\\mathbf u\\,dA .

    Integrated over exterior facets (``ds``) of the rest configuration. The patch
    :math:`\\gamma` is given by facet tags (``subdomain_data`` = facet MeshTags,
    ``subdomain_id``) and/or an indicator Function; the time window by ``scale`` as in
    :func:`body_force_energy`.

    Args:
        u: Displacement Function.
        traction: Traction per unit rest area :math:`\\mathbf t` (vector Constant or
            Function).
        scale: Time-window switch (Constant set to 0/1 by the caller).
        indicator: Optional scalar weight :math:`\\chi` on the boundary.
        subdomain_data: Facet MeshTags marking the patch.
        subdomain_id: Tag value(s) of the patch.
        quadrature_degree: Degree (2 is exact for P1 ``u`` and a P1 ``indicator``).

    Returns:
        A rank-0 UFL form.
    """
    ds = _measure(
        "ds", u, quadrature_degree, subdomain_data=subdomain_data, subdomain_id=subdomain_id
    )
    density = ufl.dot(traction, u) if indicator is None else indicator * ufl.dot(traction, u)
    return -scale * density * ds


# ---------------------------------------------------------------------------------------
# Stand-alone section for ``ffcx forms/inertia.py`` (generic P1 vector tetrahedra).
# ---------------------------------------------------------------------------------------
_p1 = basix.ufl.element("Lagrange", "tetrahedron", 1, shape=(3,))
_mesh = ufl.Mesh(basix.ufl.element("Lagrange", "tetrahedron", 1, shape=(3,)))
_V = ufl.FunctionSpace(_mesh, _p1)
_u, _u_n, _v_n = ufl.Coefficient(_V), ufl.Coefficient(_V), ufl.Coefficient(_V)
_rho, _dt, _scale = ufl.Constant(_mesh), ufl.Constant(_mesh), ufl.Constant(_mesh)
_g, _f = ufl.Constant(_mesh, shape=(3,)), ufl.Constant(_mesh, shape=(3,))
_Pi = (
    inertia_energy(_u, _u_n, _v_n, _rho, _dt)
    + gravity_energy(_u, _rho, _g)
    + body_force_energy(_u, _f, scale=_scale)
    + traction_energy(_u, _f, scale=_scale)
)
_R = ufl.derivative(_Pi, _u, ufl.TestFunction(_V))
_J = ufl.derivative(_R, _u, ufl.TrialFunction(_V))
_M_lumped = ufl.derivative(
    ufl.derivative(inertia_energy(_u, _u_n, _v_n, _rho, _dt, lumped=True), _u), _u
)
forms = [_R, _J, _M_lumped]
