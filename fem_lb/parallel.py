"""MPI and PETSc-options helpers shared by every module.

The communicator type and default, one allreduce for global scalars and arrays, rank-0
logging, "rank 0 does it, every rank learns the outcome" (:func:`on_root`), and a context
manager that applies default and caller options under an options
prefix without leaving anything in PETSc's options database (precedence: defaults < caller
< command line).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from typing import Any

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

__all__ = [
    "Comm",
    "allreduce",
    "default_comm",
    "info",
    "log",
    "on_root",
    "petsc_options",
    "unused_options",
]

log = logging.getLogger("fem_lb")

#: the communicator type (for modules that import no mpi4py themselves)
Comm = MPI.Intracomm

_OPS = {"sum": MPI.SUM, "max": MPI.MAX, "min": MPI.MIN}


def default_comm(comm: MPI.Intracomm | None) -> MPI.Intracomm:
    """``comm``, or ``COMM_WORLD`` where it is ``None`` (the default of every creator)."""
    return MPI.COMM_WORLD if comm is None else comm


def allreduce(
    comm: MPI.Intracomm, value: float | np.ndarray, op: str = "sum"
) -> float | np.ndarray:
    """Global reduction of a scalar or numpy array. Collective.

    Args:
        comm: MPI communicator.
        value: Local scalar or array.
        op: ``"sum"``, ``"max"`` or ``"min"``.

    Returns:
        The reduced value, of the type of ``value`` (an array for an array).
    """
    mpi_op = _OPS[op]
    if isinstance(value, np.ndarray):
        out = np.empty_like(value)
        comm.Allreduce(np.ascontiguousarray(value), out, op=mpi_op)
        return out
    return comm.allreduce(value, op=mpi_op)


def on_root[T](comm: MPI.Intracomm, fn: Callable[[], T], *, share: bool = False) -> T | None:
    """Rank 0 calls ``fn()``; every rank learns its outcome before going on. Collective.

    The rule for rank-0 I/O followed by a collective: an error on rank 0 (``OSError``,
    ``ValueError`` or any other ``Exception``) is raised on every rank, as the same type
    (``OSError``, ``ValueError``, else ``RuntimeError``) with the same one-line message, so no
    rank waits in a collective that rank 0 never reaches. Rank 0 re-raises the original
    exception (its traceback is kept for ``--debug``).

    Args:
        comm: MPI communicator.
        fn: What rank 0 does (no collective calls inside).
        share: Broadcast ``fn``'s return value (it must pickle); else the other ranks get
            ``None``.

    Returns:
        ``fn()`` on rank 0; on the others its broadcast value (``share``) or ``None``.
    """
    value: Any = None
    outcome: tuple[str, str] | None = None
    error: BaseException | None = None
    if comm.rank == 0:
        try:
            value = fn()
        except Exception as exc:  # noqa: BLE001 - raised on every rank below
            error = exc
            kind = "OSError" if isinstance(exc, OSError) else type(exc).__name__
            text = " ".join(str(exc).split()) or type(exc).__name__
            outcome = (kind if kind in ("OSError", "ValueError") else "RuntimeError", text)
    if comm.size > 1:
        outcome = comm.bcast(outcome, root=0)
    if outcome is not None:
        if error is not None:
            raise error
        raise {"OSError": OSError, "ValueError": ValueError}.get(outcome[0], RuntimeError)(
            outcome[1]
        )
    if share and comm.size > 1:
        value = comm.bcast(value, root=0)
    return value


def info(comm: MPI.Intracomm, msg: str, *args: Any) -> None:
    """Log an info message on rank 0 only."""
    if comm.rank == 0:
        log.info(msg, *args)


def _as_option(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value)


@contextmanager
def petsc_options(
    prefix: str, defaults: Mapping[str, Any], caller: Mapping[str, Any] | None = None
) -> Iterator[None]:
    """Temporarily set ``prefix + key`` options so that ``setFromOptions`` sees them.

    Keys already in the database (from the command line) are left alone, so the command
    line wins; caller values override defaults. Everything inserted is removed on exit.

    Args:
        prefix: Options prefix ending in ``_`` (e.g. ``"fem_lb_eps_"``).
        defaults: Library defaults, keys without the prefix and without ``-``.
        caller: Caller overrides (same form); a value ``None`` sets a flag option.
    """
    if not prefix.endswith("_"):
        raise ValueError(f"options prefix must end in '_', got {prefix!r}")
    opts = PETSc.Options()
    inserted = []
    merged = {**dict(defaults), **dict(caller or {})}
    for key, value in merged.items():
        name = prefix + key.lstrip("-")
        if opts.hasName(name):
            continue
        opts.setValue(name, _as_option(value))
        inserted.append(name)
    try:
        yield
    finally:
        for name in inserted:
            opts.delValue(name)


def unused_options(names: list[str], prefix: str = "fem_lb_") -> list[str]:
    """The options of ``names`` with ``prefix`` that no PETSc object has read so far.

    Called after a run's set-up (and its first solve), it names command-line options that
    were misspelt or belong to a solver this run does not use. Local (every rank holds the
    same options database).

    Args:
        names: Command-line arguments (``-name`` options; values and others are skipped).
        prefix: Only options whose name starts with it are checked.
    """
    opts = PETSc.Options()
    out = []
    for arg in names:
        name = arg.split("=", 1)[0].lstrip("-")
        if arg.startswith("-") and name.startswith(prefix) and not opts.used(name):
            out.append(f"-{name}")
    return sorted(set(out))
