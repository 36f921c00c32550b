"""Interpolation benchmark kernel: the paper's Tables 1-3 and speed vs error. Serial."""

from __future__ import annotations

import os
import statistics
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
from mpi4py import MPI
from numpy.typing import ArrayLike

from fem_lb.bench.common import median_time
from fem_lb.geometry import SurfaceMesh, from_meshio
from fem_lb.interpolation import ExampleInterpolator, InterpResult, TargetSolver
from fem_lb.meshes import cuboid_bar
from fem_lb.registration import register
from fem_lb.shape_space import Example, ShapeBasis, example_matrix
from fem_lb.simulation import bar_regions as scene_bar_regions
from fem_lb.spectra import eigenpairs

__all__ = [
    "EXAMPLE_H",
    "EXAMPLE_POSES",
    "ITERATIONS",
    "LENGTH",
    "M_VALUES",
    "NEWTON_CG_STEPS",
    "N_STEPS",
    "OBJECT_H",
    "PAPER",
    "POOL_POSES",
    "REPEAT",
    "TARGETS",
    "VERTEX_H",
    "bar_pose",
    "bar_regions",
    "interp_rows",
    "object_basis",
    "per_iteration",
    "reconstruction_error",
    "registered_example_basis",
    "rotation",
    "run_trajectory",
    "speed_vs_iterations",
    "speed_vs_m",
    "table1",
    "table1_examples",
    "table2",
    "table3",
    "trajectory",
]


#: the paper's numbers (Intel Core i5 2.8 GHz, single core, "no particular optimization")
PAPER = {
    "bar_t_interp_ms": 51.2,
    "by_examples": {1: 8.5, 2: 15.9, 3: 23.2, 4: 30.5, 8: 59.8, 12: 85.1},
    "by_vertices": {1000: 21.2, 2000: 45.4, 4000: 112.6, 6000: 155.1, 8000: 213.5, 10000: 297.0},
}
#: default number of timed passes (``--repeat``)
REPEAT = 20
#: targets of this implementation
TARGETS = {
    "bar_t_interp_ms": 2.0,
    "examples_ratio_12_1": 1.3,
    "ms_per_iteration_10000": 8.0,
    # energy excess left after the budget, 12 examples / 1 example (issue 12)
    "examples_error_ratio_12_1": 10.0,
}
LENGTH = 4.0
#: object bar of Table 1 (close to the paper's vertex count; the exact count is in the rows)
OBJECT_H = 0.1822
#: the example bars: other resolutions than the object's
EXAMPLE_H = (0.25, 0.15, 0.2)
#: bars of Table 3: approximate vertex count -> h (the exact counts are in the rows)
VERTEX_H = {1000: 0.149, 2000: 0.1055, 4000: 0.0735, 6000: 0.0605, 8000: 0.0525, 10000: 0.0465}
#: pose parameters (twist, bend, S amplitude; radians) of the three Table 1 examples
EXAMPLE_POSES = (
    ("twist +90", (np.pi / 2, 0.0, 0.0)),
    ("bend +60", (0.0, np.pi / 3, 0.0)),
    ("S-shape", (0.0, 0.0, np.pi / 4)),
)
#: the 12 poses of Table 2
POOL_POSES = (
    (np.pi / 2, 0.0, 0.0),
    (0.0, np.pi / 3, 0.0),
    (0.0, 0.0, np.pi / 4),
    (-np.pi / 2, 0.0, 0.0),
    (0.0, -np.pi / 3, 0.0),
    (0.0, 0.0, -np.pi / 4),
    (np.pi / 4, np.pi / 6, 0.0),
    (-np.pi / 4, 0.0, np.pi / 6),
    (np.pi / 3, -np.pi / 4, 0.0),
    (0.0, np.pi / 4, np.pi / 6),
    (np.pi / 6, 0.0, -np.pi / 6),
    (-np.pi / 3, np.pi / 6, np.pi / 8),
)
M_VALUES = (4, 8, 14, 20, 30)
#: CG steps per iteration of the Newton--CG rows of Table 2
NEWTON_CG_STEPS = 4
ITERATIONS = tuple(range(1, 11))
N_STEPS = 50


# --------------------------------------------------------------------------- geometry
def bar_pose(
    x: np.ndarray,
    twist: float = 0.0,
    bend: float = 0.0,
    s_amp: float = 0.0,
    length: float = LENGTH,
) -> np.ndarray:
    r"""Analytic pose of the bar (axis ``x`` in ``[0, length]``, section centred on it).

    First a twist about the axis by ``twist * s / length``; then the centre line is bent in
    the x-z plane with tangent angle :math:`\varphi(s) = \mathrm{bend}\, s/L +
    \mathrm{s\_amp} \sin(\pi s / L)` (a circular bend of total angle ``bend`` plus an S whose
    tangent turns up to ``s_amp`` and back), keeping the centre line's length; a point
    :math:`(s, y, z)` goes to :math:`C(s) + y\,e_y + z\,N(s)`.
    """
    x = np.asarray(x, dtype=float)
    s, y, z = x[:, 0], x[:, 1], x[:, 2]
    a = twist * s / length
    y, z = y * np.cos(a) - z * np.sin(a), y * np.sin(a) + z * np.cos(a)
    grid = np.linspace(0.0, length, 4001)
    phi = bend * grid / length + s_amp * np.sin(np.pi * grid / length)
    ds = np.diff(grid)
    cx = np.concatenate([[0.0], np.cumsum(0.5 * (np.cos(phi[1:]) + np.cos(phi[:-1])) * ds)])
    cz = np.concatenate([[0.0], np.cumsum(0.5 * (np.sin(phi[1:]) + np.sin(phi[:-1])) * ds)])
    ph = np.interp(s, grid, phi)
    return np.stack(
        [np.interp(s, grid, cx) - z * np.sin(ph), y, np.interp(s, grid, cz) + z * np.cos(ph)],
        axis=1,
    )


def rotation(axis: ArrayLike, angle: float) -> np.ndarray:
    """Rotation matrix (Rodrigues)."""
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * (k @ k)


def trajectory(x: np.ndarray, n_steps: int = N_STEPS) -> list[np.ndarray]:
    """Current configurations: pose parameters twist -> bend -> S, plus a rigid motion."""
    p = [np.array(q) for _, q in EXAMPLE_POSES]
    out = []
    for i in range(n_steps):
        u = 2.0 * i / max(n_steps - 1, 1)
        q = (1 - u) * p[0] + u * p[1] if u <= 1.0 else (2 - u) * p[1] + (u - 1) * p[2]
        rot = rotation([0.3, 1.0, 0.5], np.radians(20.0) * u)
        out.append(bar_pose(x, *q) @ rot.T + np.array([0.1, -0.2, 0.3]) * u)
    return out


def bar_regions(x: np.ndarray, slabs: int = 12, groups: int = 3, sectors: int = 8) -> list:
    """Correspondence regions of the benchmark's 4 x 1 x 1 bar (the scene bars' regions)."""
    return scene_bar_regions(x, LENGTH, 0.5, 0.5, slabs=slabs, groups=groups, sectors=sectors)


# --------------------------------------------------------------------------- set-up
def _bar(h: float, name: str) -> SurfaceMesh:
    return from_meshio(cuboid_bar(LENGTH, 1.0, 1.0, h=h), name=name)


def object_basis(h: float = OBJECT_H, m: int = 14) -> ShapeBasis:
    """The object bar and its :class:`~fem_lb.shape_space.ShapeBasis` with ``m`` modes."""
    surface = _bar(h, f"cuboid bar h={h}")
    return ShapeBasis(
        surface, eigenpairs(surface, m, comm=MPI.COMM_SELF, complete_clusters=True), m
    )


def registered_example_basis(obj: ShapeBasis, h: float, m: int) -> ShapeBasis:
    """A bar of resolution ``h`` with eigenpairs registered to ``obj`` (Procrustes)."""
    ex = _bar(h, f"example bar h={h}")
    spec = eigenpairs(ex, m + 8, comm=MPI.COMM_SELF, complete_clusters=True)
    pairs = zip(bar_regions(obj.surface.vertices), bar_regions(ex.vertices), strict=True)
    corr = [(a, b) for a, b in pairs if a.size and b.size]
    reg = register(
        obj.surface,
        obj.spectrum,
        ex,
        spec,
        corr,
        m=m,
        method="procrustes",
        cache=False,
        comm=MPI.COMM_SELF,
    )
    return ShapeBasis(ex, reg.spectrum, m)


def table1_examples(obj: ShapeBasis, m: int | None = None) -> list[Example]:
    """The three examples of Table 1, each on its own bar, as ``Example`` objects."""
    m = obj.m if m is None else m
    out = []
    for (name, pose), h in zip(EXAMPLE_POSES, EXAMPLE_H, strict=True):
        eb = registered_example_basis(obj, h, m)
        out.append(Example(eb, positions=bar_pose(eb.x_rest, *pose), name=name))
    return out


def reconstruction_error(
    obj: ShapeBasis, examples: ArrayLike, poses: Sequence[Sequence[float]]
) -> float:
    """Max over the examples (``(k, m, 3)`` coefficients on ``obj``) of the relative
    max-vertex error of Eq. (9) against the analytic ``poses``."""
    worst = 0.0
    for e, pose in zip(examples, poses, strict=True):
        target = bar_pose(obj.x_rest, *pose)
        rec = obj.reconstruct_example(e)
        err = (rec - obj.centroid(rec)) - (target - obj.centroid(target))
        disp = target - obj.centroid(target) - (obj.x_rest - obj.centroid())
        worst = max(
            worst, float(np.linalg.norm(err, axis=1).max() / np.linalg.norm(disp, axis=1).max())
        )
    return worst


# --------------------------------------------------------------------------- timing
def _reference(interp: ExampleInterpolator, path: list[np.ndarray]) -> list[InterpResult]:
    """Tight per-step references (tol 1e-12, cold) for the errors (one example set)."""
    ref = ExampleInterpolator(
        interp.basis,
        interp.examples,
        warm_start=False,
        quasi_newton=False,
        tol=1e-12,
        max_iter=500,
    )
    return [ref.step(x) for x in path]


def run_trajectory(
    interp: ExampleInterpolator,
    path: list[np.ndarray],
    repeat: int,
    refs: list[InterpResult] | None = None,
) -> tuple[dict, list[InterpResult]]:
    """Median step time over ``repeat`` passes of ``path``; the errors and results of the
    last pass."""
    times, cpu, results = [], [], []
    for rep in range(repeat + 1):  # the first pass warms up
        interp.reset()
        results = []
        for x in path:
            c0 = time.process_time()
            res = interp.step(x)
            c1 = time.process_time()
            results.append(res)
            if rep:
                times.append(res.seconds)
                cpu.append(c1 - c0)
    out = {
        "t_interp_ms": 1e3 * statistics.median(times),
        "t_interp_ms_p90": 1e3 * float(np.percentile(times, 90)),
        "t_interp_cpu_ms": 1e3 * statistics.median(cpu),
        "iterations_mean": float(np.mean([r.iterations for r in results])),
        "iterations_max": int(max(r.iterations for r in results)),
        "alignment_iterations_mean": float(np.mean([r.alignment_iterations for r in results])),
        "final_energy": results[-1].energy,
        "steps": len(path),
        "repeat": repeat,
    }
    if refs is not None:
        c_rest = interp.basis.rest_coefficients
        terr = [
            float(np.linalg.norm(r.t - q.t) / np.linalg.norm(q.t - c_rest))
            for r, q in zip(results, refs, strict=True)
        ]
        out["target_rel_error_max"] = max(terr)
        out["target_rel_error_median"] = float(np.median(terr))
        out["weights_error_max"] = float(
            max(np.abs(r.weights - q.weights).max() for r, q in zip(results, refs, strict=True))
        )
        if np.isfinite(results[-1].energy):
            eerr = [(r.energy - q.energy) / q.energy for r, q in zip(results, refs, strict=True)]
            out["energy_rel_error_max"] = float(max(eerr))
        out["reference_final_energy"] = refs[-1].energy
    return out, results


def _median_wall_cpu(fn: Any, repeat: int) -> tuple[float, float]:
    """Median wall and CPU (process) seconds of ``repeat`` calls after one warm-up call."""
    fn()
    wall, cpu = [], []
    for _ in range(repeat):
        c0, t0 = time.process_time(), time.perf_counter()
        fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return statistics.median(wall), statistics.median(cpu)


def per_iteration(
    solver: TargetSolver,
    w: np.ndarray,
    start: np.ndarray,
    repeat: int,
    iters: int = 5,
    quasi_newton: bool = False,
    second_order: bool = False,
    newton_cg_steps: int = 0,
) -> tuple[float, float, float]:
    """ms per iteration (``iters`` iterations from ``start``, setup and first residual
    included), the error after them: the fraction of the start's energy excess that is
    left, :math:`(E_{iters} - E_{ref}) / (E_0 - E_{ref})` (reference: a solve to 1e-12),
    and the CPU ms per iteration (process time, median of the same calls).
    ``quasi_newton``: the solver's quasi-Newton mode (:math:`J^TJ` at the first iteration
    only), ``second_order`` the Newton mode (exact Hessian, the better of the Newton and the
    Gauss--Newton step), ``newton_cg_steps`` Newton--CG with that many CG steps, else
    Gauss--Newton (:math:`J^TJ` every iteration)."""
    tol, max_iter = solver.tol, solver.max_iter
    m3 = 3 * solver.m

    def run():
        curvature = np.zeros((m3, m3)) if quasi_newton else None
        return solver.solve(
            w,
            start,
            curvature=curvature,
            second_order=second_order,
            newton_cg_steps=newton_cg_steps,
        )

    try:
        solver.tol, solver.max_iter = 1e-12, 500
        ref = solver.solve(w, start)
        solver.max_iter = 0
        e0 = solver.solve(w, start).energy
        solver.tol, solver.max_iter = 0.0, iters
        res = run()
        sec, cpu = _median_wall_cpu(run, repeat)
    finally:
        solver.tol, solver.max_iter = tol, max_iter
    excess = max(e0 - ref.energy, 1e-300)
    its = max(res.iterations, 1)
    return 1e3 * sec / its, float((res.energy - ref.energy) / excess), 1e3 * cpu / its


# --------------------------------------------------------------------------- tables
def table1(repeat: int) -> tuple[dict, ShapeBasis, list[Example], list[np.ndarray]]:
    """Table 1 scene: the row, the object with 30 modes, its 30-mode examples, the path."""
    obj = object_basis(OBJECT_H, 30)
    basis = obj.truncate(14)
    examples30 = table1_examples(obj, 30)
    path = trajectory(basis.x_rest)
    interp = ExampleInterpolator(basis, examples30)
    refs = _reference(interp, path)
    row, _ = run_trajectory(interp, path, repeat, refs)
    row.update(
        n_vertices=basis.n_vertices,
        m=basis.m,
        k=interp.k,
        example_vertices=[e.basis.n_vertices for e in examples30],
        reconstruction_error=reconstruction_error(
            basis, interp.examples, [p for _, p in EXAMPLE_POSES]
        ),
    )
    gn, _ = run_trajectory(
        ExampleInterpolator(basis, examples30, quasi_newton=False), path, repeat, refs
    )
    row["gauss_newton"] = {
        k: gn[k]
        for k in ("t_interp_ms", "iterations_mean", "target_rel_error_max", "energy_rel_error_max")
    }
    lin, lin_res = run_trajectory(ExampleInterpolator(basis, examples30, linear=True), path, repeat)
    last = lin_res[-1]
    row["linear"] = {
        "t_interp_ms": lin["t_interp_ms"],
        "final_energy": interp.solver().energy(last.t @ last.rotation, last.weights),
    }
    return row, obj, examples30, path


def _solver(basis: ShapeBasis, examples: np.ndarray) -> TargetSolver:
    return TargetSolver(
        basis.x_rest,
        basis.surface.corner_triangles,
        basis.eigenvalues,
        basis.eigenvectors,
        basis.rest_coefficients,
        examples,
    )


def table2(obj: ShapeBasis, repeat: int) -> tuple[dict[int, float], ...]:
    """Table 2 against the example count: ms per Gauss-Newton iteration and the error left,
    then the same for the Newton mode (``second_order``), then the CPU ms of both, then
    ms, error and CPU ms of Newton--CG (:data:`NEWTON_CG_STEPS` CG steps)."""
    basis = obj.truncate(14)
    eb = registered_example_basis(basis, EXAMPLE_H[0], 14)
    pool = example_matrix(
        basis, [Example(eb, positions=bar_pose(eb.x_rest, *p)) for p in POOL_POSES]
    )
    ks = (1, 2, 3, 4, 8, 12)
    solvers = {k: _solver(basis, pool[:k]) for k in ks}
    ms = dict.fromkeys(ks, np.inf)
    ms_n = dict.fromkeys(ks, np.inf)
    cpu, cpu_n = dict.fromkeys(ks, np.inf), dict.fromkeys(ks, np.inf)
    err, err_n = {}, {}
    ms_c, cpu_c, err_c = dict.fromkeys(ks, np.inf), dict.fromkeys(ks, np.inf), {}
    for _ in range(3):  # round robin: load changes hit all k alike
        for k in ks:
            w = np.full(k, 1.0 / k)
            t, e, c = per_iteration(solvers[k], w, basis.rest_coefficients, max(repeat // 3, 3))
            ms[k], cpu[k] = min(ms[k], t), min(cpu[k], c)
            err[k] = e
            t, e, c = per_iteration(
                solvers[k], w, basis.rest_coefficients, max(repeat // 3, 3), second_order=True
            )
            ms_n[k], cpu_n[k] = min(ms_n[k], t), min(cpu_n[k], c)
            err_n[k] = e
            t, e, c = per_iteration(
                solvers[k],
                w,
                basis.rest_coefficients,
                max(repeat // 3, 3),
                newton_cg_steps=NEWTON_CG_STEPS,
            )
            ms_c[k], cpu_c[k] = min(ms_c[k], t), min(cpu_c[k], c)
            err_c[k] = e
    return ms, err, ms_n, err_n, cpu, cpu_n, ms_c, err_c, cpu_c


def table3(repeat: int, quick: bool = False) -> tuple[dict[int, Any], ...]:
    """Table 3 against the vertex count: ms per Gauss-Newton iteration, its error, the exact
    vertex counts, ms per quasi-Newton iteration and its error, the CPU ms of both
    (``quick``: up to 4000)."""
    ms, err, nv, qn, qn_err, cpu, qn_cpu = {}, {}, {}, {}, {}, {}, {}
    sizes = {k: v for k, v in VERTEX_H.items() if not quick or k <= 4000}
    for approx, h in sizes.items():
        basis = object_basis(h, 14)
        ex = np.stack([basis.coefficients(bar_pose(basis.x_rest, *p)) for _, p in EXAMPLE_POSES])
        solver = _solver(basis, ex)
        w = np.array([0.3, 0.5, 0.2])
        ms[approx], err[approx], cpu[approx] = per_iteration(
            solver, w, basis.rest_coefficients, max(repeat // 2, 3)
        )
        qn[approx], qn_err[approx], qn_cpu[approx] = per_iteration(
            solver, w, basis.rest_coefficients, max(repeat // 2, 3), quasi_newton=True
        )
        nv[approx] = basis.n_vertices
    return ms, err, nv, qn, qn_err, cpu, qn_cpu


def speed_vs_m(
    obj: ShapeBasis, examples30: list[Example], path: list[np.ndarray], repeat: int
) -> list[dict]:
    """The Table 1 trajectory against the number of modes :data:`M_VALUES`."""
    rows = []
    for m in M_VALUES:
        basis = obj.truncate(m)
        interp = ExampleInterpolator(basis, examples30)
        refs = _reference(interp, path)
        row, _ = run_trajectory(interp, path, max(repeat // 2, 2), refs)
        row["m"] = m
        row["reconstruction_error"] = reconstruction_error(
            basis, interp.examples, [p for _, p in EXAMPLE_POSES]
        )
        rows.append(row)
    return rows


def speed_vs_iterations(
    obj: ShapeBasis, examples30: list[Example], path: list[np.ndarray], repeat: int
) -> list[dict]:
    """Cold solves (from the current configuration, as in the paper) with a fixed number of
    iterations, at the middle of the twist -> bend segment."""
    basis = obj.truncate(14)
    interp = ExampleInterpolator(basis, examples30, warm_start=False)
    x = path[len(path) // 4]
    interp.reset()
    res = interp.step(x)
    w, start = res.weights, res.coefficients @ res.rotation
    solver = interp.solver()
    tol, max_iter = solver.tol, solver.max_iter
    rows = []
    try:
        solver.tol, solver.max_iter = 1e-12, 500
        ref = solver.solve(w, start)
        scale = np.linalg.norm(ref.t - start)
        solver.tol = 0.0
        for it in ITERATIONS:
            solver.max_iter = it
            row = {"iterations": it}
            for label, curv in (("gn", None), ("qn", np.zeros((3 * basis.m, 3 * basis.m)))):
                out = solver.solve(w, start, curvature=curv)
                sec = median_time(lambda c=curv: solver.solve(w, start, curvature=c), repeat)[0]
                row[label] = {
                    "ms": 1e3 * sec,
                    "energy": out.energy,
                    "energy_rel_error": float((out.energy - ref.energy) / ref.energy),
                    "target_rel_error": float(np.linalg.norm(out.t - ref.t) / scale),
                }
            rows.append(row)
    finally:
        solver.tol, solver.max_iter = tol, max_iter
    return rows


def interp_rows(*, quick: bool = False, repeat: int = REPEAT) -> dict[str, Any]:
    """All interpolation benchmarks; the JSON of ``fem-lb bench interp``.

    Keys: ``bar_t_interp_ms`` (Table 1 scene, median ms per step), ``iterations`` (mean
    per step), ``final_energy``, ``target_rel_error``, ``energy_rel_error``,
    ``reconstruction_error``, ``by_examples`` ``{k: ms per iteration}`` with
    ``by_examples_error`` (and ``by_examples_newton``, ``by_examples_newton_error``: the
    Newton mode; ``by_examples_cpu``, ``by_examples_newton_cpu``: CPU ms per iteration;
    ``by_examples_newton_cg`` with ``_error`` and ``_cpu``: Newton--CG),
    ``by_vertices`` ``{n: ms per iteration}`` with
    ``by_vertices_error`` and ``by_vertices_n`` (exact vertex counts), ``by_vertices_qn``
    (ms per quasi-Newton iteration, the interpolator's default) with its error,
    ``by_vertices_cpu`` and ``by_vertices_qn_cpu`` (CPU ms per iteration), ``by_m`` and
    ``by_iterations`` (speed vs error rows), ``bar`` (all of the Table 1 row), ``paper``,
    ``targets``.
    """
    repeat = max(int(repeat), 2)
    load = list(os.getloadavg())
    bar, obj, examples30, path = table1(repeat)
    by_k, by_k_err, by_k_n, by_k_n_err, by_k_cpu, by_k_n_cpu, by_k_c, by_k_c_err, by_k_c_cpu = (
        table2(obj, repeat)
    )
    by_n, by_n_err, by_n_nv, by_n_qn, by_n_qn_err, by_n_cpu, by_n_qn_cpu = table3(
        repeat, quick=quick
    )
    rows_m = speed_vs_m(obj, examples30, path, repeat) if not quick else []
    rows_it = speed_vs_iterations(obj, examples30, path, repeat)
    return {
        "bar_t_interp_ms": bar["t_interp_ms"],
        "iterations": bar["iterations_mean"],
        "final_energy": bar["final_energy"],
        "target_rel_error": bar["target_rel_error_max"],
        "energy_rel_error": bar["energy_rel_error_max"],
        "reconstruction_error": bar["reconstruction_error"],
        "by_examples": {str(k): v for k, v in by_k.items()},
        "by_examples_error": {str(k): v for k, v in by_k_err.items()},
        "by_examples_newton": {str(k): v for k, v in by_k_n.items()},
        "by_examples_newton_error": {str(k): v for k, v in by_k_n_err.items()},
        "by_examples_cpu": {str(k): v for k, v in by_k_cpu.items()},
        "by_examples_newton_cpu": {str(k): v for k, v in by_k_n_cpu.items()},
        "by_examples_newton_cg": {str(k): v for k, v in by_k_c.items()},
        "by_examples_newton_cg_error": {str(k): v for k, v in by_k_c_err.items()},
        "by_examples_newton_cg_cpu": {str(k): v for k, v in by_k_c_cpu.items()},
        "newton_cg_steps": NEWTON_CG_STEPS,
        "by_vertices": {str(k): v for k, v in by_n.items()},
        "by_vertices_error": {str(k): v for k, v in by_n_err.items()},
        "by_vertices_n": {str(k): v for k, v in by_n_nv.items()},
        "by_vertices_qn": {str(k): v for k, v in by_n_qn.items()},
        "by_vertices_qn_error": {str(k): v for k, v in by_n_qn_err.items()},
        "by_vertices_cpu": {str(k): v for k, v in by_n_cpu.items()},
        "by_vertices_qn_cpu": {str(k): v for k, v in by_n_qn_cpu.items()},
        "by_m": rows_m,
        "by_iterations": rows_it,
        "bar": bar,
        "paper": {
            k: ({str(a): b for a, b in v.items()} if isinstance(v, dict) else v)
            for k, v in PAPER.items()
        },
        "targets": TARGETS,
        "repeat": repeat,
        "quick": quick,
        "load_average": {"start": load, "end": list(os.getloadavg())},
    }
