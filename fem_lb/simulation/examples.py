"""The examples of a scene: its mesh sources read and posed, and the example factory.

Usage::

    points, tets = object_mesh(scene.object.source)
    factory = ExampleFactory(scene, comm, points, tets, surface, spectrum, basis, index_of)
    example, registration = factory.example(0)

:class:`ExampleFactory` is collective (eigenproblems and registrations on ``comm``; every
rank gets the same examples); the mesh functions are local.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from mpi4py import MPI

from fem_lb.geometry import (
    SurfaceMesh,
    TetMesh,
    from_meshio,
    mesh_parts,
    read_surface,
    tet_volumes,
)
from fem_lb.registration import Registration, register, register_region
from fem_lb.scene import Deform, MeshSource, ObjectSpec, Scene
from fem_lb.scene import Example as SceneExample
from fem_lb.scene import LocalRegion as SceneRegion
from fem_lb.shape_space import (
    Example,
    LocalRegion,
    MaskedRegion,
    RegionExample,
    ShapeBasis,
    VolumeBasis,
    region_submesh,
)
from fem_lb.simulation.checks import check_posed_file
from fem_lb.simulation.correspondences import (
    _file_index,
    _region_on,
    _section_scale,
    parts_on_surface,
    surface_correspondences,
    volume_correspondences,
)
from fem_lb.simulation.mesh_sources import deformed, read_mesh_arrays, read_object, read_pose
from fem_lb.spectra import Spectrum, eigenpairs, volume_eigenpairs

__all__ = [
    "EXAMPLE_EXTRA_MODES",
    "ExampleFactory",
    "ExampleGeometry",
    "object_mesh",
    "restrict_to_parts",
]

#: Extra eigenpairs computed for an example beyond the object's ``m`` (registration may
#: match an object mode with an example mode further up the spectrum).
EXAMPLE_EXTRA_MODES = 8

#: ``cache_dir`` of :class:`~fem_lb.simulation.Simulation`: a directory, ``None``/``True``
#: (the registration's default cache) or ``False`` (no cache).
CacheDir = str | os.PathLike | bool | None


# ---------------------------------------------------------------------------------------
# meshes
# ---------------------------------------------------------------------------------------
def object_mesh(
    source: MeshSource | ObjectSpec, comm: MPI.Intracomm | None = None, cache_dir: CacheDir = None
) -> tuple[np.ndarray, np.ndarray]:
    """Rest points ``(N, 3)`` and tetrahedra ``(C, 4)`` of the object (unused points dropped).

    Args:
        source: A generator (built with ``volume=True``), a ``.msh``/``.vtu`` tet mesh, or
            a triangle surface file (tetrahedralized, :func:`read_object`); or ``[object]``.
        comm: Communicator of the tetrahedralization (``None``: this process).
        cache_dir: The tet-mesh cache (:func:`~fem_lb.simulation.mesh_sources.tet_cache_dir`).

    Raises:
        ValueError: A file without tetrahedra or triangles, a surface that cannot be meshed.
    """
    obj = read_object(source, comm, cache_dir)
    return obj.points, obj.tets


def _tet_mesh(
    source: MeshSource, comm: MPI.Intracomm | None = None, cache_dir: CacheDir = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, int, dict[str, np.ndarray]]:
    """:func:`object_mesh`, with the file's vertex number of every point (``None`` when no
    point was dropped), the file's number of points (of a surface file: its tets') and the
    named parts (name -> points)."""
    if source.generator is not None:
        mesh = source.function(**source.kwargs(), volume=True)
    else:
        mesh = read_mesh_arrays(source.path)
    if not any(c.type == "tetra" for c in mesh.cells):  # a surface: tetrahedralized
        obj = read_object(source, comm, cache_dir)
        return obj.points, obj.tets, None, len(obj.points), obj.parts
    parts = mesh_parts(mesh)
    tets = np.concatenate(
        [np.asarray(c.data, dtype=np.int64) for c in mesh.cells if c.type == "tetra"]
    )
    points = np.asarray(mesh.points, dtype=np.float64)[:, :3]
    n_file = points.shape[0]
    used = np.unique(tets)
    if used.size != points.shape[0]:
        new = np.full(points.shape[0], -1, dtype=np.int64)
        new[used] = np.arange(used.size)
        points, tets = points[used], new[tets]
        parts = {k: new[v][new[v] >= 0] for k, v in parts.items()}
    else:
        used = None
    parts = {k: v for k, v in parts.items() if v.size}
    return np.ascontiguousarray(points), np.ascontiguousarray(tets), used, n_file, parts


def _source_surface(source: MeshSource, name: str) -> SurfaceMesh:
    """The undeformed surface of an example source (generator surface or mesh file)."""
    if source.generator is not None:
        return from_meshio(source.function(**source.kwargs()), name=name)
    return read_surface(source.path)


def restrict_to_parts(
    surface: SurfaceMesh,
    parts: Mapping[str, np.ndarray],
    names: tuple[str, ...],
    where: str,
    what: str,
) -> tuple[SurfaceMesh, np.ndarray]:
    """``surface`` restricted to the named parts ``names`` (``[shape_space] parts``): the
    triangles whose corners all lie in them.

    Args:
        surface: The surface.
        parts: Its named parts (name -> vertex indices).
        names: The parts kept.
        where: The scene (file and table), in messages.
        what: The surface, in messages.

    Returns:
        ``(submesh, vertex_map)``: the submesh (with ``volume_vertices`` and ``parts``
        carried over) and each of its vertices' index on ``surface``.

    Raises:
        ValueError: A part ``surface`` lacks (the message names the parts it has), or no
            triangle in the parts.
    """
    missing = [p for p in names if p not in parts]
    if missing:
        have = ", ".join(sorted(parts)) if parts else "none"
        raise ValueError(
            f"{where}: parts: {what} has no part {missing[0]!r} (its parts: {have})"
        )
    keep = np.unique(np.concatenate([np.asarray(parts[p], dtype=np.int64) for p in names]))
    label = f"{surface.name} [parts {', '.join(names)}]"
    try:
        sub, vmap = region_submesh(surface, keep, name=label)
    except ValueError as exc:
        raise ValueError(f"{where}: parts: {exc}") from None
    if surface.volume_vertices is not None:
        sub.volume_vertices = np.asarray(surface.volume_vertices, dtype=np.int64)[vmap]
    sub.parts = {k: np.flatnonzero(np.isin(vmap, v)) for k, v in parts.items()}
    sub.parts = {k: v for k, v in sub.parts.items() if v.size}
    return sub, vmap


def _posed(surface: SurfaceMesh, source: MeshSource, name: str, deform: Deform | None = None):
    """``surface`` with every node moved by ``deform`` (default ``source.deform``; ``None``:
    unchanged), in the frame of ``source`` (:func:`~fem_lb.simulation.mesh_sources.deformed`)."""
    deform = source.deform if deform is None else deform
    if deform is None:
        return surface
    pts = deformed(surface.points, deform, source, _length(source))
    return dataclasses.replace(surface, points=pts, name=name)


def _single_file(ex: SceneExample) -> bool:
    """Whether an example is one mesh file, absolute, without a pose file, a deform (but a
    scale) or correspondences: its rest shape is unknown, and the automatic correspondences
    are computed on the file as it is."""
    src = ex.source
    return (
        src.path is not None
        and src.pose is None
        and (src.deform is None or _is_scale(src.deform))
        and ex.mode == "absolute"
        and not ex.correspondences
        and not ex.by_parts
    )


def _is_scale(deform: Deform | None) -> bool:
    return deform is not None and deform.type == "scale"


def _length(source: MeshSource) -> float | None:
    """The bar length of a bar generator source (``None`` for a file or another generator)."""
    bar = source.generator in ("cuboid_bar", "cylinder_bar")
    return _section_scale(source)[0] if bar else None


def _mesh_key(source: MeshSource) -> tuple:
    """What identifies a source's undeformed mesh."""
    return (source.generator, tuple(sorted(source.kwargs().items())), source.path)


def _example_poses(
    ex: SceneExample, base: SurfaceMesh, rest_src: MeshSource, name: str, where: str
) -> tuple[np.ndarray, np.ndarray | None]:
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
    if ex.source.pose is not None:
        pose = read_pose(ex.source, src_base, where)
    else:
        pose = _posed(src_base, ex.source, name).vertices
    rest = None
    if ex.mode == "relative":
        rest = _posed(base, rest_src, name).vertices
    return pose, rest


# ---------------------------------------------------------------------------------------
# examples
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ExampleGeometry:
    """A scene example's meshes and poses (surface examples).

    Attributes:
        base: The undeformed mesh.
        basis_surface: Its geometry, where the basis is computed (scaled by a ``scale``
            deform, else ``base``).
        pose: ``(n, 3)`` posed vertices.
        rest: ``(n, 3)`` rest pose of a relative example, else ``None``.
        rest_src: The source of ``base``.
        same: Whether ``base`` is the object's eigen-surface mesh (and no scale).
        name: The example's name.
        where: Where the example is, in messages.
    """

    base: SurfaceMesh
    basis_surface: SurfaceMesh
    pose: np.ndarray
    rest: np.ndarray | None
    rest_src: MeshSource
    same: bool
    name: str
    where: str


class ExampleFactory:
    """The examples of a scene on the object's shape space. Collective.

    One factory for every kind: :meth:`example` (a global example on the eigen-surface, or
    on the tet mesh for ``transfer = "volumetric"``) and :meth:`region_example` (local
    examples, Sec. 7). Each example's meshes and poses are computed once
    (:meth:`geometry`).

    Args:
        scene: The scene.
        comm: Communicator of the eigenproblems and registrations.
        points: ``(N, 3)`` rest positions of the object's tet mesh.
        tets: ``(C, 4)`` its tetrahedra.
        surface: The object's eigen-surface (the tet boundary when volumetric).
        spectrum: The object's eigenpairs.
        basis: The object's :class:`~fem_lb.shape_space.ShapeBasis` (or
            :class:`~fem_lb.shape_space.VolumeBasis`).
        index_of: Tet-mesh vertex -> eigen-surface vertex (``-1``: interior), ``None`` when
            the eigen-surface is a separate mesh (or volumetric).
        cache_dir: Registration cache (:data:`CacheDir`).
        object_parts: The object's named parts (name -> tet-mesh vertices), ``None``: none;
            on the eigen-surface through
            :func:`~fem_lb.simulation.correspondences.parts_on_surface`.

    Attributes:
        region_registrations: ``(region name, example index, Registration or None)`` of
            every region example on another mesh than the object's, in creation order.
    """

    def __init__(
        self,
        scene: Scene,
        comm: MPI.Intracomm,
        points: np.ndarray,
        tets: np.ndarray,
        surface: SurfaceMesh,
        spectrum: Spectrum,
        basis: ShapeBasis | VolumeBasis,
        index_of: np.ndarray | None,
        cache_dir: CacheDir = None,
        object_parts: Mapping[str, np.ndarray] | None = None,
    ):
        self.scene = scene
        self.object_parts = dict(object_parts or {})
        self.surface_parts = parts_on_surface(surface, self.object_parts)
        self.comm = comm
        self.points = points
        self.tets = tets
        self.surface = surface
        self.spectrum = spectrum
        self.basis = basis
        self.index_of = index_of
        self.size = float(np.ptp(points, axis=0).max())
        self.volumetric = scene.shape_space.transfer == "volumetric"
        self.region_registrations: list[tuple[str, int, Registration | None]] = []
        if cache_dir is False:
            self._register_kw: dict[str, Any] = {"cache": False}
        elif cache_dir is None or cache_dir is True:
            self._register_kw = {}
        else:
            self._register_kw = {"cache_dir": cache_dir}
        self._geometry: dict[int, ExampleGeometry] = {}
        self._tet_cache = cache_dir

    def _register(self, *args: Any) -> Registration:
        ss = self.scene.shape_space
        return register(
            *args, m=ss.m, method=ss.registration, mu=ss.mu, comm=self.comm, **self._register_kw
        )

    def geometry(self, i: int) -> ExampleGeometry:
        """Scene example ``i``'s meshes and poses (computed on the first call)."""
        if i in self._geometry:
            return self._geometry[i]
        sc, ex = self.scene, self.scene.examples[i]
        where = f"{sc.path}: [examples[{i}]]"
        name = f"example {i} ({ex.source.describe()})"
        rest_src = ex.rest if ex.mode == "relative" else ex.source
        base = _source_surface(rest_src, name)
        scale = rest_src.deform if _is_scale(rest_src.deform) else None
        pose, rest_pose = _example_poses(ex, base, rest_src, name, where)
        if sc.shape_space.parts and not self.volumetric:  # the eigen-surface's parts only
            base, vmap = restrict_to_parts(base, base.parts, sc.shape_space.parts,
                                           f"{where}", "the example's mesh")  # fmt: skip
            pose = pose[vmap]
            rest_pose = None if rest_pose is None else rest_pose[vmap]
        obj = self.surface
        same = (
            scale is None
            and base.n_vertices == obj.n_vertices
            and np.allclose(base.vertices, obj.vertices, rtol=0.0, atol=1e-12 * self.size)
        )
        geo = ExampleGeometry(
            base,
            _posed(base, rest_src, name, scale) if scale is not None else base,
            pose,
            rest_pose,
            rest_src,
            same,
            name,
            where,
        )
        self._geometry[i] = geo
        return geo

    def example(self, i: int) -> tuple[Example, Registration | None]:
        """The :class:`~fem_lb.shape_space.Example` of scene example ``i`` and its
        registration (``None`` where none was run).

        A scale is geometry (the example is a bar of another size: the projection removes
        it, Sec. 5.2); a twist or bend is a pose, projected on the eigenfunctions of the
        unposed mesh. An example on the object's own mesh uses the object's basis.

        Raises:
            ValueError: A mesh too coarse for the modes, bad correspondences.
        """
        if self.volumetric:
            return self._volume_example(i)
        ss = self.scene.shape_space
        g = self.geometry(i)
        if g.same:  # the example's mesh is the object's eigen-surface (no scale)
            return Example(self.basis, positions=g.pose, rest=g.rest, name=g.name), None
        k = min(ss.m + EXAMPLE_EXTRA_MODES, g.basis_surface.n_vertices - 2)
        spec = eigenpairs(
            g.basis_surface,
            k,
            comm=self.comm,
            lumped=ss.lumped,
            complete_clusters=True,
            degree=ss.degree,
        )
        reg = None
        if ss.registration != "none":
            if _single_file(self.scene.examples[i]):
                check_posed_file(
                    np.asarray(self.spectrum.eigenvalues) * self.surface.area(),
                    np.asarray(spec.eigenvalues) * g.basis_surface.area(),
                    self.surface, g.basis_surface, g.where, self.scene.examples[i].source.path,
                )  # fmt: skip
            corr = self._correspondences(i, g)
            reg = self._register(self.surface, self.spectrum, g.basis_surface, spec, corr)
            spec = reg.spectrum
        basis = ShapeBasis(g.basis_surface, spec, ss.m)
        return Example(basis, positions=g.pose, rest=g.rest, name=g.name), reg

    def _correspondences(self, i: int, g: ExampleGeometry):
        return surface_correspondences(
            self.scene,
            self.scene.examples[i],
            self.surface,
            self.index_of,
            len(self.points),
            g.base,
            g.rest_src,
            g.where,
            self.surface_parts,
        )

    def _volume_example(self, i: int) -> tuple[Example, Registration | None]:
        """:meth:`example` for ``transfer = "volumetric"``: a tet mesh posed by its
        ``deform``, projected on volume eigenfunctions (its own ``m + 8``, registered on
        the two tet meshes, unless it is the object's mesh)."""
        sc, ss, ex = self.scene, self.scene.shape_space, self.scene.examples[i]
        where = f"{sc.path}: [examples[{i}]]"
        name = f"example {i} ({ex.source.describe()})"
        rest_src = ex.rest if ex.mode == "relative" else ex.source
        base_pts, base_tets, used, n_file, ex_parts = _tet_mesh(
            rest_src, self.comm, self._tet_cache
        )
        scale = rest_src.deform if _is_scale(rest_src.deform) else None
        src_pts = base_pts
        if ex.mode == "relative" and _mesh_key(ex.source) != _mesh_key(rest_src):
            src_pts, _ = object_mesh(ex.source, self.comm, self._tet_cache)
            if len(src_pts) != len(base_pts):
                raise ValueError(
                    f"{where}: a relative example needs the same mesh for the pose and its rest "
                    f"({len(src_pts)} and {len(base_pts)} vertices)"
                )

        def posed(pts, deform, source):
            return deformed(pts, deform, source, _length(source))

        pose = posed(src_pts, ex.source.deform, ex.source)
        rest_pose = posed(base_pts, rest_src.deform, rest_src) if ex.mode == "relative" else None
        same = (
            scale is None
            and base_pts.shape == self.points.shape
            and np.array_equal(base_tets, self.tets)
            and np.allclose(base_pts, self.points, rtol=0.0, atol=1e-12 * self.size)
        )
        if same:
            return Example(self.basis, positions=pose, rest=rest_pose, name=name), None
        basis_pts = posed(base_pts, scale, rest_src)
        k = min(ss.m + EXAMPLE_EXTRA_MODES, len(basis_pts) - 2)
        if k < ss.m:
            raise ValueError(
                f"{where}: the example's tet mesh has {len(basis_pts)} vertices; m = {ss.m} "
                "modes need more"
            )
        spec = volume_eigenpairs(
            basis_pts,
            base_tets,
            k,
            comm=self.comm,
            lumped=ss.lumped,
            name=name,
            complete_clusters=True,
            degree=ss.degree,
        )
        mesh = TetMesh(basis_pts, base_tets, name)
        reg = None
        if ss.registration != "none":
            if _single_file(ex):
                meshes = ((self.points, self.tets), (basis_pts, base_tets))
                volume = [float(np.abs(tet_volumes(p, t)).sum()) ** (2.0 / 3.0) for p, t in meshes]
                check_posed_file(
                    np.asarray(self.spectrum.eigenvalues) * volume[0],
                    np.asarray(spec.eigenvalues) * volume[1],
                    self.basis.surface, mesh, where, ex.source.path,
                )  # fmt: skip
            corr = volume_correspondences(
                sc, ex, self.points, base_pts, used, n_file, rest_src, where,
                self.object_parts, ex_parts,
            )  # fmt: skip
            reg = self._register(self.basis.surface, self.spectrum, mesh, spec, corr)
            spec = reg.spectrum
        basis = VolumeBasis(None, None, spec, ss.m, mesh=mesh)
        return Example(basis, positions=pose, rest=rest_pose, name=name), reg

    def region_example(
        self, i: int, r: SceneRegion, region: LocalRegion | MaskedRegion, where: str
    ) -> np.ndarray | RegionExample:
        """Scene example ``i`` for the region ``r`` (object region ``region``).

        On the object's own mesh: its coefficients (the region of the pose, projected).
        Otherwise a :class:`~fem_lb.shape_space.RegionExample` with a counterpart region
        on the example's undeformed mesh (``r.example_region``, default ``r.region``'s
        box): masked on the example's registered global basis, or the submesh's ``m + 8``
        eigenpairs registered to the object region's
        (:func:`fem_lb.registration.register_region`); recorded in
        :attr:`region_registrations`.

        Raises:
            ValueError: A vertex-file region without ``example_region``, a region too
                coarse for the modes.
        """
        ss = self.scene.shape_space
        geo = self.geometry(i)
        if geo.same:
            c = region.coefficients(geo.pose)
            if geo.rest is not None:  # relative: the deformation, applied to the object
                c = region.rest_coefficients + (c - region.coefficients(geo.rest))
            return c
        spec = r.example_region if r.example_region is not None else r.region
        if spec.vertices is not None and r.example_region is None:
            raise ValueError(
                f"{where}: example {i} is on another mesh than the object's; a vertex-file "
                "region needs 'example_region' (the region on the example's mesh)"
            )
        base = geo.base
        ex_idx = _region_on(spec, base.vertices, _file_index(base), f"{where}: example {i}",
                            base.parts, "the example's mesh")  # fmt: skip
        label = f"{region.name}, {geo.name}"
        if isinstance(region, MaskedRegion):
            example, reg = self.example(i)  # registered global basis
            counterpart = MaskedRegion(example.basis, ex_idx, name=label)
        else:
            k = ss.m + EXAMPLE_EXTRA_MODES
            counterpart = LocalRegion(
                geo.basis_surface, ex_idx, k, comm=self.comm, lumped=ss.lumped, name=label
            )
            if counterpart.basis.n_vertices <= k:
                raise ValueError(
                    f"{where}: example {i}'s region has {counterpart.basis.n_vertices} "
                    f"vertices; {k} local modes need more"
                )
            reg = None
            if ss.registration != "none":
                corr = self._correspondences(i, geo)
                counterpart, reg = register_region(
                    region,
                    counterpart,
                    corr,
                    m=ss.m,
                    method=ss.registration,
                    mu=ss.mu,
                    comm=self.comm,
                    **self._register_kw,
                )
        self.region_registrations.append((r.name, i, reg))
        return RegionExample(counterpart, positions=geo.pose, rest=geo.rest, name=label)
