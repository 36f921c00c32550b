"""The scene's environment: initial state, gravity, ground, walls, kinematic spheres, tori
and boxes, drags and handle springs, clamps and example-set triggers (paper Sec. 8)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from fem_lb.body import DEFAULT_KAPPA, DEFAULT_SLIP_VELOCITY
from fem_lb.scene.constants import AXES, FORCE_KINDS, TRIGGER_DIRECTIONS, Vec3
from fem_lb.scene.fields import key_field
from fem_lb.scene.sources import Region

__all__ = [
    "Box",
    "Dirichlet",
    "Force",
    "Gravity",
    "Ground",
    "Initial",
    "KeyframePath",
    "LinearPath",
    "Rotation",
    "Sphere",
    "Spring",
    "Torus",
    "Trigger",
    "Wall",
]


@dataclass(frozen=True)
class Rotation:
    """A rotation ``{axis = [..], degrees = ..}`` (right-hand rule about the axis).

    Attributes:
        axis: Rotation axis (nonzero, not normalised).
        degrees: Angle (degrees).
    """

    axis: Vec3 = key_field(nonzero=True)
    degrees: float = key_field()

    def matrix(self) -> np.ndarray:
        """The 3x3 rotation matrix (Rodrigues)."""
        a = np.asarray(self.axis, dtype=np.float64)
        a = a / np.linalg.norm(a)
        th = math.radians(self.degrees)
        k = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
        return np.eye(3) + math.sin(th) * k + (1.0 - math.cos(th)) * (k @ k)

    def to_dict(self) -> dict[str, Any]:
        """The rotation table."""
        return {"axis": list(self.axis), "degrees": self.degrees}


@dataclass(frozen=True)
class Initial:
    """``[initial]``: a rigid initial placement and velocity (impacts, throws).

    The rest shape is rotated about its centroid (volume-weighted), then translated; the
    velocity is :math:`\\mathbf v + \\boldsymbol\\omega\\times(\\mathbf x - \\mathbf c)`
    about the placed centroid :math:`\\mathbf c`. Regions stay in rest coordinates.

    Attributes:
        velocity: Uniform velocity :math:`\\mathbf v` (m/s).
        angular_velocity: :math:`\\boldsymbol\\omega` about the centroid (rad/s).
        translate: Translation of the rest shape (m).
        rotate: Rotation of the rest shape about its centroid, or ``None``.
    """

    velocity: Vec3 = (0.0, 0.0, 0.0)
    angular_velocity: Vec3 = (0.0, 0.0, 0.0)
    translate: Vec3 = (0.0, 0.0, 0.0)
    rotate: Rotation | None = None

    def place(self, points: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Placed positions and velocities of ``points`` (``weights``: vertex volumes).

        Returns:
            ``(positions, velocities)``, both ``(N, 3)``.
        """
        x = np.asarray(points, dtype=np.float64)
        w = np.asarray(weights, dtype=np.float64)
        c = w @ x / w.sum()
        R = np.eye(3) if self.rotate is None else self.rotate.matrix()
        placed = (x - c) @ R.T + c + np.asarray(self.translate)
        c_new = c + np.asarray(self.translate)
        v = np.asarray(self.velocity) + np.cross(np.asarray(self.angular_velocity), placed - c_new)
        return placed, v

    def to_dict(self) -> dict[str, Any]:
        """The ``[initial]`` table."""
        out: dict[str, Any] = {
            "velocity": list(self.velocity),
            "angular_velocity": list(self.angular_velocity),
            "translate": list(self.translate),
        }
        if self.rotate is not None:
            out["rotate"] = self.rotate.to_dict()
        return out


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
        friction: Coulomb coefficient (0: frictionless).
        slip_velocity: Friction regularisation velocity (m/s).
    """

    normal: Vec3 = key_field(nonzero=True)
    offset: float = 0.0
    kappa: float = key_field(DEFAULT_KAPPA, gt=0.0)
    friction: float = key_field(0.0, ge=0.0)
    slip_velocity: float = key_field(DEFAULT_SLIP_VELOCITY, gt=0.0)


@dataclass(frozen=True)
class LinearPath:
    """An obstacle's centre (or a handle) at ``start + velocity * t``.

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
    """An obstacle's centre (or a handle) interpolated linearly between keyframes,
    constant outside.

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
class Torus:
    """One ``[[tori]]`` entry: a kinematic solid torus (a hoop, paper Fig. 11).

    Attributes:
        major_radius: Centre to the tube's core circle (m).
        minor_radius: The tube's radius (m, below ``major_radius``).
        path: Centre path.
        axis: Symmetry axis (nonzero, not normalised).
        kappa: Penalty stiffness (Pa/m).
    """

    major_radius: float = key_field(gt=0.0)
    minor_radius: float = key_field(gt=0.0)  # and < major_radius
    path: LinearPath | KeyframePath = key_field()
    axis: Vec3 = key_field((0.0, 0.0, 1.0), nonzero=True)
    kappa: float = key_field(DEFAULT_KAPPA, gt=0.0)

    def to_dict(self) -> dict[str, Any]:
        """The torus table."""
        return {
            "major_radius": self.major_radius,
            "minor_radius": self.minor_radius,
            "axis": list(self.axis),
            "kappa": self.kappa,
            "path": self.path.to_dict(),
        }


@dataclass(frozen=True)
class Box:
    """One ``[[boxes]]`` entry: a kinematic rigid box or plate (paper Fig. 12).

    Attributes:
        half_extents: Half-extents along the box's own axes (m, each > 0).
        path: Centre path.
        rotate: Orientation (box frame to world), or ``None`` (axis-aligned).
        kappa: Penalty stiffness (Pa/m).
    """

    half_extents: Vec3 = key_field()  # each > 0
    path: LinearPath | KeyframePath = key_field()
    rotate: Rotation | None = None
    kappa: float = key_field(DEFAULT_KAPPA, gt=0.0)

    def to_dict(self) -> dict[str, Any]:
        """The box table."""
        out: dict[str, Any] = {
            "half_extents": list(self.half_extents),
            "kappa": self.kappa,
            "path": self.path.to_dict(),
        }
        if self.rotate is not None:
            out["rotate"] = self.rotate.to_dict()
        return out


@dataclass(frozen=True)
class Force:
    """One ``[[forces]]`` entry: a user drag (paper Fig. 8).

    Attributes:
        region: Where the force acts.
        force: Force density: per unit rest volume (N/m^3) for ``kind = "body"``, per unit
            rest area (Pa) for ``"traction"``.
        t_start: Start time.
        t_end: End time (exclusive; may be ``inf``).
        kind: ``"body"`` (on the region's volume) or ``"traction"`` (on the boundary
            facets whose vertices all lie in the region).
    """

    region: Region
    force: Vec3
    t_start: float = key_field(0.0, ge=0.0)
    t_end: float = key_field(math.inf, gt=0.0, finite=False)  # and > t_start
    kind: str = key_field("body", choices=FORCE_KINDS)

    def to_dict(self) -> dict[str, Any]:
        """The force table."""
        return {
            "region": self.region.to_dict(),
            "force": list(self.force),
            "t_start": self.t_start,
            "t_end": self.t_end,
            "kind": self.kind,
        }


@dataclass(frozen=True)
class Spring:
    """One ``[[springs]]`` entry: a drag by a spring to a moving handle (Figs. 8, 9).

    Every vertex of the region is pulled toward its t = 0 position carried with the
    handle (translated by the handle's offset from the region's mean position at t = 0):
    the region as a whole feels ``stiffness * (handle - mean position)``
    (:mod:`fem_lb.forms.spring`).

    Attributes:
        region: The dragged vertices.
        stiffness: Total stiffness (N/m).
        path: Handle path (world coordinates, m).
        t_start: Start time.
        t_end: End time (exclusive; may be ``inf``): the handle lets go.
    """

    region: Region
    stiffness: float = key_field(gt=0.0)
    path: LinearPath | KeyframePath = key_field()
    t_start: float = key_field(0.0, ge=0.0)
    t_end: float = key_field(math.inf, gt=0.0, finite=False)  # and > t_start

    def to_dict(self) -> dict[str, Any]:
        """The spring table."""
        return {
            "region": self.region.to_dict(),
            "stiffness": self.stiffness,
            "path": self.path.to_dict(),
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

    After each step the triggers are tried in file order; one fires when the centroid
    crossed its threshold in that step, the active set is not already its set, and (with
    ``from_set``) the active set is ``from_set``. A chain A -> B -> C is two triggers with
    ``from_set = "A"`` and ``"B"``: each fires once, in order, however often the body
    crosses back.

    Attributes:
        centroid_axis: ``"x"``, ``"y"`` or ``"z"``.
        crosses: Threshold of the centroid coordinate.
        direction: ``"up"``, ``"down"`` or ``"either"``.
        from_set: Fire only while this set is active (``None``: from any set).
        example_set: Set activated when the trigger fires.
    """

    centroid_axis: str = key_field(choices=AXES)
    crosses: float = key_field()
    example_set: str = key_field()
    direction: str = key_field("either", choices=TRIGGER_DIRECTIONS)
    from_set: str | None = None

    def fires(self, before: float, after: float, active: str) -> bool:
        """Whether the trigger fires for a centroid coordinate ``before -> after`` while
        ``active`` is the active set."""
        v = self.crosses
        up, down = before < v <= after, before > v >= after
        crossed = {"up": up, "down": down, "either": up or down}[self.direction]
        allowed = self.from_set is None or self.from_set == active
        return crossed and allowed and active != self.example_set

    def to_dict(self) -> dict[str, Any]:
        """The trigger table."""
        when: dict[str, Any] = {
            "centroid_axis": self.centroid_axis,
            "crosses": self.crosses,
            "direction": self.direction,
        }
        if self.from_set is not None:
            when["from_set"] = self.from_set
        return {"when": when, "then": {"example_set": self.example_set}}
