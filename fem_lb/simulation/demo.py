"""The demo scene of ``fem-lb demo`` and the PNG frame strip of a run.

Usage: ``Simulation(demo_scene(steps), comm).run()``; :func:`render_strip` draws frames
(rank 0 only, headless; no communication).
"""

from __future__ import annotations

import os
import tomllib
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from fem_lb.scene import Scene, parse_scene

if TYPE_CHECKING:
    from fem_lb.simulation.core import Simulation

__all__ = [
    "ANIMATION_FRAMES",
    "DEMO_SCENE",
    "STRIP_PANELS",
    "demo_scene",
    "render_strip",
]


#: Panels of the PNG strip.
STRIP_PANELS = 6
#: Frames a run keeps for its animation (``frames.gif``); the strip shows a few of them.
ANIMATION_FRAMES = 60
#: The demo scene (paper Fig. 6, middle), coarse enough for ``fem-lb demo`` to take seconds.
DEMO_SCENE = """\
# Paper Fig. 6 (middle): an elastic bar clamped at x = 0 sags under gravity while a twisted
# example (the same cuboid bar at another resolution, twisted by 90 degrees) guides it.

[object]
generator = "cuboid_bar"
params = { length = 4.0, width = 1.0, height = 1.0, h = 0.3 }   # 1023 DOFs

[material]
model = "stable_neo_hookean"
E = 1.0e7
nu = 0.3
rho = 1000.0

[shape_space]
m = 14
alpha = 0.5
registration = "coupled"

[[examples]]
generator = "cuboid_bar"
params = { length = 4.0, width = 1.0, height = 1.0, h = 0.25 }
deform = { type = "twist", angle = 90.0, axis = "x" }

[time]
h = 0.005
steps = 300

[gravity]
g = [0.0, 0.0, -9.81]

[[dirichlet]]
region = { box = [[-0.01, -1.0, -1.0], [0.01, 1.0, 1.0]] }

[output]
every = 5
"""


def demo_scene(steps: int | None = None, out_dir: str | os.PathLike | None = None) -> Scene:
    """The built-in demo :class:`~fem_lb.scene.Scene` (:data:`DEMO_SCENE`).

    Args:
        steps: Number of steps instead of the scene's 300.
        out_dir: Output directory instead of ``out/bar_twist_demo``.
    """
    data = tomllib.loads(DEMO_SCENE)
    if steps is not None:
        data["time"] = {"h": data["time"]["h"], "steps": int(steps)}
    if out_dir is not None:
        data["output"]["dir"] = os.fspath(out_dir)
    return parse_scene(data, Path("bar_twist_demo.toml"))


def _thin(frames: Sequence[tuple[float, np.ndarray]], n: int) -> list[tuple[float, np.ndarray]]:
    if len(frames) <= n:
        return list(frames)
    idx = np.unique(np.round(np.linspace(0, len(frames) - 1, n)).astype(int))
    return [frames[i] for i in idx]


def render_strip(sim: Simulation, frames, path: str | os.PathLike, panels: int = STRIP_PANELS):
    """A row of shaded views of the body surface at a few times, coloured by |u| (headless
    PNG), and beside it an animated GIF of all ``frames`` (``path`` with suffix ``.gif``)."""
    from fem_lb.render import render_animation, render_frames

    surf = sim.body.surface
    tri, vv = surf.corner_triangles, surf.volume_vertices
    rest = sim.points[vv]
    strip = _thin(frames, panels)
    render_frames([x[vv] for _, x in strip], tri, path, times=[t for t, _ in strip], rest=rest,
                  title=f"{sim.scene.name}: |u|")  # fmt: skip
    render_animation([x[vv] for _, x in _thin(frames, ANIMATION_FRAMES)], tri,
                     Path(path).with_suffix(".gif"), rest=rest)  # fmt: skip
