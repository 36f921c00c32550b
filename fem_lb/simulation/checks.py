"""Set-up checks before step 1: what cannot be simulated is refused in one line.

Each check names the scene (or the mesh file) and what is wrong; docs/reliability.md lists
the cases. Local computations on arrays every rank holds alike, so every rank raises the
same error (no collective is left waiting).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from fem_lb.control import barycentric_map
from fem_lb.geometry import tet_components, unique_edges
from fem_lb.parallel import default_comm, info
from fem_lb.registration import AlignmentError, align_shapes, vertex_weights
from fem_lb.scene import Region, Scene
from fem_lb.scene.fields import MAX_STEPS

__all__ = [
    "OVERLAP_RTOL",
    "POSE_ORDER_FAR",
    "POSED_GAP",
    "POSED_SPECTRUM_RTOL",
    "POSE_ORDER_SPREAD",
    "REST_DRIFT_BOUND",
    "SAME_SHAPE_GAP",
    "ObjectNumbering",
    "check_obstacles",
    "check_pose_order",
    "check_posed_file",
    "check_rest_drift",
    "check_tet_mesh",
    "check_time",
    "generator_rest_shape",
    "pose_order_spread",
    "region_vertices",
    "rest_drift",
    "shape_gap",
    "spectrum_difference",
]


def _log(msg: str, *args: object) -> None:
    """Log on rank 0 (every rank reads the same file)."""
    info(default_comm(None), msg, *args)


#: A body may start inside an obstacle by at most this fraction of its size (a resting
#: contact starts at its static penetration).
OVERLAP_RTOL = 1e-2
#: A relative pose whose edge lengths, relative to its rest's, spread by more than this
#: (median of ``|log ratio - median log ratio|``) does not number its vertices as its rest.
POSE_ORDER_SPREAD = 0.3
#: ... nor one where more than this fraction of the edges change by over a factor 2 about
#: the median change.
POSE_ORDER_FAR = 0.15


#: The body may be moved by an example's rest shape by at most this fraction of its size
#: more than the two shapes differ (an example equal to the object's rest shape keeps it
#: at rest within the discretisation difference).
REST_DRIFT_BOUND = 0.02
#: Two shapes that differ by at most this fraction of the size after a similarity
#: alignment (:func:`shape_gap`) are one shape (meshes of one shape: 0.02-0.3 %; a cylinder
#: and a square bar: 4.7 %).
SAME_SHAPE_GAP = 0.01


def _boundary(mesh: Any) -> tuple[np.ndarray, np.ndarray]:
    """``(vertices, triangles)`` of a surface mesh, or of a tet mesh's boundary."""
    rows = getattr(mesh, "boundary_rows", None)
    if rows is not None:
        return np.asarray(mesh.vertices)[rows], np.asarray(mesh.boundary_triangles)
    return np.asarray(mesh.vertices), np.asarray(mesh.corner_triangles)


#: Object boundary vertices (at most about) of the ICP refinement of :func:`shape_gap`.
_GAP_SAMPLES = 2000


def _similarity(p: np.ndarray, q: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """``(s, R, t)`` minimising ``|s p R + t - q|`` (Umeyama; rows are points)."""
    pc, qc = p.mean(axis=0), q.mean(axis=0)
    a, b = p - pc, q - qc
    u, sig, vt = np.linalg.svd(a.T @ b)
    d = np.sign(np.linalg.det(u @ vt)) or 1.0
    D = np.diag([1.0, 1.0, d])
    R = u @ D @ vt
    s = float(np.sum(sig * np.diag(D)) / max(np.sum(a * a), 1e-300))
    return s, R, qc - s * pc @ R


def shape_gap(obj_mesh: Any, ex_mesh: Any, iterations: int = 8) -> float | None:
    """How far two shapes differ after a similarity alignment: the largest distance of a
    boundary vertex of either to the other's boundary surface, over the object's size.

    The automatic alignment (:func:`~fem_lb.registration.align_shapes`), refined by
    ``iterations`` steps of similarity ICP to the closest surface points (so that two
    meshes of one shape differ by their discretisation only).

    Args:
        obj_mesh: The object's mesh (a surface, or a :class:`~fem_lb.geometry.TetMesh`).
        ex_mesh: The example's mesh.
        iterations: Refinement steps.

    Returns:
        The gap, or ``None`` where the shapes cannot be aligned
        (:class:`~fem_lb.registration.AlignmentError`).
    """
    xo, to = _boundary(obj_mesh)
    xe, te = _boundary(ex_mesh)
    try:
        al = align_shapes(xo, xe, vertex_weights(xo, to), vertex_weights(xe, te))
    except AlignmentError:
        return None
    ye = al.map(xe)
    sample = xo[:: max(1, len(xo) // _GAP_SAMPLES)]
    for _ in range(iterations):
        q = barycentric_map(sample, ye, te) @ ye  # closest example points of the object's
        s, R, t = _similarity(q, sample)
        ye = s * ye @ R + t
    d_o = np.linalg.norm(barycentric_map(xo, ye, te) @ ye - xo, axis=1).max()
    d_e = np.linalg.norm(barycentric_map(ye, xo, to) @ xo - ye, axis=1).max()
    return float(max(d_o, d_e)) / float(np.ptp(xo, axis=0).max())


def rest_drift(basis: Any, example_basis: Any) -> float:
    """The displacement an example's *rest* shape asks of the body, over its size: the
    largest vertex displacement of Eq. 9 with the example basis's rest coefficients.

    Args:
        basis: The object's :class:`~fem_lb.shape_space.ShapeBasis` (or volume basis).
        example_basis: The example's registered basis (at least ``basis.m`` modes).
    """
    e = example_basis.rest_coefficients[: basis.m]
    u = basis.displacement(e - basis.rest_coefficients)
    return float(np.linalg.norm(u, axis=1).max()) / float(np.ptp(basis.x_rest, axis=0).max())


#: Generator parameters that set the mesh, not the shape.
MESH_PARAMETERS = frozenset({"h"})


def generator_rest_shape(object_source: Any, example_source: Any) -> bool:
    """Whether an example's rest mesh is the object's shape by construction: both are the
    same generator with the same parameters but the mesh size (``h``), and the example's
    ``deform``, if any, is a pose (its basis is computed on the unposed mesh) or a uniform
    scale (removed by the projection); a stretch changes the shape.

    Args:
        object_source: The object's :class:`~fem_lb.scene.MeshSource`.
        example_source: The example's (its rest source).
    """
    gen = getattr(object_source, "generator", None)
    if gen is None or gen != getattr(example_source, "generator", None):
        return False

    d = getattr(example_source, "deform", None)
    if d is not None and d.type == "scale" and np.ptp(np.atleast_1d(d.factor)) > 0.0:
        return False

    def shape(source: Any) -> dict:
        return {k: v for k, v in source.kwargs().items() if k not in MESH_PARAMETERS}

    return shape(object_source) == shape(example_source)


def check_rest_drift(
    basis: Any,
    example_basis: Any,
    where: str,
    *,
    bound: float = REST_DRIFT_BOUND,
    same: float = SAME_SHAPE_GAP,
    known: bool = False,
) -> tuple[float, float] | None:
    """Refuse an absolute example of the object's own shape (``known``: a generator's rest
    shape, :func:`generator_rest_shape`; else where after alignment the two differ by at
    most ``same`` of the size, :func:`shape_gap`) whose rest shape would move the body more
    than ``bound`` of its size (:func:`rest_drift`): an example equal to the object's rest
    shape must keep it at rest, whatever its source (a mesh file or a generator), mesh and
    correspondences. Skipped for other shapes (their rest shape is a shape change the body
    should follow) and where the shapes cannot be aligned (unless ``known``).

    Returns:
        ``(drift, gap)`` (``gap`` ``nan`` where the shapes cannot be aligned), or ``None``
        where skipped.

    Raises:
        ValueError: One line naming the example, the drift and what to do.
    """
    gap = shape_gap(basis.surface, example_basis.surface)
    if not known and (gap is None or gap > same):
        return None
    gap = float("nan") if gap is None else gap
    drift = rest_drift(basis, example_basis)
    if drift > bound:
        volumetric = getattr(basis.surface, "boundary_rows", None) is not None
        hint = (
            "refine both tet meshes (tet_h, the generator's h) or use transfer = 'kernel'"
            if volumetric
            else "refine both meshes or give correspondences"
        )
        parts = ["the object's generator on another mesh"] if known else []
        if not np.isnan(gap):
            parts.append(f"they differ by {100 * gap:.2g} % of the size after alignment")
        raise ValueError(
            f"{where}: the example has the object's shape ({'; '.join(parts)}), but its rest "
            "shape would move the body "
            f"{100 * drift:.2g} % (bound {100 * bound:g} %): the registration does not carry "
            f"the rest shape over; {hint}"
        )
    _log("%s: its rest shape moves the body %.2g %% of its size (bound %g %%)", where,
         100 * drift, 100 * bound)  # fmt: skip
    return drift, gap


#: A single-file example whose normalised spectrum matches the object's within this
#: (median relative difference over the modes; other meshes of one shape: 0.4-1.3 %, its
#: twists and bends up to 90 degrees: 0.3-2.7 %, a cylinder for a square bar: 12.5 %) ...
POSED_SPECTRUM_RTOL = 0.03
#: ... and whose shape differs from it by more than this after alignment (:func:`shape_gap`;
#: twists and bends of 20 degrees and more: 2.3 % and more) is the object posed.
POSED_GAP = 0.015


def spectrum_difference(obj_scaled: np.ndarray, ex_scaled: np.ndarray) -> float:
    """Median relative difference of two scale-normalised spectra (``lambda * area``, or
    ``lambda * volume^(2/3)``) over their non-zero modes (as many as both have).

    Args:
        obj_scaled: The object's normalised eigenvalues.
        ex_scaled: The example's.
    """

    def nonzero(v: np.ndarray) -> np.ndarray:
        v = np.sort(np.asarray(v, dtype=np.float64))
        return v[v > 1e-8 * max(float(v.max()), 1e-300)]

    a, b = nonzero(obj_scaled), nonzero(ex_scaled)
    n = min(a.size, b.size)
    if n == 0:
        return float("inf")
    return float(np.median(np.abs(b[:n] - a[:n]) / a[:n]))


def check_posed_file(
    obj_scaled: np.ndarray,
    ex_scaled: np.ndarray,
    obj_mesh: Any,
    ex_mesh: Any,
    where: str,
    path: Any,
) -> None:
    """Refuse a single-file example, with automatic correspondences, that is the object
    posed: its spectrum is the object's (:func:`spectrum_difference` within
    :data:`POSED_SPECTRUM_RTOL`: intrinsically the same shape) but its shape is not
    (:func:`shape_gap` above :data:`POSED_GAP`). The automatic regions pair points that lie
    close after a rigid alignment, so they register the posed eigenfunctions onto the rest
    ones and the pose is lost (a 90-degree twist guided the bar to 3.6 degrees).

    Raises:
        ValueError: One line naming the example's file, asking for its rest shape.
    """
    diff = spectrum_difference(obj_scaled, ex_scaled)
    if diff > POSED_SPECTRUM_RTOL:
        return
    gap = shape_gap(obj_mesh, ex_mesh)
    if gap is None or gap <= POSED_GAP:
        return
    raise ValueError(
        f"{where}: {path} looks like the object posed (its spectrum is the object's within "
        f"{100 * diff:.2g} %, its shape differs by {100 * gap:.2g} % of the size after "
        "alignment): automatic correspondences would undo the pose; give its rest shape "
        "(mesh = the rest file, pose = this file) or correspondences"
    )


def check_time(scene: Scene) -> None:
    """Refuse more than :data:`~fem_lb.scene.fields.MAX_STEPS` steps (``duration / h``).

    Raises:
        ValueError: Naming the scene, the step and the count.
    """
    t = scene.time
    if t.steps is None and t.duration / t.h > MAX_STEPS:
        raise ValueError(
            f"{scene.path}: [time] duration = {t.duration:g} with h = {t.h:g} gives "
            f"{t.duration / t.h:.3g} steps, more than {MAX_STEPS:.0e}; raise h or shorten it"
        )


def _contains(points: np.ndarray, tets: np.ndarray, c: np.ndarray) -> bool:
    """Whether the point ``c`` lies in a tetrahedron of the mesh."""
    p = points[tets]
    m = np.stack([p[:, 1] - p[:, 0], p[:, 2] - p[:, 0], p[:, 3] - p[:, 0]], axis=2)
    ok = np.abs(np.linalg.det(m)) > 0
    lam = np.linalg.solve(m[ok], (c - p[ok, 0])[:, :, None])[:, :, 0]
    return bool(((lam >= 0).all(axis=1) & (lam.sum(axis=1) <= 1)).any())


def _torus_gap(x: np.ndarray, c: np.ndarray, axis: np.ndarray, R: float, r: float) -> np.ndarray:
    """:func:`fem_lb.forms.contact.torus_gap` at the points ``x``."""
    a = axis / np.linalg.norm(axis)
    d = x - c
    along = d @ a
    radial = np.linalg.norm(d - along[:, None] * a, axis=1)
    return np.hypot(radial - R, along) - r


def _box_gap(x: np.ndarray, c: np.ndarray, Q: np.ndarray, half: np.ndarray) -> np.ndarray:
    """:func:`fem_lb.forms.contact.box_gap` at the points ``x``."""
    q = np.abs((x - c) @ Q) - half
    return np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)


def check_obstacles(scene: Scene, points: np.ndarray, tets: np.ndarray) -> None:
    """Refuse a body that starts inside the ground, a wall, a sphere, a torus or a box
    (deeper than :data:`OVERLAP_RTOL` times its size, at a vertex or a tet centroid; or a
    sphere centre inside the body): the penalty would shoot it out. ``points``: where the
    body starts (its ``[initial]`` placement).

    Raises:
        ValueError: Naming the scene, the obstacle, the depth and a position that fits.
    """
    x = np.asarray(points, dtype=np.float64)
    size = float(np.ptp(x, axis=0).max())
    tol = OVERLAP_RTOL * size
    where = f"{scene.path}:"
    g = scene.ground
    if g is not None:
        low = float(x[:, 2].min())
        if g.height - low > tol:
            raise ValueError(
                f"{where} the body starts {g.height - low:.3g} m inside [ground] (height = "
                f"{g.height:g}, its lowest vertex at z = {low:.4g}); set [ground] height <= "
                f"{low:.4g}"
            )
    for i, w in enumerate(scene.walls):
        n = np.asarray(w.normal, dtype=np.float64)
        n = n / np.linalg.norm(n)
        depth = float(w.offset - (x @ n).min())
        if depth > tol:
            raise ValueError(
                f"{where} the body starts {depth:.3g} m inside [[walls]] {i} (normal "
                f"{n.round(4).tolist()}, offset {w.offset:g}); move the wall or the body"
            )
    samples = np.vstack([x, x[tets].mean(axis=1)])
    for i, s in enumerate(scene.spheres):
        c = s.path.position(0.0)
        depth = float(s.radius - np.linalg.norm(samples - c, axis=1).min())
        if depth > tol or _contains(x, tets, c):
            raise ValueError(
                f"{where} the body starts {max(depth, 0.0):.3g} m inside [[spheres]] {i} (centre "
                f"{np.round(c, 4).tolist()} at t = 0, radius {s.radius:g}); move the sphere"
            )
    obstacles = [
        ("tori", s.path.position(0.0), _torus_gap(samples, s.path.position(0.0),
         np.asarray(s.axis), s.major_radius, s.minor_radius))
        for s in scene.tori
    ]  # fmt: skip
    for b in scene.boxes:
        Q = np.eye(3) if b.rotate is None else b.rotate.matrix()
        c = b.path.position(0.0)
        obstacles.append(("boxes", c, _box_gap(samples, c, Q, np.asarray(b.half_extents))))
    for i, (kind, c, gap) in enumerate(obstacles):
        depth = float(-gap.min())
        if depth > tol:
            n = i if kind == "tori" else i - len(scene.tori)
            raise ValueError(
                f"{where} the body starts {depth:.3g} m inside [[{kind}]] {n} (centre "
                f"{np.round(c, 4).tolist()} at t = 0); move it"
            )


def check_tet_mesh(points: np.ndarray, tets: np.ndarray, name: str, rtol: float = 1e-9) -> None:
    """Refuse an "exploded" tet mesh: duplicated nodes per cell, found as more connected
    components than after merging coincident points (closer than ``rtol`` times its size).

    Raises:
        ValueError: Naming the mesh and both counts.
    """
    x = np.asarray(points, dtype=np.float64)
    n = tet_components(len(x), tets)
    if n == 1:
        return
    scale = float(np.ptp(x, axis=0).max()) or 1.0
    key = np.round(x / (rtol * scale)).astype(np.int64)
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    rep = first[inverse.reshape(-1)]
    merged = tet_components(len(x), rep[tets])
    merged -= len(x) - first.size  # points merged away are isolated vertices there
    if merged < n:
        raise ValueError(
            f"{name}: the tet mesh falls into {n} parts that touch at {len(x) - first.size} "
            f"duplicated nodes ({merged} part(s) once coincident nodes are merged): an "
            "'exploded' mesh; merge its duplicate nodes (e.g. gmsh Coherence)"
        )


@dataclass(frozen=True)
class ObjectNumbering:
    """How vertex files number the object's points: the *file's* points.

    fem-lb drops the points no tetrahedron uses; a vertex file still numbers the points as
    the mesh file does, and is mapped through the kept points.

    Attributes:
        n_file: Points in the object's file (or generator mesh).
        kept: File number of every kept point, ``None`` when none was dropped.
        name: The object's file, in messages.
    """

    n_file: int
    kept: np.ndarray | None = None
    name: str = "the object"

    def file_to_kept(self) -> np.ndarray | None:
        """File point -> kept point (``-1``: dropped), ``None`` when none was dropped."""
        if self.kept is None:
            return None
        out = np.full(self.n_file, -1, dtype=np.int64)
        out[self.kept] = np.arange(self.kept.size)
        return out


def region_vertices(region: Region, numbering: ObjectNumbering, where: str) -> np.ndarray:
    """The object's (kept) vertex indices of a vertex-file region.

    Raises:
        ValueError: An index past the file's points, or a point that belongs to no
            tetrahedron (dropped), naming the vertex file and the mesh.
    """
    raw = region.indices()
    file = region.vertices
    bad = np.flatnonzero(raw >= numbering.n_file)
    if bad.size:
        raise ValueError(
            f"{where}: vertex {int(raw[bad[0]])} of {file} is outside the points "
            f"0..{numbering.n_file - 1} of {numbering.name} ({bad.size} such indices)"
        )
    index = numbering.file_to_kept()
    if index is None:
        return raw
    out = index[raw]
    bad = np.flatnonzero(out < 0)
    if bad.size:
        raise ValueError(
            f"{where}: vertex {int(raw[bad[0]])} of {file} is a point of {numbering.name} "
            f"that belongs to no tetrahedron ({bad.size} such indices; vertex files number "
            "the file's points)"
        )
    _log("%s: %s numbers the file's points; mapped past the unused ones", where, file)
    return out


def pose_order_spread(
    rest: np.ndarray, pose: np.ndarray, triangles: np.ndarray
) -> tuple[float, float]:
    """How a pose changes the edge lengths of its rest: ``(spread, far)``.

    On the rest mesh's edges, ``r = log(|pose edge| / |rest edge|)``; ``spread`` is the
    median of ``|r - median r|``, ``far`` the fraction of edges with ``|r - median r| >
    log 2``. A pose (twist, bend, a uniform scale) changes the edges smoothly and little
    about their median; a pose that numbers its vertices otherwise joins far-apart points.
    """
    edges, _ = unique_edges(np.asarray(triangles)[:, :3])
    a = np.linalg.norm(rest[edges[:, 0]] - rest[edges[:, 1]], axis=1)
    b = np.linalg.norm(pose[edges[:, 0]] - pose[edges[:, 1]], axis=1)
    ok = a > 0
    if not ok.any():
        return 0.0, 0.0
    r = np.log(np.maximum(b[ok], 1e-300 * a[ok].max()) / a[ok])
    dev = np.abs(r - np.median(r))
    return float(np.median(dev)), float(np.mean(dev > np.log(2.0)))


def check_pose_order(rest: np.ndarray, pose: np.ndarray, triangles: np.ndarray, where: str) -> None:
    """Refuse a relative pose whose vertex order is not its rest's: a
    :func:`pose_order_spread` above :data:`POSE_ORDER_SPREAD`, or more than
    :data:`POSE_ORDER_FAR` of the edges changed by over a factor 2 about the median.

    Raises:
        ValueError: Naming the example and both statistics.
    """
    spread, far = pose_order_spread(rest, pose, triangles)
    if spread > POSE_ORDER_SPREAD or far > POSE_ORDER_FAR:
        raise ValueError(
            f"{where}: the pose does not number its vertices as its rest shape (edge "
            f"lengths change by a factor {np.exp(spread):.3g} about their median, "
            f"{100 * far:.0f}% of them by over 2; a pose changes them smoothly); export the "
            "pose and its rest with the same vertex order"
        )
