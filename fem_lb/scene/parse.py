"""Reading and validating a scene file into the scene model.

Usage::

    scene = load_scene("scenes/bar_twist.toml")
    print(scene.describe())

Errors are one-line :class:`~fem_lb.scene.SceneError` messages naming the file, the table
and the key. The format: ``docs/design/scene.md``.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from fem_lb.body import SNES_PREFIX
from fem_lb.interpolation import DEFAULT_SET
from fem_lb.scene._table import REQUIRED, Context, Table, read_toml, shown, toml_type
from fem_lb.scene.constants import (
    ARRAY_SECTIONS,
    BODY_SOLVER_KEYS,
    CORRESPONDENCE_REGION_KINDS,
    DEFORM_AXES,
    DEFORMS,
    EXAMPLE_KEYS,
    EXAMPLE_MESH_SUFFIXES,
    GENERATORS,
    LOCAL_REGION_KEYS,
    MESH_ORDERS,
    OBJECT_KEYS,
    OBJECT_MESH_SUFFIXES,
    OFF,
    PART_REGION_KINDS,
    PARTS_CORRESPONDENCES,
    PATH_TYPES,
    PETSC_KEY_PATTERN,
    REGION_KINDS,
    RESERVED_SOLVER_PREFIXES,
    REST_KEYS,
    SECTIONS,
    SOURCE_KEYS,
    TRIGGER_THEN_KEYS,
    TRIGGER_WHEN_KEYS,
    SceneError,
)
from fem_lb.scene.environment import (
    Box,
    Dirichlet,
    Force,
    Gravity,
    Ground,
    Initial,
    KeyframePath,
    LinearPath,
    Rotation,
    Sphere,
    Spring,
    Torus,
    Trigger,
    Wall,
)
from fem_lb.scene.fields import FrozenMap, is_number, keys_of
from fem_lb.scene.model import Material, Output, Scene, ShapeSpace, Time
from fem_lb.scene.solver_options import check_solver_option
from fem_lb.scene.sources import (
    Correspondence,
    Deform,
    Example,
    LocalRegion,
    MeshSource,
    ObjectSpec,
    Region,
    generator_params,
    read_indices,
    read_values,
)

__all__ = [
    "load_scene",
    "parse_scene",
]

_PETSC_KEY = re.compile(PETSC_KEY_PATTERN)


def _region(t: Table, kinds: tuple[str, ...] = REGION_KINDS) -> Region:
    """A region from a table that has exactly one of ``kinds`` (``box`` / ``vertices``;
    ``part`` in local regions and correspondences, ``indicator`` in correspondences)."""
    has = [k for k in kinds if k in t]
    if len(has) != 1:
        names = " or ".join(repr(k) for k in kinds)
        raise t.error(
            f"a region needs exactly one of {names}"
            + (f" ({' and '.join(has)} given)" if len(has) >= 2 else "")
        )
    if has[0] == "indicator":
        path = t.resolve("indicator", t.str_("indicator"), None)
        try:
            read_values(path)
        except SceneError as exc:
            raise t.error(f"indicator: {exc}") from None
        return Region(indicator=path)
    if has[0] == "part":
        part = t.str_("part")
        if not part.strip():
            raise t.error("part must be a nonempty part name")
        return Region(part=part)
    if has[0] == "vertices":
        path = t.resolve("vertices", t.str_("vertices"), None)
        try:
            n = read_indices(path).size
        except SceneError as exc:
            raise t.error(f"vertices: {exc}") from None
        if n == 0:
            raise t.error(f"vertices: no vertex indices in {path}")
        return Region(vertices=path)
    box = t.data["box"]
    if not isinstance(box, list) or len(box) != 2:
        raise t.type_error("box", "[[xmin, ymin, zmin], [xmax, ymax, zmax]]", box)
    lo, hi = t.vec3_value("box", box[0]), t.vec3_value("box", box[1])
    if any(a > b for a, b in zip(lo, hi, strict=True)):
        raise t.error(f"box min {list(lo)} exceeds max {list(hi)}")
    return Region(box=(lo, hi))


def _region_table(parent: Table, key: str, kinds: tuple[str, ...] = REGION_KINDS) -> Region:
    return _region(parent.table(key, kinds), kinds)


def _generator_params(t: Table, name: str, *, volume: bool) -> FrozenMap:
    kinds = {key: kind for key, (kind, _) in generator_params(name).items()}
    ptab = t.table("params", tuple(kinds), default={})
    if isinstance(ptab, dict):
        return FrozenMap()
    params: dict[str, Any] = {}
    for key in ptab.data:
        if kinds[key] == "bool":
            params[key] = ptab.bool_(key)
        elif kinds[key] == "int":
            params[key] = ptab.int_(key, ge=1)
        else:
            params[key] = ptab.float_(key, gt=0.0)
    if "order" in params:
        if params["order"] not in MESH_ORDERS:
            raise ptab.error(f"order must be 1, 2 or 3, got {params['order']}")
        if volume and params["order"] != 1:
            raise ptab.error("order must be 1 for the object's tetrahedral mesh")
    return FrozenMap(params)


def _deform(parent: Table) -> Deform:
    where, data = parent.sub("deform"), parent.data["deform"]
    if not isinstance(data, dict):
        raise parent.type_error("deform", "a table", data)
    if "type" not in data:
        raise parent.ctx.error(where, "missing required key 'type'")
    kind = data["type"]
    if not isinstance(kind, str) or kind not in DEFORMS:
        raise parent.ctx.error(
            where, f"unknown deform type {shown(kind)}; valid types: {', '.join(sorted(DEFORMS))}"
        )
    t = Table(parent.ctx, where, data, ("type", *DEFORMS[kind]))
    if kind == "scale":
        f = t.data.get("factor", REQUIRED)
        if f is REQUIRED:
            raise t.error("missing required key 'factor'")
        fac = (float(f),) * 3 if is_number(f) else t.vec3_value("factor", f)
        if not all(math.isfinite(x) and x > 0 for x in fac):
            raise t.error(f"factor must be > 0, got {f}")
        return Deform("scale", factor=fac)
    axes = DEFORM_AXES[kind]
    if kind == "twist_bend":
        twist, axis = t.float_("twist"), t.str_("axis", axes[0], axes)
        return Deform(kind, angle=twist, axis=axis, bend=t.float_("bend"))
    return Deform(kind, angle=t.float_("angle"), axis=t.str_("axis", axes[0], axes))


def _source(t: Table, *, volume: bool, deformable: bool) -> MeshSource:
    has = [k for k in SOURCE_KEYS[:2] if k in t]
    if len(has) != 1:
        raise t.error(
            "needs exactly one of 'mesh' or 'generator'" + (" (both given)" if has else "")
        )
    if has[0] == "mesh":
        if "params" in t:
            raise t.error("'params' needs a 'generator' (not a mesh file)")
        suffixes = OBJECT_MESH_SUFFIXES if volume else EXAMPLE_MESH_SUFFIXES
        path = t.resolve("mesh", t.str_("mesh"), suffixes)
        pose = None
        if "pose" in t:
            if "deform" in t:
                raise t.error("give either 'pose' (a posed mesh file) or 'deform', not both")
            pose = t.resolve("pose", t.str_("pose"), EXAMPLE_MESH_SUFFIXES)
        deform = _deform(t) if deformable and "deform" in t else None
        return MeshSource(path=path, deform=deform, pose=pose)
    if "pose" in t:
        raise t.error("'pose' needs a 'mesh' (the rest shape with the same vertices)")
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


def _object(ctx: Context, data: Any) -> ObjectSpec:
    t = Table(ctx, "object", data, OBJECT_KEYS)
    src = _source(t, volume=True, deformable=False)
    surface_h = t.field(ObjectSpec, "surface_h")
    if surface_h is not None and src.generator is None:
        raise t.error("surface_h needs a 'generator' (a mesh file cannot be remeshed)")
    tet = {k: t.field(ObjectSpec, k) for k in ("tet_h", "tet_quality", "mesher") if k in t}
    if tet and src.generator is not None:
        raise t.error(f"{', '.join(tet)} need a surface 'mesh' file (a generator is meshed)")
    return ObjectSpec(src, surface_h, **tet)


def _material(ctx: Context, data: Any) -> Material:
    if isinstance(data, dict) and "damping" in data:
        raise ctx.error(
            "material",
            "damping: use mass_damping (a_m, 1/s) and/or stiffness_damping (a_k, s), the "
            "Rayleigh coefficients of the damping matrix a_m M + a_k K",
        )
    t = Table(ctx, "material", data, keys_of(Material))
    return Material(**t.fields(Material))


def _shape_space(ctx: Context, data: Any) -> ShapeSpace:
    t = Table(ctx, "shape_space", data, keys_of(ShapeSpace))
    scalars = tuple(n for n in ShapeSpace.__dataclass_fields__ if n != "parts")
    ss = ShapeSpace(**t.fields(ShapeSpace, scalars), parts=_part_names(t))
    if ss.kernel_radius is not None and ss.transfer != "kernel":
        raise t.error("kernel_radius only applies to transfer = 'kernel'")
    if ss.degree not in (1, 2, 3):
        raise t.error(f"degree must be 1, 2 or 3, got {ss.degree}")
    if ss.lumped and ss.degree == 2:
        raise t.error("lumped = true needs degree 1 or 3 (the P2 lumped mass is singular)")
    if ss.lumped and ss.degree > 1 and ss.transfer == "volumetric":
        raise t.error("lumped = true needs degree 1 with transfer = 'volumetric'")
    return ss


def _part_names(t: Table) -> tuple[str, ...]:
    """``[shape_space] parts``: distinct non-empty part names (empty: none given)."""
    names = t.array("parts", [])
    if "parts" in t.data and not names:
        raise t.error("parts: expected at least one part name (leave the key out for all)")
    for v in names:
        if not isinstance(v, str) or not v:
            raise t.type_error("parts", "an array of part names (non-empty strings)", names)
    if len(set(names)) != len(names):
        raise t.error(f"parts: a part is named twice in {names}")
    return tuple(names)


def _array_of_tables(ctx: Context, name: str, data: Any) -> list[tuple[str, Any]]:
    if not isinstance(data, list):
        raise ctx.error(name, f"expected an array of tables ([[{name}]]), got {toml_type(data)}")
    return [(f"{name}[{i}]", item) for i, item in enumerate(data)]


def _example(ctx: Context, where: str, data: Any) -> Example:
    t = Table(ctx, where, data, EXAMPLE_KEYS)
    src = _source(t, volume=False, deformable=True)
    mode = t.field(Example, "mode")
    rest = None
    if mode == "relative":
        if "rest" not in t:
            raise t.error("mode = 'relative' needs a 'rest' table (mesh or generator)")
        rest = _source(t.table("rest", REST_KEYS), volume=False, deformable=True)
    elif "rest" in t:
        raise t.error("'rest' is only used with mode = 'relative'")
    corr = []
    given = t.get("correspondences", None)
    by_parts = given == PARTS_CORRESPONDENCES
    if isinstance(given, str) and not by_parts:
        raise t.error(
            f"correspondences must be {PARTS_CORRESPONDENCES!r} or an array of "
            f"{{object = region, example = region}} tables, got {given!r}"
        )
    for i, item in enumerate([] if by_parts else t.array("correspondences", [])):
        ct = Table(ctx, f"{where}.correspondences[{i}]", item, ("object", "example"))
        corr.append(
            Correspondence(
                _region_table(ct, "object", CORRESPONDENCE_REGION_KINDS),
                _region_table(ct, "example", CORRESPONDENCE_REGION_KINDS),
            )
        )
    name = t.field(Example, "set")
    if not name:
        raise t.error("set must be a nonempty string")
    return Example(src, mode, rest, tuple(corr), name, by_parts)


def _local_region(
    ctx: Context, where: str, data: Any, n_examples: int, sets: dict[str, tuple[int, ...]]
) -> LocalRegion:
    t = Table(ctx, where, data, LOCAL_REGION_KEYS)
    name = t.field(LocalRegion, "name")
    region = _region(t, PART_REGION_KINDS)
    raw = t.get("examples", DEFAULT_SET)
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
        raise t.type_error("examples", "a set name or a nonempty array of integers", raw)
    example_region = None
    if "example_region" in t:
        example_region = _region_table(t, "example_region", PART_REGION_KINDS)
    local = t.field(LocalRegion, "local_eigenfunctions")
    return LocalRegion(name, region, examples, indices, local, example_region)


def _time(ctx: Context, data: Any) -> Time:
    t = Table(ctx, "time", data, keys_of(Time))
    if "duration" in t and "steps" in t:
        raise t.error("give either 'duration' or 'steps', not both")
    steps = t.field(Time, "steps")
    duration = t.field(Time, "duration", None if steps is not None else Time().duration)
    h, max_halvings = t.field(Time, "h"), t.field(Time, "max_halvings")
    return Time(h=h, duration=duration, steps=steps, max_halvings=max_halvings)


def _float_or_none(ctx: Context, key: str, value: Any, *, lo: float, open_hi: float | None):
    """``[solver] key``: the string ``"none"`` or a float in ``[lo, open_hi)`` (``lo``
    excluded when ``open_hi`` is set: the refresh ratio's open interval)."""
    want = f"a float in ({lo:g}, {open_hi:g})" if open_hi is not None else f"a float >= {lo:g}"
    if isinstance(value, str):
        if value != OFF:
            raise ctx.error("solver", f"{key}: expected {want} or 'none', got {value!r}")
        return value
    if not is_number(value):
        raise ctx.error("solver", f"{key}: expected {want} or 'none', got {toml_type(value)}")
    v = float(value)
    ok = (lo < v < open_hi) if open_hi is not None else (math.isfinite(v) and v >= lo)
    if not ok:
        raise ctx.error("solver", f"{key} must be {want}, got {value}")
    return v


def _solver(ctx: Context, data: Any) -> tuple[FrozenMap, float | str | None, float | str | None]:
    if not isinstance(data, dict):
        raise ctx.error("solver", f"expected a table, got {toml_type(data)}")
    data = dict(data)
    body = {
        key: _float_or_none(ctx, key, data.pop(key), lo=lo, open_hi=hi)
        for key, (lo, hi) in BODY_SOLVER_KEYS.items()
        if key in data
    }
    for key, value in data.items():
        if not _PETSC_KEY.match(key):
            raise ctx.error(
                "solver", f"{key!r} is not a PETSc option name (no leading '-', no prefix)"
            )
        if key.startswith(RESERVED_SOLVER_PREFIXES):
            raise ctx.error("solver", f"{key!r}: write options without the prefix {SNES_PREFIX!r}")
        if not isinstance(value, str | int | float):  # bool is an int
            raise ctx.error(
                "solver",
                f"{key}: expected a string, integer, float or boolean, got {toml_type(value)}",
            )
        try:
            check_solver_option(key, value)
        except ValueError as exc:
            raise ctx.error("solver", str(exc)) from None
    return (FrozenMap(data), body.get("refresh_ratio"), body.get("velocity_tol"),
            body.get("time_error_ratio"))  # fmt: skip


def _flat(ctx: Context, where: str, data: Any, cls: type) -> Any:
    """A table whose keys are the fields of model class ``cls``."""
    return cls(**Table(ctx, where, data, keys_of(cls)).fields(cls))


def _ground(ctx: Context, data: Any) -> Ground:
    t = Table(ctx, "ground", data, keys_of(Ground))
    ground = Ground(**t.fields(Ground))
    if "slip_velocity" in t and ground.friction == 0.0:
        raise t.error("slip_velocity needs friction > 0")
    return ground


def _wall(ctx: Context, where: str, data: Any) -> Wall:
    t = Table(ctx, where, data, keys_of(Wall))
    wall = Wall(**t.fields(Wall))
    if "slip_velocity" in t and wall.friction == 0.0:
        raise t.error("slip_velocity needs friction > 0")
    return wall


def _path(t: Table) -> LinearPath | KeyframePath:
    """The ``path`` of an obstacle or handle table."""
    ctx, where = t.ctx, t.where
    pdata = t.get("path", REQUIRED)
    kind = pdata.get("type") if isinstance(pdata, dict) else None
    linear, keyframes = PATH_TYPES
    if kind == linear:
        p = t.table("path", ("type", *keys_of(LinearPath)))
        return LinearPath(**p.fields(LinearPath))
    if kind == keyframes:
        p = t.table("path", ("type", *keys_of(KeyframePath)))
        times = p.array("times")
        if not times or not all(is_number(x) for x in times):
            raise p.type_error("times", "a nonempty array of floats", times)
        times_f = tuple(float(x) for x in times)
        if not all(math.isfinite(x) for x in times_f):
            raise p.error(f"times must be finite, got {list(times_f)}")
        if any(not b > a for a, b in zip(times_f, times_f[1:], strict=False)):
            raise p.error(f"times must be strictly increasing, got {list(times_f)}")
        positions = p.array("positions")
        if len(positions) != len(times_f):
            raise p.error(
                f"positions: {len(positions)} entries for {len(times_f)} times (must match)"
            )
        return KeyframePath(
            times_f, tuple(p.vec3_value(f"positions[{i}]", x) for i, x in enumerate(positions))
        )
    if isinstance(pdata, dict) and "type" not in pdata:
        raise ctx.error(f"{where}.path", "missing required key 'type' ('linear' or 'keyframes')")
    if isinstance(pdata, dict):
        raise ctx.error(f"{where}.path", f"type must be 'linear' or 'keyframes', got {shown(kind)}")
    raise t.type_error("path", "a table", pdata)


def _rotation(t: Table, key: str) -> Rotation | None:
    """The optional ``{axis, degrees}`` table ``key``."""
    r = t.table(key, keys_of(Rotation), default=None)
    return None if r is None else Rotation(**r.fields(Rotation))


def _sphere(ctx: Context, where: str, data: Any) -> Sphere:
    t = Table(ctx, where, data, keys_of(Sphere))
    radius, kappa = t.field(Sphere, "radius"), t.field(Sphere, "kappa")
    return Sphere(radius, _path(t), kappa)


def _torus(ctx: Context, where: str, data: Any) -> Torus:
    t = Table(ctx, where, data, keys_of(Torus))
    major = t.field(Torus, "major_radius")
    minor = t.field(Torus, "minor_radius", lt=major)
    return Torus(major, minor, _path(t), t.field(Torus, "axis"), t.field(Torus, "kappa"))


def _box(ctx: Context, where: str, data: Any) -> Box:
    t = Table(ctx, where, data, keys_of(Box))
    half = t.field(Box, "half_extents")
    if not all(x > 0 for x in half):
        raise t.error(f"half_extents must be > 0, got {list(half)}")
    return Box(half, _path(t), _rotation(t, "rotate"), t.field(Box, "kappa"))


def _initial(ctx: Context, data: Any) -> Initial:
    t = Table(ctx, "initial", data, keys_of(Initial))
    names = ("velocity", "angular_velocity", "translate")
    return Initial(**t.fields(Initial, names), rotate=_rotation(t, "rotate"))


def _spring(ctx: Context, where: str, data: Any) -> Spring:
    t = Table(ctx, where, data, keys_of(Spring))
    t_start = t.field(Spring, "t_start")
    t_end = t.field(Spring, "t_end", gt=t_start)
    region = _region_table(t, "region")
    return Spring(region, t.field(Spring, "stiffness"), _path(t), t_start, t_end)


def _force(ctx: Context, where: str, data: Any) -> Force:
    t = Table(ctx, where, data, keys_of(Force))
    t_start = t.field(Force, "t_start")
    t_end = t.field(Force, "t_end", gt=t_start)
    region = _region_table(t, "region")
    return Force(region, t.field(Force, "force"), t_start, t_end, t.field(Force, "kind"))


def _dirichlet(ctx: Context, where: str, data: Any) -> Dirichlet:
    t = Table(ctx, where, data, keys_of(Dirichlet))
    region = _region_table(t, "region")
    return Dirichlet(region, **t.fields(Dirichlet, ("value", "velocity")))


def _trigger(ctx: Context, where: str, data: Any, sets: dict[str, tuple[int, ...]]) -> Trigger:
    t = Table(ctx, where, data, ("when", "then"))
    w = t.table("when", TRIGGER_WHEN_KEYS)
    th = t.table("then", TRIGGER_THEN_KEYS)
    name = th.field(Trigger, "example_set")
    if name not in sets:
        raise th.error(
            f"example_set {name!r} is not an example set; sets: "
            + (", ".join(sorted(sets)) or "none (no [[examples]])")
        )
    axis, crosses = w.field(Trigger, "centroid_axis"), w.field(Trigger, "crosses")
    from_set = w.field(Trigger, "from_set")
    if from_set is not None and from_set not in sets:
        raise w.error(
            f"from_set {from_set!r} is not an example set; sets: {', '.join(sorted(sets))}"
        )
    if from_set == name:
        raise w.error(f"from_set {from_set!r} is the set the trigger switches to")
    return Trigger(axis, crosses, name, w.field(Trigger, "direction"), from_set)


def _output(ctx: Context, data: Any, stem: str) -> Output:
    t = Table(ctx, "output", data, keys_of(Output))
    raw = t.str_("dir", None)
    if raw is not None and not raw.strip():
        raise t.error("dir must be a nonempty string")
    out_dir = Path(raw).expanduser() if raw is not None else Path("out") / stem  # ADIOS2: ~
    return Output(
        dir=out_dir, **t.fields(Output, ("vtx", "png", "csv", "every", "checkpoint_every"))
    )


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
    ctx = Context(path)
    for key in data:
        if key not in SECTIONS:
            raise ctx.error(
                "", f"unknown section [{key}]; valid sections: {', '.join(sorted(SECTIONS))}"
            )
    for key in SECTIONS:
        if key in data and key not in ARRAY_SECTIONS and not isinstance(data[key], dict):
            raise ctx.error(key, f"expected a table, got {toml_type(data[key])}")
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
    solver, refresh_ratio, velocity_tol, time_error_ratio = _solver(ctx, data.get("solver", {}))
    gravity = _flat(ctx, "gravity", data["gravity"], Gravity) if "gravity" in data else None
    ground = _ground(ctx, data["ground"]) if "ground" in data else None
    walls = tuple(_wall(ctx, w, d) for w, d in items("walls"))
    initial = _initial(ctx, data["initial"]) if "initial" in data else None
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
        walls=walls,
        spheres=tuple(_sphere(ctx, w, d) for w, d in items("spheres")),
        tori=tuple(_torus(ctx, w, d) for w, d in items("tori")),
        boxes=tuple(_box(ctx, w, d) for w, d in items("boxes")),
        forces=tuple(_force(ctx, w, d) for w, d in items("forces")),
        springs=tuple(_spring(ctx, w, d) for w, d in items("springs")),
        dirichlet=tuple(_dirichlet(ctx, w, d) for w, d in items("dirichlet")),
        triggers=tuple(_trigger(ctx, w, d, sets) for w, d in items("triggers")),
        output=_output(ctx, data.get("output", {}), path.stem),
        refresh_ratio=refresh_ratio,
        velocity_tol=velocity_tol,
        time_error_ratio=time_error_ratio,
        initial=initial,
    )


def load_scene(path: str | Path) -> Scene:
    """Read and validate a TOML scene file (the format: ``docs/design/scene.md``).

    Args:
        path: The scene file; relative mesh and vertex paths in it are resolved against
            its directory.

    Returns:
        The validated, immutable scene.

    Raises:
        SceneError: Unreadable file, TOML syntax error (with the line) or invalid content.
    """
    path = Path(path)
    return parse_scene(read_toml(path), path)
