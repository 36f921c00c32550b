"""The Newton systems' linear solvers (fem_lb.body.stepper): counts, agreement, choice.

Counts only (no timings): the multigrid's Krylov iterations stay bounded as the mesh is
refined, where Jacobi's grow; the iterative and the direct solver give the same step; the
automatic choice follows the size and yields to the caller and the command line. Every test
runs serially and under ``mpiexec -n 2`` with the same assertions.
"""

import functools

import numpy as np
import pytest
from mpi4py import MPI

import fem_lb  # noqa: F401  (imports dolfinx_solver before dolfinx)

# isort: split
from petsc4py import PETSc

from fem_lb.body import SNES_PREFIX, SoftBody, stepper
from fem_lb.meshes.bars import cuboid_bar

COMM = MPI.COMM_WORLD
LENGTH = 2.0
#: exact linear solves: the counts measure the preconditioner, not the forcing
EXACT = {"snes_ksp_ew": False, "ksp_rtol": 1e-8}


@functools.cache
def bar(h: float) -> tuple[np.ndarray, np.ndarray]:
    """Tet mesh of ``[0, 2] x [-1/4, 1/4]^2`` (points, tets)."""
    mesh = cuboid_bar(LENGTH, 0.5, 0.5, h=h, volume=True)
    return mesh.points, mesh.cells[0].data


def clamped_bar(h: float, **kwargs) -> SoftBody:
    """A bar under gravity clamped at x = 0."""
    points, tets = bar(h)
    args = {"material": "linear", "E": 1e5, "nu": 0.3, "rho": 1000.0} | kwargs
    body = SoftBody(COMM, points, tets, **args)
    body.add_gravity().add_dirichlet(lambda x: x[:, 0] < 1e-6)
    return body


def no_fem_lb_options_left() -> bool:
    return not any(k.startswith(SNES_PREFIX) for k in PETSc.Options().getAll())


def krylov_per_newton(h: float, pc_type: str) -> float:
    """Krylov iterations per Newton iteration of the static solve of the clamped bar."""
    opts = EXACT | ({} if pc_type == "gamg" else {"pc_type": pc_type, "ksp_max_it": 2000})
    body = clamped_bar(h, solver="iterative", options=opts)
    stats = body.solve_static()
    return stats.krylov_iterations / stats.newton_iterations


HS = (0.25, 0.125, 0.0625)


def test_multigrid_iterations_stay_bounded_as_the_mesh_is_refined():
    gamg = [krylov_per_newton(h, "gamg") for h in HS]
    jacobi = [krylov_per_newton(h, "jacobi") for h in HS[:2]]
    # h / 4 (25 times the DOFs): the multigrid count grows by little (mesh independence) ...
    assert gamg[-1] <= 1.6 * gamg[0] and max(gamg) <= 40, gamg
    # ... where Jacobi's count doubles with h / 2 (a condition number ~ h^-2)
    assert jacobi[1] >= 1.6 * jacobi[0], jacobi
    assert jacobi[1] >= 3 * gamg[1], (jacobi, gamg)


def test_multigrid_iterations_of_time_steps_stay_bounded():
    counts = []
    for h in HS:
        body = clamped_bar(h, material="stable_neo_hookean", solver="iterative", options=EXACT)
        newton = krylov = 0
        for _ in range(3):
            stats = body.step(0.01)
            newton += stats.newton_iterations
            krylov += stats.krylov_iterations
        counts.append(krylov / newton)
    assert counts[-1] <= 1.5 * counts[0] + 1 and max(counts) <= 30, counts


@pytest.mark.parametrize("material", ["linear", "stable_neo_hookean"])
def test_iterative_and_direct_solvers_give_the_same_steps(material):
    tight = {"snes_rtol": 1e-12, "ksp_rtol": 1e-13, "snes_ksp_ew": False}
    out = {}
    for solver in ("direct", "iterative"):
        body = clamped_bar(0.125, material=material, solver=solver, options=tight,
                           velocity_tol=None, refresh_ratio=None)  # fmt: skip
        for _ in range(4):
            body.step(0.01)
        out[solver] = (body.linear_solver, body.displacement())
    assert out["direct"][0] == "preonly+cholesky" and out["iterative"][0] == "cg+gamg"
    d, i = out["direct"][1], out["iterative"][1]
    assert np.abs(d).max() > 1e-3  # it moved
    assert np.abs(d - i).max() <= 1e-9 * LENGTH


def test_automatic_choice_follows_the_size(monkeypatch):
    small = clamped_bar(0.25, material="stable_neo_hookean")
    assert small.n_dofs < stepper.ITERATIVE_MIN_DOFS
    assert small.linear_solver == "preonly+cholesky"
    monkeypatch.setattr(stepper, "ITERATIVE_MIN_DOFS", small.n_dofs)
    body = clamped_bar(0.25, material="stable_neo_hookean")
    assert body.linear_solver == "cg+gamg"
    assert body.snes.getKSP().getPC().getType() == "gamg"
    # the rigid-body modes are the Jacobian's near-nullspace: six of them, block size 3
    A = body.snes.getJacobian()[0]
    assert A.getBlockSize() == 3 and len(A.getNearNullSpace().getVecs()) == 6
    body.step(0.01)
    assert body.last_stats.krylov_iterations > body.last_stats.newton_iterations
    assert no_fem_lb_options_left()


def test_a_constant_jacobian_stays_direct_until_its_own_limit(monkeypatch):
    monkeypatch.setattr(stepper, "ITERATIVE_MIN_DOFS", 1)
    linear = clamped_bar(0.25)  # factorised once: direct below ITERATIVE_MIN_DOFS_CONSTANT
    assert linear.n_dofs < stepper.ITERATIVE_MIN_DOFS_CONSTANT
    assert linear.linear_solver == "preonly+cholesky"
    linear.step(0.01)
    linear.add_ground(-1.0)  # contact makes the Jacobian change: the choice is made again
    linear.step(0.01)
    assert linear.linear_solver == "cg+gamg"
    assert linear.last_stats.krylov_iterations > linear.last_stats.newton_iterations
    monkeypatch.setattr(stepper, "ITERATIVE_MIN_DOFS_CONSTANT", 1)
    assert clamped_bar(0.25).linear_solver == "cg+gamg"
    assert no_fem_lb_options_left()


def test_caller_and_command_line_override_the_choice():
    body = clamped_bar(0.25, solver="iterative", options={"ksp_type": "minres"})
    assert body.linear_solver == "minres+gamg"  # caller beats the default
    opts = PETSc.Options()
    opts[SNES_PREFIX + "ksp_type"] = "preonly"  # as if on the command line
    opts[SNES_PREFIX + "pc_type"] = "lu"
    try:
        body = clamped_bar(0.25, solver="iterative", options={"ksp_type": "cg"})
        assert body.linear_solver == "preonly+lu"  # command line beats caller and default
        stats = body.step(0.01)
        assert stats.krylov_iterations == stats.newton_iterations  # one "iteration" each
    finally:
        opts.delValue(SNES_PREFIX + "ksp_type")
        opts.delValue(SNES_PREFIX + "pc_type")
    assert no_fem_lb_options_left()


def test_unknown_solver_is_refused():
    with pytest.raises(ValueError, match="solver must be one of"):
        clamped_bar(0.25, solver="gamg")
