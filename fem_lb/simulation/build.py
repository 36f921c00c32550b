"""Building a simulation's meshes and examples from scene sources."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from fem_lb.scene import MeshSource
from fem_lb.simulation.correspondences import _section_scale

__all__ = [
    "EXAMPLE_EXTRA_MODES",
    "object_mesh",
]


#: Extra eigenpairs computed for an example beyond the object's ``m`` (registration may
#: match an object mode with an example mode further up the spectrum).
EXAMPLE_EXTRA_MODES = 8


# ---------------------------------------------------------------------------------------
# meshes
# ---------------------------------------------------------------------------------------
def object_mesh(source: MeshSource) -> tuple[np.ndarray, np.ndarray]:
    """Rest points ``(N, 3)`` and tetrahedra ``(C, 4)`` of the object (unused points dropped).

    Args:
        source: A generator (built with ``volume=True``) or a ``.msh``/``.vtu`` tet mesh.

    Raises:
        ValueError: A file without tetrahedra.
    """
    points, tets, _, _ = _tet_mesh(source)
    return points, tets


def _tet_mesh(source: MeshSource) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, int]:
    """:func:`object_mesh`, with the file's vertex number of every point (``None`` when no
    point was dropped) and the file's number of points."""
    import meshio

    if source.generator is not None:
        mesh = source.function(**source.kwargs(), volume=True)
        name = source.describe()
    else:
        mesh = meshio.read(source.path)
        name = str(source.path)
    tets = [np.asarray(c.data, dtype=np.int64) for c in mesh.cells if c.type == "tetra"]
    if not tets:
        raise ValueError(f"{name}: the object needs a tetrahedral mesh (no 'tetra' cells)")
    tets = np.concatenate(tets)
    points = np.asarray(mesh.points, dtype=np.float64)[:, :3]
    n_file = points.shape[0]
    used = np.unique(tets)
    if used.size != points.shape[0]:
        new = np.full(points.shape[0], -1, dtype=np.int64)
        new[used] = np.arange(used.size)
        points, tets = points[used], new[tets]
    else:
        used = None
    return np.ascontiguousarray(points), np.ascontiguousarray(tets), used, n_file


def _source_surface(source: MeshSource, name: str):
    """The undeformed surface of an example source (generator surface or mesh file)."""
    from fem_lb.geometry import from_meshio, read_surface

    if source.generator is not None:
        return from_meshio(source.function(**source.kwargs()), name=name)
    return read_surface(source.path)


def _posed(surface, deform, length: float | None, name: str):
    """``surface`` with every node moved by ``deform`` (``None``: unchanged)."""
    if deform is None:
        return surface
    return dataclasses.replace(surface, points=deform.apply(surface.points, length), name=name)


def _is_scale(deform) -> bool:
    return deform is not None and deform.type == "scale"


def _length(source: MeshSource) -> float | None:
    """The bar length of a generator source (``None`` for a file)."""
    return None if source.generator is None else _section_scale(source)[0]


def _mesh_key(source: MeshSource) -> tuple:
    """What identifies a source's undeformed mesh."""
    return (source.generator, tuple(sorted(source.kwargs().items())), source.path)


@dataclass(frozen=True)
class _Side:
    """One mesh of the scene's correspondences: where its regions select vertices.

    Attributes:
        x: ``(n, 3)`` rest vertices (boxes select among them; bar slabs and sectors too).
        index_of: File vertex number -> row (``-1``: not a vertex); ``None``: the identity.
        rows: File vertex number of every row (indicator files are restricted to them).
        n_file: Number of values an indicator file must hold.
        mesh: What the files number, in messages (``"the object's tet mesh"``).
        files: Whether vertex/indicator files can be used on this mesh.
    """

    x: np.ndarray
    index_of: np.ndarray | None
    rows: np.ndarray | None
    n_file: int
    mesh: str
    files: bool = True


def _example_poses(ex, base, rest_src, name: str, where: str):
    """``(pose, rest pose or None)`` vertices of a scene example on its rest mesh ``base``.

    A relative example's pose may come from another description of the same mesh; both must
    have the same vertices.
    """
    src_base = base
    if ex.mode == "relative" and _mesh_key(ex.source) != _mesh_key(rest_src):
        src_base = _source_surface(ex.source, name)
        if src_base.n_vertices != base.n_vertices:
            raise ValueError(
                f"{where}: a relative example needs the same mesh for the pose and its rest "
                f"({src_base.n_vertices} and {base.n_vertices} vertices)"
            )
    pose = _posed(src_base, ex.source.deform, _length(ex.source), name).vertices
    rest = None
    if ex.mode == "relative":
        rest = _posed(base, rest_src.deform, _length(rest_src), name).vertices
    return pose, rest
