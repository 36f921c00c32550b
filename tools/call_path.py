"""The call path of one scene parameter from ``fem-lb run`` to the SNES solve.

Runs ``fem-lb run SCENE --steps 1`` in-process with ``[solver] snes_rtol`` set to a marker
value and records, with ``sys.settrace``, every call into fem-lb's own files whose
arguments carry the marker (the value itself, or a mapping, sequence, dataclass or fem-lb
object that holds it; with ``CALL_PATH_DEPTH=2`` also one that holds such a container, such
as the whole scene; ``self`` does not count), and the calls on the stack of the first SNES
solve. It prints the files in call order (consecutive calls in one file merged), the number
of files, the moves between files and how many of those return to a file the path had
already left. For the whole run up to that solve it also counts the calls from one fem-lb
file into another and those of them that go back up the pipeline (into a later stage).

Usage: ``python tools/call_path.py [scene.toml]`` (default ``scenes/bar_twist.toml``).
"""

from __future__ import annotations

import dataclasses
import itertools
import linecache
import os
import re
import sys
import tempfile
import tomllib
from collections import Counter
from collections.abc import Mapping
from pathlib import Path

import fem_lb  # noqa: F401  (first: dolfinx_solver, PETSc)

MARKER = 1.234567e-7
#: how deep in an argument the marker is looked for (1: the value, or a mapping or sequence
#: or object that holds it; 2: also one that holds such a container, e.g. the whole scene)
DEPTH = int(os.environ.get("CALL_PATH_DEPTH", "1"))
ROOT = Path(__file__).resolve().parents[1]


#: pipeline stage of a top-level module (old flat names too, for the comparison)
STAGES = {
    "parallel": 0, "render": 0, "forms": 0, "io": 3.5,
    "geometry": 1, "mesh": 1,
    "meshes": 2,
    "spectra": 3, "volumetric": 3,
    "registration": 4,
    "shape_space": 5,
    "interpolation": 6, "weights": 6, "target": 6,
    "control": 7, "transfer": 7,
    "body": 8,
    "scene": 9,
    "simulation": 10,
    "bench": 11, "benchmarks": 11, "bench_step": 11, "bench_interp": 11, "bench_fig14": 11,
    "cli": 12,
}  # fmt: skip


def stage(rel: str) -> int:
    """Stage of a file ``fem_lb/<module or package>/...``, ``forms/...`` or ``meshes/...``."""
    parts = Path(rel).parts
    name = parts[1] if parts[0] == "fem_lb" else parts[0]
    return STAGES[name.removesuffix(".py")]


def carries(value, depth: int = DEPTH) -> bool:
    """Whether ``value`` is the marker or holds it ``depth`` levels down."""
    try:
        return _carries(value, depth)
    except Exception:  # an object under construction
        return False


def _carries(value, depth: int) -> bool:
    if isinstance(value, float):
        return value == MARKER
    if isinstance(value, str) or depth == 0:
        return value == repr(MARKER) if isinstance(value, str) else False
    if isinstance(value, Mapping):
        items = list(value.values())
    elif isinstance(value, list | tuple):
        items = list(value)
    elif dataclasses.is_dataclass(value) and not isinstance(value, type):
        items = [getattr(value, f.name, None) for f in dataclasses.fields(value)]
    elif hasattr(value, "__dict__") and type(value).__module__.startswith("fem_lb"):
        items = list(vars(value).values())
    else:
        return False
    return any(_carries(v, depth - 1) for v in items[:200])


def main() -> None:
    scene = Path(sys.argv[1] if len(sys.argv) > 1 else ROOT / "scenes" / "bar_twist.toml")
    data = tomllib.loads(scene.read_text())
    data.setdefault("solver", {})["snes_rtol"] = MARKER
    import tomli_w

    from fem_lb.cli import main as cli_main

    counter = itertools.count()
    moves: list[tuple[str, str]] = []  # (caller file, callee file) of every call between files
    path: list[tuple[int, str, str]] = []  # (entry order, file, function) carrying it
    entered: dict[int, int] = {}  # id(frame) -> entry order of the live frames
    stack_at_solve: list[tuple[int, str, str]] = []

    solve_line = re.compile(r"(snes|problem)\.solve\(")

    def mine(file: str) -> bool:
        return file.startswith(str(ROOT)) and "/tools/" not in file and "/.venv/" not in file

    def local(frame, event, arg):
        if event == "line" and not stack_at_solve:
            line = linecache.getline(frame.f_code.co_filename, frame.f_lineno)
            if solve_line.search(line):
                f = frame
                while f is not None:
                    if mine(f.f_code.co_filename) and id(f) in entered:
                        rel = str(Path(f.f_code.co_filename).relative_to(ROOT))
                        stack_at_solve.append((entered[id(f)], rel, f.f_code.co_qualname))
                    f = f.f_back
                sys.settrace(None)
                return None
        return local

    def trace(frame, event, arg):
        if event != "call" or stack_at_solve:
            return None
        file = frame.f_code.co_filename
        if not mine(file):
            return None
        rel_file = str(Path(file).relative_to(ROOT))
        caller = frame.f_back
        while caller is not None and not mine(caller.f_code.co_filename):
            caller = caller.f_back
        if caller is not None:
            rel_caller = str(Path(caller.f_code.co_filename).relative_to(ROOT))
            if rel_caller != rel_file:
                moves.append((rel_caller, rel_file))
        order = next(counter)
        entered[id(frame)] = order
        loc = frame.f_locals
        if any(carries(v) for k, v in loc.items() if k not in ("self", "cls")):
            path.append((order, str(Path(file).relative_to(ROOT)), frame.f_code.co_qualname))
        return local

    with tempfile.TemporaryDirectory() as tmp:
        scene_copy = Path(tmp) / scene.name
        scene_copy.write_bytes(tomli_w.dumps(data).encode())
        sys.settrace(trace)
        try:
            cli_main(["run", str(scene_copy), "--steps", "1", "--out", str(Path(tmp) / "out")])
        finally:
            sys.settrace(None)
    # the calls that carry the parameter and the calls on the stack of the solve, in the
    # order they were entered
    calls = sorted(set(path) | set(stack_at_solve))
    files: list[str] = []
    for _, rel, _ in calls:
        if not files or files[-1] != rel:
            files.append(rel)
    seen: set[str] = set()
    returns = 0
    for f in files:
        if f in seen:
            returns += 1
        seen.add(f)
    on_stack = set(stack_at_solve)
    print("calls carrying the parameter (* on the stack of the SNES solve):")
    for call in calls:
        print(f"  {'*' if call in on_stack else ' '} {call[1]}: {call[2]}")
    print(f"files: {len(seen)}, moves: {len(files) - 1}, returns to a file left: {returns}")
    print("path:", " -> ".join(files))
    up = [(a, b) for a, b in moves if stage(b) > stage(a)]
    entered_files = {b for _, b in moves} | {a for a, _ in moves}
    print(
        f"whole run to the first solve: {len(entered_files)} files, {len(moves)} calls "
        f"between files, {len(up)} of them back up the pipeline (into a later stage)"
    )
    for (a, b), n in sorted(Counter(up).items(), key=lambda x: -x[1]):
        print(f"  up {n:4d} x {a} -> {b}")


if __name__ == "__main__":
    main()
