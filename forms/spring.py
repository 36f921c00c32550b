"""A spring from a region to a moving handle: the user's drag as a "red line" (paper Figs. 8, 9).

Every vertex of the region is pulled toward where it would be if the region were carried
rigidly (translated, not rotated) with the handle: the target displacement is
:math:`\\mathbf u_0 + \\mathbf d(t)` with :math:`\\mathbf d(t) = \\mathbf h(t) - \\bar{\\mathbf
x}_0`, the handle position :math:`\\mathbf h(t)` minus the region's mean position
:math:`\\bar{\\mathbf x}_0` at attachment (displacement :math:`\\mathbf u_0`). With the
indicator :math:`\\chi` of the region (P1, 1 at its vertices) and its volume
:math:`V_\\chi = \\int\\chi\\,dX`,

.. math:: \\Pi_s(\\mathbf u) = \\frac{s\\,k}{2 V_\\chi}\\int_\\Omega \\chi\\,
    |\\mathbf u - \\mathbf u_0 - \\mathbf d(t)|^2\\,dX

on the vertex quadrature rule (the lumped mass: vertex :math:`i` carries the weight
:math:`\\chi_i m_i`, :math:`m_i = \\int\\phi_i\\,dX`). :math:`k` (N/m) is the total stiffness:
a region displaced rigidly by :math:`\\boldsymbol\\delta` from its target stores
:math:`\\frac k2|\\boldsymbol\\delta|^2` and is pulled by the total force
:math:`-k\\boldsymbol\\delta`, i.e. the spring :math:`\\frac k2|\\bar{\\mathbf x} -
\\mathbf h(t)|^2` of the region's (volume-weighted) mean position, with the force spread by
rest volume. Why per vertex and not on the mean alone: docs/design/scene.md.
``scale`` is the time-window switch (0/1 Constant set by the caller), as for the drags in
:mod:`fem_lb.forms.inertia`.

This file imports only :mod:`ufl` and :mod:`basix.ufl` and compiles stand-alone with
``ffcx forms/spring.py``.
"""

import basix.ufl
import ufl
from ufl.core.expr import Expr

#: A parameter: a number or a UFL scalar expression (e.g. a Constant).
ScalarLike = Expr | float

__all__ = ["spring_energy"]


def spring_energy(
    u: Expr,
    indicator: Expr,
    anchor: Expr,
    offset: Expr,
    stiffness: ScalarLike,
    region_volume: ScalarLike,
    *,
    scale: ScalarLike = 1.0,
) -> ufl.Form:
    """The handle spring's energy (module docstring).

    Args:
        u: Displacement Function.
        indicator: Scalar P1 Function :math:`\\chi`, 1 at the region's vertices.
        anchor: Displacement :math:`\\mathbf u_0` at attachment (vector Function).
        offset: :math:`\\mathbf d(t)`, handle minus the region's mean position at
            attachment (vector Constant, set by the caller each step).
        stiffness: Total stiffness :math:`k` (N/m).
        region_volume: :math:`V_\\chi = \\int\\chi\\,dX` (m^3).
        scale: Time-window switch :math:`s` (0/1 Constant).

    Returns:
        A rank-0 UFL form (vertex quadrature rule).
    """
    dx = ufl.Measure(
        "dx",
        domain=ufl.domain.extract_unique_domain(u),
        metadata={"quadrature_rule": "vertex", "quadrature_degree": 1},
    )
    r = u - anchor - offset
    return scale * stiffness / (2.0 * region_volume) * indicator * ufl.dot(r, r) * dx


# ---------------------------------------------------------------------------------------
# Stand-alone section for ``ffcx forms/spring.py`` (generic P1 vector tetrahedra).
# ---------------------------------------------------------------------------------------
_p1 = basix.ufl.element("Lagrange", "tetrahedron", 1, shape=(3,))
_q1 = basix.ufl.element("Lagrange", "tetrahedron", 1)
_mesh = ufl.Mesh(basix.ufl.element("Lagrange", "tetrahedron", 1, shape=(3,)))
_V = ufl.FunctionSpace(_mesh, _p1)
_Q = ufl.FunctionSpace(_mesh, _q1)
_u, _u0, _chi = ufl.Coefficient(_V), ufl.Coefficient(_V), ufl.Coefficient(_Q)
_d = ufl.Constant(_mesh, shape=(3,))
_k, _vol, _s = ufl.Constant(_mesh), ufl.Constant(_mesh), ufl.Constant(_mesh)
_Pi = spring_energy(_u, _chi, _u0, _d, _k, _vol, scale=_s)
_R = ufl.derivative(_Pi, _u, ufl.TestFunction(_V))
_J = ufl.derivative(_R, _u, ufl.TrialFunction(_V))
forms = [_R, _J]
