"""Helpers shared by the tests: folders that are safe under MPI, and eigenspace comparison."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from mpi4py import MPI

from fem_lb.spectra import clusters_of

COMM = MPI.COMM_WORLD

__all__ = ["assert_same_eigenspaces", "rank_dir", "shared_dir"]


def shared_dir(base: Path, name: str = "shared") -> Path:
    """Rank 0's ``base / name`` on every rank (created before anyone uses it). Collective."""
    path = Path(COMM.bcast(str(base / name) if COMM.rank == 0 else None, root=0))
    if COMM.rank == 0:
        path.mkdir(parents=True, exist_ok=True)
    COMM.barrier()
    return path


def rank_dir(base: Path) -> Path:
    """A folder of this rank's own under ``base``."""
    d = base / f"rank{COMM.rank}"
    d.mkdir(parents=True, exist_ok=True)
    return d


def assert_same_eigenspaces(
    phi: np.ndarray, phi_ref: np.ndarray, lam_ref: np.ndarray, tol: float = 1e-8
) -> None:
    """Invariant-subspace projectors P = Φ Φᵀ agree group by group (basis-independent);
    the groups are the clusters of ``lam_ref`` within 5 %, and the last one is complete."""
    assert phi.shape == phi_ref.shape
    groups = clusters_of(lam_ref, 0.05)
    assert groups[-1][-1] == lam_ref.size - 1
    for g in groups:
        P_ref = phi_ref[:, g] @ phi_ref[:, g].T
        P = phi[:, g] @ phi[:, g].T
        assert np.max(np.abs(P - P_ref)) <= tol * np.max(np.abs(P_ref)), g
