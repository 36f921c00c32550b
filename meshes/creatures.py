"""Creatures from fused ellipsoids: gummy bear and teddy (Figs. 8, 9), gorilla and armadillo
stand-ins (Figs. 1, 2, 15).

All stand on ``z = 0`` facing ``-y``; their left is ``+x``. Every ellipsoid is a named part
(ears, snout and beak belong to the head); points are labelled by the ellipsoid they lie
deepest in. Pose parameters rotate parts about their joints before the pieces are fused, so
a posed creature is a new solid (an example meshed on its own).
"""

from __future__ import annotations

import meshio

from .primitives import gmsh_model
from .solids import Ellipsoid, ellipsoid_labels, solid_mesh

__all__ = [
    "BEAR_PARTS",
    "CREATURE_PARTS",
    "armadillo",
    "gorilla",
    "gummy_bear",
    "teddy",
]

#: Part names of :func:`gummy_bear` and :func:`teddy` (label order).
BEAR_PARTS = ("body", "head", "left_arm", "right_arm", "left_leg", "right_leg")
#: Part names of :func:`gorilla` and :func:`armadillo` (label order).
CREATURE_PARTS = ("torso", "head", "left_arm", "right_arm", "left_leg", "right_leg", "tail")


def _build(name: str, parts: list[Ellipsoid], names: tuple[str, ...], h: float, volume: bool,
           params: dict) -> meshio.Mesh:  # fmt: skip
    with gmsh_model(name, h) as gmsh:
        return solid_mesh(gmsh, lambda g: [e.add(g) for e in parts], h=h, volume=volume,
                          generator=name, params=params, names=names,
                          label=ellipsoid_labels(parts, names))  # fmt: skip


def _bear(size: float, arms_up: float, head_down: float, snout: bool) -> list[Ellipsoid]:
    s = size
    neck = (0.0, 0.0, 0.68 * s)
    head = dict(axis=(1.0, 0.0, 0.0), angle=head_down, pivot=neck)
    parts = [
        Ellipsoid("body", (0, 0, 0.42 * s), (0.22 * s, 0.17 * s, 0.28 * s)),
        Ellipsoid("head", (0, 0, 0.85 * s), (0.2 * s, 0.17 * s, 0.18 * s), **head),
        Ellipsoid("head", (0.13 * s, 0, 1.0 * s), (0.06 * s, 0.05 * s, 0.06 * s), **head),
        Ellipsoid("head", (-0.13 * s, 0, 1.0 * s), (0.06 * s, 0.05 * s, 0.06 * s), **head),
    ]
    if snout:
        parts.append(Ellipsoid("head", (0, -0.16 * s, 0.8 * s), (0.08 * s, 0.06 * s, 0.06 * s),
                               **head))  # fmt: skip
    theta = 40.0 - arms_up  # arm below the horizontal, degrees
    for side, name in ((1.0, "left_arm"), (-1.0, "right_arm")):
        parts.append(Ellipsoid(name, (side * 0.3 * s, 0, 0.58 * s), (0.15 * s, 0.075 * s,
                               0.075 * s), axis=(0, 1, 0), angle=side * theta,
                               pivot=(side * 0.15 * s, 0, 0.58 * s)))  # fmt: skip
    for side, name in ((1.0, "left_leg"), (-1.0, "right_leg")):
        parts.append(Ellipsoid(name, (side * 0.12 * s, -0.03 * s, 0.12 * s),
                               (0.09 * s, 0.11 * s, 0.12 * s)))  # fmt: skip
    return parts


def _check_pose(name: str, **angles: float) -> None:
    for key, val in angles.items():
        if not -45.0 <= val <= 90.0:
            raise ValueError(f"{name}: {key} must be in [-45, 90] degrees, got {val}")


def gummy_bear(
    size: float = 1.0,
    arms_up: float = 0.0,
    head_down: float = 0.0,
    *,
    h: float = 0.05,
    volume: bool = False,
) -> meshio.Mesh:
    """A gummy bear ``size`` tall (genus 0), arms raised by ``arms_up`` degrees.

    Args:
        size: Height of the bear.
        arms_up: Rotation of both arms up about the shoulders (degrees; rest: hanging 40
            degrees below the horizontal).
        head_down: Forward bend of the head about the neck (degrees).
        h: Target element size.
        volume: Return the tet mesh of the solid instead of its surface.

    Returns:
        Closed surface or tet mesh with parts :data:`BEAR_PARTS`.
    """
    _check_pose("gummy_bear", arms_up=arms_up, head_down=head_down)
    params = {"size": size, "arms_up": arms_up, "head_down": head_down, "h": h,
              "volume": volume}  # fmt: skip
    return _build("gummy_bear", _bear(size, arms_up, head_down, False), BEAR_PARTS, h, volume,
                  params)  # fmt: skip


def teddy(
    size: float = 1.0,
    arms_up: float = 0.0,
    head_down: float = 0.0,
    *,
    h: float = 0.05,
    volume: bool = False,
) -> meshio.Mesh:
    """A teddy bear (a gummy bear with a snout), posable arms and head (genus 0).

    Args:
        size: Height of the bear.
        arms_up: Rotation of both arms up about the shoulders (degrees).
        head_down: Forward bend of the head about the neck (degrees).
        h: Target element size.
        volume: Return the tet mesh of the solid instead of its surface.

    Returns:
        Closed surface or tet mesh with parts :data:`BEAR_PARTS`.
    """
    _check_pose("teddy", arms_up=arms_up, head_down=head_down)
    params = {"size": size, "arms_up": arms_up, "head_down": head_down, "h": h,
              "volume": volume}  # fmt: skip
    return _build("teddy", _bear(size, arms_up, head_down, True), BEAR_PARTS, h, volume, params)


def _limbs(s: float, shoulder: tuple[float, float], arm: tuple[float, float, float],
           hip: float, leg: tuple[float, float, float], arm_raise: float,
           leg_spread: float) -> list[Ellipsoid]:  # fmt: skip
    """Arms hanging from ``shoulder = (x, z)`` 20 degrees out, legs from the hips."""
    out = []
    sx, sz = shoulder
    for side, name in ((1.0, "left_arm"), (-1.0, "right_arm")):
        out.append(Ellipsoid(name, (side * sx * s, 0, (sz - arm[2] + 0.1) * s),
                             (arm[0] * s, arm[1] * s, arm[2] * s), axis=(0, 1, 0),
                             angle=-side * (20.0 + arm_raise),
                             pivot=(side * sx * s, 0, sz * s)))  # fmt: skip
    for side, name in ((1.0, "left_leg"), (-1.0, "right_leg")):
        out.append(Ellipsoid(name, (side * hip * s, 0, leg[2] * s),
                             (leg[0] * s, leg[1] * s, leg[2] * s), axis=(0, 1, 0),
                             angle=-side * leg_spread,
                             pivot=(side * hip * s, 0, 1.8 * leg[2] * s)))  # fmt: skip
    return out


def gorilla(
    size: float = 1.3,
    arm_raise: float = 0.0,
    leg_spread: float = 0.0,
    *,
    h: float = 0.06,
    volume: bool = False,
) -> meshio.Mesh:
    """A gorilla-like creature: broad torso, long arms, short legs (genus 0).

    Args:
        size: Scale (about the height).
        arm_raise: Sideways raise of both arms about the shoulders (degrees).
        leg_spread: Sideways spread of both legs about the hips (degrees).
        h: Target element size.
        volume: Return the tet mesh of the solid instead of its surface.

    Returns:
        Closed surface or tet mesh with parts :data:`CREATURE_PARTS` but ``tail``.
    """
    _check_pose("gorilla", arm_raise=arm_raise, leg_spread=leg_spread)
    params = {"size": size, "arm_raise": arm_raise, "leg_spread": leg_spread, "h": h,
              "volume": volume}  # fmt: skip
    s = size
    parts = [
        Ellipsoid("torso", (0, 0, 0.75 * s), (0.32 * s, 0.25 * s, 0.38 * s)),
        Ellipsoid("head", (0, -0.08 * s, 1.22 * s), (0.16 * s, 0.16 * s, 0.16 * s)),
        *_limbs(
            s, (0.3, 0.95), (0.09, 0.09, 0.45), 0.16, (0.11, 0.11, 0.22), arm_raise, leg_spread
        ),  # fmt: skip
    ]
    return _build("gorilla", parts, CREATURE_PARTS[:-1], h, volume, params)


def armadillo(
    size: float = 1.3,
    arm_raise: float = 0.0,
    leg_spread: float = 0.0,
    *,
    h: float = 0.06,
    volume: bool = False,
) -> meshio.Mesh:
    """An armadillo-like creature: upright, long ears, thin arms, long legs, a tail (genus 0).

    Args:
        size: Scale (about the height).
        arm_raise: Sideways raise of both arms about the shoulders (degrees).
        leg_spread: Sideways spread of both legs about the hips (degrees).
        h: Target element size.
        volume: Return the tet mesh of the solid instead of its surface.

    Returns:
        Closed surface or tet mesh with parts :data:`CREATURE_PARTS`.
    """
    _check_pose("armadillo", arm_raise=arm_raise, leg_spread=leg_spread)
    params = {"size": size, "arm_raise": arm_raise, "leg_spread": leg_spread, "h": h,
              "volume": volume}  # fmt: skip
    s = size
    parts = [
        Ellipsoid("torso", (0, 0, 0.8 * s), (0.22 * s, 0.18 * s, 0.35 * s)),
        Ellipsoid("head", (0, -0.1 * s, 1.25 * s), (0.13 * s, 0.15 * s, 0.13 * s)),
        Ellipsoid("head", (0.08 * s, -0.05 * s, 1.42 * s), (0.035 * s, 0.03 * s, 0.12 * s)),
        Ellipsoid("head", (-0.08 * s, -0.05 * s, 1.42 * s), (0.035 * s, 0.03 * s, 0.12 * s)),
        Ellipsoid(
            "tail",
            (0, 0.3 * s, 0.35 * s),
            (0.05 * s, 0.32 * s, 0.05 * s),
            axis=(1, 0, 0),
            angle=-38.0,
        ),  # fmt: skip
        *_limbs(
            s, (0.2, 1.0), (0.065, 0.065, 0.28), 0.12, (0.09, 0.09, 0.3), arm_raise, leg_spread
        ),  # fmt: skip
    ]
    return _build("armadillo", parts, CREATURE_PARTS, h, volume, params)
