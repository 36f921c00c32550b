"""One simulation step (example interpolation + body step): paper Table 1, speed vs error,
strong scaling.

Run: ``.venv/bin/python bench/step.py [--quick] [--repeat N]``. Writes the ``step`` section of
BENCHMARKS.md, bench/step_speed_error.png, bench/step_scaling.png and bench/step.json (the
JSON of ``fem-lb bench step``). The scenes and the error definitions are in
:mod:`fem_lb.bench.step`.
"""

import sys

import fem_lb  # noqa: F401  (dolfinx_solver first; one BLAS thread)
from fem_lb.bench.common import Report, markdown_table, new_figure, save_figure
from fem_lb.bench.step import BASELINE, PAPER, TARGETS, TUNED, step_rows


def _sweep(ax, rows, key, style, label, **kw):
    """One solver sweep of the speed-vs-error plot, each point annotated by its ``key``."""
    ys = [max(r["error_solver"], 1e-16) for r in rows]
    ax.loglog([r["t_tot_ms"] for r in rows], ys, style, label=label, **kw)
    for r, y in zip(rows, ys, strict=True):
        note = "full" if r[key] is None else f"{r[key]:g}"
        ax.annotate(note, (r["t_tot_ms"], y), fontsize=8)


def plot_speed_error(res, path):
    se = res["speed_error"]
    fig = new_figure(11, 4.5)
    axes = fig.subplots(1, 2)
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
    _sweep(ax, se["vtol"], "velocity_tol", "o-", "velocity_tol alone (default 1e-3): error vs "
           "tight solve", lw=2)  # fmt: skip
    if se.get("theta"):
        _sweep(ax, se["theta"], "time_error_ratio", "d-", "time_error_ratio (default 0.01)")
    _sweep(ax, se["tol"], "snes_rtol", "s-", "SNES rtol alone (no increment test)")
    _sweep(ax, se["refresh"], "refresh_ratio", "^--", "Jacobian refresh ratio (defaults)")
    h005 = next(r for r in hs if r["h"] == 0.005)
    ax.axhline(h005["error_ref"], color="gray", ls=":", label="time-discretisation error, h=0.005")
    ax.set_xlabel("ms per step (median), h = 0.005")
    ax.set_ylabel("trajectory error / body size")
    ax.set_title("Solver tolerance and Jacobian reuse")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    save_figure(fig, path)


def plot_scaling(res, path):
    fig = new_figure(7, 4.5)
    ax = fig.subplots()
    items = [{"scene": "Table 1 bar (945 DOFs)", "t_tot_ms": res["mpi"]["t_tot_ms"]},
             *res["scaling"]]  # fmt: skip
    labels = [it["scene"].replace(", ", "\n", 1) for it in items]
    s_tot = [it["t_tot_ms"][0] / it["t_tot_ms"][1] for it in items]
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
    save_figure(fig, path)


def _met(ok):
    return "**met**" if ok else "**missed**"


def _fmt(x, f="{:.1e}"):
    return "" if x is None else f.format(x)


def _pair(a, b, key, f="{:.1e}"):
    """``a / b`` of ``key``, each formatted by ``f`` (blank where not measured)."""
    return f"{_fmt(a.get(key), f)} / {_fmt(b.get(key), f)}"


def _target_row(what, r, r_loose, f, limit, paper, errors):
    """A target row: ``r`` (default) and ``r_loose``, t_tot in format ``f`` against ``limit``."""
    return [
        f"{what}: t_tot <= {limit} ms",
        f"{f.format(r['t_tot_ms'])} ms (default), {f.format(r_loose['t_tot_ms'])} ms (loose)",
        errors,
        paper,
        f"default {_met(r['t_tot_ms'] <= limit)}, loose {_met(r_loose['t_tot_ms'] <= limit)}",
    ]


def targets_table(res):
    by = {r["scene"]: r for r in res["rows"]}
    bar, bar_t = by["Bar (cuboid ex.), fem-lb"], by["Bar (cuboid ex.), fem-lb, loose"]
    cyl = by["Cylinder, 8k DOFs (Armadillo size), fem-lb"]
    cyl_t = by["Cylinder, 8k DOFs (Armadillo size), fem-lb, loose"]
    b4, b4_t = by["Bar, 4k DOFs, fem-lb"], by["Bar, 4k DOFs, fem-lb, loose"]
    nb, n4 = by["Bar (cuboid ex.), naive DOLFINx"], by["Bar, 4k DOFs, naive DOLFINx"]

    def errors(r, r_t):
        return (f"vs reference {_pair(r, r_t, 'error_ref')}; "
                f"solver {_pair(r, r_t, 'error_solver')}")  # fmt: skip

    rows = [
        _target_row(f"Table 1 bar (cuboid ex.), {bar['dofs']} DOFs, {bar['surface_vertices']} "
                    f"vertices, m = {bar['eigen']}", bar, bar_t, "{:.2f}",
                    TARGETS["bar_t_tot_ms"], "55.5 ms", errors(bar, bar_t)),
        _target_row(f"{cyl['dofs']}-DOF body, {cyl['surface_vertices']} vertices, m = "
                    f"{cyl['eigen']} (Armadillo size)", cyl, cyl_t, "{:.1f}",
                    TARGETS["cylinder8k_t_tot_ms"], "396.5 ms", errors(cyl, cyl_t)),
        [f"beat the naive baseline, {bar['dofs']} DOFs (given: 10 ms at 924; this run's naive "
         f"{nb['t_tot_ms']:.1f} ms)", f"{bar['t_tot_ms']:.2f} / {bar_t['t_tot_ms']:.2f} ms",
         f"vs naive {_fmt(bar['error_naive'])}", "", _met(bar["t_tot_ms"] < BASELINE[924])],
        [f"beat the naive baseline, {b4['dofs']} DOFs (given: 59 ms at 3990; this run's naive "
         f"{n4['t_tot_ms']:.1f} ms)", f"{b4['t_tot_ms']:.1f} / {b4_t['t_tot_ms']:.1f} ms",
         f"vs naive {_fmt(b4['error_naive'])}", "", _met(b4["t_tot_ms"] < BASELINE[3990])],
    ]  # fmt: skip
    for s in res["scaling"]:
        rows.append(
            [f"strong scaling, {s['scene']} ({s['dofs']} DOFs): 2 processes >= "
             f"{TARGETS['speedup_2']}x", f"{s['speedup']:.2f}x ({s['t_tot_ms'][0]:.0f} -> "
             f"{s['t_tot_ms'][1]:.0f} ms)", f"2 vs 1 process {_fmt(s['error_mpi'])}", "",
             _met(s["speedup"] >= TARGETS["speedup_2"])]
        )  # fmt: skip
    m = res["mpi"]
    rows.append(
        [f"MPI = serial after {m['steps']} steps (Table 1 bar): <= 1e-6 x size",
         f"{m['error_mpi']:.1e} x size", "", "", _met(m["error_mpi"] <= 1e-6)]
    )  # fmt: skip
    return markdown_table(["target", "fem-lb", "error", "paper", "met?"], rows, "lrlrl")


def rows_table(rows):
    return markdown_table(
        ["scene", "ranks", "DOFs", "surface vertices", "eigen", "steps", "t_interp_ms",
         "t_tot_ms", "mean t_tot", "newton_its", "error_ref", "error_solver", "error_naive",
         "error_mpi"],
        [[r["scene"], r.get("ranks", 1), r["dofs"], r["surface_vertices"], r["eigen"],
          r["steps"], f"{r['t_interp_ms']:.2f}", f"{r['t_tot_ms']:.2f}",
          f"{r['t_tot_mean_ms']:.2f}", f"{r['newton_its']:.2f}",
          *(_fmt(r.get(k)) for k in ("error_ref", "error_solver", "error_naive", "error_mpi"))]
         for r in rows],
        "lrrrrrrrrrrrrr",
    )  # fmt: skip


def h_table(se):
    return markdown_table(
        ["h", "ms per step", "s per simulated s", "Newton its", "error vs reference",
         "body alone: ms per step", "body alone: error"],
        [[f"{r['h']:g}", f"{r['t_tot_ms']:.2f}", f"{r['ms_per_simulated_s'] / 1e3:.2f}",
          f"{r['newton_its']:.2f}", f"{r['error_ref']:.2e}", f"{b['t_tot_ms']:.2f}",
          f"{b['error_ref']:.2e}"] for r, b in zip(se["h"], se["h_body"], strict=True)],
        "rrrrrrr",
    )  # fmt: skip


def solver_table(se):
    def row(vtol, theta, rtol, ratio, r):
        jac = "" if "jacobians" not in r else f"{r['jacobians']:.2f}"
        return [vtol, theta, rtol, ratio, f"{r['t_tot_ms']:.2f}", f"{r['newton_its']:.2f}", jac,
                f"{r['error_solver']:.1e}", f"{r['error_ref']:.2e}"]  # fmt: skip

    rows = [row(f"{r['velocity_tol']:g}", "none", "1e-8", "0.5", r) for r in se["vtol"]]
    rows += [row("1e-3", f"{r['time_error_ratio']:g}", "1e-8", "0.5", r)
             for r in se.get("theta", [])]  # fmt: skip
    rows += [row("none", "none", f"{r['snes_rtol']:g}", "0.5", r) for r in se["tol"]]
    rows += [
        row(f"{r['velocity_tol']:g}", "0.01", "1e-8",
            "full Newton" if r["refresh_ratio"] is None else f"{r['refresh_ratio']:g}", r)
        for r in se["refresh"]
    ]  # fmt: skip
    return markdown_table(
        ["velocity_tol (1/s)", "time_error_ratio", "SNES rtol", "Jacobian refresh ratio",
         "ms per step", "Newton its", "Jacobians per step", "error_solver", "error vs reference"],
        rows,
        "rrrrrrrrr",
    )  # fmt: skip


def scaling_table(scaling):
    def pair(s, key, f):
        return f"{s[key][0]:{f}} / {s[key][1]:{f}}"

    return markdown_table(
        ["scene", "DOFs", "steps", "t_tot 1 / 2 (ms)", "body 1 / 2 (ms)", "t_interp 1 / 2 (ms)",
         "Jacobians per step 1 / 2", "set-up 1 / 2 (s)", "speed-up", "error 2 vs 1"],
        [[s["scene"], s["dofs"], s["steps"], pair(s, "t_tot_ms", ".1f"),
          pair(s, "t_body_ms", ".1f"), pair(s, "t_interp_ms", ".2f"),
          pair(s, "jacobians", ".2f"), pair(s, "setup_s", ".1f"), f"{s['speedup']:.2f}x",
          f"{s['error_mpi']:.1e}"] for s in scaling],
        "lrrrrrrrrr",
    )  # fmt: skip


def tables(res):
    se = res["speed_error"]
    out = [
        targets_table(res),
        "All rows (t_* are medians over the steps after 2 warm-up steps, ms; errors are "
        "max-vertex distances / body size; blank: not measured for that row):\n\n"
        + rows_table(res["rows"]),
        f"Paper Table 1 (one core of an Intel Core i5 2.8 GHz): bar {PAPER['bar']['dofs']} DOFs, "
        f"t_interp {PAPER['bar']['t_interp_ms']} ms, t_tot {PAPER['bar']['t_tot_ms']} ms; "
        f"Armadillo {PAPER['armadillo']['dofs']} DOFs, t_interp "
        f"{PAPER['armadillo']['t_interp_ms']} ms, t_tot {PAPER['armadillo']['t_tot_ms']} ms.",
        f"Speed vs error, Table 1 bar over {se['duration']:g} s against a reference with "
        f"h = {se['h_ref']:g} and SNES rtol 1e-11 (error: max over the times 0.02, 0.04, "
        f"...):\n\n{h_table(se)}",
        "The body alone converges at first order (backward Euler); with the example the "
        "error is dominated by the fast twist oscillation the control excites, which backward "
        "Euler damps the more the larger h (the reference keeps it), and by the explicit "
        "target (computed from the state at the start of each step).",
        "Solver settings at h = 0.005 (error_solver: against the same h with rtol 1e-11 and "
        "no increment test; the defaults are velocity_tol 1e-3, time_error_ratio 0.01 (the "
        "increment test stops at max(velocity_tol L h, 0.01 |u - u_n - h v_n|/2)), rtol 1e-8, "
        f"refresh 0.5):\n\n{solver_table(se)}",
    ]
    if res["scaling"]:
        out.append(
            "Strong scaling (fresh `mpiexec -n 1` / `-n 2` processes, medians):\n\n"
            + scaling_table(res["scaling"])
        )
    return "\n\n".join(out)


def main(argv=None):
    rep = Report(__file__, argv, description=__doc__, quick="short runs, no 50k-DOF scaling",
                 repeat=None, repeat_help="steps of the Table 1 rows")  # fmt: skip
    res = step_rows(quick=rep.quick, repeat=rep.repeat)
    rep.save(res, {"step_speed_error.png": plot_speed_error, "step_scaling.png": plot_scaling})
    tuned = f"velocity_tol = {TUNED['body_options']['velocity_tol']:g}"
    head = rep.header(
        "One simulation step: interpolation + body",
        f" (or `fem-lb bench step --json PATH`), {res['seconds']:.0f} s",
    )
    body = f"""{head}
One process unless stated; one BLAS thread per process. Times are medians over the steps of
one run (ratios inside one run are meaningful; absolute numbers move with the machine's load).

What is timed: `Simulation.step` as `fem-lb run` calls it: t_interp = the
`ExampleInterpolator.step` (coefficients, alignment, weights, target, surface displacement);
t_tot = the whole step (surface sampling, interpolation, kernel transfer, target, backward-Euler
SNES step of the stable neo-Hookean body, triggers). Scenes: bars clamped at x = 0 under gravity
with one example at another resolution, h = 0.005 s (`fem_lb/bench/step.py`). "fem-lb" uses the
SoftBody defaults (Newton increment test velocity_tol = 1e-3 body lengths per second or 0.01 of
the step's local time-discretisation error estimate, SNES rtol 1e-8, Jacobian refresh ratio 0.5,
extrapolated predictor); "loose" uses {tuned} (its error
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
    rep.write_section(body)
    print(tables(res))


if __name__ == "__main__":
    sys.exit(main())
