"""Shared pytest set-up: DOLFINx-style teardown so MPI runs stay in lock-step."""

import gc

# isort: off
import fem_lb  # noqa: F401  (first: dolfinx_solver, BLAS threads, PETSc argv)
import pytest
from mpi4py import MPI

# isort: on


@pytest.fixture(autouse=True)
def _collect_garbage():
    """Collect PETSc objects and synchronise ranks after every test."""
    yield
    gc.collect()
    MPI.COMM_WORLD.barrier()
