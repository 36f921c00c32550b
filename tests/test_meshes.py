"""Tests of the shape generators in :mod:`fem_lb.meshes`."""

from __future__ import annotations

import hashlib
from collections.abc import Callable

import gmsh
import meshio
import numpy as np
import pytest
from mpi4py import MPI
from scipy.spatial import cKDTree

from fem_lb import meshes as M

ORDERS = (1, 2, 3)
CELL = {1: "triangle", 2: "triangle6", 3: "triangle10"}


# --------------------------------------------------------------------------------------------
# helpers (independent of the implementation where possible)
# --------------------------------------------------------------------------------------------
def corners(m: meshio.Mesh) -> np.ndarray:
    return m.cells[0].data[:, :3]


def edge_table(tri: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unique undirected edges and their triangle counts."""
    e = np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])
    return np.unique(np.sort(e, axis=1), axis=0, return_counts=True)


def directed_edges(tri: np.ndarray) -> np.ndarray:
    return np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])


def euler(m: meshio.Mesh) -> int:
    tri = corners(m)
    edges, _ = edge_table(tri)
    return len(np.unique(tri)) - len(edges) + len(tri)


def components(tri: np.ndarray) -> int:
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    e = directed_edges(tri)
    n = tri.max() + 1
    g = coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    return connected_components(g, directed=False)[0]


def boundary_loops(tri: np.ndarray) -> list[np.ndarray]:
    """Boundary edges (count 1) chained into loops of vertex indices."""
    edges, count = edge_table(tri)
    bnd = edges[count == 1]
    nxt: dict[int, list[int]] = {}
    for a, b in bnd:
        nxt.setdefault(int(a), []).append(int(b))
        nxt.setdefault(int(b), []).append(int(a))
    assert all(len(v) == 2 for v in nxt.values()), "boundary is not a set of simple loops"
    loops, seen = [], set()
    for start in nxt:
        if start in seen:
            continue
        loop, prev, cur = [start], None, start
        seen.add(start)
        while True:
            nb = [v for v in nxt[cur] if v != prev]
            prev, cur = cur, nb[0]
            if cur == start:
                break
            loop.append(cur)
            seen.add(cur)
        loops.append(np.array(loop))
    return loops


def lagrange(order: int, xi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Values and reference derivatives of the Lagrange basis at ``xi`` (gmsh ordering)."""
    ref = M.reference_nodes(order)
    exps = [(p, q) for p in range(order + 1) for q in range(order + 1 - p)]
    coef = np.linalg.inv(np.array([[x**p * y**q for p, q in exps] for x, y in ref]))
    x, y = xi[:, 0], xi[:, 1]

    def mono(dp: int, dq: int) -> np.ndarray:
        cols = []
        for p, q in exps:
            if p < dp or q < dq:
                cols.append(np.zeros_like(x))
                continue
            c = (p if dp else 1) * (q if dq else 1)
            cols.append(c * x ** (p - dp) * y ** (q - dq))
        return np.stack(cols, axis=1) @ coef

    return mono(0, 0), mono(1, 0), mono(0, 1)


def area_and_volume(m: meshio.Mesh) -> tuple[float, float]:
    """Exact-geometry (isoparametric) area and enclosed signed volume by quadrature."""
    g, w = np.polynomial.legendre.leggauss(8)
    u, wu = (g + 1) / 2, w / 2
    X, Y = np.meshgrid(u, u, indexing="ij")
    xi = np.stack([X.ravel(), (Y * (1 - X)).ravel()], axis=1)
    wq = (np.outer(wu, wu) * (1 - X)).ravel()
    phi, dx, dy = lagrange(m.order, xi)
    x = m.points[m.cells[0].data]
    t1 = np.einsum("sl,eld->esd", dx, x)
    t2 = np.einsum("sl,eld->esd", dy, x)
    n = np.cross(t1, t2)
    pos = np.einsum("sl,eld->esd", phi, x)
    area = float((np.linalg.norm(n, axis=2) * wq).sum())
    vol = float((np.einsum("esd,esd->es", pos, n) * wq).sum() / 3.0)
    return area, vol


def rate(hs: list[float], errs: list[float]) -> float:
    return float(np.polyfit(np.log(hs), np.log(errs), 1)[0])


def digest(m: meshio.Mesh) -> str:
    h = hashlib.sha256(m.points.tobytes())
    h.update(m.cells[0].data.astype(np.int64).tobytes())
    return h.hexdigest()


# --------------------------------------------------------------------------------------------
# Interface
# --------------------------------------------------------------------------------------------
SURFACES: dict[str, Callable[..., meshio.Mesh]] = {
    "sphere": lambda order: M.sphere(h=0.3, order=order),
    "hemisphere": lambda order: M.hemisphere(h=0.3, order=order),
    "torus": lambda order: M.torus(h=0.2, order=order),
    "rectangle": lambda order: M.rectangle(h=0.2, order=order),
    "two_spheres": lambda order: M.two_spheres(h=0.4, order=order),
    "icosphere": lambda order: M.icosphere(2, order=order),
    "cuboid_bar": lambda order: M.cuboid_bar(h=0.4, order=order),
    "cylinder_bar": lambda order: M.cylinder_bar(h=0.3, order=order),
    "sliver_rectangle": lambda order: M.sliver_rectangle(h=0.1, order=order),
    "needle_sphere": lambda order: M.needle_sphere(h=0.3, order=order),
    "non_delaunay_rectangle": lambda order: M.non_delaunay_rectangle(h=0.1, order=order),
}
CHI = {
    "sphere": 2,
    "hemisphere": 1,
    "torus": 0,
    "rectangle": 1,
    "two_spheres": 4,
    "icosphere": 2,
    "cuboid_bar": 2,
    "cylinder_bar": 2,
    "sliver_rectangle": 1,
    "needle_sphere": 2,
    "non_delaunay_rectangle": 1,
}
OPEN = {"hemisphere", "rectangle", "sliver_rectangle", "non_delaunay_rectangle"}


@pytest.fixture(scope="module")
def surfaces() -> dict[tuple[str, int], meshio.Mesh]:
    return {(name, k): gen(k) for name, gen in SURFACES.items() for k in ORDERS}


def test_reference_nodes_match_gmsh():
    own = not gmsh.isInitialized()
    if own:
        gmsh.initialize(readConfigFiles=False, interruptible=False)
    try:
        for k in ORDERS:
            etype = gmsh.model.mesh.getElementType("Triangle", k)
            local = gmsh.model.mesh.getElementProperties(etype)[4].reshape(-1, 2)
            np.testing.assert_allclose(M.reference_nodes(k), local, atol=1e-15)
    finally:
        if own:
            gmsh.finalize()


@pytest.mark.parametrize("order", ORDERS)
@pytest.mark.parametrize("name", list(SURFACES))
def test_interface(surfaces, name, order):
    m = surfaces[name, order]
    assert m.points.dtype == np.float64 and m.points.ndim == 2 and m.points.shape[1] == 3
    assert len(m.cells) == 1 and m.cells[0].type == CELL[order]
    assert m.order == order and isinstance(m.generator, str) and isinstance(m.params, dict)
    cells = m.cells[0].data
    nv = M.num_vertices(m)
    # vertices first, contiguous, every point referenced
    np.testing.assert_array_equal(np.unique(cells[:, :3]), np.arange(nv))
    if order > 1:
        np.testing.assert_array_equal(np.unique(cells[:, 3:]), np.arange(nv, len(m.points)))
    else:
        assert nv == len(m.points)
    M.check_elements(m)
    assert (M.element_jacobian_ratio(m.points, cells, order) > 0.2).all()


@pytest.mark.parametrize("order", ORDERS)
@pytest.mark.parametrize("name", list(SURFACES))
def test_topology_and_orientation(surfaces, name, order):
    m = surfaces[name, order]
    tri = corners(m)
    _, count = edge_table(tri)
    assert euler(m) == CHI[name]
    if name in OPEN:
        assert set(np.unique(count)) == {1, 2}
        assert len(boundary_loops(tri)) == 1
    else:
        assert (count == 2).all(), "not watertight"
    # consistent orientation: no directed edge twice
    d = directed_edges(tri)
    assert len(np.unique(d, axis=0)) == len(d)
    assert components(tri) == (2 if name == "two_spheres" else 1)
    if order > 1:  # high-order edge nodes are shared by both triangles of an edge
        cells = m.cells[0].data
        k = order - 1
        seen: dict[tuple[int, int], tuple[int, ...]] = {}
        for i, (a, b) in enumerate([(0, 1), (1, 2), (2, 0)]):
            nodes = cells[:, 3 + i * k : 3 + (i + 1) * k]
            for va, vb, nd in zip(cells[:, a], cells[:, b], nodes, strict=True):
                key, val = (min(va, vb), max(va, vb)), tuple(nd if va < vb else nd[::-1])
                assert seen.setdefault(key, val) == val


GMSH_CURVED = {
    "sphere": (lambda h, k: M.sphere(2.0, (1.0, -1.0, 0.5), h=2 * h, order=k), 2),
    "hemisphere": (lambda h, k: M.hemisphere(h=h, order=k), 1),
    "torus": (lambda h, k: M.torus(2.0, 0.5, h=h, order=k), 0),
    "two_spheres": (lambda h, k: M.two_spheres(h=h, order=k), 4),
    "cylinder_bar": (lambda h, k: M.cylinder_bar(h=h, order=k), 2),
}


@pytest.mark.parametrize("order", ORDERS)
@pytest.mark.parametrize("h", [0.5, 0.15])
@pytest.mark.parametrize("name", list(GMSH_CURVED))
def test_gmsh_surfaces_over_h(name, h, order):
    gen, chi = GMSH_CURVED[name]
    m = gen(h, order)
    tri = corners(m)
    _, count = edge_table(tri)
    assert euler(m) == chi
    assert (count == 2).all() if name != "hemisphere" else len(boundary_loops(tri)) == 1
    d = directed_edges(tri)
    assert len(np.unique(d, axis=0)) == len(d)
    M.check_elements(m)
    p = m.points
    if name == "sphere":
        res = np.linalg.norm(p - [1.0, -1.0, 0.5], axis=1) - 2.0
    elif name == "torus":
        res = (np.hypot(p[:, 0], p[:, 1]) - 2.0) ** 2 + p[:, 2] ** 2 - 0.25
    elif name == "hemisphere":
        res = np.linalg.norm(p, axis=1) - 1.0
    else:
        res = np.zeros(1)
    assert np.abs(res).max() < 1e-12
    assert area_and_volume(m)[1] > 0


# --------------------------------------------------------------------------------------------
# Geometry
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("order", ORDERS)
def test_nodes_on_exact_surfaces(surfaces, order):
    for name in ("sphere", "hemisphere", "icosphere", "needle_sphere"):
        r = np.linalg.norm(surfaces[name, order].points, axis=1)
        assert np.abs(r - 1.0).max() < 1e-12, name
    hemi = surfaces["hemisphere", order]
    assert hemi.points[:, 2].min() > -1e-12
    p = surfaces["two_spheres", order].points
    c = np.where(p[:, :1] < 0, -1.5, 1.5) * np.array([1.0, 0.0, 0.0])
    assert np.abs(np.linalg.norm(p - c, axis=1) - 1.0).max() < 1e-12
    p = surfaces["torus", order].points
    res = (np.hypot(p[:, 0], p[:, 1]) - 1.0) ** 2 + p[:, 2] ** 2 - 0.4**2
    assert np.abs(res).max() < 1e-12
    m = surfaces["cylinder_bar", order]
    p = m.points
    rho = np.hypot(p[:, 1], p[:, 2])
    on_cap = (np.minimum(np.abs(p[:, 0]), np.abs(p[:, 0] - 4.0)) < 1e-12) & (rho < 0.5 + 1e-12)
    on_side = (np.abs(rho - 0.5) < 1e-12) & (p[:, 0] > -1e-12) & (p[:, 0] < 4.0 + 1e-12)
    assert (on_cap | on_side).all()
    side_tri = (p[corners(m), 0].min(axis=1) > 1e-9) & (p[corners(m), 0].max(axis=1) < 4 - 1e-9)
    assert side_tri.any()
    assert on_side[m.cells[0].data[side_tri]].all()
    p = surfaces["cuboid_bar", order].points
    dist = np.min(np.abs([p[:, 0], p[:, 0] - 4.0, p[:, 1] - 0.5, p[:, 1] + 0.5,
                          p[:, 2] - 0.5, p[:, 2] + 0.5]), axis=0)  # fmt: skip
    assert dist.max() < 1e-12


@pytest.mark.parametrize("order", ORDERS)
def test_flat_meshes(surfaces, order):
    for name in ("rectangle", "sliver_rectangle", "non_delaunay_rectangle"):
        m = surfaces[name, order]
        assert np.abs(m.points[:, 2]).max() == 0.0
        x = m.points[corners(m)]
        nz = np.cross(x[:, 1] - x[:, 0], x[:, 2] - x[:, 0])[:, 2]
        assert (nz > 0).all(), name
        a, b = (1.0, 0.6) if name == "rectangle" else (1.0, 1.0)
        area, _ = area_and_volume(m)
        assert abs(area - a * b) < 1e-12
        loop = boundary_loops(corners(m))[0]
        q = m.points[loop]
        lo = np.array([-a / 2, -b / 2]) if name == "rectangle" else np.zeros(2)
        d = np.min(np.abs([q[:, 0] - lo[0], q[:, 0] - lo[0] - a,
                           q[:, 1] - lo[1], q[:, 1] - lo[1] - b]), axis=0)  # fmt: skip
        assert d.max() < 1e-12
        for cx in (lo[0], lo[0] + a):  # all four corners are boundary vertices
            for cy in (lo[1], lo[1] + b):
                assert np.min(np.linalg.norm(q[:, :2] - [cx, cy], axis=1)) < 1e-14


@pytest.mark.parametrize("order", ORDERS)
def test_hemisphere_boundary(surfaces, order):
    m = surfaces["hemisphere", order]
    loop = boundary_loops(corners(m))[0]
    q = m.points[loop]
    assert np.abs(q[:, 2]).max() < 1e-12
    assert np.abs(np.hypot(q[:, 0], q[:, 1]) - 1.0).max() < 1e-12
    area, vol = area_and_volume(m)  # cone volume from the centre: 2 pi / 3
    h = 0.3
    assert abs(area - 2 * np.pi) < h**2 * 2 * np.pi and vol > 0
    assert abs(vol - 2 * np.pi / 3) < h**2 * 2 * np.pi / 3


def test_rectangle_rigid_motion():
    c, s = np.cos(0.7), np.sin(0.7)
    rot = np.array([[1, 0, 0], [0, c, -s], [0, s, c]]) @ np.array(
        [[c, 0, s], [0, 1, 0], [-s, 0, c]]
    )
    t = np.array([0.3, -2.0, 5.0])
    ref = M.rectangle(h=0.25, order=2)
    m = M.rectangle(h=0.25, order=2, rotation=rot, translation=t)
    np.testing.assert_allclose(m.points, ref.points @ rot.T + t, atol=1e-14)
    x = m.points[corners(m)]
    n = np.cross(x[:, 1] - x[:, 0], x[:, 2] - x[:, 0])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    np.testing.assert_allclose(n, np.tile(rot[:, 2], (len(n), 1)), atol=1e-12)
    assert abs(area_and_volume(m)[0] - 0.6) < 1e-12
    with pytest.raises(ValueError):
        M.rectangle(rotation=2 * np.eye(3))


@pytest.mark.parametrize("order", ORDERS)
def test_sphere_area_convergence(order):
    hs = [0.4, 0.2, 0.1]
    area_err, vol_err = [], []
    for h in hs:
        area, vol = area_and_volume(M.sphere(h=h, order=order))
        area_err.append(abs(area - 4 * np.pi))
        vol_err.append(vol - 4 * np.pi / 3)
    assert all(v != 0 for v in vol_err)
    min_rate = {1: 1.8, 2: 3.5, 3: 3.5}[order]
    assert rate(hs, area_err) >= min_rate
    assert rate(hs, np.abs(vol_err)) >= min_rate
    bound = {1: 3.0, 2: 0.3, 3: 0.2}[order]  # |error| <= bound * h^(2 or 4)
    p = 2 if order == 1 else 4
    assert all(e <= bound * h**p for e, h in zip(area_err, hs, strict=True))
    if order == 3:  # order 3 is more accurate than order 2 at the same h
        a2, _ = area_and_volume(M.sphere(h=0.1, order=2))
        assert area_err[-1] < abs(a2 - 4 * np.pi)


def test_torus_area_convergence():
    hs = [0.2, 0.1, 0.05]
    errs = [abs(area_and_volume(M.torus(h=h))[0] - 4 * np.pi**2 * 0.4) for h in hs]
    assert rate(hs, errs) >= 1.8
    errs2 = [abs(area_and_volume(M.torus(h=h, order=2))[0] - 4 * np.pi**2 * 0.4) for h in hs[:2]]
    assert errs2[1] < errs[1] / 50


@pytest.mark.parametrize("order", ORDERS)
def test_signed_volumes(surfaces, order):
    expected = {
        "sphere": (4 * np.pi / 3, 0.3),
        "icosphere": (4 * np.pi / 3, 0.3),
        "needle_sphere": (4 * np.pi / 3, 0.3),
        "torus": (2 * np.pi**2 * 0.4**2, 0.2),
        "two_spheres": (8 * np.pi / 3, 0.4),
        "cuboid_bar": (4.0, 0.0),
        "cylinder_bar": (np.pi * 0.25 * 4.0, 0.3),
    }
    for name, (v_exact, h) in expected.items():
        area, vol = area_and_volume(surfaces[name, order])
        assert vol > 0, name
        assert abs(vol - v_exact) <= 2.0 * h**2 * v_exact + 1e-12, name


def test_two_spheres_components_outward():
    m = M.two_spheres(distance=2.5, h=0.3)
    tri = corners(m)
    for sgn in (-1, 1):
        sel = np.sign(m.points[tri[:, 0], 0]) == sgn
        x = m.points[tri[sel]] - [sgn * 1.25, 0, 0]
        vol = np.einsum("ij,ij->i", np.cross(x[:, 0], x[:, 1]), x[:, 2]).sum() / 6
        assert abs(vol - 4 * np.pi / 3) < 0.2
    with pytest.raises(ValueError):
        M.two_spheres(distance=1.5)


# --------------------------------------------------------------------------------------------
# Volume meshes
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("gen", "v_exact", "tol"),
    [
        (lambda **kw: M.cuboid_bar(4.0, 1.0, 0.8, **kw), 4.0 * 1.0 * 0.8, 0.0),
        # inscribed polygon: relative volume error ~ (h / r)^2 / 6
        (lambda **kw: M.cylinder_bar(4.0, 0.5, **kw), np.pi * 0.25 * 4.0, 0.2 / 0.5**2),
    ],
    ids=["cuboid", "cylinder"],
)
@pytest.mark.parametrize("h", [0.4, 0.25])
def test_volume_meshes(gen, v_exact, tol, h):
    tet = gen(h=h, volume=True)
    surf = gen(h=h)
    assert len(tet.cells) == 1 and tet.cells[0].type == "tetra" and tet.order == 1
    x = tet.points[tet.cells[0].data]
    e = x[:, 1:] - x[:, :1]
    vols = np.einsum("ij,ij->i", np.cross(e[:, 0], e[:, 1]), e[:, 2]) / 6
    assert (vols > 0).all()
    assert abs(vols.sum() - v_exact) <= (tol * h**2 + 1e-12) * v_exact
    assert len(np.unique(tet.cells[0].data)) == len(tet.points)
    # boundary of the tets == surface mesh (same points, same oriented triangles)
    faces = M.boundary_faces(tet.cells[0].data)
    ns = len(surf.points)
    np.testing.assert_array_equal(np.unique(faces), np.arange(ns))
    np.testing.assert_array_equal(tet.points[:ns], surf.points)

    def canon(t: np.ndarray) -> set[tuple[int, ...]]:
        t = np.array([np.roll(r, -int(np.argmin(r))) for r in t])
        return set(map(tuple, t.tolist()))

    assert canon(faces) == canon(surf.cells[0].data)
    bsurf, vmap = M.boundary_surface(tet)
    np.testing.assert_array_equal(vmap, np.arange(ns))
    assert euler(bsurf) == 2
    with pytest.raises(ValueError):
        gen(h=h, volume=True, order=2)


# --------------------------------------------------------------------------------------------
# Icosphere, hard meshes
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("sub", [0, 1, 3])
def test_icosphere_symmetry(sub):
    m = M.icosphere(sub, radius=2.0)
    p = m.points
    assert len(p) == 10 * 4**sub + 2 and len(corners(m)) == 20 * 4**sub
    assert np.abs(np.linalg.norm(p, axis=1) - 2.0).max() < 1e-14
    tree = cKDTree(p)
    for q in (-p, p[:, [1, 2, 0]], p * [-1, 1, 1], p * [1, -1, 1]):
        assert tree.query(q)[0].max() < 1e-12
    _, vol = area_and_volume(m)
    assert vol > 0


@pytest.mark.parametrize("order", ORDERS)
def test_hard_meshes(order):
    m = M.sliver_rectangle(order=order)
    ar = M.aspect_ratios(m)
    assert abs(ar.max() - 1e3) < 1e-6  # documented: max AR 1000.0
    assert (ar > 999).sum() == 760 and len(ar) == 1560 and M.num_vertices(m) == 840
    m = M.sliver_rectangle(aspect=1e4, h=0.2, order=order)
    assert abs(M.aspect_ratios(m).max() - 1e4) < 1e-4

    m = M.needle_sphere(order=order)
    ar = M.aspect_ratios(m)
    assert 1e3 <= ar.max() <= 1.01e3  # documented: max AR 1001
    needles = ar > 700
    assert needles.sum() == 952 and ar[needles].min() > 780 and ar[~needles].max() < 1.3
    assert M.num_vertices(m) == 1118 and euler(m) == 2

    m = M.non_delaunay_rectangle(order=order)
    ar = M.aspect_ratios(m)
    assert 7.9 < ar.max() < 8.1  # documented: max AR 8.0
    _, sums = M.delaunay_angle_sums(m)
    bad = sums > np.pi + 1e-6
    assert bad.sum() == 100 and len(sums) == 275
    assert abs(np.degrees(sums.max()) - 306.87) < 0.05
    assert M.num_vertices(m) == 126


def test_quality_checks_detect_bad_elements():
    m = M.sphere(h=0.5, order=2)
    cells = m.cells[0].data.copy()
    pts = m.points.copy()
    # drag one edge node far across its element: inverted curved triangle
    e = 0
    mid = pts[cells[e, :3]].mean(axis=0)
    pts[cells[e, 3]] = pts[cells[e, 3]] + 3.0 * (mid - pts[cells[e, 3]])
    with pytest.raises(RuntimeError):
        M.check_elements(meshio.Mesh(pts, [("triangle6", cells)]))
    pts = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0]], dtype=float)
    with pytest.raises(RuntimeError):
        M.check_elements(meshio.Mesh(pts, [("triangle", np.array([[0, 1, 2]]))]))
    pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=float)
    with pytest.raises(RuntimeError):
        M.check_elements(meshio.Mesh(pts, [("tetra", np.array([[0, 2, 1, 3]]))]))


def test_elevate_order_matches_gmsh_convention():
    """elevate_order's triangle10 layout agrees with the reference nodes."""
    pts = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]])
    tri = np.array([[0, 1, 2], [1, 3, 2]])
    for k in (2, 3):
        p, c = M.elevate_order(pts, tri, k)
        ref = M.reference_nodes(k)
        x0 = p[c[0]]  # first triangle is the reference triangle itself
        np.testing.assert_allclose(x0[:, :2], ref, atol=1e-15)


# --------------------------------------------------------------------------------------------
# Sizes, determinism, gmsh hygiene
# --------------------------------------------------------------------------------------------
def test_bench_sphere_sizes():
    assert list(M.BENCH_SPHERE_SIZES) == sorted(M.BENCH_SPHERE_SIZES)
    for n in (700, 2700):
        m = M.sphere(h=M.BENCH_SPHERE_SIZES[n])
        assert abs(len(m.points) - n) < 0.05 * n


def test_deterministic_across_calls_and_ranks():
    d = [digest(M.sphere(h=0.25, order=2)), digest(M.cylinder_bar(h=0.3, volume=True))]
    assert d == [digest(M.sphere(h=0.25, order=2)), digest(M.cylinder_bar(h=0.3, volume=True))]
    everyone = MPI.COMM_WORLD.allgather(d)
    assert all(x == d for x in everyone)


def test_gmsh_session_hygiene():
    was = gmsh.isInitialized()
    M.sphere(h=0.5)
    assert gmsh.isInitialized() == was
    own = not was
    if own:
        gmsh.initialize(readConfigFiles=False, interruptible=False)
    try:
        gmsh.model.add("user_model")
        gmsh.model.occ.addBox(0, 0, 0, 1, 1, 1)
        gmsh.model.occ.synchronize()
        gmsh.option.setNumber("Mesh.MeshSizeMax", 7.0)
        gmsh.option.setNumber("General.Terminal", 0)
        m = M.torus(h=0.3)
        assert gmsh.isInitialized()
        assert gmsh.model.getCurrent() == "user_model"
        assert gmsh.option.getNumber("Mesh.MeshSizeMax") == 7.0
        assert len(gmsh.model.getEntities(3)) == 1
        assert euler(m) == 0
    finally:
        gmsh.model.remove()
        if own:
            gmsh.finalize()


def test_invalid_arguments():
    with pytest.raises(ValueError):
        M.sphere(order=4)
    with pytest.raises(ValueError):
        M.sphere(h=0.0)
    with pytest.raises(ValueError):
        M.torus(R=1.0, r=1.5)
    with pytest.raises(ValueError):
        M.icosphere(-1)
