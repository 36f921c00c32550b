"""The registration proper: the rotation :math:`A` from projected correspondences.

:func:`compute_rotation` runs method (a) signs, (b) Procrustes with reordering, or (c) the
coupled objective on the Stiefel manifold (Riemannian Levenberg–Marquardt or gradient
descent). Numpy only, local (one rank). Design: ``docs/design/registration.md``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.optimize import linear_sum_assignment

from fem_lb.spectra import clusters_of

__all__ = [
    "METHODS",
    "SOLVERS",
    "compute_rotation",
]


METHODS = ("signs", "procrustes", "coupled")
SOLVERS = ("lm", "gd")
_ARMIJO = 1e-4


def compute_rotation(
    a: np.ndarray, b: np.ndarray, lam_o: np.ndarray, lam_e: np.ndarray, prm: dict[str, Any]
) -> dict[str, Any]:
    """The registration proper: :math:`A` and what it cost. Local (rank 0 calls it).

    Args:
        a: ``(q, m)`` object correspondence coefficients :math:`F^TM\\Phi_{obj}`.
        b: ``(q, p)`` example correspondence coefficients :math:`G^TM\\Phi_{ex}`.
        lam_o: ``(m,)`` object eigenvalues.
        lam_e: ``(p,)`` example eigenvalues.
        prm: The parameters of :func:`~fem_lb.registration.register` (``m``, ``p``,
            ``method``, ``mu``, ``cluster_rtol``, ``reorder_window``, ``reorder_ratio``,
            ``average_clusters``, ``solver``, ``max_iter``, ``gtol``).

    Returns:
        ``rotation`` ``(p, m)``, ``assignment``, ``objective_initial``, ``objective``,
        ``off``, ``data``, ``iterations``, ``converged``.

    Raises:
        ValueError: The object's regions have zero projection onto all its eigenfunctions.
    """
    m, p, mu, method = prm["m"], prm["p"], prm["mu"], prm["method"]
    cluster_rtol = prm["cluster_rtol"]
    scale = float(np.linalg.norm(a))
    if not scale > 0:
        raise ValueError(
            "the object's correspondence regions are orthogonal to all its eigenfunctions "
            "(every region's indicator has zero projection); use other regions"
        )
    a, b = a / scale, b / scale  # data term relative to |a|_F^2
    lam = lam_e / lam_e[m - 1]
    if prm["average_clusters"]:
        # near-degenerate example clusters count as degenerate in the off term
        lam = lam.copy()
        for members in clusters_of(lam_e, cluster_rtol):
            lam[members] = lam[members].mean()
    if method == "signs":
        A = _sign_init(a, b, p, m)
    else:
        A = _procrustes_init(
            a, b, lam_o, lam_e, cluster_rtol, prm["reorder_window"], prm["reorder_ratio"]
        )
    assignment = np.argmax(np.abs(A), axis=0)
    problem = _Coupled(lam, a, b, mu)
    f0, off, data, _ = problem.objective(A)
    iterations, converged = 0, True
    if method == "coupled":
        descend = _levenberg_marquardt if prm["solver"] == "lm" else _riemannian_descent
        A, iterations, converged = descend(problem, A, prm["max_iter"], prm["gtol"])
    f, off, data, _ = problem.objective(A)
    return {
        "rotation": A,
        "assignment": assignment,
        "objective_initial": f0,
        "objective": f,
        "off": off,
        "data": data,
        "iterations": iterations,
        "converged": converged,
    }


# --------------------------------------------------------------------------- (a), (b)
def _sign_init(a: np.ndarray, b: np.ndarray, p: int, m: int) -> np.ndarray:
    """(a): :math:`A = \\mathrm{diag}(\\mathrm{sign}\\langle a_i, b_i\\rangle)`."""
    A = np.zeros((p, m))
    s = np.sign(np.einsum("ij,ij->j", a, b[:, :m]))
    s[s == 0] = 1.0
    A[np.arange(m), np.arange(m)] = s
    return A


def _procrustes_init(
    a: np.ndarray,
    b: np.ndarray,
    lam_obj: np.ndarray,
    lam_ex: np.ndarray,
    cluster_rtol: float,
    window: int,
    ratio: float,
) -> np.ndarray:
    """(b): assignment to example clusters, then Procrustes inside each cluster."""
    q, m = a.shape
    p = b.shape[1]
    groups = clusters_of(lam_ex, cluster_rtol)
    slot_cluster = np.empty(p, dtype=np.int64)
    for g, members in enumerate(groups):
        slot_cluster[members] = g
    # rho(i, C) = |P_C a_i| / |a_i|
    an = np.linalg.norm(a, axis=0)
    rho = np.zeros((m, len(groups)))
    for g, members in enumerate(groups):
        u, s, _ = np.linalg.svd(b[:, members], full_matrices=False)
        tol = max(b.shape) * np.finfo(float).eps * (s[0] if s.size else 0.0)
        u = u[:, s > tol]
        if u.shape[1]:
            rho[:, g] = np.linalg.norm(u.T @ a, axis=0) / np.where(an > 0, an, 1.0)
    scale = float(np.exp(np.median(np.log(lam_obj[:m] / lam_ex[:m]))))
    i = np.arange(m)[:, None]
    j = np.arange(p)[None, :]
    logr = np.abs(np.log(lam_obj[:m, None] / (scale * lam_ex[None, :])))
    allowed = ((np.abs(i - j) <= window) & (logr <= np.log(ratio))) | (i == j)
    cost = -rho[:, slot_cluster] + 1e-9 * np.abs(i - j)  # ties: keep the order
    cost = np.where(allowed, cost, 1e6)
    rows, cols = linear_sum_assignment(cost)
    A = np.zeros((p, m))
    for members in groups:
        objs = rows[np.isin(cols, members)]
        if objs.size == 0:
            continue
        u, _, vt = np.linalg.svd(b[:, members].T @ a[:, objs], full_matrices=False)
        A[np.ix_(members, objs)] = u @ vt
    return A


# --------------------------------------------------------------------------- (c)
@dataclass(frozen=True)
class _Coupled:
    """The objective of (c): :math:`E(A) = \\mathrm{off}(A^T\\bar\\Lambda A) + \\mu\\|bA - a\\|^2`.

    Attributes:
        lam: ``(p,)`` normalised (cluster-averaged) example eigenvalues :math:`\\bar\\Lambda`.
        a: ``(q, m)`` object coefficients (relative to :math:`\\|a\\|_F`).
        b: ``(q, p)`` example coefficients (same scale).
        mu: Weight of the data term.
    """

    lam: np.ndarray
    a: np.ndarray
    b: np.ndarray
    mu: float

    def residuals(self, A: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Eigen-residuals :math:`\\bar\\Lambda a_i - d_i a_i`, data ``bA - a``, and ``d``."""
        LA = self.lam[:, None] * A
        d = np.einsum("ij,ij->j", A, LA)
        r_off = LA - A * d
        r_data = self.b @ A - self.a
        return r_off, r_data, d

    def objective(self, A: np.ndarray) -> tuple[float, float, float, np.ndarray]:
        """``(E, off, data, Euclidean gradient)``."""
        r_off, r_data, d = self.residuals(A)
        off = float(np.sum(r_off * r_off))
        data = float(np.sum(r_data * r_data))
        # d|LA - A d|^2 = 2<r, L dA - dA d - A dd>,  dd_i = 2 a_i^T L da_i;  <r_i, a_i> = 0
        grad = 2.0 * (self.lam[:, None] * r_off - r_off * d) + 2.0 * self.mu * (self.b.T @ r_data)
        return off + self.mu * data, off, data, grad


def _retract(A: np.ndarray, X: np.ndarray) -> np.ndarray:
    """QR retraction :math:`\\mathrm{qf}(A + X)` with a positive diagonal of :math:`R`."""
    Q, R = np.linalg.qr(A + X)
    d = np.sign(np.diag(R))
    d[d == 0] = 1.0
    return Q * d


def _tangent_basis(A: np.ndarray) -> np.ndarray:
    """Orthonormal basis of the tangent space at ``A``: ``(dim, p, m)``.

    :math:`\\xi = A\\Omega + A_\\perp K` with :math:`\\Omega` skew (entries
    :math:`\\pm 1/\\sqrt2`) and :math:`K` of unit entries; ``dim = pm - m(m+1)/2``.
    """
    p, m = A.shape
    Q = np.linalg.qr(A, mode="complete")[0]
    perp = Q[:, m:]
    iu, ju = np.triu_indices(m, 1)
    n_skew = iu.size
    out = np.zeros((n_skew + (p - m) * m, p, m))
    s = 1.0 / np.sqrt(2.0)
    k = np.arange(n_skew)
    out[k, :, ju] = s * A[:, iu].T  # (A Omega)[:, j] = sum_i A[:, i] Omega[i, j]
    out[k, :, iu] = -s * A[:, ju].T
    if p > m:
        rr, cc = np.meshgrid(np.arange(p - m), np.arange(m), indexing="ij")
        k = n_skew + np.arange((p - m) * m)
        out[k, :, cc.ravel()] = perp[:, rr.ravel()].T
    return out


def _levenberg_marquardt(
    problem: _Coupled, A: np.ndarray, max_iter: int, gtol: float
) -> tuple[np.ndarray, int, bool]:
    """(c) by Riemannian Levenberg–Marquardt (a trust-region Gauss–Newton method).

    Returns:
        ``(A, iterations, converged)``.
    """
    lam, b = problem.lam, problem.b
    sq = np.sqrt(problem.mu)

    def stacked(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        r_off, r_data, d = problem.residuals(A)
        return np.concatenate([r_off.ravel(), sq * r_data.ravel()]), d

    r, d = stacked(A)
    f = float(r @ r)
    nu = None
    factor = 2.0
    it = 0
    for it in range(1, max_iter + 1):  # noqa: B007
        T = _tangent_basis(A)  # (dim, p, m)
        LT = lam[None, :, None] * T
        dd = 2.0 * np.einsum("pm,kpm->km", lam[:, None] * A, T)
        J_off = LT - T * d[None, None, :] - A[None] * dd[:, None, :]
        J_data = sq * np.einsum("qp,kpm->kqm", b, T)
        J = np.concatenate([J_off.reshape(T.shape[0], -1), J_data.reshape(T.shape[0], -1)], 1).T
        g = J.T @ r  # the Riemannian gradient of E is 2 g in these coordinates
        if 2.0 * np.linalg.norm(g) <= gtol:
            return A, it - 1, True
        H = J.T @ J
        if nu is None:
            nu = 1e-6 * max(float(np.max(np.diag(H))), 1e-300)
        while True:
            step = -np.linalg.solve(H + nu * np.eye(H.shape[0]), g)
            A_new = _retract(A, np.tensordot(step, T, axes=1))
            r_new, d_new = stacked(A_new)
            f_new = float(r_new @ r_new)
            predicted = float(step @ (nu * step - g))  # = f - model(step), > 0
            rho = (f - f_new) / predicted if predicted > 0 else -1.0
            if rho > 0:
                nu *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
                factor = 2.0
                break
            nu *= factor
            factor *= 2.0
            if np.linalg.norm(step) <= 1e-15 * np.sqrt(A.shape[1]) or not np.isfinite(nu):
                return A, it - 1, True  # no decrease possible at round-off level
        small = f - f_new <= 1e-15 * max(f, 1e-300) and np.linalg.norm(step) <= 1e-10
        A, r, d, f = A_new, r_new, d_new, f_new
        if small:
            return A, it, True
    return A, it, False


def _riemannian_descent(
    problem: _Coupled, A: np.ndarray, max_iter: int, gtol: float
) -> tuple[np.ndarray, int, bool]:
    """(c) by Riemannian gradient descent, Armijo backtracking from a BB trial step.

    Returns:
        ``(A, iterations, converged)``.
    """
    f, _, _, G = problem.objective(A)
    g = G - A @ (0.5 * (A.T @ G + G.T @ A))
    gn2 = float(np.sum(g * g))
    step = 1.0 / max(np.sqrt(gn2), 1e-300)
    history = [f]
    it = 0
    for it in range(1, max_iter + 1):  # noqa: B007
        if np.sqrt(gn2) <= gtol:
            return A, it - 1, True
        t = step
        for _ in range(60):
            A_new = _retract(A, -t * g)
            f_new, _, _, G_new = problem.objective(A_new)
            if f_new <= f - _ARMIJO * t * gn2:
                break
            t *= 0.5
        else:
            return A, it - 1, True  # no decrease possible at round-off level
        g_new = G_new - A_new @ (0.5 * (A_new.T @ G_new + G_new.T @ A_new))
        s = A_new - A
        y = g_new - g
        sy = abs(float(np.sum(s * y)))
        step = float(np.sum(s * s)) / sy if sy > 0 else 2.0 * t
        step = min(max(step, 1e-3 * t), 1e3 * t)
        A, f, g = A_new, f_new, g_new
        gn2 = float(np.sum(g * g))
        history.append(f)
        if len(history) > 20 and history[-21] - f <= 1e-15 * max(abs(f), 1e-300):
            return A, it, True
    return A, it, bool(np.sqrt(gn2) <= gtol)
