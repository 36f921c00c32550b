"""Kernel transfer of a surface displacement into the volume (paper Sec. 5.3).

Local computation (no communication); docs/design/control.md gives the kernel.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

from fem_lb.geometry import triangle_areas

__all__ = [
    "MAX_NEIGHBOURS",
    "MAX_TRANSFER_BYTES",
    "KernelTransfer",
]

#: Surface vertices at most in one volume vertex's kernel: its radius shrinks to the
#: distance of the next one where more lie within the kernel radius (deep inside thick
#: bodies), so the weights grow linearly with the vertices.
MAX_NEIGHBOURS = 512
#: Memory bound of the transfer's assembly (bytes); an estimate above it is refused.
MAX_TRANSFER_BYTES = 4 * 2**30
#: Bytes per weight while it is assembled (COO rows, columns, values, CSR copy).
_BYTES_PER_WEIGHT = 40
#: Volume vertices queried at once (bounds the query's temporaries).
_CHUNK = 4096


class KernelTransfer:
    """Linear-kernel averaging from surface vertices to all volume vertices.

    Volume vertex :math:`v` takes :math:`\\sum_s w_{vs} d_s / \\sum_s w_{vs}` with
    :math:`w_{vs} = \\max(0, 1 - |x_v - x_s| / r_v)`, :math:`r_v = \\min(r, \\rho_v)` where
    :math:`\\rho_v` is the distance to its ``max_neighbours + 1``-th nearest surface vertex:
    compact support by construction (a KD-tree query, CSR weights), at most
    ``max_neighbours`` weights per vertex. Where fewer lie within ``radius`` (thin bodies),
    :math:`r_v = r`: the plain kernel of radius ``r``.

    Args:
        volume_points: ``(N, 3)`` vertices of the tetrahedral mesh.
        surface_vertices: ``(n,)`` volume index of each surface vertex
            (:attr:`fem_lb.geometry.SurfaceMesh.volume_vertices`).
        radius: Kernel radius; default ``coverage * (largest distance from a volume
            vertex to its nearest surface vertex)``.
        coverage: Safety factor for the default radius (> 1).
        max_neighbours: Surface vertices at most per volume vertex.
        max_bytes: Refuse a transfer whose memory estimate exceeds this.
        surface_triangles: ``(T, 3)`` surface triangles in volume numbering, for the
            estimate's surface density (default: one vertex per ``(size / sqrt n)^2``).

    Raises:
        ValueError: Bad indices, a radius that leaves volume vertices uncovered, or a
            memory estimate above ``max_bytes`` (with a ``kernel_radius`` that fits).
    """

    def __init__(
        self,
        volume_points: np.ndarray,
        surface_vertices: np.ndarray,
        *,
        radius: float | None = None,
        coverage: float = 1.5,
        max_neighbours: int = MAX_NEIGHBOURS,
        max_bytes: float = MAX_TRANSFER_BYTES,
        surface_triangles: np.ndarray | None = None,
    ):
        x = np.asarray(volume_points, dtype=np.float64)
        s = np.asarray(surface_vertices, dtype=np.int64)
        n_vol = x.shape[0]
        if s.ndim != 1 or s.size == 0 or s.min() < 0 or s.max() >= n_vol:
            raise ValueError(f"surface_vertices must index the {n_vol} volume vertices")
        if np.unique(s).size != s.size:
            raise ValueError("surface_vertices has repeated entries")
        tree = cKDTree(x[s])
        nearest, _ = tree.query(x)
        interior = np.ones(n_vol, dtype=bool)
        interior[s] = False
        reach = float(nearest[interior].max()) if interior.any() else 0.0
        if radius is None:
            radius = max(coverage * reach, 1e-12 * float(np.ptp(x, axis=0).max()))
        elif radius <= reach:
            raise ValueError(
                f"kernel radius {radius:g} leaves interior vertices without a surface vertex "
                f"in range (needs > {reach:g})"
            )
        self.radius = float(radius)
        self.max_neighbours = int(max_neighbours)
        idx = np.flatnonzero(interior)
        area = self._area(x, s, surface_triangles)
        self.estimate_bytes = self._estimate(idx.size, s.size, area)
        if self.estimate_bytes > max_bytes:
            raise ValueError(self._too_big(idx.size, s.size, area, reach, max_bytes))
        rows, cols, vals = [s], [np.arange(s.size)], [np.ones(s.size)]
        k = min(self.max_neighbours, s.size)
        for start in range(0, idx.size, _CHUNK):
            part = idx[start : start + _CHUNK]
            r, c, w = self._weights(tree, x[part], nearest[part], k, s.size)
            rows.append(part[r])
            cols.append(c)
            vals.append(w)
        T = sp.csr_matrix(
            (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
            shape=(n_vol, s.size),
        )
        T.sum_duplicates()
        norm = np.asarray(T.sum(axis=1)).ravel()
        if np.any(norm <= 0):
            raise ValueError("a volume vertex has no surface vertex within the kernel radius")
        self.matrix = (sp.diags(1.0 / norm) @ T).tocsr()

    def _weights(
        self, tree: cKDTree, q: np.ndarray, nearest: np.ndarray, k: int, n_surf: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(row in q, surface column, weight)`` of the query points ``q``."""
        kk = k + 1 if k < n_surf else k
        d, j = tree.query(q, k=kk, distance_upper_bound=self.radius)
        d, j = d.reshape(len(q), kk), j.reshape(len(q), kk)
        r = np.full(len(q), self.radius)
        if kk > k:  # the (k+1)-th neighbour bounds the support (inf: fewer in range)
            r = np.minimum(r, d[:, k])
            d, j = d[:, :k], j[:, :k]
        with np.errstate(invalid="ignore"):
            w = np.maximum(0.0, 1.0 - d / r[:, None])
        w[~np.isfinite(d)] = 0.0
        empty = ~(w > 0).any(axis=1)  # ties at the support's edge: the nearest one
        if empty.any():
            w[empty, 0] = 1.0
        keep = w > 0
        rows = np.broadcast_to(np.arange(len(q))[:, None], w.shape)[keep]
        return rows, j[keep].astype(np.int64), w[keep]

    @staticmethod
    def _area(x: np.ndarray, s: np.ndarray, tri: np.ndarray | None) -> float:
        """Surface area (from the triangles, or a bounding-box guess)."""
        if tri is not None and len(tri):
            return float(triangle_areas(x, np.asarray(tri)[:, :3]).sum())
        ext = np.ptp(x[s], axis=0)
        return float(2.0 * (ext[0] * ext[1] + ext[1] * ext[2] + ext[2] * ext[0])) or 1.0

    def _per_vertex(self, n_surf: int, area: float, radius: float) -> int:
        """Weights estimated per volume vertex: those of a disc of ``radius`` on both
        sides, at the surface's vertex density, capped by ``max_neighbours``."""
        disc = math.ceil(2.0 * math.pi * radius**2 * n_surf / area)
        return min(self.max_neighbours, n_surf, disc)

    def _estimate(self, n_int: int, n_surf: int, area: float) -> float:
        """Assembly bytes estimated for ``n_int`` interior vertices."""
        return float(_BYTES_PER_WEIGHT) * (
            n_surf + n_int * self._per_vertex(n_surf, area, self.radius)
        )

    def _too_big(self, n_int: int, n_surf: int, area: float, reach: float, bound: float) -> str:
        """The refusal: the estimate, and a ``kernel_radius`` that fits if one does."""
        per = max(1.0, (bound / _BYTES_PER_WEIGHT - n_surf) / max(n_int, 1) - 1.0)
        fit = math.sqrt(per * area / (2.0 * math.pi * n_surf))
        head = (
            f"the kernel transfer needs about {self.estimate_bytes / 1e9:.3g} GB ({n_int} "
            f"interior vertices x up to {self._per_vertex(n_surf, area, self.radius)} surface "
            f"vertices within kernel_radius {self.radius:.3g}), above the bound of "
            f"{bound / 1e9:.3g} GB"
        )
        if fit > reach:
            return f"{head}; set [shape_space] kernel_radius = {fit:.3g} or coarsen the mesh"
        return f"{head}; no kernel_radius reaching every interior vertex fits: coarsen the mesh"

    def __call__(self, surface_displacement: np.ndarray) -> np.ndarray:
        """Volume displacement ``(N, 3)`` from surface displacement ``(n, 3)``."""
        return self.matrix @ np.asarray(surface_displacement, dtype=np.float64)
