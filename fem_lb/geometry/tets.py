"""Tetrahedral meshes as arrays: validation, signed volumes, components, boundary.

``validate_tetrahedra(points, tets)`` gives a checked :class:`TetMesh`. Numpy only, local.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from fem_lb.geometry.files import oriented_tetrahedra
from fem_lb.geometry.simplices import tet_volumes, triangle_areas
from fem_lb.geometry.surface import (
    MeshError,
    boundary_of_tetrahedra,
    check_finite,
    connected_components,
)
from fem_lb.parallel import default_comm, info

__all__ = [
    "TetMesh",
    "tet_components",
    "validate_tetrahedra",
]


def _log(msg: str, *args: object) -> None:
    """Log on rank 0 (every rank reads the same file)."""
    info(default_comm(None), msg, *args)


@dataclass
class TetMesh:
    """A linear tetrahedral mesh as arrays, identical on every rank, with its boundary.

    It stands where a :class:`~fem_lb.geometry.SurfaceMesh` does: the eigensolvers read
    ``name``, ``n_vertices``, ``order`` and :meth:`area`; the volume basis and the
    registration ``vertices`` and ``tets``; the target energy the boundary.

    Attributes:
        points: ``(N, 3)`` vertex coordinates (rest positions).
        tets: ``(C, 4)`` tetrahedra.
        name: Used in messages.
        boundary_rows: Volume vertex of each boundary vertex, ``(n_b,)``; computed from the
            tetrahedra when not given.
        boundary_triangles: Boundary triangles in boundary numbering, ``(T, 3)``; computed
            with ``boundary_rows``.
    """

    points: np.ndarray
    tets: np.ndarray
    name: str = "<tetra>"
    boundary_rows: np.ndarray | None = None
    boundary_triangles: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.boundary_rows is None or self.boundary_triangles is None:
            b = boundary_of_tetrahedra(self.points, self.tets, name=self.name, check=False)
            self.boundary_rows = np.asarray(b.volume_vertices, dtype=np.int64)
            self.boundary_triangles = np.asarray(b.corner_triangles, dtype=np.int64)

    @property
    def vertices(self) -> np.ndarray:
        """The vertex coordinates ``points`` (every node of a linear mesh is a vertex)."""
        return self.points

    @property
    def n_vertices(self) -> int:
        """Number of vertices ``N``."""
        return int(self.points.shape[0])

    @property
    def order(self) -> int:
        """Geometry order: 1 (linear tetrahedra)."""
        return 1

    @property
    def corner_triangles(self) -> np.ndarray:
        """Boundary triangles in volume numbering, ``(T, 3)``."""
        return self.boundary_rows[self.boundary_triangles]

    def area(self) -> float:
        """Boundary area: the length scale :meth:`LaplaceBeltrami.solve` sets its shift by.

        The shift :math:`\\sigma = -0.4\\pi / A` only needs to be negative and of the order
        of the first eigenvalue; with the boundary area it scales like :math:`1/L^2`, as the
        Neumann eigenvalues of a solid do.
        """
        return float(triangle_areas(self.points, self.corner_triangles).sum())

    def volumes(self) -> np.ndarray:
        """Signed volumes of the tetrahedra."""
        return tet_volumes(self.points, self.tets)


def validate_tetrahedra(
    points: ArrayLike, tets: ArrayLike, *, name: str = "<tetra>", volume_rtol: float = 1e-12
) -> TetMesh:
    """Check a tetrahedral mesh and wrap it as a :class:`TetMesh`.

    Checks: shapes ``(N, 3)`` and ``(C, 4)``; non-empty; finite coordinates; indices in
    ``0..N-1``; every vertex used (an unused one would get no eigenfunction value);
    no degenerate tetrahedron (``|V|`` below ``volume_rtol`` times its longest edge cubed).
    Negatively oriented tetrahedra are reoriented (two vertices swapped; logged).

    Raises:
        MeshError: Naming ``name`` and the first offending vertex or tetrahedron.
    """
    points = np.asarray(points, dtype=np.float64)
    tets = np.asarray(tets)
    if points.ndim != 2 or points.shape[1] != 3:
        raise MeshError(f"{name}: points must have shape (N, 3), got {points.shape}")
    if tets.ndim != 2 or tets.shape[1] != 4:
        raise MeshError(f"{name}: tetrahedra must have shape (C, 4), got {tets.shape}")
    if tets.size == 0 or points.shape[0] == 0:
        raise MeshError(f"{name}: empty mesh (no tetrahedra)")
    if not np.issubdtype(tets.dtype, np.integer):
        if not np.all(np.isfinite(tets)) or np.any(tets != np.round(tets)):
            raise MeshError(f"{name}: tetrahedron indices must be integers")
    tets = tets.astype(np.int64)
    check_finite(points, name)
    n = points.shape[0]
    bad = np.flatnonzero((tets < 0).any(axis=1) | (tets >= n).any(axis=1))
    if bad.size:
        raise MeshError(
            f"{name}: tetrahedron {bad[0]} (vertices {tets[bad[0]].tolist()}) refers to a "
            f"vertex index outside 0..{n - 1} ({bad.size} such tetrahedra)"
        )
    used = np.zeros(n, dtype=bool)
    used[tets.ravel()] = True
    bad = np.flatnonzero(~used)
    if bad.size:
        raise MeshError(
            f"{name}: vertex {bad[0]} belongs to no tetrahedron ({bad.size} unused vertices)"
        )
    tets = oriented_tetrahedra(points, tets, name, volume_rtol)
    return TetMesh(points, tets, name)


def tet_components(n_vertices: int, tets: np.ndarray) -> int:
    """Number of connected components of the vertex graph of a tetrahedral mesh."""
    faces = np.concatenate([tets[:, [0, 1, 2]], tets[:, [0, 1, 3]]])  # every vertex linked
    return int(connected_components(n_vertices, faces)[0])
