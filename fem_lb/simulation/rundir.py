"""A run's output folder: its lock file and the files a new run replaces.

One run at a time writes into a folder: :meth:`RunDir.acquire` creates ``.fem_lb.lock``
(pid, host, start time) exclusively, refuses a second run in one line, and takes over a
stale lock (its pid is not alive on this host) with a warning. A fresh run then removes
every file a run writes (:data:`RUN_FILES`, the checkpoint too), so a killed re-run never
leaves an old ``summary.json`` beside a new ``steps.csv``; ``--resume`` keeps them.
Collective: rank 0 touches the disk and broadcasts the outcome
(:func:`fem_lb.parallel.on_root`).
"""

from __future__ import annotations

import json
import os
import shutil
import socket
import time
from pathlib import Path

from mpi4py import MPI

from fem_lb.parallel import log, on_root

__all__ = [
    "CHECKPOINT_FILE",
    "LOCK_FILE",
    "RUN_FILES",
    "RUN_FILE_PATTERNS",
    "RunDir",
    "pid_alive",
]

#: The lock file of a folder a run is writing.
LOCK_FILE = ".fem_lb.lock"
#: The checkpoint of a run (:mod:`fem_lb.simulation.checkpoint`).
CHECKPOINT_FILE = "checkpoint.npz"
#: Everything a run may write; a fresh run removes all of them first.
RUN_FILES = (
    "displacement.bp",
    "steps.csv",
    "frames.png",
    "frames.gif",
    "summary.json",
    CHECKPOINT_FILE,
)
#: Numbered files a run may write (the user surface per frame, ``surface_output.py``).
RUN_FILE_PATTERNS = ("surface_[0-9][0-9][0-9][0-9][0-9][0-9].obj",)


def pid_alive(pid: int) -> bool:
    """Whether a process ``pid`` exists on this host (one of another user counts)."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class RunDir:
    """The output folder of one run, locked while the run writes it.

    Args:
        path: The folder (``~`` expanded; created with its parents).
        comm: MPI communicator (the same ``path`` on every rank).

    Attributes:
        path: The folder.
        comm: The communicator.
        lock: The lock file.
        locked: Whether this run holds the lock.
    """

    def __init__(self, path: str | os.PathLike, comm: MPI.Intracomm):
        self.path = Path(path).expanduser()
        self.comm = comm
        self.lock = self.path / LOCK_FILE
        self.locked = False

    def acquire(self, *, fresh: bool = True) -> None:
        """Create the folder, take its lock and (``fresh``) remove the last run's files.

        Collective.

        Raises:
            OSError: The folder cannot be created or written, or a run file's name is taken
                by a folder.
            ValueError: Another live run holds the lock.
        """
        on_root(self.comm, lambda: self._acquire(fresh))
        self.locked = True

    def release(self) -> None:
        """Remove the lock (if still this run's). Collective; never raises."""
        if not self.locked:
            return
        self.locked = False
        if self.comm.rank == 0:
            try:
                if self._holder().get("pid") == os.getpid():
                    self.lock.unlink()
            except OSError as exc:
                log.warning("%s: lock not removed: %s", self.lock, exc)

    # ------------------------------------------------------------------ rank 0
    def _acquire(self, fresh: bool) -> None:
        if self.path.exists() and not self.path.is_dir():
            raise OSError(f"output folder {self.path} is a file")
        try:
            self.path.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            reason = exc.strerror or str(exc)
            raise OSError(f"output folder {self.path} cannot be created ({reason})") from exc
        if not os.access(self.path, os.W_OK | os.X_OK):
            raise OSError(f"output folder {self.path} is not writable")
        mine = {"pid": os.getpid(), "host": socket.gethostname(), "started": time.time()}
        try:
            fd = os.open(self.lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            self._take_over(mine)
        else:
            with os.fdopen(fd, "w") as fh:
                json.dump(mine, fh)
        if fresh:
            try:
                self._clear()
            except BaseException:
                self.lock.unlink()
                raise

    def _holder(self) -> dict:
        try:
            data = json.loads(self.lock.read_text())
        except (OSError, ValueError):
            return {}
        return data if isinstance(data, dict) else {}

    def _take_over(self, mine: dict) -> None:
        """The lock exists: refuse when its run is alive (or unknowable), else replace it."""
        held = self._holder()
        pid, host = held.get("pid"), held.get("host")
        if isinstance(pid, int) and host == mine["host"] and pid_alive(pid):
            since = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(held.get("started", 0)))
            raise ValueError(
                f"{self.path}: another fem-lb run (pid {pid} on {host}, since {since}) is "
                f"writing this folder; wait for it or choose another --out"
            )
        if isinstance(pid, int) and host not in (None, mine["host"]):
            raise ValueError(
                f"{self.path}: locked by a fem-lb run on host {host} (pid {pid}); if that run "
                f"is gone, delete {self.lock}"
            )
        log.warning(
            "%s: stale lock of a run that is gone (pid %s) taken over", self.path, pid or "?"
        )
        tmp = self.lock.with_name(f"{LOCK_FILE}.{os.getpid()}")
        tmp.write_text(json.dumps(mine))
        os.replace(tmp, self.lock)

    def _clear(self) -> None:
        """Remove the files of the previous run (refuse folders where a file goes)."""
        for name in RUN_FILES:
            p = self.path / name
            if name.endswith(".bp"):
                if p.is_dir():
                    shutil.rmtree(p)
                elif p.exists():
                    p.unlink()
            elif p.is_dir():
                raise IsADirectoryError(
                    f"{p} is a folder; fem-lb writes a file of that name (move it away or "
                    f"choose another --out)"
                )
            elif p.exists() or p.is_symlink():
                p.unlink()
        for pattern in RUN_FILE_PATTERNS:
            for p in self.path.glob(pattern):
                if not p.is_dir():
                    p.unlink()
