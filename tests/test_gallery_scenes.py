"""The gallery's scenes (paper Figs. 1, 8-11, 15) run at reduced resolution and show what
their figure shows.

Each scene is read as shipped, coarsened like ``tests/test_scenes.py`` (which skips these),
run for enough steps to see its effect and checked twice: the checks every scene meets
(:func:`test_scenes.check_run`) and one measured quantity of its figure. Collective.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from mpi4py import MPI
from test_scenes import GALLERY_TESTED, check_run, reduced

from fem_lb import meshes as M
from fem_lb.scene import Deform, MeshSource, SceneError, parse_scene
from fem_lb.simulation import Simulation
from fem_lb.simulation.mesh_sources import deformed

SCENES = Path(__file__).parents[1] / "scenes"
#: Time step of the runs below: twice the scenes' 0.005 s (backward Euler; the checks hold).
DT = 0.01


def steps_to(t: float) -> int:
    """Steps of :data:`DT` to time ``t``."""
    return int(round(t / DT))


def run(name: str, steps: int, every: int = 0, dt: float | None = None, watch=None,
        shape_space: dict | None = None, max_move: float = 0.8):  # fmt: skip
    """Run the coarsened scene ``name`` for ``steps`` steps (of ``dt``, default the scene's;
    ``shape_space``: keys overriding the scene's); return the simulation, its rest
    positions and the positions after every ``every`` steps (``{step: positions}``);
    ``watch(positions)`` is called after every step; ``max_move``: the bound on any vertex's
    travel over the body's size (:func:`test_scenes.check_run`)."""
    path = SCENES / f"{name}.toml"
    data = reduced(path, steps)
    if dt is not None:
        data["time"]["h"] = dt
    data.setdefault("shape_space", {}).update(shape_space or {})
    sim = Simulation(parse_scene(data, path), MPI.COMM_WORLD, cache_dir=False,
                     progress=False)  # fmt: skip
    x0 = sim.positions().copy()
    seen = {}
    for k in range(1, steps + 1):
        sim.step()
        if every and k % every == 0:
            seen[k] = sim.positions().copy()
        if watch is not None:
            watch(sim.positions())
    check_run(sim, x0, steps, max_move=max_move)  # 0.8: a raised arm travels most of the height
    return sim, x0, seen


def mean_move(x0: np.ndarray, x: np.ndarray, sel: np.ndarray) -> np.ndarray:
    """Mean displacement of the selected vertices."""
    assert sel.sum() >= 3
    return (x - x0)[sel].mean(axis=0)


def hands(x0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The bears' left (+x) and right hands, the drag boxes of the scenes."""
    return (x0[:, 0] > 0.3) & (x0[:, 2] < 0.56), (x0[:, 0] < -0.3) & (x0[:, 2] < 0.56)


def test_non_bar_generator_is_deformed_in_its_bounding_box():
    """The twisted car example (fig10_car_twisted): a generator other than a bar is twisted
    about its bounding box's x axis: x and the distance from that axis are kept, the end at
    the largest x turns by the whole angle, the end at the smallest x stays."""
    p = M.sports_car(h=0.3).points
    src = MeshSource(generator="sports_car", deform=Deform("twist", angle=45.0, axis="x"))
    q = deformed(p, src.deform, src, None)
    lo, hi = p.min(axis=0), p.max(axis=0)
    c = 0.5 * (lo + hi)
    np.testing.assert_allclose(q[:, 0], p[:, 0], atol=1e-12)
    r = np.hypot(*(p[:, 1:] - c[1:]).T)
    np.testing.assert_allclose(np.hypot(*(q[:, 1:] - c[1:]).T), r, atol=1e-12)
    phi = np.arctan2(*(q[:, [2, 1]] - c[[2, 1]]).T) - np.arctan2(*(p[:, [2, 1]] - c[[2, 1]]).T)
    phi = (phi + np.pi) % (2 * np.pi) - np.pi
    far = (r > 0.05) & (p[:, 0] > hi[0] - 1e-9)
    near = (r > 0.05) & (p[:, 0] < lo[0] + 1e-9)
    assert far.any() and near.any()
    np.testing.assert_allclose(phi[far], np.radians(45.0), atol=1e-9)
    np.testing.assert_allclose(phi[near], 0.0, atol=1e-9)


def test_every_gallery_scene_is_here():
    assert all((SCENES / f"{n}.toml").is_file() for n in GALLERY_TESTED)


def test_fig08_gummy_bear_follows_each_drag():
    """Dragging the head forward gives the head-down example the weight and moves the head
    forward; dragging the hands up then gives it to the arms-up example and lifts both."""
    mid, end = steps_to(0.38), steps_to(1.3)  # in the head drag; after the hands' drag
    sim, x0, seen = run("fig08_gummy_bear", end, every=1, dt=DT)
    w = {r.step: r.weights for r in sim.records}  # rest, arms up, head down
    head = x0[:, 2] > 0.75
    assert w[mid][2] > 0.5 > w[mid][1]
    assert mean_move(x0, seen[mid], head)[1] < -0.1  # forward is -y
    assert w[end][1] > 0.5 > w[end][2]
    left, right = hands(x0)
    assert mean_move(x0, seen[end], left)[2] > 0.05
    assert mean_move(x0, seen[end], right)[2] > 0.05


def test_fig09_teddy_local_regions_move_independently():
    """Local regions: the dragged left half takes the arms-up example, the right half keeps
    the rest pose (weight 1) and its hand stays; global examples lift the right hand too."""
    rise = {}
    for kind in ("local", "global"):
        sim, x0, _ = run(f"fig09_teddy_{kind}", steps_to(0.5), dt=DT)
        left, right = hands(x0)
        x = sim.positions()
        rise[kind] = (mean_move(x0, x, left)[2], mean_move(x0, x, right)[2])
        w = sim.records[-1].weights
        if kind == "local":  # left: rest, arms up; right: rest, arms up
            assert w[1] > 0.2 and w[2] == pytest.approx(1.0, abs=1e-9)
        else:  # rest, arms up, head down
            assert w[1] > 0.1
    for kind, (lh, _) in rise.items():
        assert lh > 0.05, kind
    assert abs(rise["local"][1]) < 0.1 * rise["local"][0]
    assert rise["global"][1] > 0.1 * rise["global"][0]
    assert rise["global"][1] > 3.0 * abs(rise["local"][1])


def _part_shift(generator, part: str, axis: int, **pose) -> float:
    """Mean shift along ``axis`` of a generated creature's part from rest to ``pose``."""
    rest, posed = generator(h=0.12), generator(h=0.12, **pose)
    a = rest.points[M.part_vertices(rest)[part], axis].mean()
    return float(posed.points[M.part_vertices(posed)[part], axis].mean() - a)


POSE = {"arm_raise": 60.0, "leg_spread": 20.0}


def test_fig01_gorilla_arms_rise_like_the_example():
    """The free gorilla falls to the ground and squats; relative to its centre of mass its
    hands rise the way the example's arms go (sign from the generator): the left by more than
    10 cm, both by 5 cm on average (measured .19 / .01: with these box correspondences the
    body leans to one side). The legs are not checked: only the left one spreads."""
    sim, x0, _ = run("fig01_gorilla", steps_to(0.5), dt=DT)
    x = sim.positions()
    up = np.sign(_part_shift(M.gorilla, "left_arm", 2, **POSE))
    assert up == np.sign(_part_shift(M.gorilla, "right_arm", 2, **POSE)) == 1.0
    centre = mean_move(x0, x, np.ones(len(x0), dtype=bool))[2]
    assert centre < -0.1  # it fell
    rise = [mean_move(x0, x, side * x0[:, 0] > 0.42)[2] - centre for side in (1.0, -1.0)]
    assert rise[0] * up > 0.1 and np.mean(rise) * up > 0.05, rise


def test_fig15_armadillo_three_eigenfunctions_spread_the_legs():
    """With three eigenfunctions the free armadillo's feet spread the example's way
    (> 1.5 cm each, relative to its centre of mass) after it lands."""
    sim, x0, _ = run("fig15_armadillo", steps_to(0.4), dt=DT)
    assert sim.basis.m == 3
    x = sim.positions()
    feet = x0[:, 2] < 0.15
    centre = mean_move(x0, x, np.ones(len(x0), dtype=bool))[0]
    spread = []
    for side, leg in ((1.0, "left_leg"), (-1.0, "right_leg")):
        sign = np.sign(_part_shift(M.armadillo, leg, 0, **POSE))
        assert sign == side
        spread.append((mean_move(x0, x, feet & (side * x0[:, 0] > 0.03))[0] - centre) * sign)
    assert min(spread) > 0.015, spread


@pytest.fixture(scope="module", params=["no_example", "arc", "wave", "twisted"])
def car(request):
    """``(kind, simulation, rest positions)`` of a Fig. 10 car run to the wall and past."""
    # the scene's 0.005 s steps: at 0.01 s the twisted car ends 0.038 m in the wall (> 0.033)
    sim, x0, _ = run(f"fig10_car_{request.param}", 130)
    return request.param, sim, x0


def test_fig10_car_is_stopped_by_the_wall(car):
    """The car reaches the wall and is stopped there: no vertex beyond it by more than the
    penalty's estimate 3 E eps / kappa (eps = the drive's advance past contact over the
    car's length), while the driven rear keeps advancing."""
    _, sim, x0 = car
    wall = sim.scene.walls[0]
    drive = sim.scene.dirichlet[0]
    n = np.asarray(wall.normal) / np.linalg.norm(wall.normal)
    x = sim.positions()
    gap = float((x0 @ n).min() - wall.offset)  # 0.3: the nose's distance at rest
    advance = -drive.velocity[0] * sim.t - gap  # how far the rear went past contact
    assert advance > 0.15
    length = float(np.ptp(x0[:, 0]))
    estimate = 3.0 * sim.scene.material.E * (advance / length) / wall.kappa
    depth = wall.offset - float((x @ n).min())
    assert -0.01 < depth < estimate  # touching, not through
    assert float(np.ptp(x[:, 0])) < length - 0.5 * advance  # crushed, not passed through


def torus_distance(x: np.ndarray, torus) -> np.ndarray:
    """Signed distance of points to a solid torus at its t = 0 place (negative inside)."""
    a = np.asarray(torus.axis) / np.linalg.norm(torus.axis)
    q = x - torus.path.position(0.0)
    along = q @ a
    rho = np.linalg.norm(q - along[:, None] * a, axis=1)
    return np.hypot(rho - torus.major_radius, along) - torus.minor_radius




@pytest.fixture(scope="module")
def plane():
    """The Fig. 11 run, with the closest approach of any vertex to the hoop over it."""
    sc = parse_scene(reduced(SCENES / "fig11_plane.toml"), SCENES / "fig11_plane.toml")
    hoop = sc.tori[0]
    closest = [np.inf]

    def watch(x):
        closest[0] = min(closest[0], float(torus_distance(x, hoop).min()))

    # carried 1.7 m (0.83 of its span) at 1 m/s, and deformed on the way
    # 1.7 s: the wings through the hoop, then the switch
    sim, x0, _ = run("fig11_plane", steps_to(1.7), dt=DT, watch=watch, max_move=1.2)
    return sim, x0, closest[0]


def test_fig11_plane_switches_sets_at_the_trigger(plane):
    """The bird set is active until the centroid crosses x = -1.6, the fish set after."""
    sim, x0, _ = plane
    trig = sim.scene.triggers[0]
    assert len(sim.switches) == 1 and sim.switches[0][1] == "fish"
    k = sim.switches[0][0]
    sets = [r.example_set for r in sim.records]
    assert set(sets[:k]) == {"bird"} and set(sets[k:]) == {"fish"}
    # the trigger fired at the step where the centroid crossed: about t = 1.6 s at 1 m/s
    assert abs(k * sim.scene.time.h - abs(trig.crosses) / 1.0) < 0.1
    assert sim.centroid()[0] < trig.crosses


def test_fig11_plane_flies_through_the_hoop_without_touching_it(plane):
    """The nose and both wings start in front of the hoop (x above its plane) and end
    behind it, the wing tips reach past 0.8 of its opening at rest, and no vertex ever
    comes within the tube (closest approach above 0: no contact, no penetration)."""
    sim, x0, closest = plane
    hoop = sim.scene.tori[0]
    xh = hoop.path.position(0.0)[0]
    x = sim.positions()
    wings = np.abs(x0[:, 1]) > 0.3
    nose = x0[:, 0] < x0[:, 0].min() + 0.15
    for sel in (wings, nose):
        assert sel.sum() >= 3
        assert x0[sel, 0].min() > xh and x[sel, 0].max() < xh
    tips = np.abs(x0[:, 1]) > 0.9
    inner = hoop.major_radius - hoop.minor_radius
    assert np.hypot(x0[tips, 1], x0[tips, 2] - hoop.path.position(0.0)[2]).max() > 0.8 * inner
    assert closest > 0.0


def test_fig10_car_eigen_surface_is_the_body_part(car):
    """``[shape_space] parts = ["body"]``: the eigen-surface is the tet boundary's body part
    (every boundary vertex labelled body that a body triangle uses, no wheel vertex), its
    vertices at their tet-mesh positions, the eigenvectors on those vertices only; the whole
    car (wheels included) is simulated."""
    kind, sim, x0 = car
    assert sim.scene.shape_space.parts == ("body",)
    if kind == "no_example":
        assert sim.basis is None  # no examples: no shape space, the key has no effect
        return
    h = reduced(SCENES / f"fig10_car_{kind}.toml")["object"]["params"]["h"]
    tets = M.sports_car(h=h, volume=True)
    np.testing.assert_allclose(tets.points, sim.points, atol=1e-12)
    parts = M.part_vertices(tets)
    boundary = sim.body.surface
    bv = np.asarray(boundary.volume_vertices)
    is_body = np.isin(bv[boundary.corner_triangles], parts["body"]).all(axis=1)
    expected = np.unique(bv[boundary.corner_triangles[is_body]])
    surf = sim.basis.surface
    got = np.asarray(surf.volume_vertices)
    np.testing.assert_array_equal(np.sort(got), expected)
    assert not np.isin(got, np.concatenate([parts["front_wheels"], parts["rear_wheels"]])).any()
    assert 0 < surf.n_vertices < boundary.n_vertices
    np.testing.assert_allclose(surf.vertices, sim.points[got], atol=1e-12)
    assert sim.basis.eigenvectors.shape == (surf.n_vertices, sim.basis.m)
    # the wheels are simulated: they moved with the car
    wheels = parts["front_wheels"]
    assert sim.positions()[wheels, 0].mean() < x0[wheels, 0].mean() - 0.1


def _car_data(parts) -> dict:
    data = reduced(SCENES / "fig10_car_wave.toml", 1)
    data["shape_space"]["parts"] = parts
    return data


@pytest.mark.parametrize(
    "parts, message",
    [
        ([], "at least one part name"),
        (["body", "body"], "named twice"),
        ([3], "array of part names"),
        ("body", "expected an array"),
    ],
)
def test_shape_space_parts_key_is_checked(parts, message):
    with pytest.raises(SceneError, match=message) as err:
        parse_scene(_car_data(parts), SCENES / "fig10_car_wave.toml")
    assert "fig10_car_wave.toml" in str(err.value) and "\n" not in str(err.value)


def test_shape_space_unknown_part_names_the_file_and_the_parts():
    path = SCENES / "fig10_car_wave.toml"
    with pytest.raises(ValueError) as err:
        Simulation(parse_scene(_car_data(["roof"]), path), MPI.COMM_WORLD, cache_dir=False,
                   progress=False)  # fmt: skip
    msg = str(err.value)
    assert "\n" not in msg and str(path) in msg and "'roof'" in msg
    assert "body, front_wheels, rear_wheels" in msg


def test_fig05_cross_regions_take_the_example_in_turn():
    """Each local region takes the twisted example's weight while its own tip is twisted
    and the other two keep the rest pose: the left arm first, the right arm next, the
    vertical beam last (weights per region: rest, twisted). Cheap: coarse meshes, 8 local
    eigenfunctions instead of 14, steps of 0.02 s."""
    sim, _, _ = run("fig05_cross", 90, dt=0.02, shape_space={"m": 8})
    t = np.array([r.t for r in sim.records])
    twisted = np.array([np.asarray(r.weights).reshape(3, 2)[:, 1] for r in sim.records]).T
    for driven, (a, b) in enumerate(((0.3, 0.6), (0.9, 1.2), (1.5, 1.8))):  # left, right, top
        sel = (t > a + 1e-9) & (t < b + 1e-9)
        low = twisted[driven, sel].min()
        assert low > 0.1, driven
        for other in {0, 1, 2} - {driven}:  # measured: 0.42, 0.24, 0.23 against <= 0.018
            assert twisted[other, sel].max() < 0.25 * low, (driven, other)
