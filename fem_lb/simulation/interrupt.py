"""SIGINT and SIGTERM as a request to stop at the next step boundary.

Usage::

    with StopRequest() as stop:
        for ...:
            if stop.requested(comm):  # collective: every rank stops at the same step
                break

The handlers only record the signal (nothing is raised inside a PETSc callback); a second
SIGINT raises ``KeyboardInterrupt`` at once. The previous handlers are restored on exit.
Outside the main thread nothing is installed (no signal stops the loop).
"""

from __future__ import annotations

import signal
import threading
from types import FrameType, TracebackType
from typing import Any

from mpi4py import MPI

from fem_lb.parallel import allreduce

__all__ = [
    "EXIT_STATUS",
    "StopRequest",
]

#: Exit status of a run stopped by a signal (128 + the signal's number).
EXIT_STATUS = {signal.SIGINT: 130, signal.SIGTERM: 143}


class StopRequest:
    """Handlers of SIGINT/SIGTERM that set a flag, installed as a context manager.

    Attributes:
        signum: The signal received (0: none).
        installed: Whether the handlers are installed (main thread only).
    """

    def __init__(self) -> None:
        self.signum = 0
        self.installed = False
        self._previous: dict[int, Any] = {}

    def __enter__(self) -> StopRequest:
        if threading.current_thread() is threading.main_thread():
            for sig in EXIT_STATUS:
                self._previous[sig] = signal.signal(sig, self._handle)
            self.installed = True
        return self

    def reinstall(self) -> None:
        """Install the handlers again (C libraries such as gmsh may reset a signal's
        action while a scene is built, behind Python's back)."""
        if self.installed:
            for sig in EXIT_STATUS:
                signal.signal(sig, self._handle)

    def __exit__(
        self,
        kind: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous.clear()
        self.installed = False

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        if self.signum == signal.SIGINT and signum == signal.SIGINT:
            raise KeyboardInterrupt  # a second Ctrl-C: stop now
        self.signum = self.signum or signum

    def requested(self, comm: MPI.Intracomm) -> int:
        """The signal any rank received (0: none): the same on every rank. Collective."""
        return int(allreduce(comm, int(self.signum), "max"))

    @staticmethod
    def signal_name(signum: int) -> str:
        """Name of a signal number (``""`` for 0)."""
        return signal.Signals(signum).name if signum else ""
