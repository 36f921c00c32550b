"""Triangle surfaces as arrays: reading, merging, validation, components.

``read_surface(path)`` or ``from_arrays(points, triangles)`` give a validated
:class:`SurfaceMesh`. Numpy only, local (every rank holds the same arrays). Vertex order
and checks: ``docs/design/geometry.md``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import meshio
import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components as _graph_components

from fem_lb.geometry.files import MeshError, mesh_parts, read_mesh
from fem_lb.geometry.simplices import tet_volumes, triangle_areas

__all__ = [
    "IGNORED_TYPES",
    "MeshError",
    "SurfaceMesh",
    "TRIANGLE_TYPES",
    "VOLUME_TYPES",
    "boundary_of_tetrahedra",
    "check_finite",
    "connected_components",
    "from_arrays",
    "from_meshio",
    "mesh_parts",
    "read_surface",
    "unique_edges",
    "validate",
]


#: meshio cell type -> (geometry order, nodes per triangle)
TRIANGLE_TYPES = {"triangle": (1, 3), "triangle6": (2, 6), "triangle10": (3, 10)}
#: cell types that carry no surface and are ignored when reading (gmsh annotations)
IGNORED_TYPES = {"vertex", "line", "line3", "line4"}
#: volume cell types whose boundary is taken as the surface
VOLUME_TYPES = {"tetra"}


def check_finite(points: np.ndarray, name: str) -> None:
    """Refuse a NaN or infinite coordinate.

    Args:
        points: ``(N, 3)`` coordinates.
        name: What they are, the start of the message.

    Raises:
        MeshError: Naming the first vertex with a non-finite coordinate and their number.
    """
    bad = np.flatnonzero(~np.isfinite(points).all(axis=1))
    if bad.size:
        raise MeshError(
            f"{name}: vertex {bad[0]} has a non-finite coordinate {points[bad[0]].tolist()}"
            f" ({bad.size} such vertices)"
        )


@dataclass
class SurfaceMesh:
    """A triangle surface in 3D, optionally the boundary of a tetrahedral mesh.

    Attributes:
        points: ``(N, 3)`` node coordinates; corners first.
        triangles: ``(T, nodes)`` connectivity in gmsh node ordering.
        order: Geometry order (1, 2 or 3).
        n_vertices: Number of corner vertices (``points[:n_vertices]``).
        name: Where the mesh came from (file name or generator), used in messages.
        volume_vertices: For a boundary surface, the tetrahedral mesh's vertex index of
            each surface vertex (``(n_vertices,)``); ``None`` otherwise.
        input_index: Index in the original point list of each corner vertex.
        parts: Named parts (a generator's part labels): name -> corner vertex indices
            (sorted; empty without labels).
    """

    points: np.ndarray
    triangles: np.ndarray
    order: int = 1
    n_vertices: int = 0
    name: str = "<mesh>"
    volume_vertices: np.ndarray | None = None
    input_index: np.ndarray | None = field(default=None, repr=False)
    parts: dict[str, np.ndarray] = field(default_factory=dict, repr=False)

    @property
    def vertices(self) -> np.ndarray:
        """Corner vertex coordinates, ``(n_vertices, 3)``."""
        return self.points[: self.n_vertices]

    @property
    def corner_triangles(self) -> np.ndarray:
        """The flat (order-1) triangles through the corner vertices, ``(T, 3)``."""
        return self.triangles[:, :3]

    def area(self) -> float:
        """Area of the flat triangulation through the corners."""
        return float(triangle_areas(self.points, self.corner_triangles).sum())


def unique_edges(triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Edges of a triangulation and how many triangles share each.

    Returns:
        ``(edges (E, 2) sorted, counts (E,))``.
    """
    t = np.asarray(triangles[:, :3], dtype=np.int64)
    e = np.sort(np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]]), axis=1)
    if e.size == 0:
        return e.reshape(0, 2), np.zeros(0, dtype=np.int64)
    # one int64 key per edge: a flat sort, much faster than np.unique's row sort (axis=0)
    n = int(e.max()) + 1
    keys, counts = np.unique(e[:, 0] * n + e[:, 1], return_counts=True)
    edges = np.stack([keys // n, keys % n], axis=1).astype(triangles.dtype, copy=False)
    return edges, counts


def connected_components(n_vertices: int, triangles: np.ndarray) -> tuple[int, np.ndarray]:
    """Connected components of the vertex graph of a triangulation.

    Returns:
        ``(count, label per vertex)``.
    """
    t = triangles[:, :3]
    rows = np.concatenate([t[:, 0], t[:, 1], t[:, 2]])
    cols = np.concatenate([t[:, 1], t[:, 2], t[:, 0]])
    g = sp.coo_matrix((np.ones(rows.size), (rows, cols)), shape=(n_vertices, n_vertices))
    return _graph_components(g, directed=False)


def validate(surface: SurfaceMesh, *, area_rtol: float = 1e-12) -> SurfaceMesh:
    """Refuse meshes that give no usable Laplace–Beltrami operator.

    Checks: non-empty; finite coordinates; indices in range; no zero-area triangle
    (area below ``area_rtol`` times its longest edge squared, i.e. all three corners on
    one line up to rounding); no non-manifold edge (shared by more than two triangles).

    Args:
        surface: The mesh to check.
        area_rtol: Relative tolerance for zero-area triangles.

    Returns:
        The same mesh, for chaining.

    Raises:
        MeshError: Naming ``surface.name`` and the first offending element.
    """
    name = surface.name
    pts, tri = surface.points, surface.triangles
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise MeshError(f"{name}: points must have shape (N, 3), got {pts.shape}")
    if tri.size == 0 or pts.shape[0] == 0:
        raise MeshError(f"{name}: empty mesh (no triangles)")
    check_finite(pts, name)
    if tri.min() < 0 or tri.max() >= pts.shape[0]:
        raise MeshError(f"{name}: triangle refers to a vertex index outside 0..{pts.shape[0] - 1}")
    corner = tri[:, :3]
    p = pts[corner]
    edge2 = np.stack(
        [
            ((p[:, 1] - p[:, 0]) ** 2).sum(1),
            ((p[:, 2] - p[:, 1]) ** 2).sum(1),
            ((p[:, 0] - p[:, 2]) ** 2).sum(1),
        ],
        axis=1,
    ).max(axis=1)
    area = triangle_areas(pts, corner)
    bad = np.flatnonzero(~(area > area_rtol * edge2))
    if bad.size:
        t = bad[0]
        raise MeshError(
            f"{name}: triangle {t} (vertices {corner[t].tolist()}) has zero area "
            f"({area[t]:.3e}; {bad.size} degenerate triangles)"
        )
    edges, counts = unique_edges(corner)
    bad = np.flatnonzero(counts > 2)
    if bad.size:
        e = edges[bad[0]]
        raise MeshError(
            f"{name}: non-manifold edge ({e[0]}, {e[1]}) is shared by {counts[bad[0]]} "
            f"triangles ({bad.size} such edges)"
        )
    return surface


def _merge_and_compact(
    points: np.ndarray, triangles: np.ndarray, merge_tol: float
) -> tuple[np.ndarray, np.ndarray, int, np.ndarray]:
    """Merge coincident points, drop unreferenced ones, number corners first.

    Returns:
        ``(points, triangles, n_vertices, input_index of the corners)``.
    """
    n = points.shape[0]
    rep = np.arange(n)
    if merge_tol > 0 and n > 0 and np.isfinite(points).all():
        scale = float(np.ptp(points, axis=0).max()) or 1.0
        key = np.round(points / (merge_tol * scale)).astype(np.int64)
        _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
        rep = first[inverse.reshape(-1)]
    triangles = rep[triangles]
    corners = np.zeros(n, dtype=bool)
    corners[triangles[:, :3].ravel()] = True
    used = np.zeros(n, dtype=bool)
    used[triangles.ravel()] = True
    higher = used & ~corners
    order = np.concatenate([np.flatnonzero(corners), np.flatnonzero(higher)])
    new = np.full(n, -1, dtype=np.int64)
    new[order] = np.arange(order.size)
    n_vertices = int(corners.sum())
    return points[order], new[triangles], n_vertices, np.flatnonzero(corners)


def from_arrays(
    points: np.ndarray,
    triangles: np.ndarray,
    *,
    name: str = "<arrays>",
    merge_tol: float = 1e-12,
    check: bool = True,
) -> SurfaceMesh:
    """Build a cleaned, validated :class:`SurfaceMesh` from points and triangles.

    Args:
        points: ``(N, 3)`` (or ``(N, 2)``, padded with z = 0) coordinates.
        triangles: ``(T, 3|6|10)`` connectivity, gmsh ordering for higher order.
        name: Name used in error messages.
        merge_tol: Points closer than ``merge_tol`` times the bounding-box size are merged
            (STL files repeat every vertex per triangle); 0 disables merging.
        check: Run :func:`validate`.
    """
    points = np.asarray(points, dtype=np.float64)
    triangles = np.asarray(triangles, dtype=np.int64)
    if points.ndim == 2 and points.shape[1] == 2:
        points = np.column_stack([points, np.zeros(points.shape[0])])
    if triangles.ndim != 2 or triangles.shape[1] not in (3, 6, 10):
        raise MeshError(f"{name}: triangles must have 3, 6 or 10 nodes, got {triangles.shape}")
    order = {3: 1, 6: 2, 10: 3}[triangles.shape[1]]
    if triangles.size and (triangles.min() < 0 or triangles.max() >= points.shape[0]):
        raise MeshError(
            f"{name}: triangle refers to a vertex index outside 0..{points.shape[0] - 1}"
        )
    if triangles.size == 0:
        raise MeshError(f"{name}: empty mesh (no triangles)")
    pts, tri, nv, idx = _merge_and_compact(points, triangles, merge_tol)
    surface = SurfaceMesh(pts, tri, order, nv, name, None, idx)
    return validate(surface) if check else surface


def _parts_on(parts: dict[str, np.ndarray], index: np.ndarray) -> dict[str, np.ndarray]:
    """``parts`` (original point indices) on the rows whose original point is ``index``."""
    index = np.asarray(index, dtype=np.int64)
    return {k: np.flatnonzero(np.isin(index, v)) for k, v in parts.items()}


def from_meshio(
    mesh: meshio.Mesh, *, name: str = "<meshio>", merge_tol: float = 1e-12
) -> SurfaceMesh:
    """Convert a ``meshio.Mesh`` (triangles of order 1-3, or tetrahedra) to a surface.

    Lines and points (gmsh annotations) are ignored; tetrahedra give their boundary with
    the surface->volume vertex map; any other cell type is refused. Named parts
    (:func:`mesh_parts`) are carried to the surface's vertices (:attr:`SurfaceMesh.parts`).
    """
    surface = _from_meshio(mesh, name, merge_tol)
    parts = mesh_parts(mesh)
    if parts:
        surface.parts = {k: v for k, v in _parts_on(parts, surface.input_index).items() if v.size}
    return surface


def _from_meshio(mesh: meshio.Mesh, name: str, merge_tol: float) -> SurfaceMesh:
    blocks = [(c.type, np.asarray(c.data)) for c in mesh.cells]
    other = sorted({t for t, _ in blocks} - set(TRIANGLE_TYPES) - IGNORED_TYPES - VOLUME_TYPES)
    if other:
        raise MeshError(
            f"{name}: unsupported cell type(s) {', '.join(other)}; only triangles "
            f"({', '.join(TRIANGLE_TYPES)}) or tetrahedra are accepted"
        )
    points = np.asarray(mesh.points, dtype=np.float64)
    tets = [d for t, d in blocks if t in VOLUME_TYPES]
    if tets:
        return boundary_of_tetrahedra(points, np.concatenate(tets), name=name)
    tris = [(t, d) for t, d in blocks if t in TRIANGLE_TYPES]
    if not tris:
        raise MeshError(f"{name}: empty mesh (no triangles or tetrahedra)")
    if len({t for t, _ in tris}) > 1:
        raise MeshError(f"{name}: mixed triangle orders {sorted({t for t, _ in tris})}")
    return from_arrays(points, np.concatenate([d for _, d in tris]), name=name, merge_tol=merge_tol)


def read_surface(path: str | os.PathLike, *, merge_tol: float = 1e-12) -> SurfaceMesh:
    """Read a surface (OBJ, OFF, STL, PLY, VTK/VTU, MSH) or tet mesh (:func:`read_mesh`).

    Args:
        path: The file.
        merge_tol: Relative distance below which points are merged (see :func:`from_arrays`).

    Raises:
        MeshError: The file is missing, unreadable (:func:`read_mesh`) or fails
            :func:`validate`.
    """
    name = os.path.expanduser(os.fspath(path))
    m = read_mesh(name)
    return from_meshio(m, name=name, merge_tol=merge_tol)


def boundary_of_tetrahedra(
    points: np.ndarray, tets: np.ndarray, *, name: str = "<tetra>", check: bool = True
) -> SurfaceMesh:
    """The boundary triangles of a linear tetrahedral mesh, outward oriented.

    Args:
        points: ``(N, 3)`` vertex coordinates of the volume mesh.
        tets: ``(C, 4)`` tetrahedra.
        name: Name used in error messages.
        check: Run :func:`validate` on the boundary.

    Returns:
        The surface; ``volume_vertices[i]`` is the volume vertex of surface vertex ``i``.
    """
    points = np.asarray(points, dtype=np.float64)
    tets = np.asarray(tets, dtype=np.int64)
    if tets.size == 0:
        raise MeshError(f"{name}: empty mesh (no tetrahedra)")
    # faces opposite each vertex, oriented outward for a positively oriented tet
    local = np.array([[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]])
    faces = tets[:, local].reshape(-1, 3)
    flip = np.repeat(tet_volumes(points, tets) < 0, 4)
    faces[flip] = faces[flip][:, [0, 2, 1]]
    key = np.sort(faces, axis=1)
    _, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    boundary = faces[counts[inverse.reshape(-1)] == 1]
    verts = np.unique(boundary)
    new = np.full(points.shape[0], -1, dtype=np.int64)
    new[verts] = np.arange(verts.size)
    surface = SurfaceMesh(points[verts], new[boundary], 1, verts.size, name, verts, verts.copy())
    return validate(surface) if check else surface
