"""Paper Fig. 14: reconstruction error of the simulated bar vs the number of eigenfunctions.

Run: ``.venv/bin/python bench/fig14.py [--quick]`` (serial). Writes the ``fig14`` section of
BENCHMARKS.md, bench/fig14.png and bench/fig14.json. The experiment and the error
definitions are in :mod:`fem_lb.bench.fig14`.
"""

import argparse
import json
import os
import sys
import time

import numpy as np

import fem_lb  # noqa: F401  (dolfinx_solver first; one BLAS thread)
from fem_lb.bench.common import machine, write_section
from fem_lb.bench.fig14 import M_VALUES, pipeline_step, run_case

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
#: the example on another mesh (the realistic case: registered eigenfunctions)
OTHER_H = 0.2
#: dynamic cross-check: backward-Euler steps of DYN_H from rest, pipeline only
DYN_STEPS, DYN_H = 600, 0.05


def sweep(ms, **kw) -> tuple[list[dict], dict]:
    rows, surfaces = [], {}
    for m in ms:
        case = run_case(m, cache_dir=False, **kw)
        rows.append(case["row"])
        surfaces[m] = case["surface"]
        print(_line(case["row"]), flush=True)
    return rows, surfaces


def _line(r: dict) -> str:
    return (
        f"m={r['m']:2d} max {r['max']:.4f} max_t {r['max_t']:.4f} mnorm {r['mnorm']:.4f} "
        f"trunc {r['trunc_max']:.4f}/{r['trunc_mnorm']:.4f} its {r['iterations']} "
        f"res {r['residual']:.1e} {r['seconds']:.1f} s"
    )


def dynamic_check(m: int = 14) -> dict:
    """The pure pipeline (no static iteration): DYN_STEPS backward-Euler steps from rest."""
    from mpi4py import MPI

    from fem_lb.bench.fig14 import errors, fig14_scene, settle
    from fem_lb.simulation import Simulation

    sim = Simulation(fig14_scene(m), MPI.COMM_SELF, cache_dir=False)
    t0 = time.perf_counter()
    u = sim.body.displacement()
    moves = []
    for _ in range(DYN_STEPS):
        new = pipeline_step(sim, u, DYN_H)
        moves.append(float(np.abs(new - u).max()))
        u = new
    seconds = time.perf_counter() - t0
    x_dyn = sim.coupling.sample(u)
    out = {"m": m, "steps": DYN_STEPS, "h": DYN_H, "seconds": seconds, **errors(sim, x_dyn)}
    out["last_move"] = moves[-1]
    st = settle(sim, 1.0)  # from the dynamic end state: the same fixed point?
    scale = float(np.linalg.norm(x_dyn - sim.coupling.x_rest, axis=1).max())
    out["distance_to_settled"] = float(
        np.linalg.norm(sim.coupling.sample(st.u) - x_dyn, axis=1).max() / scale
    )
    return out


def plot(res, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5), dpi=110)
    for ax, key, title in (
        (axes[0], "max", "max vertex error / max displacement"),
        (axes[1], "mnorm", "M-norm relative error"),
    ):
        for name, style, label in (
            ("same_mesh", "o-", "simulated body, example on the object's mesh"),
            ("other_mesh", "s-", f"simulated body, example on another mesh (h = {OTHER_H})"),
        ):
            rows = res[name]
            ax.plot([r["m"] for r in rows], [r[key] for r in rows], style, lw=2, label=label)
        rows = res["same_mesh"]
        ax.plot([r["m"] for r in rows], [r[f"trunc_{key}"] for r in rows], "^--",
                label="truncated reconstruction (Eq. 9)")  # fmt: skip
        rows = res["other_mesh"]
        ax.plot([r["m"] for r in rows], [r[f"trunc_{key}"] for r in rows], "v:",
                label="truncation, other mesh")  # fmt: skip
        ax.axhline(0.05, color="gray", ls=":", label="5 %")
        ax.set_xlabel("number of eigenfunctions m")
        ax.set_yscale("log")
        ax.set_title(title)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(
        "Fig. 14: clamped 4x1x1 bar, twist 90 + bend 90 example, alpha = 10, translation removed"
    )
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _res(r: dict) -> str:
    """The residual, marked when the steady state was not reached (then the errors are
    those of a transient state, not of the steady state)."""
    return f"{r['residual']:.1e}" + ("" if r["converged"] else " **not converged**")


def table(rows) -> str:
    out = [
        "| m | body max | body max (u_t) | body M-norm | trunc. max | trunc. M-norm | "
        "dyn. steps | iterations | residual | seconds |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        out.append(
            f"| {r['m']} | {r['max']:.4f} | {r['max_t']:.4f} | {r['mnorm']:.4f} | "
            f"{r['trunc_max']:.4f} | {r['trunc_mnorm']:.4f} | {r['steps']} | "
            f"{r['iterations']} | {_res(r)} | {r['seconds']:.1f} |"
        )
    return "\n".join(out)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--quick", action="store_true", help="m = 2, 14, 30 only, no extras")
    args = p.parse_args(argv)
    ms = (2, 14, 30) if args.quick else M_VALUES
    t0 = time.perf_counter()
    res = {"m_values": list(ms)}
    print("same mesh, alpha = 10")
    res["same_mesh"], surf = sweep(ms)
    scale = res["same_mesh"][0]["max_displacement"]
    res["m14_vs_m30"] = float(np.linalg.norm(surf[14] - surf[30], axis=1).max() / scale)
    print(f"m = 14 vs m = 30: {res['m14_vs_m30']:.4f}")
    print(f"example on another mesh (h = {OTHER_H}), alpha = 10")
    res["other_mesh"], surf_o = sweep(ms, example_h=OTHER_H)
    res["other_m14_vs_m30"] = float(np.linalg.norm(surf_o[14] - surf_o[30], axis=1).max() / scale)
    variants = {}
    if not args.quick:
        for name, kw in (
            ("alpha = 1", {"alpha": 1.0}),
            ("alpha = 3", {"alpha": 3.0}),
            ("alpha = 30", {"alpha": 30.0}),
            ("rotation_invariant = true", {"rotation_invariant": True}),
            ("twist 45 + bend 45", {"twist": 45.0, "bend": 45.0}),
            ("linear material", {"model": "linear"}),
        ):
            print(name)
            variants[name] = sweep((14,), **kw)[0][0]
        print("dynamic check")
        res["dynamic"] = dynamic_check(14)
        print(res["dynamic"])
    res["variants"] = variants
    res["seconds"] = time.perf_counter() - t0
    info = machine()
    res["machine"] = info
    with open(os.path.join(HERE, "fig14.json"), "w") as f:
        json.dump(res, f, indent=1, default=float)
    plot(res, os.path.join(HERE, "fig14.png"))
    cmd = "python bench/fig14.py" + (" --quick" if args.quick else "")
    r0 = res["same_mesh"][0]
    umax_t = scale * r0["max"] / r0["max_t"]
    var = "\n".join(
        f"| {k} | {v['max']:.4f} | {v['max_t']:.4f} | {v['mnorm']:.4f} | {v['trunc_max']:.4f} | "
        f"{v['iterations']} | {_res(v)} | {v['max_displacement']:.3f} |"
        for k, v in variants.items()
    )
    dyn = res.get("dynamic")
    dyn_text = (
        ""
        if dyn is None
        else (
            f"Convergence check (m = 14): the pure pipeline, {dyn['steps']} backward-Euler steps "
            f"of {dyn['h']} s from rest (no static iteration), ends with max error "
            f"{dyn['max']:.4f}, M-norm {dyn['mnorm']:.4f}, last step moving "
            f"{dyn['last_move']:.1e} m; settling from there moves the surface by "
            f"{dyn['distance_to_settled']:.1e} of its max displacement.\n"
        )
    )
    body = f"""## Fig. 14: simulated bar vs number of eigenfunctions (`bench/fig14.py`)

Machine: {info["cpu"]}, {info["cores"]} cores, shared with other jobs, Python {info["python"]};
{info["date"]}. One process. Command: `{cmd}` ({res["seconds"]:.0f} s).

Experiment (`fem_lb/bench/fig14.py`): the 4 x 1 x 1 cuboid bar, h = 0.25
({r0["surface_vertices"]} surface vertices, {r0["dofs"]} DOFs), clamped at x = 0, no gravity,
stable neo-Hookean E = 1e6, nu = 0.3, alpha = 10, `rotation_invariant = false`; one example,
the bar twisted by 90 degrees then bent by 90 degrees about y (`deform = {{type =
"twist_bend"}}`, relative to the clamped end; max displacement {scale:.3f}), on the object's
own mesh (identity) or on another mesh, h = {OTHER_H} (registered, "coupled"). Built as a scene and
run with the pipeline (`Simulation`'s interpolator, surface coupling and body) to the steady
state: 40 backward-Euler steps of 0.05 s from rest, then the quasi-static map (control target
of the current state, `SoftBody.solve_static`) with Anderson acceleration until max|G(u) - u|
<= 1e-8 of the max displacement ("residual"; m = 2 stops at 400 iterations). Errors of the
body's surface against the analytic example pose on the same vertices, translation removed:
"max" = max vertex error / max example displacement (clamped frame), "max (u_t)" = the same
over the max displacement with its translation removed too ({umax_t:.3f} instead of
{scale:.3f}), "M-norm" = LB-mass norm relative to the example
displacement's (translation removed). "trunc." = the truncated reconstruction (Eq. 9) of the
example's coefficients, the quantity of `tests/test_shape_space.py::test_fig14_...`.

![error vs m](bench/fig14.png)

Example on the object's mesh:

{table(res["same_mesh"])}

Example on another mesh (h = {OTHER_H}, registered):

{table(res["other_mesh"])}

m = 14 against m = 30 (the paper's "visually identical"): max vertex distance
{res["m14_vs_m30"]:.4f} of the max displacement (other mesh: {res["other_m14_vs_m30"]:.4f}).

Variants at m = 14 (example on the object's mesh; alpha = 10 unless named):

| variant | body max | max (u_t) | M-norm | trunc. max | its | residual | max displ. |
|---|---:|---:|---:|---:|---:|---:|---:|
{var}

Rows marked **not converged** stopped at 400 iterations above the 1e-8 residual: their errors
are not those of a steady state (m = 2 on the object's mesh is within 6e-8, its error stable
to 1e-4; alpha = 30 and m = 2 on the other mesh are not: with large alpha the modes the
control does not prescribe relax by about 1/(1 + alpha) per static iteration and Anderson
acceleration stalls).

{dyn_text}"""
    write_section(os.path.join(ROOT, "BENCHMARKS.md"), "fig14", body)
    print(table(res["same_mesh"]))


if __name__ == "__main__":
    sys.exit(main())
