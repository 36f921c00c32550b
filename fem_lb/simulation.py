r"""A scene, simulated: the paper's pre-computation and run-time stages (Zhu, Li, Wang, Sec. 4).

:class:`Simulation` turns a validated :class:`fem_lb.scene.Scene` into a running
simulation and writes its output::

    scene = load_scene("scenes/bar_twist.toml")
    sim = Simulation(scene, MPI.COMM_WORLD)
    summary = sim.run()              # or sim.step() yourself, N times

Pre-computation (constructor, collective):

1. the body (:class:`fem_lb.body.SoftBody`) from the object's tetrahedral mesh (a whitelisted
   generator built with ``volume=True`` or a ``.msh``/``.vtu`` file), with **only** the terms
   the scene lists: Rayleigh damping, gravity, ground (with friction), walls, spheres, user
   drags, prescribed (fixed or moving) vertices and -- only with ``[[examples]]`` -- the
   example control :math:`W_p` (:meth:`SoftBody.add_control`); ``[solver]`` gives its
   PETSc options and Jacobian ``refresh_ratio``;
2. the object's eigen-surface: the boundary of the tet mesh, or (``[object] surface_h``) a
   separate surface mesh of the same generator, tied to the tet mesh by barycentric maps
   (:class:`SurfaceCoupling`); its ``m`` leading LB eigenpairs and
   :class:`~fem_lb.shape_space.ShapeBasis` (Sec. 5.1, 5.2);
3. every example (Sec. 6): its surface (generator + analytic ``deform``, or a mesh file),
   absolute or relative (a rest/deformed pair), with eigenpairs of its own geometry,
   registered to the object's with the scene's ``registration``
   (:func:`fem_lb.registration.register`). A ``scale`` deform is geometry (the basis is
   computed on the scaled mesh, so the projection removes the size, Sec. 5.2); a ``twist``
   or ``bend`` is a pose, projected on the eigenfunctions of the undeformed mesh, as the
   object's current configuration is projected on its rest eigenfunctions. Correspondences
   are the scene's region pairs (object regions on the eigen-surface's rest vertices; vertex
   and indicator files number the tet mesh's vertices, as ``[[dirichlet]]``; an indicator
   file's values become a :class:`~fem_lb.registration.Indicator`); without them, for generator
   examples of a generator object (bars along x), region pairs are made from the rest
   coordinates (:func:`bar_correspondences`: slabs along the axis and angular sectors of
   the cross-section). An example whose undeformed mesh *is* the object's eigen-surface is
   projected on the object's own basis (identity registration, exact);
4. the :class:`~fem_lb.interpolation.ExampleInterpolator` with one example set per scene set
   (the scene's ``initial_set`` active) and the surface -> volume displacement transfer
   (:class:`~fem_lb.transfer.KernelTransfer`, Sec. 5.3).

Run time, one :meth:`Simulation.step` (Sec. 4, run-time items 1-3):

1. the current surface positions :math:`x_s` (gathered from the body; identical on every rank);
2. :meth:`ExampleInterpolator.step` :math:`(x_s)`: weights (Eq. 7), target :math:`t` (Eq. 6),
   surface displacement :math:`d_s = \sum_i (t - c)^i f_i/\lambda_i` (Sec. 5.3) -- timed as
   ``t_interp``;
3. volume displacement :math:`d = T d_s` (kernel transfer), and the control target
   :math:`u_{target} = u + d`: the displacement of the *target configuration* from the rest
   state (:math:`W_p = \alpha\int\psi_{lin}(u - u_{target})` pulls :math:`u` towards it);
4. :meth:`SoftBody.step` :math:`(h)` (backward Euler, SNES, halving retries; a step that still
   fails raises :class:`~fem_lb.body.StepError` with the state of its start);
5. triggers: when the body's mass centroid crosses a plane the active example set changes
   (Fig. 11).

``t_tot`` is the whole step (items 1-5, no file output). The interpolation runs redundantly on
every rank (same input arrays, same result), so nothing is broadcast per step.

Output (:meth:`Simulation.run`, scene ``[output]``): ``displacement.bp`` (VTX, collective; the
displacement ``u`` at t = 0 and every ``every`` steps), ``steps.csv`` (one row per step,
written and flushed after the step succeeded: :data:`CSV_COLUMNS`), ``frames.png`` (a strip of
the body surface at a few times, rank 0, headless) and ``summary.json``. A failed step is never
written: the run stops, the files hold the completed steps, the error is re-raised. A progress
bar with ETA goes to standard error on rank 0 when it is a terminal; otherwise only a final
summary line.

``[shape_space] transfer = "volumetric"`` (Sec. 5.3, last paragraph): the eigenfunctions are
those of the tet mesh (:func:`fem_lb.volumetric.volume_eigenpairs`,
:class:`~fem_lb.shape_space.VolumeBasis`: coefficients with the P1 volume mass), the
discrete-shells target energy lives on the tet boundary (positions
:math:`X_s + (f/\lambda)[\text{boundary}](t - c_{rest})`), and the control displacement
:math:`\sum_i d^i f_i/\lambda_i` is evaluated at every volume vertex (no kernel transfer, no
:class:`SurfaceCoupling`). Examples are tet meshes posed by their ``deform``; the object's
own mesh uses the object's basis, another mesh its own volume eigenfunctions registered to
the object's (:func:`fem_lb.registration.register` on the tet meshes: P1 volume mass,
correspondence regions selecting volume vertices -- boxes among the rest tet vertices,
vertex/indicator files numbering the tet meshes' points -- or, for two bar generators,
:func:`bar_correspondences` of the volume vertices), or unregistered with
``registration = "none"``.

Local examples (``[[regions]]``, Sec. 7): every region is a
:class:`~fem_lb.shape_space.LocalRegion` of the eigen-surface (``local_eigenfunctions =
true``: the eigenpairs of its submesh) or a :class:`~fem_lb.shape_space.MaskedRegion`
(``false``: the region's geometry, zero outside, projected on the object's global
eigenfunctions; target energy on the region's triangles) with its own examples,
interpolated separately (:class:`~fem_lb.interpolation.RegionalInterpolator`: weights and
target per region); the surface displacement is every region's, scattered back (zero
outside all regions, averaged where they overlap), then transferred as above. The global
example manifold is not used. A region example on the object's eigen-surface mesh is
projected directly; one on another mesh (another resolution, a file) is projected with
its counterpart region there (``example_region``, default the region's box, on the
example's undeformed mesh): masked on the example's registered global basis, or with the
example region's local eigenfunctions registered to the object region's (the
correspondences restricted to the regions).

Not supported yet (refused with one line, or warned about): ``[[regions]]`` with
``[[triggers]]`` or with ``transfer = "volumetric"``.

:data:`DEMO_SCENE` is the built-in demo of ``fem-lb demo`` (paper Fig. 6, middle: the clamped
bar under gravity guided by a twisted example), embedded so that it works from an installed
package.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import os
import sys
import time
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import scipy.sparse as sp

from fem_lb.parallel import info, log
from fem_lb.scene import MeshSource, Region, Scene, parse_scene

__all__ = [
    "CSV_COLUMNS",
    "DEMO_SCENE",
    "RunSummary",
    "Simulation",
    "StepRecord",
    "SurfaceCoupling",
    "bar_correspondences",
    "body_terms",
    "demo_scene",
    "object_mesh",
    "twist_angle",
]

#: Columns of ``steps.csv`` (times in ms; ``newton_its`` over all attempts of the step).
CSV_COLUMNS = (
    "step",
    "t",
    "h",
    "t_interp_ms",
    "t_tot_ms",
    "newton_its",
    "jacobians",
    "substeps",
    "halvings",
    "interp_its",
    "example_set",
    "weights",
)
#: Extra eigenpairs computed for an example beyond the object's ``m`` (registration may
#: match an object mode with an example mode further up the spectrum).
EXAMPLE_EXTRA_MODES = 8
#: Parts of the length with angular sectors in the volumetric registration's
#: :func:`bar_correspondences` (the surface registration uses 3). Thirds integrate
#: :math:`\cos(3\pi x/L)` to zero, so they cannot orient the volume modes of axial wave
#: number 3 times a cross-section wave (modes 11, 12 of a 4 x 1 x 1 cuboid); with fifths the
#: worst transferred correlation of 14 cylinder -> cuboid volume modes is 0.94 (h = 0.25),
#: against -0.90 with thirds (tests/test_volumetric.py).
VOLUME_BAR_GROUPS = 5
#: Panels of the PNG strip.
STRIP_PANELS = 6

#: The demo scene (paper Fig. 6, middle), coarse enough for ``fem-lb demo`` to take seconds.
DEMO_SCENE = """\
# Paper Fig. 6 (middle): an elastic bar clamped at x = 0 sags under gravity while a twisted
# example (the same cuboid bar at another resolution, twisted by 90 degrees) guides it.

[object]
generator = "cuboid_bar"
params = { length = 4.0, width = 1.0, height = 1.0, h = 0.3 }   # 1023 DOFs

[material]
model = "stable_neo_hookean"
E = 1.0e7
nu = 0.3
rho = 1000.0

[shape_space]
m = 14
alpha = 0.5
registration = "coupled"

[[examples]]
generator = "cuboid_bar"
params = { length = 4.0, width = 1.0, height = 1.0, h = 0.25 }
deform = { type = "twist", angle = 90.0, axis = "x" }

[time]
h = 0.005
steps = 300

[gravity]
g = [0.0, 0.0, -9.81]

[[dirichlet]]
region = { box = [[-0.01, -1.0, -1.0], [0.01, 1.0, 1.0]] }

[output]
every = 5
"""


def demo_scene(steps: int | None = None, out_dir: str | os.PathLike | None = None) -> Scene:
    """The built-in demo :class:`~fem_lb.scene.Scene` (:data:`DEMO_SCENE`).

    Args:
        steps: Number of steps instead of the scene's 300.
        out_dir: Output directory instead of ``out/bar_twist_demo``.
    """
    data = tomllib.loads(DEMO_SCENE)
    if steps is not None:
        data["time"] = {"h": data["time"]["h"], "steps": int(steps)}
    if out_dir is not None:
        data["output"]["dir"] = os.fspath(out_dir)
    return parse_scene(data, Path("bar_twist_demo.toml"))


# ---------------------------------------------------------------------------------------
# records
# ---------------------------------------------------------------------------------------
@dataclass
class StepRecord:
    """What one :meth:`Simulation.step` did (one row of ``steps.csv``).

    Attributes:
        step: Step number (1 for the first step).
        t: Time at the end of the step.
        h: Step size.
        t_interp_ms: Wall time of the example interpolation (0 without examples).
        t_tot_ms: Wall time of the whole step (no file output).
        newton_its: SNES iterations, all attempts.
        jacobians: Jacobian assemblies (each also a factorisation).
        substeps: Accepted substeps (more than 1 after halvings).
        halvings: Deepest halving level.
        interp_its: Iterations of the target solve.
        example_set: Active example set during the step (empty without examples).
        weights: Example weights of the step.
        switched_to: Example set a trigger activated after the step, or ``None``.
    """

    step: int
    t: float
    h: float
    t_interp_ms: float
    t_tot_ms: float
    newton_its: int
    jacobians: int
    substeps: int
    halvings: int
    interp_its: int = 0
    example_set: str = ""
    weights: tuple[float, ...] = ()
    switched_to: str | None = None

    def csv_row(self) -> list[str]:
        """The CSV fields in :data:`CSV_COLUMNS` order."""
        return [
            str(self.step),
            f"{self.t:.9g}",
            f"{self.h:.9g}",
            f"{self.t_interp_ms:.4f}",
            f"{self.t_tot_ms:.4f}",
            str(self.newton_its),
            str(self.jacobians),
            str(self.substeps),
            str(self.halvings),
            str(self.interp_its),
            self.example_set,
            " ".join(f"{w:.6g}" for w in self.weights),
        ]


@dataclass
class RunSummary:
    """Result of :meth:`Simulation.run`.

    Attributes:
        scene: Scene name.
        steps: Steps completed in this run.
        t: Time reached.
        seconds: Wall time of the run (set-up excluded).
        t_interp_ms: Median interpolation time per step.
        t_tot_ms: Median total time per step.
        newton_its: Mean Newton iterations per step.
        files: Files written.
        error: The error that stopped the run, or ``None``.
        switches: ``(step, set)`` of every example-set switch.
    """

    scene: str
    steps: int
    t: float
    seconds: float
    t_interp_ms: float
    t_tot_ms: float
    newton_its: float
    files: list[str] = field(default_factory=list)
    error: str | None = None
    switches: list[tuple[int, str]] = field(default_factory=list)

    def line(self) -> str:
        """One human line."""
        state = "" if self.error is None else f" -- stopped: {self.error}"
        return (
            f"{self.scene}: {self.steps} steps to t = {self.t:.6g} s in {self.seconds:.2f} s "
            f"(median {self.t_tot_ms:.2f} ms/step, interpolation {self.t_interp_ms:.2f} ms, "
            f"{self.newton_its:.2f} Newton its/step){state}"
        )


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
    from fem_lb.mesh import from_meshio, read_surface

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


def _closest_on_triangles(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray):
    """Barycentric coordinates ``(n, 3)`` of the closest point of triangle ``abc`` to ``p``,
    and the squared distance ``(n,)`` (all arrays ``(n, 3)``)."""
    ab, ac, ap = b - a, c - a, p - a
    d00 = np.einsum("ij,ij->i", ab, ab)
    d01 = np.einsum("ij,ij->i", ab, ac)
    d11 = np.einsum("ij,ij->i", ac, ac)
    d20 = np.einsum("ij,ij->i", ap, ab)
    d21 = np.einsum("ij,ij->i", ap, ac)
    den = d00 * d11 - d01 * d01
    den = np.where(den > 0, den, 1.0)
    v = (d11 * d20 - d01 * d21) / den
    w = (d00 * d21 - d01 * d20) / den
    bary = np.stack([1.0 - v - w, v, w], axis=1)
    inside = (bary >= 0.0).all(axis=1)
    q = bary[:, :1] * a + bary[:, 1:2] * b + bary[:, 2:] * c
    best = np.where(inside, np.einsum("ij,ij->i", p - q, p - q), np.inf)
    out = np.where(inside[:, None], bary, 0.0)
    corners = (a, b, c)
    for i, j in ((0, 1), (1, 2), (2, 0)):
        s, e = corners[i], corners[j] - corners[i]
        ee = np.einsum("ij,ij->i", e, e)
        t = np.clip(np.einsum("ij,ij->i", p - s, e) / np.where(ee > 0, ee, 1.0), 0.0, 1.0)
        q = s + t[:, None] * e
        d = np.einsum("ij,ij->i", p - q, p - q)
        better = d < best
        best = np.where(better, d, best)
        bb = np.zeros_like(out)
        bb[:, i], bb[:, j] = 1.0 - t, t
        out = np.where(better[:, None], bb, out)
    return out, best


def barycentric_map(
    query: np.ndarray, points: np.ndarray, triangles: np.ndarray, candidates: int = 12
) -> sp.csr_matrix:
    """Sparse ``(n_query, n_points)`` map: each query point's closest point on the triangle
    surface ``(points, triangles)`` as barycentric weights of its triangle's corners.

    Args:
        query: ``(n, 3)`` points near the surface.
        points: ``(N, 3)`` surface vertices.
        triangles: ``(T, 3)`` triangles.
        candidates: Triangles (nearest centroids) tested per query point.
    """
    from scipy.spatial import cKDTree

    q = np.asarray(query, dtype=np.float64)
    tri = np.asarray(triangles, dtype=np.int64)[:, :3]
    x = np.asarray(points, dtype=np.float64)
    k = min(candidates, tri.shape[0])
    _, cand = cKDTree(x[tri].mean(axis=1)).query(q, k=k)
    cand = cand.reshape(q.shape[0], k)
    best = np.full(q.shape[0], np.inf)
    bary = np.zeros((q.shape[0], 3))
    owner = np.zeros(q.shape[0], dtype=np.int64)
    for j in range(k):
        t = tri[cand[:, j]]
        bj, dj = _closest_on_triangles(q, x[t[:, 0]], x[t[:, 1]], x[t[:, 2]])
        better = dj < best
        best = np.where(better, dj, best)
        bary = np.where(better[:, None], bj, bary)
        owner = np.where(better, cand[:, j], owner)
    rows = np.repeat(np.arange(q.shape[0]), 3)
    mat = sp.csr_matrix((bary.ravel(), (rows, tri[owner].ravel())), shape=(q.shape[0], len(x)))
    mat.sum_duplicates()
    return mat


class SurfaceCoupling:
    """The object's eigen-surface and the tetrahedral body: sampling and transfer maps.

    * ``sample(u)``: surface positions :math:`x_s = X_s + S u` from the body's displacement
      ``u`` (``(N, 3)``). For the tet boundary :math:`S` picks the boundary vertices; for a
      separate surface mesh it is the barycentric map of each surface vertex on the tet
      boundary (exact at rest: the rest positions are the surface's own).
    * ``spread(d_s)``: volume displacement :math:`d = T d_s`: the kernel average of
      Sec. 5.3 (:class:`~fem_lb.transfer.KernelTransfer` from the tet boundary to all volume
      vertices), preceded for a separate surface by the barycentric interpolation of
      :math:`d_s` at the tet boundary vertices.

    Args:
        points: ``(N, 3)`` rest positions of the volume mesh.
        boundary: The tet boundary (:class:`~fem_lb.mesh.SurfaceMesh` with
            ``volume_vertices``).
        surface: The eigen-surface (``None`` or ``boundary`` itself: the tet boundary).
        radius: Kernel radius (default: :class:`KernelTransfer`'s).
    """

    def __init__(self, points: np.ndarray, boundary, surface=None, radius: float | None = None):
        from fem_lb.transfer import KernelTransfer

        self.points = points
        self.boundary = boundary
        self.surface = boundary if surface is None else surface
        self.identity = self.surface is boundary
        vv = np.asarray(boundary.volume_vertices, dtype=np.int64)
        kernel = KernelTransfer(points, vv, radius=radius)
        self.radius = kernel.radius
        if self.identity:
            self._index = vv
            self.matrix = kernel.matrix
        else:
            bpts = points[vv]
            s = barycentric_map(self.surface.vertices, bpts, boundary.corner_triangles)
            self._sample = (s @ sp.csr_matrix((np.ones(vv.size), (np.arange(vv.size), vv)),
                                              shape=(vv.size, len(points)))).tocsr()  # fmt: skip
            b = barycentric_map(bpts, self.surface.vertices, self.surface.corner_triangles)
            self.matrix = (kernel.matrix @ b).tocsr()
        self.x_rest = np.ascontiguousarray(self.surface.vertices)

    def sample(self, displacement: np.ndarray) -> np.ndarray:
        """Current eigen-surface positions ``(n_s, 3)`` from the body displacement."""
        if self.identity:
            return self.x_rest + displacement[self._index]
        return self.x_rest + self._sample @ displacement

    def spread(self, surface_displacement: np.ndarray) -> np.ndarray:
        """Volume displacement ``(N, 3)`` from an eigen-surface displacement ``(n_s, 3)``."""
        return self.matrix @ surface_displacement


# ---------------------------------------------------------------------------------------
# correspondences
# ---------------------------------------------------------------------------------------
def _section_scale(source: MeshSource) -> tuple[float, float, float]:
    """``(length, half width, half height)`` of a bar generator's rest shape."""
    kw = source.kwargs()
    if source.generator == "cylinder_bar":
        return float(kw["length"]), float(kw["radius"]), float(kw["radius"])
    return float(kw["length"]), 0.5 * float(kw["width"]), 0.5 * float(kw["height"])


def bar_correspondences(
    x_object: np.ndarray,
    object_source: MeshSource,
    x_example: np.ndarray,
    example_source: MeshSource,
    *,
    slabs: int = 12,
    groups: int = 3,
    sectors: int = 8,
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Region pairs of two bar generators (any lengths and cross-sections) by rest position.

    In normalised rest coordinates (``x / length``, ``y, z`` divided by the half extents of
    the cross-section) both bars are the same: the pairs are ``slabs`` slabs along the axis
    and, in ``groups`` parts of the length, ``sectors`` angular sectors of the outer part of
    the cross-section (they break the section's symmetries). Pairs with an empty side are
    dropped.

    Args:
        x_object: ``(n, 3)`` undeformed object surface vertices.
        object_source: The object's generator.
        x_example: ``(n_ex, 3)`` undeformed example surface vertices.
        example_source: The example's generator.
    """

    def regions(x, source):
        length, hy, hz = _section_scale(source)
        s = x[:, 0] / length
        y, z = x[:, 1] / hy, x[:, 2] / hz
        out = []
        edges = np.linspace(0.0, 1.0, slabs + 1)
        edges[-1] += 1e-9
        edges[0] -= 1e-9
        out += [
            np.flatnonzero((s >= a) & (s < b)) for a, b in zip(edges[:-1], edges[1:], strict=True)
        ]
        theta = np.arctan2(z, y)
        rim = np.maximum(np.abs(y), np.abs(z)) > 0.4
        gx = np.linspace(0.0, 1.0, groups + 1)
        gx[-1] += 1e-9
        gx[0] -= 1e-9
        for a, b in zip(gx[:-1], gx[1:], strict=True):
            sel = (s >= a) & (s < b) & rim
            for k in range(sectors):
                lo = -np.pi + 2 * np.pi * k / sectors
                out.append(np.flatnonzero(sel & (theta >= lo) & (theta < lo + 2 * np.pi / sectors)))
        return out

    pairs = zip(regions(x_object, object_source), regions(x_example, example_source), strict=True)
    return [(a, b) for a, b in pairs if a.size and b.size]


def _region_on(region: Region, x: np.ndarray, index_of: np.ndarray | None, what: str) -> np.ndarray:
    """Vertex indices of a scene region on a surface with rest vertices ``x``.

    ``index_of`` maps the file's vertex numbering to the surface's (``-1``: not a vertex).
    """
    if region.box is not None:
        idx = np.flatnonzero(region.contains(x))
    else:
        raw = region.indices()
        if index_of is None:
            idx = raw[raw < x.shape[0]]
            bad = raw[raw >= x.shape[0]]
        else:
            ok = raw < index_of.size
            idx = index_of[raw[ok]]
            bad = np.concatenate([raw[~ok], raw[ok][idx < 0]])
            idx = idx[idx >= 0]
        if bad.size:
            raise ValueError(
                f"{what}: vertex {int(bad[0])} of {region.vertices} is not on the mesh"
            )
    if idx.size == 0:
        raise ValueError(f"{what}: region {region.describe()} contains no vertex")
    return np.unique(idx)


def _indicator_on(region: Region, rows: np.ndarray, n_file: int, what: str, mesh: str):
    """The :class:`~fem_lb.registration.Indicator` of an indicator-file region on a surface.

    ``rows``: the file's vertex number of each surface vertex; the file must hold ``n_file``
    values (one per vertex of ``mesh``) and be positive somewhere on the surface.
    """
    from fem_lb.registration import Indicator

    vals = region.values()
    name = region.indicator.name
    if vals.size != n_file:
        raise ValueError(
            f"{what} indicator {name}: {vals.size} values, but {mesh} has {n_file} vertices "
            "(one value per vertex)"
        )
    on_surface = vals[np.asarray(rows, dtype=np.int64)]
    if not np.any(on_surface > 0):
        raise ValueError(f"{what} indicator {name}: zero at every surface vertex")
    return Indicator(on_surface, name=name)


def _file_index(surface) -> np.ndarray | None:
    """File vertex number -> surface vertex (inverse of ``input_index``), ``-1`` if none."""
    if surface.input_index is None:
        return None
    idx = np.asarray(surface.input_index, dtype=np.int64)
    out = np.full(int(idx.max()) + 1, -1, dtype=np.int64)
    out[idx] = np.arange(idx.size)
    return out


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
        p = self.points[self.tets]
        e = p[:, 1:] - p[:, :1]
        return np.abs(np.einsum("ij,ij->i", np.cross(e[:, 0], e[:, 1]), e[:, 2])) / 6.0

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
        from fem_lb.mesh import from_meshio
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
        from fem_lb.shape_space import VolumeBasis, VolumeMesh
        from fem_lb.volumetric import volume_eigenpairs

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
        from fem_lb.registration import register
        from fem_lb.shape_space import Example, VolumeBasis, VolumeMesh
        from fem_lb.volumetric import volume_eigenpairs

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


# ---------------------------------------------------------------------------------------
# output
# ---------------------------------------------------------------------------------------
class _Output:
    """The files of one run (module docstring); rank 0 writes all but the VTX."""

    def __init__(self, sim: Simulation, out: Path):
        self.sim, self.out, self.opt = sim, out, sim.scene.output
        self.comm = sim.comm
        self.vtx = None
        self.csv_file = None
        self.csv = None
        self.files: list[str] = []
        self.frames: list[tuple[float, np.ndarray]] = []
        self.n_steps = 0
        self._strip_at: set[int] = {0}

    def start(self) -> None:
        sim, opt = self.sim, self.opt
        if self.comm.rank == 0:
            self.out.mkdir(parents=True, exist_ok=True)
        self.comm.barrier()
        if opt.vtx:
            import dolfinx.io

            path = self.out / "displacement.bp"
            self.vtx = dolfinx.io.VTXWriter(self.comm, str(path), [sim.body.u], engine="BP4")
            self.vtx.write(sim.body.t)
            self.files.append(str(path))
        if opt.csv and self.comm.rank == 0:
            path = self.out / "steps.csv"
            self.csv_file = open(path, "w", newline="")  # noqa: SIM115 - closed in close()
            self.csv = csv.writer(self.csv_file)
            self.csv.writerow(CSV_COLUMNS)
            self.csv_file.flush()
            self.files.append(str(path))
        self._frame(0)

    def plan(self, n: int) -> None:
        """The run will take ``n`` steps: choose the steps shown in the strip."""
        self._strip_at = {int(round(x)) for x in np.linspace(0, n, STRIP_PANELS)}

    def _frame(self, k: int) -> None:
        if self.opt.png and self.comm.rank == 0 and k in self._strip_at:
            self.frames.append((self.sim.body.t, self.sim.positions().copy()))

    def after_step(self, rec: StepRecord) -> None:
        """Write what follows a *successful* step."""
        self.n_steps += 1
        if self.vtx is not None and self.n_steps % self.opt.every == 0:
            self.vtx.write(rec.t)
        if self.csv is not None:
            self.csv.writerow(rec.csv_row())
            self.csv_file.flush()
        self._frame(self.n_steps)

    def close(self, summary: RunSummary) -> list[str]:
        if self.vtx is not None:
            self.vtx.close()
            self.vtx = None
        if self.csv_file is not None:
            self.csv_file.close()
            self.csv_file = None
        if self.comm.rank == 0:
            if self.opt.png and self.n_steps not in self._strip_at:  # stopped early
                self.frames.append((self.sim.body.t, self.sim.positions().copy()))
            if self.opt.png and self.frames:
                path = self.out / "frames.png"
                try:
                    render_strip(self.sim, self.frames, path)
                    self.files.append(str(path))
                except Exception as exc:  # noqa: BLE001 - a picture never fails a run
                    log.warning("frames.png not written: %s", exc)
            path = self.out / "summary.json"
            from fem_lb import io

            data = dataclasses.asdict(summary)
            data["files"] = self.files + [str(path)]
            data.update(
                dofs=self.sim.n_dofs,
                surface_vertices=None if self.sim.surface is None else self.sim.surface.n_vertices,
                terms=list(self.sim.body_terms()),
                setup_seconds=self.sim.setup_seconds,
            )
            io.write_json(data, str(path))
            self.files.append(str(path))
        files = self.comm.bcast(self.files, root=0)
        self.comm.barrier()
        return files


def _thin(frames: Sequence[tuple[float, np.ndarray]], n: int) -> list[tuple[float, np.ndarray]]:
    if len(frames) <= n:
        return list(frames)
    idx = np.unique(np.round(np.linspace(0, len(frames) - 1, n)).astype(int))
    return [frames[i] for i in idx]


def render_strip(sim: Simulation, frames, path: str | os.PathLike, panels: int = STRIP_PANELS):
    """A row of views of the body surface at a few times, coloured by |u| (headless PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    surf = sim.body.surface
    tri, vv = surf.corner_triangles, surf.volume_vertices
    frames = _thin(frames, panels)
    allx = np.concatenate([x[vv] for _, x in frames])
    lo, hi = allx.min(0), allx.max(0)
    centre, extent = 0.5 * (lo + hi), np.maximum(hi - lo, 1e-3 * float((hi - lo).max()))
    umax = max(float(np.linalg.norm(x[vv] - sim.points[vv], axis=1).max()) for _, x in frames)
    umax = umax or 1.0
    cmap = plt.get_cmap("viridis")
    n = len(frames)
    fig = plt.figure(figsize=(3.2 * n, 3.2), dpi=100)
    for i, (t, x) in enumerate(frames):
        ax = fig.add_subplot(1, n, i + 1, projection="3d")
        xs = x[vv]
        mag = np.linalg.norm(xs - sim.points[vv], axis=1)[tri].mean(axis=1)
        ax.add_collection3d(
            Poly3DCollection(xs[tri], facecolors=cmap(mag / umax), edgecolors="k", linewidths=0.1)
        )
        for setter, c, e in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre, extent,
                                strict=True):  # fmt: skip
            setter(c - 0.5 * e, c + 0.5 * e)
        ax.set_box_aspect(tuple(extent), zoom=0.95)
        ax.view_init(elev=20.0, azim=-60.0)
        ax.set_axis_off()
        ax.set_title(f"t = {t:.3g} s", fontsize=10)
    fig.suptitle(f"{sim.scene.name}: |u| (max {umax:.3g} m)", fontsize=10)
    fig.tight_layout()
    tmp = f"{os.fspath(path)}.part.png"
    fig.savefig(tmp)
    plt.close(fig)
    os.replace(tmp, path)


class _Progress:
    """Plain-text progress bar with ETA on standard error (rank 0, terminals only)."""

    WIDTH = 30

    def __init__(self, total: int, root: bool, enabled: bool | None):
        self.total = max(int(total), 1)
        self.root = root
        if enabled is None:
            enabled = bool(getattr(sys.stderr, "isatty", lambda: False)())
        self.enabled = root and enabled
        self.t0 = time.perf_counter()
        self.last = 0.0
        self.done = 0

    def update(self, rec: StepRecord) -> None:
        self.done += 1
        if not self.enabled:
            return
        now = time.perf_counter()
        if now - self.last < 0.1 and self.done < self.total:
            return
        self.last = now
        frac = self.done / self.total
        fill = int(round(self.WIDTH * frac))
        eta = (now - self.t0) / self.done * (self.total - self.done)
        sys.stderr.write(
            f"\r[{'#' * fill}{'.' * (self.WIDTH - fill)}] {self.done}/{self.total} "
            f"t={rec.t:.4g} s {rec.t_tot_ms:6.2f} ms/step ETA {eta:5.1f} s "
        )
        sys.stderr.flush()

    def close(self, line: str) -> None:
        if not self.root:
            return
        if self.enabled:
            sys.stderr.write("\n")
        sys.stderr.write(line + "\n")
        sys.stderr.flush()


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
