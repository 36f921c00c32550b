"""Step benchmark kernel: per-step time and solver error of the body."""

from __future__ import annotations

import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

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
_COMMON = """
[material]
model = "stable_neo_hookean"
E = 1.0e7
nu = 0.3
rho = 1000.0

[time]
h = 0.005
steps = 100

[gravity]
g = [0.0, 0.0, -9.81]

[[dirichlet]]
region = { box = [[-0.01, -1.0, -1.0], [0.01, 1.0, 1.0]] }
"""


def _cuboid_scene(
    h: float, surface_h: float | None, model: str = "stable_neo_hookean", example: bool = True
) -> str:
    sh = "" if surface_h is None else f"surface_h = {surface_h}\n"
    common = _COMMON.replace('model = "stable_neo_hookean"', f'model = "{model}"')
    if not example:
        return f"""
[object]
generator = "cuboid_bar"
params = {{ length = 4.0, width = 1.0, height = 1.0, h = {h} }}
{common}"""
    return f"""
[object]
generator = "cuboid_bar"
params = {{ length = 4.0, width = 1.0, height = 1.0, h = {h} }}
{sh}
[shape_space]
m = 14
alpha = 0.5
registration = "coupled"

[[examples]]
generator = "cuboid_bar"
params = {{ length = 4.0, width = 1.0, height = 1.0, h = 0.25 }}
deform = {{ type = "twist", angle = 90.0, axis = "x" }}
{common}"""


#: scene name -> TOML text
SCENES = {
    "bar": _cuboid_scene(0.31, 0.1822),
    "bar_noex": _cuboid_scene(0.31, None, example=False),
    "bar4k": _cuboid_scene(0.16, 0.1822),
    "bar50k": _cuboid_scene(0.06, 0.1822),
    "bar50k_linear": _cuboid_scene(0.06, 0.1822, "linear"),
    "cylinder8k": f"""
[object]
generator = "cylinder_bar"
params = {{ length = 4.0, radius = 0.5, h = 0.11 }}
surface_h = 0.075

[shape_space]
m = 5
alpha = 0.5
registration = "coupled"

[[examples]]
generator = "cylinder_bar"
params = {{ length = 4.0, radius = 0.5, h = 0.1 }}
deform = {{ type = "bend", angle = 60.0, axis = "y" }}
{_COMMON}""",
}
#: body options of the naive baseline
NAIVE = {"assembly": "ufl", "refresh_ratio": None, "velocity_tol": None,
         "predictor": "constant_velocity"}  # fmt: skip
#: SNES options of the reference runs
TIGHT = {"snes_rtol": 1e-11}
#: body options of the reference runs (no increment test: PETSc's rtol alone)
TIGHT_BODY = {"velocity_tol": None}


def scene(name: str, *, h: float | None = None, steps: int | None = None, options=None):
    """The benchmark scene ``name`` with another step, step count or SNES options."""
    from fem_lb.scene import parse_scene

    data = tomllib.loads(SCENES[name])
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
    options: dict | None = None,
    body_options: dict | None = None,
    snap_every: int | None = None,
    warmup: int = 2,
    comm=None,
) -> dict[str, Any]:
    """Run a benchmark scene; times of the steps after ``warmup``. Collective.

    Returns:
        ``sim`` (the :class:`~fem_lb.simulation.Simulation`), ``records``, ``snaps`` (positions
        every ``snap_every`` steps), and the medians ``t_interp_ms``, ``t_tot_ms``, the mean
        ``newton_its``, ``setup_s``.
    """
    from fem_lb.simulation import Simulation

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
        "t_tot_mean_ms": statistics.fmean(r.t_tot_ms for r in timed),
        "newton_its": statistics.fmean(r.newton_its for r in timed),
        "setup_s": sim.setup_seconds,
    }


def _err(a: list[np.ndarray], b: list[np.ndarray]) -> float:
    return max(float(np.abs(x - y).max()) for x, y in zip(a, b, strict=True)) / SIZE


def _row(name: str, label: str, run: dict, **errors) -> dict[str, Any]:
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


def speed_vs_error(duration: float, hs=(0.02, 0.01, 0.005, 0.0025), tols=None) -> dict:
    """Trajectory error against the h/8 reference for several h and SNES tolerances."""
    from mpi4py import MPI

    comm = MPI.COMM_SELF
    tols = tols if tols is not None else (1e-2, 1e-3, 1e-4, 1e-6, 1e-8)
    vtols = (1e-2, 1e-3, 1e-4, 1e-5, 1e-6)
    h_ref = min(hs) / 8
    every = round(COMPARE_EVERY / h_ref)
    n_ref = round(duration / h_ref)
    t0 = time.perf_counter()
    ref = simulate(
        "bar", n_ref, h=h_ref, options=TIGHT, body_options=TIGHT_BODY, snap_every=every, comm=comm
    )
    out = {"duration": duration, "h_ref": h_ref, "ref_seconds": time.perf_counter() - t0}
    # the body alone (no example): the same h sweep against its own h/8 reference
    ref0 = simulate(
        "bar_noex",
        n_ref,
        h=h_ref,
        options=TIGHT,
        body_options=TIGHT_BODY,
        snap_every=every,
        comm=comm,
    )
    out["h_body"] = []
    for h in hs:
        run = simulate("bar_noex", round(duration / h), h=h, snap_every=round(COMPARE_EVERY / h),
                       comm=comm)  # fmt: skip
        out["h_body"].append(
            {"h": h, "t_tot_ms": run["t_tot_ms"], "newton_its": run["newton_its"],
             "error_ref": _err(run["snaps"], ref0["snaps"])}
        )  # fmt: skip
    out["h"] = []
    for h in hs:
        run = simulate("bar", round(duration / h), h=h, snap_every=round(COMPARE_EVERY / h),
                       comm=comm)  # fmt: skip
        out["h"].append(
            {
                "h": h,
                "t_tot_ms": run["t_tot_ms"],
                "t_interp_ms": run["t_interp_ms"],
                "newton_its": run["newton_its"],
                "error_ref": _err(run["snaps"], ref["snaps"]),
                "ms_per_simulated_s": run["t_tot_ms"] / h,
            }
        )
    h = 0.005
    n = round(duration / h)
    e = round(COMPARE_EVERY / h)
    tight = simulate("bar", n, h=h, options=TIGHT, body_options=TIGHT_BODY, snap_every=e, comm=comm)
    out["tol"] = []
    for tol in tols:
        run = simulate("bar", n, h=h, options={"snes_rtol": tol}, snap_every=e, comm=comm,
                       body_options=TIGHT_BODY)  # fmt: skip
        out["tol"].append(
            {
                "snes_rtol": tol,
                "t_tot_ms": run["t_tot_ms"],
                "newton_its": run["newton_its"],
                "error_solver": _err(run["snaps"], tight["snaps"]),
                "error_ref": _err(run["snaps"], ref["snaps"]),
            }
        )
    out["vtol"] = []
    for vtol in vtols:
        run = simulate("bar", n, h=h, snap_every=e, comm=comm,
                       body_options={"velocity_tol": vtol})  # fmt: skip
        out["vtol"].append(
            {
                "velocity_tol": vtol,
                "t_tot_ms": run["t_tot_ms"],
                "t_tot_mean_ms": run["t_tot_mean_ms"],
                "newton_its": run["newton_its"],
                "jacobians": statistics.fmean(r.jacobians for r in run["records"][2:]),
                "error_solver": _err(run["snaps"], tight["snaps"]),
                "error_ref": _err(run["snaps"], ref["snaps"]),
            }
        )
    out["refresh"] = []
    for ratio in (None, 0.1, 0.3, 0.5, 0.8):
        run = simulate("bar", n, h=h, snap_every=e, comm=comm,
                       body_options={"refresh_ratio": ratio})  # fmt: skip
        out["refresh"].append(
            {
                "refresh_ratio": ratio,
                "velocity_tol": 1e-5,
                "t_tot_ms": run["t_tot_ms"],
                "newton_its": run["newton_its"],
                "jacobians": statistics.fmean(r.jacobians for r in run["records"][2:]),
                "error_solver": _err(run["snaps"], tight["snaps"]),
                "error_ref": _err(run["snaps"], ref["snaps"]),
            }
        )
    out["ref_snaps"] = ref["snaps"]
    out["tight_snaps"] = tight["snaps"]
    return out


# ---------------------------------------------------------------------------------------
# processes
# ---------------------------------------------------------------------------------------
def _mpiexec() -> str:
    here = Path(sys.executable).parent / "mpiexec"
    return str(here) if here.exists() else (shutil.which("mpiexec") or "mpiexec")


def run_ranks(
    name: str,
    ranks: int,
    steps: int,
    *,
    warmup: int = 2,
    options: dict | None = None,
    body_options: dict | None = None,
    timeout: float = 600,
) -> dict:
    """Run a scene in a fresh ``mpiexec -n ranks`` process; its row and final positions."""
    with tempfile.TemporaryDirectory() as tmp:
        npz = os.path.join(tmp, "x.npz")
        cmd = [_mpiexec(), "-n", str(ranks), sys.executable, "-m", "fem_lb.bench.step", "--worker",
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


def _worker(name: str, steps: int, warmup: int, npz: str, options, body_options) -> None:
    from mpi4py import MPI

    comm = MPI.COMM_WORLD
    run = simulate(name, steps, warmup=warmup, comm=comm, options=options or None,
                   body_options=body_options or None)  # fmt: skip
    sim = run["sim"]
    timed = run["records"][warmup:]
    if comm.rank == 0:
        np.savez(npz, x=sim.positions())
        row = _row(name, name, run)
        row.update(
            t_body_ms=statistics.median(r.t_tot_ms - r.t_interp_ms for r in timed),
            jacobians=statistics.fmean(r.jacobians for r in timed),
            setup_s=run["setup_s"],
        )
        print(json.dumps(row), flush=True)


# ---------------------------------------------------------------------------------------
# all rows
# ---------------------------------------------------------------------------------------
#: "loose" solver setting of the second fem-lb rows (the defaults are SoftBody's: increment
#: test 1e-5 body lengths per second, refresh ratio 0.5): a ten times looser increment test
TUNED = {"body_options": {"velocity_tol": 1e-4}}


def _e(run: dict, ref: dict | None) -> float | None:
    if ref is None:
        return None
    k = min(len(run["snaps"]), len(ref["snaps"]))
    return _err(run["snaps"][:k], ref["snaps"][:k])


def step_rows(*, quick: bool = False, repeat: int | None = None) -> dict[str, Any]:
    """All benchmark rows (serial in this process; 2 processes through ``mpiexec``).

    Args:
        quick: Shorter runs, no 50k-DOF scaling, a shorter speed-vs-error trajectory.
        repeat: Steps of the Table 1 bar rows (default 200; a third for the larger bodies).
    """
    from mpi4py import MPI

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
    n_bar = max(n, round(duration / 0.005))
    runs = {
        "fem-lb": simulate("bar", n_bar, snap_every=every, comm=comm),
        "fem-lb, loose": simulate("bar", n_bar, snap_every=every, comm=comm, **TUNED),
        "naive DOLFINx": simulate("bar", n_bar, body_options=NAIVE, snap_every=every, comm=comm),
    }
    for label, run in runs.items():
        rows.append(
            _row("bar", f"Bar (cuboid ex.), {label}", run, error_ref=_e(run, ref),
                 error_solver=_e(run, tight), error_naive=_e(run, runs["naive DOLFINx"]))
        )  # fmt: skip
    # ~4k DOFs
    e4 = max(1, n_big // 5)
    runs4 = {
        "fem-lb": simulate("bar4k", n_big, snap_every=e4, comm=comm),
        "fem-lb, loose": simulate("bar4k", n_big, snap_every=e4, comm=comm, **TUNED),
        "naive DOLFINx": simulate("bar4k", n_big, body_options=NAIVE, snap_every=e4, comm=comm),
    }
    for label, run in runs4.items():
        rows.append(
            _row("bar4k", f"Bar, 4k DOFs, {label}", run,
                 error_naive=_e(run, runs4["naive DOLFINx"]))
        )  # fmt: skip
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
        for key, label, steps, kw in (
            ("bar50k_linear", "Bar, 51k DOFs, linear material", 20, {}),
            ("bar50k", "Bar, 51k DOFs, stable neo-Hookean", 6, {}),
        ):
            s1 = run_ranks(key, 1, steps + 1, warmup=1, **kw)
            s2 = run_ranks(key, 2, steps + 1, warmup=1, **kw)
            e = float(np.abs(s1["positions"] - s2["positions"]).max()) / SIZE
            scaling.append(
                {
                    "scene": label,
                    "dofs": s1["dofs"],
                    "steps": steps,
                    "t_tot_ms": [s1["t_tot_ms"], s2["t_tot_ms"]],
                    "t_body_ms": [s1["t_body_ms"], s2["t_body_ms"]],
                    "t_interp_ms": [s1["t_interp_ms"], s2["t_interp_ms"]],
                    "jacobians": [s1["jacobians"], s2["jacobians"]],
                    "setup_s": [s1["setup_s"], s2["setup_s"]],
                    "speedup": s1["t_tot_ms"] / s2["t_tot_ms"],
                    "error_mpi": e,
                }
            )
            for s, r in ((s1, 1), (s2, 2)):
                rows.append({**_strip(s), "scene": f"{label}, {r} process{'es' * (r > 1)}",
                             "error_mpi": e})  # fmt: skip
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


def _strip(row: dict) -> dict:
    return {k: v for k, v in row.items() if k != "positions"}


if __name__ == "__main__":
    import argparse

    import fem_lb  # noqa: F401

    p = argparse.ArgumentParser(description="fem_lb.bench.step worker")
    p.add_argument("--worker", required=True, choices=sorted(SCENES))
    p.add_argument("--steps", type=int, default=20)
    p.add_argument("--warmup", type=int, default=2)
    p.add_argument("--npz", required=True)
    p.add_argument("--options", default="{}", help="SNES options (JSON)")
    p.add_argument("--body-options", default="{}", help="SoftBody keywords (JSON)")
    a = p.parse_args()
    _worker(a.worker, a.steps, a.warmup, a.npz, json.loads(a.options), json.loads(a.body_options))
