"""Parsing and validating a scene file into the scene model."""

from __future__ import annotations

import inspect
import math
import re
import tomllib
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from fem_lb.body import SNES_PREFIX
from fem_lb.scene.model import (
    ARRAY_SECTIONS,
    AXES,
    DEFAULT_KAPPA,
    DEFAULT_SET,
    DEFAULT_SLIP_VELOCITY,
    DEFORM_AXES,
    DEFORMS,
    EXAMPLE_MESH_SUFFIXES,
    EXAMPLE_MODES,
    GENERATORS,
    MATERIAL_MODELS,
    OBJECT_MESH_SUFFIXES,
    OFF,
    REGISTRATIONS,
    RESERVED_GENERATOR_PARAMS,
    SECTIONS,
    TRANSFERS,
    TRIGGER_DIRECTIONS,
    Correspondence,
    Deform,
    Dirichlet,
    Example,
    Force,
    FrozenMap,
    Gravity,
    Ground,
    KeyframePath,
    LinearPath,
    LocalRegion,
    Material,
    MeshSource,
    ObjectSpec,
    Output,
    Region,
    Scene,
    SceneError,
    ShapeSpace,
    Sphere,
    Time,
    Trigger,
    Vec3,
    Wall,
    _is_num,
    _read_indices,
    _read_values,
)

__all__ = [
    "load_scene",
    "parse_scene",
]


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
        if key.startswith(SNES_PREFIX) or key.startswith("fem_lb_"):
            raise ctx.error("solver", f"{key!r}: write options without the prefix {SNES_PREFIX!r}")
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
