"""The scene model: frozen dataclasses of a validated scene file."""

from __future__ import annotations

import inspect
import math
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fem_lb.body import DEFAULT_KAPPA, DEFAULT_SLIP_VELOCITY, MATERIALS
from fem_lb.interpolation import DEFAULT_SET
from fem_lb.meshes import bars

__all__ = [
    "ARRAY_SECTIONS",
    "AXES",
    "Correspondence",
    "DEFORMS",
    "DEFORM_AXES",
    "Deform",
    "Dirichlet",
    "EXAMPLE_MESH_SUFFIXES",
    "EXAMPLE_MODES",
    "Example",
    "FULL_NEWTON",
    "Force",
    "FrozenMap",
    "GENERATORS",
    "Gravity",
    "Ground",
    "KeyframePath",
    "LinearPath",
    "LocalRegion",
    "MATERIAL_MODELS",
    "Material",
    "MeshSource",
    "OBJECT_MESH_SUFFIXES",
    "OFF",
    "ObjectSpec",
    "Output",
    "REGISTRATIONS",
    "RESERVED_GENERATOR_PARAMS",
    "Region",
    "SECTIONS",
    "Scene",
    "SceneError",
    "ShapeSpace",
    "Sphere",
    "TRANSFERS",
    "TRIGGER_DIRECTIONS",
    "Time",
    "Trigger",
    "Vec3",
    "Wall",
]


#: Whitelisted mesh generators (name in the scene file -> function). Never extended from
#: a scene file.
GENERATORS: dict[str, Callable[..., Any]] = {
    "cuboid_bar": bars.cuboid_bar,
    "cylinder_bar": bars.cylinder_bar,
}
#: Generator keywords chosen by the loader, not by the scene (object: tet volume,
#: examples: surface).
RESERVED_GENERATOR_PARAMS = ("volume",)
#: Whitelisted analytic deformations: type -> allowed keys (besides ``type``).
DEFORMS: dict[str, tuple[str, ...]] = {
    "twist": ("angle", "axis"),
    "bend": ("angle", "axis"),
    "twist_bend": ("twist", "bend", "axis"),
    "scale": ("factor",),
}
#: Allowed (and default first) axes of the deformations that take one.
DEFORM_AXES: dict[str, tuple[str, ...]] = {
    "twist": ("x",),
    "bend": ("y", "z"),
    "twist_bend": ("y", "z"),
}
MATERIAL_MODELS = MATERIALS
TRANSFERS = ("kernel", "volumetric")
REGISTRATIONS = ("none", "signs", "procrustes", "coupled")
EXAMPLE_MODES = ("absolute", "relative")
TRIGGER_DIRECTIONS = ("up", "down", "either")
AXES = ("x", "y", "z")
#: Mesh file formats accepted for the object (tetrahedral) and for examples / rests.
OBJECT_MESH_SUFFIXES = (".msh", ".vtu")
EXAMPLE_MESH_SUFFIXES = (".msh", ".vtu", ".vtk", ".obj", ".off", ".stl", ".ply")
#: ``[solver]`` value that switches a body feature off: ``refresh_ratio = "none"`` asks for
#: full Newton, ``velocity_tol = "none"`` for PETSc's tests alone.
OFF = "none"
FULL_NEWTON = OFF
SECTIONS = (
    "object",
    "material",
    "shape_space",
    "examples",
    "regions",
    "time",
    "solver",
    "gravity",
    "ground",
    "walls",
    "spheres",
    "forces",
    "dirichlet",
    "triggers",
    "output",
)
#: sections that are arrays of tables (``[[name]]``)
ARRAY_SECTIONS = ("examples", "regions", "walls", "spheres", "forces", "dirichlet", "triggers")
Vec3 = tuple[float, float, float]


class SceneError(ValueError):
    """A scene that cannot be used; one line naming the file, the table and the key."""


# ---------------------------------------------------------------------------------------
# immutable containers
# ---------------------------------------------------------------------------------------
class FrozenMap(Mapping[str, Any]):
    """A read-only, hashable mapping (generator params, solver options).

    Args:
        data: The items (copied).
    """

    __slots__ = ("_data",)

    def __init__(self, data: Mapping[str, Any] | None = None):
        self._data = dict(data or {})

    def __getitem__(self, key: str) -> Any:
        return self._data[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._data)

    def __len__(self) -> int:
        return len(self._data)

    def __hash__(self) -> int:
        return hash(tuple(sorted(self._data.items())))

    def __eq__(self, other: object) -> bool:
        if isinstance(other, Mapping):
            return self._data == dict(other)
        return NotImplemented

    def __repr__(self) -> str:
        return f"FrozenMap({self._data!r})"


@dataclass(frozen=True)
class Deform:
    """A whitelisted analytic deformation of a generator's rest shape (see the module).

    Attributes:
        type: ``"twist"``, ``"bend"``, ``"twist_bend"`` or ``"scale"``.
        angle: Twist / bend angle in degrees (``None`` for scale; the twist of
            ``"twist_bend"``).
        axis: Twist axis (``"x"``) or bend axis (``"y"``, ``"z"``); ``None`` for scale.
        factor: Scale factors per component (``None`` unless scale).
        bend: Bend angle in degrees of ``"twist_bend"`` (``None`` otherwise).
    """

    type: str
    angle: float | None = None
    axis: str | None = None
    factor: Vec3 | None = None
    bend: float | None = None

    def apply(self, points: np.ndarray, length: float) -> np.ndarray:
        """Deformed copy of ``points`` (pure geometry, see the module docstring).

        Args:
            points: ``(N, 3)`` rest positions of a bar along x from 0 to ``length``.
            length: The bar length ``L``.

        Returns:
            ``(N, 3)`` deformed positions.
        """
        p = np.array(points, dtype=np.float64, copy=True)
        if self.type == "scale":
            return p * np.asarray(self.factor)
        if self.type == "twist_bend":
            p = Deform("twist", angle=self.angle, axis="x").apply(p, length)
            return Deform("bend", angle=self.bend, axis=self.axis).apply(p, length)
        theta = math.radians(float(self.angle))
        if theta == 0.0:
            return p
        x = p[:, 0]
        phi = theta * x / length
        c, s = np.cos(phi), np.sin(phi)
        if self.type == "twist":
            y, z = p[:, 1].copy(), p[:, 2].copy()
            p[:, 1] = c * y - s * z
            p[:, 2] = s * y + c * z
            return p
        # bend: the bar curves towards n (R_axis(theta) e_x = cos e_x + sin n)
        k, sign = (2, -1.0) if self.axis == "y" else (1, 1.0)
        radius = length / theta
        offset = sign * p[:, k]  # coordinate along n
        p[:, 0] = (radius - offset) * s
        p[:, k] = sign * (radius - (radius - offset) * c)
        return p

    def to_dict(self) -> dict[str, Any]:
        """The ``deform`` table."""
        if self.type == "scale":
            return {"type": "scale", "factor": list(self.factor)}
        if self.type == "twist_bend":
            return {"type": self.type, "twist": self.angle, "bend": self.bend, "axis": self.axis}
        return {"type": self.type, "angle": self.angle, "axis": self.axis}

    def describe(self) -> str:
        """Short text, e.g. ``twist 90 deg about x``."""
        if self.type == "scale":
            return f"scale {_fmt_vec(self.factor)}"
        if self.type == "twist_bend":
            return f"twist {self.angle:g} deg, then bend {self.bend:g} deg about {self.axis}"
        return f"{self.type} {self.angle:g} deg about {self.axis}"


@dataclass(frozen=True)
class MeshSource:
    """Where a mesh comes from: a file or a whitelisted generator (never called here).

    Attributes:
        path: Resolved mesh file, or ``None`` for a generator.
        generator: Key of :data:`GENERATORS`, or ``None`` for a file.
        params: Generator parameters as given in the scene (defaults not filled in).
        deform: Deformation of the generated shape (generators only).
    """

    path: Path | None = None
    generator: str | None = None
    params: FrozenMap = field(default_factory=FrozenMap)
    deform: Deform | None = None

    @property
    def function(self) -> Callable[..., Any] | None:
        """The whitelisted generator function (``None`` for a file)."""
        return None if self.generator is None else GENERATORS[self.generator]

    def kwargs(self) -> dict[str, Any]:
        """Generator keywords: the signature's defaults updated with :attr:`params`.

        ``volume`` is not included: the caller chooses it.
        """
        if self.generator is None:
            return {}
        out = {
            name: p.default
            for name, p in inspect.signature(GENERATORS[self.generator]).parameters.items()
            if name not in RESERVED_GENERATOR_PARAMS and p.default is not inspect.Parameter.empty
        }
        out.update(self.params)
        return out

    def to_dict(self) -> dict[str, Any]:
        """The source keys (``mesh`` or ``generator``/``params``/``deform``)."""
        if self.path is not None:
            return {"mesh": self.path.as_posix()}
        out: dict[str, Any] = {"generator": self.generator, "params": dict(self.params)}
        if self.deform is not None:
            out["deform"] = self.deform.to_dict()
        return out

    def describe(self) -> str:
        """Short text, e.g. ``cuboid_bar(length=4, h=0.25) + twist 90 deg about x``."""
        if self.path is not None:
            return str(self.path)
        args = ", ".join(f"{k}={v:g}" if _is_num(v) else f"{k}={v}" for k, v in self.params.items())
        text = f"{self.generator}({args})"
        return text if self.deform is None else f"{text} + {self.deform.describe()}"


@dataclass(frozen=True)
class ObjectSpec:
    """The simulated body (``[object]``).

    Attributes:
        source: Tetrahedral mesh file or generator (built with ``volume=True``).
        surface_h: Mesh size of a separate eigenfunction surface (``None``: tet boundary).
    """

    source: MeshSource
    surface_h: float | None = None

    def to_dict(self) -> dict[str, Any]:
        """The ``[object]`` table."""
        out = self.source.to_dict()
        if self.surface_h is not None:
            out["surface_h"] = self.surface_h
        return out


@dataclass(frozen=True)
class Material:
    """``[material]``: elastic model and constants (SI units).

    Attributes:
        model: ``"stable_neo_hookean"``, ``"linear"`` or ``"stvk"``.
        E: Young's modulus (Pa).
        nu: Poisson's ratio.
        rho: Density (kg/m^3).
        mass_damping: Rayleigh mass coefficient :math:`a_m` (1/s; 0: none).
        stiffness_damping: Rayleigh stiffness coefficient :math:`a_k` (s; 0: none).
    """

    model: str = "stable_neo_hookean"
    E: float = 1e7
    nu: float = 0.3
    rho: float = 1000.0
    mass_damping: float = 0.0
    stiffness_damping: float = 0.0

    @property
    def damped(self) -> bool:
        """Whether the material has Rayleigh damping."""
        return self.mass_damping > 0 or self.stiffness_damping > 0


@dataclass(frozen=True)
class ShapeSpace:
    """``[shape_space]``: LB shape space and example control (paper Secs. 5, 6).

    Attributes:
        m: Number of eigenfunctions.
        alpha: Control stiffness scale.
        lumped: Lumped LB mass.
        rotation_invariant: Rotation-invariant interpolation (default on, also for clamped
            bodies: without the alignment a body starting far from a large-rotation example
            can settle in the mirror pose, because the linear control energy of Sec. 5.3
            sees only the symmetric part of the displacement difference; measured: the
            clamped bar of ``tests/test_simulation.py`` with a +90 degree twisted example
            ends at -87 degrees with it off, +84 with it on. Fig. 14's steady state, reached
            from a dynamic start, is closer with it off: ``tests/test_fig14.py``).
        transfer: ``"kernel"`` or ``"volumetric"`` surface->volume distribution.
        kernel_radius: Kernel support (``None``: the consumer's default).
        registration: ``"none"``, ``"signs"``, ``"procrustes"`` or ``"coupled"``.
        mu: Registration data-term weight.
        initial_set: Example set active at t = 0 (``None``: the first example's set).
    """

    m: int = 14
    alpha: float = 1.0
    lumped: bool = False
    rotation_invariant: bool = True
    transfer: str = "kernel"
    kernel_radius: float | None = None
    registration: str = "coupled"
    mu: float = 1.0
    initial_set: str | None = None


@dataclass(frozen=True)
class Region:
    """A vertex selection: a box in rest coordinates or a vertex-index file; in
    correspondences also an indicator file (real per-vertex values, a soft region).

    Attributes:
        box: ``((xmin, ymin, zmin), (xmax, ymax, zmax))`` or ``None``.
        vertices: Resolved path of a text file of 0-based vertex indices, or ``None``.
        indicator: Resolved path of a ``.npy`` or text file of one non-negative value per
            vertex, or ``None`` (only in ``correspondences``).
    """

    box: tuple[Vec3, Vec3] | None = None
    vertices: Path | None = None
    indicator: Path | None = None

    def contains(self, points: np.ndarray) -> np.ndarray:
        """Boolean mask of the ``(N, 3)`` points inside the box (bounds included).

        Raises:
            ValueError: For a vertex-file region.
        """
        if self.box is None:
            raise ValueError("contains() needs a box region")
        p = np.asarray(points, dtype=np.float64)
        lo, hi = np.asarray(self.box[0]), np.asarray(self.box[1])
        return np.all((p >= lo) & (p <= hi), axis=1)

    def indices(self) -> np.ndarray:
        """The vertex indices of a vertex-file region (``int64``).

        Raises:
            ValueError: For a box region.
        """
        if self.vertices is None:
            raise ValueError("indices() needs a vertices region")
        return _read_indices(self.vertices)

    def values(self) -> np.ndarray:
        """The per-vertex values of an indicator-file region (``float64``, validated).

        Raises:
            ValueError: For a box or vertex-file region.
            SceneError: An unreadable file, or values that are not finite, negative or
                all zero (the message names the file).
        """
        if self.indicator is None:
            raise ValueError("values() needs an indicator region")
        return _read_values(self.indicator)

    def selection(self) -> Callable[[np.ndarray], np.ndarray] | np.ndarray:
        """What :meth:`fem_lb.body.SoftBody.vertex_mask` takes: a callable or indices."""
        return self.contains if self.box is not None else self.indices()

    def to_dict(self) -> dict[str, Any]:
        """The region table."""
        if self.box is not None:
            return {"box": [list(self.box[0]), list(self.box[1])]}
        if self.indicator is not None:
            return {"indicator": self.indicator.as_posix()}
        return {"vertices": self.vertices.as_posix()}

    def describe(self) -> str:
        """Short text."""
        if self.box is not None:
            return f"box {_fmt_vec(self.box[0])}..{_fmt_vec(self.box[1])}"
        if self.indicator is not None:
            return f"indicator {self.indicator.name}"
        return f"vertices {self.vertices.name}"


@dataclass(frozen=True)
class Correspondence:
    """A pair of corresponding regions on the object and on an example.

    Attributes:
        object: Region on the object.
        example: Region on the example.
    """

    object: Region
    example: Region

    def to_dict(self) -> dict[str, Any]:
        """The correspondence table."""
        return {"object": self.object.to_dict(), "example": self.example.to_dict()}


@dataclass(frozen=True)
class Example:
    """One ``[[examples]]`` entry.

    Attributes:
        source: The example shape (a surface or tet mesh file, or a generator).
        mode: ``"absolute"`` or ``"relative"`` (a deformation of :attr:`rest`).
        rest: The rest shape of a relative example, else ``None``.
        correspondences: Region pairs object <-> example.
        set: Example-set name.
    """

    source: MeshSource
    mode: str = "absolute"
    rest: MeshSource | None = None
    correspondences: tuple[Correspondence, ...] = ()
    set: str = DEFAULT_SET

    def to_dict(self) -> dict[str, Any]:
        """The example table."""
        out = self.source.to_dict()
        out["mode"] = self.mode
        if self.rest is not None:
            out["rest"] = self.rest.to_dict()
        if self.correspondences:
            out["correspondences"] = [c.to_dict() for c in self.correspondences]
        out["set"] = self.set
        return out


@dataclass(frozen=True)
class LocalRegion:
    """One ``[[regions]]`` entry: a local-example region (paper Sec. 7).

    Attributes:
        name: Unique name.
        region: The region on the object.
        examples: Example indices or a set name, as written.
        indices: The example indices (resolved from a set name).
        local_eigenfunctions: Use the region's own LB eigenfunctions (else the region is
            masked on the object's global eigenfunctions).
        example_region: The counterpart region on the examples' meshes that are not the
            object's (a box in their rest coordinates, or a vertex file in their numbering);
            ``None``: :attr:`region`'s box.
    """

    name: str
    region: Region
    examples: tuple[int, ...] | str
    indices: tuple[int, ...]
    local_eigenfunctions: bool = False
    example_region: Region | None = None

    def to_dict(self) -> dict[str, Any]:
        """The region table."""
        out: dict[str, Any] = {"name": self.name, **self.region.to_dict()}
        out["examples"] = self.examples if isinstance(self.examples, str) else list(self.examples)
        out["local_eigenfunctions"] = self.local_eigenfunctions
        if self.example_region is not None:
            out["example_region"] = self.example_region.to_dict()
        return out


@dataclass(frozen=True)
class Time:
    """``[time]``: backward-Euler stepping.

    Attributes:
        h: Time step (s).
        duration: Simulated time (s), or ``None`` when :attr:`steps` is given.
        steps: Number of steps, or ``None`` when :attr:`duration` is given.
        max_halvings: Step halvings allowed before a step is given up.
    """

    h: float = 0.005
    duration: float | None = 1.0
    steps: int | None = None
    max_halvings: int = 4

    @property
    def n_steps(self) -> int:
        """Number of steps: :attr:`steps`, or ``duration / h`` rounded up (1e-9 slack)."""
        if self.steps is not None:
            return self.steps
        return max(1, math.ceil(self.duration / self.h - 1e-9))

    @property
    def t_end(self) -> float:
        """End time ``n_steps * h``."""
        return self.n_steps * self.h

    def to_dict(self) -> dict[str, Any]:
        """The ``[time]`` table."""
        out: dict[str, Any] = {"h": self.h}
        if self.steps is not None:
            out["steps"] = self.steps
        else:
            out["duration"] = self.duration
        out["max_halvings"] = self.max_halvings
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
    kappa: float = DEFAULT_KAPPA
    friction: float = 0.0
    slip_velocity: float = DEFAULT_SLIP_VELOCITY


@dataclass(frozen=True)
class Wall:
    """One ``[[walls]]`` entry: the half-space normal . x >= offset.

    Attributes:
        normal: Normal into the free side, as written (nonzero, not normalised).
        offset: Offset.
        kappa: Penalty stiffness (Pa/m).
    """

    normal: Vec3
    offset: float = 0.0
    kappa: float = DEFAULT_KAPPA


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

    radius: float
    path: LinearPath | KeyframePath
    kappa: float = DEFAULT_KAPPA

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
    t_start: float = 0.0
    t_end: float = math.inf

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

    centroid_axis: str
    crosses: float
    example_set: str
    direction: str = "either"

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


@dataclass(frozen=True)
class Output:
    """``[output]``.

    Attributes:
        dir: Output directory (relative: to the working directory at run time).
        vtx: Write VTX (.bp).
        png: Write PNG frames.
        csv: Write a CSV log.
        every: Frame stride.
    """

    dir: Path
    vtx: bool = True
    png: bool = True
    csv: bool = True
    every: int = 1

    def to_dict(self) -> dict[str, Any]:
        """The ``[output]`` table."""
        return {
            "dir": self.dir.as_posix(),
            "vtx": self.vtx,
            "png": self.png,
            "csv": self.csv,
            "every": self.every,
        }


@dataclass(frozen=True)
class Scene:
    """A validated scene (see the module docstring for the file format).

    Attributes:
        path: The scene file (resolved; not compared).
        object: The simulated body.
        material: Elastic material (always present).
        shape_space: Shape-space parameters (always present; used when there are examples).
        examples: The examples (empty: no example control).
        regions: Local-example regions.
        time: Stepping.
        solver: PETSc options without prefix (``refresh_ratio`` not included).
        gravity: Gravity, or ``None``.
        ground: Ground plane, or ``None``.
        walls: Walls.
        spheres: Kinematic spheres.
        forces: User drags.
        dirichlet: Clamps.
        triggers: Example-set switches.
        output: Output settings.
        refresh_ratio: ``[solver] refresh_ratio``: a float, :data:`FULL_NEWTON`, or
            ``None`` when the scene does not set it (the body's default).
        velocity_tol: ``[solver] velocity_tol``: a float, ``"none"`` (no increment test),
            or ``None`` when the scene does not set it (the body's default).
    """

    path: Path = field(compare=False)
    object: ObjectSpec
    material: Material
    shape_space: ShapeSpace
    examples: tuple[Example, ...]
    regions: tuple[LocalRegion, ...]
    time: Time
    solver: FrozenMap
    gravity: Gravity | None
    ground: Ground | None
    walls: tuple[Wall, ...]
    spheres: tuple[Sphere, ...]
    forces: tuple[Force, ...]
    dirichlet: tuple[Dirichlet, ...]
    triggers: tuple[Trigger, ...]
    output: Output
    refresh_ratio: float | str | None = None
    velocity_tol: float | str | None = None

    @property
    def name(self) -> str:
        """The scene file's stem."""
        return self.path.stem

    @property
    def example_sets(self) -> dict[str, tuple[int, ...]]:
        """Set name -> example indices, in order of first appearance."""
        sets: dict[str, list[int]] = {}
        for i, ex in enumerate(self.examples):
            sets.setdefault(ex.set, []).append(i)
        return {k: tuple(v) for k, v in sets.items()}

    @property
    def initial_set(self) -> str | None:
        """The example set active at t = 0 (``None`` without examples)."""
        if self.shape_space.initial_set is not None:
            return self.shape_space.initial_set
        return self.examples[0].set if self.examples else None

    def active_terms(self) -> tuple[str, ...]:
        """Names of the terms/features the scene switches on, in assembly order."""
        terms = ["elasticity", "inertia"]
        checks = [
            ("damping", self.material.damped),
            ("gravity", self.gravity is not None),
            ("ground", self.ground is not None),
            ("walls", bool(self.walls)),
            ("spheres", bool(self.spheres)),
            ("forces", bool(self.forces)),
            ("dirichlet", bool(self.dirichlet)),
            ("examples", bool(self.examples)),
            ("local_regions", bool(self.regions)),
            ("triggers", bool(self.triggers)),
        ]
        return tuple(terms + [name for name, on in checks if on])

    def describe(self) -> str:
        """A short human summary: object, material, stepping, active and inactive terms."""
        mat, tm, ss = self.material, self.time, self.shape_space
        surface = (
            "tet boundary" if self.object.surface_h is None else f"h={self.object.surface_h:g}"
        )
        lines = [
            f"scene {self.name} ({self.path})",
            f"  object: {self.object.source.describe()} [eigen surface: {surface}]",
            f"  material: {mat.model} E={mat.E:g} Pa nu={mat.nu:g} rho={mat.rho:g} kg/m^3"
            + (
                f" damping a_m={mat.mass_damping:g}/s a_k={mat.stiffness_damping:g} s"
                if mat.damped
                else ""
            ),
            f"  time: h={tm.h:g} s x {tm.n_steps} steps = {tm.t_end:g} s"
            f" (max {tm.max_halvings} halvings)",
        ]
        active = []
        for term in self.active_terms():
            if term == "gravity":
                active.append(f"gravity {_fmt_vec(self.gravity.g)}")
            elif term == "ground":
                g = self.ground
                friction = f", mu_f={g.friction:g}" if g.friction > 0 else ", frictionless"
                active.append(f"ground z>={g.height:g} (kappa={g.kappa:g}{friction})")
            elif term in ("walls", "spheres", "forces", "dirichlet", "triggers"):
                active.append(f"{term} x{len(getattr(self, term))}")
            elif term == "examples":
                sets = ", ".join(f"{k} x{len(v)}" for k, v in self.example_sets.items())
                active.append(
                    f"examples [{sets}] (m={ss.m}, alpha={ss.alpha:g}, "
                    f"{ss.registration} registration, {ss.transfer} transfer)"
                )
            elif term == "local_regions":
                active.append(f"local regions {', '.join(r.name for r in self.regions)}")
            else:
                active.append(term)
        all_optional = ("gravity", "ground", "walls", "spheres", "forces", "dirichlet")
        all_optional += ("examples", "local_regions", "triggers")
        inactive = [t for t in all_optional if t not in self.active_terms()]
        lines.append("  active: " + "; ".join(active))
        lines.append("  inactive: " + (", ".join(inactive) if inactive else "-"))
        if self.solver or self.refresh_ratio is not None or self.velocity_tol is not None:
            opts = [f"{k}={v}" for k, v in self.solver.items()]
            if self.velocity_tol is not None:
                opts.insert(0, f"velocity_tol={self.velocity_tol}")
            if self.refresh_ratio is not None:
                opts.insert(0, f"refresh_ratio={self.refresh_ratio}")
            lines.append("  solver: " + ", ".join(opts))
        out = self.output
        kinds = [k for k in ("vtx", "png", "csv") if getattr(out, k)]
        lines.append(f"  output: {out.dir} ({', '.join(kinds) or 'nothing'}; every {out.every})")
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        """A TOML-ready dict; loading its dump gives an equal :class:`Scene`.

        Paths are written absolute, so the dump loads from any directory; ``None``
        values are left out (TOML has no null).
        """
        out: dict[str, Any] = {
            "object": self.object.to_dict(),
            "material": _plain(self.material),
            "shape_space": _plain(self.shape_space),
            "time": self.time.to_dict(),
        }
        if self.examples:
            out["examples"] = [e.to_dict() for e in self.examples]
        if self.regions:
            out["regions"] = [r.to_dict() for r in self.regions]
        if self.solver or self.refresh_ratio is not None or self.velocity_tol is not None:
            out["solver"] = dict(self.solver)
            if self.refresh_ratio is not None:
                out["solver"]["refresh_ratio"] = self.refresh_ratio
            if self.velocity_tol is not None:
                out["solver"]["velocity_tol"] = self.velocity_tol
        if self.gravity is not None:
            out["gravity"] = {"g": list(self.gravity.g)}
        if self.ground is not None:
            out["ground"] = _plain(self.ground)
            if self.ground.friction == 0.0:
                del out["ground"]["slip_velocity"]
        if self.walls:
            out["walls"] = [_plain(w) for w in self.walls]
        if self.spheres:
            out["spheres"] = [s.to_dict() for s in self.spheres]
        if self.forces:
            out["forces"] = [f.to_dict() for f in self.forces]
        if self.dirichlet:
            out["dirichlet"] = [d.to_dict() for d in self.dirichlet]
        if self.triggers:
            out["triggers"] = [t.to_dict() for t in self.triggers]
        out["output"] = self.output.to_dict()
        return out


def _plain(obj: Any) -> dict[str, Any]:
    """Fields of a flat dataclass without ``None`` values, tuples as lists."""
    out = {}
    for name in obj.__dataclass_fields__:
        value = getattr(obj, name)
        if value is None:
            continue
        out[name] = list(value) if isinstance(value, tuple) else value
    return out


def _is_num(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _fmt_vec(v: Any) -> str:
    return "(" + ", ".join(f"{float(x):g}" for x in v) + ")"


def _read_indices(path: Path) -> np.ndarray:
    """0-based vertex indices from a text file (whitespace/comma separated, ``#`` comments)."""
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise SceneError(f"cannot read vertex indices from {path}: {exc}") from None
    tokens = [t for line in text.splitlines() for t in line.split("#")[0].replace(",", " ").split()]
    try:
        idx = np.array([int(t) for t in tokens], dtype=np.int64)
    except ValueError as exc:
        raise SceneError(f"{path}: vertex indices must be integers ({exc})") from None
    if idx.size and idx.min() < 0:
        raise SceneError(f"{path}: vertex indices must be >= 0, got {idx.min()}")
    return idx


def _read_values(path: Path) -> np.ndarray:
    """Per-vertex indicator values from a ``.npy`` file or a text file (whitespace/comma
    separated, ``#`` comments): finite, >= 0, not all zero."""
    try:
        if path.suffix.lower() == ".npy":
            vals = np.load(path, allow_pickle=False)
        else:
            text = path.read_text()
            lines = [line.split("#")[0].replace(",", " ") for line in text.splitlines()]
            tokens = [t for line in lines for t in line.split()]
            vals = np.array([float(t) for t in tokens], dtype=np.float64)
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise SceneError(f"cannot read indicator values from {path}: {exc}") from None
    if vals.dtype.kind not in "biuf" or vals.ndim != 1:
        raise SceneError(
            f"{path}: indicator values must be a 1-D array of real numbers, got "
            f"shape {vals.shape} of dtype {vals.dtype}"
        )
    vals = vals.astype(np.float64)
    if vals.size == 0:
        raise SceneError(f"{path}: no indicator values")
    from fem_lb.registration import check_indicator_values

    try:
        return check_indicator_values(vals, f"{path}: indicator")
    except ValueError as exc:
        raise SceneError(str(exc)) from None
