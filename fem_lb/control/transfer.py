"""Kernel transfer of a surface displacement into the volume (paper Sec. 5.3).

Local computation (no communication); docs/design/control.md gives the kernel.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

__all__ = [
    "KernelTransfer",
]


class KernelTransfer:
    """Linear-kernel averaging from surface vertices to all volume vertices.

    Args:
        volume_points: ``(N, 3)`` vertices of the tetrahedral mesh.
        surface_vertices: ``(n,)`` volume index of each surface vertex
            (:attr:`fem_lb.geometry.SurfaceMesh.volume_vertices`).
        radius: Kernel radius; default ``coverage * (largest distance from a volume
            vertex to its nearest surface vertex)``.
        coverage: Safety factor for the default radius (> 1).

    Raises:
        ValueError: Bad indices, or a radius that leaves volume vertices uncovered.
    """

    def __init__(
        self,
        volume_points: np.ndarray,
        surface_vertices: np.ndarray,
        *,
        radius: float | None = None,
        coverage: float = 1.5,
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
        rows, cols, vals = [s], [np.arange(s.size)], [np.ones(s.size)]
        idx = np.flatnonzero(interior)
        if idx.size:
            pairs = tree.query_ball_point(x[idx], self.radius)
            counts = np.fromiter((len(p) for p in pairs), dtype=np.int64, count=idx.size)
            cc = np.concatenate([np.asarray(p, dtype=np.int64) for p in pairs])
            rr = np.repeat(idx, counts)
            w = np.maximum(0.0, 1.0 - np.linalg.norm(x[rr] - x[s[cc]], axis=1) / self.radius)
            rows.append(rr)
            cols.append(cc)
            vals.append(w)
        T = sp.csr_matrix(
            (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
            shape=(n_vol, s.size),
        )
        T.sum_duplicates()
        norm = np.asarray(T.sum(axis=1)).ravel()
        if np.any(norm <= 0):
            raise ValueError("a volume vertex has no surface vertex within the kernel radius")
        self.matrix = sp.diags(1.0 / norm) @ T
        self.matrix = self.matrix.tocsr()

    def __call__(self, surface_displacement: np.ndarray) -> np.ndarray:
        """Volume displacement ``(N, 3)`` from surface displacement ``(n, 3)``."""
        return self.matrix @ np.asarray(surface_displacement, dtype=np.float64)
