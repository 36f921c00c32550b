"""Steady-state step cost from 1k to 100k DOFs (the clamped bar with the twisted example),
the direct / iterative crossover and strong scaling to 2 processes.

Run: ``.venv/bin/python bench/scale.py [--quick] [--repeat N] [--part sizes|scaling]``
(a part alone keeps the other part of an existing JSON). Writes the ``scale``
section of BENCHMARKS.md, bench/scale.png and bench/scale.json (the JSON of
``fem-lb bench scale``). The scene, the timed window and the errors are defined in
:mod:`fem_lb.bench.scale`.
"""

import argparse
import json
import sys

import numpy as np

import fem_lb  # noqa: F401  (dolfinx_solver first; one BLAS thread)
from fem_lb.bench.common import Report, markdown_table, new_figure, save_figure
from fem_lb.bench.scale import PARTS, TARGETS, TIGHT_OPTIONS
from fem_lb.body.stepper import ITERATIVE_MIN_DOFS


def plot(res, path):
    fig = new_figure(11, 4.5)
    axes = fig.subplots(1, 2)
    ax = axes[0]
    for choice, style in (("direct", "s--"), ("iterative", "^--"), ("auto", "o-")):
        rs = [r for r in res["crossover"] if r["solver_choice"] == choice]
        if rs:
            ax.loglog([r["dofs"] for r in rs], [r["t_tot_mean_ms"] for r in rs], style,
                      label=f"{choice}: mean t_tot")  # fmt: skip
    rows = res["rows"]
    ax.loglog([r["dofs"] for r in rows], [r["t_tot_median_ms"] for r in rows], "k:",
              label="default: median t_tot")  # fmt: skip
    if res["exponent"] is not None:
        big = [r for r in rows if r["dofs"] >= 7000]
        x = np.array([big[0]["dofs"], big[-1]["dofs"]], dtype=float)
        ax.loglog(x, big[0]["t_tot_mean_ms"] * (x / x[0]) ** res["exponent"], "r-", lw=0.8,
                  label=f"fit: DOFs^{res['exponent']:.2f}")  # fmt: skip
    ax.axvline(ITERATIVE_MIN_DOFS, color="gray", ls=":", label="automatic crossover")
    ax.set_xlabel("DOFs")
    ax.set_ylabel("ms per step")
    ax.set_title("Steady-state step, clamped bar with twisted example")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    ax = axes[1]
    sc = res["scaling"]
    if sc:
        labels = [f"{s['key']} {s['model'].replace('stable_neo_hookean', 'SNH')}" for s in sc]
        x = range(len(sc))
        ax.bar(x, [s["speedup"] for s in sc], color="tab:blue", label="mean t_tot 1 / 2")
        ax.plot(x, [s["speedup_median"] for s in sc], "ko", label="median t_tot 1 / 2")
        ax.axhline(TARGETS["speedup_2"], color="gray", ls=":", label="target")
        ax.set_xticks(list(x), labels, fontsize=8)
        ax.legend(fontsize=8)
    ax.set_ylabel("speed-up, 2 processes vs 1")
    ax.set_title("Strong scaling (mpiexec -n 2, 2 shared cores)")
    save_figure(fig, path)


def _met(ok):
    return "**met**" if ok else "**missed**"


def _load(r):
    return " / ".join(f"{v:.1f}" for v in r["load"])


def targets_table(res):
    by = {r["key"]: r for r in res["rows"]}
    out = []
    for key, limit in (("8k", TARGETS["t8k_mean_ms"]), ("100k", TARGETS["t100k_mean_ms"])):
        r = by.get(key)
        if r is None:
            continue
        out.append([f"{r['dofs']}-DOF bar: mean t_tot <= {limit:g} ms",
                    f"{r['t_tot_mean_ms']:.1f} ms (median {r['t_tot_median_ms']:.1f}, "
                    f"CPU {r['t_cpu_mean_ms']:.1f}), {r['solver']}",
                    f"{r['error_solver']:.1e}", _load(r),
                    _met(r["t_tot_mean_ms"] <= limit)])  # fmt: skip
    if res["exponent"] is not None:
        p, p_cpu = res["exponent"], res.get("exponent_cpu", res["exponent"])
        out.append([f"exponent p of mean t_tot ~ DOFs^p, 8k to 100k: <= {TARGETS['exponent']} "
                    "(judged on the larger of wall and CPU time: the rows ran at other loads)",
                    f"{p:.2f} (median: {res['exponent_median']:.2f}; CPU time: {p_cpu:.2f})",
                    "", "", _met(max(p, p_cpu) <= TARGETS["exponent"])])  # fmt: skip
    for s in res["scaling"]:
        ok = s["speedup"] >= TARGETS["speedup_2"]
        out.append([f"strong scaling {s['dofs']} DOFs, {s['model']}: >= {TARGETS['speedup_2']}x",
                    f"{s['speedup']:.2f}x mean ({s['t_tot_mean_ms'][0]:.0f} -> "
                    f"{s['t_tot_mean_ms'][1]:.0f} ms), {s['speedup_median']:.2f}x median",
                    f"2 vs 1 process {s['error_mpi']:.1e}", _load(s), _met(ok)])  # fmt: skip
        out.append([f"same trajectory, {s['dofs']} DOFs, {s['model']}: <= 1e-8 x size",
                    f"{s['error_mpi']:.1e} x size", "", "",
                    _met(s["error_mpi"] <= TARGETS["error_mpi"])])  # fmt: skip
    return markdown_table(["target", "fem-lb", "error", "load 1/5/15 min", "met?"], out, "llrll")


def rows_table(rows):
    return markdown_table(
        ["DOFs", "solver", "t_tot mean (ms)", "t_tot median (ms)", "max (ms)", "CPU mean (ms)",
         "t_interp (ms)", "Newton its", "Krylov its", "Jacobians", "error_solver",
         "peak MB", "set-up (s)", "load"],
        [[r["dofs"], f"{r['solver_choice']}: {r['solver']}", f"{r['t_tot_mean_ms']:.1f}",
          f"{r['t_tot_median_ms']:.1f}", f"{r['t_tot_max_ms']:.0f}", f"{r['t_cpu_mean_ms']:.1f}",
          f"{r['t_interp_ms']:.2f}", f"{r['newton_its']:.2f}", f"{r['krylov_its']:.1f}",
          f"{r['jacobians']:.2f}", f"{r['error_solver']:.1e}", f"{r['peak_mb']:.0f}",
          f"{r['setup_s']:.1f}", _load(r)] for r in rows],
        "rlrrrrrrrrrrrl",
    )  # fmt: skip


def scaling_table(sc):
    def pair(s, key, f):
        return f"{s[key][0]:{f}} / {s[key][1]:{f}}"

    return markdown_table(
        ["DOFs", "material", "solver", "mean t_tot 1 / 2 (ms)", "median 1 / 2 (ms)",
         "t_interp 1 / 2", "Newton its 1 / 2", "Krylov its 1 / 2", "peak MB 1 / 2",
         "set-up 1 / 2 (s)", "speed-up mean / median", "error 2 vs 1", "load"],
        [[s["dofs"], s["model"], s["solver"], pair(s, "t_tot_mean_ms", ".0f"),
          pair(s, "t_tot_median_ms", ".0f"), pair(s, "t_interp_ms", ".1f"),
          pair(s, "newton_its", ".2f"), pair(s, "krylov_its", ".1f"), pair(s, "peak_mb", ".0f"),
          pair(s, "setup_s", ".1f"), f"{s['speedup']:.2f}x / {s['speedup_median']:.2f}x",
          f"{s['error_mpi']:.1e}", _load(s)] for s in sc],
        "rllrrrrrrrrrl",
    )  # fmt: skip


def tables(res):
    out = [
        targets_table(res),
        "Rows of the automatic choice (errors: max-vertex distance / body size 4 m against "
        "the tight reference over the timed window):\n\n" + rows_table(res["rows"]),
        "Both solvers where affordable (the crossover):\n\n" + rows_table(res["crossover"]),
    ]
    if res["scaling"]:
        out.append(
            "Strong scaling (fresh `mpiexec -n 1` / `-n 2` processes, automatic solver; "
            "speed-up of the mean):\n\n" + scaling_table(res["scaling"])
        )
    return "\n\n".join(out)


def _merged(res, path, parts):
    """``res`` with the part not run taken from the JSON at ``path`` (if there is one)."""
    if len(parts) == 2 or not path.exists():
        return res
    old = json.loads(path.read_text())
    keys = ("scaling",) if "sizes" in parts else ("rows", "crossover", "exponent",
                                                  "exponent_median", "exponent_cpu")  # fmt: skip
    return {**res, **{k: old[k] for k in keys if k in old}}


def main(argv=None):
    p = argparse.ArgumentParser(add_help=False)
    p.add_argument("--part", choices=PARTS)
    known, rest = p.parse_known_args(sys.argv[1:] if argv is None else argv)
    rep = Report(__file__, rest, description=__doc__, quick="1k and 8k rows only, no scaling",
                 repeat=None, repeat_help="timed steps per row")  # fmt: skip
    from fem_lb.bench.scale import scale_rows

    parts = PARTS if known.part is None else (known.part,)
    res = scale_rows(quick=rep.quick, repeat=rep.repeat, parts=parts)
    res = _merged(res, rep.root / "bench" / "scale.json", parts)
    rep.save(res, {"scale.png": plot})
    head = rep.header(
        "Step cost against size, and strong scaling",
        f" (or `fem-lb bench scale --json PATH`), {res['seconds']:.0f} s",
    )
    body = f"""{head}
Every row is a fresh process (`python -m fem_lb.bench.scale --worker`; here run as
`bench/scale.py --part sizes` and `--part scaling` side by side, sizes split by
`$FEM_LB_SCALE_ONLY`, sharing finished runs through `$FEM_LB_SCALE_CACHE`); peak MB is its peak
resident memory (summed over ranks). The machine's 2 cores are shared with other jobs: the
load averages of each row are beside it, t_tot is wall time, "CPU" the process time of the
same steps (less sensitive to the load). Compare ratios within one run.

What is timed: `Simulation.step` (interpolation + body) of the Table 1 bar scene (clamped at
x = 0, gravity, the twisted example; stable neo-Hookean, h = 0.005 s) with tetrahedra of
0.31, 0.12, 0.074 and 0.047 m; {res["warmup_steps"]} steps from rest (the transient), then
{res["timed_steps"]} timed steps of the body in motion. Newton and Krylov iterations and
Jacobians are per step. error_solver: against the same run with SNES rtol 1e-11, exact linear
solves ({TIGHT_OPTIONS}) and no increment test. The automatic choice takes CG + GAMG (rigid-
body near-nullspace, block size 3, Eisenstat-Walker forcing) from {ITERATIVE_MIN_DOFS} DOFs
on, MUMPS below; `-fem_lb_snes_ksp_type` / `-fem_lb_snes_pc_type` override it.

![scale](bench/scale.png)

{tables(res)}
"""
    rep.write_section(body)
    print(tables(res))


if __name__ == "__main__":
    sys.exit(main())
