"""Toy vehicles and animals: a sports car (Fig. 10), a plane, a bird and a fish (Figs. 11, 16).

The car stands on ``z = 0`` with its nose at ``-x``; :func:`car_body` is the car without its
wheels (the paper computes the car's eigenfunctions on the body only). The plane, bird and
fish fly or swim along ``-x``, centred at the origin. Parts are named (``body``,
``front_wheels``, ``rear_wheels``; ``fuselage``, wings, ``tail``; ...).
"""

from __future__ import annotations

import meshio
import numpy as np

from .primitives import gmsh_model
from .solids import Ellipsoid, ellipsoid_labels, solid_mesh

__all__ = [
    "BIRD_PARTS",
    "CAR_PARTS",
    "FISH_PARTS",
    "PLANE_PARTS",
    "bird",
    "car_body",
    "fish",
    "sports_car",
    "toy_plane",
]

#: Part names of :func:`sports_car` (label order).
CAR_PARTS = ("body", "front_wheels", "rear_wheels")
#: Part names of :func:`toy_plane`.
PLANE_PARTS = ("fuselage", "left_wing", "right_wing", "tail")
#: Part names of :func:`bird`.
BIRD_PARTS = ("body", "head", "left_wing", "right_wing", "tail")
#: Part names of :func:`fish`.
FISH_PARTS = ("body", "tail", "fin")


def _car(gmsh, length: float, wheels: bool) -> list[int]:
    occ, L = gmsh.model.occ, length
    tags = [occ.addBox(-L / 2, -0.225 * L, 0.08 * L, L, 0.45 * L, 0.14 * L)]
    cabin = Ellipsoid("body", (0.05 * L, 0, 0.22 * L), (0.25 * L, 0.18 * L, 0.09 * L))
    tags.append(cabin.add(gmsh))
    if wheels:
        for x in (-0.32 * L, 0.32 * L):
            tags.append(occ.addCylinder(x, -0.25 * L, 0.1 * L, 0, 0.5 * L, 0, 0.1 * L))
    return tags


def sports_car(
    length: float = 2.0, arc: float = 0.0, *, h: float = 0.08, volume: bool = False
) -> meshio.Mesh:
    """A toy sports car: a slab body, a cabin and two axles of wheels (genus 0).

    Args:
        length: Length of the body along ``x``.
        arc: Pose: the car bent along its length into a circular arc whose tangent turns by
            ``arc`` degrees (nose and tail up for positive values), lengths kept.
        h: Target element size.
        volume: Return the tet mesh of the solid instead of its surface.

    Returns:
        Closed surface or tet mesh with parts :data:`CAR_PARTS`.
    """
    L = length

    def label(points: np.ndarray) -> np.ndarray:
        wheel = (np.abs(points[:, 1]) > 0.225 * L + 1e-9) | (points[:, 2] < 0.08 * L - 1e-9)
        return np.where(wheel, np.where(points[:, 0] < 0, 1, 2), 0)

    if not -120.0 <= arc <= 120.0:
        raise ValueError(f"sports_car: arc must be in [-120, 120] degrees, got {arc}")
    params = {"length": length, "arc": arc, "h": h, "volume": volume}
    warp = None
    if arc:
        bend = _bend_xy(arc, L)

        def warp(points: np.ndarray) -> np.ndarray:  # the x-y bend turned into x-z
            q = bend(points[:, [0, 2, 1]])
            return q[:, [0, 2, 1]]

    with gmsh_model("sports_car", h) as gmsh:
        return solid_mesh(gmsh, lambda g: _car(g, L, True), h=h, volume=volume,
                          generator="sports_car", params=params, names=CAR_PARTS,
                          label=label, warp=warp)  # fmt: skip


def car_body(length: float = 2.0, *, h: float = 0.08, volume: bool = False) -> meshio.Mesh:
    """The body of :func:`sports_car` without wheels (genus 0).

    Args:
        length: Length of the body along ``x``.
        h: Target element size.
        volume: Return the tet mesh of the solid instead of its surface.

    Returns:
        Closed surface or tet mesh.
    """
    params = {"length": length, "h": h, "volume": volume}
    with gmsh_model("car_body", h) as gmsh:
        return solid_mesh(gmsh, lambda g: _car(g, length, False), h=h, volume=volume,
                          generator="car_body", params=params)  # fmt: skip


def _ellipsoids(name: str, parts: list[Ellipsoid], names: tuple[str, ...], h: float,
                volume: bool, params: dict, warp=None) -> meshio.Mesh:  # fmt: skip
    with gmsh_model(name, h) as gmsh:
        return solid_mesh(gmsh, lambda g: [e.add(g) for e in parts], h=h, volume=volume,
                          generator=name, params=params, names=names,
                          label=ellipsoid_labels(parts, names), warp=warp)  # fmt: skip


def toy_plane(length: float = 2.0, *, h: float = 0.05, volume: bool = False) -> meshio.Mesh:
    """A toy plane: fuselage, two wings, a tail plane and a fin (genus 0).

    Args:
        length: Length of the fuselage along ``x``.
        h: Target element size.
        volume: Return the tet mesh of the solid instead of its surface.

    Returns:
        Closed surface or tet mesh with parts :data:`PLANE_PARTS`.
    """
    L = length
    parts = [
        Ellipsoid("fuselage", (0, 0, 0), (L / 2, 0.07 * L, 0.07 * L)),
        Ellipsoid("left_wing", (0.03 * L, 0.27 * L, 0), (0.14 * L, 0.25 * L, 0.025 * L)),
        Ellipsoid("right_wing", (0.03 * L, -0.27 * L, 0), (0.14 * L, 0.25 * L, 0.025 * L)),
        Ellipsoid("tail", (0.42 * L, 0, 0.01 * L), (0.06 * L, 0.17 * L, 0.018 * L)),
        Ellipsoid("tail", (0.42 * L, 0, 0.08 * L), (0.07 * L, 0.015 * L, 0.08 * L)),
    ]
    params = {"length": length, "h": h, "volume": volume}
    return _ellipsoids("toy_plane", parts, PLANE_PARTS, h, volume, params)


def bird(
    length: float = 2.0, flap: float = 0.0, *, h: float = 0.05, volume: bool = False
) -> meshio.Mesh:
    """A bird: body, head with beak, two wings raised by ``flap`` degrees, a tail (genus 0).

    Args:
        length: Length of the body along ``x``.
        flap: Upward rotation of both wings about the shoulders (degrees, within +-60).
        h: Target element size.
        volume: Return the tet mesh of the solid instead of its surface.

    Returns:
        Closed surface or tet mesh with parts :data:`BIRD_PARTS`.
    """
    if not -60.0 <= flap <= 60.0:
        raise ValueError(f"bird: flap must be in [-60, 60] degrees, got {flap}")
    L = length
    parts = [
        Ellipsoid("body", (0, 0, 0), (0.3 * L, 0.12 * L, 0.12 * L)),
        Ellipsoid("head", (-0.32 * L, 0, 0.06 * L), (0.09 * L, 0.09 * L, 0.09 * L)),
        Ellipsoid("head", (-0.43 * L, 0, 0.05 * L), (0.06 * L, 0.025 * L, 0.025 * L)),
        Ellipsoid("tail", (0.38 * L, 0, 0.02 * L), (0.14 * L, 0.1 * L, 0.02 * L)),
    ]
    for side, name in ((1.0, "left_wing"), (-1.0, "right_wing")):
        parts.append(Ellipsoid(name, (0, side * 0.33 * L, 0), (0.15 * L, 0.3 * L, 0.025 * L),
                               axis=(1, 0, 0), angle=side * flap,
                               pivot=(0, side * 0.1 * L, 0)))  # fmt: skip
    params = {"length": length, "flap": flap, "h": h, "volume": volume}
    return _ellipsoids("bird", parts, BIRD_PARTS, h, volume, params)


def _bend_xy(angle_deg: float, length: float):
    """Bend along ``x`` into a circular arc in the ``x``-``y`` plane (centre line kept)."""
    radius = length / np.radians(angle_deg)

    def warp(points: np.ndarray) -> np.ndarray:
        out = points.copy()
        phi = points[:, 0] / radius
        r = radius - points[:, 1]
        out[:, 0] = r * np.sin(phi)
        out[:, 1] = radius - r * np.cos(phi)
        return out

    return warp


def fish(
    length: float = 2.0, bend: float = 0.0, *, h: float = 0.05, volume: bool = False
) -> meshio.Mesh:
    """A fish: body, tail fin and dorsal fin, bent sideways by ``bend`` degrees (genus 0).

    Args:
        length: Length of the body along ``x``.
        bend: Angle in degrees the body's centre line turns over the length (to ``+y``).
        h: Target element size.
        volume: Return the tet mesh of the solid instead of its surface.

    Returns:
        Closed surface or tet mesh with parts :data:`FISH_PARTS`.
    """
    if not -120.0 <= bend <= 120.0:
        raise ValueError(f"fish: bend must be in [-120, 120] degrees, got {bend}")
    L = length
    parts = [
        Ellipsoid("body", (0, 0, 0), (0.4 * L, 0.08 * L, 0.16 * L)),
        Ellipsoid("tail", (0.45 * L, 0, 0), (0.1 * L, 0.015 * L, 0.14 * L)),
        Ellipsoid("fin", (0.02 * L, 0, 0.16 * L), (0.12 * L, 0.012 * L, 0.07 * L)),
    ]
    params = {"length": length, "bend": bend, "h": h, "volume": volume}
    warp = _bend_xy(bend, L) if bend else None
    return _ellipsoids("fish", parts, FISH_PARTS, h, volume, params, warp)
