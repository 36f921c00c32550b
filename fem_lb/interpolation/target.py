"""The target shape (Eq. 6): minimiser of the weighted discrete-shells energy."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fem_lb.interpolation.jacobian import ReducedJacobian
from fem_lb.interpolation.newton import levenberg_marquardt, newton_cg, newton_or_gauss_newton
from fem_lb.interpolation.reduced import ReducedGeometry, ResidualWeights, ShellGeometry
from fem_lb.interpolation.references import CombinedReference, ExampleReferences
from fem_lb.interpolation.second_order import SecondOrderTerm
from fem_lb.interpolation.shells import DiscreteShells

__all__ = [
    "TargetResult",
    "TargetSolver",
]


@dataclass(frozen=True)
class TargetResult:
    """Result of :meth:`TargetSolver.solve`.

    Attributes:
        t: Target coefficients, shape ``(m, 3)``.
        iterations: Number of Gauss--Newton iterations (Jacobian evaluations).
        energy: Final :math:`\\sum_i w_i E(x(t), x(e_i))` (from the combined references).
        converged: Whether a stopping criterion was met before ``max_iter``.
        curvature: The updated second-order estimate :math:`S` of a quasi-Newton solve
            (``(3m, 3m)``), ``None`` for Gauss--Newton (see :meth:`TargetSolver.solve`).
        gauss_newton: The :math:`H_0` (:math:`J^TJ`) a quasi-Newton solve used (``None``
            for Gauss--Newton).
    """

    t: np.ndarray
    iterations: int
    energy: float
    converged: bool
    curvature: np.ndarray | None = None
    gauss_newton: np.ndarray | None = None


class _WeightedResidual:
    """The least-squares problem of one solve: the residual for fixed combined weights."""

    def __init__(
        self,
        geometry: ReducedGeometry,
        jacobian: ReducedJacobian,
        weights: ResidualWeights,
        second: SecondOrderTerm | None = None,
    ) -> None:
        self.geometry = geometry
        self.jacobian = jacobian
        self.weights = weights
        self.second = second
        self.n_residuals = geometry.n_residuals

    def residual(self, t: np.ndarray) -> tuple[np.ndarray, ShellGeometry]:
        return self.geometry.residual(t, self.weights)

    def gradient(self, state: ShellGeometry, r: np.ndarray, rows: bool) -> np.ndarray:
        return self.jacobian.gradient(state, r, self.weights, rows)

    def gauss_newton_matrix(self) -> np.ndarray:
        return self.jacobian.gauss_newton_matrix()

    def second_order_matrix(self, t: np.ndarray, state: ShellGeometry, r: np.ndarray):
        return self.second.matrix(t, state, r, self.weights)


class TargetSolver:
    r"""Solve Eq. (6), :math:`\min_t \sum_i w_i E(x(t), x(e_i))`, in the reduced shape space.

    All example-dependent data are precomputed (:class:`ExampleReferences`); :meth:`solve`
    combines them with one ``w @ table`` product and runs Levenberg--Marquardt
    (:func:`~fem_lb.interpolation.newton.levenberg_marquardt`) on the ``3m`` unknowns with
    the analytic Jacobian (:class:`ReducedJacobian`), so the cost of an iteration does not
    depend on the number of examples. ``docs/design/interpolation.md`` has the derivation
    and the costs.

    Args:
        x_rest: Object rest positions ``(n, 3)``.
        triangles: Object surface triangles ``(t, 3)`` (consistently oriented).
        lam: Eigenvalues ``(m,)``, ascending, non-zero.
        phi: :math:`M`-orthonormal eigenfunctions ``(n, m)``.
        c_rest: Rest coefficients ``(m, 3)`` (``project(x_rest, phi, lam, M)``).
        examples: Example coefficients ``(k, m, 3)``, registered to the object's basis.
        k_stretch: Stretching weight :math:`k_s`.
        k_bend: Bending weight :math:`k_b`.
        k_volume: Volume weight :math:`k_v` (closed surfaces only).
        tol: Relative tolerance on the step (:math:`\|\delta\| \le tol\,\|t\|`) and on the
            energy decrease of the last step (:math:`f_{old} - f_{new} \le tol\, f_{old}`).
        max_iter: Maximum number of Gauss--Newton iterations (Jacobian evaluations; rejected
            damped trial steps cost one residual evaluation each and are not counted).
        jacobian_dtype: Precision of the stored Jacobian, which is used only to accumulate the
            Gauss--Newton matrix :math:`J^T J` (``float32`` halves the dominant cost; the
            residuals, the gradient :math:`J^T r`, the energy and hence the converged
            solution stay double precision). ``float64`` gives the exact Gauss--Newton
            matrix.

    Raises:
        ValueError: Inconsistent shapes, a zero eigenvalue, no examples, another
            ``jacobian_dtype``; :class:`DiscreteShells`' errors for the triangles.

    Attributes:
        shells: The :class:`DiscreteShells` topology and weights.
        geometry: The :class:`ReducedGeometry` of :math:`x(t)`.
        references: The examples' :class:`ExampleReferences`.
        jacobian: The :class:`ReducedJacobian` kernels.
        second_order: The :class:`SecondOrderTerm` of ``solve(second_order=True)``.
        tol: See above (may be changed between solves).
        max_iter: See above (may be changed between solves).
        examples: ``(k, m, 3)``.
        x_rest: ``(n, 3)``.
        c_rest: ``(m, 3)``.
        m: Number of modes.
        jacobian_dtype: The precision of :math:`J^TJ`'s factors.
    """

    def __init__(
        self,
        x_rest: np.ndarray,
        triangles: np.ndarray,
        lam: np.ndarray,
        phi: np.ndarray,
        c_rest: np.ndarray,
        examples: np.ndarray,
        *,
        k_stretch: float = 1.0,
        k_bend: float = 1.0,
        k_volume: float = 1.0,
        tol: float = 1e-4,
        max_iter: int = 50,
        jacobian_dtype: type = np.float32,
    ) -> None:
        x_rest = np.asarray(x_rest, dtype=float)
        lam = np.asarray(lam, dtype=float)
        phi = np.asarray(phi, dtype=float)
        c_rest = np.asarray(c_rest, dtype=float)
        examples = np.asarray(examples, dtype=float)
        if phi.ndim != 2:
            raise ValueError("phi must have shape (n, m)")
        n, m = phi.shape
        if x_rest.shape != (n, 3) or lam.shape != (m,) or c_rest.shape != (m, 3):
            raise ValueError("inconsistent shapes of x_rest, lam, phi, c_rest")
        if examples.ndim != 3 or examples.shape[1:] != (m, 3) or examples.shape[0] == 0:
            raise ValueError(f"examples must have shape (k, {m}, 3) with k > 0")
        if np.any(lam == 0.0):
            raise ValueError("eigenvalues must be non-zero (drop the constant mode)")
        self.shells = DiscreteShells(
            triangles, n, k_stretch=k_stretch, k_bend=k_bend, k_volume=k_volume
        )
        self.tol = float(tol)
        self.max_iter = int(max_iter)
        self.examples = examples
        self.x_rest = x_rest
        self.c_rest = c_rest
        self.m = m
        r_mat = phi / lam
        self.geometry = ReducedGeometry(self.shells, x_rest, r_mat, c_rest)
        self.jacobian = ReducedJacobian(self.geometry, r_mat, jacobian_dtype)
        self.jacobian_dtype = self.jacobian.dtype
        self.references = ExampleReferences(self.geometry, examples, c_rest)
        self.second_order = SecondOrderTerm(self.geometry, r_mat, self.jacobian_dtype)

    @property
    def n_examples(self) -> int:
        """Number of examples ``k``."""
        return self.examples.shape[0]

    # ---- evaluation ----------------------------------------------------------------------

    def linear_interpolation(self, w: np.ndarray) -> np.ndarray:
        r"""Linear interpolation :math:`\sum_i w_i e_i` of the example coefficients.

        Args:
            w: Weights ``(k,)``.

        Returns:
            Coefficients ``(m, 3)``.
        """
        return np.tensordot(self._check_w(w), self.examples, axes=1)

    def positions(self, t: np.ndarray) -> np.ndarray:
        """Reconstructed positions :math:`x(t)` (Eq. 9), shape ``(n, 3)``."""
        return self.geometry.positions(t)

    def energy(self, t: np.ndarray, w: np.ndarray) -> float:
        r"""Weighted energy :math:`\sum_i w_i E(x(t), x(e_i))`, evaluated example by example.

        (Reference evaluation with per-example angle wrapping; :meth:`solve` reports the same
        quantity through the combined references.)

        Args:
            t: Coefficients ``(m, 3)``.
            w: Weights ``(k,)``.

        Returns:
            The weighted energy.
        """
        w = self._check_w(w)
        return self.references.energy(self.geometry, np.asarray(t, dtype=float), w)

    def combined_reference(self, w: np.ndarray) -> CombinedReference:
        r"""Combined weights and references for weights ``w`` -- one ``w @ table`` product.

        Args:
            w: Weights ``(k,)``, non-negative with positive sum.

        Returns:
            ``(A, lstar, B, thetastar, C, Vstar, const)``: :math:`A_e = \sum_i w_i a_{ie}`
            ``(E,)``, :math:`\bar l^\star` ``(E,)``, :math:`B` and :math:`\bar\theta^\star`
            ``(H,)``, :math:`C`, :math:`\bar V^\star` (floats) and the constant with
            :math:`\sum_i w_i E_i = \|r\|^2 + const` (a :class:`CombinedReference`).
        """
        return self.references.combine(self._check_w(w))

    def residual_jacobian(self, t: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Residual vector and its analytic Jacobian w.r.t. ``t`` (tests and diagnostics).

        Args:
            t: Coefficients ``(m, 3)``.
            w: Weights ``(k,)``.

        Returns:
            ``(r, J)``, ``r`` of shape ``(N,)`` and ``J`` of shape ``(N, m, 3)``,
            ``N = E + H (+ 1 if closed)``.
        """
        problem = self._problem(w)
        r, geo = problem.residual(np.asarray(t, dtype=float))
        problem.gradient(geo, r, True)
        jac = self.jacobian.dense()
        return r, jac.reshape(-1, 3, self.m).transpose(0, 2, 1).copy()

    def gradient(self, t: np.ndarray, w: np.ndarray) -> np.ndarray:
        """The gradient :math:`J^Tr` as :meth:`solve` computes it (double precision).

        Args:
            t: Coefficients ``(m, 3)``.
            w: Weights ``(k,)``.

        Returns:
            ``(m, 3)``.
        """
        problem = self._problem(w)
        r, geo = problem.residual(np.asarray(t, dtype=float))
        return problem.gradient(geo, r, False).reshape(3, -1).T

    # ---- solve ---------------------------------------------------------------------------

    def solve(
        self,
        w: np.ndarray,
        c_init: np.ndarray,
        *,
        curvature: np.ndarray | None = None,
        gauss_newton: np.ndarray | None = None,
        second_order: bool = False,
        newton_cg_steps: int = 0,
    ) -> TargetResult:
        r"""Find the target configuration for weights ``w`` starting from ``c_init``.

        Levenberg--Marquardt: starts as pure Gauss--Newton; a step that increases the energy
        is rejected and the damping (Marquardt scaling by ``diag(J^T J)``) raised.  Stops when
        the relative step or the relative energy decrease falls below ``tol`` or the residual
        vanishes (round-off level).

        Structured quasi-Newton (``curvature`` given).  The residual at the minimum is not
        small here (the examples disagree), so Gauss--Newton converges only linearly.  With
        ``curvature`` the model matrix is :math:`H_0 + S`: :math:`H_0 = J^TJ` evaluated
        once, at the first iteration (or ``gauss_newton``, e.g. the previous time step's,
        which skips it), and :math:`S` estimated from the iterates by the secant update of
        Dennis, Gay and Welsch (NL2SOL, with their sizing factor; :math:`y^\# = J_+^Tr_+ -
        J^Tr - H_0 s`), so that it absorbs both the second-order term :math:`\sum_j r_j
        \nabla^2 r_j` and the change of :math:`J^TJ`; it starts from ``curvature`` (e.g.
        the previous time step's :attr:`TargetResult.curvature`, or zeros) and is returned
        updated.  Later iterations then cost a gradient and a residual only.  Where
        :math:`H_0 + S` is not positive definite the step falls back to :math:`H_0`.  The
        fixed point (zero gradient, computed in double precision) is the same; only the
        path to it changes.

        Args:
            w: Weights ``(k,)`` (e.g. from the QP (7)); non-negative, positive sum.
            c_init: Initial coefficients ``(m, 3)``, usually the current configuration; or
                ``(j, m, 3)`` candidates (e.g. a warm start and the current configuration),
                of which the one with the lowest energy is used (one residual each).
            curvature: ``None`` (Gauss--Newton) or a ``(3m, 3m)`` start for :math:`S` (in
                the column order ``d*m + i`` of the Jacobian).
            gauss_newton: With ``curvature``: a ``(3m, 3m)`` :math:`H_0` to use instead of
                evaluating :math:`J^TJ` (``None``: evaluated at the first iteration).
            second_order: Newton with the exact second-order term :math:`S`
                (:class:`SecondOrderTerm`, every iteration), the better of the Newton and the
                Gauss--Newton step each time
                (:func:`~fem_lb.interpolation.newton.newton_or_gauss_newton`); quadratic
                where the examples disagree; ``curvature`` is then ignored.
            newton_cg_steps: If positive: Newton--CG
                (:func:`~fem_lb.interpolation.newton.newton_cg`) with this many CG steps an
                iteration, :math:`J^TJ` the preconditioner and Hessian-vector products by
                differences of the gradient (no :math:`S` is formed); ``curvature`` and
                ``second_order`` are then ignored.

        Returns:
            The :class:`TargetResult`.

        Raises:
            ValueError: Bad weights, or arrays of the wrong shape.
        """
        ref = self.combined_reference(w)
        cand = np.asarray(c_init, dtype=float)
        if cand.shape == (self.m, 3):
            cand = cand[None]
        if cand.ndim != 3 or cand.shape[1:] != (self.m, 3) or cand.shape[0] == 0:
            raise ValueError(f"c_init must have shape ({self.m}, 3) or (j, {self.m}, 3)")
        problem = _WeightedResidual(
            self.geometry, self.jacobian, ref.residual_weights(), self.second_order
        )
        if newton_cg_steps > 0:
            res = newton_cg(
                problem, cand, tol=self.tol, max_iter=self.max_iter, cg_steps=newton_cg_steps
            )
            energy = max(res.objective + ref.const, 0.0)
            return TargetResult(res.t, res.iterations, energy, res.converged)
        if second_order:
            res = newton_or_gauss_newton(
                problem, cand, problem.second_order_matrix, tol=self.tol, max_iter=self.max_iter
            )
            energy = max(res.objective + ref.const, 0.0)
            return TargetResult(res.t, res.iterations, energy, res.converged)
        res = levenberg_marquardt(
            problem,
            cand,
            tol=self.tol,
            max_iter=self.max_iter,
            curvature=curvature,
            gauss_newton=gauss_newton,
        )
        energy = max(res.objective + ref.const, 0.0)
        return TargetResult(
            res.t, res.iterations, energy, res.converged, res.curvature, res.gauss_newton
        )

    # ---- internals -----------------------------------------------------------------------

    def _check_w(self, w: np.ndarray) -> np.ndarray:
        w = np.asarray(w, dtype=float)
        if w.shape != (self.n_examples,):
            raise ValueError(f"w must have shape ({self.n_examples},)")
        if np.any(w < 0.0) or not w.sum() > 0.0:
            raise ValueError("weights must be non-negative with positive sum")
        return w

    def _problem(self, w: np.ndarray) -> _WeightedResidual:
        weights = self.combined_reference(w).residual_weights()
        return _WeightedResidual(self.geometry, self.jacobian, weights)
