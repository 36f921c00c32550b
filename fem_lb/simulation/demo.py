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
    "DEMO_SCENE",
    "STRIP_PANELS",
    "demo_scene",
    "render_strip",
]


#: Panels of the PNG strip.
STRIP_PANELS = 6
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
    """A row of views of the body surface at a few times, coloured by |u| (headless PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    surf = sim.body.surface
    tri, vv = surf.corner_triangles, surf.volume_vertices
    frames = _thin(frames, panels)
    allx = np.concatenate([x[vv] for _, x in frames])
    lo, hi = allx.min(0), allx.max(0)
    centre, extent = 0.5 * (lo + hi), np.maximum(hi - lo, 1e-3 * float((hi - lo).max()))
    umax = max(float(np.linalg.norm(x[vv] - sim.points[vv], axis=1).max()) for _, x in frames)
    umax = umax or 1.0
    cmap = plt.get_cmap("viridis")
    n = len(frames)
    fig = plt.figure(figsize=(3.2 * n, 3.2), dpi=100)
    for i, (t, x) in enumerate(frames):
        ax = fig.add_subplot(1, n, i + 1, projection="3d")
        xs = x[vv]
        mag = np.linalg.norm(xs - sim.points[vv], axis=1)[tri].mean(axis=1)
        ax.add_collection3d(
            Poly3DCollection(xs[tri], facecolors=cmap(mag / umax), edgecolors="k", linewidths=0.1)
        )
        for setter, c, e in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre, extent,
                                strict=True):  # fmt: skip
            setter(c - 0.5 * e, c + 0.5 * e)
        ax.set_box_aspect(tuple(extent), zoom=0.95)
        ax.view_init(elev=20.0, azim=-60.0)
        ax.set_axis_off()
        ax.set_title(f"t = {t:.3g} s", fontsize=10)
    fig.suptitle(f"{sim.scene.name}: |u| (max {umax:.3g} m)", fontsize=10)
    fig.tight_layout()
    tmp = f"{os.fspath(path)}.part.png"
    fig.savefig(tmp)
    plt.close(fig)
    os.replace(tmp, path)
