"""Run output: the per-step record, the summary, the files of a run and its progress bar.

:class:`StepRecord` and :class:`RunSummary` are what :meth:`Simulation.step` and
:meth:`Simulation.run` return. The run's files (``displacement.bp`` VTX, collective;
``steps.csv``, ``frames.png``, ``summary.json`` on rank 0) are written by an internal writer
that :meth:`Simulation.run` drives; docs/design/simulation.md describes them. Every rank-0
write broadcasts its outcome (:func:`fem_lb.parallel.on_root`): an I/O error is the same
error on every rank. ``summary.json`` is written last, atomically.
"""

from __future__ import annotations

import csv
import dataclasses
import sys
import time
from dataclasses import dataclass, field
from typing import IO, TYPE_CHECKING

import dolfinx.io
import numpy as np
from mpi4py import MPI

from fem_lb import io
from fem_lb.parallel import log, on_root
from fem_lb.simulation.demo import ANIMATION_FRAMES, render_strip
from fem_lb.simulation.rundir import RunDir
from fem_lb.simulation.surface_output import SurfaceFrames

if TYPE_CHECKING:
    from fem_lb.simulation.core import Simulation

__all__ = [
    "CSV_COLUMNS",
    "RunSummary",
    "StepRecord",
]


#: Columns of ``steps.csv`` (times in ms; ``newton_its`` over all attempts of the step).
CSV_COLUMNS = (
    "step",
    "t",
    "h",
    "t_interp_ms",
    "t_tot_ms",
    "newton_its",
    "jacobians",
    "substeps",
    "halvings",
    "interp_its",
    "example_set",
    "weights",
)


# ---------------------------------------------------------------------------------------
# records
# ---------------------------------------------------------------------------------------
@dataclass
class StepRecord:
    """What one :meth:`Simulation.step` did (one row of ``steps.csv``).

    Attributes:
        step: Step number (1 for the first step).
        t: Time at the end of the step.
        h: Step size.
        t_interp_ms: Wall time of the example interpolation (0 without examples).
        t_tot_ms: Wall time of the whole step (no file output).
        newton_its: SNES iterations, all attempts.
        jacobians: Jacobian assemblies (each also a factorisation).
        substeps: Accepted substeps (more than 1 after halvings).
        halvings: Deepest halving level.
        interp_its: Iterations of the target solve.
        example_set: Active example set during the step (empty without examples).
        weights: Example weights of the step.
        switched_to: Example set a trigger activated after the step, or ``None``.
    """

    step: int
    t: float
    h: float
    t_interp_ms: float
    t_tot_ms: float
    newton_its: int
    jacobians: int
    substeps: int
    halvings: int
    interp_its: int = 0
    example_set: str = ""
    weights: tuple[float, ...] = ()
    switched_to: str | None = None

    def csv_row(self) -> list[str]:
        """The CSV fields in :data:`CSV_COLUMNS` order."""
        return [
            str(self.step),
            f"{self.t:.9g}",
            f"{self.h:.9g}",
            f"{self.t_interp_ms:.4f}",
            f"{self.t_tot_ms:.4f}",
            str(self.newton_its),
            str(self.jacobians),
            str(self.substeps),
            str(self.halvings),
            str(self.interp_its),
            self.example_set,
            " ".join(f"{w:.6g}" for w in self.weights),
        ]


@dataclass
class RunSummary:
    """Result of :meth:`Simulation.run`.

    Attributes:
        scene: Scene name.
        steps: Steps completed in this run.
        t: Time reached.
        seconds: Wall time of the run (set-up excluded).
        t_interp_ms: Median interpolation time per step.
        t_tot_ms: Median total time per step.
        newton_its: Mean Newton iterations per step.
        files: Files written.
        error: The error that stopped the run, or ``None``.
        switches: ``(step, set)`` of every example-set switch.
        interrupted: Whether a signal stopped the run (at a step boundary).
        signal: The signal's name (``None``: not interrupted).
        resumed_from: The checkpoint's step a ``--resume`` run started from (0: none).
    """

    scene: str
    steps: int
    t: float
    seconds: float
    t_interp_ms: float
    t_tot_ms: float
    newton_its: float
    files: list[str] = field(default_factory=list)
    error: str | None = None
    switches: list[tuple[int, str]] = field(default_factory=list)
    interrupted: bool = False
    signal: str | None = None
    resumed_from: int = 0

    def line(self) -> str:
        """One human line."""
        state = "" if self.error is None else f" -- stopped: {self.error}"
        if self.interrupted:
            state = f" -- interrupted by {self.signal} (continue with fem-lb run --resume)"
        if self.resumed_from:
            state = f" (resumed from step {self.resumed_from}){state}"
        return (
            f"{self.scene}: {self.steps} steps to t = {self.t:.6g} s in {self.seconds:.2f} s "
            f"(median {self.t_tot_ms:.2f} ms/step, interpolation {self.t_interp_ms:.2f} ms, "
            f"{self.newton_its:.2f} Newton its/step){state}"
        )


# ---------------------------------------------------------------------------------------
# output
# ---------------------------------------------------------------------------------------
class _Output:
    """The files of one run (docs/design/simulation.md); rank 0 writes all but the VTX."""

    def __init__(self, sim: Simulation, rundir: RunDir, *, resume: bool = False):
        self.sim, self.rundir, self.opt = sim, rundir, sim.scene.output
        self.out = rundir.path
        self.resume = resume
        self.comm: MPI.Intracomm = sim.comm
        self.vtx: dolfinx.io.VTXWriter | None = None
        self.csv_file: IO[str] | None = None
        self.csv = None
        self.files: list[str] = []
        self.frames: list[tuple[float, np.ndarray]] = []
        self.n_steps = 0
        self.base = 0  # steps before this run that its strides count from (0: resumed)
        self._strip_at: set[int] = {0}
        # the user surface of a surface-file object at every frame (rank 0; surface_output.py)
        self.surfaces = SurfaceFrames.of(sim, self.out) if self.comm.rank == 0 else None

    @property
    def locked(self) -> bool:
        """Whether this run holds the folder's lock (:meth:`lock` succeeded)."""
        return self.rundir.locked

    def lock(self) -> None:
        """Lock the folder; a fresh run removes the last run's files. Collective."""
        self.rundir.acquire(fresh=not self.resume)

    def start(self) -> None:
        """Open the files (after :meth:`lock`). Collective."""
        sim, opt = self.sim, self.opt
        self.base = 0 if self.resume else len(sim.records)
        if opt.vtx:
            path = self.out / "displacement.bp"
            self.vtx = dolfinx.io.VTXWriter(self.comm, str(path), [sim.body.u], engine="BP4")
            self.vtx.write(sim.body.t)
            self.files.append(str(path))
        if opt.csv:
            on_root(self.comm, self._open_csv)
        self._frame(0)

    def _open_csv(self) -> None:
        path = self.out / "steps.csv"
        self.csv_file = open(path, "w", newline="")  # noqa: SIM115 - closed in close()
        self.csv = csv.writer(self.csv_file)
        self.csv.writerow(CSV_COLUMNS)
        for rec in self.sim.records if self.resume else ():  # the checkpoint's rows first
            self.csv.writerow(rec.csv_row())
        self.csv_file.flush()
        self.files.append(str(path))

    def plan(self, n: int) -> None:
        """The run will take ``n`` steps: choose the steps shown in the strip."""
        self._strip_at = {int(round(x)) for x in np.linspace(0, n, ANIMATION_FRAMES)}

    def _frame(self, k: int) -> None:
        if self.surfaces is not None and k % self.opt.every == 0:
            self.files.append(self.surfaces.write(k, self.sim.positions()))
        if self.opt.png and self.comm.rank == 0 and k in self._strip_at:
            self.frames.append((self.sim.body.t, self.sim.positions().copy()))

    def after_step(self, rec: StepRecord) -> None:
        """Write what follows a *successful* step. Collective."""
        self.n_steps += 1
        if self.vtx is not None and (rec.step - self.base) % self.opt.every == 0:
            self.vtx.write(rec.t)
        if self.opt.csv:
            on_root(self.comm, lambda: self._row(rec))
        self._frame(self.n_steps)

    def _row(self, rec: StepRecord) -> None:
        if self.csv is not None:
            self.csv.writerow(rec.csv_row())
            self.csv_file.flush()

    def close(self, summary: RunSummary) -> list[str]:
        """Close the files, write the strip and ``summary.json``, unlock. Collective."""
        try:
            if self.vtx is not None:
                self.vtx.close()
                self.vtx = None
            on_root(self.comm, lambda: self._finish(summary))
            return self.comm.bcast(self.files, root=0)
        finally:
            self.rundir.release()

    def _finish(self, summary: RunSummary) -> None:
        if self.csv_file is not None:
            self.csv_file.close()
            self.csv_file = None
        if self.opt.png and self.n_steps not in self._strip_at:  # stopped early
            self.frames.append((self.sim.body.t, self.sim.positions().copy()))
        if self.opt.png and self.frames:
            path = self.out / "frames.png"
            try:
                render_strip(self.sim, self.frames, path)
                self.files.append(str(path))
            except Exception as exc:  # noqa: BLE001 - a picture never fails a run
                log.warning("frames.png not written: %s", exc)
        path = self.out / "summary.json"
        data = dataclasses.asdict(summary)
        data["files"] = self.files + [str(path)]
        data.update(
            dofs=self.sim.n_dofs,
            surface_vertices=None if self.sim.surface is None else self.sim.surface.n_vertices,
            terms=list(self.sim.body_terms()),
            setup_seconds=self.sim.setup_seconds,
        )
        io.write_json(data, str(path))
        self.files.append(str(path))


class _Progress:
    """Plain-text progress bar with ETA on standard error (rank 0, terminals only)."""

    WIDTH = 30

    def __init__(self, total: int, root: bool, enabled: bool | None):
        self.total = max(int(total), 1)
        self.root = root
        if enabled is None:
            enabled = bool(getattr(sys.stderr, "isatty", lambda: False)())
        self.enabled = root and enabled
        self.t0 = time.perf_counter()
        self.last = 0.0
        self.done = 0

    def update(self, rec: StepRecord) -> None:
        self.done += 1
        if not self.enabled:
            return
        now = time.perf_counter()
        if now - self.last < 0.1 and self.done < self.total:
            return
        self.last = now
        frac = self.done / self.total
        fill = int(round(self.WIDTH * frac))
        eta = (now - self.t0) / self.done * (self.total - self.done)
        sys.stderr.write(
            f"\r[{'#' * fill}{'.' * (self.WIDTH - fill)}] {self.done}/{self.total} "
            f"t={rec.t:.4g} s {rec.t_tot_ms:6.2f} ms/step ETA {eta:5.1f} s "
        )
        sys.stderr.flush()

    def close(self, line: str | None) -> None:
        """End the progress display with ``line`` (``None``: none, the caller reports)."""
        if not self.root:
            return
        if self.enabled:
            sys.stderr.write("\n")
        if line is not None:
            sys.stderr.write(line + "\n")
        sys.stderr.flush()
