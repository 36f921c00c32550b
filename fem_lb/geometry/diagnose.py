"""A user's triangle surface diagnosed and cleaned before it is tetrahedralized.

``clean, report = diagnose_surface(points, triangles, name=...)`` merges duplicate
vertices, drops unreferenced vertices, repeated and zero-area triangles, orients every
component consistently (outward where closed), and reports what it found: holes,
non-manifold edges and vertices, near-degenerate triangles, components (disjoint, nested,
overlapping, touching) and the genus of each. Numpy only, local.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import breadth_first_order
from scipy.sparse.csgraph import connected_components as _graph_components

from fem_lb.geometry.simplices import triangle_areas
from fem_lb.geometry.surface import MeshError, check_finite

__all__ = [
    "CleanSurface",
    "SurfaceReport",
    "diagnose_surface",
    "winding_numbers",
]

#: Relative distance (of the bounding-box size) below which vertices are duplicates.
MERGE_RTOL = 1e-9
#: A triangle with area below this times its longest edge squared has zero area (dropped).
ZERO_AREA_RTOL = 1e-12
#: ... and below this one it is near-degenerate (kept, counted).
NEAR_DEGENERATE_RTOL = 1e-3
#: Vertices per component tested for inside/outside the other components.
RELATION_SAMPLES = 64


@dataclass
class SurfaceReport:
    """What :func:`diagnose_surface` found (counts refer to the input).

    Attributes:
        name: The surface, in messages.
        input_vertices: Vertices of the input.
        input_triangles: Triangles of the input.
        vertices: Vertices after cleaning.
        triangles: Triangles after cleaning.
        duplicate_vertices: Vertices merged into an earlier coincident one.
        unreferenced_vertices: Vertices in no triangle (dropped).
        duplicate_triangles: Triangles repeating another's vertices (dropped).
        degenerate_triangles: Zero-area triangles (dropped).
        near_degenerate_triangles: Triangles with area below ``1e-3`` times their
            longest edge squared (kept).
        flipped_triangles: Triangles reoriented to agree with their component.
        boundary_edges: Edges of one triangle (holes; 0 for a closed surface).
        holes: Boundary loops.
        non_manifold_edges: Edges of more than two triangles.
        non_manifold_vertices: Vertices whose triangle fan is not one disk or half-disk.
        non_orientable: Components that cannot be oriented consistently.
        components: Connected components (through shared edges).
        genus: Genus of each component (from its Euler characteristic and holes).
        disjoint: Whether no two components share a vertex, overlap or nest.
        nested: ``(inner, outer)`` component pairs, one wholly inside the other.
        overlapping: Component pairs that intersect (vertices inside and outside).
        touching: Component pairs that share a vertex or a non-manifold edge.
    """

    name: str = "<surface>"
    input_vertices: int = 0
    input_triangles: int = 0
    vertices: int = 0
    triangles: int = 0
    duplicate_vertices: int = 0
    unreferenced_vertices: int = 0
    duplicate_triangles: int = 0
    degenerate_triangles: int = 0
    near_degenerate_triangles: int = 0
    flipped_triangles: int = 0
    boundary_edges: int = 0
    holes: int = 0
    non_manifold_edges: int = 0
    non_manifold_vertices: int = 0
    non_orientable: int = 0
    components: int = 0
    genus: list[int] = field(default_factory=list)
    disjoint: bool = True
    nested: list[tuple[int, int]] = field(default_factory=list)
    overlapping: list[tuple[int, int]] = field(default_factory=list)
    touching: list[tuple[int, int]] = field(default_factory=list)

    @property
    def closed(self) -> bool:
        """No hole."""
        return self.boundary_edges == 0

    @property
    def manifold(self) -> bool:
        """No non-manifold edge or vertex."""
        return self.non_manifold_edges == 0 and self.non_manifold_vertices == 0

    @property
    def clean(self) -> bool:
        """Closed, manifold, orientable, components pairwise apart: gmsh can mesh it as is."""
        return (
            self.closed
            and self.manifold
            and self.non_orientable == 0
            and self.degenerate_triangles == 0
            and not (self.nested or self.overlapping or self.touching)
        )

    def problems(self) -> list[str]:
        """Short text of everything that is not a clean closed manifold."""
        out = []
        for key, label in (
            ("duplicate_vertices", "duplicate vertices (merged)"),
            ("unreferenced_vertices", "unreferenced vertices (dropped)"),
            ("duplicate_triangles", "repeated triangles (dropped)"),
            ("degenerate_triangles", "zero-area triangles (dropped)"),
            ("near_degenerate_triangles", "near-degenerate triangles"),
            ("flipped_triangles", "triangles reoriented"),
            ("holes", "holes"),
            ("non_manifold_edges", "non-manifold edges"),
            ("non_manifold_vertices", "non-manifold vertices"),
            ("non_orientable", "non-orientable components"),
        ):
            n = getattr(self, key)
            if n:
                out.append(f"{n} {label}")
        for key in ("nested", "overlapping", "touching"):
            pairs = getattr(self, key)
            if pairs:
                out.append(f"{len(pairs)} {key} component pairs")
        return out

    def to_json(self) -> dict[str, Any]:
        """The report as JSON types."""
        out = asdict(self)
        for key in ("nested", "overlapping", "touching"):
            out[key] = [list(p) for p in out[key]]
        out["closed"], out["manifold"], out["clean"] = self.closed, self.manifold, self.clean
        return out


@dataclass
class CleanSurface:
    """The cleaned surface.

    Attributes:
        points: ``(n, 3)`` vertices (input order, duplicates and unreferenced dropped).
        triangles: ``(T, 3)`` triangles, consistently oriented per component.
        vertex_of_input: Cleaned vertex of every input vertex (``-1``: unreferenced).
        triangle_of_input: Cleaned triangle of every input triangle (``-1``: dropped).
        component: Component of every cleaned triangle.
    """

    points: np.ndarray
    triangles: np.ndarray
    vertex_of_input: np.ndarray
    triangle_of_input: np.ndarray
    component: np.ndarray


def winding_numbers(query: np.ndarray, points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Generalised winding number of a triangle surface at each query point.

    About 1 inside a closed outward-oriented surface, 0 outside (Jacobson et al. 2013):
    the sum of the triangles' signed solid angles over 4 pi.

    Args:
        query: ``(q, 3)`` points.
        points: ``(N, 3)`` vertices.
        triangles: ``(T, 3)`` triangles.
    """
    q = np.asarray(query, dtype=np.float64)
    out = np.zeros(q.shape[0])
    tri = np.asarray(triangles, dtype=np.int64)
    chunk = max(1, 2_000_000 // max(tri.shape[0], 1))
    for s in range(0, q.shape[0], chunk):
        a, b, c = (points[tri[:, i]][None, :, :] - q[s : s + chunk, None, :] for i in range(3))
        la, lb, lc = (np.linalg.norm(v, axis=2) for v in (a, b, c))
        det = np.einsum("qti,qti->qt", a, np.cross(b, c))
        den = (
            la * lb * lc
            + lc * np.einsum("qti,qti->qt", a, b)
            + la * np.einsum("qti,qti->qt", b, c)
            + lb * np.einsum("qti,qti->qt", c, a)
        )
        out[s : s + chunk] = 2.0 * np.arctan2(det, den).sum(axis=1) / (4.0 * np.pi)
    return out


def _merge(points: np.ndarray, tol: float) -> np.ndarray:
    """Representative (first coincident) vertex of every vertex."""
    key = np.round(points / tol).astype(np.int64)
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    return first[inverse.reshape(-1)]


def _triangle_graph(tri: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Half-edges: ``(edge id per half-edge (3T,), edges (E, 2), triangles per edge (E,))``."""
    half = np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])
    key = np.sort(half, axis=1)
    n = int(tri.max()) + 1
    code, eid, counts = np.unique(
        key[:, 0] * n + key[:, 1], return_inverse=True, return_counts=True
    )
    edges = np.column_stack([code // n, code % n])
    return eid.reshape(-1), edges, counts


def _orient(
    tri: np.ndarray, eid: np.ndarray, counts: np.ndarray
) -> tuple[np.ndarray, np.ndarray, int]:
    """Consistent orientation over manifold edges: the parity of a breadth-first tree.

    Returns:
        ``(flip flag per triangle, component per triangle, non-orientable components)``.
    """
    n_tri = tri.shape[0]
    half_tri = np.tile(np.arange(n_tri), 3)
    half_start = tri.T.ravel()  # half-edge k*T + t starts at corner k of triangle t
    manifold = counts[eid] == 2
    order = np.argsort(eid[manifold], kind="stable")
    owners = half_tri[manifold][order].reshape(-1, 2)
    starts = half_start[manifold][order].reshape(-1, 2)
    # both half-edges of an edge start at the same vertex: the two need opposite flips
    odd = starts[:, 0] == starts[:, 1]
    adj = sp.coo_matrix(
        (np.ones(2 * len(owners)),
         (np.concatenate([owners[:, 0], owners[:, 1]]),
          np.concatenate([owners[:, 1], owners[:, 0]]))),
        shape=(n_tri, n_tri),
    ).tocsr()  # fmt: skip
    n_comp, comp = _graph_components(adj, directed=False)
    # a spanning forest: every triangle's parent, from each component's first triangle
    parent = np.arange(n_tri)
    roots = np.unique(comp, return_index=True)[1]
    for r in roots:
        order_c, pred = breadth_first_order(adj, int(r), directed=False)
        parent[order_c[1:]] = pred[order_c[1:]]
    # parity of the edge to the parent: look the pair up among the manifold edges
    lo, hi = np.minimum(owners[:, 0], owners[:, 1]), np.maximum(owners[:, 0], owners[:, 1])
    key = lo * n_tri + hi
    sort = np.argsort(key)
    child = np.arange(n_tri)
    pk = np.minimum(child, parent) * n_tri + np.maximum(child, parent)
    pos = np.clip(np.searchsorted(key[sort], pk), 0, max(len(key) - 1, 0))
    has = parent != child
    par = np.zeros(n_tri, dtype=bool)
    if len(key):
        par[has] = odd[sort][pos[has]]
    anc = parent.copy()
    for _ in range(int(np.ceil(np.log2(max(n_tri, 2)))) + 1):  # pointer jumping to the roots
        par = par ^ par[anc]
        anc = anc[anc]
    flip = par
    bad_edge = (flip[owners[:, 0]] ^ flip[owners[:, 1]]) != odd
    bad = int(np.unique(comp[owners[bad_edge, 0]]).size)
    return flip, comp, bad


def _signed_volume(points: np.ndarray, tri: np.ndarray) -> float:
    p = points[tri]
    return float(np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum() / 6.0)


def diagnose_surface(
    points: np.ndarray, triangles: np.ndarray, *, name: str = "<surface>"
) -> tuple[CleanSurface, SurfaceReport]:
    """Clean a triangle surface and report what it is made of.

    Args:
        points: ``(N, 3)`` vertices.
        triangles: ``(T, 3)`` triangles.
        name: The surface (file name), in messages.

    Returns:
        ``(clean surface, report)``.

    Raises:
        MeshError: Bad shapes, non-finite coordinates, indices out of range, no triangle
            with an area.
    """
    pts = np.asarray(points, dtype=np.float64)
    tri_in = np.asarray(triangles)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise MeshError(f"{name}: points must have shape (N, 3), got {pts.shape}")
    if tri_in.ndim != 2 or tri_in.shape[1] != 3 or tri_in.shape[0] == 0:
        raise MeshError(f"{name}: needs triangles of shape (T, 3), got {tri_in.shape}")
    tri_in = tri_in.astype(np.int64)
    check_finite(pts, name)
    n_in = pts.shape[0]
    if tri_in.min() < 0 or tri_in.max() >= n_in:
        raise MeshError(f"{name}: a triangle refers to a vertex index outside 0..{n_in - 1}")
    rep = SurfaceReport(name=name, input_vertices=n_in, input_triangles=tri_in.shape[0])
    size = float(np.ptp(pts, axis=0).max()) or 1.0
    rpr = _merge(pts, MERGE_RTOL * size)
    used_before = np.zeros(n_in, dtype=bool)
    used_before[tri_in.ravel()] = True
    rep.duplicate_vertices = int((used_before & (rpr != np.arange(n_in))).sum())
    tri = rpr[tri_in]
    keep = (tri[:, 0] != tri[:, 1]) & (tri[:, 1] != tri[:, 2]) & (tri[:, 2] != tri[:, 0])
    p = pts[tri]
    e2 = np.stack([((p[:, i] - p[:, (i + 1) % 3]) ** 2).sum(1) for i in range(3)], 1).max(1)
    area = triangle_areas(pts, tri)
    zero = keep & ~(area > ZERO_AREA_RTOL * e2)
    rep.degenerate_triangles = int((~keep).sum() + zero.sum())
    keep &= ~zero
    rep.near_degenerate_triangles = int((keep & (area < NEAR_DEGENERATE_RTOL * e2)).sum())
    idx = np.flatnonzero(keep)
    _, first = np.unique(np.sort(tri[idx], axis=1), axis=0, return_index=True)
    rep.duplicate_triangles = int(idx.size - first.size)
    idx = idx[np.sort(first)]
    if idx.size == 0:
        raise MeshError(f"{name}: no triangle with a nonzero area")
    tri = tri[idx]
    used = np.zeros(n_in, dtype=bool)
    used[tri.ravel()] = True
    rep.unreferenced_vertices = int((~used_before).sum())
    new = np.full(n_in, -1, dtype=np.int64)
    new[used] = np.arange(int(used.sum()))
    vertex_of_input = new[rpr]
    vertex_of_input[~used_before] = -1
    tri = new[tri]
    pts_c = pts[used]
    triangle_of_input = np.full(tri_in.shape[0], -1, dtype=np.int64)
    triangle_of_input[idx] = np.arange(idx.size)

    eid, edges, counts = _triangle_graph(tri)
    rep.boundary_edges = int((counts == 1).sum())
    rep.non_manifold_edges = int((counts > 2).sum())
    flip, comp, rep.non_orientable = _orient(tri, eid, counts)
    n_comp = int(comp.max()) + 1
    open_tri = (counts[eid.reshape(3, -1)] == 1).any(axis=0)
    oriented = tri.copy()
    oriented[flip] = oriented[flip][:, [0, 2, 1]]
    for c in range(n_comp):  # closed components outward (positive enclosed volume)
        sel = comp == c
        if not open_tri[sel].any() and _signed_volume(pts_c - pts_c.mean(0), oriented[sel]) < 0:
            flip[sel] = ~flip[sel]
    oriented = tri.copy()
    oriented[flip] = oriented[flip][:, [0, 2, 1]]
    rep.flipped_triangles = int(flip.sum())
    rep.components = n_comp
    rep.vertices, rep.triangles = pts_c.shape[0], tri.shape[0]
    _topology(rep, pts_c, oriented, comp, eid, edges, counts)
    clean = CleanSurface(pts_c, oriented, vertex_of_input, triangle_of_input, comp)
    return clean, rep


def _topology(
    rep: SurfaceReport,
    pts: np.ndarray,
    tri: np.ndarray,
    comp: np.ndarray,
    eid: np.ndarray,
    edges: np.ndarray,
    counts: np.ndarray,
) -> None:
    """Holes, non-manifold vertices, genus and component relations into ``rep``."""
    n, n_comp = pts.shape[0], rep.components
    # boundary loops: components of the graph of boundary edges
    b = edges[counts == 1]
    if b.size:
        verts = np.unique(b)
        loc = np.searchsorted(verts, b)
        g = sp.coo_matrix((np.ones(len(b)), (loc[:, 0], loc[:, 1])), shape=(verts.size,) * 2)
        rep.holes = int(_graph_components(g, directed=False)[0])
    # non-manifold vertices: the corners at a vertex joined through manifold edges are
    # not one piece
    n_tri = tri.shape[0]
    half_tri = np.tile(np.arange(n_tri), 3)
    man = counts[eid] == 2
    order = np.argsort(eid[man], kind="stable")
    pair_t = half_tri[man][order].reshape(-1, 2)
    pair_e = edges[eid[man][order].reshape(-1, 2)[:, 0]]
    rows, cols = [], []
    for end in (0, 1):
        v = pair_e[:, end]
        k0 = np.argmax(tri[pair_t[:, 0]] == v[:, None], axis=1)
        k1 = np.argmax(tri[pair_t[:, 1]] == v[:, None], axis=1)
        rows.append(k0 * n_tri + pair_t[:, 0])
        cols.append(k1 * n_tri + pair_t[:, 1])
    g = sp.coo_matrix(
        (np.ones(2 * len(pair_t)), (np.concatenate(rows), np.concatenate(cols))),
        shape=(3 * n_tri, 3 * n_tri),
    )
    _, lab = _graph_components(g, directed=False)
    corner_v = tri.T.ravel()
    pieces = np.unique(np.column_stack([corner_v, lab]), axis=0)[:, 0]
    rep.non_manifold_vertices = int((np.bincount(pieces, minlength=n) > 1).sum())
    # vertex components vs edge components: touching components share a vertex
    vert_comp = np.full(n, -1, dtype=np.int64)
    for k in range(3):
        vert_comp[tri[:, k]] = comp
    touch = set()
    for k in range(3):
        a, c = comp, vert_comp[tri[:, k]]
        for x, y in zip(a[a != c], c[a != c], strict=True):
            touch.add((int(min(x, y)), int(max(x, y))))
    rep.touching = sorted(touch)
    # genus per component: chi = V - E + F, g = (2 - chi - holes) / 2
    e_comp = np.full(edges.shape[0], -1, dtype=np.int64)
    e_comp[eid] = np.tile(comp, 3)
    bl = np.zeros(n_comp, dtype=np.int64)
    if b.size:
        verts = np.unique(b)
        loc = np.searchsorted(verts, b)
        g = sp.coo_matrix((np.ones(len(b)), (loc[:, 0], loc[:, 1])), shape=(verts.size,) * 2)
        _, lab = _graph_components(g, directed=False)
        loop_comp = np.full(lab.max() + 1, -1)
        loop_comp[lab] = vert_comp[verts]
        bl = np.bincount(loop_comp, minlength=n_comp)
    v_c = np.bincount(vert_comp[vert_comp >= 0], minlength=n_comp)
    e_c = np.bincount(e_comp, minlength=n_comp)
    f_c = np.bincount(comp, minlength=n_comp)
    chi = v_c - e_c + f_c
    rep.genus = [int(max(0, (2 - x - h) // 2)) for x, h in zip(chi, bl, strict=True)]
    # nesting and overlap of closed components, by winding numbers of sampled vertices
    closed = [not (counts[eid.reshape(3, -1)[:, comp == c]] == 1).any() for c in range(n_comp)]
    lo = np.array([pts[np.unique(tri[comp == c])].min(0) for c in range(n_comp)])
    hi = np.array([pts[np.unique(tri[comp == c])].max(0) for c in range(n_comp)])
    rng = np.random.default_rng(0)
    for a in range(n_comp):
        va = np.unique(tri[comp == a])
        sample = pts[rng.choice(va, size=min(RELATION_SAMPLES, va.size), replace=False)]
        for c in range(n_comp):
            if a == c or not closed[c] or (a, c) in touch or (c, a) in touch:
                continue
            if np.any(lo[a] > hi[c]) or np.any(hi[a] < lo[c]):
                continue
            w = np.abs(winding_numbers(sample, pts, tri[comp == c])) > 0.5
            if w.all():
                rep.nested.append((a, c))
            elif w.any() and (min(a, c), max(a, c)) not in rep.overlapping:
                rep.overlapping.append((min(a, c), max(a, c)))
    rep.disjoint = not (rep.nested or rep.overlapping or rep.touching)
