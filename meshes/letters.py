"""Letter-shaped soft bodies of the paper's Fig. 12: E, G, 2, 0, 1 and 4 as extruded outlines.

Each glyph is drawn with strokes of width ``stroke`` in the ``x``-``z`` plane (standing on
``z = 0``, ``0 <= x <= width``, height ``height``) and extruded ``depth`` along ``y``
(centred on ``y = 0``). The outlines are unions of rectangles, ellipses and elliptic rings
(OCC 2D booleans), so "0" and "4" enclose one hole (genus 1) and the others none (genus 0).
Parts: ``bottom`` (``z < height/3``), ``middle`` and ``top`` (``z >= 2 height/3``).
"""

from __future__ import annotations

from typing import Any

import meshio
import numpy as np

from .primitives import gmsh_model
from .solids import solid_mesh

__all__ = [
    "GLYPHS",
    "LETTER_GENUS",
    "LETTER_PARTS",
    "digit_0",
    "digit_1",
    "digit_2",
    "digit_4",
    "letter",
    "letter_e",
    "letter_g",
]

#: The glyphs :func:`letter` draws.
GLYPHS = ("E", "G", "2", "0", "1", "4")
#: Genus of each extruded glyph (holes of its outline).
LETTER_GENUS = {"E": 0, "G": 0, "2": 0, "0": 1, "1": 0, "4": 1}
#: Part names (label order).
LETTER_PARTS = ("bottom", "middle", "top")


def _bar(occ: Any, a: tuple[float, float], b: tuple[float, float], t: float) -> int:
    """A stroke of width ``t`` from ``a`` to ``b``."""
    a_, b_ = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    d = b_ - a_
    length = float(np.linalg.norm(d))
    s = occ.addRectangle(0, -t / 2, 0, length, t)
    occ.rotate([(2, s)], 0, 0, 0, 0, 0, 1, float(np.arctan2(d[1], d[0])))
    occ.translate([(2, s)], float(a_[0]), float(a_[1]), 0)
    return s


def _disk(occ: Any, c: tuple[float, float], rx: float, ry: float) -> int:
    if rx >= ry:
        return occ.addDisk(c[0], c[1], 0, rx, ry)
    s = occ.addDisk(c[0], c[1], 0, ry, rx)  # OCC wants the major radius along x
    occ.rotate([(2, s)], c[0], c[1], 0, 0, 0, 1, np.pi / 2)
    return s


def _ring(occ: Any, c: tuple[float, float], rx: float, ry: float, t: float) -> int:
    outer = _disk(occ, c, rx, ry)
    inner = _disk(occ, c, rx - t, ry - t)
    out, _ = occ.cut([(2, outer)], [(2, inner)])
    return out[0][1]


def _cut(occ: Any, s: int, x0: float, y0: float, x1: float, y1: float) -> int:
    box = occ.addRectangle(x0, y0, 0, x1 - x0, y1 - y0)
    out, _ = occ.cut([(2, s)], [(2, box)])
    return out[0][1]


def _outline(occ: Any, glyph: str, w: float, hgt: float, t: float) -> list[int]:
    """OCC surfaces (in the ``x``-``y`` plane) whose union is the glyph."""
    if glyph == "E":
        return [occ.addRectangle(0, 0, 0, t, hgt), occ.addRectangle(0, 0, 0, w, t),
                occ.addRectangle(0, (hgt - t) / 2, 0, 0.85 * w, t),
                occ.addRectangle(0, hgt - t, 0, w, t)]  # fmt: skip
    if glyph == "0":
        return [_ring(occ, (w / 2, hgt / 2), w / 2, hgt / 2, t)]
    if glyph == "1":
        xc = w / 2
        return [occ.addRectangle(xc - t / 2, 0, 0, t, hgt),
                occ.addRectangle(xc - 0.35 * w, 0, 0, 0.7 * w, t),
                _bar(occ, (xc - 0.3 * w, hgt - 0.3 * hgt), (xc, hgt - t / 2), t)]  # fmt: skip
    if glyph == "4":
        xv = 0.65 * w
        yb = 0.3 * hgt
        return [occ.addRectangle(xv, 0, 0, t, hgt), occ.addRectangle(0, yb, 0, w, t),
                _bar(occ, (t / 2, yb + t / 2), (xv + t / 2, hgt - t / 2), t)]  # fmt: skip
    if glyph == "G":
        r = hgt / 2
        cx, cy = w / 2, hgt / 2
        ring = _ring(occ, (cx, cy), w / 2, r, t)
        ring = _cut(occ, ring, cx + 0.2 * w, cy + t / 2, w + t, hgt + t)
        return [ring, occ.addRectangle(cx + 0.05 * w, cy - t / 2, 0, w / 2 - 0.05 * w, t)]
    if glyph == "2":
        rx, ry = w / 2, 0.28 * hgt
        cx, cy = w / 2, hgt - ry
        arc = _cut(occ, _ring(occ, (cx, cy), rx, ry, t), -t, cy - ry - t, w + t, cy)
        return [arc, occ.addRectangle(0, 0, 0, w, t),
                _bar(occ, (w - t / 2, cy), (t / 2, t / 2), t)]  # fmt: skip
    raise ValueError(f"letter: glyph must be one of {', '.join(GLYPHS)}, got {glyph!r}")


def _pose(width: float, height: float, twist: float, lean: float):
    """The twist-then-lean warp of :func:`letter` (``None`` for no pose)."""
    if not (twist or lean):
        return None
    if not -180.0 <= twist <= 180.0 or not -120.0 <= lean <= 120.0:
        raise ValueError(f"letter: twist in [-180, 180], lean in [-120, 120], got {twist}, {lean}")
    cx = width / 2

    def warp(points: np.ndarray) -> np.ndarray:
        p = points.copy()
        z = p[:, 2]
        a = np.radians(twist) * z / height
        x, y = p[:, 0] - cx, p[:, 1].copy()
        p[:, 0], p[:, 1] = cx + np.cos(a) * x - np.sin(a) * y, np.sin(a) * x + np.cos(a) * y
        if lean:
            radius = height / np.radians(lean)
            phi = z / radius
            r = radius - (p[:, 0] - cx)
            p[:, 0] = cx + radius - r * np.cos(phi)
            p[:, 2] = r * np.sin(phi)
        return p

    return warp


def letter(
    glyph: str,
    width: float = 0.8,
    height: float = 1.0,
    stroke: float = 0.2,
    depth: float = 0.3,
    twist: float = 0.0,
    lean: float = 0.0,
    *,
    h: float = 0.06,
    volume: bool = False,
) -> meshio.Mesh:
    """One extruded glyph of :data:`GLYPHS`, optionally posed (an example).

    Args:
        glyph: ``"E"``, ``"G"``, ``"2"``, ``"0"``, ``"1"`` or ``"4"``.
        width: Width of the glyph along ``x``.
        height: Height along ``z``.
        stroke: Stroke width.
        depth: Extrusion along ``y``.
        twist: Pose: turn about the vertical axis through the glyph's centre, growing
            linearly from 0 at the bottom to ``twist`` degrees at the top.
        lean: Pose: the vertical centre line bent into a circular arc (towards ``+x``)
            whose tangent turns by ``lean`` degrees from bottom to top, lengths kept.
        h: Target element size.
        volume: Return the tet mesh of the solid instead of its surface.

    Returns:
        Closed surface (genus :data:`LETTER_GENUS`) or tet mesh, parts :data:`LETTER_PARTS`.
    """
    if glyph not in GLYPHS:
        raise ValueError(f"letter: glyph must be one of {', '.join(GLYPHS)}, got {glyph!r}")
    params = {"glyph": glyph, "width": width, "height": height, "stroke": stroke,
              "depth": depth, "twist": twist, "lean": lean, "h": h, "volume": volume}  # fmt: skip

    def label(points: np.ndarray) -> np.ndarray:
        z = points[:, 2] / height
        return np.where(z < 1 / 3, 0, np.where(z < 2 / 3, 1, 2))

    def build(gmsh) -> list[int]:
        occ = gmsh.model.occ
        surfs = _outline(occ, glyph, width, height, stroke)
        if len(surfs) > 1:
            out, _ = occ.fuse([(2, surfs[0])], [(2, s) for s in surfs[1:]])
            surfs = [t for d, t in out if d == 2]
        box = occ.addRectangle(0, 0, 0, width, height)  # clip the strokes' corners
        out, _ = occ.intersect([(2, s) for s in surfs], [(2, box)])
        surfs = [t for d, t in out if d == 2]
        ext = occ.extrude([(2, s) for s in surfs], 0, 0, depth)
        vols = [t for d, t in ext if d == 3]
        # stand the glyph up: (x, y, z) -> (x, -z, y), then centre the depth on y = 0
        occ.rotate([(3, v) for v in vols], 0, 0, 0, 1, 0, 0, np.pi / 2)
        occ.translate([(3, v) for v in vols], 0, depth / 2, 0)
        return vols

    with gmsh_model(f"letter_{glyph}", h) as gmsh:
        return solid_mesh(gmsh, build, h=h, volume=volume, generator=f"letter_{glyph}",
                          params=params, names=LETTER_PARTS, label=label,
                          warp=_pose(width, height, twist, lean))  # fmt: skip


def letter_e(width: float = 0.8, height: float = 1.0, stroke: float = 0.2, depth: float = 0.3,
             twist: float = 0.0, lean: float = 0.0, *, h: float = 0.06,
             volume: bool = False) -> meshio.Mesh:  # fmt: skip
    """The letter E (:func:`letter` ``("E", ...)``)."""
    return letter("E", width, height, stroke, depth, twist, lean, h=h, volume=volume)


def letter_g(width: float = 1.0, height: float = 1.0, stroke: float = 0.2, depth: float = 0.3,
             twist: float = 0.0, lean: float = 0.0, *, h: float = 0.06,
             volume: bool = False) -> meshio.Mesh:  # fmt: skip
    """The letter G (:func:`letter` ``("G", ...)``)."""
    return letter("G", width, height, stroke, depth, twist, lean, h=h, volume=volume)


def digit_2(width: float = 0.8, height: float = 1.0, stroke: float = 0.2, depth: float = 0.3,
            twist: float = 0.0, lean: float = 0.0, *, h: float = 0.06,
            volume: bool = False) -> meshio.Mesh:  # fmt: skip
    """The digit 2 (:func:`letter` ``("2", ...)``)."""
    return letter("2", width, height, stroke, depth, twist, lean, h=h, volume=volume)


def digit_0(width: float = 0.8, height: float = 1.0, stroke: float = 0.2, depth: float = 0.3,
            twist: float = 0.0, lean: float = 0.0, *, h: float = 0.06,
            volume: bool = False) -> meshio.Mesh:  # fmt: skip
    """The digit 0 (:func:`letter` ``("0", ...)``)."""
    return letter("0", width, height, stroke, depth, twist, lean, h=h, volume=volume)


def digit_1(width: float = 0.8, height: float = 1.0, stroke: float = 0.2, depth: float = 0.3,
            twist: float = 0.0, lean: float = 0.0, *, h: float = 0.06,
            volume: bool = False) -> meshio.Mesh:  # fmt: skip
    """The digit 1 (:func:`letter` ``("1", ...)``)."""
    return letter("1", width, height, stroke, depth, twist, lean, h=h, volume=volume)


def digit_4(width: float = 0.8, height: float = 1.0, stroke: float = 0.2, depth: float = 0.3,
            twist: float = 0.0, lean: float = 0.0, *, h: float = 0.06,
            volume: bool = False) -> meshio.Mesh:  # fmt: skip
    """The digit 4 (:func:`letter` ``("4", ...)``)."""
    return letter("4", width, height, stroke, depth, twist, lean, h=h, volume=volume)
