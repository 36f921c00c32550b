"""Tetrahedral meshes as arrays: validation, signed volumes, components, boundary."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fem_lb.geometry.simplices import tet_volumes
from fem_lb.geometry.surface import MeshError, boundary_of_tetrahedra

__all__ = [
    "TetMesh",
    "VolumeMesh",
    "tet_components",
    "validate_tetrahedra",
]


@dataclass
class VolumeMesh:
    """A tetrahedral mesh standing where :class:`ShapeBasis` keeps its surface.

    Attributes:
        vertices: ``(N, 3)`` rest positions.
        tets: ``(C, 4)`` tetrahedra.
        name: Used in messages.
        boundary_rows: Volume vertex of each boundary vertex, ``(n_b,)``.
        boundary_triangles: Boundary triangles in boundary numbering, ``(T, 3)``.
    """

    vertices: np.ndarray
    tets: np.ndarray
    name: str = "<tetra>"
    boundary_rows: np.ndarray | None = None
    boundary_triangles: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.boundary_rows is None or self.boundary_triangles is None:
            b = boundary_of_tetrahedra(self.vertices, self.tets, name=self.name, check=False)
            self.boundary_rows = np.asarray(b.volume_vertices, dtype=np.int64)
            self.boundary_triangles = np.asarray(b.corner_triangles, dtype=np.int64)

    @property
    def n_vertices(self) -> int:
        """Number of volume vertices."""
        return int(self.vertices.shape[0])

    @property
    def corner_triangles(self) -> np.ndarray:
        """Boundary triangles in volume numbering."""
        return self.boundary_rows[self.boundary_triangles]


@dataclass
class TetMesh:
    """A validated linear tetrahedral mesh, identical on every rank.

    It stands where :class:`fem_lb.spectra.LaplaceBeltrami` keeps its surface: the solver
    reads ``name``, ``n_vertices``, ``order`` and ``area()`` from it.

    Attributes:
        points: ``(N, 3)`` vertex coordinates (every one used by some tetrahedron).
        tets: ``(C, 4)`` positively oriented tetrahedra.
        name: Used in messages.
        boundary_area: Area of the boundary triangulation.
    """

    points: np.ndarray
    tets: np.ndarray
    name: str = "<tetra>"
    boundary_area: float = field(default=0.0)
    order: int = 1

    @property
    def n_vertices(self) -> int:
        """Number of vertices ``N``."""
        return int(self.points.shape[0])

    def area(self) -> float:
        """Boundary area: the length scale :meth:`LaplaceBeltrami.solve` sets its shift by.

        The shift :math:`\\sigma = -0.4\\pi / A` only needs to be negative and of the order
        of the first eigenvalue; with the boundary area it scales like :math:`1/L^2`, as the
        Neumann eigenvalues of a solid do.
        """
        return self.boundary_area

    def volumes(self) -> np.ndarray:
        """Signed volumes of the tetrahedra."""
        return tet_volumes(self.points, self.tets)


def validate_tetrahedra(
    points, tets, *, name: str = "<tetra>", volume_rtol: float = 1e-12
) -> TetMesh:
    """Check a tetrahedral mesh and wrap it as a :class:`TetMesh`.

    Checks: shapes ``(N, 3)`` and ``(C, 4)``; non-empty; finite coordinates; indices in
    ``0..N-1``; every vertex used (an unused one would get no eigenfunction value);
    no inverted tetrahedron (negative signed volume) and no degenerate one (``|V|`` below
    ``volume_rtol`` times its longest edge cubed).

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
    bad = np.flatnonzero(~np.isfinite(points).all(axis=1))
    if bad.size:
        raise MeshError(
            f"{name}: vertex {bad[0]} has a non-finite coordinate {points[bad[0]].tolist()}"
            f" ({bad.size} such vertices)"
        )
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
    vol = tet_volumes(points, tets)
    p = points[tets]
    pairs = [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)]
    edge = np.sqrt(
        np.stack([((p[:, i] - p[:, j]) ** 2).sum(1) for i, j in pairs], axis=1).max(axis=1)
    )
    bad = np.flatnonzero(~(np.abs(vol) > volume_rtol * edge**3))
    if bad.size:
        t = bad[0]
        raise MeshError(
            f"{name}: tetrahedron {t} (vertices {tets[t].tolist()}) has zero volume "
            f"({vol[t]:.3e}; {bad.size} degenerate tetrahedra)"
        )
    bad = np.flatnonzero(vol < 0)
    if bad.size:
        t = bad[0]
        raise MeshError(
            f"{name}: tetrahedron {t} (vertices {tets[t].tolist()}) is inverted (signed "
            f"volume {vol[t]:.3e}; {bad.size} inverted tetrahedra; swap two vertices)"
        )
    boundary = boundary_of_tetrahedra(points, tets, name=name, check=False)
    return TetMesh(points, tets, name, boundary.area())


def tet_components(n_vertices: int, tets: np.ndarray) -> int:
    """Number of connected components of the vertex graph of a tetrahedral mesh."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    rows = np.concatenate([tets[:, 0], tets[:, 0], tets[:, 0]])
    cols = np.concatenate([tets[:, 1], tets[:, 2], tets[:, 3]])
    g = sp.coo_matrix((np.ones(rows.size), (rows, cols)), shape=(n_vertices, n_vertices))
    return int(connected_components(g, directed=False)[0])
