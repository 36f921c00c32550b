"""Example interpolation per time step: paper Tables 1-3 and speed vs error.

Run: ``.venv/bin/python bench/interp.py [--quick] [--repeat N]``.
Writes the ``interp`` section of BENCHMARKS.md, bench/interp_scaling.png,
bench/interp_speed_error.png and bench/interp.json (the JSON of ``fem-lb bench interp``).
"""

import sys

import fem_lb  # noqa: F401  (dolfinx_solver first; one BLAS thread)
from fem_lb.bench.common import Report, markdown_table, new_figure, save_figure
from fem_lb.bench.interp import PAPER, REPEAT, TARGETS, interp_rows


def plot_scaling(res, path):
    fig = new_figure(11, 4.5)
    axes = fig.subplots(1, 2)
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
    ax.loglog([res["by_vertices_n"][str(n)] for n in ns], [res["by_vertices"][str(n)] for n in ns],
              "o-", lw=2, label="fem-lb")  # fmt: skip
    ax.loglog(list(PAPER["by_vertices"]), list(PAPER["by_vertices"].values()), "s--",
              label="paper (Table 3)")  # fmt: skip
    ax.axhline(TARGETS["ms_per_iteration_10000"], color="gray", ls=":", label="target at 10k")
    ax.set_xlabel("vertices of the object's mesh")
    ax.set_ylabel("ms per iteration")
    ax.set_title("Table 3: k = 3, m = 14")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    save_figure(fig, path)


def plot_speed_error(res, path):
    fig = new_figure(11, 4.5)
    axes = fig.subplots(1, 2)
    ax = axes[0]
    rows = res["by_iterations"]
    for label, key in (("Gauss-Newton", "gn"), ("quasi-Newton", "qn")):
        ms = [r[key]["ms"] for r in rows]
        ax.loglog(ms, [max(r[key]["energy_rel_error"], 1e-16) for r in rows], "o-",
                  label=f"{label}: energy error")  # fmt: skip
        ax.loglog(ms, [max(r[key]["target_rel_error"], 1e-16) for r in rows], "s--",
                  label=f"{label}: target error")  # fmt: skip
    for r in rows[::3]:
        ax.annotate(str(r["iterations"]), (r["gn"]["ms"], max(r["gn"]["energy_rel_error"], 1e-16)),
                    fontsize=7)  # fmt: skip
    ax.set_xlabel("ms per target solve (1..10 iterations, cold start from c)")
    ax.set_ylabel("relative error")
    ax.set_title("Error vs iterations (Table 1 scene)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    ax = axes[1]
    if res["by_m"]:
        ms = [r["m"] for r in res["by_m"]]
        ax.semilogy(ms, [r["reconstruction_error"] for r in res["by_m"]], "o-",
                    label="reconstruction error of the examples")  # fmt: skip
        ax.semilogy(ms, [r["target_rel_error_max"] for r in res["by_m"]], "s--",
                    label="target error (max over the trajectory)")  # fmt: skip
        ax2 = ax.twinx()
        ax2.plot(ms, [r["t_interp_ms"] for r in res["by_m"]], "k^:", label="ms per step")
        ax2.set_ylabel("ms per step (median)")
        ax2.legend(loc="center right", fontsize=7)
        ax.legend(loc="upper right", fontsize=7)
    ax.set_xlabel("number of eigenfunctions m")
    ax.set_ylabel("relative error")
    ax.set_title("Error and time vs m (Table 1 scene)")
    ax.grid(True, which="both", alpha=0.3)
    save_figure(fig, path)


def _met(ok):
    return "**met**" if ok else "**missed**"


def _row(label, values, fmt="{}"):
    return [label, *(fmt.format(v) for v in values)]


def targets_table(res):
    bar = res["bar"]
    k1, k12 = res["by_examples"]["1"], res["by_examples"]["12"]
    cpu1, cpu12 = res["by_examples_cpu"]["1"], res["by_examples_cpu"]["12"]
    cpun12 = res["by_examples_newton_cpu"]["12"]
    n10 = res["by_vertices"].get("10000")
    rows = [
        [
            "Table 1, bar (cuboid ex.), t_interp per step",
            f"{bar['t_interp_ms']:.2f} ms (CPU {bar['t_interp_cpu_ms']:.2f}, p90 "
            f"{bar['t_interp_ms_p90']:.2f})",
            f"target {bar['target_rel_error_max']:.1e} max / "
            f"{bar['target_rel_error_median']:.1e} median, energy "
            f"{bar['energy_rel_error_max']:.1e}",
            f"{PAPER['bar_t_interp_ms']} ms",
            f"<= {TARGETS['bar_t_interp_ms']} ms: "
            f"{_met(bar['t_interp_ms'] <= TARGETS['bar_t_interp_ms'])}",
        ],
        [
            "Table 2, 12 examples / 1 example (per iteration)",
            f"{k12 / k1:.2f} ({k12:.3f} / {k1:.3f} ms; CPU {cpu12 / cpu1:.2f})",
            f"energy excess left after 5 it. {res['by_examples_error']['12']:.1e} / "
            f"{res['by_examples_error']['1']:.1e}",
            f"{85.1 / 8.5:.1f}",
            f"<= {TARGETS['examples_ratio_12_1']}: "
            f"{_met(k12 / k1 <= TARGETS['examples_ratio_12_1'])}",
        ],
    ]
    n1, n12 = res["by_examples_newton"]["1"], res["by_examples_newton"]["12"]
    e1, e12n = res["by_examples_error"]["1"], res["by_examples_newton_error"]["12"]
    e12 = res["by_examples_error"]["12"]
    rows.append(
        [
            "Table 2, 12 examples (Newton mode) against 1 example (Gauss-Newton): energy "
            "excess left after the 5-iteration budget, and time",
            f"error ratio {e12n / max(e1, 1e-300):.2g} ({e12n:.1e} / {e1:.1e}; Gauss-Newton "
            f"with 12: {e12:.1e}); time ratio {n12 / k1:.2f} ({n12:.3f} / {k1:.3f} ms per "
            f"iteration; CPU {cpun12 / cpu1:.2f}; Newton 12 / Newton 1: {n12 / n1:.2f})",
            "",
            "",
            f"error <= {TARGETS['examples_error_ratio_12_1']:g}x: "
            f"{_met(e12n <= TARGETS['examples_error_ratio_12_1'] * e1)}; time <= "
            f"{TARGETS['examples_ratio_12_1']}x: "
            f"{_met(n12 / k1 <= TARGETS['examples_ratio_12_1'])}",
        ]
    )
    c12 = res["by_examples_newton_cg"]["12"]
    e12c = res["by_examples_newton_cg_error"]["12"]
    cpuc12 = res["by_examples_newton_cg_cpu"]["12"]
    rows.append(
        [
            f"Table 2, 12 examples (Newton-CG, {res['newton_cg_steps']} CG steps) against 1 "
            "example (Gauss-Newton): energy excess left after the 5-iteration budget, and time",
            f"error ratio {e12c / max(e1, 1e-300):.2g} ({e12c:.1e} / {e1:.1e}); time ratio "
            f"{c12 / k1:.2f} ({c12:.3f} / {k1:.3f} ms per iteration; CPU {cpuc12 / cpu1:.2f})",
            "",
            "",
            f"error <= {TARGETS['examples_error_ratio_12_1']:g}x: "
            f"{_met(e12c <= TARGETS['examples_error_ratio_12_1'] * e1)}; time <= "
            f"{TARGETS['examples_ratio_12_1']}x: "
            f"{_met(c12 / k1 <= TARGETS['examples_ratio_12_1'])} (wall), "
            f"{_met(cpuc12 / cpu1 <= TARGETS['examples_ratio_12_1'])} (CPU)",
        ]
    )
    if n10 is not None:
        rows.append(
            [
                f"Table 3, ms per iteration at {res['by_vertices_n']['10000']} vertices",
                f"{n10:.2f} ms, CPU {res['by_vertices_cpu']['10000']:.2f} ms (quasi-Newton "
                f"{res['by_vertices_qn']['10000']:.2f} ms, CPU "
                f"{res['by_vertices_qn_cpu']['10000']:.2f})",
                f"energy excess left after 5 it. {res['by_vertices_error']['10000']:.1e}",
                "297.0 ms",
                f"<= {TARGETS['ms_per_iteration_10000']} ms: "
                f"{_met(n10 <= TARGETS['ms_per_iteration_10000'])} (wall), "
                f"{_met(res['by_vertices_cpu']['10000'] <= TARGETS['ms_per_iteration_10000'])}"
                " (CPU)",
            ]
        )
    return markdown_table(["", "fem-lb", "error", "paper", "target"], rows, "lrlrl")


def table1_text(bar):
    gn, lin = bar["gauss_newton"], bar["linear"]
    table = markdown_table(
        ["variant", "ms per step (median)", "iterations (mean / max)", "target error (max)",
         "energy error (max)", "final energy"],
        [["quasi-Newton (default)", f"{bar['t_interp_ms']:.3f}",
          f"{bar['iterations_mean']:.2f} / {bar['iterations_max']}",
          f"{bar['target_rel_error_max']:.1e}", f"{bar['energy_rel_error_max']:.1e}",
          f"{bar['final_energy']:.6g}"],
         ["Gauss-Newton", f"{gn['t_interp_ms']:.3f}", f"{gn['iterations_mean']:.2f}",
          f"{gn['target_rel_error_max']:.1e}", f"{gn['energy_rel_error_max']:.1e}", ""],
         ["linear blend (no energy)", f"{lin['t_interp_ms']:.3f}", "0", "", "",
          f"{lin['final_energy']:.6g}"]],
        "lrrrrr",
    )  # fmt: skip
    return (
        "Table 1 scene in detail (683 vertices, m = 14, k = 3 examples on bars of "
        f"{', '.join(map(str, bar['example_vertices']))} vertices, {bar['steps']} steps x "
        f"{bar['repeat']} passes):\n\n{table}\n\n"
        f"Alignment: {bar['alignment_iterations_mean']:.2f} Newton iterations per step (mean); "
        f"weights vs reference {bar['weights_error_max']:.1e}. Reconstruction error of the "
        f"examples (Eq. 9, max vertex, relative): {bar['reconstruction_error']:.3f}."
    )


def table2(res):
    ks = sorted(res["by_examples"], key=int)
    return markdown_table(
        ["k", *ks],
        [_row("fem-lb GN", (res["by_examples"][k] for k in ks), "{:.3f}"),
         _row("CPU", (res["by_examples_cpu"][k] for k in ks), "{:.3f}"),
         _row("error", (res["by_examples_error"][k] for k in ks), "{:.1e}"),
         _row("fem-lb Newton", (res["by_examples_newton"][k] for k in ks), "{:.3f}"),
         _row("CPU", (res["by_examples_newton_cpu"][k] for k in ks), "{:.3f}"),
         _row("error", (res["by_examples_newton_error"][k] for k in ks), "{:.1e}"),
         _row("fem-lb Newton-CG", (res["by_examples_newton_cg"][k] for k in ks), "{:.3f}"),
         _row("CPU", (res["by_examples_newton_cg_cpu"][k] for k in ks), "{:.3f}"),
         _row("error", (res["by_examples_newton_cg_error"][k] for k in ks), "{:.1e}"),
         _row("paper", (PAPER["by_examples"][int(k)] for k in ks))],
        "l" * (len(ks) + 1),
    )  # fmt: skip


def table3(res):
    ns = sorted(res["by_vertices"], key=int)
    return markdown_table(
        ["vertices", *(str(res["by_vertices_n"][n]) for n in ns)],
        [_row("fem-lb GN", (res["by_vertices"][n] for n in ns), "{:.2f}"),
         _row("CPU", (res["by_vertices_cpu"][n] for n in ns), "{:.2f}"),
         _row("error", (res["by_vertices_error"][n] for n in ns), "{:.1e}"),
         _row("fem-lb QN", (res["by_vertices_qn"][n] for n in ns), "{:.2f}"),
         _row("CPU", (res["by_vertices_qn_cpu"][n] for n in ns), "{:.2f}"),
         _row("error", (res["by_vertices_qn_error"][n] for n in ns), "{:.1e}"),
         _row("paper", (PAPER["by_vertices"].get(int(n), "") for n in ns))],
        "l" * (len(ns) + 1),
    )  # fmt: skip


def by_m_table(res):
    return markdown_table(
        ["m", "ms per step", "iterations", "final energy", "target error (max)",
         "reconstruction error"],
        [[r["m"], f"{r['t_interp_ms']:.3f}", f"{r['iterations_mean']:.2f}",
          f"{r['final_energy']:.5g}", f"{r['target_rel_error_max']:.1e}",
          f"{r['reconstruction_error']:.3f}"] for r in res["by_m"]],
        "rrrrrr",
    )  # fmt: skip


def by_iterations_table(res):
    return markdown_table(
        ["iterations", "GN ms", "GN energy error", "GN target error", "QN ms",
         "QN energy error", "QN target error"],
        [[r["iterations"], *(f"{r[s]['ms']:.3f}" if k == "ms" else f"{r[s][k]:.1e}"
                             for s in ("gn", "qn")
                             for k in ("ms", "energy_rel_error", "target_rel_error"))]
         for r in res["by_iterations"]],
        "rrrrrrr",
    )  # fmt: skip


def tables(res):
    out = [
        targets_table(res),
        table1_text(res["bar"]),
        "Table 2 (ms per iteration, Gauss-Newton and the Newton mode `solve(second_order="
        "True)`: exact Hessian J^T J + S, the better of the Newton and the Gauss-Newton step; "
        f"Newton-CG `solve(newton_cg_steps={res['newton_cg_steps']})`: that many CG steps on "
        "the exact Hessian an iteration, J^T J the preconditioner, Hessian-vector products by "
        "differences of the gradient; CPU: process time; "
        "error: fraction of the energy excess of the start c_rest left after 5 iterations):"
        f"\n\n{table2(res)}",
        "Table 3 (ms per iteration, k = 3; GN: J^T J every iteration, QN: the interpolator's "
        f"quasi-Newton, J^T J at the first of the 5; error as in Table 2):\n\n{table3(res)}",
    ]
    if res["by_m"]:
        out.append(f"Speed vs error against m (Table 1 scene, trajectory):\n\n{by_m_table(res)}")
    out.append(
        "Speed vs error against the number of iterations (one cold solve from the current "
        f"configuration, as in the paper; m = 14, k = 3):\n\n{by_iterations_table(res)}"
    )
    return "\n\n".join(out)


def main(argv=None):
    rep = Report(__file__, argv, description=__doc__, quick="bars up to 4000 vertices, no m sweep",
                 repeat=REPEAT, repeat_help="timed passes over the trajectory")  # fmt: skip
    res = interp_rows(quick=rep.quick, repeat=rep.repeat)
    rep.save(res, {"interp_scaling.png": plot_scaling, "interp_speed_error.png": plot_speed_error})
    load = res["load_average"]
    head = rep.header(
        "Example interpolation per time step", " (or `fem-lb bench interp --json PATH`)"
    )
    body = f"""{head}
1-minute load average {load["start"][0]:.1f} at the start of the run, {load["end"][0]:.1f} at
the end (on 2 cores: above 2 the wall times include other jobs; the CPU times, process time
of the same calls, much less); one process, one BLAS thread. Times are medians (steps: of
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
    rep.write_section(body)
    print(tables(res))


if __name__ == "__main__":
    sys.exit(main())
