"""Backward-Euler steps of a soft body with one PETSc SNES: predictor, convergence, halving.

Usage: ``Stepper(state, potential, matrices, ...)``; ``step(h)`` and ``solve_static()``
return :class:`StepStats`. The stepper builds its operator (the residual and Jacobian of
the current terms) on first use and again whenever the potential's terms changed.
Collective: every method.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

from fem_lb.body.matrices import ConstantMatrices
from fem_lb.body.operator import FastOperator, Operator, ReferenceOperator, weak
from fem_lb.body.potential import Potential
from fem_lb.body.state import BodyState
from fem_lb.parallel import allreduce, info, petsc_options

__all__ = [
    "ATOL_PER_WEIGHT",
    "DEFAULT_REFRESH_EXCESS",
    "DEFAULT_REFRESH_RATIO",
    "DEFAULT_TIME_ERROR_RATIO",
    "DEFAULT_VELOCITY_TOL",
    "DIRECT_DEFAULTS",
    "ITERATIVE_DEFAULTS",
    "ITERATIVE_MIN_DOFS",
    "ITERATIVE_MIN_DOFS_CONSTANT",
    "MAX_HALVINGS",
    "PREDICTORS",
    "ROUNDING_FLOOR",
    "SNES_DEFAULTS",
    "SNES_PREFIX",
    "SOLVERS",
    "StepError",
    "StepStats",
    "Stepper",
]

#: Options prefix of the SNES (and its KSP/PC) of every soft body.
SNES_PREFIX = "fem_lb_snes_"
#: Default number of step halvings before a step is given up.
MAX_HALVINGS = 4
#: Default Jacobian reuse threshold of the modified Newton method (docs/design/body.md).
DEFAULT_REFRESH_RATIO = 0.5
#: Default budget of the count rule of the Jacobian refresh: a step starts with a fresh
#: Jacobian once the steps since the last refresh took, in all, this many Newton iterations
#: more than one above the step of that refresh (docs/design/body.md).
DEFAULT_REFRESH_EXCESS = 8
#: Default Newton increment tolerance, in body lengths per second (docs/design/body.md).
DEFAULT_VELOCITY_TOL = 1e-4
#: Default ratio of the Newton error of a time step to its time-discretisation error (the
#: increment test then also accepts an update of at most this fraction of the backward-Euler
#: local error estimate :math:`\tfrac12\|\mathbf u - \mathbf u_n - h\mathbf v_n\|_\infty`):
#: off by default, because such unconverged steps do not keep a free body's angular
#: momentum, and a stiff control then turns it steadily (docs/design/body.md).
DEFAULT_TIME_ERROR_RATIO: float | None = None
#: Initial guesses of a time step's Newton iteration.
PREDICTORS = ("extrapolated", "constant_velocity")
#: Library defaults under :data:`SNES_PREFIX`, whatever the linear solver (``snes_atol`` is
#: set from the body's mass).
SNES_DEFAULTS: dict[str, Any] = {
    "snes_type": "newtonls",
    "snes_linesearch_type": "bt",
    "snes_rtol": 1e-8,
    "snes_stol": 1e-12,
    "snes_max_it": 50,
}
#: Linear solver of the direct choice: MUMPS LDL^T (the Jacobian is an energy Hessian:
#: symmetric; pivoting makes an indefinite one fine).
DIRECT_DEFAULTS: dict[str, Any] = {
    "ksp_type": "preonly",
    "pc_type": "cholesky",
    "pc_factor_mat_solver_type": "mumps",
}
#: Linear solver of the iterative choice: CG with smoothed-aggregation GAMG (rigid-body
#: near-nullspace, block size 3), Eisenstat-Walker forcing, the interpolation kept when the
#: Jacobian is refreshed (docs/design/body.md).
ITERATIVE_DEFAULTS: dict[str, Any] = {
    "ksp_type": "cg",
    "ksp_rtol": 1e-3,
    "ksp_max_it": 200,
    "ksp_norm_type": "unpreconditioned",
    "snes_ksp_ew": True,
    "snes_ksp_ew_rtol0": 0.1,  # modified Newton contracts linearly: looser solves cost
    "snes_ksp_ew_rtolmax": 0.1,  # no Newton iterations (docs/design/body.md)
    "pc_type": "gamg",
    "pc_gamg_type": "agg",
    "pc_gamg_agg_nsmooths": 1,
    "pc_gamg_threshold": 0.02,
    "pc_gamg_reuse_interpolation": True,
    "mg_levels_ksp_type": "chebyshev",
    "mg_levels_pc_type": "jacobi",
    "mg_levels_ksp_max_it": 2,
}
#: The choices of a body's linear solver (``"auto"``: by size, :data:`ITERATIVE_MIN_DOFS`).
SOLVERS = ("auto", "direct", "iterative")
#: ``"auto"`` picks the iterative solver from this many unknowns on (the measured
#: crossover, BENCHMARKS.md ``scale``) ...
ITERATIVE_MIN_DOFS = 30000
#: ... or, for a constant Jacobian (quadratic material, no contact: factorised once), from
#: this many on (its triangular solves stay cheaper than the Krylov iterations).
ITERATIVE_MIN_DOFS_CONSTANT = 200000
#: ``snes_atol`` default = this times the norm of the nodal weight at 1 m/s^2
#: (residual accuracy of 1e-10 m/s^2 in acceleration)
ATOL_PER_WEIGHT = 1e-10
#: the absolute tolerance is never set below this many rounding units of the step's load
ROUNDING_FLOOR = 1e3 * np.finfo(float).eps

_REASONS: dict[int, str] = {}
for _key, _val in vars(PETSc.SNES.ConvergedReason).items():
    if not _key.startswith("_") and isinstance(_val, int):
        _REASONS.setdefault(_val, _key)


def check_settings(
    name: str,
    assembly: str,
    velocity_tol: float | None,
    predictor: str,
    solver: str = "auto",
    time_error_ratio: float | None = None,
) -> None:
    """Raise ``ValueError`` for an unknown ``assembly``, ``predictor`` or ``solver`` or a
    negative ``velocity_tol`` or ``time_error_ratio``."""
    if assembly not in ("fast", "ufl"):
        raise ValueError(f"{name}: assembly must be 'fast' or 'ufl', got {assembly!r}")
    if velocity_tol is not None and not velocity_tol >= 0:
        raise ValueError(f"{name}: velocity_tol must be >= 0 or None, got {velocity_tol}")
    if time_error_ratio is not None and not (0 <= time_error_ratio < 1):
        raise ValueError(
            f"{name}: time_error_ratio must be in [0, 1) or None, got {time_error_ratio}"
        )
    if predictor not in PREDICTORS:
        raise ValueError(f"{name}: predictor must be one of {PREDICTORS}, got {predictor!r}")
    if solver not in SOLVERS:
        raise ValueError(f"{name}: solver must be one of {SOLVERS}, got {solver!r}")


def reason_name(reason: int) -> str:
    """Name of a SNES converged reason."""
    return _REASONS.get(int(reason), str(reason))


class StepError(RuntimeError):
    """A time step failed even after the allowed halvings (state left at its start)."""


@dataclass
class StepStats:
    """What one step (or static solve) did.

    Attributes:
        h: The requested step.
        substeps: Number of accepted (sub)steps taken to cover ``h``.
        halvings: Deepest halving level used (0: the step went through at once).
        newton_iterations: SNES iterations over all attempts, failed ones included.
        krylov_iterations: Linear (KSP) iterations over all attempts (one per Newton
            iteration with the direct solver).
        jacobian_assemblies: Jacobians assembled (each one also means a factorisation or a
            preconditioner set-up).
        failed_solves: SNES solves that did not converge (then retried).
        seconds: Wall time.
        reasons: SNES converged reason (name) of each solve, in order.
    """

    h: float
    substeps: int = 0
    halvings: int = 0
    newton_iterations: int = 0
    krylov_iterations: int = 0
    jacobian_assemblies: int = 0
    failed_solves: int = 0
    seconds: float = 0.0
    reasons: list[str] = field(default_factory=list)


class Stepper:
    """The SNES of a body's steps and everything around a solve.

    Args:
        state: The state it advances.
        potential: The terms.
        matrices: The constant matrices.
        name: Name used in messages.
        size: Length scale :math:`L` of ``velocity_tol``.
        assembly: ``"fast"`` (:class:`~fem_lb.body.operator.FastOperator`) or ``"ufl"``
            (:class:`~fem_lb.body.operator.ReferenceOperator`).
        options: Caller PETSc options under :data:`SNES_PREFIX`.
        refresh_ratio: Jacobian reuse threshold (``None``: full Newton).
        refresh_excess: Budget of the count rule (``None``: none): a reused Jacobian is
            refreshed at the start of a step once the steps since the last refresh took
            this many Newton iterations in excess of ``b + 1`` each (``b``: the iterations
            of the step that refreshed it). Counts only, so the same on every rank and run.
        max_halvings: Step halvings before :class:`StepError`.
        velocity_tol: Newton increment tolerance (body lengths per second) or ``None`` (no
            increment test at all: PETSc's tests alone).
        time_error_ratio: The increment test also accepts an update of at most this
            fraction of the step's time-discretisation error estimate
            :math:`\\tfrac12\\|\\mathbf u - \\mathbf u_n - h\\mathbf v_n\\|_\\infty`
            (``None``: ``velocity_tol`` alone).
        predictor: One of :data:`PREDICTORS`.
        solver: One of :data:`SOLVERS`: the defaults of the linear solver
            (:data:`DIRECT_DEFAULTS` or :data:`ITERATIVE_DEFAULTS`; ``"auto"``: iterative
            from :data:`ITERATIVE_MIN_DOFS` unknowns on). Caller and command-line options
            override them.

    Attributes:
        snes: The ``PETSc.SNES``.
        iterative: Whether the default linear solver is the iterative one (the choice of
            ``solver``).
        linear_solver: The KSP and PC types in use after the options, e.g. ``"cg+gamg"``
            or ``"preonly+cholesky"``.
        last_stats: :class:`StepStats` of the last step or static solve.
    """

    def __init__(
        self,
        state: BodyState,
        potential: Potential,
        matrices: ConstantMatrices,
        *,
        name: str,
        size: float,
        assembly: str,
        options: Mapping[str, Any] | None,
        refresh_ratio: float | None,
        max_halvings: int,
        velocity_tol: float | None,
        predictor: str,
        solver: str = "auto",
        refresh_excess: int | None = DEFAULT_REFRESH_EXCESS,
        time_error_ratio: float | None = DEFAULT_TIME_ERROR_RATIO,
    ):
        check_settings(name, assembly, velocity_tol, predictor, solver, time_error_ratio)
        if refresh_excess is not None and not refresh_excess >= 0:
            raise ValueError(f"{name}: refresh_excess must be >= 0 or None, got {refresh_excess}")
        self.state = state
        self.potential = potential
        self.matrices = matrices
        self.name = name
        self.comm: MPI.Intracomm = potential.mesh.comm
        self.size = size
        self.assembly = assembly
        self.refresh_ratio = refresh_ratio
        self.refresh_excess = refresh_excess
        self.max_halvings = int(max_halvings)
        self.velocity_tol = velocity_tol
        self.time_error_ratio = time_error_ratio
        self.predictor = predictor
        self.solver = solver
        self.iterative = self.choose_iterative(constant_jacobian=potential.quadratic)
        self.linear_solver = ""
        self.last_stats: StepStats | None = None
        self._stats = StepStats(h=0.0)  # of the step in progress
        self._w = 0.0  # 1/h^2 of the solve in progress (0: static)
        self._f0 = 0.0  # its initial residual norm
        self._inertial: np.ndarray | None = None  # u_n + h v_n (owned) of the step in progress
        self._operator: Operator | None = None
        self._revision = -1  # the potential's revision the operator was built for
        self._base_its = 0  # Newton iterations of the last step that assembled a Jacobian
        self._excess = 0  # iterations in excess of _base_its + 1 since then
        self.snes: PETSc.SNES = PETSc.SNES().create(self.comm)
        self.snes.setOptionsPrefix(SNES_PREFIX)
        self._options: dict[str, Any] = {}
        self._tolerances: tuple[float, float, float, int] = self.snes.getTolerances()
        self.set_options(options)

    # ---------------------------------------------------------------------------------
    # the operator and the options
    # ---------------------------------------------------------------------------------
    @property
    def operator(self) -> Operator:
        """The operator of the current terms, (re)built here when they changed. Collective.

        Building imposes the prescribed displacements and velocities on the state.
        """
        if self._operator is None or self._revision != self.potential.revision:
            self._operator = None  # free the old one first
            pot, state = self.potential, self.state
            if self.assembly == "fast":
                op: Operator = FastOperator(pot, self.matrices, state, prefix=SNES_PREFIX)
            else:
                op = ReferenceOperator(pot, state, prefix=SNES_PREFIX)
            op.A.setNearNullSpace(self.matrices.near_nullspace)
            op.attach(self.snes)
            constant = isinstance(op, FastOperator) and op.J_nl is None
            if self.choose_iterative(constant_jacobian=constant) != self.iterative:
                self.iterative = not self.iterative
                self.set_options(self._options)
            pot.dirichlet.impose(state.t, (state.u.x.array, state.u_n.x.array), state.v_n.x.array)
            self._operator = op
            self._revision = pot.revision
        return self._operator

    def choose_iterative(self, *, constant_jacobian: bool) -> bool:
        """Whether the default linear solver is the iterative one (see ``solver``)."""
        if self.solver != "auto":
            return self.solver == "iterative"
        limit = ITERATIVE_MIN_DOFS_CONSTANT if constant_jacobian else ITERATIVE_MIN_DOFS
        return self.matrices.n_dofs >= limit

    def snes_defaults(self) -> dict[str, Any]:
        """:data:`SNES_DEFAULTS` and the linear solver's defaults, with the body's absolute
        tolerance."""
        linear = ITERATIVE_DEFAULTS if self.iterative else DIRECT_DEFAULTS
        return dict(SNES_DEFAULTS, **linear, snes_atol=ATOL_PER_WEIGHT * self.matrices.weight_norm)

    def set_options(self, options: Mapping[str, Any] | None) -> None:
        """Replace the caller's options; apply defaults < caller < command line."""
        self._options = dict(options or {})
        with petsc_options(SNES_PREFIX, self.snes_defaults(), self._options):
            self.snes.setFromOptions()
        ksp = self.snes.getKSP()
        self.linear_solver = f"{ksp.getType()}+{ksp.getPC().getType()}"
        self._tolerances = self.snes.getTolerances()
        self.snes.setConvergenceTest(weak(self._converged))
        self.snes.setLineSearchPreCheck(weak(self._precheck))

    def _increment_small(self, dinf: float, x_next: np.ndarray) -> bool:
        """Whether an update of max norm ``dinf`` to the (owned) iterate ``x_next`` passes
        the increment test (see :meth:`_converged`). Collective."""
        if dinf <= self.velocity_tol * self.size / math.sqrt(self._w):
            return True
        if self.time_error_ratio and self._inertial is not None:
            local = float(np.abs(x_next - self._inertial).max()) if x_next.size else 0.0
            return dinf <= self.time_error_ratio * 0.5 * allreduce(self.comm, local, "max")
        return False

    def _precheck(self, x: PETSc.Vec, y: PETSc.Vec, *args: Any) -> None:
        """Before the line search of a time step: when the full Newton update ``x - y``
        already passes the increment test, the residual there is not assembled (the SNES
        sees ``0`` and :meth:`_converged` accepts it), saving one residual per step."""
        op = self._operator
        if self.velocity_tol is None or self._w == 0.0 or not isinstance(op, FastOperator):
            return
        dinf = y.norm(PETSc.NormType.NORM_INFINITY)
        op.skip_next_residual = self._increment_small(dinf, x.array_r - y.array_r)

    def _converged(self, snes: PETSc.SNES, it: int, norms: tuple[float, float, float]) -> int:
        r"""PETSc's default test (atol, rtol, stol, divtol) plus the increment test.

        Increment test (time steps only, ``velocity_tol`` not ``None``): converged when
        the last Newton update satisfies :math:`\|\delta\mathbf u\|_\infty \le
        \max(\epsilon_v L h, \theta e)`: the step's velocity is known to ``velocity_tol``
        body lengths per second, or its Newton error is at most ``time_error_ratio``
        :math:`\theta` of the backward-Euler local error estimate
        :math:`e = \tfrac12\|\mathbf u - \mathbf u_n - h\mathbf v_n\|_\infty
        \approx \tfrac12 h^2\|\mathbf a\|_\infty`.
        """
        xnorm, ynorm, fnorm = norms
        R = PETSc.SNES.ConvergedReason
        rtol, atol, stol, _ = snes.getTolerances()
        op = self._operator
        if it > 0 and isinstance(op, FastOperator) and op.skipped and fnorm == 0.0:
            return R.CONVERGED_SNORM_RELATIVE  # accepted by _precheck, residual not assembled
        if it == 0:
            self._f0 = fnorm
        if not math.isfinite(fnorm):
            return R.DIVERGED_FUNCTION_NANORINF
        if fnorm < atol:
            return R.CONVERGED_FNORM_ABS
        if it == 0:
            return R.ITERATING
        if fnorm <= rtol * self._f0:
            return R.CONVERGED_FNORM_RELATIVE
        if ynorm < stol * xnorm:
            return R.CONVERGED_SNORM_RELATIVE
        divtol = snes.getDivergenceTolerance()
        if divtol > 0 and fnorm > divtol * self._f0:
            return R.DIVERGED_DTOL
        if self.velocity_tol is not None and self._w > 0.0:
            dinf = snes.getSolutionUpdate().norm(PETSc.NormType.NORM_INFINITY)
            if self._increment_small(dinf, snes.getSolution().array_r):
                return R.CONVERGED_SNORM_RELATIVE
        return R.ITERATING

    # ---------------------------------------------------------------------------------
    # solves
    # ---------------------------------------------------------------------------------
    def _solve(self, op: Operator, h: float | None, fresh: bool) -> tuple[bool, str]:
        """One SNES solve from the prediction; ``u`` is reset to ``u_n`` on failure."""
        state, snes = self.state, self.snes
        t_next = state.t if h is None else state.t + h
        self._w = 0.0 if h is None else 1.0 / h**2
        self.potential.prepare(h, t_next)
        load = op.prepare(h)
        if load is not None:  # rounding floor of the absolute tolerance
            atol = self._tolerances[1]
            snes.setTolerances(atol=max(atol, ROUNDING_FLOOR * load))
        u = state.u.x.array
        self._inertial = None
        if h is not None:
            u[:] = state.u_n.x.array + h * state.v_n.x.array
            self._inertial = u[: op.x.getLocalSize()].copy()
            if self.predictor == "extrapolated" and state.acceleration is not None:
                u[:] += h * h * state.acceleration
        for bc in op.bcs:
            bc.set(u)
        op.begin_solve(fresh or self.refresh_ratio is None, self.refresh_ratio or 0.0)
        with petsc_options(SNES_PREFIX, self.snes_defaults(), self._options):
            op.solve(snes)
        reason = snes.getConvergedReason()
        self._stats.newton_iterations += snes.getIterationNumber()
        self._stats.krylov_iterations += snes.getLinearSolveIterations()
        finite = bool(allreduce(self.comm, int(np.isfinite(u).all()), "min"))
        ok = reason > 0 and finite
        name = reason_name(reason) if finite else f"{reason_name(reason)} (non-finite u)"
        self._stats.reasons.append(name)
        if not ok:
            self._stats.failed_solves += 1
            u[:] = state.u_n.x.array
            op.forget_jacobian()
        return ok, name

    def _advance(self, op: Operator, h: float, depth: int) -> None:
        ok, reason = self._solve(op, h, fresh=False)
        if not ok and op.reuses_jacobian and self.refresh_ratio is not None:
            ok, reason = self._solve(op, h, fresh=True)
        if ok:
            self.state.accept(h, keep_acceleration=self.predictor == "extrapolated")
            self._stats.substeps += 1
            return
        t = self.state.t
        if depth >= self.max_halvings:
            raise StepError(
                f"{self.name}: backward-Euler step failed at t = {t:.9g} with h = {h:.3g} "
                f"after {depth} halvings (SNES: {reason}); state restored to the start of "
                f"the step"
            )
        info(self.comm, "%s: step at t = %.9g, h = %.3g failed (%s); retrying as 2 steps "
             "of %.3g", self.name, t, h, reason, h / 2)  # fmt: skip
        self._stats.halvings = max(self._stats.halvings, depth + 1)
        self._advance(op, 0.5 * h, depth + 1)
        self._advance(op, 0.5 * h, depth + 1)

    def step(self, h: float) -> StepStats:
        """Advance by one backward-Euler step of size ``h`` (halved on failure).

        Raises:
            StepError: The step failed after ``max_halvings`` halvings; the state is that
                of the step's start.
        """
        if not h > 0:
            raise ValueError(f"{self.name}: time step must be positive, got {h}")
        t0 = time.perf_counter()
        op = self.operator
        self._stats = StepStats(h=h)
        n0 = op.jacobian_assemblies
        if self._refresh_due(op):
            op.forget_jacobian()
        snap = self.state.snapshot()
        try:
            self._advance(op, float(h), 0)
        except BaseException:
            self.state.restore(snap)
            op.forget_jacobian()
            raise
        finally:
            self._stats.jacobian_assemblies = op.jacobian_assemblies - n0
            self._stats.seconds = time.perf_counter() - t0
            self.last_stats = self._stats
        self._count_excess(self._stats)
        return self._stats

    def _refresh_due(self, op: Operator) -> bool:
        """Whether the count rule asks for a fresh Jacobian at the start of this step."""
        return (
            op.reuses_jacobian
            and self.refresh_ratio is not None
            and self.refresh_excess is not None
            and self._excess >= self.refresh_excess
        )

    def _count_excess(self, stats: StepStats) -> None:
        """Update the count rule's budget after an accepted step."""
        if stats.jacobian_assemblies > 0:
            self._base_its, self._excess = stats.newton_iterations, 0
        else:
            self._excess += max(0, stats.newton_iterations - self._base_its - 1)

    def solve_static(self) -> StepStats:
        """Static equilibrium at the current time; sets ``v = 0``.

        Raises:
            StepError: SNES did not converge (state unchanged).
        """
        t0 = time.perf_counter()
        op = self.operator
        self._stats = StepStats(h=0.0)
        n0 = op.jacobian_assemblies
        state = self.state
        state.u_n.x.array[:] = state.u.x.array
        try:
            ok, reason = self._solve(op, None, fresh=True)
        finally:
            self._stats.jacobian_assemblies = op.jacobian_assemblies - n0
            self._stats.seconds = time.perf_counter() - t0
            self.last_stats = self._stats
        if not ok:
            raise StepError(f"{self.name}: static solve failed (SNES: {reason})")
        state.u_n.x.array[:] = state.u.x.array
        state.v_n.x.array[:] = 0.0
        self._stats.substeps = 1
        return self._stats
