"""Where the scene's shapes come from: mesh sources, deformations, regions and examples.

Paths are already resolved; nothing here builds a mesh (a generator is only named), but
:meth:`Region.indices` and :meth:`Region.values` read their vertex or indicator file.
"""

from __future__ import annotations

import inspect
import math
import typing
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fem_lb.geometry import MESHERS, QUALITIES
from fem_lb.interpolation import DEFAULT_SET
from fem_lb.registration import check_indicator_values
from fem_lb.scene.constants import (
    EXAMPLE_MODES,
    GENERATORS,
    PARTS_CORRESPONDENCES,
    RESERVED_GENERATOR_PARAMS,
    SceneError,
    Vec3,
)
from fem_lb.scene.fields import FrozenMap, format_vec, is_number, key_field

__all__ = [
    "Correspondence",
    "Deform",
    "Example",
    "LocalRegion",
    "MeshSource",
    "ObjectSpec",
    "Region",
    "generator_params",
    "read_indices",
    "read_values",
]


@dataclass(frozen=True)
class Deform:
    """A whitelisted analytic deformation of a generator's rest shape.

    The geometry of each type: ``docs/design/scene.md``.

    Attributes:
        type: ``"twist"``, ``"bend"``, ``"twist_bend"``, ``"scale"``, ``"s_shape"`` or
            ``"wave"``.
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
        """Deformed copy of ``points`` (pure geometry, see ``docs/design/scene.md``).

        Args:
            points: ``(N, 3)`` rest positions of a bar along x from 0 to ``length``.
            length: The bar length ``L``.

        Returns:
            ``(N, 3)`` deformed positions.
        """
        p = np.array(points, dtype=np.float64, copy=True)
        if self.type == "scale":
            return p * np.asarray(self.factor)
        if self.type in ("s_shape", "wave"):
            return _curve(p, length, self.type, math.radians(float(self.angle)), self.axis)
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
            return f"scale {format_vec(self.factor)}"
        if self.type == "twist_bend":
            return f"twist {self.angle:g} deg, then bend {self.bend:g} deg about {self.axis}"
        return f"{self.type} {self.angle:g} deg about {self.axis}"


def _curve(p: np.ndarray, length: float, kind: str, theta: float, axis: str) -> np.ndarray:
    """The bar's axis laid along a planar curve of tangent angle ``phi(x)`` (towards the
    bend direction ``n`` of ``axis``, as :meth:`Deform.apply`'s bend), cross-sections kept
    normal to it: ``s_shape`` turns by ``theta`` over the first half and back over the
    second, ``wave`` has ``phi = theta sin(4 pi x / L)`` (two periods)."""
    if theta == 0.0:
        return p
    s = np.linspace(0.0, length, 4097)
    if kind == "s_shape":
        phi = 2.0 * theta * np.minimum(s, length - s) / length
    else:
        phi = theta * np.sin(4.0 * np.pi * s / length)
    ds = np.diff(s)
    cx = np.concatenate([[0.0], np.cumsum(0.5 * ds * (np.cos(phi[1:]) + np.cos(phi[:-1])))])
    cn = np.concatenate([[0.0], np.cumsum(0.5 * ds * (np.sin(phi[1:]) + np.sin(phi[:-1])))])
    k, sign = (2, -1.0) if axis == "y" else (1, 1.0)
    x = np.clip(p[:, 0], 0.0, length)
    beyond = p[:, 0] - x  # points past the ends continue straight
    ph, px, pn = (np.interp(x, s, v) for v in (phi, cx, cn))
    c, sn = np.cos(ph), np.sin(ph)
    px, pn = px + beyond * c, pn + beyond * sn
    offset = sign * p[:, k]
    p[:, 0] = px - offset * sn
    p[:, k] = sign * (pn + offset * c)
    return p


@dataclass(frozen=True)
class MeshSource:
    """Where a mesh comes from: a file or a whitelisted generator (never called here).

    Attributes:
        path: Resolved mesh file, or ``None`` for a generator.
        generator: Key of :data:`GENERATORS`, or ``None`` for a file.
        params: Generator parameters as given in the scene (defaults not filled in).
        deform: Deformation of the shape (of a mesh file: in its bounding box's frame, the
            bar axis along x from its smallest x, through the centre of y and z).
        pose: Resolved file of the posed shape with the mesh file's vertices and
            triangles (an artist's export), or ``None``.
    """

    path: Path | None = None
    generator: str | None = None
    params: FrozenMap = field(default_factory=FrozenMap)
    deform: Deform | None = None
    pose: Path | None = None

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
        params = generator_params(self.generator).items()
        out = {name: d for name, (_, d) in params if d is not inspect.Parameter.empty}
        out.update(self.params)
        return out

    def to_dict(self) -> dict[str, Any]:
        """The source keys (``mesh`` or ``generator``/``params``/``deform``)."""
        if self.path is not None:
            out: dict[str, Any] = {"mesh": self.path.as_posix()}
        else:
            out = {"generator": self.generator, "params": dict(self.params)}
        if self.pose is not None:
            out["pose"] = self.pose.as_posix()
        if self.deform is not None:
            out["deform"] = self.deform.to_dict()
        return out

    def describe(self) -> str:
        """Short text, e.g. ``cuboid_bar(length=4, h=0.25) + twist 90 deg about x``."""
        if self.path is not None:
            text = str(self.path)
            if self.pose is not None:
                text = f"{text} posed as {self.pose}"
        else:
            params = self.params.items()
            args = ", ".join(f"{k}={v:g}" if is_number(v) else f"{k}={v}" for k, v in params)
            text = f"{self.generator}({args})"
        return text if self.deform is None else f"{text} + {self.deform.describe()}"


@dataclass(frozen=True)
class ObjectSpec:
    """The simulated body (``[object]``).

    Attributes:
        source: Tetrahedral mesh file, triangle surface file (tetrahedralized; its own
            surface is the eigen-surface) or generator (built with ``volume=True``).
        surface_h: Mesh size of a separate eigenfunction surface (``None``: tet boundary).
        tet_h: Target tet edge length of a surface file (``None``: its mean edge length).
        tet_quality: Tet quality of a surface file (``fast``, ``default``, ``high``).
        mesher: Mesher of a surface file: ``auto`` (gmsh for a clean closed manifold,
            else fTetWild), ``gmsh`` or ``tetwild``.
    """

    source: MeshSource
    surface_h: float | None = key_field(None, gt=0.0)
    tet_h: float | None = key_field(None, gt=0.0)
    tet_quality: str = key_field("default", choices=tuple(QUALITIES))
    mesher: str = key_field("auto", choices=MESHERS)

    def to_dict(self) -> dict[str, Any]:
        """The ``[object]`` table."""
        out = self.source.to_dict()
        if self.surface_h is not None:
            out["surface_h"] = self.surface_h
        if self.tet_h is not None:
            out["tet_h"] = self.tet_h
        if self.tet_quality != "default":
            out["tet_quality"] = self.tet_quality
        if self.mesher != "auto":
            out["mesher"] = self.mesher
        return out


@dataclass(frozen=True)
class Region:
    """A vertex selection: a box in rest coordinates or a vertex-index file; in
    correspondences also an indicator file (real per-vertex values, a soft region); in
    correspondences and local regions also a named part of the mesh.

    Attributes:
        box: ``((xmin, ymin, zmin), (xmax, ymax, zmax))`` or ``None``.
        vertices: Resolved path of a text file of 0-based vertex indices, or ``None``.
        indicator: Resolved path of a ``.npy`` or text file of one non-negative value per
            vertex, or ``None`` (only in ``correspondences``).
        part: Name of a part of the mesh (a generator's part labels, ``head``,
            ``left_arm``, ...), or ``None`` (only in ``correspondences`` and
            ``[[regions]]``).
    """

    box: tuple[Vec3, Vec3] | None = None
    vertices: Path | None = None
    indicator: Path | None = None
    part: str | None = None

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
        return read_indices(self.vertices)

    def values(self) -> np.ndarray:
        """The per-vertex values of an indicator-file region (``float64``, validated).

        Raises:
            ValueError: For a box or vertex-file region.
            SceneError: An unreadable file, or values that are not finite, negative or
                all zero (the message names the file).
        """
        if self.indicator is None:
            raise ValueError("values() needs an indicator region")
        return read_values(self.indicator)

    def selection(self) -> Callable[[np.ndarray], np.ndarray] | np.ndarray:
        """What :meth:`fem_lb.body.SoftBody.vertex_mask` takes: a callable or indices."""
        return self.contains if self.box is not None else self.indices()

    def to_dict(self) -> dict[str, Any]:
        """The region table."""
        if self.box is not None:
            return {"box": [list(self.box[0]), list(self.box[1])]}
        if self.indicator is not None:
            return {"indicator": self.indicator.as_posix()}
        if self.part is not None:
            return {"part": self.part}
        return {"vertices": self.vertices.as_posix()}

    def describe(self) -> str:
        """Short text."""
        if self.box is not None:
            return f"box {format_vec(self.box[0])}..{format_vec(self.box[1])}"
        if self.indicator is not None:
            return f"indicator {self.indicator.name}"
        if self.part is not None:
            return f"part {self.part!r}"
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
        by_parts: ``correspondences = "parts"``: every part name that the object's and
            the example's meshes both have is paired (with the automatic regions inside
            the parts); ``correspondences`` is then empty.
    """

    source: MeshSource
    mode: str = key_field("absolute", choices=EXAMPLE_MODES)
    rest: MeshSource | None = None
    correspondences: tuple[Correspondence, ...] = ()
    set: str = DEFAULT_SET
    by_parts: bool = False

    def to_dict(self) -> dict[str, Any]:
        """The example table."""
        out = self.source.to_dict()
        out["mode"] = self.mode
        if self.rest is not None:
            out["rest"] = self.rest.to_dict()
        if self.correspondences:
            out["correspondences"] = [c.to_dict() for c in self.correspondences]
        elif self.by_parts:
            out["correspondences"] = PARTS_CORRESPONDENCES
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


def generator_params(name: str) -> dict[str, tuple[str, Any]]:
    """The ``params`` a whitelisted generator takes, from its signature.

    Args:
        name: A key of :data:`~fem_lb.scene.GENERATORS`.

    Returns:
        Parameter -> (kind, default): kind ``"bool"``, ``"int"`` or ``"float"`` (its
        annotation, else its default's type), default ``inspect.Parameter.empty`` if none;
        in signature order, :data:`~fem_lb.scene.RESERVED_GENERATOR_PARAMS` left out.
    """
    fn = GENERATORS[name]
    try:
        hints = typing.get_type_hints(fn)
    except Exception:  # pragma: no cover - unresolvable annotations
        hints = {}
    out = {}
    for key, p in inspect.signature(fn).parameters.items():
        if key in RESERVED_GENERATOR_PARAMS:
            continue
        kind = hints.get(key, type(p.default))
        out[key] = ("bool" if kind is bool else "int" if kind is int else "float", p.default)
    return out


def _why(exc: BaseException) -> str:
    """One line of an OS or parse error (the path left out: the message names it)."""
    if isinstance(exc, OSError) and exc.strerror:
        return exc.strerror.lower()
    return " ".join(str(exc).split()) or type(exc).__name__


def _read_text(path: Path, what: str) -> str:
    """The text of ``path`` (a UTF-8 byte-order mark skipped), one-line errors."""
    try:
        if path.is_dir():
            raise SceneError(f"cannot read {what} from {path}: is a directory")
        return path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise SceneError(f"cannot read {what} from {path}: {_why(exc)}") from None


def read_indices(path: Path) -> np.ndarray:
    """0-based vertex indices from a text file (whitespace/comma separated, ``#`` comments;
    ``~`` expanded, a UTF-8 byte-order mark skipped).

    Args:
        path: The vertex file.

    Returns:
        The indices (``int64``; may be empty).

    Raises:
        SceneError: An unreadable file, a token that is not an integer, a negative index.
    """
    path = Path(path).expanduser()
    text = _read_text(path, "vertex indices")
    tokens = [t for line in text.splitlines() for t in line.split("#")[0].replace(",", " ").split()]
    try:
        idx = np.array([int(t) for t in tokens], dtype=np.int64)
    except (ValueError, OverflowError) as exc:
        raise SceneError(f"{path}: vertex indices must be integers ({exc})") from None
    if idx.size and idx.min() < 0:
        raise SceneError(f"{path}: vertex indices must be >= 0, got {idx.min()}")
    return idx


def read_values(path: Path) -> np.ndarray:
    """Per-vertex indicator values from a ``.npy`` file or a text file (whitespace/comma
    separated, ``#`` comments).

    Args:
        path: The indicator file.

    Returns:
        The values (``float64``): finite, >= 0, not all zero.

    Raises:
        SceneError: An unreadable file, or values that are not a nonempty 1-D array of
            finite non-negative numbers, not all zero (the message names the file).
    """
    path = Path(path).expanduser()
    if path.suffix.lower() == ".npy":
        try:
            vals = np.load(path, allow_pickle=False)
        except (OSError, ValueError, EOFError) as exc:
            why = _why(exc)
            if "pickle" in why:  # numpy's advice to unpickle is not for a scene's file
                why = "not a numeric .npy array (pickled objects, or another format)"
            raise SceneError(f"cannot read indicator values from {path}: {why}") from None
    else:
        text = _read_text(path, "indicator values")
        lines = [line.split("#")[0].replace(",", " ") for line in text.splitlines()]
        tokens = [t for line in lines for t in line.split()]
        try:
            vals = np.array([float(t) for t in tokens], dtype=np.float64)
        except ValueError as exc:
            raise SceneError(f"cannot read indicator values from {path}: {exc}") from None
    if vals.dtype.kind not in "biuf" or vals.ndim != 1:
        raise SceneError(
            f"{path}: indicator values must be a 1-D array of real numbers, got "
            f"shape {vals.shape} of dtype {vals.dtype}"
        )
    vals = vals.astype(np.float64)
    if vals.size == 0:
        raise SceneError(f"{path}: no indicator values")
    try:
        return check_indicator_values(vals, f"{path}: indicator")
    except ValueError as exc:
        raise SceneError(str(exc)) from None
