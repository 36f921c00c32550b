"""Paper Fig. 14: reconstruction error of the simulated bar vs the number of eigenfunctions.

Run: ``.venv/bin/python bench/fig14.py [--quick]`` (serial). Writes the ``fig14`` section of
BENCHMARKS.md, bench/fig14.png and bench/fig14.json. The experiment and the error
definitions are in :mod:`fem_lb.bench.fig14`.
"""

import sys

import fem_lb  # noqa: F401  (dolfinx_solver first; one BLAS thread)
from fem_lb.bench.common import Report, markdown_table, new_figure, save_figure
from fem_lb.bench.fig14 import OTHER_H, fig14_rows


def plot(res, path):
    fig = new_figure(11, 4.5)
    axes = fig.subplots(1, 2)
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
    save_figure(fig, path)


def _res(r: dict) -> str:
    """The residual, marked when the steady state was not reached (then the errors are
    those of a transient state, not of the steady state)."""
    return f"{r['residual']:.1e}" + ("" if r["converged"] else " **not converged**")


def table(rows) -> str:
    return markdown_table(
        ["m", "body max", "body max (u_t)", "body M-norm", "trunc. max", "trunc. M-norm",
         "dyn. steps", "iterations", "residual", "seconds"],
        [[r["m"], *(f"{r[k]:.4f}" for k in ("max", "max_t", "mnorm", "trunc_max", "trunc_mnorm")),
          r["steps"], r["iterations"], _res(r), f"{r['seconds']:.1f}"] for r in rows],
        "r" * 10,
    )  # fmt: skip


def variants_table(variants) -> str:
    return markdown_table(
        ["variant", "body max", "max (u_t)", "M-norm", "trunc. max", "its", "residual",
         "max displ."],
        [[k, *(f"{v[c]:.4f}" for c in ("max", "max_t", "mnorm", "trunc_max")), v["iterations"],
          _res(v), f"{v['max_displacement']:.3f}"] for k, v in variants.items()],
        "l" + "r" * 7,
    )  # fmt: skip


def _progress(line: str) -> None:
    print(line, flush=True)


def main(argv=None):
    rep = Report(__file__, argv, description=__doc__, quick="m = 2, 14, 30 only, no extras")
    res = fig14_rows(quick=rep.quick, log=_progress)
    rep.save(res, {"fig14.png": plot})
    r0 = res["same_mesh"][0]
    scale = r0["max_displacement"]
    umax_t = scale * r0["max"] / r0["max_t"]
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
    head = rep.header(
        "Fig. 14: simulated bar vs number of eigenfunctions", f" ({res['seconds']:.0f} s)"
    )
    body = f"""{head} One process.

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

{variants_table(res["variants"])}

Rows marked **not converged** stopped at 400 iterations above the 1e-8 residual: their errors
are not those of a steady state (m = 2 on the object's mesh is within 6e-8, its error stable
to 1e-4; alpha = 30 and m = 2 on the other mesh are not: with large alpha the modes the
control does not prescribe relax by about 1/(1 + alpha) per static iteration and Anderson
acceleration stalls).

{dyn_text}"""
    rep.write_section(body)
    print(table(res["same_mesh"]))


if __name__ == "__main__":
    sys.exit(main())
