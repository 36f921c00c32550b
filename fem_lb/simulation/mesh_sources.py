"""A scene's mesh sources as arrays: the object's tet mesh (a surface file tetrahedralized),
its user surface, posed and deformed example vertices.

Usage::

    obj = read_object(scene.object, comm, cache_dir)  # collective: rank 0 meshes
    obj.points, obj.tets, obj.surface  # surface: the user's own (eigen-)surface or None

A surface file is diagnosed, cleaned and tetrahedralized
(:func:`fem_lb.geometry.cached_tetrahedralize`); its cleaned surface is the object's
eigen-surface (coupled to the tets by the barycentric map, as ``surface_h``) where it is a
manifold lying on the tet boundary, else the tet boundary is (the report says which).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import meshio
import numpy as np

from fem_lb.control import barycentric_map
from fem_lb.geometry import (
    MeshError,
    SurfaceMesh,
    TetReport,
    cached_tetrahedralize,
    default_cache_dir,
    from_arrays,
    mesh_parts,
    read_mesh,
    validate,
)
from fem_lb.parallel import log
from fem_lb.scene import Deform, MeshSource, ObjectSpec

__all__ = [
    "ObjectMesh",
    "deformed",
    "read_mesh_arrays",
    "read_object",
    "read_pose",
    "tet_cache_dir",
]

#: A user vertex farther than this times the bounding-box diagonal from the tet boundary
#: is not on it (the user surface is then not the eigen-surface).
ON_BOUNDARY_RTOL = 1e-2


@dataclass(frozen=True)
class ObjectMesh:
    """The object's tet mesh and, for a surface file, the user's surface.

    Attributes:
        points: ``(N, 3)`` rest positions of the tet mesh.
        tets: ``(C, 4)`` tetrahedra.
        surface: The user's cleaned surface as eigen-surface, or ``None`` (a generator, a
            tet file, or a surface that is not a manifold on the tet boundary).
        input_points: ``(n, 3)`` vertices of the surface file (``None`` for tets).
        input_triangles: ``(T, 3)`` its triangles.
        vertex_of_input: Cleaned vertex of every file vertex (``-1``: unreferenced).
        report: The :class:`~fem_lb.geometry.TetReport` (``None`` for tets).
        note: Why the user surface is not the eigen-surface (empty when it is).
        parts: Named parts of a generator or tet file (its part labels,
            :func:`fem_lb.geometry.mesh_parts`): name -> tet-mesh vertex indices.
    """

    points: np.ndarray
    tets: np.ndarray
    surface: SurfaceMesh | None = None
    input_points: np.ndarray | None = None
    input_triangles: np.ndarray | None = None
    vertex_of_input: np.ndarray | None = None
    report: TetReport | None = None
    note: str = ""
    parts: dict[str, np.ndarray] = field(default_factory=dict)


def read_mesh_arrays(path: str | os.PathLike) -> meshio.Mesh:
    """A mesh file through :func:`fem_lb.geometry.read_mesh` (the one reader: every format,
    each failure one :class:`MeshError` line), higher-order triangles by their corners."""
    return read_mesh(path, linear=True)


def _triangles(mesh: meshio.Mesh, name: str) -> np.ndarray:
    tris = [np.asarray(c.data, dtype=np.int64) for c in mesh.cells if c.type == "triangle"]
    if not tris:
        kinds = sorted({c.type for c in mesh.cells}) or ["none"]
        raise MeshError(
            f"{name}: neither tetrahedra nor linear triangles (cells: {', '.join(kinds)})"
        )
    return np.concatenate(tris)


def tet_cache_dir(cache_dir: Any) -> Path | bool:
    """The tet-mesh cache of a :class:`~fem_lb.simulation.Simulation` ``cache_dir``:
    ``None``/``True`` :func:`~fem_lb.geometry.default_cache_dir`, ``False`` none, else
    ``<cache_dir>/tets``."""
    if cache_dir is False:
        return False
    if cache_dir is None or cache_dir is True:
        return default_cache_dir()
    return Path(cache_dir) / "tets"


def read_object(
    obj: ObjectSpec | MeshSource, comm: Any = None, cache_dir: Any = None
) -> ObjectMesh:
    """The object's tet mesh (unused points dropped) and user surface. Collective on ``comm``.

    Args:
        obj: ``[object]`` (or its source alone: default meshing keys).
        comm: Communicator (``None``: this process); rank 0 tetrahedralizes.
        cache_dir: A :class:`~fem_lb.simulation.Simulation` ``cache_dir``
            (:func:`tet_cache_dir`).

    Raises:
        ValueError: A file that is neither a tet mesh nor a surface, a surface that
            cannot be meshed (one line naming the file and what is wrong).
    """
    spec = obj if isinstance(obj, ObjectSpec) else ObjectSpec(obj)
    source = spec.source
    if source.generator is not None:
        mesh, name = source.function(**source.kwargs(), volume=True), source.describe()
    else:
        name = str(source.path)
        mesh = read_mesh_arrays(source.path)
    tets = [np.asarray(c.data, dtype=np.int64) for c in mesh.cells if c.type == "tetra"]
    points = np.asarray(mesh.points, dtype=np.float64)[:, :3]
    if tets:
        kept, tets = _used(points, np.concatenate(tets))
        parts = {k: np.flatnonzero(np.isin(kept, v)) for k, v in mesh_parts(mesh).items()}
        parts = {k: v for k, v in parts.items() if v.size}
        return ObjectMesh(np.ascontiguousarray(points[kept]), tets, parts=parts)
    tri = _triangles(mesh, name)
    result = cached_tetrahedralize(
        points,
        tri,
        h=spec.tet_h,
        quality=spec.tet_quality,
        mesher=spec.mesher,
        name=name,
        cache_dir=tet_cache_dir(cache_dir),
        comm=comm,
    )
    clean = result.surface
    surface, note = None, ""
    try:
        surface = validate(
            from_arrays(clean.points, clean.triangles, name=name, merge_tol=0.0, check=False)
        )
    except MeshError as exc:
        note = f"not a manifold surface ({str(exc).split(': ', 1)[-1]})"
    if surface is not None and result.report.mesher != "gmsh":  # gmsh keeps the surface
        bpts, btri = _tet_boundary(result.points, result.tets)
        dist = _distance(surface.vertices, bpts, btri)
        diag = float(np.linalg.norm(np.ptp(surface.vertices, axis=0)))
        if dist.max() > ON_BOUNDARY_RTOL * diag:
            note = f"vertices up to {dist.max():.3g} inside the body (parts overlap)"
            surface = None
    if note:
        log.info("%s: eigenfunctions on the tet boundary: the user surface is %s", name, note)
    return ObjectMesh(
        result.points,
        result.tets,
        surface,
        np.ascontiguousarray(points),
        tri,
        clean.vertex_of_input,
        result.report,
        note,
    )


def _used(points: np.ndarray, tets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(kept points, tets renumbered)``: the points some tet uses, in order."""
    used = np.unique(tets)
    if used.size != points.shape[0]:
        new = np.full(points.shape[0], -1, dtype=np.int64)
        new[used] = np.arange(used.size)
        tets = new[tets]
    return used, np.ascontiguousarray(tets)


def _tet_boundary(points: np.ndarray, tets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    faces = np.sort(tets[:, [[1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2]]].reshape(-1, 3), axis=1)
    n = len(points)
    code, first, counts = np.unique(
        (faces[:, 0] * n + faces[:, 1]) * n + faces[:, 2], return_index=True, return_counts=True
    )
    return points, faces[first[counts == 1]]


def _distance(query: np.ndarray, points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Distance of each query point to the triangle surface."""
    m = barycentric_map(query, points, triangles)
    return np.linalg.norm(m @ points - query, axis=1)


def read_pose(source: MeshSource, base: SurfaceMesh, where: str) -> np.ndarray:
    """The posed vertices of ``source.pose`` on ``base`` (the cleaned ``source.path``).

    The pose file must have the mesh file's vertex count and triangles (the same
    indices: an artist's export of the same mesh, vertex order kept).

    Raises:
        ValueError: Another vertex count, other triangles (one line).
    """
    rest = read_mesh_arrays(source.path)
    pose = read_mesh_arrays(source.pose)
    n_rest, n_pose = len(rest.points), len(pose.points)
    if n_rest != n_pose:
        raise ValueError(
            f"{where}: pose {source.pose} has {n_pose} vertices, mesh {source.path} has "
            f"{n_rest}: a pose needs the same mesh"
        )
    t_rest, t_pose = _triangles(rest, str(source.path)), _triangles(pose, str(source.pose))
    if t_rest.shape != t_pose.shape or not np.array_equal(t_rest, t_pose):
        k = _first_difference(t_rest, t_pose)
        raise ValueError(
            f"{where}: pose {source.pose} does not have the triangles of mesh {source.path} "
            f"(first difference at triangle {k}): another mesh or a re-ordered vertex list"
        )
    pts = np.asarray(pose.points, dtype=np.float64)[:, :3]
    if base.input_index is None:  # pragma: no cover - read_surface always sets it
        return pts[: base.n_vertices]
    return np.ascontiguousarray(pts[base.input_index])


def _first_difference(a: np.ndarray, b: np.ndarray) -> int:
    n = min(len(a), len(b))
    diff = np.flatnonzero((a[:n] != b[:n]).any(axis=1))
    return int(diff[0]) if diff.size else n


def deformed(
    points: np.ndarray, deform: Deform | None, source: MeshSource, length: float | None
) -> np.ndarray:
    """``points`` moved by ``deform`` (``None``: unchanged).

    A bar generator's bar lies along x from 0 to ``length``; any other shape (a mesh file
    or another generator, ``length`` ``None``) is deformed in its bounding box's frame: the
    axis along x from its smallest x, through the centre of the box in y and z, ``length``
    its x extent.
    """
    if deform is None:
        return points
    if source.generator is not None and length is not None:
        return deform.apply(points, length)
    lo, hi = points.min(axis=0), points.max(axis=0)
    origin = np.array([lo[0], 0.5 * (lo[1] + hi[1]), 0.5 * (lo[2] + hi[2])])
    return deform.apply(points - origin, float(hi[0] - lo[0])) + origin
