"""Exact Laplace-Beltrami spectra of the generators' shapes (references for tests and benches)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

__all__ = ["rectangle_eigenvalues", "sphere_eigenvalues"]


def sphere_eigenvalues(
    lmax: int, multiplicity: Callable[[int], int] = lambda deg: 2 * deg + 1
) -> np.ndarray:
    """Nonzero eigenvalues l(l+1) of the unit sphere for l = 1..lmax.

    Args:
        lmax: Largest degree l.
        multiplicity: How often l(l+1) is repeated (2l + 1 on the sphere; l + 1 for the
            modes of a hemisphere that one boundary condition keeps).
    """
    degrees = [deg for deg in range(1, lmax + 1) for _ in range(multiplicity(deg))]
    return np.array([deg * (deg + 1) for deg in degrees], dtype=float)


def rectangle_eigenvalues(a: float, b: float, count: int) -> np.ndarray:
    """The first ``count`` nonzero Neumann eigenvalues pi^2 (p^2/a^2 + q^2/b^2) of an a x b
    rectangle."""
    p, q = np.meshgrid(np.arange(12), np.arange(12), indexing="ij")
    lam = np.sort((np.pi**2 * (p**2 / a**2 + q**2 / b**2)).ravel())
    return lam[1 : count + 1]
