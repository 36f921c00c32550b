"""Named parts (issue 9 item 3, last bullet): a generator's part labels reach the surfaces
and tet meshes, a scene pairs parts by name (``correspondences = "parts"`` or
``{part = ...}`` regions) and a local region may be a part; a part missing on one side is
refused in one line. Serial and ``mpiexec -n 2`` (spectra, registrations and simulations
on ``COMM_WORLD``; shapes built on every rank).
"""

from __future__ import annotations

import logging
import tomllib

import meshio
import numpy as np
import pytest
from mpi4py import MPI
from scipy.spatial import cKDTree

from fem_lb.geometry import boundary_of_tetrahedra, from_arrays, from_meshio, mesh_parts
from fem_lb.meshes import BEAR_PARTS, bars, gummy_bear
from fem_lb.registration import AlignmentError, automatic_correspondences, register
from fem_lb.scene import MeshSource, SceneError, parse_scene
from fem_lb.scene.fields import FrozenMap
from fem_lb.simulation import Simulation
from fem_lb.simulation.correspondences import parts_on_surface, surface_correspondences
from fem_lb.simulation.mesh_sources import read_object
from fem_lb.spectra import eigenpairs

from _mpi_helpers import shared_dir

COMM = MPI.COMM_WORLD
M = 14
#: Arms raised by this many degrees in the example (from hanging 40 degrees below the
#: horizontal to 50 above): a pose the extrinsic regions follow less well.
ARMS_UP = 90.0


def test_parts_follow_the_cleaning_and_the_tet_boundary():
    """Labels are carried through merged and unreferenced points (``input_index``), and a
    generator's tet-mesh parts land on its boundary exactly where the surface's parts are."""
    pts = np.array([[9, 9, 9], [0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [1, 0, 0]], float)
    m = meshio.Mesh(pts, [("triangle", np.array([[1, 2, 3], [5, 4, 3]]))])
    m.point_data["part"] = np.array([0, 0, 1, 0, 1, 1])
    m.field_data = {"left": np.array([0, 0]), "right": np.array([1, 0]), "set": np.array([7, 2])}
    s = from_meshio(m)
    assert mesh_parts(m).keys() == {"left", "right"}  # [7, 2]: a gmsh group, not a part
    assert s.n_vertices == 4  # point 0 unused, point 5 merged into point 2
    assert {k: s.vertices[v].tolist() for k, v in s.parts.items()} == {
        "left": [[0, 0, 0], [0, 1, 0]],
        "right": [[1, 0, 0], [1, 1, 0]],
    }
    surf = from_meshio(gummy_bear(h=0.12), name="bear")
    assert sorted(surf.parts) == sorted(BEAR_PARTS)
    labels = np.concatenate(list(surf.parts.values()))
    assert np.array_equal(np.sort(labels), np.arange(surf.n_vertices))  # a partition
    obj = read_object(MeshSource(generator="gummy_bear", params=FrozenMap({"h": 0.12})))
    assert sorted(obj.parts) == sorted(BEAR_PARTS)
    boundary = boundary_of_tetrahedra(obj.points, obj.tets)
    on_boundary = parts_on_surface(boundary, obj.parts)
    tree = cKDTree(boundary.vertices)
    for name, idx in surf.parts.items():
        d, j = tree.query(surf.vertices[idx])
        assert d.max() < 1e-12 and np.array_equal(np.sort(j), on_boundary[name]), name


def _bear_scene(d, example: str, extra: str = "", corr: str = 'correspondences = "parts"'):
    return parse_scene(
        tomllib.loads(
            '[object]\ngenerator = "gummy_bear"\nparams = { h = 0.12 }\n'
            "[shape_space]\nm = 6\n"
            f"[[examples]]\n{example}\n{corr}\n{extra}"
            "[time]\nh = 0.005\nsteps = 2\n"
        ),
        d / "bear.toml",
    )


def test_parts_paired_by_name_beat_the_automatic_regions(tmp_path, caplog):
    """The gummy bear (h 0.1) against itself meshed at h 0.08 with both arms raised by 90
    degrees, x1.5 and moved: per-mode correlation after registration (through the nearest
    vertex of the example with its arms turned back) with ``correspondences = "parts"`` is
    at least the automatic regions' on the worst mode and on average (measured 0.914 and
    0.978 against 0.909 and 0.966); the parts come first, whole, by name; parts on one side
    only are logged in one line."""
    d = shared_dir(tmp_path)
    obj = from_meshio(gummy_bear(h=0.1), name="bear")
    ex0 = from_meshio(gummy_bear(arms_up=ARMS_UP, h=0.08), name="bear, arms up")
    ex = from_arrays(1.5 * ex0.vertices + np.array([1.0, 2.0, 0.5]), ex0.triangles)
    ex.parts = {**ex0.parts, "hat": ex0.parts["head"][:3]}
    unposed = ex0.vertices.copy()
    for side, name in ((1.0, "left_arm"), (-1.0, "right_arm")):  # the arms turned back
        i, pivot = ex0.parts[name], np.array([side * 0.15, 0.0, 0.58])
        t = np.radians(side * ARMS_UP)
        R = np.array([[np.cos(t), 0.0, -np.sin(t)], [0.0, 1.0, 0.0], [np.sin(t), 0.0, np.cos(t)]])
        unposed[i] = (ex0.vertices[i] - pivot) @ R + pivot
    d_back, truth = cKDTree(unposed).query(obj.vertices)
    assert d_back.mean() < 0.03  # the turned-back bear lies on the object (size 1)
    scene = _bear_scene(d, 'generator = "gummy_bear"')
    where = f"{scene.path}: [examples[0]]"
    object_parts = {**obj.parts, "scarf": obj.parts["body"][:3]}
    with caplog.at_level(logging.INFO, logger="fem_lb"):
        pairs = surface_correspondences(
            scene, scene.examples[0], obj, None, 0, ex, scene.examples[0].source, where,
            object_parts,
        )  # fmt: skip
    if COMM.rank == 0:
        lines = [r.getMessage() for r in caplog.records if "namesake" in r.getMessage()]
        assert lines == [
            f"{where}: correspondences = 'parts': parts without a namesake, not paired: "
            "object scarf; example hat"
        ]
    for k, name in enumerate(sorted(BEAR_PARTS)):
        assert np.array_equal(pairs[k][0], obj.parts[name])
        assert np.array_equal(pairs[k][1], ex0.parts[name])
    auto, _ = automatic_correspondences(
        obj.vertices, ex.vertices, obj.corner_triangles, ex.corner_triangles
    )
    s_obj = eigenpairs(obj, M, complete_clusters=True, comm=COMM)
    s_ex = eigenpairs(ex, M + 8, complete_clusters=True, comm=COMM)
    c = {}
    for label, p in (("parts", pairs), ("automatic", auto)):
        reg = register(obj, s_obj, ex, s_ex, p, m=M, cache=False, vertex_map=truth, comm=COMM)
        c[label] = reg.transfer_correlation
    text = " ".join(f"{k}: min {v.min():.3f} mean {v.mean():.3f}" for k, v in c.items())
    if COMM.rank == 0:
        print(f"\nbear <- bear with arms up {ARMS_UP:g} deg: {text}")
    assert c["parts"].min() >= c["automatic"].min() and c["parts"].min() >= 0.9, text
    assert c["parts"].mean() >= c["automatic"].mean() + 0.005, text


def test_a_missing_part_is_refused_in_one_line(tmp_path):
    """``correspondences = "parts"`` with an example without parts, a ``{part = ...}`` that
    one mesh does not have, a ``[[regions]]`` part the object does not have: one line each,
    naming the scene file and the part; bad values are parse errors."""
    d = shared_dir(tmp_path)
    bar = 'generator = "cuboid_bar"\nparams = { h = 0.25 }'
    with pytest.raises(
        ValueError,
        match=r"^\S+bear\.toml: \[examples\[0\]\]: correspondences = 'parts': the example's "
        r"mesh has no named parts",
    ):
        Simulation(_bear_scene(d, bar), COMM, cache_dir=False)
    pair = "correspondences = [{object = {part = 'tail'}, example = {part = 'head'}}]"
    with pytest.raises(
        ValueError,
        match=r"^\S+bear\.toml: \[examples\[0\]\] object region 0: no part 'tail' on the "
        r"object's tet mesh \(its parts: body, head, left_arm, left_leg, right_arm, right_leg\)$",
    ):
        posed = 'generator = "gummy_bear"\nparams = { h = 0.12, arms_up = 30.0 }'
        Simulation(_bear_scene(d, posed, corr=pair), COMM, cache_dir=False)
    region = '[[regions]]\nname = "tail"\npart = "tail"\n'
    with pytest.raises(
        ValueError,
        match=r"^\S+bear\.toml: region 'tail': no part 'tail' on the object's eigen-surface",
    ):
        Simulation(_bear_scene(d, 'generator = "gummy_bear"\nparams = { h = 0.12 }', region, ""),
                   COMM, cache_dir=False)  # fmt: skip
    for corr, msg in (
        ('correspondences = "all"', r"correspondences must be 'parts' or an array"),
        ("correspondences = [{object = {part = ''}, example = {part = 'a'}}]", "part must be"),
        (
            "correspondences = [{object = {part = 'a', box = [[0,0,0],[1,1,1]]}, "
            "example = {part = 'a'}}]",
            r"a region needs exactly one of 'box' or 'vertices' or 'part' or 'indicator' \(box "
            "and part given",
        ),
    ):
        with pytest.raises(SceneError, match=r"^\S+bear\.toml: \[examples\[0\]\S*\] " + msg):
            _bear_scene(d, bar, corr=corr)


def test_a_local_region_may_be_a_part(tmp_path):
    """``[[regions]] part = "left_arm"`` selects exactly the arm's vertices of the
    eigen-surface (the tet boundary); the example on the object's mesh projects on it."""
    d = shared_dir(tmp_path)
    region = '[[regions]]\nname = "arm"\npart = "left_arm"\n'
    scene = _bear_scene(d, 'generator = "gummy_bear"\nparams = { h = 0.12 }', region, "")
    assert scene.regions[0].region.part == "left_arm"
    assert scene.regions[0].to_dict()["part"] == "left_arm"
    sim = Simulation(scene, COMM, cache_dir=False, progress=False)
    arm = sim.space.regions["arm"]
    surf = from_meshio(gummy_bear(h=0.12))
    x_arm = surf.vertices[surf.parts["left_arm"]]
    assert arm.vertices.size == x_arm.shape[0]
    assert cKDTree(sim.space.surface.vertices[arm.vertices]).query(x_arm)[0].max() < 1e-12
    sim.step()
    assert np.abs(sim.displacement()).max() < 1e-3  # the example is the rest shape


def _two_boxes_msh(path, surface: bool = False) -> None:
    """Write (rank 0) a gmsh file of two unit boxes side by side along x, as named physical
    volumes "left" and "right" (``surface``: the boundary triangles only, as physical
    surfaces of those names), and a physical line that is no part."""
    if COMM.rank == 0:
        import gmsh

        own = not gmsh.isInitialized()
        if own:
            gmsh.initialize(readConfigFiles=False, interruptible=False)
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add("two_boxes")
        a = gmsh.model.occ.addBox(0, 0, 0, 1, 1, 1)
        b = gmsh.model.occ.addBox(1, 0, 0, 1, 1, 1)
        gmsh.model.occ.fragment([(3, a)], [(3, b)])
        gmsh.model.occ.synchronize()
        gmsh.model.addPhysicalGroup(1, [1], name="edge")
        for tag, name in ((a, "left"), (b, "right")):
            if surface:
                faces = [t for d, t in gmsh.model.getBoundary([(3, tag)], oriented=False)]
                others = [t for d, t in gmsh.model.getBoundary([(3, a + b - tag)], oriented=False)]
                gmsh.model.addPhysicalGroup(2, [f for f in faces if f not in others], name=name)
            else:
                gmsh.model.addPhysicalGroup(3, [tag], name=name)
        gmsh.option.setNumber("Mesh.MeshSizeMax", 0.34)
        gmsh.model.mesh.generate(2 if surface else 3)
        gmsh.write(str(path))
        gmsh.model.remove()
        if own:
            gmsh.finalize()
    COMM.barrier()


def test_gmsh_physical_groups_are_parts(tmp_path):
    """A user's .msh with named physical volumes "left" and "right" (and a physical line,
    no part) gives those two parts on its points: on the surface read from it
    (``SurfaceMesh.parts``, the boundary vertices of each box: x <= 1 and x >= 1) and on the
    object's tet mesh (``ObjectMesh.parts``, every vertex of each box, the interface in
    both); physical surfaces of a triangle .msh are parts as well; and ``[[regions]] part =
    "right"`` selects exactly the right box's eigen-surface vertices."""
    d = shared_dir(tmp_path)
    _two_boxes_msh(d / "boxes.msh")
    _two_boxes_msh(d / "shell.msh", surface=True)
    from fem_lb.geometry import read_surface

    for name in ("boxes.msh", "shell.msh"):
        s = read_surface(d / name)
        assert sorted(s.parts) == ["left", "right"], name
        x = s.vertices
        for part, inside in (("left", x[:, 0] <= 1.0 + 1e-12), ("right", x[:, 0] >= 1.0 - 1e-12)):
            assert np.array_equal(s.parts[part], np.flatnonzero(inside)), (name, part)
    obj = read_object(MeshSource(path=str(d / "boxes.msh")))
    x = obj.points
    assert sorted(obj.parts) == ["left", "right"]
    assert np.array_equal(obj.parts["left"], np.flatnonzero(x[:, 0] <= 1.0 + 1e-12))
    assert np.array_equal(obj.parts["right"], np.flatnonzero(x[:, 0] >= 1.0 - 1e-12))
    both = np.intersect1d(obj.parts["left"], obj.parts["right"])
    assert both.size > 0 and np.abs(x[both, 0] - 1.0).max() < 1e-12  # the interface
    text = (
        '[object]\nmesh = "boxes.msh"\n[shape_space]\nm = 6\n'
        '[[examples]]\nmesh = "boxes.msh"\n'
        '[[regions]]\nname = "r"\npart = "right"\n[time]\nh = 0.005\nsteps = 1\n'
    )
    sim = Simulation(parse_scene(tomllib.loads(text), d / "boxes.toml"), COMM, cache_dir=False,
                     progress=False)  # fmt: skip
    region = sim.space.regions["r"].vertices
    on_right = np.flatnonzero(sim.space.surface.vertices[:, 0] >= 1.0 - 1e-12)
    assert np.array_equal(np.sort(region), on_right)


#: An oblique turn of 70 degrees (the example is given in other axes than the object's).
TURN = np.radians(70.0) * np.array([1.0, 2.0, 3.0]) / np.sqrt(14.0)


def _turn(x: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return 1.7 * x @ Rotation.from_rotvec(TURN).as_matrix().T + np.array([1.0, -2.0, 0.5])


def _quadrants(x: np.ndarray) -> np.ndarray:
    """Part label of points of the 2 x 1 x 0.6 box: its four quadrants in x and y."""
    return 2 * (x[:, 0] >= 1.0) + (x[:, 1] >= 0.0)


def _box_msh(path, h: float, labels, names: dict[str, list[int]], turn: bool) -> None:
    """Write (rank 0) the 2 x 1 x 0.6 box's tet mesh as a gmsh 2.2 file whose physical
    volumes ``names`` (name -> labels of :func:`_quadrants` at the tet centroids) are its
    parts; ``turn``: in other axes (:func:`_turn`)."""
    if COMM.rank == 0:
        m = bars.cuboid_bar(2.0, 1.0, 0.6, h=h, volume=True)
        x = np.asarray(m.points)[:, :3]
        tets = np.concatenate([c.data for c in m.cells if c.type == "tetra"])
        q = labels(x[tets].mean(axis=1))
        tag = np.zeros(len(tets), dtype=np.int64)
        for k, quads in enumerate(names.values()):
            tag[np.isin(q, quads)] = k + 1
        mesh = meshio.Mesh(
            _turn(x) if turn else x,
            [("tetra", tets)],
            cell_data={"gmsh:physical": [tag], "gmsh:geometrical": [tag]},
            field_data={name: np.array([k + 1, 3]) for k, name in enumerate(names)},
        )
        meshio.write(str(path), mesh, file_format="gmsh22", binary=False)
    COMM.barrier()


def test_parts_break_a_symmetric_tie_or_are_refused(tmp_path):
    """A 2 x 1 x 0.6 box against itself on another mesh, turned by 70 degrees about an
    oblique axis, x1.7 and moved: the box is symmetric under half turns about its three
    axes, so the alignment alone ties (refused, asking for correspondences). Its four
    quadrants as distinct parts decide it: the chosen alignment maps the example back onto
    its unturned mesh to 3 % of the size (measured 1 %), and a scene with ``correspondences
    = "parts"`` registers and runs. Two halves ("left", "right") do not break the half
    turn about the long axis: refused in one line naming the scene and the parts."""
    d = shared_dir(tmp_path)
    obj = from_meshio(bars.cuboid_bar(2.0, 1.0, 0.6, h=0.2))
    ex0 = from_meshio(bars.cuboid_bar(2.0, 1.0, 0.6, h=0.17))
    xe = _turn(ex0.vertices)

    def parts(x, names):
        q = _quadrants(x)
        return {k: np.flatnonzero(np.isin(q, v)) for k, v in names.items()}

    quads = {"a": [0], "b": [1], "c": [2], "d": [3]}
    halves = {"left": [0, 1], "right": [2, 3]}
    args = (obj.vertices, xe, obj.corner_triangles, ex0.corner_triangles)
    with pytest.raises(AlignmentError, match=r"two alignments 180 degrees apart fit") as tie:
        automatic_correspondences(*args)
    assert tie.value.reason == "tie"
    _, al = automatic_correspondences(
        *args, parts_obj=parts(obj.vertices, quads), parts_ex=parts(ex0.vertices, quads)
    )
    back = np.linalg.norm(al.map(xe) - ex0.vertices, axis=1).max() / 2.0
    assert back < 0.03, back
    with pytest.raises(AlignmentError, match=r"the parts \(left, right\) do not tell") as exc:
        automatic_correspondences(
            *args, parts_obj=parts(obj.vertices, halves), parts_ex=parts(ex0.vertices, halves)
        )
    assert exc.value.reason == "parts"

    def scene(names) -> Simulation:
        _box_msh(d / "obj.msh", 0.25, _quadrants, names, turn=False)
        _box_msh(d / "ex.msh", 0.2, _quadrants, names, turn=True)
        text = (
            '[object]\nmesh = "obj.msh"\n[shape_space]\nm = 6\n'
            '[[examples]]\nmesh = "ex.msh"\ncorrespondences = "parts"\n'
            "[time]\nh = 0.005\nsteps = 1\n"
        )
        return Simulation(parse_scene(tomllib.loads(text), d / "box.toml"), COMM,
                          cache_dir=False, progress=False)  # fmt: skip

    sim = scene(quads)
    assert sorted(sim.space.examples[0].basis.surface.parts) == ["a", "b", "c", "d"]
    reg = sim.registrations[0]
    assert reg is not None and np.min(reg.correlation) > 0.9, reg.correlation
    sim.step()
    assert np.abs(sim.displacement()).max() < 0.02 * sim.size  # the example is its shape
    with pytest.raises(
        ValueError,
        match=r"^\S+box\.toml: \[examples\[0\]\]: cannot register automatically: two "
        r"alignments 180 degrees apart fit equally well \(a symmetry\) and the parts \(left, "
        r"right\) do not tell them apart .*give 'correspondences', or parts that differ on "
        r"the two sides$",
    ):
        scene(halves)
