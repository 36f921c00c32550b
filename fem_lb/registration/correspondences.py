"""Correspondences as data: indicator functions of region pairs and their projections.

Regions are vertex-index arrays, boolean masks or :class:`Indicator` functions; each becomes
an s-normalised indicator, projected onto a basis as :math:`F^TM\\Phi`. Numpy only, local.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from fem_lb.geometry import region_vertices

__all__ = [
    "Indicator",
    "check_indicator_values",
    "correspondence_coefficients",
    "indicator_functions",
    "transfer_correlation",
]


def check_indicator_values(values: np.ndarray, label: str) -> np.ndarray:
    """Check per-vertex indicator values: finite, non-negative, not all zero.

    Args:
        values: ``(n,)`` float array.
        label: What they are (a file, a correspondence), the start of every message.

    Returns:
        ``values``.

    Raises:
        ValueError: ``"{label}: value at vertex i is nan (k NaN/inf values)"``, a negative
            value, or values that are zero everywhere.
    """
    bad = np.flatnonzero(~np.isfinite(values))
    if bad.size:
        raise ValueError(
            f"{label}: value at vertex {bad[0]} is {values[bad[0]]} ({bad.size} NaN/inf values)"
        )
    neg = np.flatnonzero(values < 0)
    if neg.size:
        raise ValueError(
            f"{label}: negative value {values[neg[0]]:.6g} at vertex {neg[0]} ({neg.size} "
            "negative values; indicator functions must be >= 0)"
        )
    if not np.any(values > 0):
        raise ValueError(f"{label}: zero everywhere (no vertex has a positive value)")
    return values


@dataclass(frozen=True)
class Indicator:
    r"""A correspondence given directly as a real-valued per-vertex function.

    Instead of a vertex set (whose indicator is 1 on it, 0 elsewhere), any non-negative
    function :math:`\chi` with one value per vertex -- a smooth weight, a soft or fuzzy
    selection -- P1-interpolated and, like a vertex set's indicator, normalised to
    :math:`\|\chi\|_s = 1` (so its overall scale does not matter). Wrap the values in
    this class to mark them as function values: a plain float array is read as vertex
    indices.

    Attributes:
        values: ``(n,)`` non-negative finite values, not all zero, one per vertex of the
            mesh it is given on.
        name: What it is (e.g. its file), used in messages.
    """

    values: ArrayLike
    name: str = ""

    def check(self, n_vertices: int, what: str = "indicator") -> np.ndarray:
        """The validated values as float64 ``(n,)``.

        Args:
            n_vertices: Number of vertices of the mesh.
            what: The correspondence it belongs to (e.g. ``"correspondence 2: object
                region"``), used in messages.

        Raises:
            ValueError: Not one real value per vertex, NaN/inf, a negative value, or zero
                everywhere (each message names ``what`` and :attr:`name`).
        """
        label = f"{what} (indicator {self.name})" if self.name else f"{what} (indicator)"
        arr = np.asarray(self.values)
        if np.iscomplexobj(arr) or not (np.issubdtype(arr.dtype, np.number) or arr.dtype == bool):
            raise ValueError(f"{label}: values must be real numbers, got dtype {arr.dtype}")
        arr = np.asarray(arr, dtype=np.float64).reshape(-1) if arr.ndim <= 1 else arr
        if arr.shape != (n_vertices,):
            raise ValueError(
                f"{label}: {arr.size if arr.ndim == 1 else arr.shape} values, but the mesh "
                f"has {n_vertices} vertices (one value per vertex)"
            )
        return check_indicator_values(arr, label)


def _region_values(region: Any, n_vertices: int, what: str) -> np.ndarray:
    """``(n,)`` values of a region: its indicator (0/1), or an :class:`Indicator`'s."""
    if isinstance(region, Indicator):
        return region.check(n_vertices, what)
    out = np.zeros(n_vertices)
    out[region_vertices(region, n_vertices, name=what)] = 1.0
    return out


def indicator_functions(
    n_vertices: int,
    regions: Sequence[ArrayLike | Indicator],
    mass: Any,
    *,
    name: str = "mesh",
    cell: str = "triangle",
) -> np.ndarray:
    r"""Indicator functions of regions, normalised to :math:`\|\chi_r\|_s = 1`.

    Args:
        n_vertices: Number of vertices of the mesh.
        regions: ``q`` vertex-index arrays, boolean masks or :class:`Indicator` functions.
        mass: ``(n, n)`` vertex mass matrix.
        name: Used in messages (``"object"``, ``"example 'cyl'"``).
        cell: ``"triangle"`` or ``"tetrahedron"``: the mesh's cells, used in messages.

    Returns:
        ``(n, q)`` dense matrix.

    Raises:
        ValueError: A region is empty or names a vertex outside ``0..n-1``; an invalid
            :class:`Indicator` (:meth:`Indicator.check`).
    """
    out = np.zeros((n_vertices, len(regions)))
    for r, reg in enumerate(regions):
        out[:, r] = _region_values(reg, n_vertices, f"correspondence {r}: {name} region")
    norms = np.sqrt(np.einsum("ir,ir->r", out, mass @ out))
    bad = np.flatnonzero(~(norms > 0))
    if bad.size:
        measure = "volume" if cell == "tetrahedron" else "area"
        raise ValueError(
            f"correspondence {bad[0]}: {name} region has zero {measure} (its vertices belong "
            f"to no {cell})"
        )
    return out / norms


def correspondence_coefficients(phi: np.ndarray, mass: Any, indicators: np.ndarray) -> np.ndarray:
    r""":math:`F^T M \Phi`: the correspondences projected onto the eigenfunctions, ``(q, k)``."""
    return indicators.T @ (mass @ phi)


def transfer_correlation(
    phi_obj: np.ndarray, mass_obj: Any, phi_ex: np.ndarray, vertex_map: ArrayLike
) -> np.ndarray:
    r"""Correlation of object eigenfunctions with example functions transferred by a map.

    :math:`g_i = (\Phi_{ex})_{\pi(v), i}` at each object vertex :math:`v`, and
    :math:`\rho_i = \langle f_i, g_i\rangle_s / (\|f_i\|_s \|g_i\|_s)` in the object's mass.

    Args:
        phi_obj: ``(n_obj, m)`` object eigenfunctions.
        mass_obj: ``(n_obj, n_obj)`` object vertex mass.
        phi_ex: ``(n_ex, m)`` (registered) example functions.
        vertex_map: ``(n_obj,)`` example vertex index of each object vertex.

    Returns:
        ``(m,)`` signed correlations in ``[-1, 1]``.
    """
    vmap = np.asarray(vertex_map, dtype=np.int64)
    if vmap.shape != (phi_obj.shape[0],):
        raise ValueError(f"vertex_map must have shape ({phi_obj.shape[0]},), got {vmap.shape}")
    if vmap.min() < 0 or vmap.max() >= phi_ex.shape[0]:
        raise ValueError(f"vertex_map names vertices outside 0..{phi_ex.shape[0] - 1}")
    m = min(phi_obj.shape[1], phi_ex.shape[1])
    f = phi_obj[:, :m]
    g = phi_ex[vmap, :m]
    mg = mass_obj @ g
    num = np.einsum("ij,ij->j", f, mg)
    den = np.sqrt(np.einsum("ij,ij->j", f, mass_obj @ f) * np.einsum("ij,ij->j", g, mg))
    return num / np.where(den > 0, den, 1.0)
