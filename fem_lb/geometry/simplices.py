"""Measures of simplices: triangle areas and signed tetrahedron volumes (numpy only)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["tet_volumes", "triangle_areas"]


def triangle_areas(points: ArrayLike, triangles: ArrayLike) -> np.ndarray:
    """Areas of the triangles ``(T, 3)`` of ``points`` ``(N, 3)``."""
    p = np.asarray(points, dtype=np.float64)[np.asarray(triangles)]
    return 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)


def tet_volumes(points: ArrayLike, tets: ArrayLike) -> np.ndarray:
    """Signed volumes of the tetrahedra ``(C, 4)``: positive for a right-handed vertex order."""
    p = np.asarray(points, dtype=np.float64)[np.asarray(tets)]
    e = p[:, 1:] - p[:, :1]
    return np.einsum("ij,ij->i", np.cross(e[:, 0], e[:, 1]), e[:, 2]) / 6.0
