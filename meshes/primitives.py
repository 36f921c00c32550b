"""Analytic shape primitives meshed with gmsh (sphere, torus, rectangle, ...).

Every generator returns a :class:`meshio.Mesh` with

* ``points``: float64 array of shape ``(N, 3)`` holding only nodes referenced by the cells,
  numbered contiguously with the corner (vertex) nodes first (``0 .. nv-1``) and the
  higher-order nodes after them;
* exactly one cell block: ``"triangle"``, ``"triangle6"`` or ``"triangle10"`` (geometry
  order 1, 2, 3) for surfaces, ``"tetra"`` for volumes, with gmsh's local node ordering
  (triangle10: 3 vertices, 2 nodes on edge v0-v1, 2 on v1-v2, 2 on v2-v0, interior node);
* python attributes ``order`` (geometry order), ``generator`` (function name) and ``params``
  (the shape parameters). They are lost by ``meshio`` I/O and copies.

Closed surfaces are consistently oriented with outward normals; the orientation of every
element is checked (no zero-area or inverted element) before a mesh is returned. High-order
nodes of gmsh meshes lie on the exact CAD geometry (``gmsh.model.mesh.setOrder``).

gmsh places high-order nodes at interpolated *parametric* coordinates of the CAD surface, so on
very coarse meshes (``h`` comparable to the radius of curvature, e.g. ``order=3`` with
``h >= 1`` on the unit sphere, ``h >= 0.6`` on the default torus) curved elements fold; such
meshes are rejected with a :class:`RuntimeError` ("reduce h"). ``h <= 0.6 * radius`` is safe
for spheres and cylinders, ``h <= r`` for the torus.

All gmsh generators are deterministic (fixed algorithm, seed, one thread), so every MPI rank
calling them independently builds the identical mesh.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import meshio
import numpy as np

from fem_lb.geometry.simplices import tet_volumes

__all__ = [
    "BENCH_SPHERE_SIZES",
    "CELL_TYPES",
    "check_elements",
    "elevate_order",
    "element_jacobian_ratio",
    "make_mesh",
    "gmsh_model",
    "hemisphere",
    "icosphere",
    "num_vertices",
    "rectangle",
    "reference_nodes",
    "sphere",
    "torus",
    "two_spheres",
]

#: Target sizes ``h`` of :func:`sphere` (unit radius, ``order=1``) for the benchmark
#: resolutions. Keys are the approximate vertex counts, values the ``h`` to pass. Measured
#: with gmsh 4.15.2: h=0.15 -> 688, 0.075 -> 2718, 0.0375 -> 10 737, 0.01875 -> 42 645
#: vertices (about ``15 / h**2``).
BENCH_SPHERE_SIZES: dict[int, float] = {700: 0.15, 2700: 0.075, 10700: 0.0375, 42600: 0.01875}

#: meshio cell type of a surface of geometry order ``k``.
CELL_TYPES: dict[int, str] = {1: "triangle", 2: "triangle6", 3: "triangle10"}

_GMSH_NAMES = {"triangle": "Triangle", "tetra": "Tetrahedron"}

# Local permutation that reverses the orientation of an element in gmsh ordering
# (swap v1 <-> v2 and re-order the edge nodes accordingly).
_FLIP = {
    "triangle": np.array([0, 2, 1]),
    "triangle6": np.array([0, 2, 1, 5, 4, 3]),
    "triangle10": np.array([0, 2, 1, 8, 7, 6, 5, 4, 3, 9]),
    "tetra": np.array([0, 2, 1, 3]),
}

# Options set for every gmsh call (restored afterwards).
_GMSH_OPTIONS: dict[str, float] = {
    "General.Terminal": 0,
    "General.Verbosity": 2,
    "General.NumThreads": 1,
    "Mesh.MaxNumThreads1D": 1,
    "Mesh.MaxNumThreads2D": 1,
    "Mesh.MaxNumThreads3D": 1,
    "Mesh.RandomSeed": 1,
    "Mesh.Algorithm": 6,  # Frontal-Delaunay
    "Mesh.Algorithm3D": 1,  # Delaunay
    "Mesh.MeshSizeFromCurvature": 0,
    "Mesh.MeshSizeExtendFromBoundary": 1,
    "Mesh.MeshSizeFromPoints": 1,
    "Mesh.MeshSizeFactor": 1,
    "Mesh.HighOrderOptimize": 0,
    "Mesh.SecondOrderLinear": 0,
    "Mesh.SecondOrderIncomplete": 0,
    "Mesh.ElementOrder": 1,
    "Mesh.Optimize": 1,
    "Mesh.OptimizeNetgen": 0,
    "Mesh.Smoothing": 1,
}


# --------------------------------------------------------------------------------------------
# Reference elements and checks
# --------------------------------------------------------------------------------------------
def reference_nodes(order: int) -> np.ndarray:
    """Reference coordinates of the nodes of a Lagrange triangle in gmsh ordering.

    Args:
        order: Geometry order 1, 2 or 3.

    Returns:
        Array of shape ``(nloc, 2)`` on the unit triangle ``(0,0), (1,0), (0,1)``.
    """
    if order == 1:
        return np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    if order == 2:
        return np.array([[0, 0], [1, 0], [0, 1], [0.5, 0], [0.5, 0.5], [0, 0.5]], dtype=float)
    if order == 3:
        t = 1.0 / 3.0
        return np.array(
            [
                [0, 0],
                [1, 0],
                [0, 1],
                [t, 0],
                [2 * t, 0],
                [2 * t, t],
                [t, 2 * t],
                [0, 2 * t],
                [0, t],
                [t, t],
            ],
            dtype=float,
        )
    raise ValueError(f"order must be 1, 2 or 3, got {order}")


def _order_of(cell_type: str) -> int:
    for k, name in CELL_TYPES.items():
        if name == cell_type:
            return k
    raise ValueError(f"not a triangle cell type: {cell_type}")


def _basis_gradients(order: int, samples: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Derivatives of the Lagrange basis (gmsh ordering) at reference ``samples``."""
    ref = reference_nodes(order)
    exps = [(p, q) for p in range(order + 1) for q in range(order + 1 - p)]
    vander = np.array([[x**p * y**q for p, q in exps] for x, y in ref])
    coef = np.linalg.inv(vander)  # column j: monomial coefficients of basis j
    x, y = samples[:, 0], samples[:, 1]
    dmx = np.stack([p * x ** max(p - 1, 0) * y**q if p else 0 * x for p, q in exps], axis=1)
    dmy = np.stack([q * x**p * y ** max(q - 1, 0) if q else 0 * x for p, q in exps], axis=1)
    return dmx @ coef, dmy @ coef


def _sample_points(order: int) -> np.ndarray:
    """Reference points at which element Jacobians are checked (nodes + a finer lattice)."""
    n = 3 * order + 2
    pts = [(i / n, j / n) for i in range(n + 1) for j in range(n + 1 - i)]
    return np.array(pts, dtype=float)


def element_jacobian_ratio(points: np.ndarray, cells: np.ndarray, order: int) -> np.ndarray:
    """Minimum ratio of the curved to the straight (vertex) triangle Jacobian per element.

    For an element ``x(xi, eta)`` the ratio ``n(xi,eta) . n0 / |n0|^2`` with
    ``n = x_xi x x_eta`` and ``n0 = (x1 - x0) x (x2 - x0)`` is 1 for straight triangles and
    stays positive for valid curved ones.

    Args:
        points: Node coordinates ``(N, 3)``.
        cells: Connectivity ``(ne, nloc)`` in gmsh ordering.
        order: Geometry order.

    Returns:
        Array ``(ne,)`` of the minimum ratio over the sample points of each element.
    """
    x = points[cells]  # (ne, nloc, 3)
    n0 = np.cross(x[:, 1] - x[:, 0], x[:, 2] - x[:, 0])
    if order == 1:
        return np.ones(len(cells))
    gx, gy = _basis_gradients(order, _sample_points(order))
    t1 = np.einsum("sl,eld->esd", gx, x)
    t2 = np.einsum("sl,eld->esd", gy, x)
    n = np.cross(t1, t2)
    ratio = np.einsum("esd,ed->es", n, n0) / np.einsum("ed,ed->e", n0, n0)[:, None]
    return ratio.min(axis=1)


def check_elements(mesh: meshio.Mesh, *, rel_tol: float = 1e-12) -> None:
    """Raise if a mesh has zero-area / zero-volume or inverted elements.

    Triangles must have a vertex area above ``rel_tol * max_edge**2`` and (for curved
    elements) a positive Jacobian ratio (:func:`element_jacobian_ratio`) everywhere; tetrahedra
    must have a positive signed volume above ``rel_tol * max_edge**3``.

    Args:
        mesh: Mesh with one cell block.
        rel_tol: Relative tolerance for degenerate elements.

    Raises:
        RuntimeError: If a degenerate or inverted element is found.
    """
    block = mesh.cells[0]
    cells = block.data
    pts = mesh.points
    if block.type == "tetra":
        x = pts[cells]
        e = x[:, 1:] - x[:, :1]
        vol = tet_volumes(pts, cells)
        lmax = np.linalg.norm(e, axis=2).max(axis=1)
        bad = vol <= rel_tol * lmax**3
        if bad.any():
            raise RuntimeError(f"{bad.sum()} degenerate/inverted tetrahedra")
        return
    order = _order_of(block.type)
    x = pts[cells[:, :3]]
    area2 = np.linalg.norm(np.cross(x[:, 1] - x[:, 0], x[:, 2] - x[:, 0]), axis=1)
    lmax = np.max([np.linalg.norm(x[:, i] - x[:, i - 1], axis=1) for i in range(3)], axis=0)
    if (bad := area2 <= rel_tol * lmax**2).any():
        raise RuntimeError(f"{bad.sum()} zero-area triangles")
    ratio = element_jacobian_ratio(pts, cells, order)
    if (bad := ratio <= 0.0).any():
        raise RuntimeError(
            f"{bad.sum()} inverted curved triangles (min Jacobian ratio {ratio.min():g}); "
            "the mesh is too coarse for this geometry order, reduce h"
        )


def num_vertices(mesh: meshio.Mesh) -> int:
    """Number of corner (vertex) nodes; they are the first points of every generated mesh."""
    block = mesh.cells[0]
    ncorner = 4 if block.type == "tetra" else 3
    return int(block.data[:, :ncorner].max()) + 1


def make_mesh(
    points: np.ndarray,
    cells: np.ndarray,
    cell_type: str,
    *,
    order: int,
    generator: str,
    params: dict[str, Any],
    check: bool = True,
) -> meshio.Mesh:
    """Wrap points/cells into a :class:`meshio.Mesh` with ``order``/``generator``/``params``.

    Args:
        points: ``(N, 3)`` coordinates (vertex nodes first).
        cells: ``(ne, nloc)`` connectivity.
        cell_type: meshio cell type.
        order: Geometry order stored as ``mesh.order``.
        generator: Name stored as ``mesh.generator``.
        params: Parameters stored as ``mesh.params``.
        check: Run :func:`check_elements`.

    Returns:
        The mesh.
    """
    points = np.ascontiguousarray(points, dtype=np.float64)
    cells = np.ascontiguousarray(cells, dtype=np.int64)
    mesh = meshio.Mesh(points, [(cell_type, cells)])
    mesh.order = order
    mesh.generator = generator
    mesh.params = dict(params)
    if check:
        check_elements(mesh)
    return mesh


# --------------------------------------------------------------------------------------------
# Orientation
# --------------------------------------------------------------------------------------------
def _signed_volume(points: np.ndarray, tri: np.ndarray, ref: np.ndarray) -> float:
    x = points[tri] - ref
    return float(np.einsum("ij,ij->i", np.cross(x[:, 0], x[:, 1]), x[:, 2]).sum() / 6.0)


def _orient_patches(
    points: np.ndarray,
    cells: np.ndarray,
    patch: np.ndarray,
    cell_type: str,
    ref: Callable[[np.ndarray], np.ndarray] | None = None,
) -> np.ndarray:
    """Orient triangle patches consistently and outward (positive signed volume).

    Each patch (e.g. one gmsh surface entity) must be internally consistently oriented. Patches
    are flipped so that neighbouring patches agree; then each connected component is flipped
    so that its signed volume with respect to ``ref(vertex_coords)`` (default: the centroid of
    its vertices) is positive.

    Args:
        points: Coordinates.
        cells: Connectivity ``(ne, nloc)``; corners in the first 3 columns.
        patch: Patch id ``(ne,)`` with values ``0 .. np-1``.
        cell_type: meshio cell type (selects the flip permutation).
        ref: Reference point of the signed volume as a function of the component's vertices.

    Returns:
        The re-oriented connectivity (a new array).

    Raises:
        RuntimeError: If a patch is not internally consistent or patches cannot be oriented.
    """
    cells = cells.copy()
    tri = cells[:, :3]
    npatch = int(patch.max()) + 1
    a = tri.reshape(-1)
    b = np.roll(tri, -1, axis=1).reshape(-1)
    epatch = np.repeat(patch, 3)
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    fwd = a < b
    key = lo * (int(tri.max()) + 1) + hi
    srt = np.argsort(key, kind="stable")
    key, fwd, epatch = key[srt], fwd[srt], epatch[srt]
    same = np.nonzero(key[1:] == key[:-1])[0]
    i, j = same, same + 1
    inner = epatch[i] == epatch[j]
    if np.any(fwd[i][inner] == fwd[j][inner]):
        raise RuntimeError("a gmsh surface patch is not consistently oriented")
    # neighbouring patches: relation flip_p xor flip_q == (fwd_p == fwd_q)
    nbrs: dict[int, list[tuple[int, bool]]] = {p: [] for p in range(npatch)}
    links = np.stack(
        [epatch[i][~inner], epatch[j][~inner], fwd[i][~inner] == fwd[j][~inner]], axis=1
    )
    for p, q, rel in np.unique(links.astype(np.int64), axis=0):
        nbrs[int(p)].append((int(q), bool(rel)))
        nbrs[int(q)].append((int(p), bool(rel)))
    flip = np.full(npatch, -1, dtype=int)
    comp = np.full(npatch, -1, dtype=int)
    ncomp = 0
    for start in range(npatch):
        if flip[start] >= 0:
            continue
        flip[start], comp[start] = 0, ncomp
        stack = [start]
        while stack:
            p = stack.pop()
            for q, rel in nbrs[p]:
                want = flip[p] ^ int(rel)
                if flip[q] < 0:
                    flip[q], comp[q] = want, ncomp
                    stack.append(q)
                elif flip[q] != want:
                    raise RuntimeError("surface is not orientable")
        ncomp += 1
    perm = _FLIP[cell_type]
    flip_cell = flip[patch].astype(bool)
    cells[flip_cell] = cells[flip_cell][:, perm]
    for c in range(ncomp):
        sel = comp[patch] == c
        t = cells[sel, :3]
        verts = points[np.unique(t)]
        r = ref(verts) if ref is not None else verts.mean(axis=0)
        if _signed_volume(points, t, r) < 0:
            cells[sel] = cells[sel][:, perm]
    return cells


# --------------------------------------------------------------------------------------------
# gmsh plumbing
# --------------------------------------------------------------------------------------------
@contextlib.contextmanager
def gmsh_model(name: str, h: float) -> Iterator[Any]:
    """Context manager yielding the ``gmsh`` module with a fresh, current model.

    Initialises gmsh if needed (``interruptible=False``, no config files) and finalises it
    only in that case; sets deterministic meshing options and the uniform target size ``h``
    (``Mesh.MeshSizeMin = Mesh.MeshSizeMax = h``), and restores the previous options and
    current model afterwards. The model is always removed.

    Args:
        name: Model name (a unique suffix is added).
        h: Target element size.

    Yields:
        The ``gmsh`` module.
    """
    import gmsh

    own = not gmsh.isInitialized()
    if own:
        gmsh.initialize(readConfigFiles=False, interruptible=False)
    prev_model = None if own else gmsh.model.getCurrent()
    options = dict(_GMSH_OPTIONS)
    options["Mesh.MeshSizeMin"] = float(h)
    options["Mesh.MeshSizeMax"] = float(h)
    saved: dict[str, float] = {}
    try:
        for key, val in options.items():
            saved[key] = gmsh.option.getNumber(key)
            gmsh.option.setNumber(key, val)
        gmsh.model.add(f"fem_lb_{name}_{id(saved):x}")
        try:
            yield gmsh
        finally:
            gmsh.model.remove()
    finally:
        for key, val in saved.items():
            gmsh.option.setNumber(key, val)
        if own:
            gmsh.finalize()
        elif prev_model:
            with contextlib.suppress(Exception):
                gmsh.model.setCurrent(prev_model)


def _extract(
    gmsh: Any,
    dim: int,
    order: int,
    entities: Sequence[int],
) -> tuple[np.ndarray, np.ndarray, np.ndarray, str]:
    """Read the elements of ``entities`` of dimension ``dim`` from the current gmsh model.

    Returns:
        ``points`` (vertex nodes first), ``cells``, ``patch`` (index into ``entities`` of
        every cell) and the meshio cell type.
    """
    family = "Triangle" if dim == 2 else "Tetrahedron"
    cell_type = CELL_TYPES[order] if dim == 2 else {1: "tetra"}[order]
    etype = gmsh.model.mesh.getElementType(family, order)
    nloc = gmsh.model.mesh.getElementProperties(etype)[3]
    ncorner = 3 if dim == 2 else 4
    blocks, patch = [], []
    for k, tag in enumerate(entities):
        _, ntags = gmsh.model.mesh.getElementsByType(etype, tag)
        conn = np.asarray(ntags, dtype=np.int64).reshape(-1, nloc)
        blocks.append(conn)
        patch.append(np.full(len(conn), k, dtype=np.int64))
    conn = np.concatenate(blocks)
    patch_arr = np.concatenate(patch)
    if len(conn) == 0:
        raise RuntimeError("gmsh produced no elements")
    vtags = np.unique(conn[:, :ncorner])
    htags = np.unique(conn[:, ncorner:])
    if np.intersect1d(vtags, htags).size:
        raise RuntimeError("a gmsh node is both a corner and a high-order node")
    node_tags, coords, _ = gmsh.model.mesh.getNodes(returnParametricCoord=False)
    node_tags = np.asarray(node_tags, dtype=np.int64)
    coords = np.asarray(coords, dtype=np.float64).reshape(-1, 3)
    where = np.full(int(max(node_tags.max(), conn.max())) + 1, -1, dtype=np.int64)
    where[node_tags] = np.arange(len(node_tags))
    used = np.concatenate([vtags, htags])
    if (where[used] < 0).any():
        raise RuntimeError("element references an unknown gmsh node")
    points = coords[where[used]]
    renum = np.full(len(where), -1, dtype=np.int64)
    renum[used] = np.arange(len(used))
    return points, renum[conn], patch_arr, cell_type


def _surface_mesh(
    gmsh: Any,
    order: int,
    surfaces: Sequence[int],
    *,
    generator: str,
    params: dict[str, Any],
    ref: Callable[[np.ndarray], np.ndarray] | None = None,
    orient: bool = True,
) -> meshio.Mesh:
    """Generate the 2D mesh of the current model and return the given surfaces."""
    _check_order(order)
    gmsh.model.mesh.generate(2)
    if order > 1:
        gmsh.model.mesh.setOrder(order)
    points, cells, patch, cell_type = _extract(gmsh, 2, order, surfaces)
    if orient:
        cells = _orient_patches(points, cells, patch, cell_type, ref)
    return make_mesh(points, cells, cell_type, order=order, generator=generator, params=params)


def _check_order(order: int) -> None:
    if order not in (1, 2, 3):
        raise ValueError(f"order must be 1, 2 or 3, got {order}")


def _check_h(h: float) -> None:
    if not h > 0:
        raise ValueError(f"h must be positive, got {h}")


# --------------------------------------------------------------------------------------------
# Generators
# --------------------------------------------------------------------------------------------
def sphere(
    radius: float = 1.0,
    center: Sequence[float] = (0.0, 0.0, 0.0),
    *,
    h: float = 0.2,
    order: int = 1,
) -> meshio.Mesh:
    """Unstructured triangulation of a sphere (OpenCASCADE sphere, Frontal-Delaunay).

    For the unit sphere the vertex count is about ``15 / h**2`` (see
    :data:`BENCH_SPHERE_SIZES`).

    Args:
        radius: Sphere radius.
        center: Centre.
        h: Target element size.
        order: Geometry order (1, 2, 3); high-order nodes lie on the sphere.

    Returns:
        Closed, outward oriented surface mesh (Euler characteristic 2).
    """
    _check_h(h)
    _check_order(order)
    c = tuple(float(v) for v in center)
    with gmsh_model("sphere", h) as gmsh:
        vol = gmsh.model.occ.addSphere(*c, float(radius))
        gmsh.model.occ.synchronize()
        surfs = [t for _, t in gmsh.model.getBoundary([(3, vol)], oriented=False)]
        return _surface_mesh(
            gmsh,
            order,
            surfs,
            generator="sphere",
            params={"radius": radius, "center": c, "h": h},
        )


def hemisphere(radius: float = 1.0, *, h: float = 0.2, order: int = 1) -> meshio.Mesh:
    """Open upper hemisphere ``|x| = radius, z >= 0`` centred at the origin.

    Args:
        radius: Sphere radius.
        h: Target element size.
        order: Geometry order (1, 2, 3); high-order nodes lie on the sphere.

    Returns:
        Surface mesh with outward normals and one boundary loop, the circle
        ``z = 0, x^2 + y^2 = radius^2`` (Euler characteristic 1).
    """
    _check_h(h)
    _check_order(order)
    with gmsh_model("hemisphere", h) as gmsh:
        vol = gmsh.model.occ.addSphere(0.0, 0.0, 0.0, float(radius), angle1=0.0)
        gmsh.model.occ.synchronize()
        faces = [t for _, t in gmsh.model.getBoundary([(3, vol)], oriented=False)]
        curved = [t for t in faces if gmsh.model.getType(2, t) != "Plane"]
        gmsh.model.occ.remove([(3, vol)])
        gmsh.model.occ.remove([(2, t) for t in faces if t not in curved], recursive=False)
        gmsh.model.occ.synchronize()
        return _surface_mesh(
            gmsh,
            order,
            curved,
            generator="hemisphere",
            params={"radius": radius, "h": h},
            ref=lambda v: np.zeros(3),
        )


def torus(R: float = 1.0, r: float = 0.4, *, h: float = 0.1, order: int = 1) -> meshio.Mesh:
    """Torus with major radius ``R`` (about the z axis) and minor radius ``r``.

    The surface is ``(sqrt(x^2 + y^2) - R)^2 + z^2 = r^2``.

    Args:
        R: Major radius.
        r: Minor (tube) radius, ``0 < r < R``.
        h: Target element size.
        order: Geometry order (1, 2, 3); high-order nodes lie on the torus.

    Returns:
        Closed, outward oriented surface mesh (Euler characteristic 0).
    """
    _check_h(h)
    _check_order(order)
    if not 0 < r < R:
        raise ValueError("need 0 < r < R")
    with gmsh_model("torus", h) as gmsh:
        vol = gmsh.model.occ.addTorus(0.0, 0.0, 0.0, float(R), float(r))
        gmsh.model.occ.synchronize()
        surfs = [t for _, t in gmsh.model.getBoundary([(3, vol)], oriented=False)]
        # the torus is not star-shaped: measure its signed volume from a point on the axis
        return _surface_mesh(
            gmsh,
            order,
            surfs,
            generator="torus",
            params={"R": R, "r": r, "h": h},
            ref=lambda v: np.zeros(3),
        )


def rectangle(
    a: float = 1.0,
    b: float = 0.6,
    *,
    h: float = 0.1,
    order: int = 1,
    rotation: np.ndarray | None = None,
    translation: Sequence[float] | None = None,
) -> meshio.Mesh:
    """Unstructured triangulation of a flat rectangle embedded in 3D.

    Before the rigid motion the rectangle is ``[-a/2, a/2] x [-b/2, b/2] x {0}`` (centred at
    the origin) with normals ``+z``; then ``x -> rotation @ x + translation``.

    Args:
        a: Side length along x.
        b: Side length along y.
        h: Target element size.
        order: Geometry order (1, 2, 3); high-order nodes are on the straight edges/plane.
        rotation: Optional 3x3 rotation matrix.
        translation: Optional translation vector.

    Returns:
        Open surface mesh (Euler characteristic 1) with one rectangular boundary loop.
    """
    _check_h(h)
    _check_order(order)
    with gmsh_model("rectangle", h) as gmsh:
        s = gmsh.model.occ.addRectangle(-a / 2, -b / 2, 0.0, float(a), float(b))
        gmsh.model.occ.synchronize()
        mesh = _surface_mesh(
            gmsh,
            order,
            [s],
            generator="rectangle",
            params={"a": a, "b": b, "h": h, "rotation": rotation, "translation": translation},
            orient=False,
        )
    pts, cells = mesh.points, mesh.cells[0].data
    tri = pts[cells[:, :3]]
    nz = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])[:, 2]
    flip = nz < 0
    cells[flip] = cells[flip][:, _FLIP[mesh.cells[0].type]]
    pts[:, 2] = 0.0
    if rotation is not None:
        rot = np.asarray(rotation, dtype=float)
        if rot.shape != (3, 3) or not np.allclose(rot.T @ rot, np.eye(3), atol=1e-10):
            raise ValueError("rotation must be an orthogonal 3x3 matrix")
        pts = pts @ rot.T
    if translation is not None:
        pts = pts + np.asarray(translation, dtype=float)
    return make_mesh(
        pts, cells, mesh.cells[0].type, order=order, generator="rectangle", params=mesh.params
    )


def two_spheres(
    distance: float = 3.0, radius: float = 1.0, *, h: float = 0.2, order: int = 1
) -> meshio.Mesh:
    """Two disjoint spheres of equal ``radius`` centred at ``(-distance/2, 0, 0)`` and
    ``(+distance/2, 0, 0)`` in one mesh (Euler characteristic 4).

    Args:
        distance: Centre-to-centre distance, ``> 2 * radius``.
        radius: Sphere radius.
        h: Target element size.
        order: Geometry order (1, 2, 3).

    Returns:
        Closed, outward oriented surface mesh with two connected components.
    """
    _check_h(h)
    _check_order(order)
    if not distance > 2 * radius:
        raise ValueError("spheres must be disjoint: distance > 2 * radius")
    with gmsh_model("two_spheres", h) as gmsh:
        vols = [
            gmsh.model.occ.addSphere(s * distance / 2, 0.0, 0.0, float(radius)) for s in (-1.0, 1.0)
        ]
        gmsh.model.occ.synchronize()
        surfs = [t for _, t in gmsh.model.getBoundary([(3, v) for v in vols], oriented=False)]
        return _surface_mesh(
            gmsh,
            order,
            surfs,
            generator="two_spheres",
            params={"distance": distance, "radius": radius, "h": h},
        )


# --------------------------------------------------------------------------------------------
# numpy meshes
# --------------------------------------------------------------------------------------------
def elevate_order(
    points: np.ndarray,
    tri: np.ndarray,
    order: int,
    project: Callable[[np.ndarray], np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Add high-order nodes (gmsh ordering) to a linear triangle mesh.

    Edge nodes are shared between neighbouring triangles; nodes are first placed on the
    straight triangle and then mapped by ``project`` (e.g. the closest-point map of a
    sphere).

    Args:
        points: Vertex coordinates ``(nv, 3)``.
        tri: Linear triangles ``(nt, 3)``.
        order: Target order 1, 2 or 3.
        project: Optional map ``(n, 3) -> (n, 3)`` applied to the new nodes.

    Returns:
        ``(points, cells)`` with the vertices first (unchanged) and the new nodes after.
    """
    _check_order(order)
    if order == 1:
        return points.copy(), tri.copy()
    nv = len(points)
    a = tri.reshape(-1)
    b = np.roll(tri, -1, axis=1).reshape(-1)
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    edges, inv = np.unique(np.stack([lo, hi], axis=1), axis=0, return_inverse=True)
    inv = inv.reshape(-1, 3)
    ne = len(edges)
    m = order - 1  # nodes per edge
    s = np.arange(1, order) / order
    # node (e, k) at lo + s_k (hi - lo), index nv + e*m + k
    epts = (
        points[edges[:, 0], None, :]
        + s[None, :, None] * (points[edges[:, 1]] - points[edges[:, 0]])[:, None, :]
    )
    new = [epts.reshape(-1, 3)]
    fwd = (a < b).reshape(-1, 3)
    cols = [tri]
    for i in range(3):
        idx = nv + inv[:, i, None] * m + np.arange(m)[None, :]
        idx = np.where(fwd[:, i, None], idx, idx[:, ::-1])
        cols.append(idx)
    if order == 3:
        new.append(points[tri].mean(axis=1))
        cols.append((nv + ne * m + np.arange(len(tri)))[:, None])
    extra = np.concatenate(new)
    if project is not None:
        extra = project(extra)
    return np.concatenate([points, extra]), np.concatenate(cols, axis=1)


def _project_sphere(radius: float, center: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
    def proj(x: np.ndarray) -> np.ndarray:
        d = x - center
        return center + radius * d / np.linalg.norm(d, axis=1, keepdims=True)

    return proj


def icosphere(subdivisions: int = 2, radius: float = 1.0, *, order: int = 1) -> meshio.Mesh:
    """Icosahedron subdivided ``subdivisions`` times (1:4 midpoint split) and projected.

    Pure numpy, exactly symmetric under the icosahedral group (up to rounding): the mesh
    has ``10 * 4**subdivisions + 2`` vertices. Each refinement projects the new edge
    midpoints radially onto the sphere.

    Args:
        subdivisions: Number of 1:4 refinements (>= 0).
        radius: Sphere radius (centre at the origin).
        order: Geometry order (1, 2, 3); high-order nodes are projected radially.

    Returns:
        Closed, outward oriented surface mesh (Euler characteristic 2).
    """
    if subdivisions < 0:
        raise ValueError("subdivisions must be >= 0")
    phi = (1.0 + np.sqrt(5.0)) / 2.0
    verts = np.array(
        [
            [-1, phi, 0],
            [1, phi, 0],
            [-1, -phi, 0],
            [1, -phi, 0],
            [0, -1, phi],
            [0, 1, phi],
            [0, -1, -phi],
            [0, 1, -phi],
            [phi, 0, -1],
            [phi, 0, 1],
            [-phi, 0, -1],
            [-phi, 0, 1],
        ],
        dtype=float,
    )
    faces = np.array(
        [
            [0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11],
            [1, 5, 9], [5, 11, 4], [11, 10, 2], [10, 7, 6], [7, 1, 8],
            [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9],
            [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1],
        ],
        dtype=np.int64,
    )  # fmt: skip
    verts /= np.linalg.norm(verts, axis=1, keepdims=True)
    for _ in range(subdivisions):
        nv = len(verts)
        a = faces.reshape(-1)
        b = np.roll(faces, -1, axis=1).reshape(-1)
        edges, inv = np.unique(
            np.stack([np.minimum(a, b), np.maximum(a, b)], axis=1), axis=0, return_inverse=True
        )
        mid = verts[edges[:, 0]] + verts[edges[:, 1]]
        mid /= np.linalg.norm(mid, axis=1, keepdims=True)
        verts = np.concatenate([verts, mid])
        m = nv + inv.reshape(-1, 3)  # midpoints of edges (v0v1, v1v2, v2v0)
        v0, v1, v2 = faces.T
        faces = np.concatenate(
            [
                np.stack([v0, m[:, 0], m[:, 2]], axis=1),
                np.stack([v1, m[:, 1], m[:, 0]], axis=1),
                np.stack([v2, m[:, 2], m[:, 1]], axis=1),
                m,
            ]
        )
    verts = verts * radius
    pts, cells = elevate_order(verts, faces, order, _project_sphere(radius, np.zeros(3)))
    return make_mesh(
        pts,
        cells,
        CELL_TYPES[order],
        order=order,
        generator="icosphere",
        params={"subdivisions": subdivisions, "radius": radius},
    )
