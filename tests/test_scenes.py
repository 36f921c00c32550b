"""Every scene file under scenes/ is loaded and runs a few steps at reduced resolution.

The scenes are read as shipped; only their mesh sizes are coarsened (every generator's ``h``
raised to a coarse floor, no separate eigen-surface), their step count cut to
:data:`STEPS` and their output switched off. A gallery scene of
``tests/test_gallery_scenes.py`` is run there instead, for more steps, with the same checks
and one of what its figure shows. Collective (the simulation runs on ``COMM_WORLD``).
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest
from mpi4py import MPI

from fem_lb.scene import DEFORMS, parse_scene
from fem_lb.simulation import Simulation

SCENES = sorted((Path(__file__).parents[1] / "scenes").glob("*.toml"))
STEPS = 3
#: coarse mesh size per generator (the scene's own size where it is coarser)
COARSE_H = {"cuboid_bar": 0.5, "cylinder_bar": 0.4, "cross": 0.2, "round_stool": 0.1,
            "square_stool": 0.1, "sports_car": 0.25, "letter_e": 0.12, "letter_g": 0.12,
            "digit_0": 0.12, "gummy_bear": 0.1, "teddy": 0.1, "gorilla": 0.12,
            "armadillo": 0.12, "toy_plane": 0.1, "bird": 0.1, "fish": 0.1}  # fmt: skip
#: the scenes that tests/test_gallery_scenes.py runs (longer, with a check of their figure)
GALLERY_TESTED = {"fig01_gorilla", "fig05_cross", "fig08_gummy_bear", "fig09_teddy_global",
                  "fig09_teddy_local", "fig10_car_no_example", "fig10_car_arc",
                  "fig10_car_wave", "fig10_car_twisted", "fig11_plane",
                  "fig15_armadillo"}  # fmt: skip


def coarsen(source: dict) -> None:
    if "generator" in source:
        params = source.setdefault("params", {})
        floor = COARSE_H[source["generator"]]
        params["h"] = max(float(params.get("h", 0.0)), floor)
    source.pop("surface_h", None)
    if isinstance(source.get("rest"), dict):
        coarsen(source["rest"])


def reduced(path: Path, steps: int = STEPS) -> dict:
    """The scene of ``path`` coarsened, cut to ``steps`` and without output."""
    data = tomllib.loads(path.read_text())
    coarsen(data["object"])
    for ex in data.get("examples", []):
        coarsen(ex)
    dt = data.get("time", {}).get("h", 0.005)
    data["time"] = {"h": dt, "steps": steps}
    data["output"] = {"vtx": False, "png": False, "csv": False}
    return data


def check_run(sim: Simulation, x0: np.ndarray, steps: int, max_move: float = 0.5) -> None:
    """What every scene's run satisfies after ``steps`` steps from rest ``x0``: no vertex
    moved by more than ``max_move`` times the body's size, the ground and clamps hold."""
    rec = sim.records[-1]
    h = sim.scene.time.h
    assert sim.t == pytest.approx(steps * h)
    assert rec.step == steps and rec.t == pytest.approx(sim.t)
    x = sim.positions()
    assert np.all(np.isfinite(x))
    size = float(np.ptp(x0, axis=0).max())
    assert float(np.abs(x - x0).max()) < max_move * size  # bounded motion
    scene = sim.scene
    if scene.ground is not None:  # nothing sinks through the ground (penalty: a little)
        assert x[:, 2].min() > scene.ground.height - 0.02 * size
    for d in scene.dirichlet:  # the clamps hold: u = value + velocity t on their region
        if d.region.box is None:
            continue
        held = d.region.contains(x0)
        u = np.asarray(d.value) + np.asarray(d.velocity) * sim.t
        np.testing.assert_allclose(x[held] - x0[held], np.broadcast_to(u, x[held].shape),
                                   atol=1e-9)  # fmt: skip


def test_every_scene_is_listed():
    names = {p.stem for p in SCENES}
    assert len(SCENES) >= 22  # the twelve bar scenes and the gallery's
    assert {"fig05_cross", "fig06_bar_twist", "fig07_stool", "fig12_letter_G"} <= names
    assert set(COARSE_H) >= {
        tomllib.loads(p.read_text())["object"].get("generator", "cuboid_bar") for p in SCENES
    }
    assert GALLERY_TESTED <= names


@pytest.mark.parametrize("path", SCENES, ids=[p.stem for p in SCENES])
def test_scene_runs_a_few_steps(path):
    if path.stem in GALLERY_TESTED:
        pytest.skip("run by tests/test_gallery_scenes.py")
    data = reduced(path)
    kinds = {ex.get("deform", {}).get("type") for ex in data.get("examples", [])} - {None}
    if kinds - set(DEFORMS):  # the any-shape work (issue 9) adds s_shape and wave
        pytest.skip(f"needs the deformations {sorted(kinds - set(DEFORMS))}")
    sim = Simulation(parse_scene(data, path), MPI.COMM_WORLD, cache_dir=False, progress=False)
    x0 = sim.positions().copy()
    for _ in range(STEPS):
        sim.step()
    check_run(sim, x0, STEPS)


def test_linear_interpolation_key():
    """``interpolation = "linear"``: the target is the weighted blend (no target solve), the
    default ``"energy"`` solves Eq. 6 (iterations); same weights rule (Eq. 7) for both."""
    path = SCENES[0].parent / "fig04_linear.toml"
    recs = {}
    for kind in ("linear", "energy"):
        data = reduced(path)
        data["shape_space"]["interpolation"] = kind
        sim = Simulation(parse_scene(data, path), MPI.COMM_WORLD, cache_dir=False,
                         progress=False)  # fmt: skip
        assert sim.interpolator.linear == (kind == "linear")
        recs[kind] = sim.step()
    assert recs["linear"].interp_its == 0 < recs["energy"].interp_its
    np.testing.assert_allclose(np.sum(recs["linear"].weights), 1.0, rtol=1e-12)
