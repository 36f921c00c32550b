"""Rates benchmark kernel: fitted convergence rates of the LB eigenvalues.

The cases are those ``tests/test_spectra.py`` asserts. Collective over ``COMM_WORLD``
(:func:`~fem_lb.spectra.eigenpairs`' default).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import meshio
import numpy as np
import scipy.linalg

from fem_lb.geometry import from_meshio
from fem_lb.meshes import hemisphere, non_delaunay_rectangle, rectangle, sphere
from fem_lb.meshes.exact import rectangle_eigenvalues, sphere_eigenvalues
from fem_lb.spectra import eigenpairs

__all__ = [
    "CASES",
    "HEMISPHERE_H",
    "ROTATION",
    "RateCase",
    "rates_rows",
]

#: the rotation of the rectangles out of the coordinate planes
ROTATION = scipy.linalg.expm(np.array([[0, -0.3, 0.7], [0.3, 0, -1.1], [-0.7, 1.1, 0]]))
#: mesh size of the hemisphere check
HEMISPHERE_H = 0.15


@dataclass(frozen=True)
class RateCase:
    """One convergence case.

    Attributes:
        label: Name in the table.
        mesh: Mesh factory of the mesh size ``h``.
        degree: Polynomial degree of the LB operator.
        sizes: Mesh sizes of the fit.
        exact: The exact nonzero eigenvalues compared.
        minimum: The rate the tests assert (``None``: not asserted).
    """

    label: str
    mesh: Callable[[float], meshio.Mesh]
    degree: int
    sizes: tuple[float, ...]
    exact: np.ndarray
    minimum: float | None


CASES = (
    RateCase("unit sphere, P1 flat", lambda h: sphere(h=h), 1, (0.4, 0.2, 0.1),
             sphere_eigenvalues(3), 1.8),
    RateCase("unit sphere, P2 on order-2 geometry", lambda h: sphere(h=h, order=2), 2,
             (0.6, 0.4, 0.2), sphere_eigenvalues(3), 2.8),
    RateCase("unit sphere, P3 on order-3 geometry", lambda h: sphere(h=h, order=3), 3,
             (0.6, 0.45, 0.3), sphere_eigenvalues(3), 3.6),
    RateCase("unit sphere, P3 on flat triangles", lambda h: sphere(h=h), 3, (0.4, 0.2),
             sphere_eigenvalues(2), None),
    RateCase("rotated Neumann rectangle 1x0.6, P1",
             lambda h: rectangle(1.0, 0.6, h=h, rotation=ROTATION), 1, (0.2, 0.1, 0.05),
             rectangle_eigenvalues(1.0, 0.6, 10), 1.8),
    RateCase("rotated Neumann rectangle 1x0.6, P3",
             lambda h: rectangle(1.0, 0.6, h=h, rotation=ROTATION), 3, (0.15, 0.1, 0.075),
             rectangle_eigenvalues(1.0, 0.6, 10), 5.0),
    RateCase("non-Delaunay rectangle (270 deg), P1",
             lambda h: non_delaunay_rectangle(1.0, 1.0, h=h, anisotropy=2.0), 1,
             (0.04, 0.02, 0.01), rectangle_eigenvalues(1.0, 1.0, 6), 1.8),
)  # fmt: skip


def _max_rel_error(lam: np.ndarray, exact: np.ndarray) -> float:
    return float(np.max(np.abs(lam - exact) / exact))


def rates_rows() -> dict[str, Any]:
    """The fitted rate of every case of :data:`CASES` and the hemisphere check.

    Returns:
        ``rows`` (``label, k, sizes, errors, rate, minimum`` a case: the max relative error
        of the first ``k`` nonzero eigenvalues at each size and the slope of its log-log
        fit) and ``hemisphere_error`` (open hemisphere, Neumann, P2 on order-2 geometry,
        h = :data:`HEMISPHERE_H`: the max relative error of l(l+1) with multiplicity l+1,
        l = 1..4).
    """
    rows = []
    for case in CASES:
        errs = []
        for h in case.sizes:
            spec = eigenpairs(from_meshio(case.mesh(h)), case.exact.size, degree=case.degree)
            errs.append(_max_rel_error(spec.eigenvalues, case.exact))
        rate = float(np.polyfit(np.log(case.sizes), np.log(errs), 1)[0])
        rows.append(
            {"label": case.label, "k": int(case.exact.size), "sizes": list(case.sizes),
             "errors": errs, "rate": rate, "minimum": case.minimum}
        )  # fmt: skip
    hemi = eigenpairs(from_meshio(hemisphere(h=HEMISPHERE_H, order=2)), 14, degree=2)
    exact = sphere_eigenvalues(4, lambda d: d + 1)
    return {"rows": rows, "hemisphere_error": _max_rel_error(hemi.eigenvalues, exact)}
