"""Set-up checks before step 1: what cannot be simulated is refused in one line.

Each check names the scene (or the mesh file) and what is wrong; docs/reliability.md lists
the cases. Local computations on arrays every rank holds alike, so every rank raises the
same error (no collective is left waiting).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fem_lb.geometry import tet_components, unique_edges
from fem_lb.parallel import default_comm, info
from fem_lb.scene import Region, Scene
from fem_lb.scene.fields import MAX_STEPS

__all__ = [
    "OVERLAP_RTOL",
    "POSE_ORDER_FAR",
    "POSE_ORDER_SPREAD",
    "ObjectNumbering",
    "check_obstacles",
    "check_pose_order",
    "check_tet_mesh",
    "check_time",
    "pose_order_spread",
    "region_vertices",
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
