"""Projection onto the shape space and reconstruction from it (Eq. 9)."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

__all__ = [
    "project",
    "reconstruct",
]


def project(x: np.ndarray, phi: np.ndarray, lam: np.ndarray, M: sp.spmatrix) -> np.ndarray:
    r"""Project vertex positions onto the scaled eigenfunctions (Section 5.2).

    .. math:: c_{id} = \lambda_i \langle x_d, \varphi_i \rangle_M = \lambda_i\,(\varphi^T M x)_{id}

    Args:
        x: Vertex positions, shape ``(n, 3)``.
        phi: :math:`M`-orthonormal eigenfunctions, shape ``(n, m)``.
        lam: Eigenvalues, shape ``(m,)``, non-zero.
        M: Consistent mass matrix, ``(n, n)`` (sparse or dense).

    Returns:
        Coefficient matrix, shape ``(m, 3)``.
    """
    return np.asarray(lam)[:, None] * (phi.T @ (M @ np.asarray(x, dtype=float)))


def reconstruct(
    t: np.ndarray, x_rest: np.ndarray, phi: np.ndarray, lam: np.ndarray, c_rest: np.ndarray
) -> np.ndarray:
    r"""Reconstruct positions on the object's mesh from coefficients (Eq. 9).

    .. math:: x(t) = x_{rest} + \varphi\,\mathrm{diag}(1/\lambda)\,(t - c_{rest})

    Args:
        t: Coefficient matrix, shape ``(m, 3)``.
        x_rest: Object rest positions, shape ``(n, 3)``.
        phi: Object eigenfunctions, shape ``(n, m)``.
        lam: Object eigenvalues, shape ``(m,)``.
        c_rest: Rest coefficients ``project(x_rest, ...)``, shape ``(m, 3)``.

    Returns:
        Vertex positions, shape ``(n, 3)``.
    """
    return x_rest + (phi / lam) @ (np.asarray(t, dtype=float) - c_rest)
