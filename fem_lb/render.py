"""Headless pictures of surfaces and scalar fields (matplotlib, Agg backend)."""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np


def render_fields(
    points: np.ndarray,
    triangles: np.ndarray,
    fields: Sequence[np.ndarray],
    path: str | os.PathLike,
    *,
    titles: Sequence[str] | None = None,
    ncols: int = 3,
    elev: float = 25.0,
    azim: float = -60.0,
) -> None:
    """Render vertex fields on a triangle surface as a grid of 3D views into a PNG.

    Args:
        points: ``(n, 3)`` vertex coordinates.
        triangles: ``(t, 3)`` triangles.
        fields: Vertex values, one array ``(n,)`` per panel (blue < 0 < red).
        path: Output PNG.
        titles: Panel titles.
        ncols: Panels per row.
        elev: Camera elevation in degrees.
        azim: Camera azimuth in degrees.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    n = len(fields)
    nrows = max(1, -(-n // ncols))
    fig = plt.figure(figsize=(4 * min(n, ncols), 3.2 * nrows), dpi=100)
    lo, hi = points.min(0), points.max(0)
    centre, half = 0.5 * (lo + hi), 0.5 * float((hi - lo).max())
    cmap = plt.get_cmap("coolwarm")
    for i, f in enumerate(fields):
        ax = fig.add_subplot(nrows, min(n, ncols), i + 1, projection="3d")
        face = f[triangles].mean(axis=1)
        scale = float(np.abs(f).max()) or 1.0
        colors = cmap(0.5 + 0.5 * face / scale)
        poly = Poly3DCollection(points[triangles], facecolors=colors, edgecolors="none")
        ax.add_collection3d(poly)
        extent = np.maximum(hi - lo, 1e-3 * 2 * half)
        for setter, c, e in zip(
            (ax.set_xlim, ax.set_ylim, ax.set_zlim), centre, extent, strict=True
        ):
            setter(c - 0.5 * e, c + 0.5 * e)
        ax.set_box_aspect(tuple(extent), zoom=0.9)
        ax.view_init(elev=elev, azim=azim)
        ax.set_axis_off()
        if titles is not None:
            ax.set_title(titles[i], fontsize=10)
    fig.tight_layout()
    tmp = f"{os.fspath(path)}.part.png"
    fig.savefig(tmp)
    plt.close(fig)
    os.replace(tmp, path)
