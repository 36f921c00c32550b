"""The simulation: a scene's body, examples and control stepped in time."""

from __future__ import annotations

import math
import os
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from fem_lb.control.coupling import SurfaceCoupling
from fem_lb.geometry.simplices import tet_volumes
from fem_lb.parallel import info, log
from fem_lb.scene import Scene
from fem_lb.simulation.build import (
    EXAMPLE_EXTRA_MODES,
    _example_poses,
    _is_scale,
    _length,
    _mesh_key,
    _posed,
    _Side,
    _source_surface,
    _tet_mesh,
    object_mesh,
)
from fem_lb.simulation.correspondences import (
    VOLUME_BAR_GROUPS,
    _file_index,
    _indicator_on,
    _region_on,
    bar_correspondences,
)
from fem_lb.simulation.output import RunSummary, StepRecord, _Output, _Progress

__all__ = [
    "Simulation",
    "body_terms",
    "twist_angle",
]


# ---------------------------------------------------------------------------------------
# body terms
# ---------------------------------------------------------------------------------------
def body_terms(body) -> tuple[str, ...]:
    """Names of the terms assembled in a :class:`~fem_lb.body.SoftBody`'s potential.

    The body's read-only :attr:`~fem_lb.body.SoftBody.terms`: ``elasticity`` and
    ``inertia`` always; ``damping``, ``gravity``, ``ground``, ``walls``, ``friction``,
    ``spheres``, ``forces`` (drags), ``dirichlet`` and ``control`` only when added.
    """
    return tuple(body.terms)


def twist_angle(rest: np.ndarray, current: np.ndarray, vertices: np.ndarray) -> float:
    """Rotation (degrees, right-hand rule about +x) of a cross-section's vertices.

    The least-squares 2-D rotation of the ``(y, z)`` coordinates (centred) from ``rest`` to
    ``current`` of the given vertices.
    """
    p0 = rest[vertices][:, 1:] - rest[vertices][:, 1:].mean(axis=0)
    p = current[vertices][:, 1:] - current[vertices][:, 1:].mean(axis=0)
    cross = float(np.sum(p0[:, 0] * p[:, 1] - p0[:, 1] * p[:, 0]))
    return math.degrees(math.atan2(cross, float(np.sum(p0 * p))))


# ---------------------------------------------------------------------------------------
# the simulation
# ---------------------------------------------------------------------------------------
class Simulation:
    """A scene's body, shape space and examples, stepped in time. Collective.

    Args:
        scene: The validated scene.
        comm: MPI communicator (default ``COMM_WORLD``); every rank builds the same
            (redundant) shape space, the body is distributed.
        cache_dir: Registration cache (``None``: :func:`fem_lb.registration.register`'s
            default ``.fem_lb_cache``; ``False``: no cache).
        body_options: Extra keyword arguments of :class:`~fem_lb.body.SoftBody` (e.g.
            ``assembly="ufl"``); the scene's ``[solver]`` table is its ``options``.
        progress: Show a progress bar (``None``: when standard error is a terminal).

    Raises:
        ValueError: Parts of a scene this class does not support (local example regions
            with triggers or the volumetric transfer;
            ``surface_h`` with the volumetric transfer), an example that needs
            correspondences and has none.

    Attributes:
        scene: The scene.
        comm: The communicator.
        body: The :class:`~fem_lb.body.SoftBody`.
        coupling: :class:`SurfaceCoupling` (``None`` without examples).
        surface: The eigen-surface (``None`` without examples).
        basis: The object's :class:`~fem_lb.shape_space.ShapeBasis` (``None`` without).
        examples: The :class:`~fem_lb.shape_space.Example` of every scene example.
        registrations: The :class:`~fem_lb.registration.Registration` of every example
            (``None`` where none was run).
        regions: ``name -> LocalRegion | MaskedRegion`` of the scene's ``[[regions]]``
            (empty without).
        region_registrations: ``(region name, example index, Registration or None)`` of
            every region example on another mesh than the object's.
        interpolator: The :class:`~fem_lb.interpolation.ExampleInterpolator` (a
            :class:`~fem_lb.interpolation.RegionalInterpolator` with ``[[regions]]``; ``None``
            without examples).
        terms: What was added to the body, in order.
        records: :class:`StepRecord` of every step taken.
        setup_seconds: Wall time of the constructor.
    """

    def __init__(
        self,
        scene: Scene,
        comm=None,
        *,
        cache_dir: str | os.PathLike | None | bool = None,
        body_options: Mapping[str, Any] | None = None,
        progress: bool | None = None,
    ):
        from mpi4py import MPI

        t0 = time.perf_counter()
        self.scene = scene
        self.comm = comm or MPI.COMM_WORLD
        self.progress = progress
        self._cache_dir = cache_dir
        self.volumetric = bool(scene.examples) and scene.shape_space.transfer == "volumetric"
        if scene.regions:
            self._check_regions()
        if self.volumetric and scene.object.surface_h is not None:
            raise ValueError(
                f"{scene.path}: [object] surface_h does not apply to transfer = 'volumetric' "
                "(the eigenfunctions are computed on the tet mesh); remove it"
            )
        self.points, self.tets = object_mesh(scene.object.source)
        self.terms: list[str] = []
        self._build_body(dict(body_options or {}))
        self.size = float(np.ptp(self.points, axis=0).max())
        vol = self._tet_volumes()
        self._vertex_mass = np.bincount(
            self.tets.ravel(), weights=np.repeat(vol / 4.0, 4), minlength=len(self.points)
        )
        self.coupling = self.surface = self.basis = self.interpolator = None
        self.regions: dict = {}
        self.region_registrations: list = []
        self.examples: list = []
        self.registrations: list = []
        self._example_cache: dict[int, dict[str, Any]] = {}
        if scene.examples:
            self._build_shape_space()
        self.records: list[StepRecord] = []
        self.switches: list[tuple[int, str]] = []
        _ = self.body.snes  # compile the forms and assemble the constant parts now
        self._u = self.body.displacement()  # zero, or the clamps' prescribed values
        self._centroid = self.centroid()
        self.setup_seconds = time.perf_counter() - t0
        info(self.comm, "%s: set up in %.2f s (%s)", scene.name, self.setup_seconds,
             ", ".join(self.terms))  # fmt: skip

    # ------------------------------------------------------------------ set-up
    def _tet_volumes(self) -> np.ndarray:
        return np.abs(tet_volumes(self.points, self.tets))

    def _build_body(self, extra: dict[str, Any]) -> None:
        from fem_lb.body import SoftBody
        from fem_lb.scene import OFF

        sc, mat = self.scene, self.scene.material
        for key in ("refresh_ratio", "velocity_tol"):  # [solver] keys of the body: "none"
            value = getattr(sc, key)  # switches the feature off, absent keeps its default
            if value is not None:
                extra.setdefault(key, None if value == OFF else value)
        self.body = body = SoftBody(
            self.comm,
            self.points,
            self.tets,
            material=mat.model,
            E=mat.E,
            nu=mat.nu,
            rho=mat.rho,
            name=sc.name,
            options=dict(sc.solver),
            max_halvings=sc.time.max_halvings,
            **extra,
        )
        if mat.damped:
            body.add_damping(mat.mass_damping, mat.stiffness_damping)
            self.terms.append("damping")
        if sc.gravity is not None:
            body.add_gravity(sc.gravity.g)
            self.terms.append("gravity")
        if sc.ground is not None:
            g = sc.ground
            body.add_ground(g.height, g.kappa, friction=g.friction, slip_velocity=g.slip_velocity)
            self.terms.append("ground")
            if g.friction > 0:
                self.terms.append("friction")
        for w in sc.walls:
            body.add_wall(w.normal, w.offset, w.kappa)
        if sc.walls:
            self.terms.append("walls")
        for s in sc.spheres:
            body.add_sphere_obstacle(s.path.position, s.radius, s.kappa)
        if sc.spheres:
            self.terms.append("spheres")
        for f in sc.forces:
            body.add_drag(f.region.selection(), f.force, f.t_start, f.t_end)
        if sc.forces:
            self.terms.append("forces")
        if sc.dirichlet:
            for d in sc.dirichlet:  # at t = 0: value + velocity t (later entries win)
                mask = body.vertex_mask(d.region.selection())
                if not mask.any():
                    raise ValueError(
                        f"{sc.path}: [[dirichlet]] region {d.region.describe()} holds no vertex"
                    )
                body.add_dirichlet(mask, d.value, velocity=d.velocity)
            self.terms.append("dirichlet")
        if sc.examples:
            body.add_control(sc.shape_space.alpha)
            self.terms.append("control")

    def _warn(self, msg: str) -> None:
        if self.comm.rank == 0:
            log.warning("%s: %s", self.scene.name, msg)

    def _register_kwargs(self) -> dict[str, Any]:
        if self._cache_dir is False:
            return {"cache": False}
        if self._cache_dir is None or self._cache_dir is True:
            return {}
        return {"cache_dir": self._cache_dir}

    def _build_shape_space(self) -> None:
        from fem_lb.geometry import from_meshio
        from fem_lb.shape_space import ShapeBasis
        from fem_lb.spectra import eigenpairs

        sc, ss = self.scene, self.scene.shape_space
        if self.volumetric:
            self._build_volume_space()
            return
        src = sc.object.source
        if sc.object.surface_h is not None:
            kw = dict(src.kwargs(), h=sc.object.surface_h)
            surface = from_meshio(src.function(**kw), name=f"{sc.name} eigen-surface")
        else:
            surface = self.body.surface
        self.coupling = SurfaceCoupling(
            self.points, self.body.surface, surface, radius=ss.kernel_radius
        )
        self.surface = surface
        if ss.m >= surface.n_vertices:
            raise ValueError(f"{sc.path}: m = {ss.m} needs a surface with more vertices")
        self.spectrum = eigenpairs(
            surface, ss.m, comm=self.comm, lumped=ss.lumped, complete_clusters=True
        )
        self.basis = ShapeBasis(surface, self.spectrum, ss.m)
        if sc.regions:
            self._build_regions()
            return
        self._build_interpolator(self._example)

    def _build_interpolator(self, make_example, shell=None) -> None:
        """Examples of every scene example (``make_example(i, ex) -> (Example, reg)``) and the
        interpolator over the scene's example sets (initial set first)."""
        from fem_lb.interpolation import ExampleInterpolator

        sc = self.scene
        for i, ex in enumerate(sc.examples):
            example, reg = make_example(i, ex)
            self.examples.append(example)
            self.registrations.append(reg)
        sets = sc.example_sets
        order = [sc.initial_set] + [k for k in sets if k != sc.initial_set]
        self.interpolator = ExampleInterpolator(
            self.basis,
            {k: [self.examples[i] for i in sets[k]] for k in order},
            rotation_invariant=sc.shape_space.rotation_invariant,
            shell=shell,
        )

    # ------------------------------------------------------------------ local regions
    def _check_regions(self) -> None:
        """Refuse (one line) what the local regions (Sec. 7) do not support."""
        sc = self.scene
        if self.volumetric:
            raise ValueError(
                f"{sc.path}: [[regions]] (local examples, Sec. 7) need transfer = 'kernel' "
                "(the region bases live on the surface)"
            )
        if sc.triggers:
            raise ValueError(
                f"{sc.path}: [[triggers]] do not apply to [[regions]] (every region has its "
                "own fixed examples); remove one of them"
            )

    def _build_regions(self) -> None:
        """Local examples (Sec. 7): every ``[[regions]]`` entry is a
        :class:`~fem_lb.shape_space.LocalRegion` of the eigen-surface (eigenpairs of its
        submesh, ``local_eigenfunctions = true``) or a
        :class:`~fem_lb.shape_space.MaskedRegion` (the region masked on the object's global
        eigenfunctions, ``false``), with its own examples, interpolated separately
        (:class:`~fem_lb.interpolation.RegionalInterpolator`). An example on the object's
        eigen-surface mesh is projected directly; one on another mesh gets a counterpart
        region there (:meth:`_region_example`)."""
        from fem_lb.interpolation import RegionalInterpolator
        from fem_lb.shape_space import LocalRegion, MaskedRegion

        sc, ss = self.scene, self.scene.shape_space
        obj = self.surface
        index_of = self._object_index()
        regions, examples = {}, {}
        for r in sc.regions:
            where = f"{sc.path}: region {r.name!r}"
            if r.region.vertices is not None and not self.coupling.identity:
                raise ValueError(
                    f"{where}: vertex files need the tet boundary as eigen-surface "
                    "(no surface_h); use a box"
                )
            idx = _region_on(r.region, obj.vertices, index_of, where)
            label = f"{sc.name} region {r.name}"
            if r.local_eigenfunctions:
                region = LocalRegion(obj, idx, ss.m, comm=self.comm, lumped=ss.lumped, name=label)
                if region.basis.n_vertices <= ss.m:
                    raise ValueError(
                        f"{where}: m = {ss.m} needs a region with more than "
                        f"{region.basis.n_vertices} vertices"
                    )
            else:
                region = MaskedRegion(self.basis, idx, name=label)
                if region.triangles.size == 0:
                    raise ValueError(
                        f"{where}: no triangle of the eigen-surface lies in the region"
                    )
            regions[r.name] = region
            examples[r.name] = [self._region_example(i, r, region, where) for i in r.indices]
        self.regions = regions
        self.interpolator = RegionalInterpolator(
            regions, examples, rotation_invariant=ss.rotation_invariant
        )

    def _object_index(self) -> np.ndarray | None:
        """Tet-mesh vertex -> eigen-surface vertex (``-1``: interior), or ``None`` when the
        eigen-surface is a separate mesh."""
        if not self.coupling.identity:
            return None
        obj = self.surface
        index_of = np.full(len(self.points), -1, dtype=np.int64)
        index_of[obj.volume_vertices] = np.arange(obj.n_vertices)
        return index_of

    def _example_geometry(self, i: int) -> dict[str, Any]:
        """Scene example ``i``'s meshes and poses (cached): ``base`` (undeformed mesh),
        ``basis_surface`` (its geometry: scaled by a ``scale`` deform), ``pose``, ``rest``
        (relative examples' rest pose, else ``None``), ``rest_src`` and ``same`` (whether
        it is the object's eigen-surface mesh, without a scale)."""
        if i in self._example_cache:
            return self._example_cache[i]
        sc, ex = self.scene, self.scene.examples[i]
        where = f"{sc.path}: [examples[{i}]]"
        name = f"example {i} ({ex.source.describe()})"
        rest_src = ex.rest if ex.mode == "relative" else ex.source
        base = _source_surface(rest_src, name)
        scale = rest_src.deform if _is_scale(rest_src.deform) else None
        pose, rest_pose = _example_poses(ex, base, rest_src, name, where)
        obj = self.surface
        same = (
            scale is None
            and base.n_vertices == obj.n_vertices
            and np.allclose(base.vertices, obj.vertices, rtol=0.0, atol=1e-12 * self.size)
        )
        out = {
            "base": base,
            "basis_surface": _posed(base, scale, _length(rest_src), name),
            "pose": pose,
            "rest": rest_pose,
            "rest_src": rest_src,
            "same": same,
            "name": name,
            "where": where,
        }
        self._example_cache[i] = out
        return out

    def _region_example(self, i: int, r, region, where: str):
        """Scene example ``i`` for the region ``r``: its coefficients (the object's own
        mesh: the region of the pose, projected), or a
        :class:`~fem_lb.shape_space.RegionExample` on the example's mesh. There the
        counterpart region is ``r.example_region`` (default ``r.region``'s box) on the
        example's undeformed mesh; a masked region is masked on the example's global basis
        registered to the object's (as a global example's); a local region's submesh
        eigenpairs (``m + 8``) are registered to the object region's with the example's
        correspondences restricted to the two regions
        (:func:`fem_lb.registration.register_region`)."""
        from fem_lb.registration import register_region
        from fem_lb.shape_space import LocalRegion, MaskedRegion, RegionExample

        sc, ss = self.scene, self.scene.shape_space
        geo = self._example_geometry(i)
        if geo["same"]:
            c = region.coefficients(geo["pose"])
            if geo["rest"] is not None:  # relative: the deformation, applied to the object
                c = region.rest_coefficients + (c - region.coefficients(geo["rest"]))
            return c
        spec = r.example_region if r.example_region is not None else r.region
        if spec.box is None and r.example_region is None:
            raise ValueError(
                f"{where}: example {i} is on another mesh than the object's; a vertex-file "
                "region needs 'example_region' (the region on the example's mesh)"
            )
        base = geo["base"]
        ex_idx = _region_on(spec, base.vertices, _file_index(base), f"{where}: example {i}")
        label = f"{region.name}, {geo['name']}"
        if isinstance(region, MaskedRegion):
            example, reg = self._example(i, sc.examples[i])  # registered global basis
            counterpart = MaskedRegion(example.basis, ex_idx, name=label)
        else:
            k = ss.m + EXAMPLE_EXTRA_MODES
            counterpart = LocalRegion(geo["basis_surface"], ex_idx, k, comm=self.comm,
                                      lumped=ss.lumped, name=label)  # fmt: skip
            if counterpart.basis.n_vertices <= k:
                raise ValueError(
                    f"{where}: example {i}'s region has {counterpart.basis.n_vertices} "
                    f"vertices; {k} local modes need more"
                )
            reg = None
            if ss.registration != "none":
                corr = self._correspondences(i, sc.examples[i], base, geo["rest_src"],
                                             geo["where"])  # fmt: skip
                counterpart, reg = register_region(
                    region, counterpart, corr, m=ss.m, method=ss.registration, mu=ss.mu,
                    comm=self.comm, **self._register_kwargs(),
                )  # fmt: skip
        self.region_registrations.append((r.name, i, reg))
        return RegionExample(counterpart, positions=geo["pose"], rest=geo["rest"], name=label)

    def _build_volume_space(self) -> None:
        """``transfer = "volumetric"``: eigenfunctions of the tet mesh (Sec. 5.3, last
        paragraph). Coefficients with the volume mass, the target energy on the tet
        boundary, the displacement at every volume vertex (no kernel transfer)."""
        from fem_lb.geometry import VolumeMesh
        from fem_lb.shape_space import VolumeBasis
        from fem_lb.spectra import volume_eigenpairs

        sc, ss = self.scene, self.scene.shape_space
        boundary = self.body.surface
        self.surface = boundary
        if ss.m >= len(self.points) - 1:
            raise ValueError(f"{sc.path}: m = {ss.m} needs a tet mesh with more vertices")
        self.spectrum = volume_eigenpairs(
            self.points, self.tets, ss.m, comm=self.comm, lumped=ss.lumped,
            name=f"{sc.name} tet mesh", complete_clusters=True,
        )  # fmt: skip
        mesh = VolumeMesh(
            self.points,
            self.tets,
            f"{sc.name} tet mesh",
            boundary_rows=np.asarray(boundary.volume_vertices, dtype=np.int64),
            boundary_triangles=np.asarray(boundary.corner_triangles, dtype=np.int64),
        )
        self.basis = VolumeBasis(None, None, self.spectrum, ss.m, mesh=mesh)
        self._build_interpolator(self._volume_example, shell=self.basis.shell)

    def _volume_example(self, i: int, ex):
        """The :class:`Example` of scene example ``i`` for ``transfer = "volumetric"`` and
        its registration (or ``None``): a tet mesh (generator built with ``volume=True``,
        or a ``.msh``/``.vtu`` file) posed by its ``deform`` and projected on volumetric
        eigenfunctions. The object's own tet mesh uses the object's basis (identity).
        Another mesh gets the ``m + 8`` volume eigenpairs of its (scaled) undeformed
        geometry, registered to the object's with the scene's ``registration``
        (:func:`fem_lb.registration.register` on the two tet meshes: P1 volume mass,
        correspondences selecting volume vertices, see :meth:`_volume_correspondences`);
        with ``registration = "none"`` they are used unregistered."""
        from fem_lb.geometry import VolumeMesh
        from fem_lb.registration import register
        from fem_lb.shape_space import Example, VolumeBasis
        from fem_lb.spectra import volume_eigenpairs

        sc, ss = self.scene, self.scene.shape_space
        where = f"{sc.path}: [examples[{i}]]"
        name = f"example {i} ({ex.source.describe()})"
        rest_src = ex.rest if ex.mode == "relative" else ex.source
        base_pts, base_tets, used, n_file = _tet_mesh(rest_src)
        scale = rest_src.deform if _is_scale(rest_src.deform) else None
        src_pts = base_pts
        if ex.mode == "relative" and _mesh_key(ex.source) != _mesh_key(rest_src):
            src_pts, _ = object_mesh(ex.source)
            if len(src_pts) != len(base_pts):
                raise ValueError(
                    f"{where}: a relative example needs the same mesh for the pose and its rest "
                    f"({len(src_pts)} and {len(base_pts)} vertices)"
                )

        def posed(pts, deform, source):
            return pts if deform is None else deform.apply(pts, _length(source))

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
        spec = volume_eigenpairs(basis_pts, base_tets, k, comm=self.comm, lumped=ss.lumped,
                                 name=name, complete_clusters=True)  # fmt: skip
        mesh = VolumeMesh(basis_pts, base_tets, name)
        reg = None
        if ss.registration != "none":
            corr = self._volume_correspondences(ex, base_pts, used, n_file, rest_src, where)
            reg = register(
                self.basis.surface,
                self.spectrum,
                mesh,
                spec,
                corr,
                m=ss.m,
                method=ss.registration,
                mu=ss.mu,
                comm=self.comm,
                **self._register_kwargs(),
            )
            spec = reg.spectrum
        basis = VolumeBasis(None, None, spec, ss.m, mesh=mesh)
        return Example(basis, positions=pose, rest=rest_pose, name=name), reg

    def _example(self, i: int, ex):
        """The :class:`Example` of scene example ``i`` and its registration (or ``None``)."""
        from fem_lb.registration import register
        from fem_lb.shape_space import Example, ShapeBasis
        from fem_lb.spectra import eigenpairs

        ss = self.scene.shape_space
        # the basis: eigenpairs of the example's geometry. A scale is geometry (the example
        # is a bar of another size: the projection removes it, Sec. 5.2); a twist or bend is
        # a pose, projected on the eigenfunctions of the unposed mesh -- as the object's
        # current configuration is projected on its rest eigenfunctions
        g = self._example_geometry(i)
        base, basis_surface, rest_src = g["base"], g["basis_surface"], g["rest_src"]
        pose, rest_pose, name, where = g["pose"], g["rest"], g["name"], g["where"]
        obj = self.surface
        if g["same"]:  # the example's mesh is the object's eigen-surface (no scale)
            return Example(self.basis, positions=pose, rest=rest_pose, name=name), None

        m = ss.m
        k = min(m + EXAMPLE_EXTRA_MODES, basis_surface.n_vertices - 2)
        spec = eigenpairs(
            basis_surface, k, comm=self.comm, lumped=ss.lumped, complete_clusters=True
        )
        reg = None
        if ss.registration != "none":
            corr = self._correspondences(i, ex, base, rest_src, where)
            reg = register(
                obj,
                self.spectrum,
                basis_surface,
                spec,
                corr,
                m=m,
                method=ss.registration,
                mu=ss.mu,
                comm=self.comm,
                **self._register_kwargs(),
            )
            spec = reg.spectrum
        basis = ShapeBasis(basis_surface, spec, m)
        return Example(basis, positions=pose, rest=rest_pose, name=name), reg

    def _correspondences(self, i, ex, base, rest_src, where):
        """Region pairs of scene example ``i`` on the eigen-surfaces (surface registration).

        Object regions on the eigen-surface's rest vertices; vertex (and indicator) files
        number the tet mesh's vertices (as ``[[dirichlet]]``) when the eigen-surface is its
        boundary. Example regions on the example's undeformed mesh ``base``.
        """
        obj = self.surface
        index_of = self._object_index()
        obj_side = _Side(
            obj.vertices,
            index_of,
            obj.volume_vertices if index_of is not None else None,
            len(self.points),
            "the object's tet mesh",
            files=index_of is not None,
        )
        if base.input_index is None:
            rows, n_file = np.arange(base.n_vertices), base.n_vertices
        else:
            rows = np.asarray(base.input_index, dtype=np.int64)
            n_file = int(np.max(base.input_index)) + 1
        ex_side = _Side(base.vertices, _file_index(base), rows, n_file, "the example's mesh")
        return self._region_pairs(ex, obj_side, ex_side, rest_src, where)

    def _volume_correspondences(self, ex, base_pts, used, n_file, rest_src, where):
        """Region pairs of a scene example on the tet meshes (volumetric registration).

        Regions select volume vertices (interior ones included): the object's on its rest
        tet mesh (files number its vertices, as ``[[dirichlet]]``), the example's on its
        undeformed tet mesh ``base_pts`` (files number the mesh file's points; ``used``:
        the file number of every point kept, ``None`` if all were). Bar generators without
        ``correspondences``: :func:`bar_correspondences` of the volume vertices, sectors in
        :data:`VOLUME_BAR_GROUPS` parts of the length.
        """
        n = len(self.points)
        obj_side = _Side(self.points, None, np.arange(n), n, "the object's tet mesh")
        index_of = None
        rows = np.arange(len(base_pts))
        if used is not None:
            index_of = np.full(n_file, -1, dtype=np.int64)
            index_of[used] = rows
            rows = np.asarray(used, dtype=np.int64)
        ex_side = _Side(base_pts, index_of, rows, n_file, "the example's tet mesh")
        return self._region_pairs(ex, obj_side, ex_side, rest_src, where,
                                  groups=VOLUME_BAR_GROUPS)  # fmt: skip

    def _region_pairs(self, ex, obj_side: _Side, ex_side: _Side, rest_src, where, groups=3):
        """The scene's ``correspondences`` of ``ex`` on two meshes, or (both bar generators)
        :func:`bar_correspondences` of their rest vertices (sectors in ``groups`` parts)."""
        obj_src = self.scene.object.source
        if ex.correspondences:
            out = []
            for j, c in enumerate(ex.correspondences):
                w = f"{where}.correspondences[{j}]"
                if (c.object.vertices or c.object.indicator) is not None and not obj_side.files:
                    raise ValueError(
                        f"{w}: object vertex/indicator files need the tet boundary as "
                        "eigen-surface (no surface_h); use a box"
                    )
                pair = []
                for region, side, what in ((c.object, obj_side, "object"),
                                           (c.example, ex_side, "example")):  # fmt: skip
                    if region.indicator is not None:
                        pair.append(_indicator_on(region, side.rows, side.n_file,
                                                  f"{w}: {what}", side.mesh))  # fmt: skip
                    else:
                        pair.append(_region_on(region, side.x, side.index_of,
                                               f"{where} {what} region {j}"))  # fmt: skip
                out.append(tuple(pair))
            return out
        if obj_src.generator is not None and rest_src.generator is not None:
            return bar_correspondences(obj_side.x, obj_src, ex_side.x, rest_src, groups=groups)
        raise ValueError(
            f"{where}: registration = {self.scene.shape_space.registration!r} needs "
            "correspondences (object and example are not both bar generators); add "
            "'correspondences' or set [shape_space] registration = 'none'"
        )

    # ------------------------------------------------------------------ state
    @property
    def t(self) -> float:
        """Current time."""
        return self.body.t

    @property
    def n_dofs(self) -> int:
        """Degrees of freedom of the body."""
        return self.body.n_dofs

    def body_terms(self) -> tuple[str, ...]:
        """The terms assembled in the body (:func:`body_terms`)."""
        return body_terms(self.body)

    def displacement(self) -> np.ndarray:
        """Current displacement ``(N, 3)`` (input order, every rank; no communication)."""
        return self._u

    def positions(self) -> np.ndarray:
        """Current positions ``(N, 3)`` (input order, every rank; no communication)."""
        return self.points + self._u

    def centroid(self, positions: np.ndarray | None = None) -> np.ndarray:
        """Mass centroid of the body (lumped vertex masses)."""
        x = self.positions() if positions is None else positions
        return self._vertex_mass @ x / self._vertex_mass.sum()

    # ------------------------------------------------------------------ stepping
    def step(self, h: float | None = None) -> StepRecord:
        """One time step (module docstring, run time 1-5). Collective.

        Args:
            h: Step size (default the scene's ``[time] h``).

        Returns:
            The :class:`StepRecord` (also appended to :attr:`records`).

        Raises:
            StepError: The body's step failed after its halvings; the state (and the
                interpolator's active set) is that of the step's start.
        """
        h = self.scene.time.h if h is None else float(h)
        t0 = time.perf_counter()
        u = self._u
        t_interp, its, set_name, weights = 0.0, 0, "", ()
        if self.interpolator is not None:
            ti = time.perf_counter()
            if self.volumetric:  # volume eigenfunctions: the displacement is volumetric
                res = self.interpolator.step(self.points + u)
                t_interp = time.perf_counter() - ti
                d = res.displacement
            else:
                res = self.interpolator.step(self.coupling.sample(u))
                t_interp = time.perf_counter() - ti
                d = self.coupling.spread(res.displacement)
            self.body.set_target_displacement(u + d)
            its, set_name = res.iterations, res.example_set
            weights = tuple(float(w) for w in res.weights)
        stats = self.body.step(h)
        self._u = self.body.displacement()
        switched = self._triggers()
        t_tot = time.perf_counter() - t0
        rec = StepRecord(
            step=len(self.records) + 1,
            t=self.body.t,
            h=h,
            t_interp_ms=1e3 * t_interp,
            t_tot_ms=1e3 * t_tot,
            newton_its=stats.newton_iterations,
            jacobians=stats.jacobian_assemblies,
            substeps=stats.substeps,
            halvings=stats.halvings,
            interp_its=its,
            example_set=set_name,
            weights=weights,
            switched_to=switched,
        )
        self.records.append(rec)
        return rec

    def _triggers(self) -> str | None:
        c_new = self.centroid()
        c_old, self._centroid = self._centroid, c_new
        if self.interpolator is None:
            return None
        switched = None
        axis = {"x": 0, "y": 1, "z": 2}
        for trig in self.scene.triggers:
            a, b, v = c_old[axis[trig.centroid_axis]], c_new[axis[trig.centroid_axis]], trig.crosses
            up = a < v <= b
            down = a > v >= b
            fire = {"up": up, "down": down, "either": up or down}[trig.direction]
            if fire and self.interpolator.current_set != trig.example_set:
                self.interpolator.use_set(trig.example_set)
                switched = trig.example_set
                self.switches.append((len(self.records) + 1, switched))
                info(self.comm, "%s: t = %.6g: centroid %s crossed %g, example set %r",
                     self.scene.name, self.body.t, trig.centroid_axis, v, switched)  # fmt: skip
        return switched

    # ------------------------------------------------------------------ running
    def run(self, steps: int | None = None, out_dir: str | os.PathLike | None = None) -> RunSummary:
        """Take ``steps`` steps (default the scene's) and write the scene's output. Collective.

        Args:
            steps: Number of steps.
            out_dir: Output directory (default the scene's ``[output] dir``; it must be the
                same path on every rank).

        Returns:
            The :class:`RunSummary` (its line is printed on rank 0).

        Raises:
            StepError: A step failed (after the files of the completed steps were closed).
        """
        n = self.scene.time.n_steps if steps is None else int(steps)
        out = Path(self.scene.output.dir if out_dir is None else out_dir)
        writer = _Output(self, out)
        writer.plan(n)
        first = len(self.records)
        bar = _Progress(n, self.comm.rank == 0, self.progress)
        t0 = time.perf_counter()
        error = None
        try:
            writer.start()
            for _ in range(n):
                rec = self.step()
                writer.after_step(rec)
                bar.update(rec)
        except BaseException as exc:
            error = f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
            raise
        finally:
            recs = self.records[first:]
            summary = RunSummary(
                scene=self.scene.name,
                steps=len(recs),
                t=self.body.t,
                seconds=time.perf_counter() - t0,
                t_interp_ms=float(np.median([r.t_interp_ms for r in recs])) if recs else 0.0,
                t_tot_ms=float(np.median([r.t_tot_ms for r in recs])) if recs else 0.0,
                newton_its=float(np.mean([r.newton_its for r in recs])) if recs else 0.0,
                error=error,
                switches=list(self.switches),
            )
            summary.files = writer.close(summary)
            bar.close(summary.line())
        return summary
