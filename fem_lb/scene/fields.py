"""Field rules of the scene model: the range and choices of each key, kept on the dataclass.

A model field declared with :func:`key_field` carries its :class:`Rules`; the parser checks a
scene against them and :func:`fem_lb.scene.json_schema` exports them, so each rule is
written once. Also the model's read-only mapping :class:`FrozenMap`.

Usage::

    @dataclass(frozen=True)
    class Material:
        nu: float = key_field(0.3, ge=0.0, lt=0.5)

    rules_of(Material, "nu").lt     # 0.5
    kind_of(Material, "nu")         # "float"
"""

from __future__ import annotations

import dataclasses
import functools
import types
import typing
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fem_lb.scene.constants import Vec3

__all__ = [
    "KINDS",
    "MAX_DT",
    "MAX_DURATION",
    "MAX_MAGNITUDE",
    "MAX_STEPS",
    "MIN_DT",
    "FrozenMap",
    "Rules",
    "field_docs",
    "format_vec",
    "is_number",
    "key_field",
    "keys_of",
    "kind_of",
    "rules_of",
]

#: Scalar kinds of scene keys (the TOML value a key takes).
KINDS = ("float", "int", "bool", "str", "vec3", "path")
_RULES = "fem_lb.scene"

#: Sane bounds of ``[time]``: the smallest and (exclusive) largest step (s), the largest
#: duration (s) and number of steps (also of ``duration / h``).
MIN_DT = 1e-9
MAX_DT = 1e3
MAX_DURATION = 1e9
MAX_STEPS = 10**8
#: No finite float key may reach this magnitude (beyond it products overflow).
MAX_MAGNITUDE = 1e100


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
class Rules:
    """What a scene key accepts besides its type.

    Attributes:
        gt: Exclusive lower bound (numbers).
        ge: Inclusive lower bound (numbers).
        lt: Exclusive upper bound (floats).
        le: Inclusive upper bound (integers).
        choices: Allowed strings (empty: any), or a function that returns them when the key
            is read (a registry that may grow at run time, as the materials).
        nonzero: A 3-vector that must not be zero.
        finite: A float that must be finite (``inf`` and magnitudes from
            :data:`MAX_MAGNITUDE` on refused; ``nan`` always is).
    """

    gt: float | None = None
    ge: float | None = None
    lt: float | None = None
    le: int | None = None
    choices: tuple[str, ...] | Callable[[], tuple[str, ...]] = ()
    nonzero: bool = False
    finite: bool = True

    @property
    def options(self) -> tuple[str, ...]:
        """The allowed strings now (:attr:`choices`, called if it is a function)."""
        return self.choices() if callable(self.choices) else self.choices


def key_field(default: Any = dataclasses.MISSING, **rules: Any) -> Any:
    """A dataclass field with scene :class:`Rules` (no default: a required key).

    Args:
        default: The key's default.
        **rules: :class:`Rules` fields.

    Returns:
        A :func:`dataclasses.field`.
    """
    return dataclasses.field(default=default, metadata={_RULES: Rules(**rules)})


def keys_of(cls: type) -> tuple[str, ...]:
    """The field names of model class ``cls``: the keys of its scene table."""
    return tuple(cls.__dataclass_fields__)


def rules_of(cls: type, name: str) -> Rules:
    """The :class:`Rules` of field ``name`` of model class ``cls`` (none: no rules)."""
    return cls.__dataclass_fields__[name].metadata.get(_RULES, Rules())


@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def kind_of(cls: type, name: str) -> str | None:
    """The scalar kind (one of :data:`KINDS`) of field ``name``, ``None`` for structured
    fields (tables, unions of them); ``X | None`` counts as ``X``."""
    hint = _hints(cls)[name]
    if isinstance(hint, types.UnionType):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        if len(args) != 1:
            return None
        hint = args[0]
    if hint == Vec3:
        return "vec3"
    names = {float: "float", int: "int", bool: "bool", str: "str", Path: "path"}
    return names.get(hint) if isinstance(hint, type) else None


@functools.cache
def field_docs(cls: type) -> dict[str, str]:
    """Field name -> text of the ``Attributes:`` section of ``cls``'s docstring (one line,
    reST markup kept)."""
    lines = (cls.__doc__ or "").splitlines()
    heads = [i for i, line in enumerate(lines) if line.strip() == "Attributes:"]
    if not heads:
        return {}
    head = len(lines[heads[0]]) - len(lines[heads[0]].lstrip())
    out: dict[str, str] = {}
    item_indent, name = None, None
    for line in lines[heads[0] + 1 :]:
        if not line.strip():
            continue
        indent = len(line) - len(line.lstrip())
        if indent <= head:
            break
        if item_indent is None:
            item_indent = indent
        if indent == item_indent:
            name, _, text = line.strip().partition(": ")
            out[name] = text
        elif name is not None:
            out[name] += " " + line.strip()
    return out


def is_number(value: Any) -> bool:
    """Whether ``value`` is a TOML integer or float (a boolean is not)."""
    return isinstance(value, int | float) and not isinstance(value, bool)


def format_vec(v: Any) -> str:
    """``(x, y, z)`` with ``%g`` components."""
    return "(" + ", ".join(f"{float(x):g}" for x in v) + ")"
