"""Example weights: the small QP on the simplex."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "ExampleWeights",
    "WeightsInfo",
    "simplex_weights",
]


_EPS = float(np.finfo(np.float64).eps)
#: Relative tolerance (of the gradient scale) for multipliers and zero-curvature gradients.
_GRAD_RTOL = 1e-12
#: Round-off level (relative to the gradient scale) of the reduced gradient: Newton steps
#: are taken down to it (a face may have tiny curvature, so a reduced gradient well below
#: ``_GRAD_RTOL`` can still hide a long step; see :meth:`ExampleWeights._step`).
_NOISE_RTOL = 1e-14
#: Eigenvalues of the reduced Hessian below ``_CURV_FACTOR * n * eps`` are zero curvature
#: (the Gram matrix has entries of size one, so its round-off is about ``n * eps``).
_CURV_FACTOR = 100.0
#: Free weights at or below this value after a step are set to zero (ties of the ratio
#: test; weights live in ``[0, 1]``, so this is an absolute round-off level).
_ZERO_W = 4.0 * _EPS


@dataclass(frozen=True)
class WeightsInfo:
    """Diagnostics of the last :meth:`ExampleWeights.solve`.

    Attributes:
        iterations: Active-set iterations (steps, constraint drops and the final check).
        free: Indices with :math:`w_i > 0` (the inactive bounds; the support of ``w``).
        active: Indices of the active bounds :math:`w_i = 0`.
        kkt_residual: Largest violation of stationarity on the free set and of dual
            feasibility on the active set, relative to the gradient scale
            :math:`s\\,(s + \\|c - \\bar e\\|)` (dimensionless).
        objective: :math:`\\tfrac12\\|\\sum_i w_i e_i - c\\|_F^2` in the input units.
        multipliers: Bound multipliers :math:`\\lambda_i \\ge 0` (zero on the free set), in
            the input units, with :math:`\\nabla f(w) = \\lambda - \\nu 1`.
        nu: Multiplier :math:`\\nu` of the constraint :math:`\\sum_i w_i = 1`.
        warm_started: Whether the solve started from a given active set.
    """

    iterations: int
    free: tuple[int, ...]
    active: tuple[int, ...]
    kkt_residual: float
    objective: float
    multipliers: np.ndarray
    nu: float
    warm_started: bool


def _as_finite(name: str, x: ArrayLike) -> np.ndarray:
    """Convert ``x`` to a float64 array, rejecting complex, NaN and infinite entries."""
    arr = np.asarray(x)
    if np.iscomplexobj(arr):
        raise ValueError(f"{name} must be real, got complex dtype {arr.dtype}")
    try:
        arr = np.asarray(arr, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be numeric: {exc}") from None
    if not np.all(np.isfinite(arr)):
        bad = tuple(int(i) for i in np.argwhere(~np.isfinite(arr))[0])
        raise ValueError(f"{name} contains NaN or inf (first at index {bad})")
    return arr


class ExampleWeights:
    """Exact solver of the example-weights QP (Eq. 7) for a fixed set of examples.

    The constructor validates the examples and precomputes the normalised Gram matrix
    :math:`\\tilde G = \\tilde E^T \\tilde E`; :meth:`solve` then costs one product
    :math:`\\tilde E^T \\tilde c` (:math:`O(kd)`) plus :math:`O(k^3)` per active-set
    iteration.

    Args:
        examples: ``(k, m, 3)`` stacked coefficient matrices, or ``(k, d)`` flattened ones
            (any ``(k, ...)`` array; each example is flattened).
        max_iter: Bound on active-set iterations per solve (default ``100 + 20 k``). The
            method is finite (the objective decreases strictly between visits of a face),
            so hitting the bound indicates a bug and raises :class:`RuntimeError`.
        kkt_tol: Largest accepted relative KKT residual of the answer; a larger one raises
            :class:`RuntimeError` (never expected: the residual is at round-off level).

    Raises:
        ValueError: No examples, examples of dimension zero, a 1-D array (ambiguous), or
            non-finite / non-real entries.

    Attributes:
        k: Number of examples.
        example_shape: Shape of one example (``(m, 3)`` or ``(d,)``).
        dim: Flattened dimension :math:`d`.
        reference: The mean example :math:`\\bar e` (flattened).
        scale: The spread :math:`s = \\max_i \\|e_i - \\bar e\\|` (1 when it is zero).
        last_info: :class:`WeightsInfo` of the last solve (``None`` before the first).
    """

    def __init__(
        self, examples: ArrayLike, *, max_iter: int | None = None, kkt_tol: float = 1e-9
    ) -> None:
        ex = _as_finite("examples", examples)
        if ex.ndim < 2:
            raise ValueError(
                f"examples must be stacked as (k, m, 3) or (k, d); got shape {ex.shape}"
            )
        if ex.shape[0] == 0:
            raise ValueError("no examples given (k = 0): at least one example is required")
        k = ex.shape[0]
        dim = int(np.prod(ex.shape[1:]))
        if dim == 0:
            raise ValueError(f"examples have dimension zero (shape {ex.shape})")
        self.k: int = k
        self.example_shape: tuple[int, ...] = tuple(ex.shape[1:])
        self.dim: int = dim
        flat = ex.reshape(k, dim)
        self.reference: np.ndarray = flat.mean(axis=0)
        centred = flat - self.reference  # (k, d); row i is e_i - e_bar
        spread = float(np.max(np.linalg.norm(centred, axis=1)))
        self.scale: float = spread if spread > 0.0 else 1.0
        # Normalised, centred examples as rows: A[i] = (e_i - e_bar) / s, ||A[i]|| <= 1.
        self._A: np.ndarray = np.ascontiguousarray(centred / self.scale)
        gram = self._A @ self._A.T
        self._G: np.ndarray = 0.5 * (gram + gram.T)
        self.max_iter: int = 100 + 20 * k if max_iter is None else int(max_iter)
        if self.max_iter < 1:
            raise ValueError(f"max_iter must be positive, got {max_iter}")
        self.kkt_tol: float = float(kkt_tol)
        self.last_info: WeightsInfo | None = None
        self._last_w: np.ndarray | None = None
        self._bases: dict[int, np.ndarray] = {}

    @property
    def gram(self) -> np.ndarray:
        """Gram matrix of the centred examples, :math:`(e_i-\\bar e)^T(e_j-\\bar e)`."""
        return self._G * self.scale**2

    # ------------------------------------------------------------------ helpers
    def _flatten_c(self, c: ArrayLike) -> np.ndarray:
        """Validate the configuration and return it flattened, shape ``(d,)``."""
        arr = _as_finite("c", c)
        allowed = {self.example_shape, (self.dim,)}
        if self.dim % 3 == 0:
            allowed.add((self.dim // 3, 3))
        if arr.shape not in allowed:
            raise ValueError(
                f"c has shape {arr.shape}, which does not match the examples "
                f"(each of shape {self.example_shape}; expected one of {sorted(allowed)})"
            )
        return arr.reshape(self.dim)

    def _null_basis(self, n: int) -> np.ndarray:
        """Orthonormal basis :math:`Z` (``(n, n-1)``) of :math:`\\{p: 1^T p = 0\\}`.

        Columns 2..n of the Householder reflection that maps :math:`1` to
        :math:`-\\sqrt n\\, e_1`.
        """
        z = self._bases.get(n)
        if z is None:
            v = np.ones(n)
            v[0] += np.sqrt(n)
            q = np.eye(n) - np.outer(v, v) * (2.0 / (v @ v))
            z = np.ascontiguousarray(q[:, 1:])
            self._bases[n] = z
        return z

    def _warm_point(self, warm_start: ArrayLike | bool) -> np.ndarray | None:
        """Feasible starting point from a warm start (``None``: start cold)."""
        if warm_start is True:
            return None if self._last_w is None else self._last_w.copy()
        if warm_start is False:
            return None
        w0 = _as_finite("warm_start", warm_start).reshape(-1)
        if w0.shape != (self.k,):
            raise ValueError(
                f"warm_start must hold k = {self.k} weights, got shape {np.shape(warm_start)}"
            )
        w0 = np.where(w0 > 0.0, w0, 0.0)
        total = w0.sum()
        if not total > 0.0:
            raise ValueError("warm_start has no positive weight")
        return w0 / total

    def _face_direction(
        self, g_ff: np.ndarray, g_f: np.ndarray, tol_g: float, noise_g: float
    ) -> tuple[np.ndarray, bool, float] | None:
        """Descent direction on the current face, or ``None`` when it is stationary.

        On the face (free set ``F``, :math:`1^T p = 0`) write :math:`p = Z y`. With the
        reduced Hessian :math:`H = Z^T G_{FF} Z = U \\Lambda U^T` and reduced gradient
        :math:`h = Z^T g_F`, the Newton step is the minimum-norm minimiser
        :math:`y = -U_R \\Lambda_R^{-1} U_R^T h` over the eigenvalues above the round-off
        level. If the gradient has a significant part :math:`U_N^T h` in the (numerical)
        null space of :math:`H`, the objective is (nearly) linear there and the direction
        is :math:`-Z U_N U_N^T h` instead, to be followed to a bound. The face is
        stationary when :math:`\\|U_N^T h\\| \\le` ``tol_g`` and
        :math:`\\|U_R^T h\\| \\le` ``noise_g``.

        Returns:
            ``(p, is_newton, |h|)`` with ``p`` in the coordinates of ``F``, or ``None``.
        """
        n = g_f.size
        z = self._null_basis(n)
        h = z.T @ g_f
        if np.linalg.norm(h) <= noise_g:
            return None
        hess = z.T @ g_ff @ z
        hess = 0.5 * (hess + hess.T)
        lam, u = np.linalg.eigh(hess)
        uh = u.T @ h
        keep = lam > _CURV_FACTOR * n * _EPS
        null_part = np.where(keep, 0.0, uh)
        if np.linalg.norm(null_part) > tol_g:
            return -(z @ (u @ null_part)), False, float(np.linalg.norm(h))
        range_part = np.where(keep, uh / np.where(keep, lam, 1.0), 0.0)
        h_norm = float(np.linalg.norm(np.where(keep, uh, 0.0)))
        if h_norm <= noise_g:
            return None
        return -(z @ (u @ range_part)), True, h_norm

    def _step(
        self,
        w: np.ndarray,
        free: np.ndarray,
        f_idx: np.ndarray,
        g: np.ndarray,
        tol_g: float,
        dropped: int | None,
        h_newton: float | None,
    ) -> tuple[str, float | None]:
        """One primal step on the face ``f_idx`` (updates ``w`` and ``free`` in place).

        The step :math:`w_F \\leftarrow w_F + t p` uses the direction of
        :meth:`_face_direction`, :math:`t = \\min(t^\\star, \\alpha)` with the line
        minimum :math:`t^\\star` (1 for a Newton step) and the ratio-test bound
        :math:`\\alpha = \\min_{p_i < 0} w_i / (-p_i)`; the blocking weight (and ties at
        round-off level) become active bounds. After an unblocked Newton step the face is
        not yet declared stationary: further Newton steps refine the answer (the reduced
        Hessian can be ill-conditioned) as long as each at least halves the reduced
        gradient :math:`\\|h\\|` (``h_newton`` is the value before the previous one).

        Returns:
            ``(moved, h_newton)``: ``moved`` is ``""`` when no step was taken (the face is
            stationary to working precision, or no progress right after releasing
            ``dropped``), ``"decrease"`` for a step that lowered the objective, ``"flat"``
            otherwise; ``h_newton`` is :math:`\\|h\\|` of an unblocked Newton step
            taken now (else ``None``).
        """
        g_ff = self._G[np.ix_(f_idx, f_idx)]
        step = self._face_direction(g_ff, g[f_idx], tol_g, _NOISE_RTOL / _GRAD_RTOL * tol_g)
        if step is None:
            return "", None
        p, newton, h_norm = step
        if newton and h_newton is not None and h_norm > 0.5 * h_newton:
            return "", None  # refinement stalled at round-off
        slope = float(g[f_idx] @ p)
        curv = float(p @ g_ff @ p)
        if not slope < 0.0:
            return "", None
        t_star = 1.0 if newton else (-slope / curv if curv > 0.0 else np.inf)
        neg = p < 0.0
        ratios = np.full(p.size, np.inf)
        ratios[neg] = w[f_idx[neg]] / -p[neg]
        i_min = int(np.argmin(ratios))
        alpha = float(ratios[i_min])
        blocked = alpha <= t_star
        t = alpha if blocked else t_star
        if not np.isfinite(t):
            return "", None
        decrease = -(t * slope + 0.5 * t * t * curv)
        if dropped is not None and not (t > 0.0 and decrease > 0.0):
            return "", None
        w[f_idx] += t * p
        if blocked:
            w[f_idx[i_min]] = 0.0
        ties = f_idx[(w[f_idx] <= _ZERO_W) & (f_idx != dropped)]
        if blocked:
            ties = np.union1d(ties, f_idx[i_min : i_min + 1])
        w[ties] = 0.0
        free[ties] = False
        refined = h_norm if newton and ties.size == 0 else None
        return ("decrease" if decrease > 0.0 else "flat"), refined

    # ------------------------------------------------------------------ solve
    def solve(self, c: ArrayLike, warm_start: ArrayLike | bool | None = None) -> np.ndarray:
        """Weights :math:`w` of the examples closest to ``c`` (paper Eq. 7).

        Args:
            c: Current configuration, shaped like one example (``(m, 3)``) or flattened
                (``(d,)``).
            warm_start: ``None`` / ``False``: cold start at the example nearest to ``c``.
                A weight vector (``(k,)``, e.g. the previous time step's answer): start
                from it and its support (the previous active set). ``True``: warm start
                from this object's last answer (cold if there is none).

        Returns:
            ``(k,)`` weights with :math:`w \\ge 0` and :math:`\\sum_i w_i = 1` (to
            round-off). When the minimiser is not unique (singular Gram matrix) one
            minimiser is returned. If ``c`` equals an example bitwise and no warm start is
            given, the answer is exactly the unit vector of (the first such) example.

        Raises:
            ValueError: ``c`` of the wrong shape, non-finite ``c`` or bad ``warm_start``.
            RuntimeError: The iteration bound was hit or the KKT check failed (both
                indicate a bug).
        """
        cflat = self._flatten_c(c)
        c_t = (cflat - self.reference) / self.scale
        b = self._A @ c_t
        gscale = 1.0 + float(np.linalg.norm(c_t))
        w0 = None if warm_start is None else self._warm_point(warm_start)
        warm = w0 is not None
        if w0 is None:  # cold start at the nearest example (exactly 0 if c is one)
            dist = np.einsum("ij,ij->i", self._A - c_t, self._A - c_t)
            w = np.zeros(self.k)
            w[int(np.argmin(dist))] = 1.0
        else:
            w = w0
        free = w > 0.0
        it = self._active_set(w, free, b, _GRAD_RTOL * gscale)
        w = self._finish(w, free, b, c_t, gscale, it, warm)
        self._last_w = w.copy()
        return w

    def _active_set(self, w: np.ndarray, free: np.ndarray, b: np.ndarray, tol_g: float) -> int:
        """The primal active-set iteration from ``(w, free)``, both updated in place.

        Returns:
            The number of iterations.

        Raises:
            RuntimeError: The iteration bound was hit.
        """
        g_mat = self._G
        face_done = False  # the current face's minimum has been reached
        h_newton: float | None = None  # |h| of the last unblocked Newton step
        tabu: set[int] = set()  # released bounds that gave no progress (round-off)
        dropped: int | None = None  # bound released in the previous iteration
        it = 0
        while True:
            if it >= self.max_iter:
                raise RuntimeError(
                    f"example weights: active-set iteration bound ({self.max_iter}) hit "
                    f"with k = {self.k}; this indicates cycling and should never happen"
                )
            it += 1
            f_idx = np.flatnonzero(free)
            g = g_mat @ w - b
            moved = ""
            if not face_done and f_idx.size > 1:
                moved, h_newton = self._step(w, free, f_idx, g, tol_g, dropped, h_newton)
            if moved:
                if moved == "decrease":
                    tabu.clear()
                dropped = None
                continue
            if dropped is not None:
                # Releasing `dropped` gave no progress (its multiplier was round-off).
                free[dropped] = False
                w[dropped] = 0.0
                tabu.add(dropped)
                dropped = None
            # The face is stationary: check the bound multipliers lambda = g + nu.
            face_done = True
            f_idx = np.flatnonzero(free)
            lam = g - np.mean(g[f_idx])
            cand = [i for i in np.flatnonzero(~free) if i not in tabu]
            if not cand:
                return it
            j = int(cand[int(np.argmin(lam[cand]))])
            if lam[j] >= -tol_g:
                return it
            free[j] = True
            dropped = j
            face_done = False

    def _finish(
        self,
        w: np.ndarray,
        free: np.ndarray,
        b: np.ndarray,
        c_t: np.ndarray,
        gscale: float,
        it: int,
        warm: bool,
    ) -> np.ndarray:
        """Clean ``w`` of round-off, verify the KKT conditions and set :attr:`last_info`.

        Raises:
            RuntimeError: The KKT check failed.
        """
        k = self.k
        # Clean up round-off: exact zeros off the support, exact sum one.
        w[~free] = 0.0
        w = np.where(w > 0.0, w, 0.0)
        if np.count_nonzero(w) == 1:
            w = (w > 0.0).astype(np.float64)
        else:
            w /= w.sum()
        free = w > 0.0
        f_idx = np.flatnonzero(free)

        # KKT verification (scaled units): g_F = -nu 1, lambda = g + nu >= 0 off F.
        g = self._G @ w - b
        nu = -float(np.mean(g[f_idx]))
        lam = g + nu
        stat = float(np.max(np.abs(lam[f_idx])))
        dual = float(max(0.0, -np.min(lam[~free]))) if f_idx.size < k else 0.0
        kkt = max(stat, dual) / gscale
        lam[f_idx] = 0.0
        resid = self._A.T @ w - c_t
        s2 = self.scale**2
        self.last_info = WeightsInfo(
            iterations=it,
            free=tuple(int(i) for i in f_idx),
            active=tuple(int(i) for i in np.flatnonzero(~free)),
            kkt_residual=kkt,
            objective=0.5 * s2 * float(resid @ resid),
            multipliers=s2 * np.maximum(lam, 0.0),
            nu=s2 * nu,
            warm_started=warm,
        )
        if not kkt <= self.kkt_tol:
            raise RuntimeError(
                f"example weights: KKT check failed (relative residual {kkt:.3e} > "
                f"{self.kkt_tol:.1e}, k = {k}); this should never happen"
            )
        return w


def simplex_weights(examples: ArrayLike, c: ArrayLike) -> np.ndarray:
    """One-shot :math:`\\arg\\min_{w \\ge 0,\\, 1^T w = 1} \\tfrac12\\|\\sum_i w_i e_i - c\\|_F^2`.

    Args:
        examples: ``(k, m, 3)`` or ``(k, d)`` stacked examples.
        c: Configuration shaped like one example, or flattened.

    Returns:
        ``(k,)`` weights; see :meth:`ExampleWeights.solve`.

    Raises:
        ValueError: Invalid examples or ``c``.
    """
    return ExampleWeights(examples).solve(c)
