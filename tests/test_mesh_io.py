"""Reading surfaces from files: every meshio format, vertex order, tet boundaries, bad input.

Every test runs serially and under ``mpiexec -n 2``. Files are written to a per-rank
directory (pytest's ``tmp_path`` may coincide between two processes); each rank reads its
own copy, and the spectra are collective.
"""

import meshio
import numpy as np
import pytest
from mpi4py import MPI

from fem_lb.geometry import (
    MeshError,
    SurfaceMesh,
    from_arrays,
    from_meshio,
    read_mesh,
    read_surface,
    tet_volumes,
    unique_edges,
)
from fem_lb.meshes import bars, primitives
from fem_lb.spectra import clusters_of, eigenpairs

from _mpi_helpers import assert_same_eigenspaces, rank_dir

COMM = MPI.COMM_WORLD
K = 8  # l = 1 (3) and l = 2 (5) on the sphere: both groups complete
EIG_RTOL = 1e-10


def max_rel(a, b):
    return float(np.max(np.abs(a - b) / np.abs(b)))


@pytest.fixture(scope="module")
def sphere_mesh():
    return primitives.sphere(h=0.3)


@pytest.fixture(scope="module")
def sphere_ref(sphere_mesh):
    surface = from_meshio(sphere_mesh, name="sphere h=0.3")
    spec = eigenpairs(surface, K)
    # the l = 1 and l = 2 multiplets (split by the mesh) are the two gap groups
    assert [len(g) for g in clusters_of(spec.eigenvalues, 0.05)] == [3, 5]
    return surface, spec


# --- format round trips ---------------------------------------------------------------

FORMATS = [
    ("obj", "obj", {}),
    ("off", "off", {}),
    ("ply", "ply", {"binary": True}),
    ("ply", "ply", {"binary": False}),
    ("vtk", "vtk", {"binary": True}),
    ("vtk", "vtk", {"binary": False}),
    ("vtu", "vtu", {}),
    ("msh", "gmsh22", {"binary": False}),
    ("msh", "gmsh22", {"binary": True}),
    ("msh", "gmsh", {"binary": False}),  # MSH 4.1
    ("msh", "gmsh", {"binary": True}),
]


def _fmt_id(f):
    ext, fmt, kw = f
    return f"{fmt}-{'bin' if kw.get('binary') else 'ascii'}" if kw else fmt


@pytest.mark.parametrize(("ext", "fmt", "kwargs"), FORMATS, ids=[_fmt_id(f) for f in FORMATS])
def test_round_trip_keeps_vertex_order(tmp_path, sphere_mesh, sphere_ref, ext, fmt, kwargs):
    """Written by meshio, read by read_surface: same vertices in the same order, same
    eigenvalues (1e-10) and the same eigenfunctions at the same vertex indices."""
    surface, ref = sphere_ref
    path = rank_dir(tmp_path) / f"sphere_{_fmt_id((ext, fmt, kwargs))}.{ext}"
    meshio.write(path, sphere_mesh, file_format=fmt, **kwargs)
    read = read_surface(path)
    assert read.name == str(path)
    assert read.order == 1
    assert read.n_vertices == surface.n_vertices
    np.testing.assert_array_equal(read.input_index, np.arange(surface.n_vertices))
    np.testing.assert_array_equal(read.vertices, surface.vertices)
    np.testing.assert_array_equal(read.triangles, surface.triangles)
    spec = eigenpairs(read, K)
    assert max_rel(spec.eigenvalues, ref.eigenvalues) < EIG_RTOL
    assert_same_eigenspaces(spec.eigenvectors, ref.eigenvectors, ref.eigenvalues)


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")  # meshio's STL sniffing
@pytest.mark.parametrize("binary", [False, True], ids=["ascii", "binary"])
def test_stl_round_trip(tmp_path, sphere_mesh, sphere_ref, binary):
    """STL repeats every vertex per triangle: merged back to the same vertex count and the
    same spectrum. (Binary STL stores float32, so the reference is the float32-rounded mesh;
    ASCII STL stores full precision.)"""
    surface, ref = sphere_ref
    path = rank_dir(tmp_path) / f"sphere_{'bin' if binary else 'ascii'}.stl"
    meshio.write(path, sphere_mesh, file_format="stl", binary=binary)
    read = read_surface(path)
    assert read.n_vertices == surface.n_vertices
    assert read.triangles.shape == surface.triangles.shape
    if binary:
        rounded = from_arrays(surface.points.astype(np.float32), surface.triangles)
        ref = eigenpairs(rounded, K)
        surface = rounded
    spec = eigenpairs(read, K)
    assert max_rel(spec.eigenvalues, ref.eigenvalues) < EIG_RTOL
    # the file's vertex order is not the input's: match vertices by coordinates and check
    # that the eigenfunctions are the same functions
    lookup = {tuple(p): i for i, p in enumerate(surface.vertices)}
    where = np.array([lookup[tuple(p)] for p in read.vertices])
    np.testing.assert_array_equal(np.sort(where), np.arange(surface.n_vertices))
    assert_same_eigenspaces(spec.eigenvectors, ref.eigenvectors[where], ref.eigenvalues)


def test_triangle_soup_is_merged(sphere_ref):
    """The library's own merge: every triangle with its own three points (as STL stores them)
    gives the original vertices, in first-occurrence order, and the same spectrum."""
    surface, ref = sphere_ref
    tri = surface.triangles
    soup = from_arrays(surface.points[tri].reshape(-1, 3), np.arange(tri.size).reshape(-1, 3))
    assert soup.n_vertices == surface.n_vertices
    _, first = np.unique(tri.ravel(), return_index=True)
    order = tri.ravel()[np.sort(first)]  # original vertex ids by first occurrence
    np.testing.assert_array_equal(soup.vertices, surface.vertices[order])
    spec = eigenpairs(soup, K)
    assert max_rel(spec.eigenvalues, ref.eigenvalues) < EIG_RTOL
    assert_same_eigenspaces(spec.eigenvectors, ref.eigenvectors[order], ref.eigenvalues)


# --- input order ------------------------------------------------------------------------


def test_permuted_vertices_follow_input_order(sphere_ref):
    """Eigenfunctions come back at the input's vertices in input order: permuting the
    vertices permutes the values (φ_perm[perm[i]] = φ[i])."""
    surface, ref = sphere_ref
    n = surface.n_vertices
    perm = np.random.default_rng(7).permutation(n)  # old vertex i -> new index perm[i]
    points = np.empty_like(surface.points)
    points[perm] = surface.points
    moved = from_arrays(points, perm[surface.triangles], name="permuted sphere")
    np.testing.assert_array_equal(moved.input_index, np.arange(n))
    np.testing.assert_array_equal(moved.vertices[perm], surface.vertices)
    spec = eigenpairs(moved, K)
    assert max_rel(spec.eigenvalues, ref.eigenvalues) < EIG_RTOL
    assert_same_eigenspaces(spec.eigenvectors[perm], ref.eigenvectors, ref.eigenvalues)


def test_unreferenced_vertex_is_dropped(tmp_path, sphere_ref):
    """An unused point in the middle of the list is dropped; the others keep their order."""
    surface, ref = sphere_ref
    n = surface.n_vertices
    j = n // 2
    points = np.insert(surface.points, j, [5.0, 5.0, 5.0], axis=0)
    tri = surface.triangles + (surface.triangles >= j)
    expected = np.concatenate([np.arange(j), np.arange(j + 1, n + 1)])
    arrays = from_arrays(points, tri)
    path = rank_dir(tmp_path) / "unreferenced.obj"
    meshio.write(path, meshio.Mesh(points, [("triangle", tri)]))
    for s in (arrays, read_surface(path)):
        assert s.n_vertices == n
        np.testing.assert_array_equal(s.input_index, expected)
        np.testing.assert_array_equal(s.vertices, surface.vertices)
        np.testing.assert_array_equal(s.triangles, surface.triangles)
    spec = eigenpairs(arrays, K)
    assert max_rel(spec.eigenvalues, ref.eigenvalues) < EIG_RTOL
    assert_same_eigenspaces(spec.eigenvectors, ref.eigenvectors, ref.eigenvalues)


# --- boundary of a tetrahedral mesh -------------------------------------------------------

BAR_H = 0.5


@pytest.fixture(scope="module")
def bar():
    tets = bars.cuboid_bar(h=BAR_H, volume=True)
    surf = from_meshio(bars.cuboid_bar(h=BAR_H, volume=False), name="bar surface")
    return tets, surf, eigenpairs(surf, K)


def _check_boundary(surface: SurfaceMesh, tets: meshio.Mesh, ref_surface, ref_spec):
    assert surface.order == 1
    vv = surface.volume_vertices
    assert vv is not None and vv.shape == (surface.n_vertices,)
    assert np.unique(vv).size == vv.size
    np.testing.assert_array_equal(tets.points[vv], surface.vertices)
    # closed: every edge is shared by exactly two boundary triangles
    _, counts = unique_edges(surface.corner_triangles)
    assert np.all(counts == 2)
    assert surface.n_vertices == ref_surface.n_vertices
    assert surface.n_vertices < tets.points.shape[0]  # interior vertices are not surface
    spec = eigenpairs(surface, K)
    assert max_rel(spec.eigenvalues, ref_spec.eigenvalues) < EIG_RTOL


def test_tet_boundary_from_meshio(bar):
    tets, ref_surface, ref_spec = bar
    surface = from_meshio(tets, name="bar tets")
    _check_boundary(surface, tets, ref_surface, ref_spec)
    # the flat triangulation is the surface mesh's (same vertices, same triangles)
    key = np.sort(surface.volume_vertices[surface.corner_triangles], axis=1)
    ref_key = np.sort(ref_surface.input_index[ref_surface.corner_triangles], axis=1)
    np.testing.assert_array_equal(np.unique(key, axis=0), np.unique(ref_key, axis=0))


@pytest.mark.parametrize(("ext", "fmt"), [("vtu", "vtu"), ("msh", "gmsh22"), ("msh", "gmsh")])
def test_tet_boundary_from_file(tmp_path, bar, ext, fmt):
    tets, ref_surface, ref_spec = bar
    path = rank_dir(tmp_path) / f"bar_{fmt}.{ext}"
    meshio.write(path, tets, file_format=fmt)
    surface = read_surface(path)
    _check_boundary(surface, tets, ref_surface, ref_spec)


# --- curved meshes ------------------------------------------------------------------------


@pytest.mark.parametrize("order", [2, 3])
def test_curved_msh_keeps_order(tmp_path, order):
    mesh = primitives.sphere(h=0.6, order=order)
    surface = from_meshio(mesh)
    assert surface.order == order
    ref = eigenpairs(surface, K, degree=order)
    for fmt in ("gmsh22", "gmsh"):
        path = rank_dir(tmp_path) / f"sphere_p{order}_{fmt}.msh"
        meshio.write(path, mesh, file_format=fmt)
        read = read_surface(path)
        assert read.order == order
        assert read.triangles.shape[1] == {2: 6, 3: 10}[order]
        np.testing.assert_array_equal(read.points, surface.points)
        np.testing.assert_array_equal(read.triangles, surface.triangles)
        spec = eigenpairs(read, K, degree=order)
        assert spec.geometry_order == order
        assert max_rel(spec.eigenvalues, ref.eigenvalues) < EIG_RTOL


# --- bad input ------------------------------------------------------------------------------

TET_POINTS = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
TET_FACES = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])


def _with(points, row, value):
    p = np.array(points, dtype=float)
    p[row, 1] = value
    return p


# (file name, points, cells, words the message must contain)
BAD_MESHES = [
    ("nan.obj", _with(TET_POINTS, 2, np.nan), [("triangle", TET_FACES)], ["non-finite", "nan"]),
    ("nan.vtu", _with(TET_POINTS, 2, np.nan), [("triangle", TET_FACES)], ["non-finite", "nan"]),
    ("inf.off", _with(TET_POINTS, 1, np.inf), [("triangle", TET_FACES)], ["non-finite", "inf"]),
    (
        "collinear.obj",
        np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0]]),
        [("triangle", np.array([[0, 1, 3], [0, 2, 1]]))],
        ["zero area", "triangle 1"],
    ),
    (
        "repeated_vertex.ply",
        TET_POINTS,
        [("triangle", np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 2]]))],
        ["zero area", "triangle 3"],
    ),
    (
        "nonmanifold.vtk",
        np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1]]),
        [("triangle", np.array([[0, 1, 2], [0, 1, 3], [0, 1, 4]]))],
        ["non-manifold edge", "3 triangles"],
    ),
    (
        "quads.vtu",
        np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0, 0], [2, 1, 0]]),
        [("quad", np.array([[0, 1, 2, 3], [1, 4, 5, 2]]))],
        ["unsupported cell type", "quad"],
    ),
    (
        "hexahedron.msh",
        np.array([[x, y, z] for z in (0.0, 1) for y in (0.0, 1) for x in (0.0, 1)]),
        [("hexahedron", np.array([[0, 1, 3, 2, 4, 5, 7, 6]]))],
        ["unsupported cell type", "hexahedron"],
    ),
    ("no_cells.off", TET_POINTS, [], ["empty mesh"]),
    ("no_points.off", np.zeros((0, 3)), [], ["empty mesh"]),
]


@pytest.mark.parametrize(
    ("fname", "points", "cells", "words"), BAD_MESHES, ids=[b[0] for b in BAD_MESHES]
)
def test_bad_mesh_file(tmp_path, fname, points, cells, words):
    path = rank_dir(tmp_path) / fname
    fmt = "gmsh22" if fname.endswith(".msh") else None
    meshio.write(path, meshio.Mesh(points, cells), file_format=fmt)
    with pytest.raises(MeshError) as err:
        read_surface(path)
    assert isinstance(err.value, ValueError)
    msg = str(err.value)
    assert str(path) in msg
    for word in words:
        assert word in msg, msg


def test_empty_file_is_empty_mesh(tmp_path):
    path = rank_dir(tmp_path) / "zero_bytes.obj"
    path.write_bytes(b"")
    with pytest.raises(MeshError, match="empty mesh") as err:
        read_surface(path)
    assert str(path) in str(err.value)


def test_missing_file(tmp_path):
    path = rank_dir(tmp_path) / "missing.obj"
    with pytest.raises(MeshError, match="no such file") as err:
        read_surface(path)
    assert str(path) in str(err.value)


CORRUPT = {
    # meshio's VTU reader raises ReadError and meshio then calls sys.exit(1)
    "corrupt.vtu": b"<?xml version='1.0'?>\n<VTKFile type='Unstru\x00\xff garbage",
    "truncated.msh": b"$MeshFormat\n2.2 0 8\n$EndMeshFormat\n$Nodes\n10\n1 0 0\n",
    "truncated.off": b"OFF\n4 4 0\n0 0 0\n1 0\n",
    "not_off.off": b"this is not a mesh\n",
    "unknown.xyz": b"1 2 3\n",
}


@pytest.mark.parametrize("fname", list(CORRUPT))
def test_unreadable_file(tmp_path, capsys, fname):
    """One MeshError naming the file; nothing printed, no SystemExit from meshio."""
    path = rank_dir(tmp_path) / fname
    path.write_bytes(CORRUPT[fname])
    with pytest.raises(MeshError, match="cannot read mesh") as err:
        read_surface(path)
    assert str(path) in str(err.value)
    assert "\n" not in str(err.value)
    out, errs = capsys.readouterr()
    assert out == "" and errs == ""


def test_k_not_below_dofs(tmp_path):
    """4 vertices at degree 1 have 4 DOFs: k = 4 (or 3, plus the zero mode) is refused."""
    path = rank_dir(tmp_path) / "tetrahedron.obj"
    meshio.write(path, meshio.Mesh(TET_POINTS, [("triangle", TET_FACES)]))
    surface = read_surface(path)
    assert surface.n_vertices == 4
    for k in (4, 3):
        with pytest.raises(MeshError, match="degrees of freedom") as err:
            eigenpairs(surface, k)
        assert str(path) in str(err.value)
        assert "4 degrees of freedom" in str(err.value)
    # degree 2 has 10 DOFs on the tetrahedron surface: k = 8 works, k = 9 does not
    assert eigenpairs(surface, 8, degree=2).eigenvalues.size == 8
    with pytest.raises(MeshError, match="10 degrees of freedom"):
        eigenpairs(surface, 9, degree=2)


# ---------------------------------------------------------------------------------------
# legacy VTK POLYDATA as LaPy writes it (meshio does not read POLYDATA)
# ---------------------------------------------------------------------------------------
def _lapy_vtk(points: np.ndarray, cells: np.ndarray) -> str:
    """A file as LaPy's ``write_vtk`` writes it (version 1.0, tabs, ``k i0 ..`` rows)."""
    head = "# vtk DataFile Version 1.0\nvtk output\nASCII\nDATASET POLYDATA"
    rows = [f"{head}\nPOINTS {len(points)} float"]
    rows += ["\t".join(f"{v:.8f}" for v in p) for p in points]
    rows.append(f"POLYGONS {len(cells)} {cells.size + len(cells)}")
    rows += ["\t".join(map(str, [cells.shape[1], *c])) for c in cells]
    return "\n".join(rows) + "\n"


def _legacy_binary(points: np.ndarray, triangles: np.ndarray) -> bytes:
    """A legacy (pre-5.1) BINARY POLYDATA file: big-endian arrays after each keyword."""
    head = b"# vtk DataFile Version 3.0\nbinary test\nBINARY\nDATASET POLYDATA\n"
    pts = f"POINTS {len(points)} double\n".encode() + points.astype(">f8").tobytes() + b"\n"
    cells = np.column_stack([np.full(len(triangles), 3), triangles]).astype(">i4")
    polys = f"POLYGONS {len(triangles)} {cells.size}\n".encode() + cells.tobytes() + b"\n"
    return head + pts + polys + b"CELL_DATA 0\n"


def test_lapy_tet_polydata_mixed_orientation(tmp_path):
    """LaPy's tet meshes are 4-vertex POLYGONS; its test cube has half its tets negatively
    oriented: read as tetrahedra, reoriented, same volume."""
    tet = bars.cuboid_bar(length=1.0, width=0.5, height=0.5, h=0.25, volume=True)
    t = np.concatenate([c.data for c in tet.cells if c.type == "tetra"])
    t[::2] = t[::2][:, [1, 0, 2, 3]]
    path = rank_dir(tmp_path) / "cubeTetra.vtk"
    path.write_text(_lapy_vtk(tet.points, t))
    m = read_mesh(path)
    assert [c.type for c in m.cells] == ["tetra"]
    got = m.cells[0].data
    vol = tet_volumes(m.points, got)
    assert vol.min() > 0 and np.isclose(vol.sum(), 0.25, rtol=1e-7)
    assert np.array_equal(np.sort(got, axis=1), np.sort(t, axis=1))
    s = read_surface(path)  # its boundary: the bar's surface
    assert np.isclose(s.area(), 2 * (0.5 + 0.5 + 0.25), rtol=1e-7)


def test_lapy_and_binary_triangle_polydata(tmp_path, sphere_mesh):
    """A triangle POLYDATA as LaPy writes it, and a legacy BINARY one: the same surface
    and spectrum as the meshio file."""
    ref = from_meshio(sphere_mesh)
    d = rank_dir(tmp_path)
    (d / "tria.vtk").write_text(_lapy_vtk(ref.vertices, ref.corner_triangles))
    (d / "tria_b.vtk").write_bytes(_legacy_binary(ref.vertices, ref.corner_triangles))
    lam = eigenpairs(ref, K, comm=COMM).eigenvalues
    for name in ("tria.vtk", "tria_b.vtk"):
        s = read_surface(d / name)
        assert s.n_vertices == ref.n_vertices
        assert np.array_equal(s.corner_triangles, ref.corner_triangles)
        tol = 1e-7 if name == "tria.vtk" else 0.0  # 8 decimals in the text file
        assert np.allclose(s.vertices, ref.vertices, rtol=0, atol=tol)
        assert max_rel(eigenpairs(s, K, comm=COMM).eigenvalues, lam) < 1e-6


def test_polydata_quads_fanned_not_tets(tmp_path):
    """Planar 4-vertex polygons are quads (fan-triangulated), not LaPy tetrahedra."""
    x, y = np.meshgrid(np.arange(4.0), np.arange(3.0))
    pts = np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])
    quads = np.array([[j * 4 + i, j * 4 + i + 1, (j + 1) * 4 + i + 1, (j + 1) * 4 + i]
                      for j in range(2) for i in range(3)])  # fmt: skip
    path = rank_dir(tmp_path) / "quads.vtk"
    path.write_text(_lapy_vtk(pts, quads))
    s = read_surface(path)
    assert s.triangles.shape == (12, 3) and np.isclose(s.area(), 6.0)


def test_truncated_polydata_one_line(tmp_path, sphere_mesh):
    ref = from_meshio(sphere_mesh)
    d = rank_dir(tmp_path)
    text = _lapy_vtk(ref.vertices, ref.corner_triangles)
    (d / "cut.vtk").write_text(text[: len(text) // 2])
    (d / "cut_b.vtk").write_bytes(_legacy_binary(ref.vertices, ref.corner_triangles)[:500])
    for name in ("cut.vtk", "cut_b.vtk"):
        with pytest.raises(MeshError, match="truncated") as err:
            read_surface(d / name)
        assert str(d / name) in str(err.value) and "\n" not in str(err.value)
