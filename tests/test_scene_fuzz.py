"""Fuzzed scene files: random mutations of the shipped ``scenes/*.toml`` (values of other
types and ranges, huge and non-finite numbers, unicode, missing and extra keys, broken
TOML text). Every outcome of :func:`fem_lb.scene.load_scene` is a scene or one line of
``ValueError`` naming the file, never another exception; two mutated scenes also run two
steps through the CLI (in-process, so under ``mpiexec -n 2`` too). Deterministic
(hypothesis ``derandomize``); parsing only, no meshing.
"""

import json
import math
import tomllib
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mpi4py import MPI

from fem_lb.cli import EXIT_BAD_INPUT, main
from fem_lb.scene import Scene, load_scene

from _mpi_helpers import rank_dir, shared_dir

COMM = MPI.COMM_WORLD
SCENES = sorted((Path(__file__).resolve().parents[1] / "scenes").glob("*.toml"))
DOCS = {p.name: tomllib.loads(p.read_text()) for p in SCENES}

# ------------------------------------------------------------------ TOML writer (inline)


def toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(type(v))


def toml_text(doc: dict) -> str:
    """A TOML document, every top-level value inline (tomllib reads it back to ``doc``)."""
    return "".join(
        f"{json.dumps(k, ensure_ascii=False)} = {toml_value(v)}\n" for k, v in doc.items()
    )


def test_toml_writer_round_trips_the_shipped_scenes():
    for name, doc in DOCS.items():
        assert tomllib.loads(toml_text(doc)) == doc, name


# ------------------------------------------------------------------ mutations

TEXT = st.text(st.characters(codec="utf-8", exclude_categories=("Cs",)), max_size=12)
SCALARS = st.one_of(
    st.booleans(),
    st.integers(-(2**70), 2**70),
    st.sampled_from([0, -1, 1, 2**63 - 1, -(2**63)]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([1e-300, 1e300, -1e300, 5e-324, 0.0, -0.0]),
    TEXT,
    st.sampled_from(["", " ", "~", "../../etc/passwd", "python", "ascii:/tmp/x", "é", "\u202e"]),
)
VALUES = st.recursive(
    SCALARS,
    lambda inner: st.one_of(st.lists(inner, max_size=4), st.dictionaries(TEXT, inner, max_size=3)),
    max_leaves=6,
)


def paths(node: Any, prefix: tuple = ()) -> list[tuple]:
    """Every key path into a document (dict keys and list indices)."""
    out = [prefix] if prefix else []
    if isinstance(node, dict):
        for k, v in node.items():
            out += paths(v, (*prefix, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out += paths(v, (*prefix, i))
    return out


def mutate(doc: Any, path: tuple, op: str, value: Any, key: str) -> None:
    parent = doc
    for p in path[:-1]:
        parent = parent[p]
    last = path[-1]
    if op == "delete":
        del parent[last]
    elif op == "replace":
        parent[last] = value
    elif op == "extra":
        target = parent[last]
        if isinstance(target, dict):
            target[key] = value
        elif isinstance(target, list):
            target.append(value)
        else:
            parent[last] = value
    elif op == "duplicate" and isinstance(parent, list):
        parent.append(json.loads(json.dumps(parent[last])))


#: outcomes of the fuzz test ("scene" / "error"), checked by the test after it
OUTCOMES: dict[str, int] = {"scene": 0, "error": 0}


def assert_scene_or_one_line(path: Path) -> None:
    try:
        scene = load_scene(path)
    except ValueError as exc:
        msg = str(exc)
        assert msg and "\n" not in msg, repr(msg)
        assert path.name in msg, msg
        OUTCOMES["error"] += 1
    else:
        assert isinstance(scene, Scene)
        scene.describe()
        OUTCOMES["scene"] += 1


@pytest.fixture(scope="module")
def fuzz_dir(tmp_path_factory) -> Path:
    return rank_dir(tmp_path_factory.mktemp("fuzz"))


@settings(
    max_examples=150,
    derandomize=True,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(data=st.data())
def test_mutated_scenes_parse_or_fail_in_one_line(fuzz_dir, data):
    name = data.draw(st.sampled_from(sorted(DOCS)), label="scene")
    doc = json.loads(json.dumps(DOCS[name]))  # a deep copy
    for _ in range(data.draw(st.integers(1, 3), label="mutations")):
        where = paths(doc)
        if not where:
            break
        path = data.draw(st.sampled_from(where), label="path")
        op = data.draw(st.sampled_from(["delete", "replace", "replace", "extra", "duplicate"]))
        mutate(doc, path, op, data.draw(VALUES, label="value"), data.draw(TEXT, label="key"))
    text = toml_text(doc)
    edit = data.draw(st.sampled_from(["none"] * 6 + ["truncate", "insert", "bom"]))
    if edit == "truncate":
        text = text[: data.draw(st.integers(0, len(text)))]
    elif edit == "insert":
        at = data.draw(st.integers(0, len(text)))
        text = text[:at] + data.draw(TEXT) + text[at:]
    elif edit == "bom":
        text = "\ufeff" + text
    path = fuzz_dir / f"fuzz_{name}"
    path.write_text(text, encoding="utf-8")
    assert_scene_or_one_line(path)


def test_fuzz_reached_both_outcomes():
    """The mutations are neither all harmless nor all fatal (after the fuzz test)."""
    if sum(OUTCOMES.values()) == 0:
        pytest.skip("the fuzz test did not run in this session")
    assert OUTCOMES["scene"] >= 5 and OUTCOMES["error"] >= 30, OUTCOMES


# ------------------------------------------------------------------ two mutated scenes run


@pytest.mark.parametrize(
    ("table", "key", "value", "code"),
    [
        ("output", "every", 3, 0),  # valid: runs
        ("time", "h", -0.005, EXIT_BAD_INPUT),  # negative step: refused in one line
    ],
)
def test_mutated_scene_runs_two_steps_or_is_refused(tmp_path, capsys, table, key, value, code):
    d = shared_dir(tmp_path)
    doc = json.loads(json.dumps(DOCS["bar_gravity.toml"]))
    doc[table][key] = value
    doc["output"]["png"] = False
    path = d / "mutated.toml"
    if COMM.rank == 0:
        path.write_text(toml_text(doc))
    COMM.barrier()
    assert main(["run", str(path), "--steps", "2", "--out", str(d / "out")]) == code
    err = capsys.readouterr().err
    assert "Traceback" not in err
    if code:
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("fem-lb: error:"), err
        assert "mutated.toml" in lines[0]
