"""Shared benchmark helpers: machine record, timing, Markdown tables, BENCHMARKS.md sections.

The kernels (``fem_lb.bench.<name>``) time with :func:`median_time`; the scripts under
``bench/`` build their command line, JSON, figures and section with :class:`Report`.
Serial helpers (no communication).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import dolfinx
from matplotlib.figure import Figure
from petsc4py import PETSc
from slepc4py import SLEPc

__all__ = [
    "Report",
    "machine",
    "markdown_table",
    "median_time",
    "new_figure",
    "save_figure",
    "write_section",
]

#: environment variable naming another output root for the scripts (default: the checkout)
ROOT_ENV = "FEM_LB_BENCH_ROOT"


def machine() -> dict[str, Any]:
    """What the numbers were measured on: CPU, cores, Python/DOLFINx/PETSc/SLEPc, date."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "dolfinx": dolfinx.__version__,
        "petsc": ".".join(map(str, PETSc.Sys.getVersion())),
        "slepc": ".".join(map(str, SLEPc.Sys.getVersion())),
        "date": time.strftime("%Y-%m-%d"),
    }


def median_time[T](fn: Callable[[], T], repeat: int) -> tuple[float, T]:
    """Median wall time of ``repeat`` calls of ``fn`` after one warm-up call.

    Returns:
        The median in seconds and the result of the last call.
    """
    out = fn()  # warm-up: JIT caches, first-touch allocations
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def markdown_table(header: Sequence[str], rows: Iterable[Sequence[object]], align: str) -> str:
    """A Markdown table.

    Args:
        header: Column titles.
        rows: Cells (already formatted; ``None`` is an empty cell).
        align: One letter a column: ``l`` (left) or ``r`` (right).
    """
    if len(align) != len(header) or set(align) - {"l", "r"}:
        raise ValueError(f"align {align!r} does not fit {len(header)} columns")

    def line(cells: Sequence[object]) -> str:
        return "| " + " | ".join("" if c is None else str(c) for c in cells) + " |"

    rule = "|" + "|".join("---:" if a == "r" else "---" for a in align) + "|"
    return "\n".join([line(header), rule, *map(line, rows)])


def write_section(path: str | os.PathLike, name: str, body: str) -> None:
    """Replace (or append) the section ``name`` of a Markdown file, atomically.

    Sections are delimited by ``<!-- name:begin -->`` / ``<!-- name:end -->`` so that each
    benchmark script rewrites only its own part of ``BENCHMARKS.md``.
    """
    path = os.fspath(path)
    begin, end = f"<!-- {name}:begin -->", f"<!-- {name}:end -->"
    text = open(path).read() if os.path.exists(path) else "# Benchmarks\n\n"
    block = f"{begin}\n{body.rstrip()}\n{end}"
    if begin in text and end in text:
        head, rest = text.split(begin, 1)
        text = head + block + rest.split(end, 1)[1]
    else:
        text = text.rstrip() + "\n\n" + block + "\n"
    tmp = path + ".part"
    with open(tmp, "w") as f:
        f.write(text)
    os.replace(tmp, path)


def new_figure(width: float, height: float) -> Figure:
    """A headless figure (no pyplot state) of ``width`` x ``height`` inches at 110 dpi."""
    return Figure(figsize=(width, height), dpi=110)


def save_figure(fig: Figure, path: str | os.PathLike) -> None:
    """Lay out and write ``fig`` (PNG)."""
    fig.tight_layout()
    fig.savefig(path)


class Report:
    """One benchmark script's command line and outputs.

    Options of every script: ``--quick`` and ``--repeat N`` where the kernel has them,
    ``--json PATH`` (default ``bench/<name>.json``) and ``--root DIR``: where
    ``BENCHMARKS.md`` and ``bench/`` are (default ``$FEM_LB_BENCH_ROOT``, else the checkout),
    so that a check can write into a copy.

    Attributes:
        name: Section of ``BENCHMARKS.md`` and stem of the JSON file.
        script: The script, relative to the checkout (``bench/<name>.py``).
        args: The parsed options.
        quick: ``--quick`` (``False`` where the script has no such option).
        repeat: ``--repeat`` (``None`` where the script has no such option).
        root: Output root.
        machine: :func:`machine` at the start.
    """

    def __init__(
        self,
        script: str | os.PathLike,
        argv: Sequence[str] | None = None,
        *,
        description: str | None = None,
        quick: str | None = None,
        repeat: int | None = None,
        repeat_help: str | None = None,
        json_file: bool = True,
    ):
        """Parse the script's options.

        Args:
            script: The script's ``__file__`` (``<checkout>/bench/<name>.py``).
            argv: Arguments (default ``sys.argv[1:]``).
            description: Help text (the script's docstring).
            quick: Help of ``--quick``; ``None``: no such option.
            repeat: Default of ``--repeat``.
            repeat_help: Help of ``--repeat``; ``None``: no such option.
            json_file: Whether the script writes a JSON file by default.
        """
        script = Path(script).resolve()
        checkout = script.parents[1]
        self.name = script.stem
        self.script = f"{script.parent.name}/{script.name}"
        p = argparse.ArgumentParser(description=description)
        if quick is not None:
            p.add_argument("--quick", action="store_true", help=quick)
        if repeat_help is not None:
            p.add_argument("--repeat", type=int, default=repeat, help=repeat_help)
        p.add_argument(
            "--json",
            metavar="PATH",
            help=f"the rows as JSON (default: ROOT/bench/{self.name}.json"
            + ("" if json_file else "; none without this option")
            + ")",
        )
        p.add_argument(
            "--root",
            metavar="DIR",
            default=os.environ.get(ROOT_ENV, str(checkout)),
            help=f"write DIR/BENCHMARKS.md and DIR/bench/* (default: ${ROOT_ENV} or {checkout})",
        )
        self._repeat_default = repeat
        self.args = p.parse_args(argv)
        self.quick: bool = getattr(self.args, "quick", False)
        self.repeat: int | None = getattr(self.args, "repeat", None)
        self.root = Path(self.args.root)
        if self.args.json is not None:
            self._json: Path | None = Path(self.args.json)
        else:
            self._json = self.root / "bench" / f"{self.name}.json" if json_file else None
        self.machine = machine()

    def command(self) -> str:
        """The command line that reproduces the run (non-default options only)."""
        cmd = f"python {self.script}" + (" --quick" if self.quick else "")
        if self.repeat != self._repeat_default:
            cmd += f" --repeat {self.repeat}"
        return cmd

    def header(self, title: str, note: str = "") -> str:
        """The section's title, machine and command lines; ``note`` follows the command."""
        m = self.machine
        return (
            f"## {title} (`{self.script}`)\n\n"
            f"Machine: {m['cpu']}, {m['cores']} cores (shared), Python {m['python']},\n"
            f"DOLFINx {m['dolfinx']}, PETSc {m['petsc']}, SLEPc {m['slepc']}; {m['date']}.\n"
            f"Command: `{self.command()}`{note}."
        )

    def figure(self, filename: str) -> Path:
        """Path of a figure under ``ROOT/bench`` (the directory is created)."""
        path = self.root / "bench" / filename
        path.parent.mkdir(parents=True, exist_ok=True)
        return path

    def save(
        self,
        result: dict[str, Any],
        figures: Mapping[str, Callable[[dict[str, Any], Path], None]] | None = None,
    ) -> None:
        """Write the JSON ``{"machine": ..., **result}`` (that of ``fem-lb bench``; where the
        script writes one) and the figures: ``filename -> plot(result, path)``."""
        if self._json is not None:
            self._json.parent.mkdir(parents=True, exist_ok=True)
            with open(self._json, "w") as f:
                json.dump({"machine": self.machine, **result}, f, indent=1, default=float)
        for filename, plot in (figures or {}).items():
            plot(result, self.figure(filename))

    def write_section(self, body: str) -> None:
        """Rewrite this script's section of ``ROOT/BENCHMARKS.md``."""
        write_section(self.root / "BENCHMARKS.md", self.name, body)
