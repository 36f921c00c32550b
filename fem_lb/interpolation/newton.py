"""Levenberg--Marquardt for a least-squares problem, with a structured secant option."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from scipy.linalg.lapack import dposv as _dposv
from scipy.linalg.lapack import dpotrf as _dpotrf
from scipy.linalg.lapack import dpotrs as _dpotrs

__all__ = [
    "LeastSquaresProblem",
    "LeastSquaresResult",
    "levenberg_marquardt",
    "newton_cg",
    "newton_or_gauss_newton",
]


class LeastSquaresProblem(Protocol):
    """:math:`\\min_t \\|r(t)\\|^2` over ``(m, 3)`` unknowns ``t`` (column order ``d*m + i``)."""

    n_residuals: int

    def residual(self, t: np.ndarray) -> tuple[np.ndarray, Any]:
        """``(r, state)`` at ``t``."""
        ...

    def gradient(self, state: Any, r: np.ndarray, rows: bool) -> np.ndarray:
        """:math:`J^Tr` at ``state`` (``(3m,)``); ``rows``: keep :math:`J` for the next."""
        ...

    def gauss_newton_matrix(self) -> np.ndarray:
        """:math:`J^TJ` (``(3m, 3m)``) at the last state evaluated with ``rows``."""
        ...


@dataclass(frozen=True)
class LeastSquaresResult:
    """Result of :func:`levenberg_marquardt`.

    Attributes:
        t: The solution ``(m, 3)``.
        iterations: Jacobian evaluations.
        objective: :math:`\\|r(t)\\|^2`.
        converged: Whether a stopping criterion was met before ``max_iter``.
        curvature: The updated secant estimate :math:`S` (``None`` without ``curvature``).
        gauss_newton: The :math:`H_0` used (``None`` without ``curvature``).
    """

    t: np.ndarray
    iterations: int
    objective: float
    converged: bool
    curvature: np.ndarray | None
    gauss_newton: np.ndarray | None


def levenberg_marquardt(
    problem: LeastSquaresProblem,
    starts: np.ndarray,
    *,
    tol: float,
    max_iter: int,
    curvature: np.ndarray | None = None,
    gauss_newton: np.ndarray | None = None,
) -> LeastSquaresResult:
    r"""Minimise :math:`\|r(t)\|^2` from the best of ``starts``.

    Pure Gauss--Newton until a step increases the objective; then Marquardt scaling by
    ``diag(J^TJ)`` and Nielsen's damping update. With ``curvature`` the model matrix is
    :math:`H_0 + S`: :math:`H_0 = J^TJ` evaluated once (or ``gauss_newton``), :math:`S`
    updated by the secant update of Dennis, Gay and Welsch (:func:`_secant_update`);
    where :math:`H_0 + S` is not positive definite the step uses :math:`H_0`, and a poor
    step re-evaluates :math:`H_0`.

    Args:
        problem: The residual, gradient and Gauss--Newton matrix.
        starts: ``(j, m, 3)`` candidates; the one of the lowest objective is used.
        tol: Relative tolerance of the step and of the objective's decrease.
        max_iter: Bound on Jacobian evaluations.
        curvature: ``None`` (Gauss--Newton) or the ``(3m, 3m)`` start of :math:`S`.
        gauss_newton: With ``curvature``: a ``(3m, 3m)`` :math:`H_0` to start from.

    Raises:
        ValueError: ``curvature`` or ``gauss_newton`` of the wrong shape.
    """
    m = starts.shape[1]
    m3 = 3 * m
    smat, hess = _secant_state(curvature, gauss_newton, m3)
    secant = smat is not None
    tiny = 1e-28 * problem.n_residuals
    t, r, state, f = _best_start(problem, starts, tiny)
    it = 0  # Gauss--Newton iterations = Jacobian evaluations
    rejected = 0  # consecutive rejected (damped) trial steps
    converged = f <= tiny
    mu, nu = 0.0, 2.0
    need_jac = True
    g_old = step = None
    diag = None
    stale = fresh = False
    while not converged:
        if need_jac:
            if it == max_iter:
                break
            it += 1
            fresh = hess is None or not secant or stale
            stale = False
            grad = problem.gradient(state, r, fresh)
            if fresh:
                hess = problem.gauss_newton_matrix()
            if diag is None or fresh:
                diag = np.diag(hess).copy()
                np.maximum(diag, 1e-12 * diag.max(), out=diag)
            need_jac = False
            model = hess
            if secant:
                if g_old is not None:
                    _secant_update(smat, step, grad - g_old, hess @ step)
                model = hess + smat
        delta, model = _damped_step(model, hess, grad, mu, diag, secant)
        small_step = float(np.linalg.norm(delta)) <= tol * (float(np.linalg.norm(t)) + tol)
        t_new = t + delta.reshape(3, m).T
        r_new, state_new = problem.residual(t_new)
        f_new = float(r_new @ r_new)
        if f_new <= f:
            pred = -(2.0 * float(grad @ delta) + float(delta @ (model @ delta)))
            rho = (f - f_new) / pred if pred > 0.0 else 1.0
            rel = (f - f_new) / f
            # With a quasi-Newton model a small decrease means convergence only where the
            # model predicted it (a stale H_0 can make a poor step far from the minimum).
            settled = rel <= tol and (not secant or pred <= 4.0 * tol * f)
            t, r, state, f = t_new, r_new, state_new, f_new
            if small_step or settled or f <= tiny:
                converged = True
                break
            mu *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
            nu = 2.0
            rejected = 0
            need_jac = True
            g_old, step = grad, delta
            stale = secant and not fresh and rho < 0.25  # re-evaluate H_0 next
        else:
            rejected += 1
            if small_step:  # no further progress possible at round-off level
                converged = True
                break
            if rejected > 60:
                break
            if secant and not fresh:  # a poor model: re-evaluate H_0 here first
                stale = need_jac = True
                g_old = None
                continue
            mu = max(mu * nu, 1e-4)
            nu *= 2.0
    return LeastSquaresResult(t, it, f, converged, smat, hess if secant else None)


def newton_or_gauss_newton(
    problem: LeastSquaresProblem,
    starts: np.ndarray,
    second_order: Callable[[np.ndarray, Any, np.ndarray], np.ndarray],
    *,
    tol: float,
    max_iter: int,
) -> LeastSquaresResult:
    r"""Minimise :math:`\|r(t)\|^2` with the better of a Newton and a Gauss--Newton step.

    At every iteration both :math:`-(J^TJ + S)^{-1}g` (exact Hessian, ``second_order(t,
    state, r)`` :math:`= S = \sum_j r_j\nabla^2 r_j`; skipped where :math:`J^TJ + S` is not
    positive definite) and :math:`-(J^TJ)^{-1}g` are tried (one residual each) and the one of
    the lower objective is taken, so that the iteration is never slower than Gauss--Newton
    where the residual vanishes at the minimum and quadratic where it does not. If neither
    decreases the objective, Marquardt damping (``diag(J^TJ)``) as in
    :func:`levenberg_marquardt`. Stopping rules as there.

    Args:
        problem: The residual, gradient and Gauss--Newton matrix.
        starts: ``(j, m, 3)`` candidates; the one of the lowest objective is used.
        second_order: :math:`S` at ``(t, state, r)`` (``(3m, 3m)``).
        tol: Relative tolerance of the step and of the objective's decrease.
        max_iter: Bound on Jacobian (and :math:`S`) evaluations.
    """
    m = starts.shape[1]
    tiny = 1e-28 * problem.n_residuals
    t, r, state, f = _best_start(problem, starts, tiny)
    it = 0
    converged = f <= tiny
    mu = 0.0
    while not converged and it < max_iter:
        it += 1
        grad = problem.gradient(state, r, True)
        hess = problem.gauss_newton_matrix()
        smat = second_order(t, state, r)
        diag = np.diag(hess).copy()
        np.maximum(diag, 1e-12 * diag.max(), out=diag)
        accepted = False
        for _ in range(60):
            best = None
            for model in (hess + smat, hess):
                lhs = model
                if mu > 0.0:
                    lhs = model.copy()
                    lhs.flat[:: 3 * m + 1] += mu * diag
                delta, info = _spd_solve(lhs, -grad)
                if info != 0:
                    continue
                t_new = t + delta.reshape(3, m).T
                r_new, state_new = problem.residual(t_new)
                f_new = float(r_new @ r_new)
                if best is None or f_new < best[0]:
                    best = (f_new, delta, t_new, r_new, state_new)
            if best is not None and best[0] <= f:
                t, r, state, f, converged = _accept(best, t, f, tol, tiny)
                mu /= 3.0
                accepted = True
                break
            mu = max(2.0 * mu, 1e-4)
        if not accepted:
            break
    return LeastSquaresResult(t, it, f, converged, None, None)


def _accept(best: tuple, t: np.ndarray, f: float, tol: float, tiny: float) -> tuple:
    """Take the best trial ``(f_new, delta, t_new, r_new, state_new)`` of a damped step from
    ``t`` (residual ``f``): ``(t, r, state, f, converged)``; converged on a small step, a small
    relative decrease or a residual below ``tiny``."""
    f_new, delta, t_new, r_new, state_new = best
    small_step = float(np.linalg.norm(delta)) <= tol * (float(np.linalg.norm(t)) + tol)
    converged = small_step or (f - f_new) / f <= tol or f_new <= tiny
    return t_new, r_new, state_new, f_new, converged


def newton_cg(
    problem: LeastSquaresProblem,
    starts: np.ndarray,
    *,
    tol: float,
    max_iter: int,
    cg_steps: int = 4,
) -> LeastSquaresResult:
    r"""Minimise :math:`\|r(t)\|^2` by Newton--CG: a few preconditioned CG steps on the
    exact Hessian, :math:`J^TJ` the preconditioner.

    At every iteration :math:`J^TJ` (Cholesky) and the gradient :math:`g`; then ``cg_steps``
    steps of CG on :math:`(\nabla^2\phi + \mu D)\,\delta = -g` preconditioned with
    :math:`J^TJ + \mu D` (:math:`\phi = \tfrac12|r|^2`, :math:`D = \mathrm{diag}(J^TJ)`),
    whose Hessian-vector products are forward differences of the gradient,
    :math:`\nabla^2\phi\,v \approx (g(t + \epsilon v) - g(t))/\epsilon` (one residual and
    one gradient each, no :math:`J^TJ`; the second-order term :math:`S = \sum_j r_j\nabla^2
    r_j` is never formed). The first CG iterate is the (scaled) Gauss--Newton step, so
    ``cg_steps`` steps minimise the quadratic model over a Krylov space that contains it:
    near-quadratic convergence where the examples disagree, at a fraction of the cost of
    forming :math:`S`. CG stops early at non-positive curvature. If the step does not
    decrease the objective the Gauss--Newton step is tried, then Marquardt damping as in
    :func:`levenberg_marquardt`. Stopping rules as there.

    Args:
        problem: The residual, gradient and Gauss--Newton matrix.
        starts: ``(j, m, 3)`` candidates; the one of the lowest objective is used.
        tol: Relative tolerance of the step and of the objective's decrease.
        max_iter: Bound on Jacobian evaluations.
        cg_steps: CG steps (Hessian-vector products) per iteration.
    """
    m = starts.shape[1]
    tiny = 1e-28 * problem.n_residuals
    t, r, state, f = _best_start(problem, starts, tiny)
    root_eps = float(np.sqrt(np.finfo(float).eps))
    it = 0
    converged = f <= tiny
    mu = 0.0
    while not converged and it < max_iter:
        it += 1
        grad = problem.gradient(state, r, True)
        hess = problem.gauss_newton_matrix()
        diag = np.diag(hess).copy()
        np.maximum(diag, 1e-12 * diag.max(), out=diag)
        scale = 1.0 + float(np.linalg.norm(t))

        def hess_vec(v: np.ndarray, t=t, grad=grad, scale=scale) -> np.ndarray:
            eps = root_eps * scale / max(float(np.linalg.norm(v)), 1e-300)
            r_p, s_p = problem.residual(t + eps * v.reshape(3, m).T)
            return (problem.gradient(s_p, r_p, False) - grad) / eps

        accepted = False
        for _ in range(60):
            lhs = hess.copy()
            lhs.flat[:: 3 * m + 1] += mu * diag
            chol, info = _cholesky(lhs)
            if info != 0:
                mu = max(2.0 * mu, 1e-4)
                continue
            gn = _cho_solve(chol, -grad)
            cg = _pcg(hess_vec, mu * diag, grad, chol, gn, cg_steps)
            best = None
            for delta in (cg, gn) if cg is not gn else (gn,):
                t_new = t + delta.reshape(3, m).T
                r_new, state_new = problem.residual(t_new)
                f_new = float(r_new @ r_new)
                if best is None or f_new < best[0]:
                    best = (f_new, delta, t_new, r_new, state_new)
                if f_new <= f:
                    break
            if best[0] <= f:
                t, r, state, f, converged = _accept(best, t, f, tol, tiny)
                mu /= 3.0
                accepted = True
                break
            mu = max(2.0 * mu, 1e-4)
        if not accepted:
            break
    return LeastSquaresResult(t, it, f, converged, None, None)


def _pcg(
    hess_vec: Callable[[np.ndarray], np.ndarray],
    shift: np.ndarray,
    grad: np.ndarray,
    chol: np.ndarray,
    first: np.ndarray,
    steps: int,
) -> np.ndarray:
    """``steps`` CG steps on ``(H + diag(shift)) x = -grad`` from 0, preconditioner
    ``chol`` (whose solve of ``-grad`` is ``first``); stops at non-positive curvature
    (returning ``first`` if that is the first step)."""
    x = np.zeros_like(grad)
    res = -grad
    z = first
    p = z.copy()
    rz = float(res @ z)
    for _ in range(max(int(steps), 1)):
        hp = hess_vec(p) + shift * p
        php = float(p @ hp)
        if not php > 0.0 or not rz > 0.0:
            break
        alpha = rz / php
        x += alpha * p
        res = res - alpha * hp
        z = _cho_solve(chol, res)
        rz_new = float(res @ z)
        p = z + (rz_new / rz) * p
        rz = rz_new
    return x if x.any() else first


def _cholesky(a: np.ndarray) -> tuple[np.ndarray, int]:
    """Lower Cholesky factor (LAPACK ``dpotrf``); ``info != 0`` if not positive definite."""
    c, info = _dpotrf(a, lower=1, clean=1)
    return c, int(info)


def _cho_solve(c: np.ndarray, b: np.ndarray) -> np.ndarray:
    x, _ = _dpotrs(c, b, lower=1)
    return x


def _secant_state(
    curvature: np.ndarray | None, gauss_newton: np.ndarray | None, m3: int
) -> tuple[np.ndarray | None, np.ndarray | None]:
    """``(S, H_0)`` to start from: a copy of ``curvature`` and ``gauss_newton`` (or ``None``)."""
    if curvature is None:
        return None, None
    smat = np.array(curvature, dtype=float)
    if smat.shape != (m3, m3):
        raise ValueError(f"curvature must have shape ({m3}, {m3})")
    hess = None
    if gauss_newton is not None:
        hess = np.asarray(gauss_newton, dtype=float)
        if hess.shape != (m3, m3):
            raise ValueError(f"gauss_newton must have shape ({m3}, {m3})")
    return smat, hess


def _best_start(
    problem: LeastSquaresProblem, starts: np.ndarray, tiny: float = 0.0
) -> tuple[np.ndarray, np.ndarray, Any, float]:
    """``(t, r, state, |r|^2)`` of the candidate with the lowest objective (the first on ties;
    the first at most ``tiny``, without evaluating the rest)."""
    t = r = state = None
    f = np.inf
    for c0 in starts:
        r0, s0 = problem.residual(c0)
        f0 = float(r0 @ r0)
        if f0 < f or t is None:
            t, r, state, f = c0.copy(), r0, s0, f0
        if f <= tiny:
            break
    return t, r, state, f


def _damped_step(
    model: np.ndarray,
    hess: np.ndarray,
    grad: np.ndarray,
    mu: float,
    diag: np.ndarray,
    secant: bool,
) -> tuple[np.ndarray, np.ndarray]:
    """The step :math:`-(M + \\mu D)^{-1} g` and the model :math:`M` it used.

    A quasi-Newton model that is not positive definite is replaced by :math:`H_0`
    (returned, for the later trial steps of this Jacobian); a singular matrix falls back to
    a general solve.
    """
    m3 = grad.size
    lhs = model
    if mu > 0.0:
        lhs = model.copy()
        lhs.flat[:: m3 + 1] += mu * diag
    delta, info = _spd_solve(lhs, -grad)
    if info != 0 and secant:  # J^T J + S not positive definite: Gauss--Newton step
        model = lhs = hess
        if mu > 0.0:
            lhs = hess.copy()
            lhs.flat[:: m3 + 1] += mu * diag
        delta, info = _spd_solve(lhs, -grad)
    if info != 0:
        delta = np.linalg.solve(lhs, -grad)
    return delta, model


def _spd_solve(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, int]:
    """Cholesky solve (LAPACK ``dposv``); ``info != 0`` when ``a`` is not positive definite."""
    _, x, info = _dposv(a, b)
    return x, int(info)


def _secant_update(smat: np.ndarray, s: np.ndarray, y: np.ndarray, hs: np.ndarray) -> None:
    r"""Dennis--Gay--Welsch update of :math:`S` in place (NL2SOL).

    With the step :math:`s`, :math:`y = \nabla\phi_+ - \nabla\phi` (:math:`\phi = \tfrac12
    |r|^2`) and :math:`y^\# = y - J_+^TJ_+ s`: :math:`S \leftarrow \tau S`,
    :math:`\tau = \min(1, |s^Ty^\#| / |s^TSs|)`, then the symmetric rank-two update that
    makes :math:`(S s = y^\#)` hold, weighted by :math:`y` (skipped unless :math:`y^Ts > 0`).
    """
    ys = float(y @ s)
    if not ys > 0.0:
        return
    ysh = y - hs
    ss = smat @ s
    sss = float(s @ ss)
    if sss != 0.0:
        tau = min(1.0, abs(float(s @ ysh)) / abs(sss))
        smat *= tau
        ss *= tau
    z = ysh - ss
    smat += (np.outer(z, y) + np.outer(y, z)) / ys - (float(z @ s) / ys**2) * np.outer(y, y)
