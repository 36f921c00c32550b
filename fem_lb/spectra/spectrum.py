"""Eigenpairs as data: the Spectrum record, eigenvalue clusters, wrapping."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "CLUSTER_RTOL",
    "Spectrum",
    "SpectrumError",
    "as_spectrum",
    "clusters_of",
    "replace_eigenpairs",
]


def as_spectrum(
    eigenvalues: ArrayLike,
    eigenvectors: ArrayLike,
    *,
    lumped: bool = False,
    clusters: list[list[int]] | None = None,
) -> Spectrum:
    """Wrap eigenpairs from elsewhere (a dense reference, a registration) as a Spectrum.

    Args:
        eigenvalues: ``(k,)`` positive eigenvalues.
        eigenvectors: ``(n, k)`` s-normalised eigenfunctions at the vertices.
        lumped: Whether they are orthonormal in the lumped mass.
        clusters: Index groups of equal eigenvalues (default: :func:`clusters_of`).
    """
    lam = np.asarray(eigenvalues, dtype=np.float64).reshape(-1)
    vec = np.asarray(eigenvectors, dtype=np.float64)
    if vec.ndim != 2 or vec.shape[1] != lam.size:
        raise ValueError(
            f"eigenvectors must have shape (n, {lam.size}) to match the eigenvalues, "
            f"got {vec.shape}"
        )
    if clusters is None:
        clusters = clusters_of(lam) if np.all(np.diff(lam) >= 0) else [[i] for i in range(lam.size)]
    return Spectrum(
        eigenvalues=lam,
        eigenvectors=vec,
        components=1,
        n_vertices=vec.shape[0],
        n_dofs=vec.shape[0],
        degree=1,
        geometry_order=1,
        lumped=lumped,
        seconds=0.0,
        clusters=clusters,
    )


def replace_eigenpairs(spectrum: Spectrum, eigenvalues: np.ndarray, eigenvectors: np.ndarray,
                       clusters: list[list[int]] | None = None,
                       loads: np.ndarray | None = None) -> Spectrum:  # fmt: skip
    """A copy of ``spectrum`` with other eigenpairs (e.g. registered ones; ``loads``: theirs,
    required where ``spectrum`` has loads)."""
    if isinstance(spectrum, Spectrum):
        if spectrum.loads is not None and loads is None:
            raise ValueError("replace_eigenpairs: the spectrum has loads; give the new ones")
        return dataclasses.replace(
            spectrum,
            eigenvalues=np.asarray(eigenvalues, dtype=np.float64),
            eigenvectors=np.asarray(eigenvectors, dtype=np.float64),
            clusters=clusters if clusters is not None else [[i] for i in range(len(eigenvalues))],
            residuals=None,
            loads=None if loads is None else np.asarray(loads, dtype=np.float64),
        )
    return as_spectrum(
        eigenvalues, eigenvectors, lumped=bool(getattr(spectrum, "lumped", False)),
        clusters=clusters,
    )  # fmt: skip


#: relative gap below which neighbouring eigenvalues are one cluster
CLUSTER_RTOL = 1e-8


class SpectrumError(RuntimeError):
    """The eigensolver failed or its result could not be verified."""


@dataclass
class Spectrum:
    r"""Result of :func:`eigenpairs`.

    Attributes:
        eigenvalues: ``(k,)`` smallest nonzero eigenvalues, ascending.
        eigenvectors: ``(n_vertices, k)`` eigenfunctions at the corner vertices.
        components: Number of connected components (zero modes excluded).
        n_vertices: Number of corner vertices.
        n_dofs: Global number of degrees of freedom.
        degree: Lagrange degree.
        geometry_order: Geometry order of the mesh.
        lumped: Whether the lumped (diagonal) mass was used.
        seconds: Wall time of assembly + solve (+ verification).
        clusters: Index groups of (numerically) equal eigenvalues.
        iterations: Krylov–Schur restarts, summed over attempts.
        attempts: Number of SLEPc solves (1 unless a cluster was found incomplete).
        verified: Whether the inertia count confirmed that nothing was skipped.
        residuals: ``(k,)`` relative residual norms reported by SLEPc.
        loads: Degree 2, 3: ``(n_vertices, k)`` :math:`\int f_i\,\phi_v` against the P1
            hat function of every vertex (the consistent projection of a P1 field onto
            the eigenfunctions is ``loads.T @ x``); ``None`` for degree 1 (``M f``).
    """

    eigenvalues: np.ndarray
    eigenvectors: np.ndarray
    components: int
    n_vertices: int
    n_dofs: int
    degree: int
    geometry_order: int
    lumped: bool
    seconds: float
    clusters: list[list[int]] = field(default_factory=list)
    iterations: int = 0
    attempts: int = 1
    verified: bool = False
    residuals: np.ndarray | None = None
    loads: np.ndarray | None = None

    def to_json(self) -> dict:
        """A JSON-serialisable summary (no eigenvectors)."""
        return {
            "eigenvalues": [float(x) for x in self.eigenvalues],
            "components": int(self.components),
            "n_vertices": int(self.n_vertices),
            "n_dofs": int(self.n_dofs),
            "degree": int(self.degree),
            "geometry_order": int(self.geometry_order),
            "lumped": bool(self.lumped),
            "seconds": float(self.seconds),
            "clusters": [list(map(int, c)) for c in self.clusters],
            "attempts": int(self.attempts),
            "verified": bool(self.verified),
        }


def clusters_of(values: np.ndarray, rtol: float = CLUSTER_RTOL) -> list[list[int]]:
    """Group ascending values whose relative gap is below ``rtol``."""
    groups: list[list[int]] = []
    for i, v in enumerate(values):
        if groups and abs(v - values[groups[-1][-1]]) <= rtol * max(abs(v), 1e-300):
            groups[-1].append(i)
        else:
            groups.append([i])
    return groups
