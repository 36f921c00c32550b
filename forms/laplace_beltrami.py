r"""Laplace–Beltrami generalized eigenproblem on triangle surfaces embedded in 3D.

The weak form of :math:`-\Delta_S f = \lambda f` on a surface :math:`S` (Neumann on
open boundaries) is :math:`K\phi = \lambda M\phi` with

.. math::

    K_{ij} = \int_S \nabla_S \phi_j \cdot \nabla_S \phi_i \, ds, \qquad
    M_{ij} = \int_S \phi_j \phi_i \, ds.

UFL computes the tangential (surface) gradient of a manifold mesh (``gdim = 3``,
``tdim = 2``) through the pseudo-inverse of the Jacobian, so the same forms serve any
Lagrange degree on any geometry order.

The lumped mass uses nodal quadrature at the element's own Lagrange points, so that
it is diagonal. For degree 1 this is the vertex rule of the paper's Eq. (5):
:math:`s(x_i)` is one third of the area of the triangles around :math:`x_i`. For degree 3
the nodal weights are positive; for degree 2 the vertex weights vanish, so a lumped P2
mass is singular (callers must refuse it).

This file imports only ``ufl`` and ``basix`` and compiles on its own::

    python -m ffcx forms/laplace_beltrami.py
"""

import basix
import basix.ufl
import numpy as np
import ufl


def stiffness(
    u: ufl.Argument, v: ufl.Argument, *, quadrature_degree: int | None = None
) -> ufl.Form:
    r"""Stiffness :math:`\int_S \nabla_S u \cdot \nabla_S v \, ds`.

    Args:
        u: Trial function.
        v: Test function.
        quadrature_degree: Optional fixed degree (default: UFL's estimate).
    """
    md = {} if quadrature_degree is None else {"quadrature_degree": quadrature_degree}
    return ufl.inner(ufl.grad(u), ufl.grad(v)) * ufl.dx(metadata=md)


def mass(u: ufl.Argument, v: ufl.Argument, *, quadrature_degree: int | None = None) -> ufl.Form:
    r"""Consistent mass :math:`\int_S u v \, ds` (the s-inner product, Eq. 4).

    Args:
        u: Trial function.
        v: Test function.
        quadrature_degree: Optional fixed degree (default: UFL's estimate).
    """
    md = {} if quadrature_degree is None else {"quadrature_degree": quadrature_degree}
    return ufl.inner(u, v) * ufl.dx(metadata=md)


def nodal_rule(element: basix.ufl._ElementBase) -> tuple[np.ndarray, np.ndarray]:
    r"""Quadrature at the Lagrange points of ``element``: :math:`w_i = \int_{\hat T}\hat\phi_i`.

    Args:
        element: A scalar Lagrange element on triangles (``basix.ufl.element``).

    Returns:
        Points of shape ``(ndofs, 2)`` on the reference triangle and their weights.
    """
    points = np.asarray(element._element.points, dtype=np.float64)
    degree = element.embedded_superdegree
    qp, qw = basix.make_quadrature(basix.CellType.triangle, 2 * degree + 2)
    tab = element._element.tabulate(0, qp)[0, :, :, 0]
    weights = tab.T @ qw
    return points, np.ascontiguousarray(weights)


def lumped_mass(u: ufl.Argument, v: ufl.Argument) -> ufl.Form:
    r"""Lumped (diagonal) mass by nodal quadrature; degree 1 gives the paper's Eq. (5).

    Args:
        u: Trial function.
        v: Test function.
    """
    element = u.ufl_function_space().ufl_element()
    if element.embedded_superdegree == 1:
        md = {"quadrature_rule": "vertex", "quadrature_degree": 1}
    else:
        points, weights = nodal_rule(element)
        md = {
            "quadrature_rule": "custom",
            "quadrature_points": points,
            "quadrature_weights": weights,
        }
    return ufl.inner(u, v) * ufl.dx(metadata=md)


def surface_element(degree: int, geometry_order: int = 1):
    """UFL mesh and scalar Lagrange element for a triangle surface in 3D.

    Args:
        degree: Lagrange degree of the eigenfunction space.
        geometry_order: Degree of the (equispaced, gmsh-compatible) coordinate element.

    Returns:
        ``(domain, element)``: a ``ufl.Mesh`` and a ``basix.ufl`` element.
    """
    coord = basix.ufl.element(
        "Lagrange", "triangle", geometry_order, basix.LagrangeVariant.equispaced, shape=(3,)
    )
    return ufl.Mesh(coord), basix.ufl.element("Lagrange", "triangle", degree)


# Standalone compilation: ``python -m ffcx forms/laplace_beltrami.py``.
_domain, _element = surface_element(2, 2)
_V = ufl.FunctionSpace(_domain, _element)
_u, _v = ufl.TrialFunction(_V), ufl.TestFunction(_V)
a = stiffness(_u, _v)
m = mass(_u, _v)
forms = [a, m]
