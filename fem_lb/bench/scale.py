"""Scale benchmark kernel: steady-state step cost of the clamped bar from 1k to 100k DOFs.

The scene is the step benchmark's bar (:func:`~fem_lb.bench.step.bar_document`: clamped
at x = 0, gravity, the twisted example) with finer tetrahedra. Every run is a fresh
``mpiexec -n N python -m fem_lb.bench.scale --worker ...`` process (so that its peak
memory is its own); it steps through the transient from rest, then times the steps of a
body already in motion.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from mpi4py import MPI

from fem_lb.bench.step import SIZE, bar_document, mpiexec
from fem_lb.parallel import allreduce
from fem_lb.scene import parse_scene
from fem_lb.simulation import Simulation

__all__ = [
    "CACHE_ENV",
    "CACHE_ONLY_ENV",
    "DT",
    "ONLY_ENV",
    "PARTS",
    "SCALING_SIZES",
    "SIZES",
    "SURFACE_H",
    "TARGETS",
    "TIGHT_OPTIONS",
    "exponent",
    "main",
    "run_worker",
    "scale_rows",
    "simulate_bar",
]

#: tetrahedron size of each row: about 1k, 8k, 30k, 100k DOFs
SIZES = {"1k": 0.31, "8k": 0.12, "30k": 0.074, "100k": 0.047}
#: strong scaling sizes: about 50k and 100k DOFs
SCALING_SIZES = {"50k": 0.06, "100k": 0.047}
#: eigen-surface resolution of every row (the interpolation's cost stays that of Table 1)
SURFACE_H = 0.1822
#: environment variable naming a directory of finished runs (see :func:`run_worker`)
CACHE_ENV = "FEM_LB_SCALE_CACHE"
#: environment variable restricting the sizes run (comma-separated keys of :data:`SIZES`)
ONLY_ENV = "FEM_LB_SCALE_ONLY"
#: environment variable: with a cache, render what it holds and run nothing
CACHE_ONLY_ENV = "FEM_LB_SCALE_CACHE_ONLY"
#: the parts of :func:`scale_rows`
PARTS = ("sizes", "scaling")
#: time step (s)
DT = 0.005
#: targets (one process unless stated)
TARGETS = {"t8k_mean_ms": 30.0, "t100k_mean_ms": 1000.0, "exponent": 1.2, "speedup_2": 1.8,
           "error_mpi": 1e-8}  # fmt: skip
#: SNES options of the tight reference (Newton to rtol 1e-9, linear solves to 1e-10)
TIGHT_OPTIONS = {"snes_rtol": 1e-9, "ksp_rtol": 1e-10, "snes_ksp_ew": False}


def simulate_bar(
    h: float,
    *,
    model: str = "stable_neo_hookean",
    solver: str = "auto",
    warmup: int = 20,
    steps: int = 20,
    every: int = 5,
    options: dict[str, Any] | None = None,
    body_options: dict[str, Any] | None = None,
    comm: MPI.Intracomm | None = None,
) -> dict[str, Any]:
    """The bar with tetrahedra of size ``h``: ``warmup`` steps from rest, then ``steps``
    timed ones. Collective.

    Returns:
        ``dofs``, ``ranks``, ``solver`` (the KSP+PC in use), over the timed steps the mean
        and median ``t_tot`` (ms; the process CPU time ``t_cpu`` beside them: the machine is
        shared), the mean Newton and Krylov iterations and Jacobians per
        step, ``peak_mb`` (the sum over ranks of the peak resident memory), ``setup_s``
        and ``snaps`` (positions every ``every`` timed steps, on every rank).
    """
    comm = MPI.COMM_WORLD if comm is None else comm
    data = bar_document(h, SURFACE_H, model=model)
    data["time"] = {"h": DT, "steps": warmup + steps}
    if options:
        data["solver"] = dict(options)
    scene = parse_scene(data, Path(f"bench_scale_h{h:g}.toml"))
    sim = Simulation(scene, comm, body_options={"solver": solver, **(body_options or {})},
                     progress=False)  # fmt: skip
    for _ in range(warmup):
        sim.step()
    krylov, snaps, cpu = [], [], []
    for k in range(steps):
        c0 = time.process_time()
        sim.step()
        cpu.append(1e3 * (time.process_time() - c0))
        krylov.append(sim.body.last_stats.krylov_iterations)
        if (k + 1) % every == 0:
            snaps.append(sim.positions().copy())
    timed = sim.records[warmup:]
    t = [r.t_tot_ms for r in timed]
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # kB on Linux
    return {
        "dofs": sim.n_dofs,
        "ranks": comm.size,
        "model": model,
        "h": h,
        "solver": sim.body.linear_solver,
        "t_tot_mean_ms": statistics.fmean(t),
        "t_tot_median_ms": statistics.median(t),
        "t_tot_max_ms": max(t),
        "t_cpu_mean_ms": statistics.fmean(cpu),
        "t_cpu_median_ms": statistics.median(cpu),
        "t_interp_ms": statistics.median(r.t_interp_ms for r in timed),
        "newton_its": statistics.fmean(r.newton_its for r in timed),
        "krylov_its": statistics.fmean(krylov),
        "jacobians": statistics.fmean(r.jacobians for r in timed),
        "peak_mb": float(allreduce(comm, peak)),
        "setup_s": sim.setup_seconds,
        "warmup": warmup,
        "steps": steps,
        "snaps": snaps,
    }


def run_worker(
    h: float,
    ranks: int,
    *,
    timeout: float = 3600,
    **kwargs: Any,
) -> dict[str, Any]:
    """:func:`simulate_bar` in a fresh ``mpiexec -n ranks`` process; its row with ``snaps``.

    With ``$FEM_LB_SCALE_CACHE`` set to a directory, a run already there (same arguments)
    is read back instead of run again, and a new one is stored there: separate processes
    can then share the rows of one report.
    """
    cache = os.environ.get(CACHE_ENV)
    if cache:
        key = json.dumps({"h": h, "ranks": ranks, **kwargs}, sort_keys=True)
        stable = Path(cache) / ("".join(c if c.isalnum() else "_" for c in key)[:240] + ".json")
        if stable.exists():
            out = json.loads(stable.read_text())
            out["snaps"] = [np.array(x) for x in out["snaps"]]
            return out
        if os.environ.get(CACHE_ONLY_ENV):
            raise LookupError(f"not in {cache}: {key}")
    with tempfile.TemporaryDirectory() as tmp:
        npz = os.path.join(tmp, "x.npz")
        cmd = [mpiexec(), "-n", str(ranks), sys.executable, "-m", "fem_lb.bench.scale",
               "--worker", "--h", str(h), "--npz", npz, "--kwargs", json.dumps(kwargs)]  # fmt: skip
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, check=False)
        if proc.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)} failed:\n{proc.stderr[-2000:]}")
        line = [ln for ln in proc.stdout.splitlines() if ln.startswith("{")][-1]
        out = json.loads(line)
        out["snaps"] = list(np.load(npz)["x"])
    out["load"] = _load()  # at the end of the run
    if cache:
        Path(cache).mkdir(parents=True, exist_ok=True)
        doc = {**out, "snaps": [x.tolist() for x in out["snaps"]]}
        stable.write_text(json.dumps(doc))
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """The worker of :func:`run_worker`: rank 0 prints the row as one JSON line and writes
    the snapshots to ``--npz``. Collective."""
    p = argparse.ArgumentParser(description="fem_lb.bench.scale worker")
    p.add_argument("--worker", action="store_true", required=True)
    p.add_argument("--h", type=float, required=True)
    p.add_argument("--npz", required=True)
    p.add_argument("--kwargs", default="{}", help="keywords of simulate_bar (JSON)")
    a = p.parse_args(argv)
    comm = MPI.COMM_WORLD
    row = simulate_bar(a.h, comm=comm, **json.loads(a.kwargs))
    if comm.rank == 0:
        np.savez(a.npz, x=np.array(row.pop("snaps")))
        print(json.dumps(row), flush=True)
    return 0


def _error(a: list[np.ndarray], b: list[np.ndarray]) -> float:
    """Max vertex distance over common snapshots / body size."""
    k = min(len(a), len(b))
    return max(float(np.abs(x - y).max()) for x, y in zip(a[:k], b[:k], strict=True)) / SIZE


def exponent(rows: Sequence[dict[str, Any]], key: str = "t_tot_mean_ms") -> float:
    """Least-squares slope p of ``log t = p log DOFs + c`` over ``rows``."""
    x = np.log([r["dofs"] for r in rows])
    y = np.log([r[key] for r in rows])
    return float(np.polyfit(x, y, 1)[0])


def _progress(row: dict[str, Any]) -> None:
    """One line on stderr per finished row (the runs are long)."""
    keys = ("dofs", "ranks", "model", "solver", "t_tot_mean_ms", "t_tot_median_ms",
            "t_cpu_mean_ms", "newton_its", "krylov_its", "error_solver", "load")  # fmt: skip
    print({k: row[k] for k in keys if k in row}, file=sys.stderr, flush=True)


def _load() -> list[float]:
    """The 1, 5, 15 minute load averages (the machine is shared)."""
    return [round(v, 2) for v in os.getloadavg()]


def scale_rows(
    *, quick: bool = False, repeat: int | None = None, parts: Sequence[str] = PARTS
) -> dict[str, Any]:
    """All rows: the sizes (default solver, and the other solver where affordable, each
    with its error against a tight reference) and the strong scaling.

    Args:
        quick: Fewer steps; only the 1k and 8k rows, no scaling.
        parts: Which of :data:`PARTS` to run (the others come back empty).
        repeat: Timed steps per row (default 10, 6 with ``quick``; half as many at 100k
            and in the scaling rows).
    """
    t_start = time.perf_counter()
    steps = repeat or (6 if quick else 10)
    warmup = 10 if quick else 20  # the transient from rest: ~17 steps at 30k DOFs
    sizes = {k: v for k, v in SIZES.items() if not quick or k in ("1k", "8k")}
    only = os.environ.get(ONLY_ENV)
    if only:
        sizes = {k: v for k, v in sizes.items() if k in only.split(",")}
    if "sizes" not in parts:
        sizes = {}
    rows, crossover = [], []
    for key, h in sizes.items():
        n = steps if key != "100k" else max(4, steps // 2)  # the 100k reference is costly
        kw = {"warmup": warmup, "steps": n, "every": max(1, n // 4)}
        try:
            ref = run_worker(h, 1, **kw, options=TIGHT_OPTIONS,
                             body_options={"velocity_tol": None})  # fmt: skip
        except LookupError:  # cache only: the row without its error
            ref = None
        solvers = ["auto"] if key == "100k" else ["direct", "iterative"]
        for solver in solvers:
            try:
                run = run_worker(h, 1, **kw, solver=solver)
            except LookupError:
                continue
            err = math.nan if ref is None else _error(run["snaps"], ref["snaps"])
            run.update(key=key, solver_choice=solver, error_solver=err)
            run.setdefault("load", _load())
            _progress(run)
            run.pop("snaps")
            crossover.append(run)
        auto = [r for r in crossover if r["key"] == key]
        if not auto:
            continue
        best = auto[0] if len(auto) == 1 else _auto_row(auto)
        rows.append({**best, "reference_solver": None if ref is None else ref["solver"]})
    big = [r for r in rows if r["dofs"] >= 7000]
    run_scaling = "scaling" in parts and not quick
    scaling = _scaling(warmup, max(4, steps // 2)) if run_scaling else []
    return {
        "rows": rows,
        "crossover": crossover,
        "exponent": exponent(big) if len(big) >= 2 else None,
        "exponent_median": exponent(big, "t_tot_median_ms") if len(big) >= 2 else None,
        "exponent_cpu": exponent(big, "t_cpu_mean_ms") if len(big) >= 2 else None,
        "scaling": scaling,
        "targets": TARGETS,
        "quick": quick,
        "timed_steps": steps,
        "warmup_steps": warmup,
        "seconds": time.perf_counter() - t_start,
    }


def _auto_row(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Of the direct and iterative runs of one size, the one the automatic choice makes."""
    from fem_lb.body.stepper import ITERATIVE_MIN_DOFS

    want = "iterative" if runs[0]["dofs"] >= ITERATIVE_MIN_DOFS else "direct"
    return next(r for r in runs if r["solver_choice"] == want)


def _scaling(warmup: int, n: int) -> list[dict[str, Any]]:
    """1 and 2 processes at 50k and 100k DOFs, linear and stable neo-Hookean."""
    out = []
    for key, h in SCALING_SIZES.items():
        for model in ("linear", "stable_neo_hookean"):
            kw = {"warmup": warmup, "steps": n, "every": max(1, n // 4), "model": model}
            one = run_worker(h, 1, **kw)
            _progress(one)
            two = run_worker(h, 2, **kw)
            _progress(two)
            err = _error(one.pop("snaps"), two.pop("snaps"))
            out.append({
                "key": key, "model": model, "dofs": one["dofs"], "solver": one["solver"],
                "t_tot_mean_ms": [one["t_tot_mean_ms"], two["t_tot_mean_ms"]],
                "t_tot_median_ms": [one["t_tot_median_ms"], two["t_tot_median_ms"]],
                "t_interp_ms": [one["t_interp_ms"], two["t_interp_ms"]],
                "newton_its": [one["newton_its"], two["newton_its"]],
                "krylov_its": [one["krylov_its"], two["krylov_its"]],
                "peak_mb": [one["peak_mb"], two["peak_mb"]],
                "setup_s": [one["setup_s"], two["setup_s"]],
                "speedup": one["t_tot_mean_ms"] / two["t_tot_mean_ms"],
                "speedup_median": one["t_tot_median_ms"] / two["t_tot_median_ms"],
                "error_mpi": err, "load": _load(),
            })  # fmt: skip
    return out


if __name__ == "__main__":
    sys.exit(main())
