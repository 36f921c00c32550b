"""Shared benchmark helpers: the machine record and BENCHMARKS.md sections."""

from __future__ import annotations

import os
import platform
import time

__all__ = [
    "machine",
    "write_section",
]


def machine() -> dict:
    """What the numbers were measured on."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    import dolfinx
    from petsc4py import PETSc
    from slepc4py import SLEPc

    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "dolfinx": dolfinx.__version__,
        "petsc": ".".join(map(str, PETSc.Sys.getVersion())),
        "slepc": ".".join(map(str, SLEPc.Sys.getVersion())),
        "date": time.strftime("%Y-%m-%d"),
    }


def write_section(path: str, name: str, body: str) -> None:
    """Replace (or append) the section ``name`` of a Markdown file, atomically.

    Sections are delimited by ``<!-- name:begin -->`` / ``<!-- name:end -->`` so that each
    benchmark script rewrites only its own part of ``BENCHMARKS.md``.
    """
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
