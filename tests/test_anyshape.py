"""A user's own surface as the object: tetrahedralized (gmsh / fTetWild, cached), messy input
cleaned or refused, posed file examples, and the deformed surface written per frame.

Coarse bars (a few hundred vertices). Files are written by rank 0 into one folder
(:func:`shared_dir`) and read by every rank; the tet mesh is made on rank 0 and broadcast.
"""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path

import meshio
import numpy as np
import pytest
from mpi4py import MPI

from fem_lb.cli import EXIT_BAD_INPUT, main
from fem_lb.geometry import (
    MeshError,
    cached_tetrahedralize,
    diagnose_surface,
    read_surface,
    tetrahedralize,
)
from fem_lb.meshes.bars import cuboid_bar
from fem_lb.meshes.primitives import torus
from fem_lb.scene import Deform, MeshSource, SceneError, parse_scene
from fem_lb.simulation import SURFACE_PATTERN, Simulation, read_object, twist_angle
from fem_lb.simulation.mesh_sources import deformed, read_pose

from _mpi_helpers import shared_dir

COMM = MPI.COMM_WORLD


def bar_arrays(length=2.0, width=1.0, h=0.5):
    m = cuboid_bar(length=length, width=width, height=width, h=h)
    return np.asarray(m.points, dtype=np.float64), np.asarray(m.cells_dict["triangle"])


def write_obj(path: Path, points, triangles) -> Path:
    if COMM.rank == 0:
        meshio.write(path, meshio.Mesh(points, [("triangle", np.asarray(triangles))]))
    COMM.barrier()
    return path


def scene_from(text: str, folder: Path):
    return parse_scene(tomllib.loads(text), folder / "scene.toml")


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    return shared_dir(tmp_path_factory.mktemp(f"anyshape_rank{COMM.rank}"))


# ---------------------------------------------------------------------------------------
# a surface file simulated, guided by a file example of another resolution and size
# ---------------------------------------------------------------------------------------
def test_surface_object_twists_towards_a_file_example_of_another_size(folder):
    """An OBJ bar (4 x 1 x 1, h = 0.35) guided by an STL bar of half its size at h = 0.12,
    twisted by 90 degrees with ``deform`` on the mesh source, registered with the automatic
    correspondences (no user input): after 200 steps of 0.01 s at
    alpha = 10 the free end is twisted 65..95 degrees (the generator pair reaches 80..95)."""
    p, t = bar_arrays(4.0, 1.0, 0.35)
    write_obj(folder / "bar.obj", p, t)
    q, s = bar_arrays(2.0, 0.5, 0.12)
    if COMM.rank == 0:  # an STL: every triangle repeats its vertices
        meshio.write(folder / "small.stl", meshio.Mesh(q, [("triangle", s)]), binary=True)
    COMM.barrier()
    text = (
        '[object]\nmesh = "bar.obj"\n'
        '[material]\nmodel = "stable_neo_hookean"\nE = 1.0e6\n'
        "[shape_space]\nm = 14\nalpha = 10.0\n"
        '[[examples]]\nmesh = "small.stl"\ndeform = { type = "twist", angle = 90.0 }\n'
        "[time]\nh = 0.01\nsteps = 200\n"
        "[[dirichlet]]\nregion = { box = [[-0.01, -1.0, -1.0], [0.01, 1.0, 1.0]] }\n"
    )
    sim = Simulation(scene_from(text, folder), COMM, cache_dir=folder / "cache")
    assert sim.object_mesh.report.mesher == "gmsh"
    # the eigen-surface is the user's own surface, coupled by the barycentric map
    assert sim.surface.n_vertices == len(p)
    np.testing.assert_allclose(sim.surface.vertices, p, atol=1e-12)
    assert not sim.coupling.identity
    end = np.flatnonzero(sim.points[:, 0] > 4.0 - 1e-9)
    for _ in range(sim.scene.time.n_steps):
        sim.step()
    angle = twist_angle(sim.points, sim.positions(), end)
    assert 65.0 < angle < 95.0, angle


# ---------------------------------------------------------------------------------------
# messy input, one case per class
# ---------------------------------------------------------------------------------------
def test_duplicate_vertices_are_merged():
    p, t = bar_arrays()
    soup = p[t].reshape(-1, 3)  # as STL stores it
    clean, rep = diagnose_surface(soup, np.arange(len(soup)).reshape(-1, 3), name="soup.stl")
    assert rep.duplicate_vertices == len(soup) - len(p) and rep.vertices == len(p)
    assert rep.clean and rep.components == 1 and rep.genus == [0]
    res = tetrahedralize(soup, np.arange(len(soup)).reshape(-1, 3), mesher="auto")
    assert res.report.mesher == "gmsh" and abs(res.report.volume - 2.0) < 1e-12


def test_inconsistent_orientation_is_reoriented():
    p, t = bar_arrays()
    bad = t.copy()
    bad[::3] = bad[::3, [0, 2, 1]]
    clean, rep = diagnose_surface(p, bad)
    assert rep.flipped_triangles == len(t[::3]) and rep.clean
    np.testing.assert_array_equal(np.sort(clean.triangles, 1), np.sort(t, 1))
    # every triangle now as the (outward) generator has it: same cyclic order
    same = [set(zip(a, np.roll(a, -1), strict=True)) == set(zip(b, np.roll(b, -1), strict=True))
            for a, b in zip(clean.triangles, t, strict=True)]  # fmt: skip
    assert all(same)
    inward = diagnose_surface(p, t[:, [0, 2, 1]])[1]  # all inward: turned outward
    assert inward.flipped_triangles == len(t)
    assert abs(tetrahedralize(p, bad).report.volume - 2.0) < 1e-12


def test_unreferenced_vertices_are_dropped():
    p, t = bar_arrays()
    extra = np.vstack([[[9.0, 9.0, 9.0]], p, [[-5.0, 0.0, 0.0]]])
    clean, rep = diagnose_surface(extra, t + 1)
    assert rep.unreferenced_vertices == 2 and rep.vertices == len(p)
    assert clean.vertex_of_input[0] == -1 and clean.vertex_of_input[-1] == -1
    np.testing.assert_array_equal(clean.points[clean.vertex_of_input[1:-1]], p)
    assert abs(tetrahedralize(extra, t + 1).report.volume - 2.0) < 1e-12


def test_near_degenerate_triangles_are_kept():
    """A triangle split at a point 1e-5 inside one of its edges: a sliver, still a
    clean closed manifold (gmsh keeps it)."""
    p, t = bar_arrays()
    a, b, c = t[0]
    m = 0.5 * (p[a] + p[b]) + 1e-5 * (p[c] - 0.5 * (p[a] + p[b]))
    q = np.vstack([p, m])
    k = len(p)
    tri = np.vstack([t[1:], [[a, b, k], [b, c, k], [c, a, k]]])
    _, rep = diagnose_surface(q, tri)
    assert rep.near_degenerate_triangles == 1 and rep.degenerate_triangles == 0 and rep.clean
    assert abs(tetrahedralize(q, tri).report.volume - 2.0) < 1e-9


def test_a_hole_is_filled_by_fTetWild(folder):
    p, t = bar_arrays()
    _, rep = diagnose_surface(p, t[1:])
    assert rep.holes == 1 and rep.boundary_edges == 3 and not rep.clean
    res = cached_tetrahedralize(p, t[1:], quality="fast", comm=COMM, cache_dir=folder / "c")
    assert res.report.mesher == "tetwild" and abs(res.report.volume - 2.0) < 0.02
    assert res.report.components == 1 and res.report.min_dihedral_deg > 1.0


def test_non_manifold_edge_is_reported_and_refused_where_it_must_be(folder, capsys):
    """A fin triangle on an edge of the bar: three triangles on one edge. gmsh (and the
    LB eigensolver, ``fem-lb eigs``) refuse it in one line; ``auto`` takes fTetWild."""
    p, t = bar_arrays()
    a, b, c = t[0]
    out = np.cross(p[b] - p[a], p[c] - p[a])
    q = np.vstack([p, 0.5 * (p[a] + p[b]) + 0.5 * out / np.linalg.norm(out)])
    tri = np.vstack([t, [[a, b, len(p)]]])
    _, rep = diagnose_surface(q, tri)
    assert rep.non_manifold_edges == 1 and not rep.manifold
    with pytest.raises(MeshError, match=r"fin.obj: mesher = 'gmsh' needs .*1 non-manifold edges"):
        tetrahedralize(q, tri, mesher="gmsh", name="fin.obj")
    path = write_obj(folder / "fin.obj", q, tri)
    assert main(["eigs", str(path), "-k", "4"]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "fin.obj: non-manifold edge" in err[0], err


def test_components_disjoint_overlapping_touching(folder):
    p, t = bar_arrays()
    two = np.vstack([t, t + len(p)])
    _, apart = diagnose_surface(np.vstack([p, p + [0.0, 3.0, 0.0]]), two)
    assert apart.components == 2 and apart.disjoint and apart.clean
    res = tetrahedralize(np.vstack([p, p + [0.0, 3.0, 0.0]]), two)
    assert res.report.mesher == "gmsh" and res.report.components == 2
    assert abs(res.report.volume - 4.0) < 1e-12
    # overlapping by 1 x 0.8 x 0.9: fTetWild meshes the union (volume 4 - 0.72)
    q = np.vstack([p, p + [1.0, 0.2, 0.1]])
    _, over = diagnose_surface(q, two)
    assert over.overlapping == [(0, 1)] and not over.clean
    res = cached_tetrahedralize(q, two, quality="fast", comm=COMM, cache_dir=folder / "c")
    assert res.report.mesher == "tetwild" and res.report.components == 1
    assert abs(res.report.volume - 3.28) < 0.03
    # touching at a corner: the shared vertex is non-manifold, gmsh refuses
    corner = np.argmin(p.sum(1))
    r = np.vstack([p, p - p[corner] + p[np.argmax(p.sum(1))]])
    _, touch = diagnose_surface(r, two)
    assert touch.touching == [(0, 1)] and touch.non_manifold_vertices == 1
    with pytest.raises(MeshError, match="touching component pairs"):
        tetrahedralize(r, two, mesher="gmsh")
    # nested: a small bar inside: a shell with an inner part (fTetWild's winding number)
    _, nest = diagnose_surface(np.vstack([p, 0.25 * p + [0.5, 0.0, 0.0]]), two)
    assert nest.nested == [(1, 0)]


def test_genus_from_the_euler_characteristic():
    m = torus(R=1.0, r=0.4, h=0.25)
    pts, tri = np.asarray(m.points), m.cells_dict["triangle"]
    res = tetrahedralize(pts, tri)
    assert res.report.genus == [1] and res.report.mesher == "gmsh"
    assert abs(res.report.volume / (2 * math.pi**2 * 0.4**2) - 1.0) < 0.05
    assert res.report.min_dihedral_deg > 5.0


def test_a_body_of_disjoint_parts_simulates_every_part(folder):
    """Two bars apart in one OBJ: one zero mode each; the example of the object's own
    mesh at rest keeps both at rest, and a pose file twisting each part by 60 degrees
    twists both alike (m = 16: 8 modes per part; with m = 8 neither part has a torsion
    mode and neither twists)."""
    p, t = bar_arrays(2.0, 1.0, 0.4)
    two = np.vstack([p, p + [3.0, 0.0, 0.0]])
    write_obj(folder / "two.obj", two, np.vstack([t, t + len(p)]))
    base = (
        '[object]\nmesh = "two.obj"\n[material]\nE = 1.0e5\n[shape_space]\nm = 16\nalpha = 10.0\n'
        "[time]\nh = 0.02\nsteps = 20\n[[dirichlet]]\n"
        "region = { box = [[-0.01, -1.0, -1.0], [0.01, 1.0, 1.0]] }\n"
        "[[dirichlet]]\nregion = { box = [[2.99, -1.0, -1.0], [3.01, 1.0, 1.0]] }\n"
    )
    rest = base + '[[examples]]\nmesh = "two.obj"\n'
    sim = Simulation(scene_from(rest, folder), COMM, cache_dir=folder / "cache")
    assert sim.spectrum.components == 2 and sim.object_mesh.report.components == 2
    for _ in range(5):
        sim.step()
    assert np.abs(sim.displacement()).max() < 1e-8
    twist = base + '[[examples]]\nmesh = "two.obj"\npose = "two_twisted.obj"\n'
    posed = two.copy()
    gen, turn = MeshSource(generator="cuboid_bar"), Deform("twist", 60.0, "x")
    for x0 in (0.0, 3.0):  # each part twisted by 60 degrees about its own axis
        part = (two[:, 0] > x0 - 0.1) & (two[:, 0] < x0 + 2.1)
        posed[part] = deformed(two[part] - [x0, 0, 0], turn, gen, 2.0) + [x0, 0, 0]
    write_obj(folder / "two_twisted.obj", posed, np.vstack([t, t + len(p)]))
    sim = Simulation(scene_from(twist, folder), COMM, cache_dir=folder / "cache")
    for _ in range(sim.scene.time.n_steps):
        sim.step()
    angles = []
    for x0 in (0.0, 3.0):
        end = np.flatnonzero(np.abs(sim.points[:, 0] - (x0 + 2.0)) < 1e-9)
        angles.append(twist_angle(sim.points, sim.positions(), end))
    assert 20.0 < angles[0] < 65.0 and abs(angles[0] - angles[1]) < 1.0, angles


def test_unusable_input_is_refused_in_one_line(folder, capsys):
    p, t = bar_arrays()
    nan = p.copy()
    nan[3] = np.nan
    path = write_obj(folder / "nan.obj", nan, t)
    assert main(["mesh", str(path), str(folder / "nan.msh")]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nan.obj: point 3 has a non-finite coordinate" in err[0], err
    assert not (folder / "nan.msh").exists()
    with pytest.raises(MeshError, match="sheet: no triangle with a nonzero area"):
        diagnose_surface(np.zeros((3, 3)), np.array([[0, 1, 2]]), name="sheet")


# ---------------------------------------------------------------------------------------
# the cache, fem-lb mesh
# ---------------------------------------------------------------------------------------
def test_tet_cache_hit_miss_and_corrupt_entry(folder):
    cache = folder / "tet_cache_test"
    p, t = bar_arrays(h=0.6)
    first = cached_tetrahedralize(p, t, cache_dir=cache, comm=COMM)
    assert not first.report.cached
    COMM.barrier()
    files = sorted(cache.glob("tets-*.npz"))
    assert len(files) == 1
    again = cached_tetrahedralize(p, t, cache_dir=cache, comm=COMM)
    assert again.report.cached and again.report.mesher == "gmsh"
    np.testing.assert_array_equal(again.tets, first.tets)
    np.testing.assert_array_equal(again.points, first.points)
    other = cached_tetrahedralize(p, t, h=0.3, cache_dir=cache, comm=COMM)  # a miss
    assert not other.report.cached and other.report.tets > first.report.tets
    COMM.barrier()
    assert len(list(cache.glob("tets-*.npz"))) == 2
    if COMM.rank == 0:
        files[0].write_bytes(b"not a zip file")
    COMM.barrier()
    redo = cached_tetrahedralize(p, t, cache_dir=cache, comm=COMM)  # corrupt: a miss
    assert not redo.report.cached
    np.testing.assert_array_equal(redo.tets, first.tets)
    COMM.barrier()
    assert not list(cache.glob(".tets-*"))  # no temporary file left


def test_fem_lb_mesh_reports(folder, capsys):
    m = torus(R=1.0, r=0.4, h=0.3)
    path = write_obj(folder / "torus.obj", m.points, m.cells_dict["triangle"])
    js, out = folder / "torus.json", folder / "torus.msh"
    args = ["mesh", str(path), str(out), "--h", "0.2", "--json", str(js), "--no-cache"]
    assert main(args) == 0
    COMM.barrier()
    data = json.loads(js.read_text())
    tets = meshio.read(out)
    assert data["genus"] == [1] and data["components"] == 1 and data["mesher"] == "gmsh"
    assert len(tets.cells_dict["tetra"]) == data["tets"]
    p = m.points[m.cells_dict["triangle"]]  # the volume the surface encloses (gmsh keeps it)
    enclosed = np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum() / 6.0
    assert abs(data["volume"] / enclosed - 1.0) < 1e-9
    assert abs(enclosed / (2 * math.pi**2 * 0.16) - 1.0) < 0.1
    assert 0.0 < data["min_dihedral_deg"] < 70.6 and data["seconds"] > 0.0
    capsys.readouterr()
    assert main(["mesh", str(path), str(out), "--no-cache"]) == 0
    lines = capsys.readouterr().out.splitlines()
    if COMM.rank == 0:
        keys = [line.split(":")[0] for line in lines]
        assert {"volume", "components", "genus", "min dihedral angle", "time"} <= set(keys)


# ---------------------------------------------------------------------------------------
# posed examples, output for artists
# ---------------------------------------------------------------------------------------
def test_deform_on_a_mesh_source_is_the_generator_s_in_the_bounding_box_frame():
    p, _ = bar_arrays(4.0, 1.0, 0.5)
    shift = np.array([1.0, 2.0, -3.0])
    gen, mesh = MeshSource(generator="cuboid_bar"), MeshSource(path=Path("bar.obj"))
    for d in (
        Deform("twist", 90.0, "x"),
        Deform("bend", 45.0, "z"),
        Deform("twist_bend", 30.0, "y", bend=20.0),
        Deform("s_shape", 40.0, "z"),
        Deform("wave", 20.0, "y"),
    ):
        np.testing.assert_allclose(
            deformed(p + shift, d, mesh, None), deformed(p, d, gen, 4.0) + shift, atol=1e-12
        )
    # s_shape: the axis keeps its length, turns by 40 degrees and back (end parallel to x)
    axis = np.column_stack([np.linspace(0, 4, 401), np.zeros(401), np.zeros(401)])
    for kind, angle in (("s_shape", 40.0), ("wave", 20.0)):
        c = Deform(kind, angle, "z").apply(axis, 4.0)
        seg = np.diff(c, axis=0)
        assert abs(np.linalg.norm(seg, axis=1).sum() - 4.0) < 1e-4
        tangent = np.degrees(np.arctan2(seg[:, 1], seg[:, 0]))
        assert abs(tangent.max() - angle) < 0.5 and abs(tangent[-1]) < 0.5
    # the first half of the s is a bend of a bar twice as long, by twice the angle
    s = Deform("s_shape", 20.0, "z").apply(axis, 4.0)
    bend = Deform("bend", 40.0, "z").apply(axis[:201], 4.0)
    np.testing.assert_allclose(s[:201], bend, atol=1e-5)
    assert np.all(s[:, 1] >= -1e-12) and s[-1, 1] > 0.0


def test_a_pose_file_must_have_the_mesh_s_vertices_and_triangles(folder):
    p, t = bar_arrays()
    rest = write_obj(folder / "rest.obj", p, t)
    twisted = Deform("twist", 30.0, "x").apply(p, 2.0)
    good = write_obj(folder / "posed.obj", twisted, t)
    base = read_surface(rest)
    src = MeshSource(path=rest, pose=good)
    np.testing.assert_allclose(read_pose(src, base, "s.toml"), twisted[base.input_index])
    fewer = write_obj(folder / "fewer.obj", np.vstack([twisted, [[0, 0, 0]]]), t)
    msg = rf"s.toml: pose .*fewer.obj has {len(p) + 1} vertices, mesh .*rest.obj has {len(p)}"
    with pytest.raises(ValueError, match=msg):
        read_pose(MeshSource(path=rest, pose=fewer), base, "s.toml")
    perm = np.random.default_rng(1).permutation(len(p))
    inv = np.argsort(perm)
    shuffled = write_obj(folder / "shuffled.obj", twisted[perm], inv[t])
    with pytest.raises(ValueError, match="does not have the triangles .* re-ordered vertex list"):
        read_pose(MeshSource(path=rest, pose=shuffled), base, "s.toml")
    # the scene refuses a pose without a mesh, or with a deform
    for text, msg in (
        ('[object]\nmesh = "rest.obj"\n[[examples]]\ngenerator = "cuboid_bar"\n'
         'pose = "posed.obj"\n', "'pose' needs a 'mesh'"),
        ('[object]\nmesh = "rest.obj"\n[[examples]]\nmesh = "rest.obj"\npose = "posed.obj"\n'
         'deform = {type = "twist", angle = 3}\n', "either 'pose'"),
        ('[object]\ngenerator = "cuboid_bar"\ntet_h = 0.1\n', "tet_h need a surface 'mesh'"),
    ):  # fmt: skip
        with pytest.raises(SceneError, match=msg):
            scene_from(text, folder)
    ok = scene_from(
        '[object]\nmesh = "rest.obj"\ntet_h = 0.2\nmesher = "tetwild"\n'
        '[[examples]]\nmesh = "rest.obj"\npose = "posed.obj"\n'
        '[[examples]]\nmesh = "rest.obj"\ndeform = {type = "wave", angle = 10, axis = "z"}\n',
        folder,
    )
    assert ok.object.tet_h == 0.2 and ok.object.mesher == "tetwild"
    assert ok.examples[0].source.pose == good.resolve()
    assert ok.examples[1].source.deform == Deform("wave", 10.0, "z")


def test_output_surface_sequence_in_the_input_vertex_order(folder):
    """An OBJ with an unused vertex first and duplicated corners (some used by triangles):
    every output frame writes all of its vertices in its order and its triangles; each
    used vertex follows the body (its rest position at step 0, the body's position at the
    end), unused ones stay at rest."""
    p, t = bar_arrays(2.0, 1.0, 0.5)
    pts = np.vstack([[[7.0, 7.0, 7.0]], p, p[:5]])  # vertex 0 unused, last 5 duplicates
    tri = t + 1
    dup = np.flatnonzero(np.isin(tri[:, 0], np.arange(1, 6)))[:3]
    tri[dup, 0] = len(p) + tri[dup, 0]  # some triangles use the duplicates
    write_obj(folder / "messy.obj", pts, tri)
    text = (
        '[object]\nmesh = "messy.obj"\n[material]\nE = 1.0e5\n'
        "[time]\nh = 0.02\nsteps = 8\n[gravity]\n"
        "[[dirichlet]]\nregion = { box = [[-0.01, -1.0, -1.0], [0.01, 1.0, 1.0]] }\n"
        "[output]\nevery = 4\npng = false\n"
    )
    out = folder / "run"
    sim = Simulation(scene_from(text, folder), COMM, cache_dir=folder / "cache")
    summary = sim.run(out_dir=out)
    COMM.barrier()
    frames = [out / SURFACE_PATTERN.format(k) for k in (0, 4, 8)]
    assert all(str(f) in summary.files for f in frames)
    first, last = meshio.read(frames[0]), meshio.read(frames[-1])
    for m in (first, last):
        assert m.points.shape == pts.shape
        np.testing.assert_array_equal(m.cells_dict["triangle"], tri)
    np.testing.assert_allclose(first.points, pts, atol=1e-6)
    obj = read_object(sim.scene.object, COMM, folder / "cache")
    x = sim.positions()
    used = np.unique(tri)
    unused = np.setdiff1d(np.arange(len(pts)), used)
    assert 0 in unused and len(unused) > 1  # vertex 0 and the duplicates no triangle uses
    near = [int(np.argmin(np.linalg.norm(obj.points - v, axis=1))) for v in pts[used]]
    np.testing.assert_allclose(last.points[used], x[near], atol=1e-6)  # gmsh: tet vertices
    np.testing.assert_allclose(last.points[unused], pts[unused])  # unused vertices stay
    assert last.points[used, 2].min() < pts[used, 2].min() - 1e-4  # it sagged under gravity
