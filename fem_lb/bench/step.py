"""Step benchmark kernel: per-step time and solver error of the scene pipeline.

The scenes are the demo's Fig. 6 bar (:data:`~fem_lb.simulation.DEMO_SCENE`) at other
resolutions, and an Armadillo-sized cylinder. Serial rows run in this process; the
multi-process rows in fresh ``mpiexec -n N python -m fem_lb.bench.step --worker NAME``
processes.
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import tomllib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from mpi4py import MPI

from fem_lb.body import DEFAULT_VELOCITY_TOL
from fem_lb.scene import Scene, parse_scene
from fem_lb.simulation import DEMO_SCENE, Simulation

__all__ = [
    "BASELINE",
    "COMPARE_EVERY",
    "NAIVE",
    "PAPER",
    "SCENES",
    "SIZE",
    "TARGETS",
    "TIGHT",
    "TIGHT_BODY",
    "TUNED",
    "bar_document",
    "main",
    "mpiexec",
    "run_ranks",
    "scene",
    "simulate",
    "speed_vs_error",
    "step_rows",
]


#: the paper's numbers (Intel Core i5 2.8 GHz, one core)
PAPER = {
    "bar": {"dofs": 981, "surface_vertices": 682, "eigen": 14, "t_interp_ms": 51.2,
            "t_tot_ms": 55.5},
    "armadillo": {"dofs": 7814, "surface_vertices": 3170, "eigen": 5, "t_interp_ms": 357.4,
                  "t_tot_ms": 396.5},
}  # fmt: skip
#: targets of this implementation (one process unless stated)
TARGETS = {"bar_t_tot_ms": 5.0, "cylinder8k_t_tot_ms": 40.0, "speedup_2": 1.6}
#: the naive DOLFINx baseline measured on this machine (given)
BASELINE = {924: 10.0, 3990: 59.0}
#: body size for the relative errors (bar length)
SIZE = 4.0
#: times at which trajectories are compared (multiples of this)
COMPARE_EVERY = 0.02


def _demo() -> dict[str, Any]:
    """The demo scene's document without its output, 100 steps: the Fig. 6 bar, its
    material, twisted example, time step, gravity and clamp (all benchmark scenes')."""
    data = tomllib.loads(DEMO_SCENE)
    del data["output"]
    data["time"]["steps"] = 100
    return data


def bar_document(
    h: float, surface_h: float | None = None, *, model: str | None = None, example: bool = True
) -> dict[str, Any]:
    """The demo bar with tetrahedra of size ``h`` (and eigen-surface ``surface_h``)."""
    data = _demo()
    data["object"]["params"]["h"] = h
    if surface_h is not None:
        data["object"]["surface_h"] = surface_h
    if model is not None:
        data["material"]["model"] = model
    if not example:
        del data["shape_space"], data["examples"]
    return data


def _cylinder() -> dict[str, Any]:
    """The demo scene with an Armadillo-sized cylinder bent by a cylinder example."""
    data = _demo()
    data["object"] = {
        "generator": "cylinder_bar",
        "params": {"length": 4.0, "radius": 0.5, "h": 0.11},
        "surface_h": 0.075,
    }
    data["shape_space"]["m"] = 5
    data["examples"] = [
        {
            "generator": "cylinder_bar",
            "params": {"length": 4.0, "radius": 0.5, "h": 0.1},
            "deform": {"type": "bend", "angle": 60.0, "axis": "y"},
        }
    ]
    return data


#: scene name -> scene document (as :func:`tomllib.loads` returns it)
SCENES = {
    "bar": bar_document(0.31, 0.1822),
    "bar_noex": bar_document(0.31, example=False),
    "bar4k": bar_document(0.16, 0.1822),
    "bar50k": bar_document(0.06, 0.1822),
    "bar50k_linear": bar_document(0.06, 0.1822, model="linear"),
    "cylinder8k": _cylinder(),
}
#: body options of the naive baseline
NAIVE = {"assembly": "ufl", "refresh_ratio": None, "velocity_tol": None,
         "predictor": "constant_velocity"}  # fmt: skip
#: SNES options of the reference runs
TIGHT = {"snes_rtol": 1e-11}
#: body options of the reference runs (no increment test: PETSc's rtol alone)
TIGHT_BODY = {"velocity_tol": None}
#: "loose" solver setting of the second fem-lb rows (the defaults are SoftBody's): a ten
#: times looser Newton increment test (the time-error ratio at its default)
TUNED = {"body_options": {"velocity_tol": 1e-2}}


def scene(
    name: str,
    *,
    h: float | None = None,
    steps: int | None = None,
    options: dict[str, Any] | None = None,
) -> Scene:
    """The benchmark scene ``name`` with another step, step count or SNES options."""
    data = copy.deepcopy(SCENES[name])
    if h is not None or steps is not None:
        data["time"] = {"h": h or data["time"]["h"], "steps": steps or data["time"]["steps"]}
    if options:
        data["solver"] = dict(options)
    return parse_scene(data, Path(f"bench_{name}.toml"))


def simulate(
    name: str,
    steps: int,
    *,
    h: float = 0.005,
    options: dict[str, Any] | None = None,
    body_options: dict[str, Any] | None = None,
    snap_every: int | None = None,
    warmup: int = 2,
    comm: MPI.Intracomm | None = None,
) -> dict[str, Any]:
    """Run a benchmark scene; times of the steps after ``warmup``. Collective.

    Returns:
        ``sim`` (the :class:`~fem_lb.simulation.Simulation`), ``records``, ``snaps`` (positions
        every ``snap_every`` steps); over the timed steps the medians ``t_interp_ms``,
        ``t_tot_ms`` and ``t_body_ms`` (``t_tot - t_interp``), the means ``t_tot_mean_ms``,
        ``newton_its`` and ``jacobians``; ``setup_s``.
    """
    sim = Simulation(
        scene(name, h=h, steps=steps, options=options),
        comm,
        body_options=body_options,
        progress=False,
    )
    snaps = []
    for k in range(1, steps + 1):
        sim.step()
        if snap_every and k % snap_every == 0:
            snaps.append(sim.positions().copy())
    timed = sim.records[min(warmup, steps - 1) :]
    return {
        "sim": sim,
        "records": sim.records,
        "snaps": snaps,
        "t_interp_ms": statistics.median(r.t_interp_ms for r in timed),
        "t_tot_ms": statistics.median(r.t_tot_ms for r in timed),
        "t_body_ms": statistics.median(r.t_tot_ms - r.t_interp_ms for r in timed),
        "t_tot_mean_ms": statistics.fmean(r.t_tot_ms for r in timed),
        "newton_its": statistics.fmean(r.newton_its for r in timed),
        "jacobians": statistics.fmean(r.jacobians for r in timed),
        "setup_s": sim.setup_seconds,
    }


def _err(a: list[np.ndarray], b: list[np.ndarray]) -> float:
    return max(float(np.abs(x - y).max()) for x, y in zip(a, b, strict=True)) / SIZE


def _e(run: dict[str, Any], ref: dict[str, Any] | None) -> float | None:
    """Error of ``run`` against ``ref`` over their common snapshots (``None``: no ref)."""
    if ref is None:
        return None
    k = min(len(run["snaps"]), len(ref["snaps"]))
    return _err(run["snaps"][:k], ref["snaps"][:k])


def _measured(run: dict[str, Any], *keys: str, **refs: dict[str, Any]) -> dict[str, Any]:
    """``keys`` of ``run`` and its ``error_<name>`` against every run of ``refs``."""
    out = {k: run[k] for k in keys}
    out.update({f"error_{n}": _err(run["snaps"], r["snaps"]) for n, r in refs.items()})
    return out


def _row(name: str, label: str, run: dict[str, Any], **errors: float | None) -> dict[str, Any]:
    sim = run["sim"]
    return {
        "scene": label,
        "key": name,
        "dofs": sim.n_dofs,
        "surface_vertices": None if sim.surface is None else sim.surface.n_vertices,
        "eigen": None if sim.basis is None else sim.basis.m,
        "t_interp_ms": run["t_interp_ms"],
        "t_tot_ms": run["t_tot_ms"],
        "t_tot_mean_ms": run["t_tot_mean_ms"],
        "newton_its": run["newton_its"],
        "ranks": sim.comm.size,
        "steps": len(run["records"]),
        **errors,
    }


def speed_vs_error(
    duration: float,
    hs: Sequence[float] = (0.02, 0.01, 0.005, 0.0025),
    tols: Sequence[float] = (1e-2, 1e-3, 1e-4, 1e-6, 1e-8),
) -> dict[str, Any]:
    """Trajectory error against the h/8 reference for several h and solver settings.

    Serial (``COMM_SELF``). Returns the rows ``h`` and ``h_body`` (the body alone, against
    its own reference), ``tol``, ``vtol`` and ``refresh`` (at h = 0.005, also against the
    tight solve of that h), and the snapshots ``ref_snaps`` and ``tight_snaps``.
    """
    comm = MPI.COMM_SELF
    h_ref = min(hs) / 8
    every = round(COMPARE_EVERY / h_ref)
    n_ref = round(duration / h_ref)
    tight_kw = {"options": TIGHT, "body_options": TIGHT_BODY, "comm": comm}
    t0 = time.perf_counter()
    ref = simulate("bar", n_ref, h=h_ref, snap_every=every, **tight_kw)
    out = {"duration": duration, "h_ref": h_ref, "ref_seconds": time.perf_counter() - t0}
    # the body alone (no example): the same h sweep against its own h/8 reference
    ref0 = simulate("bar_noex", n_ref, h=h_ref, snap_every=every, **tight_kw)

    def run_h(name: str, h: float) -> dict[str, Any]:
        return simulate(name, round(duration / h), h=h, snap_every=round(COMPARE_EVERY / h),
                        comm=comm)  # fmt: skip

    out["h_body"] = [
        {"h": h, **_measured(run_h("bar_noex", h), "t_tot_ms", "newton_its", ref=ref0)} for h in hs
    ]
    out["h"] = []
    for h in hs:
        run = run_h("bar", h)
        out["h"].append(
            {"h": h, **_measured(run, "t_tot_ms", "t_interp_ms", "newton_its", ref=ref),
             "ms_per_simulated_s": run["t_tot_ms"] / h}
        )  # fmt: skip
    h = 0.005
    n = round(duration / h)
    e = round(COMPARE_EVERY / h)
    tight = simulate("bar", n, h=h, snap_every=e, **tight_kw)

    def run_05(**kw: Any) -> dict[str, Any]:
        return simulate("bar", n, h=h, snap_every=e, comm=comm, **kw)

    out["tol"] = [
        {"snes_rtol": tol,
         **_measured(run_05(options={"snes_rtol": tol}, body_options=TIGHT_BODY), "t_tot_ms",
                     "newton_its", solver=tight, ref=ref)}
        for tol in tols
    ]  # fmt: skip
    out["vtol"] = [  # the velocity floor alone
        {"velocity_tol": vtol,
         **_measured(run_05(body_options={"velocity_tol": vtol, "time_error_ratio": None}),
                     "t_tot_ms", "t_tot_mean_ms", "newton_its", "jacobians", solver=tight,
                     ref=ref)}
        for vtol in (1e-2, 1e-3, 1e-4, 1e-5, 1e-6)
    ]  # fmt: skip
    out["theta"] = [  # the time-error ratio above the default velocity floor
        {"time_error_ratio": theta,
         **_measured(run_05(body_options={"time_error_ratio": theta}), "t_tot_ms",
                     "t_tot_mean_ms", "newton_its", "jacobians", solver=tight, ref=ref)}
        for theta in (0.001, 0.01, 0.1)
    ]  # fmt: skip
    out["refresh"] = [
        {"refresh_ratio": ratio, "velocity_tol": DEFAULT_VELOCITY_TOL,
         **_measured(run_05(body_options={"refresh_ratio": ratio}), "t_tot_ms", "newton_its",
                     "jacobians", solver=tight, ref=ref)}
        for ratio in (None, 0.1, 0.3, 0.5, 0.8)
    ]  # fmt: skip
    out["ref_snaps"] = ref["snaps"]
    out["tight_snaps"] = tight["snaps"]
    return out


# ---------------------------------------------------------------------------------------
# processes
# ---------------------------------------------------------------------------------------
def mpiexec() -> str:
    """The mpiexec beside this Python (else the one on PATH)."""
    here = Path(sys.executable).parent / "mpiexec"
    return str(here) if here.exists() else (shutil.which("mpiexec") or "mpiexec")


def run_ranks(
    name: str,
    ranks: int,
    steps: int,
    *,
    warmup: int = 2,
    options: dict[str, Any] | None = None,
    body_options: dict[str, Any] | None = None,
    timeout: float = 600,
) -> dict[str, Any]:
    """Run a scene in a fresh ``mpiexec -n ranks`` process; its row and final positions."""
    with tempfile.TemporaryDirectory() as tmp:
        npz = os.path.join(tmp, "x.npz")
        cmd = [mpiexec(), "-n", str(ranks), sys.executable, "-m", "fem_lb.bench.step", "--worker",
               name, "--steps", str(steps), "--warmup", str(warmup), "--npz", npz,
               "--options", json.dumps(options or {}),
               "--body-options", json.dumps(body_options or {})]  # fmt: skip
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, check=False)
        if proc.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)} failed:\n{proc.stderr[-2000:]}")
        line = [ln for ln in proc.stdout.splitlines() if ln.startswith("{")][-1]
        out = json.loads(line)
        out["positions"] = np.load(npz)["x"]
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """The worker of :func:`run_ranks`: ``python -m fem_lb.bench.step --worker NAME ...``.

    Runs the scene on ``COMM_WORLD``; rank 0 prints the row as one JSON line and writes the
    final positions to ``--npz``. Collective.
    """
    p = argparse.ArgumentParser(description="fem_lb.bench.step worker")
    p.add_argument("--worker", required=True, choices=sorted(SCENES))
    p.add_argument("--steps", type=int, default=20)
    p.add_argument("--warmup", type=int, default=2)
    p.add_argument("--npz", required=True)
    p.add_argument("--options", default="{}", help="SNES options (JSON)")
    p.add_argument("--body-options", default="{}", help="SoftBody keywords (JSON)")
    a = p.parse_args(argv)
    comm = MPI.COMM_WORLD
    run = simulate(a.worker, a.steps, warmup=a.warmup, comm=comm,
                   options=json.loads(a.options) or None,
                   body_options=json.loads(a.body_options) or None)  # fmt: skip
    if comm.rank == 0:
        np.savez(a.npz, x=run["sim"].positions())
        row = _row(a.worker, a.worker, run)
        row.update({k: run[k] for k in ("t_body_ms", "jacobians", "setup_s")})
        print(json.dumps(row), flush=True)
    return 0


# ---------------------------------------------------------------------------------------
# all rows
# ---------------------------------------------------------------------------------------
def _variants(name: str, steps: int, every: int, comm: MPI.Intracomm) -> dict[str, dict]:
    """fem-lb with the default and the loose setting, and the naive baseline."""
    return {
        "fem-lb": simulate(name, steps, snap_every=every, comm=comm),
        "fem-lb, loose": simulate(name, steps, snap_every=every, comm=comm, **TUNED),
        "naive DOLFINx": simulate(name, steps, body_options=NAIVE, snap_every=every, comm=comm),
    }


def _scaling(key: str, label: str, steps: int) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """Strong scaling of a scene: 1 and 2 fresh processes; the summary and both rows."""
    s1 = run_ranks(key, 1, steps + 1, warmup=1)
    s2 = run_ranks(key, 2, steps + 1, warmup=1)
    e = float(np.abs(s1["positions"] - s2["positions"]).max()) / SIZE
    both = ("t_tot_ms", "t_body_ms", "t_interp_ms", "jacobians", "setup_s")
    summary = {"scene": label, "dofs": s1["dofs"], "steps": steps,
               **{k: [s1[k], s2[k]] for k in both},
               "speedup": s1["t_tot_ms"] / s2["t_tot_ms"], "error_mpi": e}  # fmt: skip
    rows = [{**_strip(s), "scene": f"{label}, {r} process{'es' * (r > 1)}", "error_mpi": e}
            for s, r in ((s1, 1), (s2, 2))]  # fmt: skip
    return summary, rows


def step_rows(*, quick: bool = False, repeat: int | None = None) -> dict[str, Any]:
    """All benchmark rows (serial in this process; 2 processes through ``mpiexec``).

    Args:
        quick: Shorter runs, no 50k-DOF scaling, a shorter speed-vs-error trajectory.
        repeat: Steps of the Table 1 bar rows (default 200, 60 with ``quick``; a third for
            the larger bodies).
    """
    comm = MPI.COMM_SELF
    n = repeat or (60 if quick else 200)
    n_big = max(20, n // 3)
    duration = 0.2 if quick else 0.5
    t_start = time.perf_counter()
    rows = []
    every = round(COMPARE_EVERY / 0.005)

    se = speed_vs_error(duration)
    ref = {"snaps": se.pop("ref_snaps")}
    tight = {"snaps": se.pop("tight_snaps")}

    # Table 1 bar: fem-lb (default and tuned) and naive, the same scene
    runs = _variants("bar", max(n, round(duration / 0.005)), every, comm)
    for label, run in runs.items():
        rows.append(
            _row("bar", f"Bar (cuboid ex.), {label}", run, error_ref=_e(run, ref),
                 error_solver=_e(run, tight), error_naive=_e(run, runs["naive DOLFINx"]))
        )  # fmt: skip
    # ~4k DOFs
    runs = _variants("bar4k", n_big, max(1, n_big // 5), comm)
    for label, run in runs.items():
        rows.append(
            _row("bar4k", f"Bar, 4k DOFs, {label}", run, error_naive=_e(run, runs["naive DOLFINx"]))
        )
    # Armadillo-sized body, against its own h/8 reference (tight) over the run
    nc = 20 if quick else n_big
    ec = max(1, nc // 5)
    cref = simulate("cylinder8k", 8 * nc, h=0.005 / 8, options=TIGHT, body_options=TIGHT_BODY,
                    snap_every=8 * ec, warmup=0, comm=comm)  # fmt: skip
    ctight = simulate(
        "cylinder8k", nc, options=TIGHT, body_options=TIGHT_BODY, snap_every=ec, comm=comm
    )
    for label, kw in (("fem-lb", {}), ("fem-lb, loose", TUNED)):
        run = simulate("cylinder8k", nc, snap_every=ec, comm=comm, **kw)
        rows.append(
            _row("cylinder8k", f"Cylinder, 8k DOFs (Armadillo size), {label}", run,
                 error_ref=_e(run, cref), error_solver=_e(run, ctight))
        )  # fmt: skip

    # MPI: the Table 1 bar, 100 steps, 2 processes against 1 (fresh processes)
    one = run_ranks("bar", 1, 100)
    two = run_ranks("bar", 2, 100)
    e_mpi = float(np.abs(one["positions"] - two["positions"]).max()) / SIZE
    mpi = {"scene": "bar", "steps": 100, "error_mpi": e_mpi,
           "t_tot_ms": [one["t_tot_ms"], two["t_tot_ms"]]}  # fmt: skip
    for r, label in ((one, "1 process"), (two, "2 processes")):
        rows.append(
            {**_strip(r), "scene": f"Bar (cuboid ex.), fem-lb, {label}", "error_mpi": e_mpi}
        )
    scaling = []
    if not quick:
        for key, label, steps in (
            ("bar50k_linear", "Bar, 51k DOFs, linear material", 20),
            ("bar50k", "Bar, 51k DOFs, stable neo-Hookean", 6),
        ):
            summary, pair = _scaling(key, label, steps)
            scaling.append(summary)
            rows += pair
    return {
        "rows": rows,
        "speed_error": se,
        "mpi": mpi,
        "scaling": scaling,
        "paper": PAPER,
        "targets": TARGETS,
        "baseline": {str(k_): v for k_, v in BASELINE.items()},
        "tuned": TUNED,
        "quick": quick,
        "timed_steps": n,
        "seconds": time.perf_counter() - t_start,
    }


def _strip(row: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in row.items() if k != "positions"}


if __name__ == "__main__":
    sys.exit(main())
