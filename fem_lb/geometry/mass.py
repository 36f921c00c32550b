"""P1 vertex masses of surfaces and tetrahedra, and checks of vertex arrays (numpy, local)."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike

from fem_lb.geometry.simplices import tet_volumes, triangle_areas
from fem_lb.geometry.surface import MeshError, check_finite

__all__ = [
    "MASS_KINDS",
    "check_positions",
    "region_vertices",
    "tet_mass",
    "vertex_mass",
]


MASS_KINDS = ("consistent", "lumped")


def vertex_mass(
    vertices: ArrayLike, triangles: ArrayLike, *, lumped: bool = False
) -> sp.csr_matrix:
    r"""The P1 vertex mass matrix of the s-inner product (Eqs. 4, 5), vectorised.

    Consistent: :math:`M_{ij} = \sum_{T \ni i,j} |T|\,(1 + \delta_{ij})/12`. Lumped (Eq. 5):
    :math:`M_{ii} = s(x_i) = \sum_{T \ni i} |T|/3`, the row sums of the consistent one; the
    :math:`s(x_i)` add up to the area of the mesh.

    Args:
        vertices: ``(n, 3)`` corner vertex coordinates.
        triangles: ``(T, 3)`` (or higher-order ``(T, 6|10)``; only the corners are used).
        lumped: Return the diagonal (lumped) mass.

    Returns:
        ``(n, n)`` symmetric CSR matrix.
    """
    x = np.asarray(vertices, dtype=np.float64)
    tri = np.asarray(triangles, dtype=np.int64)[:, :3]
    n = x.shape[0]
    area = triangle_areas(x, tri)
    if lumped:
        s = np.bincount(tri.ravel(), weights=np.repeat(area / 3.0, 3), minlength=n)
        return sp.diags(s, format="csr")
    rows = np.repeat(tri, 3, axis=1).ravel()
    cols = np.tile(tri, (1, 3)).ravel()
    local = (np.ones((3, 3)) + np.eye(3)).ravel() / 12.0
    vals = (area[:, None] * local[None, :]).ravel()
    return sp.coo_matrix((vals, (rows, cols)), shape=(n, n)).tocsr()


def check_positions(x: ArrayLike, n: int, *, name: str = "positions") -> np.ndarray:
    """Validate vertex positions: shape ``(n, 3)``, real and finite.

    Args:
        x: The positions.
        n: Expected number of vertices.
        name: What they are (used in the message, e.g. ``"example 'twist'"``).

    Returns:
        A float64 ``(n, 3)`` array.

    Raises:
        MeshError: Wrong shape, or a NaN/inf coordinate (the message names the first vertex).
    """
    arr = np.asarray(x)
    if np.iscomplexobj(arr):
        raise MeshError(f"{name}: coordinates must be real, got dtype {arr.dtype}")
    arr = np.asarray(arr, dtype=np.float64)
    if arr.shape != (n, 3):
        raise MeshError(f"{name}: expected positions of shape ({n}, 3), got {arr.shape}")
    check_finite(arr, name)
    return arr


def region_vertices(region: ArrayLike, n: int, *, name: str = "region") -> np.ndarray:
    """Validate a vertex-index set: non-empty integers in ``0..n-1``; sorted and unique.

    A boolean mask of length ``n`` is accepted too.

    Raises:
        ValueError: Empty, non-integer, or naming a vertex outside ``0..n-1``.
    """
    arr = np.asarray(region)
    if arr.dtype == bool:
        if arr.shape != (n,):
            raise ValueError(f"{name}: a boolean mask must have length {n}, got {arr.shape}")
        arr = np.flatnonzero(arr)
    arr = arr.reshape(-1)
    if arr.size == 0:
        raise ValueError(f"{name} is empty (no vertices)")
    if not np.issubdtype(arr.dtype, np.integer):
        if np.issubdtype(arr.dtype, np.floating) and np.all(arr == np.round(arr)):
            arr = arr.astype(np.int64)
        else:
            raise ValueError(f"{name}: vertex indices must be integers, got dtype {arr.dtype}")
    arr = np.unique(arr.astype(np.int64))
    if arr[0] < 0 or arr[-1] >= n:
        bad = arr[0] if arr[0] < 0 else arr[-1]
        raise ValueError(
            f"{name} names vertex {int(bad)}, but the mesh has {n} vertices (0..{n - 1})"
        )
    return arr


def tet_mass(points: ArrayLike, tets: ArrayLike, *, lumped: bool = False) -> sp.csr_matrix:
    r"""The P1 mass matrix of a tetrahedral mesh (the s-inner product over the volume).

    Consistent: :math:`M_{ij} = \sum_{T \ni i,j} |T|\,(1 + \delta_{ij})/20`; lumped: its row
    sums :math:`\sum_{T \ni i}|T|/4` on the diagonal.
    """
    x = np.asarray(points, dtype=np.float64)
    t = np.asarray(tets, dtype=np.int64)
    n = x.shape[0]
    vol = np.abs(tet_volumes(x, t))
    if lumped:
        return sp.diags(np.bincount(t.ravel(), weights=np.repeat(vol / 4.0, 4), minlength=n),
                        format="csr")  # fmt: skip
    rows = np.repeat(t, 4, axis=1).ravel()
    cols = np.tile(t, (1, 4)).ravel()
    local = (np.ones((4, 4)) + np.eye(4)).ravel() / 20.0
    vals = (vol[:, None] * local[None, :]).ravel()
    return sp.coo_matrix((vals, (rows, cols)), shape=(n, n)).tocsr()
