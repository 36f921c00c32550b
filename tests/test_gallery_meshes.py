"""The gallery's stand-in generators: closed, consistently oriented manifold surfaces of the
expected genus, tet meshes of positive volume equal to the enclosed volume, named parts.

Every generator is meshed coarsely, once as a surface and once as a tet mesh (the fused OCC
solid is cached per shape, so the two calls share one boolean).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from fem_lb import meshes as M
from fem_lb.geometry.simplices import tet_volumes

#: generator -> (coarse keywords, genus, exact volume or None)
CASES = {
    "round_stool": ({"h": 0.08}, 0, None),
    "square_stool": ({"h": 0.08, "leg_bend": 35.0}, 0, None),
    "cross": ({"h": 0.15}, 0, M.cross_volume()),
    "gummy_bear": ({"h": 0.07}, 0, None),
    "teddy": ({"h": 0.07, "arms_up": 80.0, "head_down": 30.0}, 0, None),
    "gorilla": ({"h": 0.09}, 0, None),
    "armadillo": ({"h": 0.08, "arm_raise": 40.0}, 0, None),
    "sports_car": ({"h": 0.12}, 0, None),
    "car_body": ({"h": 0.12}, 0, None),
    "toy_plane": ({"h": 0.08}, 0, None),
    "bird": ({"h": 0.08, "flap": 30.0}, 0, None),
    "fish": ({"h": 0.07, "bend": 60.0}, 0, None),
    "letter_e": ({"h": 0.1}, 0, 0.3 * (0.2 * 1.0 + 2 * 0.6 * 0.2 + 0.48 * 0.2)),
    "letter_g": ({"h": 0.1}, 0, None),
    "digit_2": ({"h": 0.1}, 0, None),
    "digit_0": ({"h": 0.1}, 1, 0.3 * np.pi * (0.4 * 0.5 - 0.2 * 0.3)),
    "digit_1": ({"h": 0.1}, 0, None),
    "digit_4": ({"h": 0.1}, 1, None),
    "torus_hoop": ({"h": 0.06}, 1, 2 * np.pi**2 * 1.0 * 0.1**2),
    "plate": ({"h": 0.2}, 0, 2.0 * 1.0 * 0.1),
}


def test_every_gallery_generator_is_tested():
    assert set(CASES) == set(M.GALLERY_GENERATORS)
    assert {g: M.LETTER_GENUS[g] for g in "E G 2 0 1 4".split()} == {
        "E": 0, "G": 0, "2": 0, "0": 1, "1": 0, "4": 1}  # fmt: skip


def edges(tri: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Directed edges and the undirected edges with their triangle counts."""
    d = np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])
    und, count = np.unique(np.sort(d, axis=1), axis=0, return_counts=True)
    return d, und, count


def n_components(tri: np.ndarray) -> int:
    d, _, _ = edges(tri)
    n = int(tri.max()) + 1
    g = coo_matrix((np.ones(len(d)), (d[:, 0], d[:, 1])), shape=(n, n))
    return int(connected_components(g, directed=False)[0])


def enclosed_volume(points: np.ndarray, tri: np.ndarray) -> float:
    """Divergence theorem: sum of signed tetrahedra (origin, triangle)."""
    x = points[tri]
    return float(np.einsum("ij,ij->i", np.cross(x[:, 0], x[:, 1]), x[:, 2]).sum() / 6.0)


@pytest.mark.parametrize("name", sorted(CASES))
def test_generator_closed_manifold_genus_volume(name):
    kw, genus, exact = CASES[name]
    fn = M.GALLERY_GENERATORS[name]
    surf = fn(**kw)
    tet = fn(**kw, volume=True)
    tri = surf.cells[0].data
    assert surf.cells[0].type == "triangle" and tet.cells[0].type == "tetra"
    directed, und, count = edges(tri)
    # closed 2-manifold: every edge in exactly two triangles; consistently oriented: every
    # directed edge once (its neighbour traverses it the other way)
    assert np.all(count == 2)
    assert len(np.unique(directed, axis=0)) == len(directed)
    assert n_components(tri) == 1
    nv = len(np.unique(tri))
    assert nv == len(surf.points)
    assert nv - len(und) + len(tri) == 2 - 2 * genus
    vol_surf = enclosed_volume(surf.points, tri)
    vols = tet_volumes(tet.points, tet.cells[0].data)
    assert vols.min() > 0 and vol_surf > 0  # positive tets, outward normals
    assert vols.sum() == pytest.approx(vol_surf, rel=1e-9)
    # same shape and size: the surface is the tet mesh's boundary, its points first
    np.testing.assert_allclose(tet.points[:nv], surf.points, atol=1e-12)
    bnd = M.boundary_faces(tet.cells[0].data)
    assert len(bnd) == len(tri) and enclosed_volume(tet.points, bnd) == pytest.approx(vol_surf)
    if exact is not None:  # faceted curved surfaces lose a little volume
        assert vol_surf == pytest.approx(exact, rel=0.08 if name == "torus_hoop" else 0.02)


@pytest.mark.parametrize(
    ("name", "kw", "parts"),
    [
        ("round_stool", {"h": 0.08}, M.STOOL_PARTS),
        ("cross", {"h": 0.15}, M.CROSS_PARTS),
        ("teddy", {"h": 0.07, "arms_up": 80.0, "head_down": 30.0}, M.BEAR_PARTS),
        ("sports_car", {"h": 0.12}, M.CAR_PARTS),
        ("digit_4", {"h": 0.1}, M.LETTER_PARTS),
    ],
)
def test_parts_partition_the_points(name, kw, parts):
    mesh = M.GALLERY_GENERATORS[name](**kw)
    got = M.part_vertices(mesh)
    assert tuple(got) == parts
    idx = np.concatenate(list(got.values()))
    assert np.array_equal(np.sort(idx), np.arange(len(mesh.points)))  # each point in one part
    assert all(len(v) > 0 for v in got.values())


def test_part_geometry():
    """Parts sit where their names say (hand-checked coordinates of the default shapes)."""
    stool = M.round_stool(h=0.08)
    p = M.part_vertices(stool)
    assert stool.points[p["seat"], 2].min() == pytest.approx(0.8)
    for k, (sx, sy) in enumerate([(1, 1), (-1, 1), (-1, -1), (1, -1)]):
        leg = stool.points[p[f"leg{k}"]]
        assert np.all(leg[:, 0] * sx > 0) and np.all(leg[:, 1] * sy > 0)
        assert leg[:, 2].min() == pytest.approx(0.0)
    cross = M.cross(h=0.15)
    c = M.part_vertices(cross)
    assert cross.points[c["left"], 0].max() < -0.2 < 0.2 < cross.points[c["right"], 0].min()
    car = M.sports_car(h=0.12)
    body = car.points[M.part_vertices(car)["body"]]
    assert body[:, 2].min() == pytest.approx(0.16)  # the wheels reach the ground, not the body
    assert car.points[:, 2].min() == pytest.approx(0.0, abs=1e-9)


def test_poses_move_the_right_parts():
    """A posed example is a new solid: bent stool legs splay out, raised arms go up."""
    straight = M.square_stool(h=0.08)
    bent = M.square_stool(h=0.08, leg_bend=40.0)
    # arc bend of the legs (length L = 0.8 kept, radius R = L / t): the foot of a leg's axis
    # moves out by R (1 - cos t), the inner corner (offset -w / sqrt 2) ends lowest
    t = np.radians(40.0)
    radius = 0.8 / t
    feet0 = straight.points[straight.points[:, 2] < 1e-9]
    feet1 = bent.points[bent.points[:, 2] < 0.15]
    assert np.hypot(*feet0[:, :2].T).max() == pytest.approx(0.32 + 0.05 * np.sqrt(2))
    assert np.hypot(*feet1[:, :2].T).mean() == pytest.approx(0.32 + radius * (1 - np.cos(t)),
                                                            abs=0.05)  # fmt: skip
    low = 0.8 - (radius + 0.1 / np.sqrt(2)) * np.sin(t)
    assert bent.points[:, 2].min() == pytest.approx(low, abs=1e-9)
    down = M.teddy(h=0.07)
    up = M.teddy(h=0.07, arms_up=80.0)
    arm_down = down.points[M.part_vertices(down)["left_arm"], 2].max()
    arm_up = up.points[M.part_vertices(up)["left_arm"], 2].max()
    assert arm_up > arm_down + 0.15


def test_bad_parameters_raise_one_line():
    with pytest.raises(ValueError, match="glyph"):
        M.letter("Q")
    with pytest.raises(ValueError, match="leg_bend"):
        M.square_stool(leg_bend=-5.0)
    with pytest.raises(ValueError, match="tube"):
        M.torus_hoop(radius=0.1, tube=0.2)
