"""The simulation: a scene's body, examples and control stepped in time.

Usage::

    sim = Simulation(load_scene("scenes/bar_twist.toml"), MPI.COMM_WORLD)
    summary = sim.run()  # or sim.step(), N times

Collective: construction, :meth:`Simulation.step` and :meth:`Simulation.run`.
docs/design/simulation.md describes the stages.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Mapping
from contextlib import nullcontext
from typing import Any

import numpy as np
from mpi4py import MPI

from fem_lb.body import SoftBody
from fem_lb.control import ExampleControl, SurfaceCoupling
from fem_lb.geometry import SurfaceMesh, tet_volumes
from fem_lb.interpolation import ExampleInterpolator, RegionalInterpolator
from fem_lb.parallel import info
from fem_lb.registration import Registration
from fem_lb.scene import Scene
from fem_lb.shape_space import Example, LocalRegion, MaskedRegion, ShapeBasis, VolumeBasis
from fem_lb.simulation.build import build_body, build_shape_space, check_scene
from fem_lb.simulation.checkpoint import (
    read_checkpoint,
    restore_checkpoint,
    scene_digest,
    write_checkpoint,
)
from fem_lb.simulation.examples import CacheDir
from fem_lb.simulation.interrupt import StopRequest
from fem_lb.simulation.mesh_sources import read_object
from fem_lb.simulation.output import RunSummary, StepRecord, _Output, _Progress
from fem_lb.simulation.rundir import CHECKPOINT_FILE, RunDir
from fem_lb.spectra import Spectrum

__all__ = [
    "Simulation",
    "body_terms",
    "twist_angle",
]

#: Terms of every body's potential (not listed in :attr:`Simulation.terms`).
_ALWAYS = ("elasticity", "inertia")


def body_terms(body: SoftBody) -> tuple[str, ...]:
    """Names of the terms assembled in a body's potential: :attr:`SoftBody.terms`."""
    return body.terms


def twist_angle(rest: np.ndarray, current: np.ndarray, vertices: np.ndarray) -> float:
    """Rotation (degrees, right-hand rule about +x) of a cross-section's vertices.

    The least-squares 2-D rotation of the ``(y, z)`` coordinates (centred) from ``rest`` to
    ``current`` of the given vertices.
    """
    p0 = rest[vertices][:, 1:] - rest[vertices][:, 1:].mean(axis=0)
    p = current[vertices][:, 1:] - current[vertices][:, 1:].mean(axis=0)
    cross = float(np.sum(p0[:, 0] * p[:, 1] - p0[:, 1] * p[:, 0]))
    return math.degrees(math.atan2(cross, float(np.sum(p0 * p))))


class Simulation:
    """A scene's body, shape space and examples, stepped in time. Collective.

    Args:
        scene: The validated scene.
        comm: MPI communicator (default ``COMM_WORLD``); every rank builds the same
            (redundant) shape space, the body is distributed.
        cache_dir: Registration cache (``None``: :func:`fem_lb.registration.register`'s
            default ``.fem_lb_cache``; ``False``: no cache).
        body_options: Extra keyword arguments of :class:`~fem_lb.body.SoftBody` (e.g.
            ``assembly="ufl"``); the scene's ``[solver]`` table is its ``options``.
        progress: Show a progress bar (``None``: when standard error is a terminal).

    Raises:
        ValueError: Parts of a scene this class does not support
            (:func:`~fem_lb.simulation.build.check_scene`), an example that needs
            correspondences and has none.

    Attributes:
        scene: The scene.
        comm: The communicator.
        progress: The ``progress`` argument.
        volumetric: Whether the scene's examples use ``transfer = "volumetric"``.
        object_mesh: The object's :class:`~fem_lb.simulation.mesh_sources.ObjectMesh`
            (tet mesh, and a surface file's user surface).
        points: ``(N, 3)`` rest positions of the object's tet mesh (input order).
        tets: ``(C, 4)`` its tetrahedra.
        size: Largest extent of the rest mesh.
        body: The :class:`~fem_lb.body.SoftBody`.
        space: The :class:`~fem_lb.simulation.build.ShapeSpaceSetup` (eigen-surface,
            basis, examples, interpolator; empty without examples).
        control: The :class:`~fem_lb.control.ExampleControl` (``None`` without examples).
        records: :class:`StepRecord` of every step taken.
        switches: ``(step, set)`` of every example-set switch.
        setup_seconds: Wall time of the constructor.
    """

    def __init__(
        self,
        scene: Scene,
        comm: MPI.Intracomm | None = None,
        *,
        cache_dir: CacheDir = None,
        body_options: Mapping[str, Any] | None = None,
        progress: bool | None = None,
    ):
        t0 = time.perf_counter()
        check_scene(scene)
        self.scene = scene
        self.comm = comm or MPI.COMM_WORLD
        self.progress = progress
        self.volumetric = bool(scene.examples) and scene.shape_space.transfer == "volumetric"
        self.object_mesh = read_object(scene.object, self.comm, cache_dir)  # surface file: tets
        self.points, self.tets = self.object_mesh.points, self.object_mesh.tets
        self.body = build_body(scene, self.comm, self.points, self.tets, body_options)
        self.size = float(np.ptp(self.points, axis=0).max())
        vol = np.abs(tet_volumes(self.points, self.tets))
        self._vertex_mass = np.bincount(
            self.tets.ravel(), weights=np.repeat(vol / 4.0, 4), minlength=len(self.points)
        )
        self.space = build_shape_space(
            scene,
            self.comm,
            self.points,
            self.tets,
            self.body.surface,
            cache_dir=cache_dir,
            user_surface=self.object_mesh.surface,
            object_parts=self.object_mesh.parts,
        )
        self.control: ExampleControl | None = None
        if self.space.interpolator is not None:
            self.control = ExampleControl(self.space.interpolator, self.points, self.space.coupling)
        self.records: list[StepRecord] = []
        self.switches: list[tuple[int, str]] = []
        _ = self.body.snes  # compile the forms and assemble the constant parts now
        self._u = self.body.displacement()  # zero, or the clamps' prescribed values
        self._centroid = self.centroid()
        self.setup_seconds = time.perf_counter() - t0
        info(
            self.comm,
            "%s: set up in %.2f s (%s)",
            scene.name,
            self.setup_seconds,
            ", ".join(self.terms),
        )

    # ------------------------------------------------------------------ the shape space
    @property
    def surface(self) -> SurfaceMesh | None:
        """The eigen-surface (``None`` without examples)."""
        return self.space.surface

    @property
    def coupling(self) -> SurfaceCoupling | None:
        """The :class:`~fem_lb.control.SurfaceCoupling` (``None`` without examples or
        when volumetric)."""
        return self.space.coupling

    @property
    def spectrum(self) -> Spectrum | None:
        """The object's eigenpairs (``None`` without examples)."""
        return self.space.spectrum

    @property
    def basis(self) -> ShapeBasis | VolumeBasis | None:
        """The object's :class:`~fem_lb.shape_space.ShapeBasis` (``None`` without)."""
        return self.space.basis

    @property
    def examples(self) -> list[Example]:
        """The :class:`~fem_lb.shape_space.Example` of every scene example."""
        return self.space.examples

    @property
    def registrations(self) -> list[Registration | None]:
        """The :class:`~fem_lb.registration.Registration` of every example (``None``
        where none was run)."""
        return self.space.registrations

    @property
    def regions(self) -> dict[str, LocalRegion | MaskedRegion]:
        """``name -> LocalRegion | MaskedRegion`` of the ``[[regions]]`` (empty without)."""
        return self.space.regions

    @property
    def region_registrations(self) -> list[tuple[str, int, Registration | None]]:
        """``(region name, example index, Registration or None)`` of every region example
        on another mesh than the object's."""
        return self.space.region_registrations

    @property
    def interpolator(self) -> ExampleInterpolator | RegionalInterpolator | None:
        """The example interpolator (``None`` without examples)."""
        return self.space.interpolator

    @property
    def terms(self) -> list[str]:
        """What the scene added to the body, in the body's order (:func:`body_terms`
        without the ever-present elasticity and inertia)."""
        return [t for t in self.body.terms if t not in _ALWAYS]

    # ------------------------------------------------------------------ state
    @property
    def t(self) -> float:
        """Current time."""
        return self.body.t

    @property
    def n_dofs(self) -> int:
        """Degrees of freedom of the body."""
        return self.body.n_dofs

    def body_terms(self) -> tuple[str, ...]:
        """The terms assembled in the body (:func:`body_terms`)."""
        return body_terms(self.body)

    def displacement(self) -> np.ndarray:
        """Current displacement ``(N, 3)`` (input order, every rank; no communication)."""
        return self._u

    def positions(self) -> np.ndarray:
        """Current positions ``(N, 3)`` (input order, every rank; no communication)."""
        return self.points + self._u

    def centroid(self, positions: np.ndarray | None = None) -> np.ndarray:
        """Mass centroid of the body (lumped vertex masses)."""
        x = self.positions() if positions is None else positions
        return self._vertex_mass @ x / self._vertex_mass.sum()

    # ------------------------------------------------------------------ stepping
    def step(self, h: float | None = None) -> StepRecord:
        """One time step (docs/design/simulation.md, run time 1-5). Collective.

        Args:
            h: Step size (default the scene's ``[time] h``).

        Returns:
            The :class:`StepRecord` (also appended to :attr:`records`).

        Raises:
            StepError: The body's step failed after its halvings; the state (and the
                interpolator's active set) is that of the step's start.
        """
        h = self.scene.time.h if h is None else float(h)
        t0 = time.perf_counter()
        u = self._u
        t_interp, its, set_name, weights = 0.0, 0, "", ()
        if self.control is not None:
            self.body.set_target_displacement(self.control.update(u))
            res, t_interp = self.control.result, self.control.seconds
            its, set_name = res.iterations, res.example_set
            weights = tuple(float(w) for w in res.weights)
        stats = self.body.step(h)
        self._u = self.body.displacement()
        switched = self._triggers()
        t_tot = time.perf_counter() - t0
        rec = StepRecord(
            step=len(self.records) + 1,
            t=self.body.t,
            h=h,
            t_interp_ms=1e3 * t_interp,
            t_tot_ms=1e3 * t_tot,
            newton_its=stats.newton_iterations,
            jacobians=stats.jacobian_assemblies,
            substeps=stats.substeps,
            halvings=stats.halvings,
            interp_its=its,
            example_set=set_name,
            weights=weights,
            switched_to=switched,
        )
        self.records.append(rec)
        return rec

    def _triggers(self) -> str | None:
        c_new = self.centroid()
        c_old, self._centroid = self._centroid, c_new
        if self.interpolator is None:
            return None
        switched = None
        axis = {"x": 0, "y": 1, "z": 2}
        for trig in self.scene.triggers:  # in file order; a chain may advance twice
            k = axis[trig.centroid_axis]
            v = trig.crosses
            if trig.fires(c_old[k], c_new[k], self.interpolator.current_set):
                self.interpolator.use_set(trig.example_set)
                switched = trig.example_set
                self.switches.append((len(self.records) + 1, switched))
                info(
                    self.comm,
                    "%s: t = %.6g: centroid %s crossed %g, example set %r",
                    self.scene.name,
                    self.body.t,
                    trig.centroid_axis,
                    v,
                    switched,
                )
        return switched

    # ------------------------------------------------------------------ running
    def resume_from(
        self, records: list[StepRecord], switches: list[tuple[int, str]], centroid: np.ndarray
    ) -> None:
        """Take the step history of a checkpoint (:mod:`fem_lb.simulation.checkpoint`, which
        has set the body and interpolator state). Collective."""
        self.records = list(records)
        self.switches = list(switches)
        self._u = self.body.displacement()
        self._centroid = np.asarray(centroid, dtype=np.float64)

    def run(
        self,
        steps: int | None = None,
        out_dir: str | os.PathLike | None = None,
        *,
        resume: bool = False,
        checkpoint_every: int | None = None,
        stop: StopRequest | None = None,
        after_first_step: Callable[[], None] | None = None,
    ) -> RunSummary:
        """Run to ``steps`` steps (default the scene's) and write the scene's output. Collective.

        SIGINT and SIGTERM stop the run at the next step boundary on every rank (the files
        are closed, a checkpoint and ``summary.json`` with ``interrupted`` are written).

        Args:
            steps: Number of steps; with ``resume`` the total, the checkpoint's included
                (the run continues to it).
            out_dir: Output directory (default the scene's ``[output] dir``; it must be the
                same path on every rank).
            resume: Continue from the folder's checkpoint (its files are kept).
            checkpoint_every: Steps between checkpoints (default the scene's ``[output]
                checkpoint_every``; 0: only when the run stops).
            stop: Installed signal handlers to read (the caller's, e.g. the CLI's from
                before the set-up); default: the run installs its own.
            after_first_step: Called once after the first step (every solver is set up
                then), e.g. to refuse command-line options no solver read; what it raises
                ends the run as a failed step does.

        Returns:
            The :class:`RunSummary` (its line is printed on rank 0).

        Raises:
            StepError: A step failed (after the files of the completed steps were closed).
            OSError: The output folder or a file cannot be written; no checkpoint.
            ValueError: Another run holds the folder's lock; a checkpoint of another scene
                or rank count.
        """
        n = self.scene.time.n_steps if steps is None else int(steps)
        every = self.scene.output.checkpoint_every if checkpoint_every is None else checkpoint_every
        if every < 0:
            raise ValueError(f"checkpoint_every must be >= 0, got {every}")
        rundir = RunDir(self.scene.output.dir if out_dir is None else out_dir, self.comm)
        ckpt = rundir.path / CHECKPOINT_FILE
        digest = scene_digest(self.scene)
        writer = _Output(self, rundir, resume=resume)
        bar = None
        t0 = time.perf_counter()
        error, signum, first = None, 0, len(self.records)
        bad_input = False
        try:
            with nullcontext(stop) if stop is not None else StopRequest() as stop:
                stop.reinstall()
                writer.lock()
                if resume:
                    restore_checkpoint(
                        self, read_checkpoint(ckpt, self.comm, digest, len(self.points))
                    )
                writer.start()
                first = len(self.records)
                todo = max(n - first, 0) if resume else n
                writer.plan(todo)
                bar = _Progress(todo, self.comm.rank == 0, self.progress)
                saved = first
                for _ in range(todo):
                    signum = stop.requested(self.comm)
                    if signum:
                        break
                    rec = self.step()
                    writer.after_step(rec)
                    bar.update(rec)
                    if after_first_step is not None:
                        after_first_step()
                        after_first_step = None
                    if every and (rec.step - writer.base) % every == 0:
                        write_checkpoint(self, ckpt, digest)
                        saved = len(self.records)
                        self.body.stepper.operator.forget_jacobian()  # as a resumed run
                if len(self.records) > saved:
                    write_checkpoint(self, ckpt, digest)
        except BaseException as exc:
            error = f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
            bad_input = isinstance(exc, (ValueError, OSError))  # its one line says it all
            raise
        finally:
            recs = self.records[first:]
            summary = RunSummary(
                scene=self.scene.name,
                steps=len(recs),
                t=self.body.t,
                seconds=time.perf_counter() - t0,
                t_interp_ms=float(np.median([r.t_interp_ms for r in recs])) if recs else 0.0,
                t_tot_ms=float(np.median([r.t_tot_ms for r in recs])) if recs else 0.0,
                newton_its=float(np.mean([r.newton_its for r in recs])) if recs else 0.0,
                error=error,
                switches=list(self.switches),
                interrupted=bool(signum),
                signal=StopRequest.signal_name(signum) or None,
                resumed_from=first if resume else 0,
            )
            if writer.locked:
                summary.files = writer.close(summary)
            if bar is not None:
                bar.close(None if bad_input else summary.line())
        return summary
