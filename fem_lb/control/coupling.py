"""Surface-volume coupling: the eigen-surface sampled on, and spread into, the tet mesh.

Local computations (no communication); docs/design/control.md describes the maps.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

from fem_lb.control.transfer import KernelTransfer
from fem_lb.geometry import SurfaceMesh

__all__ = [
    "SurfaceCoupling",
    "barycentric_map",
]


def _closest_on_triangles(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray):
    """Barycentric coordinates ``(n, 3)`` of the closest point of triangle ``abc`` to ``p``,
    and the squared distance ``(n,)`` (all arrays ``(n, 3)``)."""
    ab, ac, ap = b - a, c - a, p - a
    d00 = np.einsum("ij,ij->i", ab, ab)
    d01 = np.einsum("ij,ij->i", ab, ac)
    d11 = np.einsum("ij,ij->i", ac, ac)
    d20 = np.einsum("ij,ij->i", ap, ab)
    d21 = np.einsum("ij,ij->i", ap, ac)
    den = d00 * d11 - d01 * d01
    den = np.where(den > 0, den, 1.0)
    v = (d11 * d20 - d01 * d21) / den
    w = (d00 * d21 - d01 * d20) / den
    bary = np.stack([1.0 - v - w, v, w], axis=1)
    inside = (bary >= 0.0).all(axis=1)
    q = bary[:, :1] * a + bary[:, 1:2] * b + bary[:, 2:] * c
    best = np.where(inside, np.einsum("ij,ij->i", p - q, p - q), np.inf)
    out = np.where(inside[:, None], bary, 0.0)
    corners = (a, b, c)
    for i, j in ((0, 1), (1, 2), (2, 0)):
        s, e = corners[i], corners[j] - corners[i]
        ee = np.einsum("ij,ij->i", e, e)
        t = np.clip(np.einsum("ij,ij->i", p - s, e) / np.where(ee > 0, ee, 1.0), 0.0, 1.0)
        q = s + t[:, None] * e
        d = np.einsum("ij,ij->i", p - q, p - q)
        better = d < best
        best = np.where(better, d, best)
        bb = np.zeros_like(out)
        bb[:, i], bb[:, j] = 1.0 - t, t
        out = np.where(better[:, None], bb, out)
    return out, best


def barycentric_map(
    query: np.ndarray, points: np.ndarray, triangles: np.ndarray, candidates: int = 12
) -> sp.csr_matrix:
    """Sparse ``(n_query, n_points)`` map: each query point's closest point on the triangle
    surface ``(points, triangles)`` as barycentric weights of its triangle's corners.

    Args:
        query: ``(n, 3)`` points near the surface.
        points: ``(N, 3)`` surface vertices.
        triangles: ``(T, 3)`` triangles.
        candidates: Triangles (nearest centroids) tested per query point.
    """
    q = np.asarray(query, dtype=np.float64)
    tri = np.asarray(triangles, dtype=np.int64)[:, :3]
    x = np.asarray(points, dtype=np.float64)
    k = min(candidates, tri.shape[0])
    _, cand = cKDTree(x[tri].mean(axis=1)).query(q, k=k)
    cand = cand.reshape(q.shape[0], k)
    best = np.full(q.shape[0], np.inf)
    bary = np.zeros((q.shape[0], 3))
    owner = np.zeros(q.shape[0], dtype=np.int64)
    for j in range(k):
        t = tri[cand[:, j]]
        bj, dj = _closest_on_triangles(q, x[t[:, 0]], x[t[:, 1]], x[t[:, 2]])
        better = dj < best
        best = np.where(better, dj, best)
        bary = np.where(better[:, None], bj, bary)
        owner = np.where(better, cand[:, j], owner)
    rows = np.repeat(np.arange(q.shape[0]), 3)
    mat = sp.csr_matrix((bary.ravel(), (rows, tri[owner].ravel())), shape=(q.shape[0], len(x)))
    mat.sum_duplicates()
    return mat


class SurfaceCoupling:
    """The object's eigen-surface and the tetrahedral body: sampling and transfer maps.

    * ``sample(u)``: surface positions :math:`x_s = X_s + S u` from the body's displacement
      ``u`` (``(N, 3)``). For the tet boundary :math:`S` picks the boundary vertices; for a
      separate surface mesh it is the barycentric map of each surface vertex on the tet
      boundary (exact at rest: the rest positions are the surface's own).
    * ``spread(d_s)``: volume displacement :math:`d = T d_s`: the kernel average of
      Sec. 5.3 (:class:`~fem_lb.control.KernelTransfer` from the tet boundary to all volume
      vertices), preceded for a separate surface by the barycentric interpolation of
      :math:`d_s` at the tet boundary vertices.

    Args:
        points: ``(N, 3)`` rest positions of the volume mesh.
        boundary: The tet boundary (:class:`~fem_lb.geometry.SurfaceMesh` with
            ``volume_vertices``).
        surface: The eigen-surface (``None`` or ``boundary`` itself: the tet boundary).
        radius: Kernel radius (default: :class:`KernelTransfer`'s).
    """

    def __init__(
        self,
        points: np.ndarray,
        boundary: SurfaceMesh,
        surface: SurfaceMesh | None = None,
        radius: float | None = None,
    ):
        self.points = points
        self.boundary = boundary
        self.surface = boundary if surface is None else surface
        self.identity = self.surface is boundary
        vv = np.asarray(boundary.volume_vertices, dtype=np.int64)
        kernel = KernelTransfer(points, vv, radius=radius)
        self.radius = kernel.radius
        if self.identity:
            self._index = vv
            self.matrix = kernel.matrix
        else:
            bpts = points[vv]
            s = barycentric_map(self.surface.vertices, bpts, boundary.corner_triangles)
            self._sample = (s @ sp.csr_matrix((np.ones(vv.size), (np.arange(vv.size), vv)),
                                              shape=(vv.size, len(points)))).tocsr()  # fmt: skip
            b = barycentric_map(bpts, self.surface.vertices, self.surface.corner_triangles)
            self.matrix = (kernel.matrix @ b).tocsr()
        self.x_rest = np.ascontiguousarray(self.surface.vertices)

    def sample(self, displacement: np.ndarray) -> np.ndarray:
        """Current eigen-surface positions ``(n_s, 3)`` from the body displacement."""
        if self.identity:
            return self.x_rest + displacement[self._index]
        return self.x_rest + self._sample @ displacement

    def spread(self, surface_displacement: np.ndarray) -> np.ndarray:
        """Volume displacement ``(N, 3)`` from an eigen-surface displacement ``(n_s, 3)``."""
        return self.matrix @ surface_displacement
