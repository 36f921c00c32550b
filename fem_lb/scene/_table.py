"""The parser's typed, checked access to one TOML table (internal to fem_lb.scene).

Every message is one line: ``<scene file>: [<table>] <what is wrong>``.
"""

from __future__ import annotations

import dataclasses
import math
import re
import tomllib
from pathlib import Path
from typing import Any

from fem_lb.scene.constants import SceneError, Vec3
from fem_lb.scene.fields import MAX_MAGNITUDE, is_number, kind_of, rules_of

__all__ = ["REQUIRED", "Context", "Table", "read_toml", "shown", "toml_type"]

#: Default of a required key.
REQUIRED: Any = object()
_FIELD_DEFAULT: Any = object()
_TOML_TYPES: tuple[tuple[type, str], ...] = (
    (bool, "a boolean"),
    (int, "an integer"),
    (float, "a float"),
    (str, "a string"),
    (list, "an array"),
    (dict, "a table"),
)


def toml_type(value: Any) -> str:
    """The TOML type of a parsed value, for messages (``"a float"``)."""
    for tp, name in _TOML_TYPES:
        if isinstance(value, tp):
            return name
    return f"a {type(value).__name__}"  # dates and times


def shown(value: Any) -> str:
    """A value as a message shows it (TOML booleans, long values cut)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


class Context:
    """The scene file being read: its name for messages and its directory for paths.

    Args:
        path: The scene file (need not exist).
    """

    def __init__(self, path: Path):
        self.name = str(path)
        self.base = path.resolve().parent

    def error(self, where: str, msg: str) -> SceneError:
        """A :class:`SceneError` about table ``where`` (``""``: the file)."""
        return SceneError(f"{self.name}: [{where}] {msg}" if where else f"{self.name}: {msg}")


class Table:
    """One TOML table; unknown keys are refused at once.

    Args:
        ctx: The scene file.
        where: The table's name in messages (``examples[1].deform``).
        data: The parsed table.
        valid: Its keys.

    Raises:
        SceneError: ``data`` is not a table, or has a key not in ``valid``.
    """

    def __init__(self, ctx: Context, where: str, data: Any, valid: tuple[str, ...]):
        self.ctx, self.where = ctx, where
        if not isinstance(data, dict):
            raise ctx.error(where, f"expected a table, got {toml_type(data)}")
        self.data = data
        for key in data:
            if key not in valid:
                raise ctx.error(
                    where, f"unknown key '{key}'; valid keys: {', '.join(sorted(valid))}"
                )

    def __contains__(self, key: str) -> bool:
        return key in self.data

    def error(self, msg: str) -> SceneError:
        """A :class:`SceneError` about this table."""
        return self.ctx.error(self.where, msg)

    def sub(self, key: str) -> str:
        """The name of sub-table ``key`` in messages."""
        return f"{self.where}.{key}" if self.where else key

    def get(self, key: str, default: Any = REQUIRED) -> Any:
        """The raw value of ``key`` (unchecked), else ``default``.

        Raises:
            SceneError: ``key`` is missing and required.
        """
        if key in self.data:
            return self.data[key]
        if default is REQUIRED:
            raise self.error(f"missing required key '{key}'")
        return default

    def type_error(self, key: str, expected: str, value: Any) -> SceneError:
        """``<key>: expected <expected>, got <type> (<value>)``."""
        return self.error(f"{key}: expected {expected}, got {toml_type(value)} ({shown(value)})")

    def _check_float(
        self,
        key: str,
        v: float,
        gt: float | None,
        ge: float | None,
        lt: float | None,
        finite: bool,
    ) -> float:
        if math.isnan(v) or (finite and not abs(v) < MAX_MAGNITUDE):
            raise self.error(f"{key} must be finite (below {MAX_MAGNITUDE:g}), got {v}")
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
        default: Any = REQUIRED,
        *,
        gt: float | None = None,
        ge: float | None = None,
        lt: float | None = None,
        finite: bool = True,
    ) -> Any:
        """A float (a TOML integer is accepted) in range, else ``default``."""
        v = self.get(key, default)
        if key not in self.data:
            return v
        if not is_number(v):
            raise self.type_error(key, "a float", v)
        return self._check_float(key, float(v), gt, ge, lt, finite)

    def int_(
        self, key: str, default: Any = REQUIRED, *, ge: int | None = None, le: int | None = None
    ) -> Any:
        """An integer (not a float, not a boolean) ``>= ge``, ``<= le``, else ``default``."""
        v = self.get(key, default)
        if key not in self.data:
            return v
        if isinstance(v, bool) or not isinstance(v, int):
            raise self.type_error(key, "an integer", v)
        if ge is not None and v < ge:
            raise self.error(f"{key} must be >= {ge}, got {v}")
        if le is not None and v > le:
            raise self.error(f"{key} must be <= {le}, got {v}")
        return v

    def bool_(self, key: str, default: Any = REQUIRED) -> Any:
        """A boolean, else ``default``."""
        v = self.get(key, default)
        if key in self.data and not isinstance(v, bool):
            raise self.type_error(key, "a boolean", v)
        return v

    def str_(self, key: str, default: Any = REQUIRED, choices: tuple[str, ...] = ()) -> Any:
        """A string (one of ``choices`` if given), else ``default``."""
        v = self.get(key, default)
        if key not in self.data:
            return v
        if not isinstance(v, str):
            raise self.type_error(key, "a string", v)
        if choices and v not in choices:
            raise self.error(f"{key} = {v!r} is not one of {', '.join(repr(c) for c in choices)}")
        return v

    def vec3(self, key: str, default: Any = REQUIRED, *, nonzero: bool = False) -> Any:
        """Three finite floats (nonzero if asked), else ``default``."""
        v = self.get(key, default)
        if key not in self.data:
            return v
        return self.vec3_value(key, v, nonzero=nonzero)

    def vec3_value(self, key: str, v: Any, *, nonzero: bool = False) -> Vec3:
        """``v``, named ``key`` in messages, as three finite floats."""
        if not isinstance(v, list) or len(v) != 3 or not all(is_number(x) for x in v):
            raise self.type_error(key, "an array of 3 floats", v)
        out = tuple(float(x) for x in v)
        if not all(math.isfinite(x) for x in out):
            raise self.error(f"{key} must be finite, got {list(out)}")
        if nonzero and not any(out):
            raise self.error(f"{key} must be nonzero")
        return out  # type: ignore[return-value]

    def table(self, key: str, valid: tuple[str, ...], default: Any = REQUIRED) -> Any:
        """Sub-table ``key`` as a :class:`Table`, else ``default``."""
        v = self.get(key, default)
        if key not in self.data:
            return v
        return Table(self.ctx, self.sub(key), v, valid)

    def array(self, key: str, default: Any = REQUIRED) -> Any:
        """An array (elements unchecked), else ``default``."""
        v = self.get(key, default)
        if key in self.data and not isinstance(v, list):
            raise self.type_error(key, "an array", v)
        return v

    def field(self, cls: type, name: str, default: Any = _FIELD_DEFAULT, **rules: Any) -> Any:
        """Key ``name`` checked against field ``name`` of model class ``cls``: its kind,
        its :class:`~fem_lb.scene.fields.Rules` (``rules`` override them) and its default
        (``default`` overrides it; no default: required)."""
        f = cls.__dataclass_fields__[name]
        if default is _FIELD_DEFAULT:
            default = REQUIRED if f.default is dataclasses.MISSING else f.default
        r = dataclasses.replace(rules_of(cls, name), **rules)
        kind = kind_of(cls, name)
        if kind == "float":
            return self.float_(name, default, gt=r.gt, ge=r.ge, lt=r.lt, finite=r.finite)
        if kind == "int":
            return self.int_(name, default, ge=None if r.ge is None else int(r.ge), le=r.le)
        if kind == "bool":
            return self.bool_(name, default)
        if kind == "str":
            return self.str_(name, default, r.options)
        if kind == "vec3":
            return self.vec3(name, default, nonzero=r.nonzero)
        raise TypeError(f"{cls.__name__}.{name} is not a scalar scene key")  # pragma: no cover

    def fields(self, cls: type, names: tuple[str, ...] | None = None) -> dict[str, Any]:
        """:meth:`field` of each of ``names`` (default: all of ``cls``'s), in order."""
        names = tuple(cls.__dataclass_fields__) if names is None else names
        return {name: self.field(cls, name) for name in names}

    def resolve(self, key: str, raw: str, suffixes: tuple[str, ...] | None) -> Path:
        """Path ``raw`` of ``key`` resolved against the scene file's directory.

        Raises:
            SceneError: A suffix not in ``suffixes`` (``None``: any), or no such file.
        """
        path = Path(raw).expanduser()
        path = (path if path.is_absolute() else self.ctx.base / path).resolve()
        if suffixes is not None and path.suffix.lower() not in suffixes:
            raise self.error(
                f"{key}: unsupported mesh format '{path.suffix}' of {raw!r} "
                f"(expected one of {', '.join(suffixes)})"
            )
        if not path.is_file():
            raise self.error(f"{key}: file not found: {path}")
        return path


def read_toml(path: Path) -> dict[str, Any]:
    """The TOML document of a scene file.

    Raises:
        SceneError: Unreadable file or TOML syntax error (with the line).
    """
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
