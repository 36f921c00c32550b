"""Shared pytest set-up: DOLFINx-style teardown so MPI runs stay in lock-step."""

import gc

import pytest

import fem_lb  # noqa: F401  (imports dolfinx_solver before mpi4py/petsc4py)
from mpi4py import MPI


@pytest.fixture(autouse=True)
def _collect_garbage():
    """Collect PETSc objects and synchronise ranks after every test."""
    yield
    gc.collect()
    MPI.COMM_WORLD.barrier()
