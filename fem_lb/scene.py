r"""Scene files: TOML -> validated, typed, immutable dataclasses.

A *scene* describes one simulation of the paper's method (Zhu, Li, Wang): the object, its
material, the examples that guide it (Secs. 4-7), the environment (gravity, ground, walls,
kinematic spheres, user drags, clamps, set-switching triggers; Sec. 8) and the output.
This module only parses, validates, resolves paths and describes; it simulates nothing
and never calls a mesh generator. Nothing in a scene file is executed: there is no
``eval`` and no import named by the file; generator and deformation names are looked up
in the fixed whitelists :data:`GENERATORS` and :data:`DEFORMS`.

Usage::

    scene = load_scene("scenes/bar_twist.toml")
    print(scene.describe())
    scene.ground is None          # True: no [ground] table -> no ground term

Conventions: SI units, **z is up**; mesh and vertex-file paths are relative to the scene
file's directory (absolute paths are kept); ``[output] dir`` is relative to the working
directory at run time. Indices (``regions.examples``) are 0-based positions in the
``[[examples]]`` array. Angles are in **degrees**. Only what a scene lists is active: a
missing optional table gives ``None`` (or an empty tuple for arrays of tables), and the
body assembles no term for it.

Schema (every table optional unless marked *required*; ``float`` accepts a TOML integer,
``int`` does not accept a float or a boolean; a *source* is either ``mesh = "file"`` or
``generator = "<name>"`` with ``params = {...}``; a *region* is either
``{vertices = "file.txt"}``, a text file of 0-based vertex indices, or
``{box = [[xmin, ymin, zmin], [xmax, ymax, zmax]]}``, an axis-aligned box in rest
coordinates with min <= max; in ``correspondences`` also ``{indicator = "file.npy"}``, an
indicator function given directly: a ``.npy`` (or text) file of one non-negative value per
vertex, not all zero -- per vertex of the object's tet mesh / of the example's mesh, in the
numbering of vertex files):

=================  ========================  =======================================================
Table              Key                       Type, range and default
=================  ========================  =======================================================
``[object]``       (*required*)              the simulated body: a source with exactly one of
                   ``mesh``                  path of a tetrahedral mesh (``.msh``, ``.vtu``)
                   ``generator``             ``"cuboid_bar"`` or ``"cylinder_bar"`` (built with
                                             ``volume=True``; ``order`` must be 1)
                   ``params``                table, keys from the generator's signature
                                             (``volume`` excluded; defaults: the signature's);
                                             float params > 0, ``order`` in 1..3
                   ``surface_h``             float > 0; mesh size of a separate surface mesh for
                                             the eigenfunctions (generator only); default: the
                                             boundary of the tet mesh
``[material]``     ``model``                 ``"linear"`` | ``"stvk"`` | ``"stable_neo_hookean"``
                                             (default ``"stable_neo_hookean"``)
                   ``E``                     float > 0, Young's modulus (Pa), default 1e7
                   ``nu``                    float, 0 <= nu < 0.5, default 0.3
                   ``rho``                   float > 0, density (kg/m^3), default 1000
                   ``mass_damping``          float >= 0, Rayleigh :math:`a_m` (1/s), default 0
                   ``stiffness_damping``     float >= 0, Rayleigh :math:`a_k` (s), default 0
                                             (damping matrix :math:`a_m M + a_k K`, K the
                                             material's rest stiffness)
``[shape_space]``  ``m``                     int >= 1, number of eigenfunctions, default 14
                   ``alpha``                 float >= 0, control stiffness scale, default 1
                   ``lumped``                bool, lumped LB mass (paper Eq. 5), default false
                   ``rotation_invariant``    bool, default true
                   ``transfer``              ``"kernel"`` | ``"volumetric"`` (surface -> volume
                                             displacement distribution, Sec. 5.3), default kernel
                   ``kernel_radius``         float > 0, optional (only with ``"kernel"``)
                   ``registration``          ``"none"`` | ``"signs"`` | ``"procrustes"`` |
                                             ``"coupled"`` (default ``"coupled"``)
                   ``mu``                    float > 0, registration data weight, default 1
                   ``initial_set``           string, the example set active at t = 0 (must
                                             exist); default: the set of the first example
``[[examples]]``   source keys               ``mesh`` (tet or surface mesh: ``.msh``, ``.vtu``,
                                             ``.vtk``, ``.obj``, ``.off``, ``.stl``, ``.ply``) or
                                             ``generator`` + ``params`` (built as a surface)
                   ``deform``                table, generator sources only, see :data:`DEFORMS`:
                                             ``{type = "twist", angle, axis = "x"}``,
                                             ``{type = "bend", angle, axis = "y"|"z"}``,
                                             ``{type = "twist_bend", twist, bend,
                                             axis = "y"|"z"}``,
                                             ``{type = "scale", factor = f | [fx, fy, fz]}``
                   ``mode``                  ``"absolute"`` | ``"relative"`` (default absolute)
                   ``rest``                  source table (with its own ``deform``); required by
                                             ``"relative"``, refused by ``"absolute"``
                   ``correspondences``       array of ``{object = <region>, example = <region>}``
                                             (regions may be ``indicator`` files)
                   ``set``                   string, example-set name, default ``"default"``
``[[regions]]``    ``name``                  string (*required*, unique): a local region (Sec. 7)
                   ``box`` | ``vertices``    the region (exactly one)
                   ``examples``              array of example indices, or a set name (default
                                             ``"default"``)
                   ``local_eigenfunctions``  bool, eigenfunctions of the region (true) or the
                                             region masked on the global ones (false, default)
                   ``example_region``        region on the examples' own meshes (examples not on
                                             the object's mesh); default: the region's box
``[time]``         ``h``                     float > 0, step (s), default 0.005
                   ``duration``              float > 0 (s); or
                   ``steps``                 int > 0; at most one of the two (default
                                             duration 1.0)
                   ``max_halvings``          int >= 0, default 4
``[solver]``       ``refresh_ratio``         float, 0 < r < 1: reuse the Jacobian while the
                                             residual contracts by r per Newton iteration; or
                                             ``"none"``: full Newton (default: the body's)
                   ``velocity_tol``          float >= 0: Newton increment tolerance in body
                                             lengths per second; or ``"none"``: PETSc's
                                             rtol/atol only (default: the body's, 1e-5)
                   other ``name = value``    PETSc options of the step's SNES without the
                                             prefix, e.g. ``snes_rtol = 1e-8``; values string,
                                             integer, float or boolean
``[gravity]``      ``g``                     3 floats (m/s^2), default ``[0, 0, -9.81]``
``[ground]``       ``height``                float, plane z >= height, default 0
                   ``kappa``                 float > 0, penalty (Pa/m), default 1e7
                   ``friction``              float >= 0, Coulomb coefficient, default 0
                                             (smoothed, normal force lagged one step)
                   ``slip_velocity``         float > 0, friction regularisation (m/s),
                                             default 1e-3
``[[walls]]``      ``normal``                3 floats, nonzero (*required*), into the free side
                   ``offset``                float, half-space normal . x >= offset, default 0
                   ``kappa``                 float > 0, default 1e7
``[[spheres]]``    ``radius``                float > 0 (*required*): kinematic obstacle
                   ``kappa``                 float > 0, default 1e7
                   ``path``                  (*required*) ``{type = "linear", start = [3],
                                             velocity = [3] (default 0)}`` or ``{type =
                                             "keyframes", times = [...], positions = [[3], ...]}``
                                             (times strictly increasing, as many positions;
                                             piecewise linear, held constant outside)
``[[forces]]``     ``region``                region (*required*): user drag (Fig. 8)
                   ``force``                 3 floats (*required*), body force density
                                             **N/m^3** (per unit rest volume)
                   ``t_start``               float >= 0, default 0
                   ``t_end``                 float > t_start, default ``inf``; active for
                                             t_start <= t < t_end
``[[dirichlet]]``  ``region``                region (*required*)
                   ``value``                 3 floats, displacement (m) at t = 0, default zero
                   ``velocity``              3 floats (m/s), default zero: the region moves as
                                             ``value + velocity * t``
``[[triggers]]``   ``when``                  (*required*) ``{centroid_axis = "x"|"y"|"z",
                                             crosses = float, direction = "up"|"down"|
                                             "either" (default)}``: the body's centroid
                                             coordinate crosses the value (Fig. 11)
                   ``then``                  (*required*) ``{example_set = "name"}`` (must exist)
``[output]``       ``dir``                   string, default ``"out/<scene file stem>"``
                   ``vtx``                   bool, VTX (.bp) output, default true
                   ``png``                   bool, default true
                   ``csv``                   bool, default true
                   ``every``                 int >= 1, frame stride, default 1
=================  ========================  =======================================================

Deformations (of the generator's rest shape; the bars lie along x from 0 to ``length``
with the cross-section centred on the x axis; ``L`` = the generator's ``length``):

* ``twist``: the cross-section at ``x`` turns about the x axis by ``angle * x / L``
  (right-hand rule), so the end ``x = L`` is turned by ``angle``;
* ``bend``: the bar axis becomes a circular arc of length ``L`` whose tangent turns by
  ``angle`` about ``axis`` (right-hand rule; a positive bend about ``y`` curves the bar
  towards -z); cross-sections stay planar and normal to the arc;
* ``twist_bend``: ``twist`` by the angle ``twist``, then ``bend`` by the angle ``bend``
  about ``axis`` (the coupled twist and bend of paper Fig. 14);
* ``scale``: ``x -> factor * x`` about the origin (per component for 3 factors > 0).

Errors are :class:`SceneError` (a :class:`ValueError`) with one line naming the file, the
table (e.g. ``[examples[1].deform]``) and the key: unknown keys (with the valid keys of
that table), wrong types (expected and got), out-of-range values, missing files (their
resolved path), TOML syntax errors (with the line) and missing required tables or keys.
"""

from __future__ import annotations

import inspect
import math
import re
import tomllib
import typing
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fem_lb.meshes import bars

__all__ = [
    "DEFORMS",
    "GENERATORS",
    "Correspondence",
    "Deform",
    "Dirichlet",
    "Example",
    "Force",
    "FrozenMap",
    "Gravity",
    "Ground",
    "KeyframePath",
    "LinearPath",
    "LocalRegion",
    "Material",
    "MeshSource",
    "ObjectSpec",
    "Output",
    "Region",
    "Scene",
    "SceneError",
    "ShapeSpace",
    "Sphere",
    "Time",
    "Trigger",
    "Wall",
    "load_scene",
    "parse_scene",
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
MATERIAL_MODELS = ("stable_neo_hookean", "linear", "stvk")
TRANSFERS = ("kernel", "volumetric")
REGISTRATIONS = ("none", "signs", "procrustes", "coupled")
EXAMPLE_MODES = ("absolute", "relative")
TRIGGER_DIRECTIONS = ("up", "down", "either")
AXES = ("x", "y", "z")
#: Mesh file formats accepted for the object (tetrahedral) and for examples / rests.
OBJECT_MESH_SUFFIXES = (".msh", ".vtu")
EXAMPLE_MESH_SUFFIXES = (".msh", ".vtu", ".vtk", ".obj", ".off", ".stl", ".ply")
#: Default penalty stiffness of ground, walls and spheres (Pa/m); see fem_lb.forms.contact.
DEFAULT_KAPPA = 1e7
#: Default friction regularisation velocity (m/s), as fem_lb.body.DEFAULT_SLIP_VELOCITY.
DEFAULT_SLIP_VELOCITY = 1e-3
#: ``[solver]`` value that switches a body feature off: ``refresh_ratio = "none"`` asks for
#: full Newton, ``velocity_tol = "none"`` for PETSc's tests alone.
OFF = "none"
FULL_NEWTON = OFF
DEFAULT_SET = "default"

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


# ---------------------------------------------------------------------------------------
# parsing
# ---------------------------------------------------------------------------------------
_REQUIRED = object()
_TOML_TYPES: tuple[tuple[type, str], ...] = (
    (bool, "a boolean"),
    (int, "an integer"),
    (float, "a float"),
    (str, "a string"),
    (list, "an array"),
    (dict, "a table"),
)


def _toml_type(value: Any) -> str:
    for tp, name in _TOML_TYPES:
        if isinstance(value, tp):
            return name
    return f"a {type(value).__name__}"  # dates and times


def _shown(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


class _Ctx:
    """The scene file being read: its name for messages and its directory for paths."""

    def __init__(self, path: Path):
        self.name = str(path)
        self.base = path.resolve().parent

    def error(self, where: str, msg: str) -> SceneError:
        return SceneError(f"{self.name}: [{where}] {msg}" if where else f"{self.name}: {msg}")


class _Table:
    """Typed, checked access to one TOML table (unknown keys are refused at once)."""

    def __init__(self, ctx: _Ctx, where: str, data: Any, valid: tuple[str, ...]):
        self.ctx, self.where = ctx, where
        if not isinstance(data, dict):
            raise ctx.error(where, f"expected a table, got {_toml_type(data)}")
        self.data = data
        for key in data:
            if key not in valid:
                raise ctx.error(
                    where, f"unknown key '{key}'; valid keys: {', '.join(sorted(valid))}"
                )

    def __contains__(self, key: str) -> bool:
        return key in self.data

    def error(self, msg: str) -> SceneError:
        return self.ctx.error(self.where, msg)

    def sub(self, key: str) -> str:
        return f"{self.where}.{key}" if self.where else key

    def _get(self, key: str, default: Any) -> Any:
        if key in self.data:
            return self.data[key]
        if default is _REQUIRED:
            raise self.error(f"missing required key '{key}'")
        return default

    def _type_error(self, key: str, expected: str, value: Any) -> SceneError:
        return self.error(f"{key}: expected {expected}, got {_toml_type(value)} ({_shown(value)})")

    def _check_float(
        self,
        key: str,
        v: float,
        gt: float | None,
        ge: float | None,
        lt: float | None,
        finite: bool,
    ) -> float:
        if math.isnan(v) or (finite and math.isinf(v)):
            raise self.error(f"{key} must be finite, got {v}")
        if gt is not None and not v > gt:
            raise self.error(f"{key} must be > {gt:g}, got {v:g}")
        if ge is not None and not v >= ge:
            raise self.error(f"{key} must be >= {ge:g}, got {v:g}")
        if lt is not None and not v < lt:
            raise self.error(f"{key} must be < {lt:g}, got {v:g}")
        return v

    def float_(
        self,
        key: str,
        default: Any = _REQUIRED,
        *,
        gt: float | None = None,
        ge: float | None = None,
        lt: float | None = None,
        finite: bool = True,
    ) -> Any:
        v = self._get(key, default)
        if key not in self.data:
            return v
        if not _is_num(v):
            raise self._type_error(key, "a float", v)
        return self._check_float(key, float(v), gt, ge, lt, finite)

    def int_(self, key: str, default: Any = _REQUIRED, *, ge: int | None = None) -> Any:
        v = self._get(key, default)
        if key not in self.data:
            return v
        if isinstance(v, bool) or not isinstance(v, int):
            raise self._type_error(key, "an integer", v)
        if ge is not None and v < ge:
            raise self.error(f"{key} must be >= {ge}, got {v}")
        return v

    def bool_(self, key: str, default: Any = _REQUIRED) -> Any:
        v = self._get(key, default)
        if key in self.data and not isinstance(v, bool):
            raise self._type_error(key, "a boolean", v)
        return v

    def str_(self, key: str, default: Any = _REQUIRED, choices: tuple[str, ...] = ()) -> Any:
        v = self._get(key, default)
        if key not in self.data:
            return v
        if not isinstance(v, str):
            raise self._type_error(key, "a string", v)
        if choices and v not in choices:
            raise self.error(f"{key} = {v!r} is not one of {', '.join(repr(c) for c in choices)}")
        return v

    def vec3(self, key: str, default: Any = _REQUIRED, *, nonzero: bool = False) -> Any:
        v = self._get(key, default)
        if key not in self.data:
            return v
        return _vec3(self, key, v, nonzero=nonzero)

    def table(self, key: str, valid: tuple[str, ...], default: Any = _REQUIRED) -> Any:
        v = self._get(key, default)
        if key not in self.data:
            return v
        return _Table(self.ctx, self.sub(key), v, valid)

    def array(self, key: str, default: Any = _REQUIRED) -> Any:
        v = self._get(key, default)
        if key in self.data and not isinstance(v, list):
            raise self._type_error(key, "an array", v)
        return v


def _vec3(t: _Table, key: str, v: Any, *, nonzero: bool = False) -> Vec3:
    if not isinstance(v, list) or len(v) != 3 or not all(_is_num(x) for x in v):
        raise t._type_error(key, "an array of 3 floats", v)
    out = tuple(float(x) for x in v)
    if not all(math.isfinite(x) for x in out):
        raise t.error(f"{key} must be finite, got {list(out)}")
    if nonzero and not any(out):
        raise t.error(f"{key} must be nonzero")
    return out  # type: ignore[return-value]


def _resolve(t: _Table, key: str, raw: str, suffixes: tuple[str, ...] | None) -> Path:
    path = Path(raw).expanduser()
    path = (path if path.is_absolute() else t.ctx.base / path).resolve()
    if suffixes is not None and path.suffix.lower() not in suffixes:
        raise t.error(
            f"{key}: unsupported mesh format '{path.suffix}' of {raw!r} "
            f"(expected one of {', '.join(suffixes)})"
        )
    if not path.is_file():
        raise t.error(f"{key}: file not found: {path}")
    return path


def _region(t: _Table, *, indicator: bool = False) -> Region:
    """A region from a table that has exactly one of ``box`` / ``vertices`` (/ ``indicator``
    where allowed: in correspondences)."""
    kinds = ("box", "vertices", "indicator") if indicator else ("box", "vertices")
    has = [k for k in kinds if k in t]
    if len(has) != 1:
        names = " or ".join(repr(k) for k in kinds)
        raise t.error(
            f"a region needs exactly one of {names}"
            + (f" ({' and '.join(has)} given)" if len(has) >= 2 else "")
        )
    if has[0] == "indicator":
        path = _resolve(t, "indicator", t.str_("indicator"), None)
        try:
            _read_values(path)
        except SceneError as exc:
            raise t.error(f"indicator: {exc}") from None
        return Region(indicator=path)
    if has[0] == "vertices":
        path = _resolve(t, "vertices", t.str_("vertices"), None)
        try:
            n = _read_indices(path).size
        except SceneError as exc:
            raise t.error(f"vertices: {exc}") from None
        if n == 0:
            raise t.error(f"vertices: no vertex indices in {path}")
        return Region(vertices=path)
    box = t.data["box"]
    if not isinstance(box, list) or len(box) != 2:
        raise t._type_error("box", "[[xmin, ymin, zmin], [xmax, ymax, zmax]]", box)
    lo, hi = _vec3(t, "box", box[0]), _vec3(t, "box", box[1])
    if any(a > b for a, b in zip(lo, hi, strict=True)):
        raise t.error(f"box min {list(lo)} exceeds max {list(hi)}")
    return Region(box=(lo, hi))


def _region_table(parent: _Table, key: str, *, indicator: bool = False) -> Region:
    keys = ("box", "vertices", "indicator") if indicator else ("box", "vertices")
    return _region(parent.table(key, keys), indicator=indicator)


def _generator_params(t: _Table, name: str, *, volume: bool) -> FrozenMap:
    fn = GENERATORS[name]
    sig = inspect.signature(fn)
    try:
        hints = typing.get_type_hints(fn)
    except Exception:  # pragma: no cover - unresolvable annotations
        hints = {}
    valid = tuple(p for p in sig.parameters if p not in RESERVED_GENERATOR_PARAMS and p != "return")
    ptab = t.table("params", valid, default={})
    if isinstance(ptab, dict):
        return FrozenMap()
    params: dict[str, Any] = {}
    for key in ptab.data:
        default = sig.parameters[key].default
        kind = hints.get(key, type(default))
        if kind is bool:
            params[key] = ptab.bool_(key)
        elif kind is int:
            params[key] = ptab.int_(key, ge=1)
        else:
            params[key] = ptab.float_(key, gt=0.0)
    if "order" in params:
        if params["order"] not in (1, 2, 3):
            raise ptab.error(f"order must be 1, 2 or 3, got {params['order']}")
        if volume and params["order"] != 1:
            raise ptab.error("order must be 1 for the object's tetrahedral mesh")
    return FrozenMap(params)


def _deform(parent: _Table) -> Deform:
    where, data = parent.sub("deform"), parent.data["deform"]
    if not isinstance(data, dict):
        raise parent._type_error("deform", "a table", data)
    if "type" not in data:
        raise parent.ctx.error(where, "missing required key 'type'")
    kind = data["type"]
    if not isinstance(kind, str) or kind not in DEFORMS:
        raise parent.ctx.error(
            where, f"unknown deform type {_shown(kind)}; valid types: {', '.join(sorted(DEFORMS))}"
        )
    t = _Table(parent.ctx, where, data, ("type", *DEFORMS[kind]))
    if kind == "scale":
        f = t.data.get("factor", _REQUIRED)
        if f is _REQUIRED:
            raise t.error("missing required key 'factor'")
        fac = (float(f),) * 3 if _is_num(f) else _vec3(t, "factor", f)
        if not all(math.isfinite(x) and x > 0 for x in fac):
            raise t.error(f"factor must be > 0, got {f}")
        return Deform("scale", factor=fac)
    axes = DEFORM_AXES[kind]
    if kind == "twist_bend":
        return Deform(kind, angle=t.float_("twist"), axis=t.str_("axis", axes[0], axes),
                      bend=t.float_("bend"))  # fmt: skip
    return Deform(kind, angle=t.float_("angle"), axis=t.str_("axis", axes[0], axes))


_SOURCE_KEYS = ("mesh", "generator", "params")


def _source(t: _Table, *, volume: bool, deformable: bool) -> MeshSource:
    has = [k for k in ("mesh", "generator") if k in t]
    if len(has) != 1:
        raise t.error(
            "needs exactly one of 'mesh' or 'generator'" + (" (both given)" if has else "")
        )
    if has[0] == "mesh":
        for key in ("params", "deform"):
            if key in t:
                raise t.error(f"'{key}' needs a 'generator' (not a mesh file)")
        suffixes = OBJECT_MESH_SUFFIXES if volume else EXAMPLE_MESH_SUFFIXES
        return MeshSource(path=_resolve(t, "mesh", t.str_("mesh"), suffixes))
    name = t.str_("generator")
    if name not in GENERATORS:
        raise t.error(
            f"unknown generator {name!r}; valid generators: {', '.join(sorted(GENERATORS))}"
        )
    params = _generator_params(t, name, volume=volume)
    deform = None
    if deformable and "deform" in t:
        deform = _deform(t)
    return MeshSource(generator=name, params=params, deform=deform)


def _object(ctx: _Ctx, data: Any) -> ObjectSpec:
    t = _Table(ctx, "object", data, (*_SOURCE_KEYS, "surface_h"))
    src = _source(t, volume=True, deformable=False)
    surface_h = t.float_("surface_h", None, gt=0.0)
    if surface_h is not None and src.generator is None:
        raise t.error("surface_h needs a 'generator' (a mesh file cannot be remeshed)")
    return ObjectSpec(src, surface_h)


def _material(ctx: _Ctx, data: Any) -> Material:
    if isinstance(data, dict) and "damping" in data:
        raise ctx.error(
            "material",
            "damping: use mass_damping (a_m, 1/s) and/or stiffness_damping (a_k, s), the "
            "Rayleigh coefficients of the damping matrix a_m M + a_k K",
        )
    valid = ("model", "E", "nu", "rho", "mass_damping", "stiffness_damping")
    t = _Table(ctx, "material", data, valid)
    d = Material()
    return Material(
        model=t.str_("model", d.model, MATERIAL_MODELS),
        E=t.float_("E", d.E, gt=0.0),
        nu=t.float_("nu", d.nu, ge=0.0, lt=0.5),
        rho=t.float_("rho", d.rho, gt=0.0),
        mass_damping=t.float_("mass_damping", d.mass_damping, ge=0.0),
        stiffness_damping=t.float_("stiffness_damping", d.stiffness_damping, ge=0.0),
    )


def _shape_space(ctx: _Ctx, data: Any) -> ShapeSpace:
    d = ShapeSpace()
    t = _Table(ctx, "shape_space", data, tuple(d.__dataclass_fields__))
    ss = ShapeSpace(
        m=t.int_("m", d.m, ge=1),
        alpha=t.float_("alpha", d.alpha, ge=0.0),
        lumped=t.bool_("lumped", d.lumped),
        rotation_invariant=t.bool_("rotation_invariant", d.rotation_invariant),
        transfer=t.str_("transfer", d.transfer, TRANSFERS),
        kernel_radius=t.float_("kernel_radius", None, gt=0.0),
        registration=t.str_("registration", d.registration, REGISTRATIONS),
        mu=t.float_("mu", d.mu, gt=0.0),
        initial_set=t.str_("initial_set", None),
    )
    if ss.kernel_radius is not None and ss.transfer != "kernel":
        raise t.error("kernel_radius only applies to transfer = 'kernel'")
    return ss


def _array_of_tables(ctx: _Ctx, name: str, data: Any) -> list[tuple[str, Any]]:
    if not isinstance(data, list):
        raise ctx.error(name, f"expected an array of tables ([[{name}]]), got {_toml_type(data)}")
    return [(f"{name}[{i}]", item) for i, item in enumerate(data)]


def _example(ctx: _Ctx, where: str, data: Any) -> Example:
    valid = (*_SOURCE_KEYS, "deform", "mode", "rest", "correspondences", "set")
    t = _Table(ctx, where, data, valid)
    src = _source(t, volume=False, deformable=True)
    mode = t.str_("mode", "absolute", EXAMPLE_MODES)
    rest = None
    if mode == "relative":
        if "rest" not in t:
            raise t.error("mode = 'relative' needs a 'rest' table (mesh or generator)")
        rest = _source(t.table("rest", (*_SOURCE_KEYS, "deform")), volume=False, deformable=True)
    elif "rest" in t:
        raise t.error("'rest' is only used with mode = 'relative'")
    corr = []
    for i, item in enumerate(t.array("correspondences", [])):
        ct = _Table(ctx, f"{where}.correspondences[{i}]", item, ("object", "example"))
        corr.append(
            Correspondence(
                _region_table(ct, "object", indicator=True),
                _region_table(ct, "example", indicator=True),
            )
        )
    name = t.str_("set", DEFAULT_SET)
    if not name:
        raise t.error("set must be a nonempty string")
    return Example(src, mode, rest, tuple(corr), name)


def _local_region(
    ctx: _Ctx, where: str, data: Any, n_examples: int, sets: dict[str, tuple[int, ...]]
) -> LocalRegion:
    t = _Table(
        ctx,
        where,
        data,
        ("name", "box", "vertices", "examples", "local_eigenfunctions", "example_region"),
    )
    name = t.str_("name")
    region = _region(t)
    raw = t._get("examples", DEFAULT_SET)
    if n_examples == 0:
        raise t.error("local regions need [[examples]]")
    if isinstance(raw, str):
        if raw not in sets:
            raise t.error(f"examples: unknown example set {raw!r}; sets: {', '.join(sorted(sets))}")
        examples: tuple[int, ...] | str = raw
        indices = sets[raw]
    elif (
        isinstance(raw, list)
        and raw
        and all(isinstance(i, int) and not isinstance(i, bool) for i in raw)
    ):
        bad = [i for i in raw if not 0 <= i < n_examples]
        if bad:
            raise t.error(f"examples: index {bad[0]} out of range 0..{n_examples - 1}")
        if len(set(raw)) != len(raw):
            raise t.error("examples: repeated index")
        examples = indices = tuple(raw)
    else:
        raise t._type_error("examples", "a set name or a nonempty array of integers", raw)
    example_region = _region_table(t, "example_region") if "example_region" in t else None
    return LocalRegion(
        name, region, examples, indices, t.bool_("local_eigenfunctions", False), example_region
    )


def _time(ctx: _Ctx, data: Any) -> Time:
    t = _Table(ctx, "time", data, ("h", "duration", "steps", "max_halvings"))
    d = Time()
    if "duration" in t and "steps" in t:
        raise t.error("give either 'duration' or 'steps', not both")
    steps = t.int_("steps", None, ge=1)
    duration = t.float_("duration", None if steps is not None else d.duration, gt=0.0)
    return Time(
        h=t.float_("h", d.h, gt=0.0),
        duration=duration,
        steps=steps,
        max_halvings=t.int_("max_halvings", d.max_halvings, ge=0),
    )


_PETSC_KEY = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")


#: the options prefix of the body's SNES (fem_lb.body.SNES_PREFIX), refused in keys
_SNES_PREFIX = "fem_lb_snes_"


def _float_or_none(ctx: _Ctx, key: str, value: Any, *, lo: float, open_hi: float | None):
    """``[solver] key``: the string ``"none"`` or a float in ``[lo, open_hi)`` (``lo``
    excluded when ``open_hi`` is set: the refresh ratio's open interval)."""
    want = f"a float in ({lo:g}, {open_hi:g})" if open_hi is not None else f"a float >= {lo:g}"
    if isinstance(value, str):
        if value != OFF:
            raise ctx.error("solver", f"{key}: expected {want} or 'none', got {value!r}")
        return value
    if not _is_num(value):
        raise ctx.error("solver", f"{key}: expected {want} or 'none', got {_toml_type(value)}")
    v = float(value)
    ok = (lo < v < open_hi) if open_hi is not None else (math.isfinite(v) and v >= lo)
    if not ok:
        raise ctx.error("solver", f"{key} must be {want}, got {value}")
    return v


def _solver(ctx: _Ctx, data: Any) -> tuple[FrozenMap, float | str | None, float | str | None]:
    if not isinstance(data, dict):
        raise ctx.error("solver", f"expected a table, got {_toml_type(data)}")
    data = dict(data)
    ratio = vtol = None
    if "refresh_ratio" in data:
        ratio = _float_or_none(ctx, "refresh_ratio", data.pop("refresh_ratio"), lo=0.0,
                               open_hi=1.0)  # fmt: skip
    if "velocity_tol" in data:
        vtol = _float_or_none(ctx, "velocity_tol", data.pop("velocity_tol"), lo=0.0, open_hi=None)
    for key, value in data.items():
        if not _PETSC_KEY.match(key):
            raise ctx.error(
                "solver", f"{key!r} is not a PETSc option name (no leading '-', no prefix)"
            )
        if key.startswith(_SNES_PREFIX) or key.startswith("fem_lb_"):
            raise ctx.error("solver", f"{key!r}: write options without the prefix {_SNES_PREFIX!r}")
        if not isinstance(value, str | int | float):  # bool is an int
            raise ctx.error(
                "solver",
                f"{key}: expected a string, integer, float or boolean, got {_toml_type(value)}",
            )
    return FrozenMap(data), ratio, vtol


def _sphere(ctx: _Ctx, where: str, data: Any) -> Sphere:
    t = _Table(ctx, where, data, ("radius", "kappa", "path"))
    radius = t.float_("radius", gt=0.0)
    kappa = t.float_("kappa", DEFAULT_KAPPA, gt=0.0)
    pdata = t._get("path", _REQUIRED)
    kind = pdata.get("type") if isinstance(pdata, dict) else None
    if kind == "linear":
        p = t.table("path", ("type", "start", "velocity"))
        path: LinearPath | KeyframePath = LinearPath(
            p.vec3("start"), p.vec3("velocity", (0.0, 0.0, 0.0))
        )
    elif kind == "keyframes":
        p = t.table("path", ("type", "times", "positions"))
        times = p.array("times")
        if not times or not all(_is_num(x) for x in times):
            raise p._type_error("times", "a nonempty array of floats", times)
        times_f = tuple(float(x) for x in times)
        if any(not b > a for a, b in zip(times_f, times_f[1:], strict=False)):
            raise p.error(f"times must be strictly increasing, got {list(times_f)}")
        positions = p.array("positions")
        if len(positions) != len(times_f):
            raise p.error(
                f"positions: {len(positions)} entries for {len(times_f)} times (must match)"
            )
        path = KeyframePath(
            times_f, tuple(_vec3(p, f"positions[{i}]", x) for i, x in enumerate(positions))
        )
    elif isinstance(pdata, dict) and "type" not in pdata:
        raise ctx.error(f"{where}.path", "missing required key 'type' ('linear' or 'keyframes')")
    elif isinstance(pdata, dict):
        raise ctx.error(
            f"{where}.path", f"type must be 'linear' or 'keyframes', got {_shown(kind)}"
        )
    else:
        raise t._type_error("path", "a table", pdata)
    return Sphere(radius, path, kappa)


def _force(ctx: _Ctx, where: str, data: Any) -> Force:
    t = _Table(ctx, where, data, ("region", "force", "t_start", "t_end"))
    t_start = t.float_("t_start", 0.0, ge=0.0)
    t_end = t.float_("t_end", math.inf, gt=t_start, finite=False)
    return Force(_region_table(t, "region"), t.vec3("force"), t_start, t_end)


def _dirichlet(ctx: _Ctx, where: str, data: Any) -> Dirichlet:
    t = _Table(ctx, where, data, ("region", "value", "velocity"))
    zero = (0.0, 0.0, 0.0)
    return Dirichlet(_region_table(t, "region"), t.vec3("value", zero), t.vec3("velocity", zero))


def _trigger(ctx: _Ctx, where: str, data: Any, sets: dict[str, tuple[int, ...]]) -> Trigger:
    t = _Table(ctx, where, data, ("when", "then"))
    w = t.table("when", ("centroid_axis", "crosses", "direction"))
    th = t.table("then", ("example_set",))
    name = th.str_("example_set")
    if name not in sets:
        raise th.error(
            f"example_set {name!r} is not an example set; sets: "
            + (", ".join(sorted(sets)) or "none (no [[examples]])")
        )
    return Trigger(
        centroid_axis=w.str_("centroid_axis", choices=AXES),
        crosses=w.float_("crosses"),
        example_set=name,
        direction=w.str_("direction", "either", TRIGGER_DIRECTIONS),
    )


def _output(ctx: _Ctx, data: Any, stem: str) -> Output:
    t = _Table(ctx, "output", data, ("dir", "vtx", "png", "csv", "every"))
    raw = t.str_("dir", None)
    if raw is not None and not raw.strip():
        raise t.error("dir must be a nonempty string")
    return Output(
        dir=Path(raw) if raw is not None else Path("out") / stem,
        vtx=t.bool_("vtx", True),
        png=t.bool_("png", True),
        csv=t.bool_("csv", True),
        every=t.int_("every", 1, ge=1),
    )


def _read_toml(path: Path) -> dict[str, Any]:
    try:
        text = path.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise SceneError(f"{path}: scene file not found ({path.resolve()})") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SceneError(f"{path}: cannot read scene file: {exc}") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        msg = str(exc).splitlines()[0] if str(exc) else "invalid TOML"
        m = re.search(r"line (\d+)", msg)
        line = f":{m.group(1)}" if m else ""
        raise SceneError(f"{path}{line}: TOML syntax error: {msg}") from None


def parse_scene(data: Mapping[str, Any], path: str | Path) -> Scene:
    """Validate an already-parsed TOML document.

    Args:
        data: The document (as :func:`tomllib.loads` returns it).
        path: The scene file it came from: names it in messages, and its directory
            resolves relative paths (the file itself need not exist).

    Returns:
        The validated scene.

    Raises:
        SceneError: On any invalid content.
    """
    path = Path(path)
    ctx = _Ctx(path)
    for key in data:
        if key not in SECTIONS:
            raise ctx.error(
                "", f"unknown section [{key}]; valid sections: {', '.join(sorted(SECTIONS))}"
            )
    for key in SECTIONS:
        if key in data and key not in ARRAY_SECTIONS and not isinstance(data[key], dict):
            raise ctx.error(key, f"expected a table, got {_toml_type(data[key])}")
    if "object" not in data:
        raise ctx.error("", "missing required section [object]")
    obj = _object(ctx, data["object"])
    material = _material(ctx, data.get("material", {}))
    shape_space = _shape_space(ctx, data.get("shape_space", {}))

    def items(name: str) -> list[tuple[str, Any]]:
        return _array_of_tables(ctx, name, data[name]) if name in data else []

    examples = tuple(_example(ctx, w, d) for w, d in items("examples"))
    sets: dict[str, tuple[int, ...]] = {}
    for i, ex in enumerate(examples):
        sets[ex.set] = (*sets.get(ex.set, ()), i)
    if shape_space.initial_set is not None and shape_space.initial_set not in sets:
        raise ctx.error(
            "shape_space",
            f"initial_set {shape_space.initial_set!r} is not an example set; sets: "
            + (", ".join(sorted(sets)) or "none (no [[examples]])"),
        )
    regions = tuple(_local_region(ctx, w, d, len(examples), sets) for w, d in items("regions"))
    names = [r.name for r in regions]
    for n in names:
        if names.count(n) > 1:
            raise ctx.error("regions", f"region name {n!r} is used twice")
    time = _time(ctx, data.get("time", {}))
    solver, refresh_ratio, velocity_tol = _solver(ctx, data.get("solver", {}))
    gravity = None
    if "gravity" in data:
        g = _Table(ctx, "gravity", data["gravity"], ("g",))
        gravity = Gravity(g.vec3("g", Gravity().g))
    ground = None
    if "ground" in data:
        valid = ("height", "kappa", "friction", "slip_velocity")
        t = _Table(ctx, "ground", data["ground"], valid)
        ground = Ground(
            height=t.float_("height", 0.0),
            kappa=t.float_("kappa", DEFAULT_KAPPA, gt=0.0),
            friction=t.float_("friction", 0.0, ge=0.0),
            slip_velocity=t.float_("slip_velocity", DEFAULT_SLIP_VELOCITY, gt=0.0),
        )
        if "slip_velocity" in t and ground.friction == 0.0:
            raise t.error("slip_velocity needs friction > 0")
    walls = []
    for w, d in items("walls"):
        t = _Table(ctx, w, d, ("normal", "offset", "kappa"))
        walls.append(
            Wall(
                normal=t.vec3("normal", nonzero=True),
                offset=t.float_("offset", 0.0),
                kappa=t.float_("kappa", DEFAULT_KAPPA, gt=0.0),
            )
        )
    return Scene(
        path=path.resolve(),
        object=obj,
        material=material,
        shape_space=shape_space,
        examples=examples,
        regions=regions,
        time=time,
        solver=solver,
        gravity=gravity,
        ground=ground,
        walls=tuple(walls),
        spheres=tuple(_sphere(ctx, w, d) for w, d in items("spheres")),
        forces=tuple(_force(ctx, w, d) for w, d in items("forces")),
        dirichlet=tuple(_dirichlet(ctx, w, d) for w, d in items("dirichlet")),
        triggers=tuple(_trigger(ctx, w, d, sets) for w, d in items("triggers")),
        output=_output(ctx, data.get("output", {}), path.stem),
        refresh_ratio=refresh_ratio,
        velocity_tol=velocity_tol,
    )


def load_scene(path: str | Path) -> Scene:
    """Read and validate a TOML scene file (see the module docstring for the schema).

    Args:
        path: The scene file; relative mesh and vertex paths in it are resolved against
            its directory.

    Returns:
        The validated, immutable scene.

    Raises:
        SceneError: Unreadable file, TOML syntax error (with the line) or invalid content.
    """
    path = Path(path)
    return parse_scene(_read_toml(path), path)
