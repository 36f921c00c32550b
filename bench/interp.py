"""Example interpolation per time step: paper Tables 1-3 and speed vs error.

Run: ``.venv/bin/python bench/interp.py [--quick] [--repeat N]``.
Writes the ``interp`` section of BENCHMARKS.md, bench/interp_scaling.png,
bench/interp_speed_error.png and bench/interp.json. (``fem-lb bench interp --json PATH``
gives the same numbers as JSON.)
"""

import argparse
import json
import os
import sys

import fem_lb  # noqa: F401  (dolfinx_solver first; one BLAS thread)
from fem_lb.bench.common import machine, write_section
from fem_lb.bench.interp import PAPER, TARGETS, interp_rows

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_scaling(res, path):
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5), dpi=110)
    ks = sorted(int(k) for k in res["by_examples"])
    ax = axes[0]
    ax.plot(ks, [res["by_examples"][str(k)] for k in ks], "o-", lw=2, label="fem-lb")
    ax.plot(ks, [PAPER["by_examples"][k] for k in ks], "s--", label="paper (Table 2)")
    ax.set_xlabel("number of examples k")
    ax.set_ylabel("ms per iteration")
    ax.set_yscale("log")
    ax.set_title(f"Table 2: {res['bar']['n_vertices']}-vertex bar, m = 14")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    ax = axes[1]
    ns = sorted(int(n) for n in res["by_vertices"])
    ax.loglog(
        [res["by_vertices_n"][str(n)] for n in ns],
        [res["by_vertices"][str(n)] for n in ns],
        "o-",
        lw=2,
        label="fem-lb",
    )
    ax.loglog(
        list(PAPER["by_vertices"]),
        list(PAPER["by_vertices"].values()),
        "s--",
        label="paper (Table 3)",
    )
    ax.axhline(TARGETS["ms_per_iteration_10000"], color="gray", ls=":", label="target at 10k")
    ax.set_xlabel("vertices of the object's mesh")
    ax.set_ylabel("ms per iteration")
    ax.set_title("Table 3: k = 3, m = 14")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def plot_speed_error(res, path):
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5), dpi=110)
    ax = axes[0]
    rows = res["by_iterations"]
    for label, key in (("Gauss-Newton", "gn"), ("quasi-Newton", "qn")):
        ax.loglog(
            [r[key]["ms"] for r in rows],
            [max(r[key]["energy_rel_error"], 1e-16) for r in rows],
            "o-",
            label=f"{label}: energy error",
        )
        ax.loglog(
            [r[key]["ms"] for r in rows],
            [max(r[key]["target_rel_error"], 1e-16) for r in rows],
            "s--",
            label=f"{label}: target error",
        )
    for r in rows[::3]:
        ax.annotate(
            str(r["iterations"]),
            (r["gn"]["ms"], max(r["gn"]["energy_rel_error"], 1e-16)),
            fontsize=7,
        )
    ax.set_xlabel("ms per target solve (1..10 iterations, cold start from c)")
    ax.set_ylabel("relative error")
    ax.set_title("Error vs iterations (Table 1 scene)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    ax = axes[1]
    if res["by_m"]:
        ms = [r["m"] for r in res["by_m"]]
        ax.semilogy(
            ms,
            [r["reconstruction_error"] for r in res["by_m"]],
            "o-",
            label="reconstruction error of the examples",
        )
        ax.semilogy(
            ms,
            [r["target_rel_error_max"] for r in res["by_m"]],
            "s--",
            label="target error (max over the trajectory)",
        )
        ax2 = ax.twinx()
        ax2.plot(ms, [r["t_interp_ms"] for r in res["by_m"]], "k^:", label="ms per step")
        ax2.set_ylabel("ms per step (median)")
        ax2.legend(loc="center right", fontsize=7)
    ax.set_xlabel("number of eigenfunctions m")
    ax.set_ylabel("relative error")
    ax.set_title("Error and time vs m (Table 1 scene)")
    ax.grid(True, which="both", alpha=0.3)
    if res["by_m"]:
        ax.legend(loc="upper right", fontsize=7)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _met(ok):
    return "**met**" if ok else "**missed**"


def tables(res):
    bar = res["bar"]
    k1, k12 = res["by_examples"]["1"], res["by_examples"]["12"]
    n10 = res["by_vertices"].get("10000")
    lines = [
        "| | fem-lb | error | paper | target |",
        "|---|---:|---|---:|---|",
        f"| Table 1, bar (cuboid ex.), t_interp per step | {bar['t_interp_ms']:.2f} ms "
        f"(CPU {bar['t_interp_cpu_ms']:.2f}, p90 {bar['t_interp_ms_p90']:.2f}) | "
        f"target {bar['target_rel_error_max']:.1e} max / "
        f"{bar['target_rel_error_median']:.1e} median, energy {bar['energy_rel_error_max']:.1e} "
        f"| {PAPER['bar_t_interp_ms']} ms | <= {TARGETS['bar_t_interp_ms']} ms: "
        f"{_met(bar['t_interp_ms'] <= TARGETS['bar_t_interp_ms'])} |",
        f"| Table 2, 12 examples / 1 example (per iteration) | {k12 / k1:.2f} "
        f"({k12:.3f} / {k1:.3f} ms) | energy excess left after 5 it. "
        f"{res['by_examples_error']['12']:.1e} / {res['by_examples_error']['1']:.1e} | "
        f"{85.1 / 8.5:.1f} | <= "
        f"{TARGETS['examples_ratio_12_1']}: {_met(k12 / k1 <= TARGETS['examples_ratio_12_1'])} |",
    ]
    if n10 is not None:
        lines.append(
            f"| Table 3, ms per iteration at {res['by_vertices_n']['10000']} vertices | "
            f"{n10:.2f} ms (quasi-Newton {res['by_vertices_qn']['10000']:.2f} ms) | energy "
            f"excess left after 5 it. {res['by_vertices_error']['10000']:.1e} | 297.0 ms "
            f"| <= {TARGETS['ms_per_iteration_10000']} ms: "
            f"{_met(n10 <= TARGETS['ms_per_iteration_10000'])} |"
        )
    out = ["\n".join(lines), ""]
    gn, lin = bar["gauss_newton"], bar["linear"]
    out.append(
        "Table 1 scene in detail (683 vertices, m = 14, k = 3 examples on bars of "
        f"{', '.join(map(str, bar['example_vertices']))} vertices, {bar['steps']} steps x "
        f"{bar['repeat']} passes):\n\n"
        "| variant | ms per step (median) | iterations (mean / max) | target error (max) | "
        "energy error (max) | final energy |\n|---|---:|---:|---:|---:|---:|\n"
        f"| quasi-Newton (default) | {bar['t_interp_ms']:.3f} | {bar['iterations_mean']:.2f} / "
        f"{bar['iterations_max']} | {bar['target_rel_error_max']:.1e} | "
        f"{bar['energy_rel_error_max']:.1e} | {bar['final_energy']:.6g} |\n"
        f"| Gauss-Newton | {gn['t_interp_ms']:.3f} | {gn['iterations_mean']:.2f} | "
        f"{gn['target_rel_error_max']:.1e} | {gn['energy_rel_error_max']:.1e} | |\n"
        f"| linear blend (no energy) | {lin['t_interp_ms']:.3f} | 0 | | | "
        f"{lin['final_energy']:.6g} |\n\n"
        f"Alignment: {bar['alignment_iterations_mean']:.2f} Newton iterations per step (mean); "
        f"weights vs reference {bar['weights_error_max']:.1e}. Reconstruction error of the "
        f"examples (Eq. 9, max vertex, relative): {bar['reconstruction_error']:.3f}."
    )
    out.append("")
    ks = sorted(int(k) for k in res["by_examples"])
    out.append(
        "Table 2 (ms per Gauss-Newton iteration; error: fraction of the energy excess of the "
        "start c_rest left after 5 iterations):\n"
    )
    out.append("| k | " + " | ".join(map(str, ks)) + " |")
    out.append("|---" * (len(ks) + 1) + "|")
    out.append("| fem-lb | " + " | ".join(f"{res['by_examples'][str(k)]:.3f}" for k in ks) + " |")
    out.append(
        "| error | " + " | ".join(f"{res['by_examples_error'][str(k)]:.1e}" for k in ks) + " |"
    )
    out.append("| paper | " + " | ".join(str(PAPER["by_examples"][k]) for k in ks) + " |")
    out.append("")
    ns = sorted(int(n) for n in res["by_vertices"])
    out.append(
        "Table 3 (ms per iteration, k = 3; GN: J^T J every iteration, QN: the interpolator's "
        "quasi-Newton, J^T J at the first of the 5; error as in Table 2):\n"
    )
    out.append("| vertices | " + " | ".join(str(res["by_vertices_n"][str(n)]) for n in ns) + " |")
    out.append("|---" * (len(ns) + 1) + "|")
    out.append(
        "| fem-lb GN | " + " | ".join(f"{res['by_vertices'][str(n)]:.2f}" for n in ns) + " |"
    )
    out.append(
        "| error | " + " | ".join(f"{res['by_vertices_error'][str(n)]:.1e}" for n in ns) + " |"
    )
    out.append(
        "| fem-lb QN | " + " | ".join(f"{res['by_vertices_qn'][str(n)]:.2f}" for n in ns) + " |"
    )
    out.append(
        "| error | " + " | ".join(f"{res['by_vertices_qn_error'][str(n)]:.1e}" for n in ns) + " |"
    )
    out.append("| paper | " + " | ".join(str(PAPER["by_vertices"].get(n, "")) for n in ns) + " |")
    out.append("")
    if res["by_m"]:
        out.append("Speed vs error against m (Table 1 scene, trajectory):\n")
        out.append(
            "| m | ms per step | iterations | final energy | target error (max) | "
            "reconstruction error |\n|---:|---:|---:|---:|---:|---:|"
        )
        for r in res["by_m"]:
            out.append(
                f"| {r['m']} | {r['t_interp_ms']:.3f} | {r['iterations_mean']:.2f} | "
                f"{r['final_energy']:.5g} | {r['target_rel_error_max']:.1e} | "
                f"{r['reconstruction_error']:.3f} |"
            )
        out.append("")
    out.append(
        "Speed vs error against the number of iterations (one cold solve from the current "
        "configuration, as in the paper; m = 14, k = 3):\n"
    )
    out.append(
        "| iterations | GN ms | GN energy error | GN target error | QN ms | "
        "QN energy error | QN target error |\n|---:|---:|---:|---:|---:|---:|---:|"
    )
    for r in res["by_iterations"]:
        g, q = r["gn"], r["qn"]
        out.append(
            f"| {r['iterations']} | {g['ms']:.3f} | {g['energy_rel_error']:.1e} | "
            f"{g['target_rel_error']:.1e} | {q['ms']:.3f} | {q['energy_rel_error']:.1e} | "
            f"{q['target_rel_error']:.1e} |"
        )
    return "\n".join(out)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--quick", action="store_true", help="bars up to 4000 vertices, no m sweep")
    p.add_argument("--repeat", type=int, default=20)
    args = p.parse_args(argv)
    res = interp_rows(quick=args.quick, repeat=args.repeat)
    info = machine()
    res["machine"] = info
    with open(os.path.join(HERE, "interp.json"), "w") as f:
        json.dump(res, f, indent=1)
    plot_scaling(res, os.path.join(HERE, "interp_scaling.png"))
    plot_speed_error(res, os.path.join(HERE, "interp_speed_error.png"))
    cmd = "python bench/interp.py" + (" --quick" if args.quick else "")
    if args.repeat != 20:
        cmd += f" --repeat {args.repeat}"
    body = f"""## Example interpolation per time step (`bench/interp.py`)

Machine: {info["cpu"]}, {info["cores"]} cores, shared with other jobs (1-minute load average
{res["load_average"]["start"][0]:.1f} at the start of the run, {res["load_average"]["end"][0]:.1f}
at the end), Python {info["python"]}; {info["date"]}. One process, one BLAS thread.
Command: `{cmd}` (or `fem-lb bench interp --json PATH`). Times are medians (steps: of
{res["repeat"]} passes over the trajectory; iterations: of repeated solves), so ratios inside
one run are meaningful; absolute numbers move with the machine's load.

What is timed: the whole `ExampleInterpolator.step` (coefficients of the current
configuration, rotation alignment, weights QP (7), target (6), displacement of Section 5.3)
for t_interp (wall clock; "CPU" is the process time of the same steps); one Gauss-Newton
iteration of `TargetSolver` (gradient, J^T J, linear solve, trial residual; setup and the
first residual of the 5 timed iterations included) for Tables 2 and 3. Errors: target error
= |t - t_ref| / |t_ref - c_rest| against a cold solve to tol 1e-12 of the same
configuration; energy error = (E - E_ref) / E_ref; per-iteration tables: the fraction of the
start's energy excess left after the timed iterations; reconstruction error = max-vertex
distance of the examples reconstructed on the object (Eq. 9) to the analytic poses,
relative to the max displacement. The scenes are described in `fem_lb/bench/interp.py`.

![Tables 2 and 3](bench/interp_scaling.png)
![speed vs error](bench/interp_speed_error.png)

{tables(res)}
"""
    write_section(os.path.join(ROOT, "BENCHMARKS.md"), "interp", body)
    print(tables(res))


if __name__ == "__main__":
    sys.exit(main())
