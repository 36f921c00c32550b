"""LB spectra benchmark kernel: fem-lb against its peers on spheres."""

from __future__ import annotations

import numpy as np
from mpi4py import MPI

from fem_lb.bench.common import median_time
from fem_lb.geometry import SurfaceMesh, from_meshio
from fem_lb.meshes import BENCH_SPHERE_SIZES, sphere
from fem_lb.meshes.exact import sphere_eigenvalues
from fem_lb.spectra import LaplaceBeltrami

try:  # the peers, installed by ``pip install .[bench]``
    import lapy
except ImportError:
    lapy = None
try:
    import robust_laplacian
    import scipy.sparse.linalg as spla
except ImportError:
    robust_laplacian = None

__all__ = [
    "COARSE_METHODS",
    "COARSE_SIZES",
    "FEM_LB_METHODS",
    "MAX_SIZE",
    "N_EIGS",
    "REPEAT",
    "spectra_rows",
    "sphere_exact",
]


#: number of nonzero eigenvalues compared in the spectra benchmark
N_EIGS = 30
#: default number of timed runs (``--repeat``)
REPEAT = 3


def sphere_exact(n: int = N_EIGS) -> np.ndarray:
    """The first ``n`` nonzero eigenvalues l(l+1) of the unit sphere (multiplicity 2l+1)."""
    return sphere_eigenvalues(19)[:n]


def _error(lam: np.ndarray) -> float:
    exact = sphere_exact()
    return float(np.max(np.abs(np.asarray(lam)[: exact.size] - exact) / exact))


#: fem-lb variants: label -> (degree, geometry order, lumped, extra solve options, verify)
FEM_LB_METHODS = {
    "fem-lb P1": (1, 1, False, None, True),
    "fem-lb P1 (no inertia check)": (1, 1, False, None, False),
    "fem-lb P1 lumped": (1, 1, True, None, True),
    "fem-lb P2 flat": (2, 1, False, None, True),
    "fem-lb P3 flat": (3, 1, False, None, True),
    "fem-lb P2 curved": (2, 2, False, None, True),
    "fem-lb P3 curved": (3, 3, False, None, True),
    # the baseline of the issue: SLEPc defaults (ncv) with MUMPS, no check
    "SLEPc+MUMPS (plain)": (
        1,
        1,
        False,
        {"st_pc_factor_mat_solver_type": "mumps", "eps_ncv": None},
        False,
    ),
}
#: largest sphere (approximate vertex count) each method runs on
MAX_SIZE = {
    "fem-lb P3 flat": 10700,
    "fem-lb P2 flat": 10700,
    "fem-lb P3 curved": 10700,
}
#: coarser spheres (approximate vertex count -> h) for the curved high-order methods, which
#: reach the peers' accuracy on far fewer vertices (they extend the error-vs-time front)
COARSE_SIZES = {75: 0.45, 170: 0.3}
COARSE_METHODS = ("fem-lb P2 curved", "fem-lb P3 curved")


def spectra_rows(
    *, quick: bool = False, repeat: int = REPEAT, methods: list[str] | None = None
) -> list[dict]:
    """Max relative error of the first :data:`N_EIGS` nonzero sphere eigenvalues vs seconds.

    Unstructured gmsh unit spheres (:data:`~fem_lb.meshes.BENCH_SPHERE_SIZES`, and
    :data:`COARSE_SIZES` for :data:`COARSE_METHODS`); fem-lb variants, LaPy (CHOLMOD through
    cholespy) and robust_laplacian + scipy ``eigsh`` when installed (``pip install .[bench]``).
    Serial (``COMM_SELF``).

    Args:
        quick: The four smallest spheres only.
        repeat: Timed runs of each method (median; one warm-up run before).
        methods: Only these method labels (default all).

    Returns:
        One row a method and sphere: ``method, n_vertices, degree, geometry_order,
        seconds`` (mesh arrays to eigenvalues, median), ``solve_seconds`` (matrices
        assembled beforehand, median), ``max_rel_error``.
    """
    sizes = sorted({**COARSE_SIZES, **BENCH_SPHERE_SIZES}.items())
    if quick:
        sizes = sizes[:4]
    rows = []
    for approx, h in sizes:
        coarse = approx in COARSE_SIZES
        surfaces = {
            order: from_meshio(sphere(h=h, order=order), name=f"sphere h={h}")
            for order in ((2, 3) if coarse else (1, 2, 3))
        }
        for label, (degree, order, lumped, opts, verify) in FEM_LB_METHODS.items():
            if methods and label not in methods:
                continue
            if approx > MAX_SIZE.get(label, 10**9) or (coarse and label not in COARSE_METHODS):
                continue
            surface = surfaces[order]
            solve_kw = {"verify": verify}
            if opts is not None:
                solve_kw["options"] = {k: v for k, v in opts.items() if v is not None}
                if "eps_ncv" in opts:  # "plain": SLEPc's own default subspace
                    solve_kw["ncv"] = max(2 * (N_EIGS + 4), N_EIGS + 4 + 15)

            def total(surface=surface, degree=degree, lumped=lumped, solve_kw=solve_kw):
                lb = LaplaceBeltrami(surface, MPI.COMM_SELF, degree=degree, lumped=lumped)
                return lb.solve(N_EIGS, **solve_kw).eigenvalues

            seconds, lam = median_time(total, repeat)
            lb = LaplaceBeltrami(surface, MPI.COMM_SELF, degree=degree, lumped=lumped)
            solve_seconds, _ = median_time(
                lambda lb=lb, kw=solve_kw: lb.solve(N_EIGS, **kw).eigenvalues, repeat
            )
            rows.append(_row(label, surface.n_vertices, degree, order, seconds, solve_seconds, lam))
        if not coarse:
            rows += _peer_rows(surfaces[1], repeat, methods)
    return rows


def _row(method, n, degree, order, seconds, solve_seconds, lam) -> dict:
    return {
        "method": method,
        "n_vertices": int(n),
        "degree": int(degree),
        "geometry_order": int(order),
        "seconds": float(seconds),
        "solve_seconds": float(solve_seconds),
        "max_rel_error": _error(lam),
    }


def _peer_rows(surface: SurfaceMesh, repeat: int, methods: list[str] | None) -> list[dict]:
    """LaPy + CHOLMOD and robust_laplacian + scipy on the same flat sphere."""
    rows = []
    pts, tri = surface.vertices, surface.corner_triangles
    if lapy is not None and (not methods or "LaPy+CHOLMOD" in methods):

        def lapy_total():
            solver = lapy.Solver(lapy.TriaMesh(pts, tri), lump=False, use_cholmod=True)
            return solver.eigs(k=N_EIGS + 1)[0][1:]

        seconds, lam = median_time(lapy_total, repeat)
        solver = lapy.Solver(lapy.TriaMesh(pts, tri), lump=False, use_cholmod=True)
        solve_seconds, _ = median_time(lambda: solver.eigs(k=N_EIGS + 1)[0], repeat)
        rows.append(_row("LaPy+CHOLMOD", len(pts), 1, 1, seconds, solve_seconds, lam))
    if robust_laplacian is not None and (not methods or "robust_laplacian+eigsh" in methods):

        def solve(L, M):
            return np.sort(spla.eigsh(L, k=N_EIGS + 1, M=M, sigma=-0.01)[0])[1:]

        def robust_total():
            L, M = robust_laplacian.mesh_laplacian(pts, tri)
            return solve(L, M)

        seconds, lam = median_time(robust_total, repeat)
        L, M = robust_laplacian.mesh_laplacian(pts, tri)
        solve_seconds, _ = median_time(lambda: solve(L, M), repeat)
        rows.append(_row("robust_laplacian+eigsh", len(pts), 1, 1, seconds, solve_seconds, lam))
    return rows
