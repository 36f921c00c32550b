"""The cross of the paper's Fig. 5: a plus-shaped slab with three local regions.

The cross lies in the ``x``-``z`` plane centred at the origin, ``depth`` thick along ``y``:
a horizontal beam ``|x| <= arm``, ``|z| <= width/2`` and a vertical beam ``|z| <= arm``,
``|x| <= width/2``. Parts (the three local regions of Fig. 5): ``left`` (``x < -width/2``),
``right`` (``x > width/2``) and ``vertical`` (the rest: the vertical beam with the centre).
"""

from __future__ import annotations

import meshio
import numpy as np

from .primitives import gmsh_model
from .solids import solid_mesh

__all__ = ["CROSS_PARTS", "cross", "cross_volume"]

#: Part names of :func:`cross` (label order).
CROSS_PARTS = ("vertical", "left", "right")


def cross_volume(arm: float = 1.0, width: float = 0.4, depth: float = 0.4) -> float:
    """Exact volume of :func:`cross` (two beams minus their common square)."""
    return depth * (2 * (2 * arm * width) - width * width)


def cross(
    arm: float = 1.0,
    width: float = 0.4,
    depth: float = 0.4,
    twist: float = 0.0,
    vertical_twist: float = 0.0,
    *,
    h: float = 0.1,
    volume: bool = False,
) -> meshio.Mesh:
    """A plus-shaped slab (genus 0), optionally posed (an example).

    Args:
        arm: Half length of each beam (centre to tip).
        width: Width of the beams.
        depth: Thickness along ``y``.
        twist: Pose: each horizontal arm turns about ``x``, growing linearly from 0 at the
            centre square to ``twist`` degrees at its tip (the right arm positively, the
            left one negatively).
        vertical_twist: Pose: the same for the vertical beam's two halves about ``z``.
        h: Target element size.
        volume: Return the tet mesh of the solid instead of its surface.

    Returns:
        Closed surface or tet mesh with parts :data:`CROSS_PARTS`.
    """
    if not 0 < width < 2 * arm:
        raise ValueError(f"cross: width must be in (0, 2 arm), got {width}")
    params = {"arm": arm, "width": width, "depth": depth, "twist": twist,
              "vertical_twist": vertical_twist, "h": h, "volume": volume}  # fmt: skip
    w = width

    def warp(points: np.ndarray) -> np.ndarray:
        p = points.copy()
        for k, (i, j), angle in ((0, (1, 2), twist), (2, (0, 1), vertical_twist)):
            t = np.clip((np.abs(p[:, k]) - w / 2) / (arm - w / 2), 0.0, None)
            a = np.radians(angle) * t * np.sign(p[:, k])
            u, v = p[:, i].copy(), p[:, j].copy()
            p[:, i], p[:, j] = np.cos(a) * u - np.sin(a) * v, np.sin(a) * u + np.cos(a) * v
        return p

    def label(points: np.ndarray) -> np.ndarray:
        x = points[:, 0]
        return np.where(x < -w / 2 - 1e-9, 1, np.where(x > w / 2 + 1e-9, 2, 0))

    def build(gmsh) -> list[int]:
        occ = gmsh.model.occ
        return [
            occ.addBox(-arm, -depth / 2, -w / 2, 2 * arm, depth, w),
            occ.addBox(-w / 2, -depth / 2, -arm, w, depth, 2 * arm),
        ]

    with gmsh_model("cross", h) as gmsh:
        return solid_mesh(gmsh, build, h=h, volume=volume, generator="cross", params=params,
                          names=CROSS_PARTS, label=label,
                          warp=warp if twist or vertical_twist else None)  # fmt: skip
