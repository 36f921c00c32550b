"""Deliberately bad-but-valid meshes for robustness tests (pure numpy, deterministic).

The aspect ratio of a triangle used throughout is the normalised
``AR = sqrt(3) * l_max**2 / (4 * area)`` (longest edge over the smallest height, scaled so
that an equilateral triangle has ``AR = 1``); see :func:`aspect_ratios`.

* :func:`sliver_rectangle`: structured grid with thin strips; the strip triangles have
  ``AR == aspect`` exactly (defaults: max AR 1000.0, 760 of the 1560 triangles, all others
  AR <= 1.74; 840 vertices).
* :func:`needle_sphere`: subdivided icosahedron in which a maximal set of independent edges
  is split very close to one end, creating needles; max AR ``1.001 * aspect`` (defaults:
  max AR 1001, 952 needles with 786 <= AR <= 1001 among 2232 triangles, all others
  AR <= 1.26; 1118 vertices).
* :func:`non_delaunay_rectangle`: sheared structured grid in which every cell uses the
  "wrong" (long) diagonal, so every diagonal violates the Delaunay condition (defaults:
  100 of the 275 interior edges, opposite angle sum 306.9 degrees; max AR 8.0;
  126 vertices).

All generators accept ``order`` (1, 2, 3): high-order nodes are added with
:func:`~fem_lb.meshes.primitives.elevate_order` (straight for the flat meshes, projected onto
the sphere for :func:`needle_sphere`).
"""

from __future__ import annotations

import meshio
import numpy as np

from .primitives import (
    CELL_TYPES,
    _check_h,
    _check_order,
    _project_sphere,
    elevate_order,
    icosphere,
    make_mesh,
)

__all__ = [
    "aspect_ratios",
    "delaunay_angle_sums",
    "needle_sphere",
    "non_delaunay_rectangle",
    "sliver_rectangle",
]


# --------------------------------------------------------------------------------------------
# Quality measures
# --------------------------------------------------------------------------------------------
def aspect_ratios(mesh: meshio.Mesh) -> np.ndarray:
    """Normalised aspect ratio ``sqrt(3) l_max^2 / (4 A)`` of every (straight) triangle.

    Args:
        mesh: Triangle mesh (only the corner nodes are used).

    Returns:
        Array ``(nt,)``, 1 for equilateral triangles.
    """
    x = mesh.points[mesh.cells[0].data[:, :3]]
    e = np.stack([x[:, 1] - x[:, 0], x[:, 2] - x[:, 1], x[:, 0] - x[:, 2]], axis=1)
    lmax2 = np.einsum("eid,eid->ei", e, e).max(axis=1)
    area = 0.5 * np.linalg.norm(np.cross(e[:, 0], -e[:, 2]), axis=1)
    return np.sqrt(3.0) * lmax2 / (4.0 * area)


def delaunay_angle_sums(mesh: meshio.Mesh) -> tuple[np.ndarray, np.ndarray]:
    """Sum of the two angles opposite every interior edge (corner nodes only).

    An edge is (intrinsically) Delaunay iff the sum is ``<= pi``.

    Args:
        mesh: Triangle mesh.

    Returns:
        ``(edges, sums)``: ``(ne, 2)`` vertex pairs of the interior edges and their sums.
    """
    tri = mesh.cells[0].data[:, :3]
    x = mesh.points
    nt = len(tri)
    # angle at local vertex k (opposite edge (k+1, k+2))
    ang = np.empty((nt, 3))
    for k in range(3):
        u = x[tri[:, (k + 1) % 3]] - x[tri[:, k]]
        v = x[tri[:, (k + 2) % 3]] - x[tri[:, k]]
        ang[:, k] = np.arctan2(np.linalg.norm(np.cross(u, v), axis=1), np.einsum("ij,ij->i", u, v))
    a = np.concatenate([tri[:, (k + 1) % 3] for k in range(3)])
    b = np.concatenate([tri[:, (k + 2) % 3] for k in range(3)])
    opp = ang.T.reshape(-1)
    key = np.stack([np.minimum(a, b), np.maximum(a, b)], axis=1)
    edges, inv, count = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    sums = np.bincount(inv.reshape(-1), weights=opp, minlength=len(edges))
    interior = count == 2
    return edges[interior], sums[interior]


# --------------------------------------------------------------------------------------------
# Helpers
# --------------------------------------------------------------------------------------------
def _grid_mesh(
    xs: np.ndarray, ys: np.ndarray, diag: np.ndarray, order: int, name: str, params: dict
) -> meshio.Mesh:
    """Triangulate a logically structured grid of points ``(xs[i, j], ys[i, j])``.

    ``diag[i, j]`` selects the diagonal of cell ``(i, j)``: ``True`` for ``p00-p11``.
    """
    nxp, nyp = xs.shape
    pts = np.stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)], axis=1)
    idx = np.arange(xs.size).reshape(nxp, nyp)
    p00, p10 = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
    p11, p01 = idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    d = diag.ravel()
    t1 = np.where(d[:, None], np.stack([p00, p10, p11], 1), np.stack([p00, p10, p01], 1))
    t2 = np.where(d[:, None], np.stack([p00, p11, p01], 1), np.stack([p10, p11, p01], 1))
    tri = np.concatenate([t1, t2])
    pts, cells = elevate_order(pts, tri, order)
    return make_mesh(pts, cells, CELL_TYPES[order], order=order, generator=name, params=params)


def _opposite_angle_sum(p: list[np.ndarray], first: int) -> np.ndarray:
    """Sum of the quad angles at the two corners not on diagonal ``first - first+2``."""

    def angle(k: int) -> np.ndarray:
        u = p[(k + 1) % 4] - p[k]
        v = p[(k + 3) % 4] - p[k]
        return np.arctan2(np.abs(u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]), (u * v).sum(-1))

    return angle((first + 1) % 4) + angle((first + 3) % 4)


def _needle_fraction(pb: np.ndarray, pc: np.ndarray, pa: np.ndarray, aspect: float) -> float:
    """Split fraction ``t`` of edge ``b-c`` making triangle ``(a, b, b + t (c - b))`` have
    aspect ratio ``aspect`` (to first order in ``t``)."""
    area = 0.5 * np.linalg.norm(np.cross(pb - pa, pc - pa))
    return float(np.sqrt(3.0) * np.sum((pb - pa) ** 2) / (4.0 * area * aspect))


# --------------------------------------------------------------------------------------------
# Generators
# --------------------------------------------------------------------------------------------
def sliver_rectangle(
    a: float = 1.0, b: float = 1.0, aspect: float = 1e3, *, h: float = 0.05, order: int = 1
) -> meshio.Mesh:
    """Rectangle ``[0, a] x [0, b] x {0}`` with thin strips of sliver (needle) triangles.

    A structured grid with ``nx = round(a / h)`` columns and ``ny = round(b / h)`` rows; above
    each interior row line a strip of height ``eps`` is inserted, chosen so that the right
    triangles in the strips (legs ``dx`` and ``eps``) have aspect ratio exactly ``aspect``
    (``eps ~ sqrt(3) dx / (2 aspect)``). Max aspect ratio: ``aspect`` (1000.0 for the
    defaults, 760 of the 1560 triangles; 840 vertices). Normals are ``+z``.

    Args:
        a: Side along x.
        b: Side along y.
        aspect: Target aspect ratio of the strip triangles (``>= 2``).
        h: Size of the regular cells.
        order: Geometry order (straight high-order nodes).

    Returns:
        Open, flat triangle mesh.
    """
    _check_h(h)
    _check_order(order)
    if aspect < 2:
        raise ValueError("aspect must be >= 2")
    nx, ny = max(1, round(a / h)), max(2, round(b / h))
    dx = a / nx
    c = aspect / np.sqrt(3.0)  # AR = (sqrt(3)/2) (r + 1/r), r = dx / eps
    eps = dx / (c + np.sqrt(c * c - 1.0))
    if eps >= 0.5 * b / ny:
        raise ValueError("strips thicker than half a row: increase aspect or b / a")
    y0 = np.linspace(0.0, b, ny + 1)
    y = np.sort(np.concatenate([y0, y0[1:-1] + eps]))
    x = np.linspace(0.0, a, nx + 1)
    xs, ys = np.meshgrid(x, y, indexing="ij")
    diag = np.ones((nx, len(y) - 1), dtype=bool)
    diag[1::2] = False  # alternate diagonals column-wise
    params = {"a": a, "b": b, "aspect": aspect, "h": h, "eps": eps}
    return _grid_mesh(xs, ys, diag, order, "sliver_rectangle", params)


def needle_sphere(
    radius: float = 1.0, aspect: float = 1e3, *, h: float = 0.2, order: int = 1
) -> meshio.Mesh:
    """Sphere-like closed surface containing needle triangles of aspect ratio ~ ``aspect``.

    Starts from :func:`~fem_lb.meshes.primitives.icosphere` with edge length about ``h``
    (``subdivisions = ceil(log2(1.05 radius / h))``), then splits a greedy maximal set of
    edges ``(b, c)`` whose two triangles are untouched at ``p = b + t (c - b)`` (projected
    onto the sphere, ``t ~ 1 / aspect`` chosen per edge so that the worse new needle has
    aspect ratio ``aspect``), replacing the two triangles by four, two of which are needles
    with one edge ``t |c - b|`` short and two long ones. All vertices lie on the sphere.
    Defaults: 1118 vertices, 2232 triangles, max aspect ratio 1001, 952 needles with
    786 <= AR <= 1001.

    Args:
        radius: Sphere radius (centre at the origin).
        aspect: Target aspect ratio of the needles (``>= 2``).
        h: Approximate edge length of the underlying icosphere.
        order: Geometry order (high-order nodes projected onto the sphere).

    Returns:
        Closed, outward oriented surface mesh (Euler characteristic 2).
    """
    _check_h(h)
    _check_order(order)
    if aspect < 2:
        raise ValueError("aspect must be >= 2")
    sub = max(0, int(np.ceil(np.log2(1.05 * radius / h))))
    base = icosphere(sub, radius)
    pts, tri = base.points, base.cells[0].data
    nt = len(tri)
    # edges with their two (triangle, local edge) incidences
    a = tri.reshape(-1)
    b = np.roll(tri, -1, axis=1).reshape(-1)
    key = np.minimum(a, b) * len(pts) + np.maximum(a, b)
    srt = np.argsort(key, kind="stable")
    pairs = srt.reshape(-1, 2)  # closed manifold: every edge twice, consecutive after sort
    if not np.all(key[pairs[:, 0]] == key[pairs[:, 1]]):
        raise RuntimeError("base mesh is not a closed manifold")
    used = np.zeros(nt, dtype=bool)
    new_pts = []
    keep = np.ones(nt, dtype=bool)
    new_tri = []
    proj = _project_sphere(radius, np.zeros(3))
    for h1, h2 in pairs:
        t1, k1 = divmod(int(h1), 3)
        t2, k2 = divmod(int(h2), 3)
        if used[t1] or used[t2]:
            continue
        used[t1] = used[t2] = True
        keep[t1] = keep[t2] = False
        # t1 has edge (bb -> cc) at local k1, apex aa; t2 has (cc -> bb), apex dd
        bb, cc, aa = tri[t1, k1], tri[t1, (k1 + 1) % 3], tri[t1, (k1 + 2) % 3]
        dd = tri[t2, (k2 + 2) % 3]
        # the needles (aa, bb, p) and (dd, p, bb) have AR ~ sqrt(3) l^2 / (4 t A): pick the
        # split fraction t so that the worse of the two has AR ~ aspect
        t = max(_needle_fraction(pts[bb], pts[cc], pts[q], aspect) for q in (aa, dd))
        p = len(pts) + len(new_pts)
        new_pts.append(pts[bb] + t * (pts[cc] - pts[bb]))
        new_tri += [[aa, bb, p], [aa, p, cc], [dd, cc, p], [dd, p, bb]]
    verts = np.concatenate([pts, proj(np.array(new_pts))]) if new_pts else pts
    tri = np.concatenate([tri[keep], np.array(new_tri, dtype=np.int64).reshape(-1, 3)])
    verts, cells = elevate_order(verts, tri, order, proj)
    params = {"radius": radius, "aspect": aspect, "h": h, "subdivisions": sub}
    return make_mesh(
        verts, cells, CELL_TYPES[order], order=order, generator="needle_sphere", params=params
    )


def non_delaunay_rectangle(
    a: float = 1.0, b: float = 1.0, *, h: float = 0.05, anisotropy: float = 4.0, order: int = 1
) -> meshio.Mesh:
    """Rectangle ``[0, a] x [0, b] x {0}`` triangulated with the "wrong" diagonals.

    A structured grid with ``nx = round(a / h)`` columns of width ``dx`` and rows of height
    ``dy ~ anisotropy * dx``; the interior nodes of every odd column are shifted up by
    ``dy / 2``, which turns the cells into parallelograms (trapezoids at the top and bottom
    boundary). Every cell is split along the diagonal whose opposite angles have the larger
    sum, i.e. the long diagonal of the parallelogram, so every diagonal violates the Delaunay
    condition (opposite angle sum ``pi + 2 atan(dy / (2 dx))`` = 307 degrees for the
    defaults, 100 of the 275 interior edges). Defaults: 21 x 6 vertices, max aspect ratio
    8.0. Normals are ``+z``.

    Args:
        a: Side along x.
        b: Side along y.
        h: Column width (target).
        anisotropy: Ratio ``dy / dx`` of the cells (``> 0``); larger is more obtuse.
        order: Geometry order (straight high-order nodes).

    Returns:
        Open, flat triangle mesh.
    """
    _check_h(h)
    _check_order(order)
    if anisotropy <= 0:
        raise ValueError("anisotropy must be positive")
    nx = max(2, round(a / h))
    dx = a / nx
    ny = max(2, round(b / (anisotropy * dx)))
    dy = b / ny
    x = np.linspace(0.0, a, nx + 1)
    y = np.linspace(0.0, b, ny + 1)
    xs, ys = np.meshgrid(x, y, indexing="ij")
    ys[1::2, 1:-1] += 0.5 * dy
    corners = [
        np.stack([xs[:-1, :-1], ys[:-1, :-1]], -1),
        np.stack([xs[1:, :-1], ys[1:, :-1]], -1),
        np.stack([xs[1:, 1:], ys[1:, 1:]], -1),
        np.stack([xs[:-1, 1:], ys[:-1, 1:]], -1),
    ]
    diag = _opposite_angle_sum(corners, 0) >= _opposite_angle_sum(corners, 1)
    params = {"a": a, "b": b, "h": h, "anisotropy": anisotropy}
    return _grid_mesh(xs, ys, diag, order, "non_delaunay_rectangle", params)
