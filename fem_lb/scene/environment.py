"""The scene's environment: gravity, ground, walls, kinematic spheres, drags, clamps and
example-set triggers (paper Sec. 8)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from fem_lb.body import DEFAULT_KAPPA, DEFAULT_SLIP_VELOCITY
from fem_lb.scene.constants import AXES, TRIGGER_DIRECTIONS, Vec3
from fem_lb.scene.fields import key_field
from fem_lb.scene.sources import Region

__all__ = [
    "Dirichlet",
    "Force",
    "Gravity",
    "Ground",
    "KeyframePath",
    "LinearPath",
    "Sphere",
    "Trigger",
    "Wall",
]


@dataclass(frozen=True)
class Gravity:
    """``[gravity]``.

    Attributes:
        g: Acceleration (m/s^2).
    """

    g: Vec3 = (0.0, 0.0, -9.81)


@dataclass(frozen=True)
class Ground:
    """``[ground]``: the half-space z >= height.

    Attributes:
        height: Ground height.
        kappa: Penalty stiffness (Pa/m).
        friction: Coulomb coefficient (0: frictionless).
        slip_velocity: Friction regularisation velocity (m/s).
    """

    height: float = 0.0
    kappa: float = key_field(DEFAULT_KAPPA, gt=0.0)
    friction: float = key_field(0.0, ge=0.0)
    slip_velocity: float = key_field(DEFAULT_SLIP_VELOCITY, gt=0.0)


@dataclass(frozen=True)
class Wall:
    """One ``[[walls]]`` entry: the half-space normal . x >= offset.

    Attributes:
        normal: Normal into the free side, as written (nonzero, not normalised).
        offset: Offset.
        kappa: Penalty stiffness (Pa/m).
    """

    normal: Vec3 = key_field(nonzero=True)
    offset: float = 0.0
    kappa: float = key_field(DEFAULT_KAPPA, gt=0.0)


@dataclass(frozen=True)
class LinearPath:
    """Sphere centre ``start + velocity * t``.

    Attributes:
        start: Centre at t = 0.
        velocity: Velocity (m/s).
    """

    start: Vec3
    velocity: Vec3 = (0.0, 0.0, 0.0)

    def position(self, t: float) -> np.ndarray:
        """Centre at time ``t``."""
        return np.asarray(self.start) + float(t) * np.asarray(self.velocity)

    def to_dict(self) -> dict[str, Any]:
        """The ``path`` table."""
        return {"type": "linear", "start": list(self.start), "velocity": list(self.velocity)}


@dataclass(frozen=True)
class KeyframePath:
    """Sphere centre interpolated linearly between keyframes, constant outside.

    Attributes:
        times: Strictly increasing times.
        positions: One centre per time.
    """

    times: tuple[float, ...]
    positions: tuple[Vec3, ...]

    def position(self, t: float) -> np.ndarray:
        """Centre at time ``t``."""
        pos = np.asarray(self.positions)
        return np.array([np.interp(float(t), self.times, pos[:, k]) for k in range(3)])

    def to_dict(self) -> dict[str, Any]:
        """The ``path`` table."""
        return {
            "type": "keyframes",
            "times": list(self.times),
            "positions": [list(p) for p in self.positions],
        }


@dataclass(frozen=True)
class Sphere:
    """One ``[[spheres]]`` entry: a kinematic spherical obstacle.

    Attributes:
        radius: Radius (m).
        path: Centre path.
        kappa: Penalty stiffness (Pa/m).
    """

    radius: float = key_field(gt=0.0)
    path: LinearPath | KeyframePath = key_field()
    kappa: float = key_field(DEFAULT_KAPPA, gt=0.0)

    def to_dict(self) -> dict[str, Any]:
        """The sphere table."""
        return {"radius": self.radius, "kappa": self.kappa, "path": self.path.to_dict()}


@dataclass(frozen=True)
class Force:
    """One ``[[forces]]`` entry: a user drag (paper Fig. 8).

    Attributes:
        region: Where the force acts.
        force: Body force density (N/m^3, per unit rest volume).
        t_start: Start time.
        t_end: End time (exclusive; may be ``inf``).
    """

    region: Region
    force: Vec3
    t_start: float = key_field(0.0, ge=0.0)
    t_end: float = key_field(math.inf, gt=0.0, finite=False)  # and > t_start

    def to_dict(self) -> dict[str, Any]:
        """The force table."""
        return {
            "region": self.region.to_dict(),
            "force": list(self.force),
            "t_start": self.t_start,
            "t_end": self.t_end,
        }


@dataclass(frozen=True)
class Dirichlet:
    """One ``[[dirichlet]]`` entry: prescribed displacement on a region.

    Attributes:
        region: Prescribed vertices.
        value: Displacement at t = 0 (m).
        velocity: Constant velocity (m/s): the displacement is ``value + velocity * t``.
    """

    region: Region
    value: Vec3 = (0.0, 0.0, 0.0)
    velocity: Vec3 = (0.0, 0.0, 0.0)

    def displacement(self, t: float) -> np.ndarray:
        """The prescribed displacement at time ``t``."""
        return np.asarray(self.value) + np.asarray(self.velocity) * t

    def to_dict(self) -> dict[str, Any]:
        """The dirichlet table."""
        out = {"region": self.region.to_dict(), "value": list(self.value)}
        if any(self.velocity):
            out["velocity"] = list(self.velocity)
        return out


@dataclass(frozen=True)
class Trigger:
    """One ``[[triggers]]`` entry: switch the active example set (paper Fig. 11).

    Attributes:
        centroid_axis: ``"x"``, ``"y"`` or ``"z"``.
        crosses: Threshold of the centroid coordinate.
        direction: ``"up"``, ``"down"`` or ``"either"``.
        example_set: Set activated when the trigger fires.
    """

    centroid_axis: str = key_field(choices=AXES)
    crosses: float = key_field()
    example_set: str = key_field()
    direction: str = key_field("either", choices=TRIGGER_DIRECTIONS)

    def to_dict(self) -> dict[str, Any]:
        """The trigger table."""
        return {
            "when": {
                "centroid_axis": self.centroid_axis,
                "crosses": self.crosses,
                "direction": self.direction,
            },
            "then": {"example_set": self.example_set},
        }
