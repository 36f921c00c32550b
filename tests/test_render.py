"""Headless renders: every picture is a non-empty image with the object inside the frame,
signed fields are hot where positive and cold where negative, strips and GIFs hold every
frame.

Every rank renders its own files (rendering has no communication).
"""

from __future__ import annotations

import imageio.v2 as imageio
import numpy as np
import pytest
from mpi4py import MPI

from fem_lb import meshes as M
from fem_lb import render as R

MARGIN = 3  # pixels along every border that must stay background


@pytest.fixture
def out(tmp_path):
    d = tmp_path / f"rank{MPI.COMM_WORLD.rank}"
    d.mkdir()
    return d


@pytest.fixture(scope="module")
def bar():
    m = M.cuboid_bar(h=0.5)
    return m.points, m.cells[0].data


def foreground(img: np.ndarray) -> np.ndarray:
    """Pixels that differ from the background colour."""
    rgb = img[..., :3].astype(int)
    return np.abs(rgb - np.array(R.BACKGROUND)).sum(axis=-1) > 30


def assert_framed(img: np.ndarray, min_fraction: float = 0.02) -> None:
    """Object present (enough foreground pixels) and clear of the border."""
    fg = foreground(img)
    assert fg.mean() > min_fraction
    border = np.ones_like(fg)
    border[MARGIN:-MARGIN, MARGIN:-MARGIN] = False
    assert not fg[border].any()


def test_backend_is_pyvista():
    assert R.backend() == "pyvista"


def test_panel_grid_every_panel_framed(bar, out):
    pts, tri = bar
    fields = [pts[:, 0] - 2.0, pts[:, 1], pts[:, 2], np.ones(len(pts))]
    path = R.render_fields(pts, tri, fields, out / "f.png", ncols=2, panel_size=(200, 150))
    img = imageio.imread(path)
    assert img.shape[:2] == (300, 400)
    for r in range(2):
        for c in range(2):
            assert_framed(img[150 * r : 150 * (r + 1), 200 * c : 200 * (c + 1)])


def test_hot_positive_cold_negative(bar, out):
    """f = x - 2 seen from the front (x to the right): red on the right, blue on the left."""
    pts, tri = bar
    panel = R.Panel(pts, tri, pts[:, 0] - 2.0)
    img = imageio.imread(R.render_panels([panel], out / "x.png", elev=0.0, azim=-90.0))
    rgb = img[..., :3].astype(int)
    red = (rgb[..., 0] > rgb[..., 2] + 60) & foreground(img)
    blue = (rgb[..., 2] > rgb[..., 0] + 60) & foreground(img)
    cols = np.arange(img.shape[1])[None, :].repeat(img.shape[0], axis=0)
    assert red.sum() > 100 and blue.sum() > 100
    assert cols[red].mean() > img.shape[1] / 2 > cols[blue].mean()
    # symmetric limits: the field is odd about the bar's middle, so are the colour areas
    assert red.sum() == pytest.approx(blue.sum(), rel=0.2)


def test_gallery_shape_framed(out):
    m = M.digit_4(h=0.12)
    img = imageio.imread(R.render_panels([R.Panel(m.points, m.cells[0].data, title="4")],
                                         out / "g.png"))  # fmt: skip
    assert_framed(img)


def test_frame_strip_and_animation(bar, out):
    pts, tri = bar
    frames = [pts + np.array([0.0, 0.0, -0.3 * k]) * (pts[:, :1] / 4.0) for k in range(4)]
    strip = imageio.imread(R.render_frames(frames, tri, out / "s.png", times=[0, 1, 2, 3],
                                           rest=pts))  # fmt: skip
    w = strip.shape[1] // 4
    for k in range(4):
        assert_framed(strip[:, k * w : (k + 1) * w], min_fraction=0.01)
    gif = R.render_animation(frames, tri, out / "a.gif", rest=pts, size=(240, 180))
    images = imageio.mimread(gif)
    assert len(images) == 4
    for im in images:
        assert im.shape[:2] == (180, 240)
        assert_framed(im)
    # the bar sags: the foreground reaches lower in the last frame than in the first
    rows = [np.nonzero(foreground(im).any(axis=1))[0].max() for im in (images[0], images[-1])]
    assert rows[1] > rows[0]


def test_scene_strip_and_animation(out):
    """bench/gallery.py --scene: a scene's strip (6 frames) and GIF (every kept frame), each
    with the body inside the frame; rank 0 writes them (the run is collective)."""
    from fem_lb.bench.gallery import scene_pictures

    files = scene_pictures(out, ["bar_gravity"], MPI.COMM_WORLD, quick=True, gif_frames=4,
                           steps=8)  # fmt: skip
    if MPI.COMM_WORLD.rank:
        assert files == []
        return
    strip, gif = files
    assert strip.endswith("bar_gravity_frames.png") and gif.endswith("bar_gravity.gif")
    img = imageio.imread(strip)
    w = img.shape[1] // 6
    for k in range(6):
        assert_framed(img[:, k * w : (k + 1) * w], min_fraction=0.01)
    images = imageio.mimread(gif)
    assert len(images) == 4  # the start and 3 more
    for im in images:
        assert_framed(im)


def test_no_panels_raises(out):
    with pytest.raises(ValueError, match="no panels"):
        R.render_panels([], out / "e.png")


def test_obstacle_is_drawn_where_it_is(bar, out):
    """A red sphere obstacle beside the bar (seen from the front, x to the right): red pixels
    appear right of the bar's pixels, inside the frame; without it there are none."""
    pts, tri = bar
    right = float(pts[:, 0].max())
    centre = np.array([right + 1.5, 0.5, 0.5])
    ball = R.Obstacle(*R.sphere_mesh(centre, 0.6), color="#ff0000", opacity=1.0)

    def red(img):
        rgb = img[..., :3].astype(int)
        r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
        return (r > 120) & (g < 0.5 * r) & (b < 0.5 * r)

    kw = dict(elev=0.0, azim=-90.0)
    plain = imageio.imread(R.render_panels([R.Panel(pts, tri)], out / "p.png", **kw))
    img = imageio.imread(R.render_panels([R.Panel(pts, tri, obstacles=(ball,))], out / "o.png",
                                         **kw))  # fmt: skip
    assert not red(plain).any()
    assert_framed(img)
    cols = np.arange(img.shape[1])[None, :].repeat(img.shape[0], axis=0)
    r, g, b = (img[..., k].astype(int) for k in range(3))
    body = (r > 100) & (g > 0.6 * r) & (b < 0.8 * g)
    assert body.sum() > 1000  # the bar, surface colour
    assert red(img).sum() > 200
    assert cols[red(img)].min() > cols[body].max()  # the ball is right of the bar


def test_obstacle_meshes_are_where_the_scene_puts_them():
    """The gallery's obstacles of a scene at time t: the sphere centred on its path's point
    with its radius, the torus's tube at its minor radius from the core circle, the box's
    corners at its half-extents, the ground at its height, the wall on its plane."""
    from pathlib import Path

    from fem_lb.bench.gallery import scene_obstacles
    from fem_lb.scene import parse_scene

    data = {
        "object": {"generator": "cuboid_bar", "params": {"h": 0.5}},
        "time": {"h": 0.01, "steps": 1},
        "ground": {"height": -0.5},
        "walls": [{"normal": [1.0, 0.0, 0.0], "offset": -1.0}],
        "spheres": [{"radius": 0.3, "path": {"type": "linear", "start": [0, 0, 2],
                                              "velocity": [0, 0, -1]}}],
        "tori": [{"major_radius": 1.0, "minor_radius": 0.1, "axis": [1, 0, 0],
                  "path": {"type": "linear", "start": [2, 0, 0]}}],
        "boxes": [{"half_extents": [1.0, 0.5, 0.1], "path": {"type": "linear",
                                                              "start": [0, 0, 3]}}],
    }  # fmt: skip
    scene = parse_scene(data, Path("obstacles.toml"))
    ground, wall, ball, hoop, plate = scene_obstacles(scene, 0.5, np.zeros(3), np.ones(3))
    np.testing.assert_allclose(ground.points[:, 2], -0.5)
    np.testing.assert_allclose(wall.points[:, 0], -1.0)
    # the ground spans the body's extent and more
    assert ground.points[:, 0].min() < 0.0 and ground.points[:, 0].max() > 1.0
    np.testing.assert_allclose(np.linalg.norm(ball.points - [0, 0, 1.5], axis=1), 0.3)
    rho = np.hypot(hoop.points[:, 1], hoop.points[:, 2])
    np.testing.assert_allclose(np.hypot(rho - 1.0, hoop.points[:, 0] - 2.0), 0.1, atol=1e-12)
    np.testing.assert_allclose(np.abs(plate.points - [0, 0, 3]), [[1.0, 0.5, 0.1]] * 8)
    for o in (ground, wall, ball, hoop, plate):
        assert o.triangles.max() < len(o.points)
