"""LB spectra benchmark kernel: fem-lb against its peers on spheres."""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable

import dolfinx.fem
import dolfinx.fem.petsc
import numpy as np
import ufl
from mpi4py import MPI
from petsc4py import PETSc

from fem_lb.forms import laplace_beltrami as lb_forms
from fem_lb.geometry import SurfaceMesh, from_meshio
from fem_lb.geometry.dolfinx_mesh import to_dolfinx
from fem_lb.meshes import BENCH_SPHERE_SIZES, sphere
from fem_lb.meshes.exact import sphere_eigenvalues
from fem_lb.spectra import LaplaceBeltrami
from fem_lb.spectra.laplace_beltrami import _inertia_count, default_ncv
from fem_lb.spectra.p1 import p1_matrices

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
    "LARGE_H",
    "LARGE_K",
    "MAX_SIZE",
    "N_EIGS",
    "REPEAT",
    "large_rows",
    "phase_rows",
    "spectra_rows",
    "sphere_exact",
    "versus_rows",
]


#: number of nonzero eigenvalues compared in the spectra benchmark
N_EIGS = 30
#: default number of timed runs (``--repeat``)
REPEAT = 3


#: the large sphere (about 200k vertices, ``15 / h**2``) and its number of eigenpairs
LARGE_H = 0.00866
LARGE_K = 50


def sphere_exact(n: int = N_EIGS) -> np.ndarray:
    """The first ``n`` nonzero eigenvalues l(l+1) of the unit sphere (multiplicity 2l+1)."""
    return sphere_eigenvalues(19)[:n]


def _error(lam: np.ndarray, n: int = N_EIGS) -> float:
    exact = sphere_exact(n)
    return float(np.max(np.abs(np.asarray(lam)[: exact.size] - exact) / exact))


def _round_robin(fns: dict[str, Callable[[], np.ndarray]], repeat: int) -> dict[str, tuple]:
    """Wall and CPU (process) times of ``repeat`` calls of each function, one call of each
    per round (load changes hit all alike), after one warm-up round: ``label -> (wall
    times, last result, CPU times)``. On a loaded machine the CPU times are the fairer."""
    out = {label: ([], fn(), []) for label, fn in fns.items()}
    for _ in range(repeat):
        for label, fn in fns.items():
            c0, t0 = time.process_time(), time.perf_counter()
            res = fn()
            wall, cpu = time.perf_counter() - t0, time.process_time() - c0
            out[label][0].append(wall)
            out[label][2].append(cpu)
            out[label] = (out[label][0], res, out[label][2])
    return out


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
        repeat: Timed runs of each method (one warm-up run before).
        methods: Only these method labels (default all).

    Returns:
        One row a method and sphere: ``method, n_vertices, degree, geometry_order,
        seconds`` and ``seconds_mean`` (mesh arrays to eigenvalues, median and mean),
        ``solve_seconds`` and ``solve_seconds_mean`` (matrices assembled beforehand),
        ``max_rel_error``. The methods of a sphere are timed round robin.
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
        totals, solves, info = {}, {}, {}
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

            lb = LaplaceBeltrami(surface, MPI.COMM_SELF, degree=degree, lumped=lumped)
            totals[label] = total
            solves[label] = lambda lb=lb, kw=solve_kw: lb.solve(N_EIGS, **kw).eigenvalues
            info[label] = (surface.n_vertices, degree, order)
        if not coarse:
            peers = _peers(surfaces[1], methods)
            for label, (tot, sol) in peers.items():
                totals[label], solves[label] = tot, sol
                info[label] = (surfaces[1].n_vertices, 1, 1)
        timed_total = _round_robin(totals, repeat)
        timed_solve = _round_robin(solves, repeat)
        for label, (times, lam, cpu) in timed_total.items():
            rows.append(_row(label, *info[label], times, timed_solve[label][0], lam, cpu))
    return rows


def versus_rows(rows: list[dict], method: str = "fem-lb P1", peer: str = "LaPy+CHOLMOD"):
    """Per sphere: ``method`` against ``peer`` (totals, mesh arrays to eigenpairs).

    Returns:
        Rows ``n_vertices, seconds, seconds_mean, peer_seconds, peer_seconds_mean, ratio``
        (of the medians), ``ratio_mean``, ``cpu_seconds``, ``peer_cpu_seconds``,
        ``ratio_cpu`` (medians of the process times), ``max_rel_error``,
        ``peer_max_rel_error``.
    """
    by = {(r["method"], r["n_vertices"]): r for r in rows}
    out = []
    for (label, n), r in sorted(by.items(), key=lambda kv: kv[0][1]):
        q = by.get((peer, n))
        if label != method or q is None:
            continue
        out.append(
            {
                "n_vertices": n,
                "seconds": r["seconds"],
                "seconds_mean": r["seconds_mean"],
                "peer_seconds": q["seconds"],
                "peer_seconds_mean": q["seconds_mean"],
                "ratio": r["seconds"] / q["seconds"],
                "ratio_mean": r["seconds_mean"] / q["seconds_mean"],
                "cpu_seconds": r.get("cpu_seconds"),
                "peer_cpu_seconds": q.get("cpu_seconds"),
                "ratio_cpu": (
                    r["cpu_seconds"] / q["cpu_seconds"]
                    if r.get("cpu_seconds") and q.get("cpu_seconds")
                    else None
                ),
                "max_rel_error": r["max_rel_error"],
                "peer_max_rel_error": q["max_rel_error"],
            }
        )
    return out


def phase_rows(sizes: tuple[int, ...] = (10700, 42600), repeat: int = 3) -> list[dict]:
    """Where the time of a verified P1 solve goes, per phase (medians, seconds).

    Phases: ``dolfinx_mesh`` (:func:`~fem_lb.geometry.dolfinx_mesh.to_dolfinx`),
    ``dolfinx_assembly`` (space, forms, K and M), ``arrays_assembly``
    (:func:`~fem_lb.spectra.p1.p1_matrices`, what fem-lb uses now), ``factorisation``
    (PETSc ``PCSetUp`` of the shift-and-invert), ``eps`` (the rest of the Krylov--Schur
    solve), ``inertia_reused`` (numeric refactorisation of the same factor at theta),
    ``inertia_mumps`` (the fresh MUMPS count it replaces), ``total`` (``LaplaceBeltrami`` +
    ``solve``).
    """
    rows = []
    for approx in sizes:
        surface = from_meshio(sphere(h=BENCH_SPHERE_SIZES[approx], order=1), name="sphere")
        ph: dict[str, list[float]] = {}

        def tick(name, t0, ph=ph):
            ph.setdefault(name, []).append(time.perf_counter() - t0)

        for _ in range(repeat + 1):
            t0 = time.perf_counter()
            mesh = to_dolfinx(surface, MPI.COMM_SELF)
            tick("dolfinx_mesh", t0)
            t0 = time.perf_counter()
            V = dolfinx.fem.functionspace(mesh, ("Lagrange", 1))
            u, v = ufl.TrialFunction(V), ufl.TestFunction(V)
            for form in (lb_forms.stiffness(u, v), lb_forms.mass(u, v)):
                dolfinx.fem.petsc.assemble_matrix(dolfinx.fem.form(form)).assemble()
            tick("dolfinx_assembly", t0)
            t0 = time.perf_counter()
            p1_matrices(surface.vertices, surface.corner_triangles, MPI.COMM_SELF)
            tick("arrays_assembly", t0)
            t0 = time.perf_counter()
            lb = LaplaceBeltrami(surface, MPI.COMM_SELF)
            spec = lb.solve(N_EIGS)
            tick("total", t0)
            lam = spec.eigenvalues
            theta = 0.5 * (lam[-1] + sphere_exact(N_EIGS + 8)[-1])
            # the factorisation and the EPS, from PETSc's log of one more solve
            PETSc.Log.begin()
            ev = PETSc.Log.Event("PCSetUp")
            before = ev.getPerfInfo()["time"]
            t0 = time.perf_counter()
            nev = N_EIGS + 1 + 3
            lb.krylov_schur(nev, default_ncv(nev), -0.1, 1e-10, None, want=N_EIGS + 1)
            wall = time.perf_counter() - t0
            fact = ev.getPerfInfo()["time"] - before
            ph.setdefault("factorisation", []).append(fact)
            ph.setdefault("eps", []).append(wall - fact)
            t0 = time.perf_counter()
            lb.count_below(theta)  # reuses the factor krylov_schur kept
            tick("inertia_reused", t0)
            t0 = time.perf_counter()
            _inertia_count(lb.K, lb.M, theta)
            tick("inertia_mumps", t0)
        med = {k: statistics.median(v[1:]) for k, v in ph.items()}  # first round warms up
        rows.append({"n_vertices": surface.n_vertices, **med})
    return rows


#: one BLAS/OpenMP thread in the child processes (as ``import fem_lb`` sets for itself)
_ONE_THREAD = {v: "1" for v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}

_CHILD = """
import json, resource, sys, time
import numpy as np
d = np.load(sys.argv[2])
pts, tri, k = d["points"], d["triangles"], int(d["k"])
if sys.argv[1] == "fem-lb P1":  # imports before the clock, as for LaPy
    import fem_lb
    from mpi4py import MPI
    from fem_lb.geometry import from_arrays
    from fem_lb.spectra import eigenpairs
else:
    import lapy
t0, c0 = time.perf_counter(), time.process_time()
mesh_s = mesh_cpu = None
try:
    if sys.argv[1] == "fem-lb P1":
        surface = from_arrays(pts, tri, name="large sphere")
        mesh_s, mesh_cpu = time.perf_counter() - t0, time.process_time() - c0
        spec = eigenpairs(surface, k, comm=MPI.COMM_SELF)
        lam, ok = spec.eigenvalues, bool(spec.verified)
    else:
        mesh = lapy.TriaMesh(pts, tri)
        mesh_s, mesh_cpu = time.perf_counter() - t0, time.process_time() - c0
        solver = lapy.Solver(mesh, lump=False, use_cholmod=True)
        lam, ok = solver.eigs(k=k + 1)[0][1:], False
    out = {"eigenvalues": [float(x) for x in lam], "verified": ok, "failure": None}
except Exception as exc:
    out = {"eigenvalues": [], "verified": False, "failure": f"{type(exc).__name__}: {exc}"[:200]}
out.update(seconds=time.perf_counter() - t0, cpu_seconds=time.process_time() - c0,
           mesh_seconds=mesh_s, mesh_cpu_seconds=mesh_cpu)
with open("/proc/self/status") as f:  # VmHWM: this process's peak (ru_maxrss is the parent's)
    hwm = [ln for ln in f if ln.startswith("VmHWM:")]
out["peak_mb"] = (int(hwm[0].split()[1]) if hwm else
                  resource.getrusage(resource.RUSAGE_SELF).ru_maxrss) / 1024.0
print("RESULT " + json.dumps(out))
"""


def large_rows(h: float = LARGE_H, k: int = LARGE_K, timeout: float = 1800.0) -> list[dict]:
    """fem-lb P1 (verified) and LaPy+CHOLMOD on a ~200k-vertex gmsh sphere, ``k`` pairs.

    Each runs in its own Python process (from the mesh arrays in a file), so that its peak
    resident memory is its own; a crash, a ``MemoryError`` or ``timeout`` is the method's
    failure (reported, not raised).

    Returns:
        Rows ``method, n_vertices, k, seconds, cpu_seconds, mesh_seconds,
        mesh_cpu_seconds`` (of the totals: the mesh object from the arrays, fem-lb's
        ``from_arrays`` with its merging and validation, LaPy's ``TriaMesh``), ``peak_mb,
        max_rel_error, verified, failure``.
    """
    surface = from_meshio(sphere(h=h, order=1), name=f"sphere h={h}")
    pts, tri = surface.vertices, surface.corner_triangles
    methods = ["fem-lb P1"] + (["LaPy+CHOLMOD"] if lapy is not None else [])
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "mesh.npz")
        np.savez(path, points=pts, triangles=tri, k=k)
        for label in methods:
            row = {"method": label, "n_vertices": int(len(pts)), "k": k}
            try:
                proc = subprocess.run(
                    [sys.executable, "-c", _CHILD, label, path],
                    capture_output=True,
                    text=True,
                    timeout=timeout,
                    env={**os.environ, **_ONE_THREAD},
                )
                lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
                if lines:
                    res = json.loads(lines[-1][7:])
                else:
                    tail = (proc.stderr or "").strip().splitlines()[-1:] or ["no output"]
                    res = {"failure": f"exit {proc.returncode}: {tail[0][:200]}"}
            except subprocess.TimeoutExpired:
                res = {"failure": f"timeout after {timeout:.0f} s"}
            lam = res.get("eigenvalues") or []
            row.update(
                seconds=res.get("seconds"),
                cpu_seconds=res.get("cpu_seconds"),
                mesh_seconds=res.get("mesh_seconds"),
                mesh_cpu_seconds=res.get("mesh_cpu_seconds"),
                peak_mb=res.get("peak_mb"),
                max_rel_error=_error(np.asarray(lam), k) if len(lam) >= k else None,
                verified=bool(res.get("verified", False)),
                failure=res.get("failure"),
            )
            rows.append(row)
    return rows


def _row(method, n, degree, order, times, solve_times, lam, cpu_times) -> dict:
    return {
        "cpu_seconds": float(statistics.median(cpu_times)),
        "method": method,
        "n_vertices": int(n),
        "degree": int(degree),
        "geometry_order": int(order),
        "seconds": float(statistics.median(times)),
        "seconds_mean": float(statistics.mean(times)),
        "solve_seconds": float(statistics.median(solve_times)),
        "solve_seconds_mean": float(statistics.mean(solve_times)),
        "max_rel_error": _error(lam),
    }


def _peers(surface: SurfaceMesh, methods: list[str] | None) -> dict[str, tuple]:
    """LaPy + CHOLMOD and robust_laplacian + scipy on the same flat sphere: ``label ->
    (total, solve only)`` callables."""
    out = {}
    pts, tri = surface.vertices, surface.corner_triangles
    if lapy is not None and (not methods or "LaPy+CHOLMOD" in methods):

        def lapy_total():
            solver = lapy.Solver(lapy.TriaMesh(pts, tri), lump=False, use_cholmod=True)
            return solver.eigs(k=N_EIGS + 1)[0][1:]

        solver = lapy.Solver(lapy.TriaMesh(pts, tri), lump=False, use_cholmod=True)
        out["LaPy+CHOLMOD"] = (lapy_total, lambda: solver.eigs(k=N_EIGS + 1)[0][1:])
    if robust_laplacian is not None and (not methods or "robust_laplacian+eigsh" in methods):

        def solve(L, M):
            return np.sort(spla.eigsh(L, k=N_EIGS + 1, M=M, sigma=-0.01)[0])[1:]

        def robust_total():
            L, M = robust_laplacian.mesh_laplacian(pts, tri)
            return solve(L, M)

        L, M = robust_laplacian.mesh_laplacian(pts, tri)
        out["robust_laplacian+eigsh"] = (robust_total, lambda: solve(L, M))
    return out
