"""Free bodies guided by examples: the paper's rest-frame control against the Green-strain one.

Run: ``.venv/bin/python bench/free_body.py [--quick]``. Writes the ``free_body`` section of
BENCHMARKS.md and bench/free_body.json. The gallery's creatures (``fig01_gorilla``,
``fig15_armadillo``) at reduced resolution (h = 0.12), released (no prescribed vertex, no
gravity, no ground), run with either control strain: the best-fit rotation of the body,
its angular momentum, its centre of mass and the CPU time per step; then the scenes as
shipped (free, falling to a slippery ground). docs/design/control.md explains the forms.
"""

import copy
import os
import statistics
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
from mpi4py import MPI

import fem_lb  # noqa: F401  (dolfinx_solver first; one BLAS thread)
from fem_lb.bench.common import Report, markdown_table
from fem_lb.geometry import tet_mass
from fem_lb.scene import parse_scene
from fem_lb.simulation import Simulation

SCENES = Path(__file__).resolve().parents[1] / "scenes"
#: scene -> steps (``--quick``: half)
RUNS = {"fig01_gorilla": 60, "fig15_armadillo": 100}
COARSE_H = 0.12


def _document(name: str, steps: int, released: bool) -> dict:
    data = tomllib.loads((SCENES / f"{name}.toml").read_text())
    for src in (data["object"], *data.get("examples", [])):
        src.setdefault("params", {})["h"] = max(COARSE_H, src["params"].get("h", 0.0))
    data["time"] = {"h": data.get("time", {}).get("h", 0.005), "steps": steps}
    data["output"] = {"vtx": False, "png": False, "csv": False}
    if released:
        for key in ("dirichlet", "gravity", "ground", "forces"):
            data.pop(key, None)
    return copy.deepcopy(data)


def _rotation(rest: np.ndarray, x: np.ndarray, m: np.ndarray) -> float:
    """Angle (degrees) of the mass-weighted best-fit rotation from ``rest`` to ``x``."""
    a = ((x - m @ x / m.sum()) * m[:, None]).T @ (rest - m @ rest / m.sum())
    u, _, vt = np.linalg.svd(a)
    r = (u * np.array([1.0, 1.0, np.sign(np.linalg.det(u @ vt))])) @ vt
    return float(np.degrees(np.arccos(np.clip(0.5 * (np.trace(r) - 1.0), -1.0, 1.0))))


def run(name: str, steps: int, released: bool, strain: str) -> dict:
    """One run; the rotation, momenta and CPU time per step."""
    path = SCENES / f"{name}.toml"
    sim = Simulation(parse_scene(_document(name, steps, released), path), MPI.COMM_SELF,
                     cache_dir=False, progress=False)  # fmt: skip
    sim.body.add_control(sim.scene.shape_space.alpha, strain=strain)
    rest = sim.points
    mass = sim.scene.material.rho * tet_mass(rest, sim.tets)
    m = np.asarray(mass.sum(axis=1)).ravel()
    c0 = m @ sim.positions() / m.sum()
    cpu = []
    for _ in range(steps):
        t0 = time.process_time()
        sim.step()
        cpu.append(time.process_time() - t0)
    x, v = sim.positions(), sim.body.velocity()
    c = m @ x / m.sum()
    mv = mass @ v
    ang = np.cross(x - c, mv).sum(axis=0)
    scale = float(np.sum(np.linalg.norm(x - c, axis=1) * np.linalg.norm(mv, axis=1)))
    return {
        "scene": name, "released": released, "strain": strain,
        "green": bool(sim.body.potential.green_control), "steps": steps, "t": sim.t,
        "vertices": len(rest), "rotation_deg": _rotation(rest, x, m),
        "angular_momentum": float(np.linalg.norm(ang)),
        "angular_momentum_rel": float(np.linalg.norm(ang)) / max(scale, 1e-300),
        "com_drift_xy": float(np.linalg.norm((c - c0)[:2])), "com_drop": float(c0[2] - c[2]),
        "cpu_mean_ms": 1e3 * statistics.fmean(cpu), "cpu_median_ms": 1e3 * statistics.median(cpu),
        "newton_mean": statistics.fmean(r.newton_its for r in sim.records),
        "load": os.getloadavg()[0],
    }  # fmt: skip


def rows(quick: bool) -> list[dict]:
    out = []
    for name, steps in RUNS.items():
        n = steps // 2 if quick else steps
        for strain in ("linear", "auto"):
            out.append(run(name, n, True, strain))
        out.append(run(name, 2 * n, False, "auto"))
    return out


def table(res: list[dict]) -> str:
    cells = []
    for r in res:
        cells.append([
            r["scene"], "released, no gravity" if r["released"] else "as shipped (falls)",
            "Green" if r["green"] else "linear (paper)", f"{r['t']:.2f}",
            f"{r['rotation_deg']:.2f}", f"{r['angular_momentum']:.3g}",
            f"{r['angular_momentum_rel']:.2g}", f"{r['com_drift_xy']:.1e}",
            f"{r['cpu_mean_ms']:.0f} / {r['cpu_median_ms']:.0f}", f"{r['newton_mean']:.1f}",
            f"{r['load']:.1f}",
        ])  # fmt: skip
    head = ["scene", "run", "control", "t (s)", "rotation (deg)", "abs L (kg m^2/s)",
            "L / scale", "com drift xy (m)", "CPU/step mean / median (ms)", "Newton",
            "load"]  # fmt: skip
    text = markdown_table(head, cells, "lllrrrrrrrr")
    ratios = []
    for name in RUNS:
        lin, grn = (next(r for r in res if r["scene"] == name and r["released"]
                         and r["strain"] == s) for s in ("linear", "auto"))  # fmt: skip
        mean = grn["cpu_mean_ms"] / lin["cpu_mean_ms"]
        median = grn["cpu_median_ms"] / lin["cpu_median_ms"]
        ratios.append(f"{name}: Green / linear CPU per step {mean:.2f} (mean), {median:.2f} "
                      "(median)")  # fmt: skip
    return text + "\n\n" + "; ".join(ratios) + "."


def main(argv=None) -> int:
    rep = Report(__file__, argv, description=__doc__, quick="half the steps")
    t0 = time.perf_counter()
    res = rows(rep.quick)
    rep.save({"rows": res})
    head = rep.header("Free bodies: rest-frame against Green-strain control",
                      f", {time.perf_counter() - t0:.0f} s")  # fmt: skip
    body = f"""{head}
One process. The creatures at reduced resolution (h = {COARSE_H}); "released": the scene's
clamp, gravity and ground removed, so only the example control and the body act and any
rotation or angular momentum comes from them (or Backward Euler's drift); the best-fit
rotation is the mass-weighted Kabsch fit of the rest shape; L is about the centre of mass,
its scale sum |x - c| |M v|. CPU times are process times (ratios inside one run count; the
load is the 1-minute load average at the end of each run).

{table(res)}
"""
    rep.write_section(body)
    print(table(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
