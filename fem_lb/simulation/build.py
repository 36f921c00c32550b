"""Building a simulation: the scene checked, the body and the shape space.

Usage (what :class:`~fem_lb.simulation.Simulation` does)::

    check_scene(scene)
    points, tets = object_mesh(scene.object.source)
    body = build_body(scene, comm, points, tets)
    space = build_shape_space(scene, comm, points, tets, body.surface)

:func:`build_body` and :func:`build_shape_space` are collective: every rank builds the same
(redundant) shape space, the body is distributed. docs/design/simulation.md describes the
stages.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from mpi4py import MPI

from fem_lb.body import SoftBody
from fem_lb.control import SurfaceCoupling
from fem_lb.geometry import SurfaceMesh, TetMesh, from_meshio, tet_volumes
from fem_lb.interpolation import ExampleInterpolator, RegionalInterpolator
from fem_lb.registration import Registration, alignment_correlation, check_registration
from fem_lb.scene import BODY_SOLVER_KEYS, OFF, Region, Scene
from fem_lb.shape_space import Example, LocalRegion, MaskedRegion, ShapeBasis, VolumeBasis
from fem_lb.simulation.checks import (
    ObjectNumbering,
    check_obstacles,
    check_pose_order,
    check_rest_drift,
    check_tet_mesh,
    check_time,
    generator_rest_shape,
    region_vertices,
)
from fem_lb.simulation.correspondences import _region_on, parts_on_surface
from fem_lb.simulation.examples import (
    CacheDir,
    ExampleFactory,
    _tet_mesh,
    object_mesh,
    restrict_to_parts,
)
from fem_lb.spectra import Spectrum, eigenpairs, volume_eigenpairs

__all__ = [
    "ShapeSpaceSetup",
    "build_body",
    "build_shape_space",
    "check_scene",
    "initial_state",
    "object_numbering",
]


# ---------------------------------------------------------------------------------------
# the body
# ---------------------------------------------------------------------------------------
def check_scene(scene: Scene) -> None:
    """Refuse (one line) what a simulation does not support.

    Raises:
        ValueError: ``[[regions]]`` with ``transfer = "volumetric"``, with
            ``[[triggers]]`` or with ``degree`` 2, 3; ``surface_h`` with
            ``transfer = "volumetric"``.
    """
    volumetric = bool(scene.examples) and scene.shape_space.transfer == "volumetric"
    if scene.regions and volumetric:
        raise ValueError(
            f"{scene.path}: [[regions]] (local examples, Sec. 7) need transfer = 'kernel' "
            "(the region bases live on the surface)"
        )
    if scene.regions and scene.triggers:
        raise ValueError(
            f"{scene.path}: [[triggers]] do not apply to [[regions]] (every region has its "
            "own fixed examples); remove one of them"
        )
    if scene.regions and scene.shape_space.degree != 1:
        raise ValueError(
            f"{scene.path}: [[regions]] (local examples, Sec. 7) need [shape_space] degree = 1"
        )
    if volumetric and scene.shape_space.parts:
        raise ValueError(
            f"{scene.path}: [shape_space] parts needs transfer = 'kernel' (it restricts the "
            "eigen-surface); remove it"
        )
    if volumetric and scene.object.surface_h is not None:
        raise ValueError(
            f"{scene.path}: [object] surface_h does not apply to transfer = 'volumetric' "
            "(the eigenfunctions are computed on the tet mesh); remove it"
        )
    check_time(scene)


def _object_files(scene: Scene) -> list[Region]:
    """The scene's vertex-file regions on the object."""
    regions = [f.region for f in scene.forces] + [d.region for d in scene.dirichlet]
    regions += [s.region for s in scene.springs]
    regions += [r.region for r in scene.regions]
    regions += [c.object for ex in scene.examples for c in ex.correspondences]
    return [r for r in regions if r.vertices is not None]


def object_numbering(scene: Scene, n_points: int) -> ObjectNumbering:
    """How the scene's vertex files number the object (the file's points; the file is
    read again only when a vertex file is used on a mesh-file object)."""
    src = scene.object.source
    if src.path is None or not _object_files(scene):
        return ObjectNumbering(n_points, None, src.describe())
    _, _, kept, n_file, _ = _tet_mesh(src)
    return ObjectNumbering(n_file, kept, str(src.path))


def _selected(
    region: Region, points: np.ndarray, numbering: ObjectNumbering, where: str
) -> np.ndarray:
    """A scene region's vertices of ``points``: a box evaluated here (the body takes the
    result, so it never calls back into the scene), a vertex file as its indices (mapped
    from the file's numbering, :func:`~fem_lb.simulation.checks.region_vertices`)."""
    if region.box is not None:
        return np.asarray(region.contains(points))
    return region_vertices(region, numbering, where)


def initial_state(
    scene: Scene, points: np.ndarray, tets: np.ndarray
) -> tuple[np.ndarray, np.ndarray] | None:
    """The scene's ``[initial]`` placement: ``(positions, velocities)`` of every vertex
    (:meth:`~fem_lb.scene.Initial.place` about the volume-weighted centroid), or ``None``
    without ``[initial]``."""
    if scene.initial is None:
        return None
    vol = np.abs(tet_volumes(points, tets))
    weights = np.bincount(
        np.asarray(tets).ravel(), weights=np.repeat(vol / 4.0, 4), minlength=len(points)
    )
    return scene.initial.place(points, weights)


def build_body(
    scene: Scene,
    comm: MPI.Intracomm,
    points: np.ndarray,
    tets: np.ndarray,
    options: Mapping[str, Any] | None = None,
) -> SoftBody:
    """The scene's :class:`~fem_lb.body.SoftBody` with only the terms the scene lists.

    Args:
        scene: The scene.
        comm: The body's communicator.
        points: ``(N, 3)`` rest positions (:func:`object_mesh`).
        tets: ``(C, 4)`` tetrahedra.
        options: Extra keyword arguments of :class:`~fem_lb.body.SoftBody`; the scene's
            ``[solver]`` table is its ``options``, its body keys override their defaults.

    Raises:
        ValueError: The set-up checks of :mod:`fem_lb.simulation.checks` (an exploded tet
            mesh, a body inside an obstacle where ``[initial]`` places it, a vertex file
            past the mesh), a ``[[dirichlet]]``, ``[[forces]]`` or ``[[springs]]`` region
            that holds no vertex.
    """
    sc, mat = scene, scene.material
    check_tet_mesh(points, tets, sc.object.source.describe())
    start = initial_state(sc, points, tets)
    check_obstacles(sc, points if start is None else start[0], tets)
    numbering = object_numbering(sc, len(points))
    extra = dict(options or {})
    for key in BODY_SOLVER_KEYS:  # [solver] keys of the body: "none"
        value = getattr(sc, key)  # switches the feature off, absent keeps its default
        if value is not None:
            extra.setdefault(key, None if value == OFF else value)
    body = SoftBody(
        comm,
        points,
        tets,
        material=mat.model,
        E=mat.E,
        nu=mat.nu,
        rho=mat.rho,
        name=sc.name,
        options=dict(sc.solver),
        max_halvings=sc.time.max_halvings,
        **extra,
    )
    if start is not None:  # before the springs: they attach where the body starts
        body.set_state(start[0] - points, start[1])
    if mat.damped:
        body.add_damping(mat.mass_damping, mat.stiffness_damping)
    if sc.gravity is not None:
        body.add_gravity(sc.gravity.g)
    if sc.ground is not None:
        g = sc.ground
        body.add_ground(g.height, g.kappa, friction=g.friction, slip_velocity=g.slip_velocity)
    for w in sc.walls:
        body.add_wall(
            w.normal, w.offset, w.kappa, friction=w.friction, slip_velocity=w.slip_velocity
        )
    for s in sc.spheres:
        body.add_sphere_obstacle(s.path.position, s.radius, s.kappa)
    for s in sc.tori:
        body.add_torus_obstacle(s.path.position, s.axis, s.major_radius, s.minor_radius, s.kappa)
    for b in sc.boxes:
        rotation = None if b.rotate is None else b.rotate.matrix()
        body.add_box_obstacle(b.path.position, b.half_extents, b.kappa, rotation=rotation)
    for i, f in enumerate(sc.forces):
        where = f"{sc.path}: [[forces]] {i}"
        mask = body.vertex_mask(_selected(f.region, points, numbering, where))
        if not mask.any():
            raise ValueError(f"{where}: region {f.region.describe()} holds no vertex")
        body.add_drag(mask, f.force, f.t_start, f.t_end, kind=f.kind)
    for i, sp in enumerate(sc.springs):
        where = f"{sc.path}: [[springs]] {i}"
        mask = body.vertex_mask(_selected(sp.region, points, numbering, where))
        if not mask.any():
            raise ValueError(f"{where}: region {sp.region.describe()} holds no vertex")
        body.add_spring(mask, sp.path.position, sp.stiffness, sp.t_start, sp.t_end)
    for i, d in enumerate(sc.dirichlet):  # at t = 0: value + velocity t (later entries win)
        where = f"{sc.path}: [[dirichlet]] {i}"
        mask = body.vertex_mask(_selected(d.region, points, numbering, where))
        if not mask.any():
            raise ValueError(f"{where}: region {d.region.describe()} holds no vertex")
        body.add_dirichlet(mask, d.value, velocity=d.velocity)
    if sc.examples:
        body.add_control(sc.shape_space.alpha)
    return body


# ---------------------------------------------------------------------------------------
# the shape space
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ShapeSpaceSetup:
    """What :func:`build_shape_space` built (the defaults: a scene without examples).

    Attributes:
        surface: The eigen-surface (the tet boundary when volumetric).
        coupling: :class:`~fem_lb.control.SurfaceCoupling` (``None`` when volumetric).
        spectrum: The object's eigenpairs.
        basis: The object's :class:`~fem_lb.shape_space.ShapeBasis` (or
            :class:`~fem_lb.shape_space.VolumeBasis`).
        examples: The :class:`~fem_lb.shape_space.Example` of every scene example (empty
            with ``[[regions]]``).
        registrations: The :class:`~fem_lb.registration.Registration` of every example
            (``None`` where none was run).
        regions: ``name -> LocalRegion | MaskedRegion`` of the scene's ``[[regions]]``.
        region_registrations: See :attr:`ExampleFactory.region_registrations`.
        interpolator: The :class:`~fem_lb.interpolation.ExampleInterpolator` (a
            :class:`~fem_lb.interpolation.RegionalInterpolator` with ``[[regions]]``).
    """

    surface: SurfaceMesh | None = None
    coupling: SurfaceCoupling | None = None
    spectrum: Spectrum | None = None
    basis: ShapeBasis | VolumeBasis | None = None
    examples: list[Example] = field(default_factory=list)
    registrations: list[Registration | None] = field(default_factory=list)
    regions: dict[str, LocalRegion | MaskedRegion] = field(default_factory=dict)
    region_registrations: list[tuple[str, int, Registration | None]] = field(default_factory=list)
    interpolator: ExampleInterpolator | RegionalInterpolator | None = None


def build_shape_space(
    scene: Scene,
    comm: MPI.Intracomm,
    points: np.ndarray,
    tets: np.ndarray,
    boundary: SurfaceMesh,
    *,
    cache_dir: CacheDir = None,
    user_surface: SurfaceMesh | None = None,
    object_parts: Mapping[str, np.ndarray] | None = None,
) -> ShapeSpaceSetup:
    """The object's eigenpairs, basis, examples and interpolator. Collective.

    Args:
        scene: The scene (checked by :func:`check_scene`).
        comm: Communicator of the eigenproblems (every rank gets the same result).
        points: ``(N, 3)`` rest positions of the object's tet mesh.
        tets: ``(C, 4)`` its tetrahedra.
        boundary: The tet boundary (:attr:`~fem_lb.body.SoftBody.surface`).
        cache_dir: Registration cache (:data:`CacheDir`).
        user_surface: The user's own surface of a surface-file object
            (:attr:`~fem_lb.simulation.mesh_sources.ObjectMesh.surface`): the eigen-surface,
            coupled to the tets by the barycentric map (as ``surface_h``).
        object_parts: The object's named parts (name -> tet-mesh vertices,
            :attr:`~fem_lb.simulation.mesh_sources.ObjectMesh.parts`).

    Raises:
        ValueError: Meshes too coarse for ``m``, bad regions or correspondences.
    """
    if not scene.examples:
        return ShapeSpaceSetup()
    if scene.shape_space.transfer == "volumetric":
        return _volume_space(scene, comm, points, tets, boundary, cache_dir, object_parts)
    return _surface_space(
        scene, comm, points, tets, boundary, cache_dir, user_surface, object_parts
    )


def _volume_space(
    scene: Scene,
    comm: MPI.Intracomm,
    points: np.ndarray,
    tets: np.ndarray,
    boundary: SurfaceMesh,
    cache_dir: CacheDir,
    object_parts: Mapping[str, np.ndarray] | None = None,
) -> ShapeSpaceSetup:
    """:func:`build_shape_space` on the eigenfunctions of the tet mesh (Sec. 5.3, last
    paragraph): coefficients with the volume mass, the target energy on the tet boundary,
    the displacement at every volume vertex (no coupling)."""
    sc, ss = scene, scene.shape_space
    if ss.m >= len(points) - 1:
        raise ValueError(f"{sc.path}: m = {ss.m} needs a tet mesh with more vertices")
    numbering = object_numbering(sc, len(points))
    if numbering.kept is not None and _object_files(sc):
        raise ValueError(
            f"{sc.path}: {numbering.name} has points no tetrahedron uses; with transfer = "
            "'volumetric' its vertex files would be numbered ambiguously: remove the unused "
            "points from the file"
        )
    name = f"{sc.name} tet mesh"
    spectrum = volume_eigenpairs(
        points,
        tets,
        ss.m,
        comm=comm,
        lumped=ss.lumped,
        name=name,
        complete_clusters=True,
        degree=ss.degree,
    )
    mesh = TetMesh(
        points,
        tets,
        name,
        boundary_rows=np.asarray(boundary.volume_vertices, dtype=np.int64),
        boundary_triangles=np.asarray(boundary.corner_triangles, dtype=np.int64),
    )
    basis = VolumeBasis(None, None, spectrum, ss.m, mesh=mesh)
    factory = ExampleFactory(
        sc, comm, points, tets, boundary, spectrum, basis, None, cache_dir, object_parts
    )
    examples, regs, interp = _global_examples(sc, basis, factory, shell=basis.shell)
    return ShapeSpaceSetup(boundary, None, spectrum, basis, examples, regs, interpolator=interp)


def _surface_space(
    scene: Scene,
    comm: MPI.Intracomm,
    points: np.ndarray,
    tets: np.ndarray,
    boundary: SurfaceMesh,
    cache_dir: CacheDir,
    user_surface: SurfaceMesh | None = None,
    object_parts: Mapping[str, np.ndarray] | None = None,
) -> ShapeSpaceSetup:
    """:func:`build_shape_space` on the eigen-surface (the tet boundary, the user's surface
    of a surface-file object, or the ``surface_h`` mesh of the object's generator), global
    or local (``[[regions]]``) examples."""
    sc, ss = scene, scene.shape_space
    src = sc.object.source
    surface = boundary if user_surface is None else user_surface
    if sc.object.surface_h is not None:
        kw = dict(src.kwargs(), h=sc.object.surface_h)
        surface = from_meshio(src.function(**kw), name=f"{sc.name} eigen-surface")
    if ss.parts:  # the eigen-surface of the named parts only; the whole body is simulated
        surface, _ = restrict_to_parts(
            surface, parts_on_surface(surface, object_parts), ss.parts,
            f"{sc.path}: [shape_space]", "the object's mesh",
        )  # fmt: skip
    try:
        coupling = SurfaceCoupling(points, boundary, surface, radius=ss.kernel_radius)
    except ValueError as exc:
        raise ValueError(f"{sc.path}: {exc}") from None
    if ss.m >= surface.n_vertices:
        raise ValueError(f"{sc.path}: m = {ss.m} needs a surface with more vertices")
    spectrum = eigenpairs(
        surface, ss.m, comm=comm, lumped=ss.lumped, complete_clusters=True, degree=ss.degree
    )
    basis = ShapeBasis(surface, spectrum, ss.m)
    index_of = None  # file point of the tet mesh -> eigen-surface vertex (-1: interior)
    if coupling.identity:
        index_of = np.full(len(points), -1, dtype=np.int64)
        index_of[surface.volume_vertices] = np.arange(surface.n_vertices)
        numbering = object_numbering(sc, len(points))
        if numbering.kept is not None:  # vertex files number the file's points
            file_index = np.full(numbering.n_file, -1, dtype=np.int64)
            file_index[numbering.kept] = index_of
            index_of = file_index
    factory = ExampleFactory(
        sc, comm, points, tets, surface, spectrum, basis, index_of, cache_dir, object_parts
    )
    if not sc.regions:
        examples, regs, interp = _global_examples(sc, basis, factory)
        return ShapeSpaceSetup(
            surface, coupling, spectrum, basis, examples, regs, interpolator=interp
        )
    regions, interp = _regional(sc, comm, surface, basis, coupling, index_of, factory)
    return ShapeSpaceSetup(
        surface,
        coupling,
        spectrum,
        basis,
        regions=regions,
        region_registrations=factory.region_registrations,
        interpolator=interp,
    )


def _global_examples(
    scene: Scene,
    basis: ShapeBasis | VolumeBasis,
    factory: ExampleFactory,
    shell: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[list[Example], list[Registration | None], ExampleInterpolator]:
    """Every scene example and the interpolator over the scene's example sets (initial set
    first; ``shell``: the target energy's surface, as the interpolator's)."""
    examples, registrations = [], []
    for i in range(len(scene.examples)):
        _check_pose(scene, factory, i)
        example, reg = factory.example(i)
        if reg is not None:
            _check_registered(scene, i, basis, example, reg)
        examples.append(example)
        registrations.append(reg)
    sets = scene.example_sets
    order = [scene.initial_set] + [k for k in sets if k != scene.initial_set]
    interp = ExampleInterpolator(
        basis,
        {k: [examples[i] for i in sets[k]] for k in order},
        rotation_invariant=scene.shape_space.rotation_invariant,
        linear=scene.shape_space.interpolation == "linear",
        shell=shell,
    )
    return examples, registrations, interp


def _check_registered(
    scene: Scene, i: int, basis: ShapeBasis | VolumeBasis, example: Example, reg: Registration
) -> None:
    """Refuse (one line, before the run) example ``i``'s registration where it is too poor
    to simulate (:func:`~fem_lb.registration.check_registration`: a mode its
    correspondences do not see, or one that disagrees with the shapes' alignment); an
    absolute example (a mesh file or a generator) whose rest shape, the object's, would move
    the body (:func:`~fem_lb.simulation.checks.check_rest_drift`)."""
    m = basis.m
    corr = alignment_correlation(
        basis.surface, basis.eigenvectors, basis.mass, example.basis.surface,
        example.basis.eigenvectors[:, :m],
    )  # fmt: skip
    where = f"{scene.path}: [examples[{i}]]"
    check_registration(reg, where, alignment=corr)
    if not example.relative:
        known = generator_rest_shape(scene.object.source, scene.examples[i].source)
        check_rest_drift(basis, example.basis, where, known=known)


def _check_pose(scene: Scene, factory: ExampleFactory, i: int) -> None:
    """Refuse a relative surface example whose pose numbers its vertices otherwise than
    its rest (:func:`~fem_lb.simulation.checks.check_pose_order`)."""
    ex = scene.examples[i]
    if ex.mode != "relative":
        return
    if not factory.volumetric:
        g = factory.geometry(i)
        check_pose_order(g.rest, g.pose, g.base.corner_triangles, g.where)
        return
    if replace(ex.source, deform=None) == replace(ex.rest, deform=None):
        return  # one mesh, posed by its deform: the same order
    rest, tets = object_mesh(ex.rest)
    pose, _ = object_mesh(ex.source)
    if len(pose) == len(rest):  # else the factory refuses the pair
        faces = np.concatenate([tets[:, [0, 1, 2]], tets[:, [0, 1, 3]], tets[:, [0, 2, 3]]])
        check_pose_order(rest, pose, faces, f"{scene.path}: [examples[{i}]]")


def _regional(
    scene: Scene,
    comm: MPI.Intracomm,
    surface: SurfaceMesh,
    basis: ShapeBasis,
    coupling: SurfaceCoupling,
    index_of: np.ndarray | None,
    factory: ExampleFactory,
) -> tuple[dict[str, LocalRegion | MaskedRegion], RegionalInterpolator]:
    """Local examples (Sec. 7): every ``[[regions]]`` entry a
    :class:`~fem_lb.shape_space.LocalRegion` of the eigen-surface (``local_eigenfunctions =
    true``) or a :class:`~fem_lb.shape_space.MaskedRegion` (``false``) with its own
    examples (:meth:`ExampleFactory.region_example`), interpolated separately."""
    sc, ss = scene, scene.shape_space
    regions, examples = {}, {}
    for r in sc.regions:
        where = f"{sc.path}: region {r.name!r}"
        if r.region.vertices is not None and not coupling.identity:
            raise ValueError(
                f"{where}: vertex files need the tet boundary as eigen-surface "
                "(no surface_h); use a box"
            )
        idx = _region_on(r.region, surface.vertices, index_of, where, factory.surface_parts,
                         "the object's eigen-surface")  # fmt: skip
        label = f"{sc.name} region {r.name}"
        if r.local_eigenfunctions:
            region = LocalRegion(surface, idx, ss.m, comm=comm, lumped=ss.lumped, name=label)
            if region.basis.n_vertices <= ss.m:
                raise ValueError(
                    f"{where}: m = {ss.m} needs a region with more than "
                    f"{region.basis.n_vertices} vertices"
                )
        else:
            region = MaskedRegion(basis, idx, name=label)
            if region.triangles.size == 0:
                raise ValueError(f"{where}: no triangle of the eigen-surface lies in the region")
        regions[r.name] = region
        for i in r.indices:
            _check_pose(sc, factory, i)
        examples[r.name] = [factory.region_example(i, r, region, where) for i in r.indices]
    interp = RegionalInterpolator(regions, examples, rotation_invariant=ss.rotation_invariant)
    return regions, interp
