"""Rigid alignment of coefficient matrices to examples (Kabsch)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "RigidAlignment",
    "align_to_examples",
    "kabsch",
    "rigid_weights",
    "rotate_back",
]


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
    \|\sum_i w_i e_i - cR\|_F` by alternation (item 5).

    Start from the rotation of the best single-example Kabsch fit; then alternate
    :math:`w \leftarrow` Eq. (7) for :math:`cR` (:class:`fem_lb.weights.ExampleWeights`,
    warm-started) and :math:`R \leftarrow` :func:`kabsch` (:math:`c`,
    :math:`\sum_i w_i e_i`). The objective never increases; the loop stops when it
    decreases by less than ``rtol`` times :math:`\|c\|_F^2`. Every step is equivariant,
    so :math:`c Q` gives :math:`R' = Q^T R`, the same weights and the same aligned
    configuration (to round-off): the target computed in the aligned frame, rotated back
    with :meth:`RigidAlignment.rotate_back`, is the rotated target.

    Args:
        c: ``(m, 3)`` current configuration.
        examples: ``(k, m, 3)`` example coefficient matrices.
        solver: ``w = solver(c_aligned)`` (default :class:`~fem_lb.weights.ExampleWeights`).
        max_iter: Bound on the alternations.
        rtol: Relative decrease below which the alternation stops.

    Raises:
        ValueError: No examples, or shapes that do not match.
    """
    from fem_lb.interpolation.weights import ExampleWeights

    cc = np.asarray(c, dtype=np.float64)
    if cc.ndim != 2 or cc.shape[1] != 3 or not np.all(np.isfinite(cc)):
        raise ValueError(f"c must be a finite (m, 3) matrix, got shape {cc.shape}")
    ex = _stack(examples, cc.shape)
    if solver is None:
        qp = ExampleWeights(ex)

        def solver(x: np.ndarray) -> np.ndarray:
            return qp.solve(x, warm_start=True)

    rots, _, res = align_to_examples(cc, ex)
    rot = rots[int(np.argmin(res))]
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
