"""Rigid alignment of coefficient matrices to examples (Kabsch, Newton on a simplex face)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from fem_lb.interpolation.weights import ExampleWeights

__all__ = [
    "RigidAlignment",
    "align_to_examples",
    "best_single_fit",
    "face_newton",
    "kabsch",
    "rigid_weights",
    "rotate_back",
]

# Skew generators [e_j]_x, j = 0, 1, 2: [w]_x = sum_j w_j _GEN[j].
_GEN = np.array(
    [
        [[0.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]],
        [[0.0, 0.0, 1.0], [0.0, 0.0, 0.0], [-1.0, 0.0, 0.0]],
        [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]],
    ]
)


# --------------------------------------------------------------------------- rigid
def kabsch(c: ArrayLike, e: ArrayLike) -> np.ndarray:
    r"""The rotation :math:`R` (det +1) minimising :math:`\|c R - e\|_F` (Kabsch).

    With :math:`c^T e = U S V^T`: :math:`R = U\,\mathrm{diag}(1, 1, \det(UV^T))\,V^T`.
    Unique when :math:`c^T e` has rank :math:`\ge 2`.

    Args:
        c: ``(m, 3)`` coefficient matrix (rows are modes, columns x, y, z).
        e: ``(m, 3)`` target matrix.
    """
    a = np.asarray(c, dtype=np.float64)
    b = np.asarray(e, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 3 or a.shape != b.shape:
        raise ValueError(f"kabsch needs two (m, 3) matrices, got {a.shape} and {b.shape}")
    u, _, vt = np.linalg.svd(a.T @ b)
    d = np.sign(np.linalg.det(u @ vt)) or 1.0
    return (u * np.array([1.0, 1.0, d])) @ vt


def rotate_back(t: ArrayLike, rotation: ArrayLike) -> np.ndarray:
    r"""Undo an alignment: the aligned frame is :math:`cR`, so :math:`t \mapsto t R^T`."""
    return np.asarray(t, dtype=np.float64) @ np.asarray(rotation, dtype=np.float64).T


def align_to_examples(
    c: ArrayLike, examples: ArrayLike
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Align ``c`` to each example separately.

    Args:
        c: ``(m, 3)`` current configuration.
        examples: ``(k, m, 3)`` examples.

    Returns:
        ``(rotations (k, 3, 3), aligned (k, m, 3) = c R_i, residuals (k,) = |c R_i - e_i|)``.
    """
    cc = np.asarray(c, dtype=np.float64)
    ex = _stack(examples, cc.shape)
    rots = np.stack([kabsch(cc, e) for e in ex])
    aligned = np.einsum("mj,kjl->kml", cc, rots)
    res = np.linalg.norm((aligned - ex).reshape(ex.shape[0], -1), axis=1)
    return rots, aligned, res


def best_single_fit(c: ArrayLike, examples: ArrayLike) -> np.ndarray:
    """The rotation of the best single-example Kabsch fit of ``c`` (the first on ties).

    Equivariant: ``c Q`` gives ``Q^T R``. The cold start of the alignments.

    Args:
        c: ``(m, 3)`` current configuration.
        examples: ``(k, m, 3)`` examples.
    """
    rots, _, res = align_to_examples(c, examples)
    return rots[int(np.argmin(res))]


def _stack(examples: ArrayLike, shape: tuple[int, ...]) -> np.ndarray:
    ex = np.asarray(examples, dtype=np.float64)
    if ex.ndim == 2:
        ex = ex[None]
    if ex.ndim != 3 or ex.shape[0] == 0:
        raise ValueError(f"no examples given or wrong shape {ex.shape}: need (k, m, 3) with k >= 1")
    if ex.shape[1:] != tuple(shape):
        raise ValueError(f"examples of shape {ex.shape[1:]} do not match c of shape {shape}")
    if not np.all(np.isfinite(ex)):
        raise ValueError("examples contain NaN or inf")
    return ex


@dataclass(frozen=True)
class RigidAlignment:
    """Result of :func:`rigid_weights`.

    Attributes:
        rotation: ``(3, 3)``, det +1: the aligned configuration is ``c @ rotation``.
        weights: ``(k,)`` example weights of the aligned configuration (Eq. 7).
        aligned: ``(m, 3)`` ``c @ rotation``.
        residual: :math:`\\|\\sum_i w_i e_i - cR\\|_F`.
        iterations: Alternations performed.
    """

    rotation: np.ndarray
    weights: np.ndarray
    aligned: np.ndarray
    residual: float
    iterations: int

    def rotate_back(self, t: ArrayLike) -> np.ndarray:
        """A shape-space point of the aligned frame (e.g. the target) in ``c``'s frame."""
        return rotate_back(t, self.rotation)


def rigid_weights(
    c: ArrayLike,
    examples: ArrayLike,
    *,
    solver: Callable[[np.ndarray], np.ndarray] | None = None,
    max_iter: int = 50,
    rtol: float = 1e-13,
) -> RigidAlignment:
    r"""Rotation-invariant example weights: :math:`\min_{R \in SO(3),\,w \in \Delta}
    \|\sum_i w_i e_i - cR\|_F` by alternation.

    Start from :func:`best_single_fit`; then alternate
    :math:`w \leftarrow` Eq. (7) for :math:`cR` (:class:`ExampleWeights`,
    warm-started) and :math:`R \leftarrow` :func:`kabsch` (:math:`c`,
    :math:`\sum_i w_i e_i`). The objective never increases; the loop stops when it
    decreases by less than ``rtol`` times :math:`\|c\|_F^2`. Every step is equivariant,
    so :math:`c Q` gives :math:`R' = Q^T R`, the same weights and the same aligned
    configuration (to round-off): the target computed in the aligned frame, rotated back
    with :meth:`RigidAlignment.rotate_back`, is the rotated target.

    Args:
        c: ``(m, 3)`` current configuration.
        examples: ``(k, m, 3)`` example coefficient matrices.
        solver: ``w = solver(c_aligned)`` (default :class:`ExampleWeights`).
        max_iter: Bound on the alternations.
        rtol: Relative decrease below which the alternation stops.

    Raises:
        ValueError: No examples, or shapes that do not match.
    """
    cc = np.asarray(c, dtype=np.float64)
    if cc.ndim != 2 or cc.shape[1] != 3 or not np.all(np.isfinite(cc)):
        raise ValueError(f"c must be a finite (m, 3) matrix, got shape {cc.shape}")
    ex = _stack(examples, cc.shape)
    if solver is None:
        qp = ExampleWeights(ex)

        def solver(x: np.ndarray) -> np.ndarray:
            return qp.solve(x, warm_start=True)

    rot = best_single_fit(cc, ex)
    scale = max(float(np.sum(cc * cc)), 1e-300)
    prev = np.inf
    it = 0
    w = np.zeros(ex.shape[0])
    for it in range(1, max_iter + 1):  # noqa: B007
        w = solver(cc @ rot)
        target = np.tensordot(w, ex, axes=1)
        rot = kabsch(cc, target)
        obj = float(np.sum((cc @ rot - target) ** 2))
        if prev - obj <= rtol * scale:
            break
        prev = obj
    aligned = cc @ rot
    resid = float(np.linalg.norm(np.tensordot(w, ex, axes=1) - aligned))
    return RigidAlignment(rot, w, aligned, resid, it)


def _rodrigues(omega: np.ndarray) -> np.ndarray:
    """:math:`\\exp([\\omega]_\\times)`."""
    theta = float(np.sqrt(omega @ omega))
    k = np.tensordot(omega, _GEN, axes=1)
    if theta < 1e-8:
        return np.eye(3) + k + 0.5 * (k @ k)
    return np.eye(3) + (np.sin(theta) / theta) * k + ((1.0 - np.cos(theta)) / theta**2) * (k @ k)


def _face_residual(y: np.ndarray, e0: np.ndarray, q: np.ndarray | None) -> np.ndarray:
    """:math:`P(y - e_{i_0})`, :math:`P = I - QQ^T` (the identity without ``q``)."""
    r = y - e0
    if q is not None:
        r = r - (q @ (q.T @ r.ravel())).reshape(r.shape)
    return r


def _face_hessian(y: np.ndarray, r: np.ndarray, q: np.ndarray | None) -> tuple[np.ndarray, ...]:
    """Gradient, Hessian and Gauss--Newton part of :math:`\\|P(y\\exp([\\omega]_\\times)
    - e_{i_0})\\|^2/2` at :math:`\\omega = 0` (``(grad, hess, gn, A = y^Ty)``)."""
    eye = np.eye(3)
    kk = y.T @ r
    aa = y.T @ y
    grad = np.array([kk[2, 1] - kk[1, 2], kk[0, 2] - kk[2, 0], kk[1, 0] - kk[0, 1]])
    gn = np.trace(aa) * eye - aa
    if q is not None:
        # B_j = y G_j: columns (0, y2, -y1), (-y2, 0, y0), (y1, -y0, 0)
        y0, y1, y2 = y[:, 0], y[:, 1], y[:, 2]
        z = np.zeros_like(y0)
        bmat = np.stack(
            [
                np.stack([z, y2, -y1], 1),
                np.stack([-y2, z, y0], 1),
                np.stack([y1, -y0, z], 1),
            ]
        ).reshape(3, -1)
        qb = bmat @ q
        gn -= qb @ qb.T
    hess = gn + 0.5 * (kk + kk.T) - np.trace(kk) * eye
    return grad, hess, gn, aa


def face_newton(
    c: np.ndarray,
    rot: np.ndarray,
    e0: np.ndarray,
    q: np.ndarray | None,
    *,
    tol: float,
    max_iter: int,
) -> tuple[np.ndarray, int]:
    r"""Minimise :math:`\|P(cR - e_{i_0})\|_F^2` over :math:`R` on a fixed face.

    :math:`P` projects onto the complement of :math:`\mathrm{span}\{e_i - e_{i_0}\}_{i \in
    F}` (``q``: an orthonormal basis of that span, ``None`` for a vertex). With :math:`y = cR`,
    :math:`r = P(y - e_{i_0})`, :math:`K = y^Tr` and :math:`A = y^Ty` (3x3): gradient
    :math:`g = (K_{21} - K_{12}, K_{02} - K_{20}, K_{10} - K_{01})`, :math:`B^TB =
    \mathrm{tr}(A) I - A`, the projected part :math:`(Q^TB)^T(Q^TB)` is subtracted, and the
    second-order term is :math:`\mathrm{sym}(K) - \mathrm{tr}(K) I`. A step that increases
    the objective is replaced by the Kabsch step to the current projection (never increases
    it).

    Args:
        c: ``(m, 3)`` configuration.
        rot: ``(3, 3)`` start.
        e0: ``(m, 3)`` the face's first example.
        q: ``(3m, |F| - 1)`` orthonormal basis of the face's directions, or ``None``.
        tol: Stop when the Newton step is below this angle (radians).
        max_iter: Iteration bound.

    Returns:
        ``(R, iterations)``.
    """
    f_prev = np.inf
    rot_prev, r_prev = rot, np.zeros_like(c)
    eye = np.eye(3)
    for it in range(1, max_iter + 1):
        y = c @ rot
        r = _face_residual(y, e0, q)
        f = float(np.sum(r * r))
        if f > f_prev * (1.0 + 1e-12) + 1e-300:  # safeguard: alternation step instead
            rot = kabsch(c, c @ rot_prev - r_prev)
            y = c @ rot
            r = _face_residual(y, e0, q)
            f = float(np.sum(r * r))
            if not f < f_prev:
                return rot_prev, it
        grad, hess, gn, aa = _face_hessian(y, r, q)
        scale = float(np.trace(aa)) * 1e-14 + 1e-300
        try:
            np.linalg.cholesky(hess)
        except np.linalg.LinAlgError:
            hess = gn
        try:
            omega = -np.linalg.solve(hess + scale * eye, grad)
        except np.linalg.LinAlgError:
            return rot, it
        f_prev, rot_prev, r_prev = f, rot, r
        rot = rot @ _rodrigues(omega)
        if float(np.sqrt(omega @ omega)) <= tol:
            return rot, it
    return rot, max_iter
