"""Smooth penalty contact (frictionless) and an optional lagged, smoothed Coulomb friction.

Contact is modelled as a *surface penalty energy* integrated over the exterior boundary
of the rest configuration (``ds``), evaluated at the deformed position
:math:`\\mathbf x = \\mathbf X + \\mathbf u` of each boundary quadrature point:

.. math:: \\Pi_c(\\mathbf u) = \\int_{\\partial\\Omega} \\phi_\\kappa(g(\\mathbf x))\\,dA,
    \\qquad p = \\max(0, -g) \\ \\text{(penetration)},

with gap functions (positive = separated)

* plane / ground / wall, unit normal :math:`\\mathbf n` pointing into the free side:
  :math:`g = \\mathbf n\\cdot\\mathbf x - d` (constraint :math:`\\mathbf n\\cdot\\mathbf x
  \\ge d`; ``normal`` is normalised internally), see :func:`plane_gap`;
* kinematic sphere (centre :math:`\\mathbf c`, radius :math:`r`, both Constants moved by
  the caller): :math:`g = |\\mathbf x - \\mathbf c| - r`, see :func:`sphere_gap`;
* kinematic torus (centre :math:`\\mathbf c`, unit axis :math:`\\mathbf a`, major radius
  :math:`R`, minor radius :math:`r`): with :math:`\\mathbf d = \\mathbf x - \\mathbf c`,
  :math:`d_\\parallel = \\mathbf a\\cdot\\mathbf d`, :math:`\\mathbf d_\\perp = \\mathbf d -
  d_\\parallel\\mathbf a`: :math:`g = \\sqrt{(|\\mathbf d_\\perp| - R)^2 + d_\\parallel^2} - r`,
  see :func:`torus_gap`;
* kinematic oriented box (centre :math:`\\mathbf c`, rotation :math:`\\mathbf Q` from the
  box frame to the world, half-extents :math:`\\mathbf b`): the exact signed distance
  :math:`g = |\\max(\\mathbf q, 0)| + \\min(\\max_k q_k, 0)` with
  :math:`\\mathbf q = |\\mathbf Q^T(\\mathbf x - \\mathbf c)| - \\mathbf b` (componentwise),
  see :func:`box_gap`.

Norms that vanish somewhere (the torus axis, the box's inside) are taken through
:func:`_safe_norm`, whose derivative is finite everywhere (zero where the norm is zero), so
no NaN reaches the assembled forms.

Penalty :math:`\\phi_\\kappa` (:func:`penalty_density`):

* quadratic (default, ``smoothing_width=None``): :math:`\\phi = \\frac{\\kappa}{2}p^2`;
  :math:`C^1` (pressure :math:`\\kappa p` continuous, its derivative jumps at
  :math:`p=0`);
* :math:`C^2` (``smoothing_width`` :math:`\\epsilon > 0`):
  :math:`\\phi = \\frac{\\kappa}{6\\epsilon}p^3` for :math:`p < \\epsilon`,
  :math:`\\frac{\\kappa}{2}(p^2 - \\epsilon p + \\epsilon^2/3)` beyond; pressure
  :math:`\\kappa p^2/(2\\epsilon)` resp. :math:`\\kappa(p - \\epsilon/2)`.

Units and tolerance: :math:`\\kappa` is a pressure per unit penetration (Pa/m). The
contact pressure is :math:`\\kappa p`, so a body resting on the ground balances its
weight with :math:`\\kappa\\,\\delta\\,A_c = m g`; for a column of height :math:`H` on its
base, :math:`\\delta = \\rho g H/\\kappa` (plus :math:`\\epsilon/2` for the :math:`C^2`
penalty). To keep the static penetration below :math:`\\delta_{tol}` choose
:math:`\\kappa \\ge \\rho g H/\\delta_{tol}`; an impact at speed :math:`v` penetrates
about :math:`v\\sqrt{m/(\\kappa A_c)}` (kinetic energy = penalty energy). Stiffer
:math:`\\kappa` means smaller penetration but a worse-conditioned Newton system.

Quadrature: the penetration is only piecewise smooth on a facet that the contact front
crosses, so no rule is exact there; the default degree 2 is exact for facets fully in
contact (P1 ``u``, quadratic penalty). ``vertex_quadrature=True`` uses the facet-vertex
rule, i.e. a node-based (lumped) penalty with weight area/3 per facet vertex, which
resolves the contact front at the nodes.
Do not lower the degree to 0 or 1 (one-point facet rule) for a term that is summed with
other facet terms into one form: FFCx 0.11 may then reuse the one-point value of
:math:`\\mathbf u` in the other quadrature loops (see :mod:`fem_lb.forms.inertia`).

Friction (:func:`plane_friction_energy`, plane/ground only): lagged normal pressure
:math:`\\lambda_n = \\phi'_\\kappa(p(\\mathbf u_{lag}))` (``u_lag`` is a Function, e.g.
:math:`\\mathbf u_n` or the previous Newton/fixed-point iterate; it is not
differentiated) and a smoothed Coulomb dissipation potential in the tangential slip
increment :math:`\\mathbf s = (\\mathbf I - \\mathbf n\\otimes\\mathbf n)(\\mathbf u -
\\mathbf u_n)`:

.. math:: D(\\mathbf u) = \\mu_f\\int_{\\partial\\Omega}\\lambda_n\\left(
    \\sqrt{|\\mathbf s|^2 + \\epsilon_s^2} - \\epsilon_s\\right)dA .

Its force :math:`-\\mu_f\\lambda_n\\mathbf s/\\sqrt{|\\mathbf s|^2+\\epsilon_s^2}` never
exceeds the Coulomb bound :math:`\\mu_f\\lambda_n`; for :math:`|\\mathbf s| \\ll
\\epsilon_s` it is a tangential spring (approximate sticking). Take
:math:`\\epsilon_s = \\epsilon_v h` with a slip-velocity tolerance :math:`\\epsilon_v`.
Friction with the sphere is not provided.

This file imports only :mod:`ufl` and :mod:`basix.ufl` and compiles stand-alone with
``ffcx forms/contact.py``.
"""

import basix.ufl
import ufl
from ufl.core.expr import Expr

#: A parameter: a number or a UFL scalar expression (e.g. a Constant).
ScalarLike = Expr | float

__all__ = [
    "ground_contact_energy",
    "penalty_density",
    "penalty_pressure",
    "plane_contact_energy",
    "plane_friction_energy",
    "plane_gap",
    "sphere_contact_energy",
    "sphere_gap",
    "torus_contact_energy",
    "torus_gap",
    "box_contact_energy",
    "box_gap",
]


def _position(u: Expr) -> Expr:
    """Deformed position :math:`\\mathbf x = \\mathbf X + \\mathbf u`."""
    return ufl.SpatialCoordinate(ufl.domain.extract_unique_domain(u)) + u


def _unit(n: Expr) -> Expr:
    return n / ufl.sqrt(ufl.dot(n, n))


def _safe_norm(v: Expr) -> Expr:
    """:math:`|\\mathbf v|` with a finite derivative where :math:`\\mathbf v = 0` (there: 0)."""
    s = ufl.dot(v, v)
    positive = ufl.gt(s, 0.0)
    return ufl.conditional(positive, ufl.sqrt(ufl.conditional(positive, s, 1.0)), 0.0)


def plane_gap(u: Expr, normal: Expr, offset: ScalarLike) -> Expr:
    """Signed distance to the plane.

    .. math:: g = \\hat{\\mathbf n}\\cdot(\\mathbf X + \\mathbf u) - d .

    Args:
        u: Displacement.
        normal: Plane normal :math:`\\mathbf n` (vector Constant, normalised here),
            pointing into the admissible half-space.
        offset: Plane offset :math:`d` along :math:`\\hat{\\mathbf n}` (Constant).

    Returns:
        Scalar UFL expression, positive when separated.
    """
    return ufl.dot(_unit(normal), _position(u)) - offset


def sphere_gap(u: Expr, center: Expr, radius: ScalarLike) -> Expr:
    """Signed distance to a sphere obstacle.

    .. math:: g = |\\mathbf X + \\mathbf u - \\mathbf c| - r .

    Not differentiable at :math:`\\mathbf x = \\mathbf c` (a point penetrated by the full
    radius, which a sensible penalty never lets happen).

    Args:
        u: Displacement.
        center: Sphere centre :math:`\\mathbf c` (vector Constant).
        radius: Sphere radius :math:`r` (Constant).

    Returns:
        Scalar UFL expression, positive outside the sphere.
    """
    d = _position(u) - center
    return ufl.sqrt(ufl.dot(d, d)) - radius


def torus_gap(
    u: Expr, center: Expr, axis: Expr, major_radius: ScalarLike, minor_radius: ScalarLike
) -> Expr:
    """Signed distance to a solid torus (a ring, e.g. a hoop to fly through).

    .. math:: g = \\sqrt{(|\\mathbf d_\\perp| - R)^2 + d_\\parallel^2} - r, \\qquad
        \\mathbf d = \\mathbf X + \\mathbf u - \\mathbf c,\\ d_\\parallel = \\hat{\\mathbf a}
        \\cdot\\mathbf d,\\ \\mathbf d_\\perp = \\mathbf d - d_\\parallel\\hat{\\mathbf a} .

    Args:
        u: Displacement.
        center: Torus centre :math:`\\mathbf c` (vector Constant).
        axis: Symmetry axis :math:`\\mathbf a` (vector Constant, normalised here).
        major_radius: :math:`R`, centre to the tube's core circle (Constant).
        minor_radius: :math:`r < R`, the tube's radius (Constant).

    Returns:
        Scalar UFL expression, positive outside the tube.
    """
    a = _unit(axis)
    d = _position(u) - center
    along = ufl.dot(a, d)
    ring = ufl.as_vector([_safe_norm(d - along * a) - major_radius, along])
    return _safe_norm(ring) - minor_radius


def box_gap(u: Expr, center: Expr, rotation: Expr, half_extents: Expr) -> Expr:
    """Exact signed distance to an oriented box (e.g. a crushing plate).

    .. math:: g = |\\max(\\mathbf q, 0)| + \\min(\\max_k q_k, 0), \\qquad
        \\mathbf q = |\\mathbf Q^T(\\mathbf X + \\mathbf u - \\mathbf c)| - \\mathbf b .

    Args:
        u: Displacement.
        center: Box centre :math:`\\mathbf c` (vector Constant).
        rotation: :math:`\\mathbf Q`, box frame to world (3x3 Constant, orthogonal).
        half_extents: :math:`\\mathbf b > 0` (vector Constant).

    Returns:
        Scalar UFL expression, positive outside the box, minus the depth inside.
    """
    local = ufl.dot(ufl.transpose(rotation), _position(u) - center)
    q = [abs(local[k]) - half_extents[k] for k in range(3)]
    outside = _safe_norm(ufl.as_vector([ufl.max_value(qk, 0.0) for qk in q]))
    deepest = ufl.max_value(q[0], ufl.max_value(q[1], q[2]))
    return outside + ufl.min_value(deepest, 0.0)


def penalty_density(
    gap: Expr, kappa: ScalarLike, smoothing_width: ScalarLike | None = None
) -> Expr:
    """Penalty energy per unit area :math:`\\phi_\\kappa(g)`.

    Args:
        gap: Gap :math:`g` (positive = separated).
        kappa: Penalty stiffness :math:`\\kappa` (pressure per penetration, Pa/m).
        smoothing_width: ``None`` for :math:`\\frac{\\kappa}{2}\\max(0,-g)^2` (C1);
            :math:`\\epsilon > 0` for the C2 cubic-quadratic penalty (module docstring).

    Returns:
        Scalar UFL expression.
    """
    p = ufl.max_value(-gap, 0.0)
    if smoothing_width is None:
        return 0.5 * kappa * p**2
    eps = smoothing_width
    return ufl.conditional(
        ufl.lt(p, eps),
        kappa * p**3 / (6.0 * eps),
        0.5 * kappa * (p**2 - eps * p + eps**2 / 3.0),
    )


def penalty_pressure(
    gap: Expr, kappa: ScalarLike, smoothing_width: ScalarLike | None = None
) -> Expr:
    """Contact pressure :math:`\\lambda_n = -\\partial\\phi_\\kappa/\\partial g \\ge 0`.

    Args:
        gap: Gap :math:`g`.
        kappa: Penalty stiffness.
        smoothing_width: As in :func:`penalty_density`.

    Returns:
        Scalar UFL expression (:math:`\\kappa p`, or the smoothed version).
    """
    p = ufl.max_value(-gap, 0.0)
    if smoothing_width is None:
        return kappa * p
    eps = smoothing_width
    return ufl.conditional(ufl.lt(p, eps), kappa * p**2 / (2.0 * eps), kappa * (p - eps / 2.0))


def _facet_measure(
    u: Expr,
    quadrature_degree: int | None,
    vertex_quadrature: bool,
    subdomain_data: object | None,
    subdomain_id: int | tuple[int, ...] | None,
) -> ufl.Measure:
    if vertex_quadrature:
        metadata: dict = {"quadrature_rule": "vertex", "quadrature_degree": 1}
    elif quadrature_degree is None:
        metadata = {}
    else:
        metadata = {"quadrature_degree": quadrature_degree}
    ds = ufl.Measure(
        "ds",
        domain=ufl.domain.extract_unique_domain(u),
        subdomain_data=subdomain_data,
        metadata=metadata,
    )
    return ds if subdomain_id is None else ds(subdomain_id)


def plane_contact_energy(
    u: Expr,
    normal: Expr,
    offset: ScalarLike,
    kappa: ScalarLike,
    *,
    smoothing_width: ScalarLike | None = None,
    quadrature_degree: int | None = 2,
    vertex_quadrature: bool = False,
    subdomain_data: object | None = None,
    subdomain_id: int | tuple[int, ...] | None = None,
) -> ufl.Form:
    """Frictionless penalty contact with a plane (ground or wall).

    Constraint :math:`\\hat{\\mathbf n}\\cdot\\mathbf x \\ge d`.

    Args:
        u: Displacement Function.
        normal: Plane normal (vector Constant), pointing into the free side.
        offset: Plane offset :math:`d` (Constant).
        kappa: Penalty stiffness :math:`\\kappa` (Constant, Pa/m).
        smoothing_width: ``None`` (quadratic) or :math:`\\epsilon` (C2 penalty).
        quadrature_degree: Facet quadrature degree (default 2).
        vertex_quadrature: Node-based (lumped) penalty via the facet-vertex rule.
        subdomain_data: Optional facet MeshTags restricting the candidate surface.
        subdomain_id: Tag value(s) in ``subdomain_data``.

    Returns:
        A rank-0 UFL form :math:`\\int_{\\partial\\Omega}\\phi_\\kappa(g)\\,dA`.
    """
    ds = _facet_measure(u, quadrature_degree, vertex_quadrature, subdomain_data, subdomain_id)
    return penalty_density(plane_gap(u, normal, offset), kappa, smoothing_width) * ds


def ground_contact_energy(
    u: Expr,
    height: ScalarLike,
    kappa: ScalarLike,
    **kwargs,
) -> ufl.Form:
    """Ground plane :math:`x_{d} \\ge` ``height`` (last coordinate axis is "up").

    Shorthand for :func:`plane_contact_energy` with :math:`\\mathbf n = \\mathbf e_d`.

    Args:
        u: Displacement Function.
        height: Ground height (Constant).
        kappa: Penalty stiffness (Constant).
        **kwargs: Forwarded to :func:`plane_contact_energy`.

    Returns:
        A rank-0 UFL form.
    """
    dim = u.ufl_shape[0]
    up = ufl.as_vector([0.0] * (dim - 1) + [1.0])
    return plane_contact_energy(u, up, height, kappa, **kwargs)


def sphere_contact_energy(
    u: Expr,
    center: Expr,
    radius: ScalarLike,
    kappa: ScalarLike,
    *,
    smoothing_width: ScalarLike | None = None,
    quadrature_degree: int | None = 2,
    vertex_quadrature: bool = False,
    subdomain_data: object | None = None,
    subdomain_id: int | tuple[int, ...] | None = None,
) -> ufl.Form:
    """Frictionless penalty contact with a kinematic sphere.

    Constraint :math:`|\\mathbf x - \\mathbf c| \\ge r`.
    The sphere is moved by the caller by updating the ``center`` (and ``radius``)
    Constants.

    Args:
        u: Displacement Function.
        center: Sphere centre (vector Constant).
        radius: Sphere radius (Constant).
        kappa: Penalty stiffness (Constant, Pa/m).
        smoothing_width: ``None`` (quadratic) or :math:`\\epsilon` (C2 penalty).
        quadrature_degree: Facet quadrature degree (default 2).
        vertex_quadrature: Node-based (lumped) penalty via the facet-vertex rule.
        subdomain_data: Optional facet MeshTags restricting the candidate surface.
        subdomain_id: Tag value(s) in ``subdomain_data``.

    Returns:
        A rank-0 UFL form.
    """
    ds = _facet_measure(u, quadrature_degree, vertex_quadrature, subdomain_data, subdomain_id)
    return penalty_density(sphere_gap(u, center, radius), kappa, smoothing_width) * ds


def torus_contact_energy(
    u: Expr,
    center: Expr,
    axis: Expr,
    major_radius: ScalarLike,
    minor_radius: ScalarLike,
    kappa: ScalarLike,
    *,
    smoothing_width: ScalarLike | None = None,
    quadrature_degree: int | None = 2,
    vertex_quadrature: bool = False,
    subdomain_data: object | None = None,
    subdomain_id: int | tuple[int, ...] | None = None,
) -> ufl.Form:
    """Frictionless penalty contact with a kinematic torus (:func:`torus_gap`).

    Args:
        u: Displacement Function.
        center: Torus centre (vector Constant, moved by the caller).
        axis: Symmetry axis (vector Constant).
        major_radius: :math:`R` (Constant).
        minor_radius: :math:`r` (Constant).
        kappa: Penalty stiffness :math:`\\kappa` (Constant, Pa/m).
        smoothing_width: ``None`` (quadratic) or :math:`\\epsilon` (C2 penalty).
        quadrature_degree: Facet quadrature degree (default 2).
        vertex_quadrature: Node-based (lumped) penalty via the facet-vertex rule.
        subdomain_data: Optional facet MeshTags restricting the candidate surface.
        subdomain_id: Tag value(s) in ``subdomain_data``.

    Returns:
        A rank-0 UFL form.
    """
    ds = _facet_measure(u, quadrature_degree, vertex_quadrature, subdomain_data, subdomain_id)
    gap = torus_gap(u, center, axis, major_radius, minor_radius)
    return penalty_density(gap, kappa, smoothing_width) * ds


def box_contact_energy(
    u: Expr,
    center: Expr,
    rotation: Expr,
    half_extents: Expr,
    kappa: ScalarLike,
    *,
    smoothing_width: ScalarLike | None = None,
    quadrature_degree: int | None = 2,
    vertex_quadrature: bool = False,
    subdomain_data: object | None = None,
    subdomain_id: int | tuple[int, ...] | None = None,
) -> ufl.Form:
    """Frictionless penalty contact with a kinematic oriented box (:func:`box_gap`).

    The body's boundary is kept outside the box. A box thinner than the penetration of an
    impact can be passed through; keep its smallest half-extent above
    :math:`v\\sqrt{m/(\\kappa A_c)}` (module docstring).

    Args:
        u: Displacement Function.
        center: Box centre (vector Constant, moved by the caller).
        rotation: Box frame to world (3x3 Constant).
        half_extents: Half-extents (vector Constant).
        kappa: Penalty stiffness :math:`\\kappa` (Constant, Pa/m).
        smoothing_width: ``None`` (quadratic) or :math:`\\epsilon` (C2 penalty).
        quadrature_degree: Facet quadrature degree (default 2).
        vertex_quadrature: Node-based (lumped) penalty via the facet-vertex rule.
        subdomain_data: Optional facet MeshTags restricting the candidate surface.
        subdomain_id: Tag value(s) in ``subdomain_data``.

    Returns:
        A rank-0 UFL form.
    """
    ds = _facet_measure(u, quadrature_degree, vertex_quadrature, subdomain_data, subdomain_id)
    gap = box_gap(u, center, rotation, half_extents)
    return penalty_density(gap, kappa, smoothing_width) * ds


def plane_friction_energy(
    u: Expr,
    u_n: Expr,
    u_lag: Expr,
    normal: Expr,
    offset: ScalarLike,
    kappa: ScalarLike,
    friction_coefficient: ScalarLike,
    slip_tolerance: ScalarLike,
    *,
    smoothing_width: ScalarLike | None = None,
    quadrature_degree: int | None = 2,
    vertex_quadrature: bool = False,
    subdomain_data: object | None = None,
    subdomain_id: int | tuple[int, ...] | None = None,
) -> ufl.Form:
    """Lagged, smoothed Coulomb friction potential for a plane (see module docstring).

    .. math:: D = \\mu_f\\int_{\\partial\\Omega}\\lambda_n(\\mathbf u_{lag})
        \\left(\\sqrt{|\\mathbf s|^2+\\epsilon_s^2}-\\epsilon_s\\right)dA, \\qquad
        \\mathbf s = (\\mathbf I - \\hat{\\mathbf n}\\otimes\\hat{\\mathbf n})
        (\\mathbf u - \\mathbf u_n).

    Use the same ``normal``, ``offset``, ``kappa`` and ``smoothing_width`` as the
    matching :func:`plane_contact_energy`.

    Args:
        u: Displacement Function at :math:`t_{n+1}` (the unknown).
        u_n: Displacement at :math:`t_n` (start of the slip increment).
        u_lag: Displacement at which the normal pressure is frozen (Function, not
            differentiated; e.g. ``u_n`` or the previous outer iterate).
        normal: Plane normal (vector Constant).
        offset: Plane offset (Constant).
        kappa: Penalty stiffness of the normal contact.
        friction_coefficient: Coulomb coefficient :math:`\\mu_f` (Constant).
        slip_tolerance: :math:`\\epsilon_s > 0` (length; :math:`\\epsilon_v h`).
        smoothing_width: Normal-penalty smoothing, as in :func:`penalty_density`.
        quadrature_degree: Facet quadrature degree (default 2).
        vertex_quadrature: Node-based rule, as in :func:`plane_contact_energy`.
        subdomain_data: Optional facet MeshTags.
        subdomain_id: Tag value(s) in ``subdomain_data``.

    Returns:
        A rank-0 UFL form.
    """
    n = _unit(normal)
    lam = penalty_pressure(plane_gap(u_lag, normal, offset), kappa, smoothing_width)
    du = u - u_n
    s = du - ufl.dot(du, n) * n
    eps = slip_tolerance
    ds = _facet_measure(u, quadrature_degree, vertex_quadrature, subdomain_data, subdomain_id)
    return friction_coefficient * lam * (ufl.sqrt(ufl.dot(s, s) + eps**2) - eps) * ds


# ---------------------------------------------------------------------------------------
# Stand-alone section for ``ffcx forms/contact.py`` (generic P1 vector tetrahedra).
# ---------------------------------------------------------------------------------------
_p1 = basix.ufl.element("Lagrange", "tetrahedron", 1, shape=(3,))
_mesh = ufl.Mesh(basix.ufl.element("Lagrange", "tetrahedron", 1, shape=(3,)))
_V = ufl.FunctionSpace(_mesh, _p1)
_u, _u_n = ufl.Coefficient(_V), ufl.Coefficient(_V)
_n, _c = ufl.Constant(_mesh, shape=(3,)), ufl.Constant(_mesh, shape=(3,))
_d, _r, _kappa = ufl.Constant(_mesh), ufl.Constant(_mesh), ufl.Constant(_mesh)
_a, _b, _Q = (
    ufl.Constant(_mesh, shape=(3,)),
    ufl.Constant(_mesh, shape=(3,)),
    ufl.Constant(_mesh, shape=(3, 3)),
)
_mu_f, _eps_s, _eps = ufl.Constant(_mesh), ufl.Constant(_mesh), ufl.Constant(_mesh)
_Pi = (
    plane_contact_energy(_u, _n, _d, _kappa)
    + sphere_contact_energy(_u, _c, _r, _kappa, smoothing_width=_eps)
    + plane_friction_energy(_u, _u_n, _u_n, _n, _d, _kappa, _mu_f, _eps_s)
    + torus_contact_energy(_u, _c, _a, _d, _r, _kappa)
    + box_contact_energy(_u, _c, _Q, _b, _kappa)
)
_R = ufl.derivative(_Pi, _u, ufl.TestFunction(_V))
_J = ufl.derivative(_R, _u, ufl.TrialFunction(_V))
_R_vertex = ufl.derivative(
    ground_contact_energy(_u, _d, _kappa, vertex_quadrature=True), _u, ufl.TestFunction(_V)
)
forms = [_R, _J, _R_vertex]
