"""Vector kernels on structure-of-arrays data: ``(3, n)`` arrays of ``n`` 3-vectors."""

from __future__ import annotations

import numpy as np

__all__ = [
    "cross",
    "dot",
]


def cross(a: np.ndarray, b: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """Column-wise cross products of two ``(3, ...)`` arrays, ``(3, ...)`` (into ``out``)."""
    if out is None:
        out = np.empty_like(a)
    np.multiply(a[1], b[2], out=out[0])
    out[0] -= a[2] * b[1]
    np.multiply(a[2], b[0], out=out[1])
    out[1] -= a[0] * b[2]
    np.multiply(a[0], b[1], out=out[2])
    out[2] -= a[1] * b[0]
    return out


def dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Column-wise dot products of two ``(3, n)`` arrays, ``(n,)``."""
    out = a[0] * b[0]
    out += a[1] * b[1]
    out += a[2] * b[2]
    return out
