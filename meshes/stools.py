"""Stools of the paper's Fig. 7: a round stool (the object) and square stools (its examples).

Both stand on the plane ``z = 0`` with their seat centred on the ``z`` axis; the seat's
underside is at ``z = leg_length``. Parts: ``seat`` and ``leg0 .. leg3`` (counter-clockwise
from the ``+x, +y`` quadrant). The square stool's ``leg_bend`` bends every leg outward along
a circular arc (the example pose of Fig. 7): the top of a leg stays fixed and its foot moves
out and up, the leg's length kept.
"""

from __future__ import annotations

import meshio
import numpy as np

from .primitives import gmsh_model
from .solids import solid_mesh

__all__ = ["LEG_DIRECTIONS", "STOOL_PARTS", "round_stool", "square_stool"]

#: Part names of both stools (label order).
STOOL_PARTS = ("seat", "leg0", "leg1", "leg2", "leg3")
#: Horizontal unit directions from the stool's axis to its legs.
LEG_DIRECTIONS = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], dtype=np.float64) / np.sqrt(2)


def _stool_labels(leg_length: float):
    def label(points: np.ndarray) -> np.ndarray:
        ang = np.arctan2(points[:, 1], points[:, 0]) % (2 * np.pi)
        leg = 1 + np.floor(ang / (np.pi / 2)).astype(np.int64) % 4
        return np.where(points[:, 2] >= leg_length - 1e-9, 0, leg)

    return label


def round_stool(
    seat_radius: float = 0.5,
    seat_thickness: float = 0.12,
    leg_length: float = 0.8,
    leg_radius: float = 0.06,
    leg_offset: float = 0.34,
    *,
    h: float = 0.06,
    volume: bool = False,
) -> meshio.Mesh:
    """A round seat on four cylindrical legs (genus 0).

    Args:
        seat_radius: Radius of the seat disc.
        seat_thickness: Thickness of the seat.
        leg_length: Height of the seat's underside above the floor.
        leg_radius: Radius of a leg.
        leg_offset: Distance of a leg's axis from the stool's axis.
        h: Target element size.
        volume: Return the tet mesh of the solid instead of its surface.

    Returns:
        Closed surface or tet mesh with parts :data:`STOOL_PARTS`.
    """
    params = {"seat_radius": seat_radius, "seat_thickness": seat_thickness,
              "leg_length": leg_length, "leg_radius": leg_radius, "leg_offset": leg_offset,
              "h": h, "volume": volume}  # fmt: skip

    def build(gmsh) -> list[int]:
        occ = gmsh.model.occ
        tags = [occ.addCylinder(0, 0, leg_length, 0, 0, seat_thickness, seat_radius)]
        for d in LEG_DIRECTIONS * leg_offset:
            tags.append(occ.addCylinder(d[0], d[1], 0, 0, 0, leg_length + 0.5 * seat_thickness,
                                        leg_radius))  # fmt: skip
        return tags

    with gmsh_model("round_stool", h) as gmsh:
        return solid_mesh(gmsh, build, h=h, volume=volume, generator="round_stool",
                          params=params, names=STOOL_PARTS,
                          label=_stool_labels(leg_length))  # fmt: skip


def _bend_legs(leg_length: float, leg_offset: float, angle_deg: float):
    theta = np.radians(angle_deg)

    def warp(points: np.ndarray) -> np.ndarray:
        out = points.copy()
        below = points[:, 2] < leg_length
        p = points[below]
        sx = np.where(p[:, 0] >= 0, 1.0, -1.0)
        sy = np.where(p[:, 1] >= 0, 1.0, -1.0)
        d = np.stack([sx, sy], axis=1) / np.sqrt(2)  # outward direction of the point's leg
        axis_xy = d * leg_offset
        rel = p[:, :2] - axis_xy
        u = np.einsum("ij,ij->i", rel, d)  # outward offset from the leg's axis
        tang = rel - u[:, None] * d
        s = leg_length - p[:, 2]  # arc length down from the seat
        radius = leg_length / theta
        phi = s / radius
        r = radius - u
        horiz = radius - r * np.cos(phi)  # outward position relative to the leg axis
        p_new = np.empty_like(p)
        p_new[:, :2] = axis_xy + tang + horiz[:, None] * d
        p_new[:, 2] = leg_length - r * np.sin(phi)
        out[below] = p_new
        return out

    return warp


def square_stool(
    seat_width: float = 0.9,
    seat_thickness: float = 0.12,
    leg_length: float = 0.8,
    leg_width: float = 0.1,
    leg_offset: float = 0.32,
    leg_bend: float = 0.0,
    *,
    h: float = 0.06,
    volume: bool = False,
) -> meshio.Mesh:
    """A square seat on four square legs, the legs optionally bent outward (genus 0).

    Args:
        seat_width: Side of the square seat.
        seat_thickness: Thickness of the seat.
        leg_length: Height of the seat's underside above the floor (unbent).
        leg_width: Side of a leg's square section.
        leg_offset: Distance of a leg's axis from the stool's axis.
        leg_bend: Angle in degrees by which each leg bends outward over its length.
        h: Target element size.
        volume: Return the tet mesh of the solid instead of its surface.

    Returns:
        Closed surface or tet mesh with parts :data:`STOOL_PARTS`.
    """
    if not 0.0 <= leg_bend < 180.0:
        raise ValueError(f"leg_bend must be in [0, 180) degrees, got {leg_bend}")
    params = {"seat_width": seat_width, "seat_thickness": seat_thickness,
              "leg_length": leg_length, "leg_width": leg_width, "leg_offset": leg_offset,
              "leg_bend": leg_bend, "h": h, "volume": volume}  # fmt: skip
    a, w = seat_width, leg_width

    def build(gmsh) -> list[int]:
        occ = gmsh.model.occ
        tags = [occ.addBox(-a / 2, -a / 2, leg_length, a, a, seat_thickness)]
        for d in LEG_DIRECTIONS * leg_offset:
            tags.append(occ.addBox(d[0] - w / 2, d[1] - w / 2, 0, w, w,
                                   leg_length + 0.5 * seat_thickness))  # fmt: skip
        return tags

    warp = _bend_legs(leg_length, leg_offset, leg_bend) if leg_bend else None
    with gmsh_model("square_stool", h) as gmsh:
        return solid_mesh(gmsh, build, h=h, volume=volume, generator="square_stool",
                          params=params, names=STOOL_PARTS, label=_stool_labels(leg_length),
                          warp=warp)  # fmt: skip
