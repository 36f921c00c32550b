"""One simulation step (example interpolation + body step): paper Table 1, speed vs error,
strong scaling.

Run: ``.venv/bin/python bench/step.py [--quick] [--repeat N]`` (about 3 minutes on 2 cores;
``--quick`` about 40 s). Writes the ``step`` section of BENCHMARKS.md, bench/step_speed_error.png,
bench/step_scaling.png and bench/step.json. (``fem-lb bench step --json PATH`` gives the same
numbers as JSON.) The scenes and the error definitions are in ``fem_lb/bench/step.py``.
"""

import argparse
import json
import os
import sys

import fem_lb  # noqa: F401  (dolfinx_solver first; one BLAS thread)
from fem_lb.bench.common import machine, write_section
from fem_lb.bench.step import BASELINE, PAPER, TARGETS, TUNED, step_rows

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_speed_error(res, path):
    plt = _plt()
    se = res["speed_error"]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5), dpi=110)
    ax = axes[0]
    hs = se["h"]
    ax.loglog([r["ms_per_simulated_s"] / 1e3 for r in hs], [r["error_ref"] for r in hs], "o-",
              lw=2, label="time step h (default solver)")  # fmt: skip
    for r in hs:
        ax.annotate(f"h={r['h']:g}", (r["ms_per_simulated_s"] / 1e3, r["error_ref"]), fontsize=8)
    hb = se["h_body"]
    ax.loglog([r["t_tot_ms"] / r["h"] / 1e3 for r in hb], [r["error_ref"] for r in hb], "s--",
              label="the body alone (no example), own reference")  # fmt: skip
    ax.set_xlabel("seconds of computation per simulated second")
    ax.set_ylabel("trajectory error / body size")
    ax.set_title(f"Table 1 bar, {se['duration']:g} s, vs h/8 = {se['h_ref']:g} reference")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    ax = axes[1]
    vt = se["vtol"]
    ax.loglog([r["t_tot_ms"] for r in vt], [max(r["error_solver"], 1e-16) for r in vt], "o-",
              lw=2, label="velocity_tol (default 1e-5): error vs tight solve")  # fmt: skip
    for r in vt:
        ax.annotate(f"{r['velocity_tol']:g}", (r["t_tot_ms"], max(r["error_solver"], 1e-16)),
                    fontsize=8)  # fmt: skip
    tol = se["tol"]
    ax.loglog([r["t_tot_ms"] for r in tol], [max(r["error_solver"], 1e-16) for r in tol], "s-",
              label="SNES rtol alone (no increment test)")  # fmt: skip
    for r in tol:
        ax.annotate(f"{r['snes_rtol']:g}", (r["t_tot_ms"], max(r["error_solver"], 1e-16)),
                    fontsize=8)  # fmt: skip
    ref = se["refresh"]
    ax.loglog([r["t_tot_ms"] for r in ref], [max(r["error_solver"], 1e-16) for r in ref], "^--",
              label="Jacobian refresh ratio (velocity_tol 1e-5)")  # fmt: skip
    for r in ref:
        lab = "full" if r["refresh_ratio"] is None else f"{r['refresh_ratio']:g}"
        ax.annotate(lab, (r["t_tot_ms"], max(r["error_solver"], 1e-16)), fontsize=8)
    h005 = next(r for r in hs if r["h"] == 0.005)
    ax.axhline(h005["error_ref"], color="gray", ls=":", label="time-discretisation error, h=0.005")
    ax.set_xlabel("ms per step (median), h = 0.005")
    ax.set_ylabel("trajectory error / body size")
    ax.set_title("Solver tolerance and Jacobian reuse")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def plot_scaling(res, path):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4.5), dpi=110)
    items = list(res["scaling"])
    m = res["mpi"]
    items.insert(0, {"scene": "Table 1 bar (945 DOFs)", "t_tot_ms": m["t_tot_ms"],
                     "t_interp_ms": None})  # fmt: skip
    labels, s_tot = [], []
    for it in items:
        labels.append(it["scene"].replace(", ", "\n", 1))
        s_tot.append(it["t_tot_ms"][0] / it["t_tot_ms"][1])
    x = range(len(items))
    ax.bar(x, s_tot, color="tab:blue", label="speed-up of t_tot, 2 processes vs 1")
    ax.axhline(TARGETS["speedup_2"], color="gray", ls=":", label=f"target {TARGETS['speedup_2']}")
    ax.axhline(1.0, color="k", lw=0.5)
    for i, s in enumerate(s_tot):
        ax.annotate(f"{s:.2f}x", (i, s), ha="center", va="bottom", fontsize=9)
    ax.set_xticks(list(x), labels, fontsize=8)
    ax.set_ylabel("speed-up")
    ax.set_title("Strong scaling on 2 shared cores (mpiexec -n 2)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _met(ok):
    return "**met**" if ok else "**missed**"


def _fmt(x, f="{:.1e}"):
    return "" if x is None else f.format(x)


def tables(res):
    rows = res["rows"]
    by = {r["scene"]: r for r in rows}
    bar = by["Bar (cuboid ex.), fem-lb"]
    bar_t = by["Bar (cuboid ex.), fem-lb, loose"]
    cyl = by["Cylinder, 8k DOFs (Armadillo size), fem-lb"]
    cyl_t = by["Cylinder, 8k DOFs (Armadillo size), fem-lb, loose"]
    b4 = by["Bar, 4k DOFs, fem-lb"]
    b4_t = by["Bar, 4k DOFs, fem-lb, loose"]
    out = []
    out.append("| target | fem-lb | error | paper | met? |\n|---|---:|---|---:|---|")
    tb = TARGETS["bar_t_tot_ms"]
    out.append(
        f"| Table 1 bar (cuboid ex.), {bar['dofs']} DOFs, {bar['surface_vertices']} vertices, "
        f"m = {bar['eigen']}: t_tot <= {tb} ms | {bar['t_tot_ms']:.2f} ms (default), "
        f"{bar_t['t_tot_ms']:.2f} ms (loose) | vs reference {_fmt(bar['error_ref'])} / "
        f"{_fmt(bar_t['error_ref'])}; solver {_fmt(bar['error_solver'])} / "
        f"{_fmt(bar_t['error_solver'])} | 55.5 ms | default {_met(bar['t_tot_ms'] <= tb)}, "
        f"loose {_met(bar_t['t_tot_ms'] <= tb)} |"
    )
    tc = TARGETS["cylinder8k_t_tot_ms"]
    out.append(
        f"| {cyl['dofs']}-DOF body, {cyl['surface_vertices']} vertices, m = {cyl['eigen']} "
        f"(Armadillo size): t_tot <= {tc} ms | {cyl['t_tot_ms']:.1f} ms (default), "
        f"{cyl_t['t_tot_ms']:.1f} ms (loose) | vs reference {_fmt(cyl['error_ref'])} / "
        f"{_fmt(cyl_t['error_ref'])}; solver {_fmt(cyl['error_solver'])} / "
        f"{_fmt(cyl_t['error_solver'])} | 396.5 ms | default {_met(cyl['t_tot_ms'] <= tc)}, "
        f"loose {_met(cyl_t['t_tot_ms'] <= tc)} |"
    )
    nb = by["Bar (cuboid ex.), naive DOLFINx"]
    n4 = by["Bar, 4k DOFs, naive DOLFINx"]
    out.append(
        f"| beat the naive baseline, {bar['dofs']} DOFs (given: 10 ms at 924; this run's naive "
        f"{nb['t_tot_ms']:.1f} ms) | {bar['t_tot_ms']:.2f} / {bar_t['t_tot_ms']:.2f} ms | "
        f"vs naive {_fmt(bar['error_naive'])} | | {_met(bar['t_tot_ms'] < BASELINE[924])} |"
    )
    out.append(
        f"| beat the naive baseline, {b4['dofs']} DOFs (given: 59 ms at 3990; this run's naive "
        f"{n4['t_tot_ms']:.1f} ms) | {b4['t_tot_ms']:.1f} / {b4_t['t_tot_ms']:.1f} ms | "
        f"vs naive {_fmt(b4['error_naive'])} | | {_met(b4['t_tot_ms'] < BASELINE[3990])} |"
    )
    for s in res["scaling"]:
        out.append(
            f"| strong scaling, {s['scene']} ({s['dofs']} DOFs): 2 processes >= "
            f"{TARGETS['speedup_2']}x | {s['speedup']:.2f}x ({s['t_tot_ms'][0]:.0f} -> "
            f"{s['t_tot_ms'][1]:.0f} ms) | 2 vs 1 process {_fmt(s['error_mpi'])} | | "
            f"{_met(s['speedup'] >= TARGETS['speedup_2'])} |"
        )
    m = res["mpi"]
    out.append(
        f"| MPI = serial after {m['steps']} steps (Table 1 bar): <= 1e-6 x size | "
        f"{m['error_mpi']:.1e} x size | | | {_met(m['error_mpi'] <= 1e-6)} |"
    )
    out.append("")
    out.append(
        "All rows (t_* are medians over the steps after 2 warm-up steps, ms; errors are "
        "max-vertex distances / body size; blank: not measured for that row):\n"
    )
    out.append(
        "| scene | ranks | DOFs | surface vertices | eigen | steps | t_interp_ms | t_tot_ms | "
        "mean t_tot | newton_its | error_ref | error_solver | error_naive | error_mpi |\n"
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"
    )
    for r in rows:
        out.append(
            f"| {r['scene']} | {r.get('ranks', 1)} | {r['dofs']} | {r['surface_vertices']} | "
            f"{r['eigen']} | {r['steps']} | {r['t_interp_ms']:.2f} | {r['t_tot_ms']:.2f} | "
            f"{r['t_tot_mean_ms']:.2f} | {r['newton_its']:.2f} | {_fmt(r.get('error_ref'))} | "
            f"{_fmt(r.get('error_solver'))} | {_fmt(r.get('error_naive'))} | "
            f"{_fmt(r.get('error_mpi'))} |"
        )
    out.append(
        f"\nPaper Table 1 (one core of an Intel Core i5 2.8 GHz): bar {PAPER['bar']['dofs']} DOFs, "
        f"t_interp {PAPER['bar']['t_interp_ms']} ms, t_tot {PAPER['bar']['t_tot_ms']} ms; "
        f"Armadillo {PAPER['armadillo']['dofs']} DOFs, t_interp "
        f"{PAPER['armadillo']['t_interp_ms']} ms, t_tot {PAPER['armadillo']['t_tot_ms']} ms.\n"
    )
    se = res["speed_error"]
    out.append(
        f"Speed vs error, Table 1 bar over {se['duration']:g} s against a reference with "
        f"h = {se['h_ref']:g} and SNES rtol 1e-11 (error: max over the times 0.02, 0.04, ...):\n"
    )
    out.append(
        "| h | ms per step | s per simulated s | Newton its | error vs reference | "
        "body alone: ms per step | body alone: error |\n"
        "|---:|---:|---:|---:|---:|---:|---:|"
    )
    for r, b in zip(se["h"], se["h_body"], strict=True):
        out.append(
            f"| {r['h']:g} | {r['t_tot_ms']:.2f} | {r['ms_per_simulated_s'] / 1e3:.2f} | "
            f"{r['newton_its']:.2f} | {r['error_ref']:.2e} | {b['t_tot_ms']:.2f} | "
            f"{b['error_ref']:.2e} |"
        )
    out.append(
        "\nThe body alone converges at first order (backward Euler); with the example the "
        "error is dominated by the fast twist oscillation the control excites, which backward "
        "Euler damps the more the larger h (the reference keeps it), and by the explicit "
        "target (computed from the state at the start of each step)."
    )
    out.append(
        "\nSolver settings at h = 0.005 (error_solver: against the same h with rtol 1e-11 and "
        "no increment test; the defaults are velocity_tol 1e-5, rtol 1e-8, refresh 0.5):\n"
    )
    out.append(
        "| velocity_tol (1/s) | SNES rtol | Jacobian refresh ratio | ms per step | Newton its | "
        "Jacobians per step | error_solver | error vs reference |\n"
        "|---:|---:|---:|---:|---:|---:|---:|---:|"
    )
    for r in se["vtol"]:
        out.append(
            f"| {r['velocity_tol']:g} | 1e-8 | 0.5 | {r['t_tot_ms']:.2f} | {r['newton_its']:.2f} | "
            f"{r['jacobians']:.2f} | {r['error_solver']:.1e} | {r['error_ref']:.2e} |"
        )
    for r in se["tol"]:
        out.append(
            f"| none | {r['snes_rtol']:g} | 0.5 | {r['t_tot_ms']:.2f} | {r['newton_its']:.2f} | | "
            f"{r['error_solver']:.1e} | {r['error_ref']:.2e} |"
        )
    for r in se["refresh"]:
        ratio = "full Newton" if r["refresh_ratio"] is None else f"{r['refresh_ratio']:g}"
        out.append(
            f"| {r['velocity_tol']:g} | 1e-8 | {ratio} | {r['t_tot_ms']:.2f} | "
            f"{r['newton_its']:.2f} | {r['jacobians']:.2f} | {r['error_solver']:.1e} | "
            f"{r['error_ref']:.2e} |"
        )
    if res["scaling"]:
        out.append("\nStrong scaling (fresh `mpiexec -n 1` / `-n 2` processes, medians):\n")
        out.append(
            "| scene | DOFs | steps | t_tot 1 / 2 (ms) | body 1 / 2 (ms) | t_interp 1 / 2 (ms) | "
            "Jacobians per step 1 / 2 | set-up 1 / 2 (s) | speed-up | error 2 vs 1 |\n"
            "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"
        )
        for s in res["scaling"]:
            out.append(
                f"| {s['scene']} | {s['dofs']} | {s['steps']} | {s['t_tot_ms'][0]:.1f} / "
                f"{s['t_tot_ms'][1]:.1f} | {s['t_body_ms'][0]:.1f} / {s['t_body_ms'][1]:.1f} | "
                f"{s['t_interp_ms'][0]:.2f} / {s['t_interp_ms'][1]:.2f} | "
                f"{s['jacobians'][0]:.2f} / {s['jacobians'][1]:.2f} | "
                f"{s['setup_s'][0]:.1f} / {s['setup_s'][1]:.1f} | {s['speedup']:.2f}x | "
                f"{s['error_mpi']:.1e} |"
            )
    return "\n".join(out)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--quick", action="store_true", help="short runs, no 50k-DOF scaling")
    p.add_argument("--repeat", type=int, default=None, help="steps of the Table 1 rows")
    args = p.parse_args(argv)
    res = step_rows(quick=args.quick, repeat=args.repeat)
    info = machine()
    res["machine"] = info
    with open(os.path.join(HERE, "step.json"), "w") as f:
        json.dump(res, f, indent=1)
    plot_speed_error(res, os.path.join(HERE, "step_speed_error.png"))
    plot_scaling(res, os.path.join(HERE, "step_scaling.png"))
    cmd = "python bench/step.py" + (" --quick" if args.quick else "")
    if args.repeat is not None:
        cmd += f" --repeat {args.repeat}"
    tuned = f"velocity_tol = {TUNED['body_options']['velocity_tol']:g}"
    body = f"""## One simulation step: interpolation + body (`bench/step.py`)

Machine: {info["cpu"]}, {info["cores"]} cores (shared with other jobs while measured),
Python {info["python"]}, DOLFINx {info["dolfinx"]}, PETSc {info["petsc"]}; {info["date"]}.
Command: `{cmd}` (or `fem-lb bench step --json PATH`), {res["seconds"]:.0f} s. One process
unless stated; one BLAS thread per process. Times are medians over the steps of one run
(ratios inside one run are meaningful; absolute numbers move with the machine's load).

What is timed: `Simulation.step` as `fem-lb run` calls it: t_interp = the
`ExampleInterpolator.step` (coefficients, alignment, weights, target, surface displacement);
t_tot = the whole step (surface sampling, interpolation, kernel transfer, target, backward-Euler
SNES step of the stable neo-Hookean body, triggers). Scenes: bars clamped at x = 0 under gravity
with one example at another resolution, h = 0.005 s (`fem_lb/bench/step.py`). "fem-lb" uses the
SoftBody defaults (Newton increment test velocity_tol = 1e-5 body lengths per second, SNES rtol
1e-8, Jacobian refresh ratio 0.5, extrapolated predictor); "loose" uses {tuned} (its error
against the tight solve is in error_solver); "naive DOLFINx" assembles the whole residual and
Jacobian with DOLFINx every Newton iteration (full Newton, rtol 1e-8 alone). t_tot is the
median step; "mean t_tot" includes the steps that refresh the Jacobian (the amortised cost).

Errors (max-vertex distance / body size 4 m): error_ref against a reference run with h/8 and
SNES rtol 1e-11 (no increment test; max over the times 0.02 s, 0.04 s, ...); error_solver
against the same h with rtol 1e-11; error_naive against the naive run;
error_mpi 2 processes against 1.

![speed vs error](bench/step_speed_error.png)
![strong scaling](bench/step_scaling.png)

{tables(res)}
"""
    write_section(os.path.join(ROOT, "BENCHMARKS.md"), "step", body)
    print(tables(res))


if __name__ == "__main__":
    sys.exit(main())
