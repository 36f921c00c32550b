"""A JSON Schema of the scene format, generated from the model, for TOML editors.

The keys, kinds, defaults, ranges and choices come from the model's fields and their
:class:`~fem_lb.scene.fields.Rules`, the descriptions from the model's docstrings, the
enumerations from :mod:`fem_lb.scene.constants`. The schema checks the structure; what
needs the file system or the whole scene (files exist, example sets exist, increasing
keyframe times, ``t_end > t_start``, box min <= max) is left to :func:`load_scene`.

Usage::

    python -m fem_lb.scene docs/scene.schema.json

(a TOML editor using taplo or tombi then validates a scene file whose first line is
``#:schema ../docs/scene.schema.json``).
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
import sys
from pathlib import Path
from typing import Any

from fem_lb.scene.constants import (
    BODY_SOLVER_KEYS,
    CORRESPONDENCE_REGION_KINDS,
    DEFORM_AXES,
    DEFORMS,
    EXAMPLE_MESH_SUFFIXES,
    GENERATORS,
    MESH_ORDERS,
    OBJECT_MESH_SUFFIXES,
    OFF,
    PART_REGION_KINDS,
    PARTS_CORRESPONDENCES,
    PATH_TYPES,
    PETSC_KEY_PATTERN,
    REGION_KINDS,
    RESERVED_SOLVER_PREFIXES,
    SOURCE_KEYS,
    TRIGGER_THEN_KEYS,
    TRIGGER_WHEN_KEYS,
)
from fem_lb.scene.environment import (
    Box,
    Dirichlet,
    Force,
    Gravity,
    Ground,
    Initial,
    LinearPath,
    Rotation,
    Sphere,
    Spring,
    Torus,
    Trigger,
    Wall,
)
from fem_lb.scene.fields import field_docs, kind_of, rules_of
from fem_lb.scene.model import Material, Output, ShapeSpace, Time
from fem_lb.scene.solver_options import (
    SOLVER_OPTION_PATTERNS,
    SOLVER_OPTIONS,
    solver_option_schema,
)
from fem_lb.scene.sources import Example, LocalRegion, ObjectSpec, generator_params

__all__ = ["JSON_SCHEMA_DIALECT", "json_schema", "main"]

#: The JSON Schema dialect of :func:`json_schema`.
JSON_SCHEMA_DIALECT = "http://json-schema.org/draft-07/schema#"
_VEC3 = {"$ref": "#/definitions/vec3"}


def _text(doc: str) -> str:
    """A docstring's reST as plain text with `code` marks."""
    return re.sub(r":\w+:`~?([^`]+)`", r"`\1`", doc).replace("``", "`")


def _kind_schema(kind: str) -> dict[str, Any]:
    return {
        "float": {"type": "number"},
        "int": {"type": "integer"},
        "bool": {"type": "boolean"},
        "str": {"type": "string"},
        "path": {"type": "string"},
        "vec3": dict(_VEC3),
    }[kind]


def _key(cls: type, name: str) -> dict[str, Any]:
    """Schema of the scalar key ``name``: field ``name`` of model class ``cls``."""
    kind = kind_of(cls, name)
    if kind is None:
        raise TypeError(f"{cls.__name__}.{name} is not a scalar scene key")  # pragma: no cover
    out = _kind_schema(kind)
    r = rules_of(cls, name)
    bounds = {"exclusiveMinimum": r.gt, "minimum": r.ge, "exclusiveMaximum": r.lt, "maximum": r.le}
    out.update({k: v for k, v in bounds.items() if v is not None})
    if r.options:
        out["enum"] = list(r.options)
    if r.nonzero:
        out["not"] = {"const": [0, 0, 0]}
    default = cls.__dataclass_fields__[name].default
    if default is not dataclasses.MISSING and default is not None:
        if not (isinstance(default, float) and math.isinf(default)):
            out["default"] = list(default) if isinstance(default, tuple) else default
    text = field_docs(cls).get(name)
    if text:
        out["description"] = _text(text)
    return out


def _table(properties: dict[str, Any], required: tuple[str, ...] = (), **extra: Any) -> dict:
    out: dict[str, Any] = {"type": "object", "properties": properties}
    if required:
        out["required"] = list(required)
    out["additionalProperties"] = False
    out.update(extra)
    return out


def _flat(cls: type, names: tuple[str, ...] | None = None, **extra: Any) -> dict[str, Any]:
    """A table of scalar keys, fields of ``cls`` (no default: required)."""
    fields = cls.__dataclass_fields__
    names = tuple(fields) if names is None else names
    required = tuple(n for n in names if fields[n].default is dataclasses.MISSING)
    return _table({n: _key(cls, n) for n in names}, required, **extra)


def _each_required(keys: tuple[str, ...]) -> list[dict[str, Any]]:
    return [{"required": [k]} for k in keys]


def _suffix_pattern(suffixes: tuple[str, ...]) -> str:
    """A regex for the file suffixes, any letter case (as the parser compares them)."""

    def any_case(s: str) -> str:
        return "".join(f"[{c.lower()}{c.upper()}]" if c.isalpha() else re.escape(c) for c in s)

    return r"(" + "|".join(any_case(s) for s in suffixes) + r")$"


def _params(name: str, *, volume: bool) -> dict[str, Any]:
    """``params`` of generator ``name`` (the object's tet mesh: order 1 only)."""
    props = {}
    for key, (kind, default) in generator_params(name).items():
        if key == "order":
            p: dict[str, Any] = {"type": "integer", "enum": [1] if volume else list(MESH_ORDERS)}
        elif kind == "int":
            p = {"type": "integer", "minimum": 1}
        elif kind == "float":
            p = {"type": "number", "exclusiveMinimum": 0}
        else:
            p = {"type": "boolean"}
        if isinstance(default, bool | int | float):
            p["default"] = default
        props[key] = p
    return _table(props, description=f"parameters of `{name}` (defaults: its signature's)")


def _source(
    extra: dict[str, Any],
    suffixes: tuple[str, ...],
    *,
    volume: bool,
    generator_only: tuple[str, ...],
) -> dict[str, Any]:
    """A mesh source table: ``mesh`` or ``generator`` (+ ``params``), and ``extra`` keys;
    ``generator_only``: keys a mesh file refuses."""
    mesh, generator, params = SOURCE_KEYS
    props = {
        mesh: {
            "type": "string",
            "pattern": _suffix_pattern(suffixes),
            "description": f"mesh file ({', '.join(suffixes)}), relative to the scene file",
        },
        generator: {"enum": sorted(GENERATORS), "description": "whitelisted mesh generator"},
        params: {"type": "object", "description": "generator parameters"},
        **extra,
    }
    refused = {"anyOf": _each_required((generator, params, *generator_only))}
    by_generator = [
        {
            "if": {"properties": {generator: {"const": g}}, "required": [generator]},
            "then": {"properties": {params: _params(g, volume=volume)}},
        }
        for g in GENERATORS
    ]
    return _table(
        props,
        oneOf=[
            {"required": [mesh], "not": refused},
            {"required": [generator], "not": {"required": [mesh]}},
        ],
        allOf=by_generator,
    )


def _mesh_only(keys: tuple[str, ...]) -> dict[str, Any]:
    """Keys a generator source refuses."""
    return {
        "if": {"required": [SOURCE_KEYS[1]]},
        "then": {"not": {"anyOf": _each_required(keys)}},
    }


def _deform() -> dict[str, Any]:
    angle = {"type": "number", "description": "angle in degrees"}
    factor = {
        "anyOf": [
            {"type": "number", "exclusiveMinimum": 0},
            {
                "type": "array",
                "items": {"type": "number", "exclusiveMinimum": 0},
                "minItems": 3,
                "maxItems": 3,
            },
        ],
        "description": "scale factor, or one per component",
    }
    variants = []
    for kind, keys in DEFORMS.items():
        props: dict[str, Any] = {"type": {"const": kind}}
        for k in keys:
            if k == "axis":
                axes = DEFORM_AXES[kind]
                props[k] = {"enum": list(axes), "default": axes[0]}
            else:
                props[k] = factor if k == "factor" else dict(angle)
        required = ("type", *(k for k in keys if k != "axis"))
        variants.append(_table(props, required))
    return {
        "type": "object",
        "required": ["type"],
        "properties": {"type": {"enum": list(DEFORMS)}},
        "oneOf": variants,
        "description": "analytic deformation of the shape (a mesh file's: in its bounding box)",
    }


def _region_keys(kinds: tuple[str, ...]) -> dict[str, Any]:
    props = {
        "box": {
            "type": "array",
            "items": _VEC3,
            "minItems": 2,
            "maxItems": 2,
            "description": "[[xmin, ymin, zmin], [xmax, ymax, zmax]] in rest coordinates",
        },
        "vertices": {"type": "string", "description": "text file of 0-based vertex indices"},
        "indicator": {
            "type": "string",
            "description": ".npy or text file of one non-negative value per vertex",
        },
        "part": {
            "type": "string",
            "minLength": 1,
            "description": "a named part of the mesh (a generator's part labels)",
        },
    }
    return {k: props[k] for k in kinds}


def _region(kinds: tuple[str, ...]) -> dict[str, Any]:
    return _table(_region_keys(kinds), oneOf=_each_required(kinds))


def _example() -> dict[str, Any]:
    deform = {"$ref": "#/definitions/deform"}
    rest = _source({"deform": deform}, EXAMPLE_MESH_SUFFIXES, volume=False, generator_only=())
    rest["description"] = "rest shape of a relative example"
    corr = _table(
        {
            "object": {"$ref": "#/definitions/indicator_region"},
            "example": {"$ref": "#/definitions/indicator_region"},
        },
        ("object", "example"),
    )
    extra = {
        "deform": deform,
        "mode": _key(Example, "mode"),
        "rest": rest,
        "correspondences": {
            "anyOf": [{"type": "array", "items": corr}, {"const": PARTS_CORRESPONDENCES}],
            "description": "region pairs, or 'parts': every part name both meshes have",
        },
        "set": {**_key(Example, "set"), "minLength": 1},
    }
    extra["pose"] = {
        "type": "string",
        "pattern": _suffix_pattern(EXAMPLE_MESH_SUFFIXES),
        "description": "the posed shape: a file with the vertices and triangles of 'mesh'",
    }
    out = _source(extra, EXAMPLE_MESH_SUFFIXES, volume=False, generator_only=())
    out["allOf"].append(_mesh_only(("pose",)))
    out["allOf"].append({"not": {"required": ["pose", "deform"]}})
    relative = {"properties": {"mode": {"const": "relative"}}, "required": ["mode"]}
    rule = {"if": relative, "then": {"required": ["rest"]}, "else": {"not": {"required": ["rest"]}}}
    out["allOf"].append(rule)
    return out


def _local_region() -> dict[str, Any]:
    examples = {
        "anyOf": [
            {"type": "string"},
            {
                "type": "array",
                "items": {"type": "integer", "minimum": 0},
                "minItems": 1,
                "uniqueItems": True,
            },
        ],
        "default": "default",
        "description": "example set name, or 0-based indices into [[examples]]",
    }
    props = {
        "name": _key(LocalRegion, "name"),
        **_region_keys(PART_REGION_KINDS),
        "examples": examples,
        "local_eigenfunctions": _key(LocalRegion, "local_eigenfunctions"),
        "example_region": {"$ref": "#/definitions/part_region"},
    }
    return _table(props, ("name",), oneOf=_each_required(PART_REGION_KINDS))


def _solver() -> dict[str, Any]:
    props = {}
    for key, (lo, hi) in BODY_SOLVER_KEYS.items():
        number: dict[str, Any] = {"type": "number"}
        number.update(
            {"exclusiveMinimum": lo, "exclusiveMaximum": hi} if hi is not None else {"minimum": lo}
        )
        props[key] = {"anyOf": [number, {"const": OFF}]}
    props.update({key: solver_option_schema(kind) for key, kind in SOLVER_OPTIONS.items()})
    reserved = "^(" + "|".join(re.escape(p) for p in RESERVED_SOLVER_PREFIXES) + ")"
    return {
        "type": "object",
        "properties": props,
        "patternProperties": {
            pattern: solver_option_schema(kind) for pattern, kind in SOLVER_OPTION_PATTERNS.items()
        },
        "propertyNames": {"pattern": PETSC_KEY_PATTERN, "not": {"pattern": reserved}},
        "additionalProperties": False,
        "description": "The body's keys and the PETSc options of the step's SNES a scene may "
        "set (without prefix; numbers, booleans and enumerated types only)",
    }


def _path() -> dict[str, Any]:
    """A centre or handle ``path``: linear or keyframes."""
    linear, keyframes = PATH_TYPES
    paths = [
        _flat(LinearPath),
        _table(
            {
                "times": {"type": "array", "items": {"type": "number"}, "minItems": 1},
                "positions": {"type": "array", "items": _VEC3},
            },
            ("times", "positions"),
        ),
    ]
    for kind, p in zip((linear, keyframes), paths, strict=True):
        p["properties"] = {"type": {"const": kind}, **p["properties"]}
        p["required"] = ["type", *p["required"]]
    return {
        "type": "object",
        "required": ["type"],
        "properties": {"type": {"enum": list(PATH_TYPES)}},
        "oneOf": paths,
    }


def _rotation() -> dict[str, Any]:
    return _flat(Rotation, description="rotation {axis, degrees} (right-hand rule)")


def _sphere() -> dict[str, Any]:
    return _table(
        {"radius": _key(Sphere, "radius"), "kappa": _key(Sphere, "kappa"), "path": _path()},
        ("radius", "path"),
    )


def _torus() -> dict[str, Any]:
    props = {k: _key(Torus, k) for k in ("major_radius", "minor_radius", "axis", "kappa")}
    return _table({**props, "path": _path()}, ("major_radius", "minor_radius", "path"))


def _box() -> dict[str, Any]:
    half = {
        "type": "array",
        "items": {"type": "number", "exclusiveMinimum": 0},
        "minItems": 3,
        "maxItems": 3,
        "description": _text(field_docs(Box)["half_extents"]),
    }
    props = {"half_extents": half, "path": _path(), "rotate": _rotation()}
    props["kappa"] = _key(Box, "kappa")
    return _table(props, ("half_extents", "path"))


def _initial() -> dict[str, Any]:
    out = _flat(Initial, ("velocity", "angular_velocity", "translate"))
    out["properties"]["rotate"] = _rotation()
    return out


def _spring() -> dict[str, Any]:
    out = _on_region(Spring, skip=("path",))
    out["properties"]["path"] = _path()
    out["required"] = [*out["required"], "path"]
    return out


def _trigger() -> dict[str, Any]:
    when = _flat(Trigger, TRIGGER_WHEN_KEYS)
    then = _flat(Trigger, TRIGGER_THEN_KEYS)
    return _table({"when": when, "then": then}, ("when", "then"))


def _on_region(cls: type, skip: tuple[str, ...] = ()) -> dict[str, Any]:
    """A table of a ``region`` and scalar keys, fields of ``cls`` (but ``skip``)."""
    names = tuple(n for n in cls.__dataclass_fields__ if n != "region" and n not in skip)
    out = _flat(cls, names)
    out["properties"] = {"region": {"$ref": "#/definitions/region"}, **out["properties"]}
    out["required"] = ["region", *out.get("required", [])]
    return out


def _array(item: dict[str, Any]) -> dict[str, Any]:
    return {"type": "array", "items": item}


def json_schema() -> dict[str, Any]:
    """The JSON Schema (draft-07, which TOML editors read) of a scene file.

    Returns:
        The schema, a JSON-ready dict (the same on every call).
    """
    tet_keys = ("tet_h", "tet_quality", "mesher")
    obj = _source(
        {"surface_h": _key(ObjectSpec, "surface_h"), **{k: _key(ObjectSpec, k) for k in tet_keys}},
        OBJECT_MESH_SUFFIXES,
        volume=True,
        generator_only=("surface_h",),
    )
    obj["allOf"].append(_mesh_only(tet_keys))
    shape_space = _flat(ShapeSpace, tuple(n for n in ShapeSpace.__dataclass_fields__
                                          if n != "parts"))  # fmt: skip
    shape_space["properties"]["parts"] = {
        "type": "array",
        "items": {"type": "string", "minLength": 1},
        "minItems": 1,
        "uniqueItems": True,
        "description": _text(field_docs(ShapeSpace)["parts"]),
    }
    shape_space["if"] = {
        "properties": {"transfer": {"not": {"const": "kernel"}}},
        "required": ["transfer"],
    }
    shape_space["then"] = {"not": {"required": ["kernel_radius"]}}
    slip_needs_friction = {
        "slip_velocity": {
            "required": ["friction"],
            "properties": {"friction": {"exclusiveMinimum": 0}},
        }
    }
    ground = _flat(Ground, dependencies=slip_needs_friction)
    wall = _flat(Wall, dependencies=slip_needs_friction)
    output = _flat(Output, ("vtx", "png", "csv", "every", "checkpoint_every"))
    dir_doc = "output directory, relative to the working directory at run time"
    output["properties"] = {
        "dir": {
            "type": "string",
            "minLength": 1,
            "description": f"{dir_doc}; default out/<scene stem>",
        },
        **output["properties"],
    }
    sections = {
        "object": obj,
        "material": _flat(Material),
        "shape_space": shape_space,
        "examples": _array(_example()),
        "regions": _array(_local_region()),
        "time": _flat(Time, **{"not": {"required": ["duration", "steps"]}}),
        "solver": _solver(),
        "initial": _initial(),
        "gravity": _flat(Gravity),
        "ground": ground,
        "walls": _array(wall),
        "spheres": _array(_sphere()),
        "tori": _array(_torus()),
        "boxes": _array(_box()),
        "forces": _array(_on_region(Force)),
        "springs": _array(_spring()),
        "dirichlet": _array(_on_region(Dirichlet)),
        "triggers": _array(_trigger()),
        "output": output,
    }
    return {
        "$schema": JSON_SCHEMA_DIALECT,
        "title": "fem-lb scene",
        "description": "A scene file of fem-lb (TOML); see docs/design/scene.md.",
        "type": "object",
        "properties": sections,
        "required": ["object"],
        "additionalProperties": False,
        "definitions": {
            "vec3": {"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3},
            "region": _region(REGION_KINDS),
            "part_region": _region(PART_REGION_KINDS),
            "indicator_region": _region(CORRESPONDENCE_REGION_KINDS),
            "deform": _deform(),
        },
    }


def main(argv: list[str] | None = None) -> int:
    """Write :func:`json_schema` as JSON to the file ``argv[0]`` (default: stdout)."""
    argv = sys.argv[1:] if argv is None else argv
    text = json.dumps(json_schema(), indent=2) + "\n"
    if argv:
        Path(argv[0]).write_text(text)
    else:
        sys.stdout.write(text)
    return 0
