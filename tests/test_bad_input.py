"""Bad input, one class per test: every file error and every impossible set-up is one line
naming the file (or scene) and the cause, on every rank alike; the inputs fem-lb accepts
(BOM, ``~``, binary STL with a "solid" header, second-order cells, mixed tet orientation,
legacy VTK POLYDATA) read as the mesh they hold.

Bad files are written by the test (rank 0, into a folder every rank shares). Runs serially
and under ``mpiexec -n 2``; every test has a timeout that ends a hung MPI run.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import meshio
import numpy as np
import pytest
from mpi4py import MPI

from fem_lb.cli import main
from fem_lb.control import KernelTransfer
from fem_lb.geometry import (
    MeshError,
    from_meshio,
    read_mesh,
    read_surface,
    tet_volumes,
    validate_tetrahedra,
)
from fem_lb.meshes.bars import cuboid_bar
from fem_lb.scene import Deform, SceneError, load_scene, parse_scene, read_values
from fem_lb.simulation import Simulation
from fem_lb.simulation.build import object_numbering
from fem_lb.simulation.checks import (
    POSE_ORDER_SPREAD,
    check_pose_order,
    pose_order_spread,
    region_vertices,
)
from fem_lb.spectra import volume_eigenpairs

from _mpi_helpers import shared_dir

COMM = MPI.COMM_WORLD
TIMEOUT = pytest.mark.timeout(60, method="thread")
BAR_PARAMS = "{ length = 1.0, width = 0.5, height = 0.5, h = 0.25 }"


@pytest.fixture(scope="module")
def bar_tet() -> meshio.Mesh:
    """A coarse tet bar, x in [0, 1], y and z in [-0.25, 0.25]."""
    return cuboid_bar(length=1.0, width=0.5, height=0.5, h=0.25, volume=True)


@pytest.fixture
def shared(tmp_path: Path) -> Path:
    return shared_dir(tmp_path)


def write(path: Path, data: bytes | str | meshio.Mesh, **kw) -> Path:
    """Rank 0 writes ``data`` to ``path``; every rank returns after it is there."""
    if COMM.rank == 0:
        if isinstance(data, meshio.Mesh):
            meshio.write(path, data, **kw)
        else:
            path.write_bytes(data.encode() if isinstance(data, str) else data)
    COMM.barrier()
    return path


def tets_of(mesh: meshio.Mesh) -> np.ndarray:
    return np.concatenate([c.data for c in mesh.cells if c.type == "tetra"])


def one_line(exc: BaseException, *words: str) -> str:
    msg = str(exc)
    assert "\n" not in msg, msg
    for w in words:
        assert w in msg, msg
    return msg


def scene_file(d: Path, body: str, name: str = "scene.toml") -> Path:
    return write(d / name, body)


def obj_scene(mesh: str | None = None) -> str:
    src = f'mesh = "{mesh}"' if mesh else f'generator = "cuboid_bar"\nparams = {BAR_PARAMS}'
    return f"[object]\n{src}\n[time]\nh = 0.01\nsteps = 1\n"


def cli_error(capsys, argv: list[str], *words: str) -> str:
    """``fem-lb ARGV`` in-process: exit status 2 and one error line with ``words``."""
    capsys.readouterr()
    assert main(argv) == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("fem-lb: error:"), err
    assert "Traceback" not in err
    for w in words:
        assert w in lines[0], lines[0]
    return lines[0]


# ---------------------------------------------------------------------------------------
# file errors
# ---------------------------------------------------------------------------------------
def _truncated(mesh: meshio.Mesh, d: Path, name: str, **kw) -> Path:
    full = d / f"full_{name}"
    write(full, mesh, **kw)
    return write(d / name, full.read_bytes()[: full.stat().st_size // 2])


BAD_FILES = {
    "truncated.msh": (
        lambda m, d: _truncated(m, d, "truncated.msh", file_format="gmsh22", binary=False),
        ["cannot read mesh", "truncated or corrupt"],
    ),
    "corrupt.vtu": (
        lambda m, d: write(d / "corrupt.vtu", b"<?xml version='1.0'?>\n<VTKFile \x00\xff"),
        ["cannot read mesh", "truncated or corrupt"],
    ),
    "truncated.stl": (
        lambda m, d: _truncated(
            meshio.Mesh(m.points, [("triangle", tets_of(m)[:, :3])]),
            d,
            "truncated.stl",
            binary=True,
        ),
        ["truncated or corrupt binary STL"],
    ),
    "nan.vtu": (
        lambda m, d: write(
            d / "nan.vtu",
            meshio.Mesh(
                np.where(np.arange(len(m.points))[:, None] == 3, np.nan, m.points),
                [("tetra", tets_of(m))],
            ),
        ),  # fmt: skip
        ["point 3 has a non-finite coordinate"],
    ),
    "out_of_range.vtu": (
        lambda m, d: write(
            d / "out_of_range.vtu",
            meshio.Mesh(m.points, [("tetra", np.vstack([tets_of(m), [[0, 1, 2, 10**6]]]))]),
        ),
        ["refers to a point outside"],
    ),
    "no_cells.vtu": (
        lambda m, d: write(
            d / "no_cells.vtu", meshio.Mesh(m.points, [("vertex", np.arange(4)[:, None])])
        ),
        ["empty mesh", "no triangles or tetrahedra"],
    ),
    "empty.obj": (lambda m, d: write(d / "empty.obj", b""), ["empty mesh"]),
    "missing.msh": (lambda m, d: d / "missing.msh", ["no such file"]),
    "directory.vtu": (
        lambda m, d: (
            (d / "directory.vtu").mkdir(exist_ok=True) or COMM.barrier() or d / "directory.vtu"
        ),
        ["is a directory"],
    ),
}


@TIMEOUT
@pytest.mark.parametrize("case", list(BAD_FILES))
def test_bad_mesh_file_one_line(shared, bar_tet, case):
    """Truncated or corrupt .msh/.vtu/.stl, NaN coordinates, indices out of range, no
    cells, an empty file, a missing path, a folder: one MeshError line naming the file."""
    make, words = BAD_FILES[case]
    path = make(bar_tet, shared)
    with pytest.raises(MeshError) as err:
        read_mesh(path)
    one_line(err.value, str(path), *words)
    with pytest.raises(ValueError) as err:  # and through the surface reader
        read_surface(path)
    one_line(err.value, str(path))


def _zero_volume(m: meshio.Mesh) -> tuple[np.ndarray, np.ndarray]:
    tets = tets_of(m).copy()
    points = np.vstack([m.points, m.points[tets[5, :3]].mean(axis=0)])
    tets[5, 3] = len(points) - 1  # cell 5: its fourth vertex on its first face
    return points, tets


@TIMEOUT
def test_zero_volume_tet_named_with_file_and_index(shared, bar_tet, capsys):
    points, tets = _zero_volume(bar_tet)
    path = write(shared / "flat.vtu", meshio.Mesh(points, [("tetra", tets)]))
    with pytest.raises(MeshError) as err:
        read_mesh(path)
    one_line(err.value, str(path), "tetrahedron 5", "zero volume")
    scene = scene_file(shared, obj_scene(str(path)))  # before step 1: no solver divergence
    cli_error(
        capsys, ["run", str(scene), "--out", str(shared / "out")], "flat.vtu", "tetrahedron 5"
    )


@TIMEOUT
def test_mixed_orientation_reoriented(shared, bar_tet):
    """LaPy's test cube has half its tets negatively oriented: swapped, not refused."""
    tets = tets_of(bar_tet).copy()
    tets[::2] = tets[::2][:, [1, 0, 2, 3]]
    assert (tet_volumes(bar_tet.points, tets) < 0).sum() == (len(tets) + 1) // 2
    path = write(shared / "mixed.vtu", meshio.Mesh(bar_tet.points, [("tetra", tets)]))
    got = tets_of(read_mesh(path))
    vol = tet_volumes(bar_tet.points, got)
    assert vol.min() > 0
    assert np.isclose(vol.sum(), 1.0 * 0.5 * 0.5, rtol=1e-12)
    assert np.array_equal(np.sort(got, axis=1), np.sort(tets, axis=1))  # same cells
    sim = Simulation(load_scene(scene_file(shared, obj_scene(str(path)))), cache_dir=False)
    assert np.isclose(np.abs(tet_volumes(sim.points, sim.tets)).sum(), 0.25, rtol=1e-12)


@TIMEOUT
def test_mixed_orientation_same_spectrum(bar_tet):
    """Reoriented, not refused, by the volume eigensolver too: the same eigenvalues."""
    tets = tets_of(bar_tet)
    mixed = tets.copy()
    mixed[1::2] = mixed[1::2][:, [0, 2, 1, 3]]
    mesh = validate_tetrahedra(bar_tet.points, mixed, name="mixed")
    assert tet_volumes(mesh.points, mesh.tets).min() > 0
    ref = volume_eigenpairs(bar_tet.points, tets, 4, comm=COMM, name="ref")
    got = volume_eigenpairs(bar_tet.points, mixed, 4, comm=COMM, name="mixed")
    assert np.allclose(got.eigenvalues, ref.eigenvalues, rtol=1e-10)


@TIMEOUT
def test_second_order_tets_taken_by_their_corners(shared, bar_tet):
    import gmsh

    path = shared / "order2.msh"
    if COMM.rank == 0:
        gmsh.initialize(["", "-v", "0"])
        gmsh.model.occ.addBox(0, 0, 0, 1, 1, 1)
        gmsh.model.occ.synchronize()
        gmsh.option.setNumber("Mesh.MeshSizeMax", 0.5)
        gmsh.model.mesh.generate(3)
        gmsh.model.mesh.setOrder(2)
        gmsh.write(str(path))
        gmsh.finalize()
    COMM.barrier()
    raw = meshio.read(path)
    assert "tetra10" in {c.type for c in raw.cells}
    m = read_mesh(path)
    tets = tets_of(m)
    assert tets.shape[1] == 4
    assert np.isclose(tet_volumes(m.points, tets).sum(), 1.0, rtol=1e-12)  # flat faces
    surface = read_surface(path)
    assert np.isclose(surface.area(), 6.0, rtol=1e-12)


@TIMEOUT
def test_binary_stl_with_solid_header(shared):
    surf = cuboid_bar(length=1.0, width=0.5, height=0.5, h=0.25)
    tri = np.concatenate([c.data for c in surf.cells if c.type == "triangle"])
    plain = write(shared / "plain.stl", meshio.Mesh(surf.points, [("triangle", tri)]), binary=True)
    data = bytearray(plain.read_bytes())
    data[:80] = b"solid exported by a DCC tool".ljust(80, b" ")
    path = write(shared / "solid_header.stl", bytes(data))
    s = read_surface(path)
    assert s.n_vertices == len(np.unique(tri))
    assert np.isclose(s.area(), 2 * (0.5 + 0.5 + 0.25), rtol=1e-6)  # float32 corners


@TIMEOUT
def test_utf8_bom_and_tilde_accepted(shared, monkeypatch):
    surf = cuboid_bar(length=1.0, width=0.5, height=0.5, h=0.25)
    tri = np.concatenate([c.data for c in surf.cells if c.type == "triangle"])
    plain = write(shared / "plain.obj", meshio.Mesh(surf.points, [("triangle", tri)]))
    path = write(shared / "bom.obj", b"\xef\xbb\xbf" + plain.read_bytes())
    monkeypatch.setenv("HOME", str(shared))
    s = read_surface("~/bom.obj")
    assert s.name == str(path)
    assert np.allclose(s.vertices, read_surface(plain).vertices)
    # vertex files: BOM and ~ too
    write(shared / "clamp.txt", "\ufeff0, 1\n2 # comment\n")
    text = obj_scene() + '[[dirichlet]]\nregion = { vertices = "~/clamp.txt" }\n'
    scene = load_scene(scene_file(shared, text))
    assert scene.dirichlet[0].region.indices().tolist() == [0, 1, 2]
    # [output] dir: ~ expanded by Python (ADIOS2 would abort on it)
    scene = load_scene(scene_file(shared, obj_scene() + '[output]\ndir = "~/out"\n'))
    assert scene.output.dir == shared / "out"


@TIMEOUT
@pytest.mark.parametrize("strips", [False, True], ids=["polygons", "strips"])
def test_legacy_vtk_polydata(shared, strips):
    """VTK 5.1 POLYDATA as VTK writes it (ASCII and BINARY), which meshio does not read
    (LaPy's legacy files: tests/test_mesh_io.py)."""
    import pyvista as pv

    plane = pv.Plane(i_size=2.0, j_size=1.0, i_resolution=4, j_resolution=3)
    sphere = pv.Sphere(theta_resolution=10, phi_resolution=8)
    mesh = plane.strip() if strips else sphere
    for binary in (False, True):
        path = shared / f"poly_{binary}_{strips}.vtk"
        if COMM.rank == 0:
            mesh.save(path, binary=binary)
        COMM.barrier()
        _check_polydata(read_surface(path), sphere, strips)


def _check_polydata(s, sphere, strips: bool) -> None:
    area = 2.0 if strips else sphere.area
    assert np.isclose(s.area(), area, rtol=1e-6)
    assert s.n_vertices == (20 if strips else sphere.n_points)
    if strips:  # one orientation: every normal along +z (or all along -z)
        p = s.vertices[s.corner_triangles]
        nz = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])[:, 2]
        assert (nz > 0).all() or (nz < 0).all()


BAD_VERTEX_FILES = {
    "word": ("0 1 x\n", "vertex indices must be integers"),
    "negative": ("0 -3\n", "must be >= 0"),
    "not-utf8": (b"\xff\xfe0 1\n", "cannot read vertex indices"),
}


@TIMEOUT
def test_bad_vertex_file_one_line(shared):
    """A vertex file with a word, a negative index, or not text: one line naming the scene
    and the file, when the scene is loaded."""
    for case, (text, words) in BAD_VERTEX_FILES.items():
        path = write(shared / f"bad_{case}.txt", text)
        body = obj_scene() + f'[[dirichlet]]\nregion = {{ vertices = "{path}" }}\n'
        scene = scene_file(shared, body, f"{case}.toml")
        with pytest.raises(SceneError) as err:
            load_scene(scene)
        one_line(err.value, str(scene), str(path), words)


@TIMEOUT
def test_bad_indicator_file_one_line(shared):
    """A truncated or non-array .npy indicator, a missing one: one line naming the file."""
    whole = shared / "whole.npy"
    if COMM.rank == 0:
        np.save(whole, np.ones(10))
    COMM.barrier()
    cases = {
        "cut.npy": (whole.read_bytes()[:90], "EOF"),
        "junk.npy": (b"garbage", "not a numeric .npy array"),
        "gone.npy": (None, "no such file"),
    }
    for name, (data, words) in cases.items():
        path = shared / name if data is None else write(shared / name, data)
        with pytest.raises(SceneError) as err:
            read_values(path)
        one_line(err.value, f"cannot read indicator values from {path}", words)


# ---------------------------------------------------------------------------------------
# set-ups refused before step 1
# ---------------------------------------------------------------------------------------
@TIMEOUT
def test_default_ground_refused_through_cli(shared, capsys):
    """A [ground] at its default height 0 cuts the bar (z in [-0.25, 0.25]) in half."""
    scene = scene_file(shared, obj_scene() + "[ground]\nkappa = 1e7\n")
    cli_error(capsys, ["run", str(scene), "--out", str(shared / "o")], str(scene),
              "0.25 m inside [ground]", "height <= -0.25")  # fmt: skip


OBSTACLES = {
    "wall": ("[[walls]]\nnormal = [-1.0, 0.0, 0.0]\noffset = -0.5\n", "inside [[walls]] 0"),
    "sphere": (
        '[[spheres]]\nradius = 0.2\npath = { type = "linear", start = [0.5, 0.0, 0.0] }\n',
        "inside [[spheres]] 0",
    ),
}


@TIMEOUT
@pytest.mark.parametrize("case", list(OBSTACLES))
def test_body_inside_obstacle_refused(shared, case):
    text, words = OBSTACLES[case]
    scene = load_scene(scene_file(shared, obj_scene() + text))
    with pytest.raises(ValueError) as err:
        Simulation(scene, cache_dir=False)
    one_line(err.value, str(scene.path), words)


@TIMEOUT
def test_resting_contact_accepted(shared):
    """A body on the ground at its static penetration (block_slide.toml) is valid."""
    scene = load_scene(scene_file(shared, obj_scene() + "[ground]\nheight = -0.2499\n"))
    Simulation(scene, cache_dir=False)


EMPTY_REGIONS = {
    "forces": (
        "[[forces]]\nregion = { box = [[5.0, 5.0, 5.0], [6.0, 6.0, 6.0]] }\n"
        "force = [0.0, 0.0, 1.0]\n",
        "[[forces]] 0: region box",
    ),
    "dirichlet": (
        "[[dirichlet]]\nregion = { box = [[5.0, 5.0, 5.0], [6.0, 6.0, 6.0]] }\n",
        "[[dirichlet]] 0: region box",
    ),
}


@TIMEOUT
@pytest.mark.parametrize("case", list(EMPTY_REGIONS))
def test_region_without_vertex_refused(shared, case):
    text, words = EMPTY_REGIONS[case]
    scene = load_scene(scene_file(shared, obj_scene() + text))
    with pytest.raises(ValueError) as err:
        Simulation(scene, cache_dir=False)
    one_line(err.value, str(scene.path), words, "holds no vertex")


@TIMEOUT
def test_correspondence_without_vertex_refused(shared, capsys):
    ex = (
        '[[examples]]\ngenerator = "cuboid_bar"\n'
        "params = { length = 1.2, width = 0.5, height = 0.5, h = 0.25 }\n"
        "correspondences = [{ object = { box = [[5.0, 5.0, 5.0], [6.0, 6.0, 6.0]] }, "
        "example = { box = [[-1.0, -1.0, -1.0], [2.0, 1.0, 1.0]] } }]\n"
        "[shape_space]\nm = 6\n"
    )
    scene = scene_file(shared, obj_scene() + ex)
    cli_error(capsys, ["run", str(scene), "--out", str(shared / "o")], str(scene),
              "contains no vertex")  # fmt: skip


def _with_unused_point(m: meshio.Mesh) -> tuple[np.ndarray, np.ndarray]:
    """The bar with one point no tetrahedron uses, first in the file."""
    points = np.vstack([[[9.0, 9.0, 9.0]], m.points])
    return points, tets_of(m) + 1


@TIMEOUT
def test_vertex_file_numbers_the_file_points(shared, bar_tet):
    """One unused point shifts every kept point's number: vertex files number the file's
    points and are mapped (the clamp stays at x = 0); the dropped point is refused."""
    points, tets = _with_unused_point(bar_tet)
    mesh = write(shared / "unused.vtu", meshio.Mesh(points, [("tetra", tets)]))
    end = np.flatnonzero(np.isclose(points[:, 0], 0.0))
    write(shared / "clamp.txt", " ".join(map(str, end)))
    text = obj_scene(str(mesh)) + '[[dirichlet]]\nregion = { vertices = "clamp.txt" }\n'
    scene = load_scene(scene_file(shared, text))
    sim = Simulation(scene, cache_dir=False)
    numbering = object_numbering(scene, len(sim.points))
    assert numbering.n_file == len(points) and numbering.kept.size == len(points) - 1
    idx = region_vertices(scene.dirichlet[0].region, numbering, "here")
    assert np.array_equal(np.sort(sim.points[idx], axis=0), np.sort(points[end], axis=0))
    write(shared / "clamp0.txt", "0 1 2")
    scene = load_scene(scene_file(shared, text.replace("clamp.txt", "clamp0.txt")))
    with pytest.raises(ValueError) as err:
        Simulation(scene, cache_dir=False)
    one_line(err.value, "vertex 0 of", "clamp0.txt", "belongs to no tetrahedron")


@TIMEOUT
def test_vertex_index_past_the_mesh_refused(shared, capsys):
    write(shared / "far.txt", "0 1 100000")
    text = obj_scene() + '[[dirichlet]]\nregion = { vertices = "far.txt" }\n'
    scene = scene_file(shared, text)
    cli_error(capsys, ["run", str(scene), "--out", str(shared / "o")], "vertex 100000",
              "far.txt", "outside the points")  # fmt: skip


@TIMEOUT
def test_exploded_tet_mesh_refused(shared, bar_tet):
    """Every tet its own four nodes: as many parts as tets, one once merged."""
    tets = tets_of(bar_tet)
    points = bar_tet.points[tets.ravel()]
    path = write(
        shared / "exploded.vtu",
        meshio.Mesh(points, [("tetra", np.arange(points.shape[0]).reshape(-1, 4))]),
    )
    scene = load_scene(scene_file(shared, obj_scene(str(path))))
    with pytest.raises(ValueError) as err:
        Simulation(scene, cache_dir=False)
    one_line(err.value, str(path), f"falls into {len(tets)} parts", "1 part(s)", "exploded")


@TIMEOUT
def test_pose_order_check():
    """Twist 90, bend 90 and scale 2 pass; a shuffled vertex order does not."""
    s = from_meshio(cuboid_bar(length=4.0, width=1.0, height=1.0, h=0.25))
    x, tri = s.vertices, s.corner_triangles
    for d in (
        Deform("twist", 90.0, "x"),
        Deform("bend", 90.0, "y"),
        Deform("scale", factor=(2.0,) * 3),
    ):
        pose = d.apply(x, 4.0)
        assert pose_order_spread(x, pose, tri)[0] < 0.25 * POSE_ORDER_SPREAD, d
        check_pose_order(x, pose, tri, "ok")
    pose = Deform("twist", 90.0, "x").apply(x, 4.0)
    shuffled = pose[np.random.default_rng(1).permutation(len(x))]
    assert pose_order_spread(x, shuffled, tri)[0] > 1.3 * POSE_ORDER_SPREAD
    with pytest.raises(ValueError, match="does not number its vertices as its rest"):
        check_pose_order(x, shuffled, tri, "ex")
    # two vertices swapped is not caught by a median statistic: the check is about an
    # exporter's order, not single vertices
    swapped = pose.copy()
    swapped[[0, 1]] = swapped[[1, 0]]
    check_pose_order(x, swapped, tri, "ok")


@TIMEOUT
@pytest.mark.parametrize("transfer", ["kernel", "volumetric"])
def test_relative_pose_shuffled_refused(shared, transfer):
    """A relative example whose pose file numbers its vertices otherwise than its rest
    (a surface file, or a tet file for the volumetric transfer)."""
    params = "{ length = 4.0, width = 1.0, height = 1.0, h = 0.5 }"
    kw = dict(length=4.0, width=1.0, height=1.0, h=0.5)
    rng = np.random.default_rng(2)
    if transfer == "kernel":
        s = from_meshio(cuboid_bar(**kw))
        x, cells, kind, suffix = s.vertices, s.corner_triangles, "triangle", "obj"
    else:
        tet = cuboid_bar(**kw, volume=True)
        x, cells, kind, suffix = tet.points, tets_of(tet), "tetra", "vtu"
    perm = rng.permutation(len(x))
    pose = Deform("twist", 45.0, "x").apply(x, 4.0)[perm]
    path = write(shared / f"pose.{suffix}", meshio.Mesh(pose, [(kind, np.argsort(perm)[cells])]))
    ex = (
        f'[[examples]]\nmesh = "{path}"\nmode = "relative"\n'
        f'rest = {{ generator = "cuboid_bar", params = {params} }}\n'
        f'[shape_space]\nm = 6\ntransfer = "{transfer}"\n'
    )
    obj = f'[object]\ngenerator = "cuboid_bar"\nparams = {params}\n[time]\nh = 0.01\nsteps = 1\n'
    scene = load_scene(scene_file(shared, obj + ex))
    with pytest.raises(ValueError) as err:
        Simulation(scene, cache_dir=False)
    one_line(err.value, str(scene.path), "[examples[0]]", "does not number its vertices")


BAD_NUMBERS = {
    "h=1e-200": ("[time]\nh = 1e-200\nsteps = 1\n", "h must be >= 1e-09"),
    "h=1e300": ("[time]\nh = 1e300\nsteps = 1\n", "h must be finite (below 1e+100)"),
    "h=1e4": ("[time]\nh = 1e4\nsteps = 1\n", "h must be < 1000"),
    "duration=1e300": ("[time]\nh = 0.01\nduration = 1e300\n", "duration must be finite"),
    "duration=1e10": ("[time]\nh = 0.01\nduration = 1e10\n", "duration must be < 1e+09"),
    "steps=1e30": (
        "[time]\nh = 0.01\nsteps = 1000000000000000000000000000000\n",
        "steps must be <=",
    ),
    "E=1e300": ("[material]\nE = 1e300\n", "E must be finite"),
}


@TIMEOUT
def test_numbers_out_of_bounds_schema_error():
    """Overflowing or insane [time] numbers: a schema error each, never a traceback."""
    for case, (text, words) in BAD_NUMBERS.items():
        body = f'[object]\ngenerator = "cuboid_bar"\nparams = {BAR_PARAMS}\n{text}'
        with pytest.raises(SceneError) as err:
            parse_scene(tomllib.loads(body), Path("numbers.toml"))
        one_line(err.value, "numbers.toml", words, "[time]" if case != "E=1e300" else "E")


@TIMEOUT
def test_too_many_steps_refused(shared, capsys):
    scene = scene_file(shared, f'[object]\ngenerator = "cuboid_bar"\nparams = {BAR_PARAMS}\n'
                       "[time]\nh = 1e-8\nduration = 100.0\n")  # fmt: skip
    cli_error(capsys, ["run", str(scene), "--out", str(shared / "o")], "1e+10 steps")


# ---------------------------------------------------------------------------------------
# the kernel transfer: linear memory, refused above a bound
# ---------------------------------------------------------------------------------------
@TIMEOUT
def test_kernel_transfer_linear_and_bounded():
    """The deep vertices of a thick cube see at most ``max_neighbours`` surface vertices;
    the weights stay a partition of unity; an estimate above the bound is refused with a
    kernel_radius that fits."""
    tet = cuboid_bar(length=1.0, width=1.0, height=1.0, h=0.1, volume=True)
    s = from_meshio(tet)
    T = KernelTransfer(tet.points, s.volume_vertices, max_neighbours=64)
    counts = np.diff(T.matrix.indptr)
    assert counts.max() == 64
    assert T.matrix.nnz <= 64 * len(tet.points)
    assert np.allclose(T.matrix.sum(axis=1), 1.0, rtol=1e-14)
    assert T.matrix.min() >= 0.0
    interior = np.setdiff1d(np.arange(len(tet.points)), s.volume_vertices)
    assert (counts[interior] >= 1).all()
    with pytest.raises(ValueError) as err:
        KernelTransfer(tet.points, s.volume_vertices, max_bytes=1e6)
    msg = one_line(err.value, "the kernel transfer needs about", "above the bound")
    assert "kernel_radius =" in msg or "coarsen the mesh" in msg
    bar = cuboid_bar(length=4.0, width=1.0, height=1.0, h=0.25, volume=True)
    b = from_meshio(bar)
    est = KernelTransfer(bar.points, b.volume_vertices).estimate_bytes
    with pytest.raises(ValueError) as err:
        KernelTransfer(bar.points, b.volume_vertices, max_bytes=0.5 * est)
    msg = one_line(err.value, "set [shape_space] kernel_radius =")
    radius = float(msg.split("kernel_radius = ")[1].split()[0])
    assert math.isfinite(radius) and radius > 0
    KernelTransfer(bar.points, b.volume_vertices, radius=radius, max_bytes=0.5 * est)
