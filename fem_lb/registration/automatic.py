"""Automatic correspondences of two similar shapes: rigid alignment, then region pairs.

``automatic_correspondences(x_obj, x_ex)`` aligns the example's vertices to the object's
(centre, RMS-radius scale, principal axes with every proper sign flip -- and every axis
permutation when principal moments are close -- and the frame as given, each refined by
rigid ICP and scored by the symmetric Chamfer distance), then pairs regions: Voronoi cells of
farthest-point centres on the object, each with the example vertices whose nearest aligned
object vertex lies in it. Where it cannot decide it raises :class:`AlignmentError` (one
line). Numpy only, local. Design: ``docs/design/registration.md``.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial import cKDTree

__all__ = [
    "AUTO_REGIONS",
    "CHAMFER_BOUND",
    "AlignmentError",
    "ShapeAlignment",
    "align_shapes",
    "automatic_correspondences",
    "vertex_weights",
]

#: Region pairs made by :func:`automatic_correspondences`.
AUTO_REGIONS = 40
#: Largest symmetric Chamfer distance (mean, in units of the RMS radius) of an alignment.
CHAMFER_BOUND = 0.12
#: Relative score margin under which two distinct alignments are a tie.
TIE_MARGIN = 0.15
#: Rotation angle (degrees) above which two alignments are distinct.
DISTINCT_DEG = 25.0
#: Points sampled per shape for the alignment.
_SAMPLES = 1500
#: Principal-axes starts refined by ICP (the best by their Chamfer distance before ICP).
_REFINED = 6


class AlignmentError(ValueError):
    """The shapes could not be aligned automatically (a tie or a poor match).

    Attributes:
        reason: ``"poor"`` (no alignment fits), ``"tie"`` (a symmetry the geometry cannot
            decide) or ``"parts"`` (named parts that cannot decide it either, or that
            disagree with the alignment).
    """

    def __init__(self, message: str, reason: str = "poor"):
        super().__init__(message)
        self.reason = reason


def vertex_weights(points: ArrayLike, triangles: ArrayLike | None = None) -> np.ndarray:
    """Per-vertex weights of a point set: a third of the adjacent triangles' area, or 1.

    Args:
        points: ``(n, 3)`` vertices.
        triangles: ``(t, 3)`` triangles, or ``None`` (a point cloud: uniform weights).
    """
    x = np.asarray(points, dtype=np.float64)
    if triangles is None:
        return np.ones(len(x))
    tri = np.asarray(triangles, dtype=np.int64)
    e1, e2 = x[tri[:, 1]] - x[tri[:, 0]], x[tri[:, 2]] - x[tri[:, 0]]
    area = 0.5 * np.linalg.norm(np.cross(e1, e2), axis=1)
    w = np.zeros(len(x))
    for k in range(3):
        np.add.at(w, tri[:, k], area / 3.0)
    return w


def _frame(x: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, float, np.ndarray, np.ndarray]:
    """``(centre, RMS radius, axes (columns, decreasing variance, right-handed), moments)``."""
    w = w / w.sum()
    c = w @ x
    y = x - c
    cov = (y * w[:, None]).T @ y
    evals, evecs = np.linalg.eigh(cov)
    order = np.argsort(evals)[::-1]
    evals, axes = evals[order], evecs[:, order]
    if np.linalg.det(axes) < 0:
        axes[:, 2] *= -1.0
    return c, float(np.sqrt(max(evals.sum(), 1e-300))), axes, evals


def _sample(n: int, k: int) -> np.ndarray:
    """``k`` evenly spread indices of ``0..n-1`` (all if ``n <= k``; deterministic)."""
    if n <= k:
        return np.arange(n)
    return np.unique(np.linspace(0, n - 1, k).astype(np.int64))


def _kabsch(p: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Proper ``R``, ``t`` minimising ``|p R + t - q|`` (rows are points)."""
    pc, qc = p.mean(axis=0), q.mean(axis=0)
    u, _, vt = np.linalg.svd((p - pc).T @ (q - qc))
    d = np.sign(np.linalg.det(u @ vt)) or 1.0
    R = u @ np.diag([1.0, 1.0, d]) @ vt
    return R, qc - pc @ R


def _chamfer(p: np.ndarray, tp: cKDTree, q: np.ndarray, tq: cKDTree) -> float:
    """Symmetric mean nearest-point distance of two point sets."""
    return 0.5 * (float(tq.query(p)[0].mean()) + float(tp.query(q)[0].mean()))


def _icp(
    p: np.ndarray, q: np.ndarray, tq: cKDTree, R: np.ndarray, t: np.ndarray, iters: int = 25
) -> tuple[np.ndarray, np.ndarray]:
    """Rigid ICP of ``p`` onto ``q`` from ``(R, t)``, both directions' pairs (no scale)."""
    for _ in range(iters):
        pm = p @ R + t
        j = tq.query(pm)[1]
        tp_idx = cKDTree(pm).query(q)[1]
        src = np.concatenate([p, p[tp_idx]])
        dst = np.concatenate([q[j], q])
        R_new, t_new = _kabsch(src, dst)
        done = np.abs(R_new - R).max() < 1e-7 and np.abs(t_new - t).max() < 1e-7
        R, t = R_new, t_new
        if done:
            break
    return R, t


def _angle_deg(R1: np.ndarray, R2: np.ndarray) -> float:
    c = (np.trace(R1.T @ R2) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def _part_centroids(
    y: np.ndarray, w: np.ndarray, parts: Mapping[str, ArrayLike], names: list[str]
) -> np.ndarray:
    """``(k, 3)`` weighted centroids of the named parts of the points ``y``."""
    out = []
    for k in names:
        i = np.unique(np.asarray(parts[k], dtype=np.int64))
        wi = w[i] if w[i].sum() > 0 else np.ones(i.size)
        out.append(wi @ y[i] / wi.sum())
    return np.asarray(out).reshape(len(names), 3)


@dataclass(frozen=True)
class ShapeAlignment:
    r"""A similarity that maps the example onto the object.

    ``map(x_ex) = (x_ex - c_ex) / s_ex @ R * s_obj + t * s_obj + c_obj`` (rows are points):
    both shapes centred and scaled to unit RMS radius, the example rotated by the proper
    ``R`` (and shifted by ``t``) onto the object.

    Attributes:
        object_centre: ``(3,)`` weighted centroid of the object.
        object_scale: Its RMS radius.
        example_centre: ``(3,)`` of the example.
        example_scale: Its RMS radius.
        rotation: ``(3, 3)`` proper rotation (normalised example -> normalised object).
        shift: ``(3,)`` shift in normalised units.
        chamfer: Symmetric mean Chamfer distance after alignment (units of the RMS radius).
        runner_up: The best score of an alignment distinct from the chosen one (``inf``:
            none), for the tie test.
        as_given: Whether the chosen alignment comes from the frame as given (no rotation
            guessed).
    """

    object_centre: np.ndarray
    object_scale: float
    example_centre: np.ndarray
    example_scale: float
    rotation: np.ndarray
    shift: np.ndarray
    chamfer: float
    runner_up: float
    as_given: bool

    def normalised_object(self, x: ArrayLike) -> np.ndarray:
        """Object points in the normalised frame."""
        return (np.asarray(x, dtype=np.float64) - self.object_centre) / self.object_scale

    def normalised_example(self, x: ArrayLike) -> np.ndarray:
        """Example points mapped into the object's normalised frame."""
        y = (np.asarray(x, dtype=np.float64) - self.example_centre) / self.example_scale
        return y @ self.rotation + self.shift

    def map(self, x: ArrayLike) -> np.ndarray:
        """Example points mapped onto the object (its units and position)."""
        return self.normalised_example(x) * self.object_scale + self.object_centre

    def vertex_map(self, x_obj: ArrayLike, x_ex: ArrayLike) -> np.ndarray:
        """The nearest (aligned) example vertex of every object vertex, ``(n_obj,)``."""
        tree = cKDTree(self.normalised_example(x_ex))
        return tree.query(self.normalised_object(x_obj))[1].astype(np.int64)


def align_shapes(
    x_obj: ArrayLike,
    x_ex: ArrayLike,
    w_obj: ArrayLike | None = None,
    w_ex: ArrayLike | None = None,
    *,
    bound: float = CHAMFER_BOUND,
    margin: float = TIE_MARGIN,
    name: str = "the example",
    parts_obj: Mapping[str, ArrayLike] | None = None,
    parts_ex: Mapping[str, ArrayLike] | None = None,
) -> ShapeAlignment:
    """Align the example's points to the object's (a similarity), or say why not.

    Candidates: the frame as given (centres and scales matched, no rotation) and the
    principal-axes frames (every proper sign flip; every axis permutation too when two
    principal moments are within 15 %), each refined by rigid ICP and scored by the
    symmetric Chamfer distance. The frame as given wins when it scores within ``margin``
    of the best (the user's axes decide a symmetric shape's ambiguity).

    With named parts on both shapes the parts decide instead: of the alignments that fit
    within ``margin`` of the best, the one that puts every shared part's centroid closest
    to its namesake's (root mean square) wins; another one more than 25 degrees away that
    does so as well (within ``margin``) is a symmetry the parts do not break (refused).

    Args:
        x_obj: ``(n, 3)`` object vertices.
        x_ex: ``(n_ex, 3)`` example vertices.
        w_obj: Object vertex weights (:func:`vertex_weights`; default uniform).
        w_ex: Example vertex weights.
        bound: Largest Chamfer distance accepted (units of the RMS radius).
        margin: Relative score difference below which two distinct alignments tie.
        name: The example, in messages.
        parts_obj: Part name -> object point indices (optional).
        parts_ex: Part name -> example point indices (optional; only the names both have
            count).

    Raises:
        AlignmentError: The best alignment's Chamfer distance exceeds ``bound`` (the shapes
            are not similar enough), or two distinct alignments tie (a symmetry that the
            geometry, or the parts, cannot decide).
    """
    xo = np.asarray(x_obj, dtype=np.float64)
    xe = np.asarray(x_ex, dtype=np.float64)
    wo = np.ones(len(xo)) if w_obj is None else np.asarray(w_obj, dtype=np.float64)
    we = np.ones(len(xe)) if w_ex is None else np.asarray(w_ex, dtype=np.float64)
    co, so, ao, mo = _frame(xo, wo)
    ce, se, ae, me = _frame(xe, we)
    po = ((xo - co) / so)[_sample(len(xo), _SAMPLES)]
    pe = ((xe - ce) / se)[_sample(len(xe), _SAMPLES)]
    to = cKDTree(po)
    starts = [(np.eye(3), True)]
    close = np.any(np.abs(np.diff(mo)) <= 0.15 * mo[:-1]) or np.any(
        np.abs(np.diff(me)) <= 0.15 * me[:-1]
    )
    perms = list(itertools.permutations(range(3))) if close else [(0, 1, 2)]
    for perm in perms:
        P = np.eye(3)[:, list(perm)]
        for signs in itertools.product((1.0, -1.0), repeat=3):
            S = np.diag(signs)
            Q = P @ S
            if np.linalg.det(Q) < 0:
                continue
            # example principal axis perm[k] (times sign) -> object principal axis k
            starts.append((ae @ Q @ ao.T, False))
    # ICP from the frame as given and the best-scoring principal-axes starts only
    pre = [_chamfer(pe @ R0, cKDTree(pe @ R0), po, to) for R0, _ in starts[1:]]
    keep = [0] + [1 + int(i) for i in np.argsort(pre)[:_REFINED]]
    found: list[tuple[float, np.ndarray, np.ndarray, bool]] = []
    for R0, given in (starts[i] for i in keep):
        R, t = _icp(pe, po, to, R0, np.zeros(3), iters=15)
        pm = pe @ R + t
        found.append((_chamfer(pm, cKDTree(pm), po, to), R, t, given))
    best = min(found, key=lambda f: f[0])
    given = next(f for f in found if f[3])
    chosen = given if given[0] <= best[0] * (1.0 + margin) + 1e-12 else best
    shared = sorted(set(parts_obj or {}) & set(parts_ex or {}))
    if shared and best[0] <= bound:
        chosen = _by_parts(
            found, best, (xo - co) / so, wo, (xe - ce) / se, we, parts_obj, parts_ex, shared,
            margin, name,
        )  # fmt: skip
    rivals = [f[0] for f in found if _angle_deg(f[1], chosen[1]) > DISTINCT_DEG]
    runner_up = min(rivals) if rivals else float("inf")
    if chosen[0] > bound:
        raise AlignmentError(
            f"{name}: cannot register automatically: after the best rigid alignment the shapes "
            f"differ by a Chamfer distance of {chosen[0]:.3f} of their size (bound {bound}); "
            "give 'correspondences'"
        )
    if not chosen[3] and not shared and runner_up <= chosen[0] * (1.0 + margin):
        raise AlignmentError(
            f"{name}: cannot register automatically: two alignments "
            f"{_angle_deg(chosen[1], next(f[1] for f in found if f[0] == runner_up)):.0f} "
            f"degrees apart fit equally well (Chamfer {chosen[0]:.3f} and {runner_up:.3f}; a "
            "symmetry); give 'correspondences' or the example in the object's axes",
            "tie",
        )
    return ShapeAlignment(co, so, ce, se, chosen[1], chosen[2], chosen[0], runner_up, chosen[3])


def _by_parts(
    found: list[tuple[float, np.ndarray, np.ndarray, bool]],
    best: tuple[float, np.ndarray, np.ndarray, bool],
    yo: np.ndarray,
    wo: np.ndarray,
    ye: np.ndarray,
    we: np.ndarray,
    parts_obj: Mapping[str, ArrayLike] | None,
    parts_ex: Mapping[str, ArrayLike] | None,
    shared: list[str],
    margin: float,
    name: str,
) -> tuple[float, np.ndarray, np.ndarray, bool]:
    """The alignment of :func:`align_shapes` that the named parts choose among those that
    fit within ``margin`` of the ``best``: the smallest RMS distance of the shared parts'
    centroids to their namesakes' (normalised units).

    Raises:
        AlignmentError: Another alignment more than 25 degrees away places the parts as
            well (within ``margin``, or 0.02 of the RMS radius): a symmetry the parts do
            not break (``reason = "parts"``).
    """
    po = _part_centroids(yo, wo, parts_obj or {}, shared)
    pe = _part_centroids(ye, we, parts_ex or {}, shared)

    def miss(f: tuple[float, np.ndarray, np.ndarray, bool]) -> float:
        return float(np.sqrt(np.mean(np.sum((pe @ f[1] + f[2] - po) ** 2, axis=1))))

    fits = [f for f in found if f[0] <= best[0] * (1.0 + margin) + 1e-12]
    chosen = min(fits, key=miss)
    tied = [
        f
        for f in fits
        if _angle_deg(f[1], chosen[1]) > DISTINCT_DEG
        and miss(f) <= max(miss(chosen) * (1.0 + margin), miss(chosen) + 0.02)
    ]
    if tied:
        raise AlignmentError(
            f"{name}: cannot register automatically: two alignments "
            f"{_angle_deg(chosen[1], tied[0][1]):.0f} degrees apart fit equally well (a "
            f"symmetry) and the parts ({', '.join(shared)}) do not tell them apart (their "
            f"centroids lie {miss(chosen):.3f} and {miss(tied[0]):.3f} RMS radii from their "
            "namesakes'); give 'correspondences', or parts that differ on the two sides",
            "parts",
        )
    return chosen


def _farthest_points(x: np.ndarray, k: int) -> np.ndarray:
    """``k`` farthest-point samples of ``x`` (deterministic: starts at the point farthest
    from the centroid)."""
    idx = [int(np.argmax(np.linalg.norm(x - x.mean(axis=0), axis=1)))]
    d = np.linalg.norm(x - x[idx[0]], axis=1)
    for _ in range(1, min(k, len(x))):
        i = int(np.argmax(d))
        idx.append(i)
        d = np.minimum(d, np.linalg.norm(x - x[i], axis=1))
    return np.asarray(idx)


def automatic_correspondences(
    x_obj: ArrayLike,
    x_ex: ArrayLike,
    tri_obj: ArrayLike | None = None,
    tri_ex: ArrayLike | None = None,
    *,
    regions: int = AUTO_REGIONS,
    bound: float = CHAMFER_BOUND,
    margin: float = TIE_MARGIN,
    name: str = "the example",
    parts_obj: Mapping[str, ArrayLike] | None = None,
    parts_ex: Mapping[str, ArrayLike] | None = None,
) -> tuple[list[tuple[np.ndarray, np.ndarray]], ShapeAlignment]:
    """Region pairs of two similar shapes (different meshes, sizes, poses) and the alignment.

    :func:`align_shapes`, then ``regions`` farthest-point centres on the normalised object:
    object region ``r`` is the Voronoi cell of centre ``r`` among the object's vertices,
    example region ``r`` the example vertices whose nearest aligned object vertex lies in
    that cell. Pairs with an empty side are dropped. With named parts on both shapes (a
    generator's part labels: ``head``, ``arm_left``, ...), parts of the same name are paired
    as a whole too, an example vertex of a part the object also has takes its nearest
    object vertex in that part only, and the parts decide a symmetric tie of the alignment
    (:func:`align_shapes`).

    Args:
        x_obj: ``(n, 3)`` object vertices (surface or volume).
        x_ex: ``(n_ex, 3)`` example vertices.
        tri_obj: Object triangles (area weights for the alignment), or ``None``.
        tri_ex: Example triangles, or ``None``.
        regions: Number of region pairs.
        bound: See :func:`align_shapes`.
        margin: See :func:`align_shapes`.
        name: The example, in messages.
        parts_obj: Part name -> object vertex indices (optional).
        parts_ex: Part name -> example vertex indices (optional).

    Returns:
        ``(pairs, alignment)``: ``(object vertex indices, example vertex indices)`` pairs.

    Raises:
        AlignmentError: See :func:`align_shapes`.
    """
    xo = np.asarray(x_obj, dtype=np.float64)
    xe = np.asarray(x_ex, dtype=np.float64)
    al = align_shapes(
        xo,
        xe,
        vertex_weights(xo, tri_obj),
        vertex_weights(xe, tri_ex),
        bound=bound,
        margin=margin,
        name=name,
        parts_obj=parts_obj,
        parts_ex=parts_ex,
    )
    yo = al.normalised_object(xo)
    ye = al.normalised_example(xe)
    centres = yo[_farthest_points(yo, regions)]
    cell_o = cKDTree(centres).query(yo)[1]
    nearest = cKDTree(yo).query(ye)[1]
    pairs = []
    for part in sorted(set(parts_obj or {}) & set(parts_ex or {})):
        io = np.unique(np.asarray(parts_obj[part], dtype=np.int64))
        ie = np.unique(np.asarray(parts_ex[part], dtype=np.int64))
        if io.size and ie.size:
            nearest[ie] = io[cKDTree(yo[io]).query(ye[ie])[1]]
            pairs.append((io, ie))
    cell_e = cell_o[nearest]
    for r in range(len(centres)):
        a, b = np.flatnonzero(cell_o == r), np.flatnonzero(cell_e == r)
        if a.size and b.size:
            pairs.append((a, b))
    return pairs, al
