"""Paper Table 1: every row (model, #DOFs, #V(obj), #Eigen, t_interp, t_tot) beside ours.

Run: ``.venv/bin/python bench/table1.py [--quick]`` (serial, one process). Writes the
``table1`` section of BENCHMARKS.md and bench/table1.json (the JSON of
``fem-lb bench table1 --json PATH``). The scenes of the rows are in :mod:`fem_lb.bench.table1`.
"""

import sys

import fem_lb  # noqa: F401  (dolfinx_solver first; one BLAS thread)
from fem_lb.bench.common import Report, markdown_table
from fem_lb.bench.table1 import TARGET_SPEEDUP, table1_rows


def table(rows) -> str:
    return markdown_table(
        ["model", "#DOFs (paper)", "#V(obj) (paper)", "#Eigen", "t_interp mean / median",
         "t_tot mean / median", "t_tot CPU mean", "paper t_interp / t_tot",
         "paper / ours (mean)", "paper / ours (CPU)", "reg."],
        [[r["model"], f"{r['dofs']} ({r['paper_dofs']}, {r['dofs_rel']:+.0%})",
          f"{r['surface_vertices']} ({r['paper_surface_vertices']})", r["eigen"],
          f"{r['t_interp_mean_ms']:.2f} / {r['t_interp_median_ms']:.2f}",
          f"{r['t_tot_mean_ms']:.2f} / {r['t_tot_median_ms']:.2f}",
          f"{r['t_tot_cpu_mean_ms']:.2f}",
          f"{r['paper_t_interp_ms']:g} / {r['paper_t_tot_ms']:g}",
          f"{r['speedup_mean']:.1f}x" + ("" if r["met"] else " **missed**"),
          f"{r['speedup_cpu_mean']:.1f}x", r["registration"]] for r in rows],
        "lrrrrrrrrrl",
    )  # fmt: skip


def _progress(line: str) -> None:
    print(line, flush=True)


def main(argv=None):
    rep = Report(__file__, argv, description=__doc__, quick="12 timed steps a row, not 50")
    res = table1_rows(quick=rep.quick, log=_progress)
    rep.save(res)
    rows = res["rows"]
    met = sum(r["met"] for r in rows)
    body = "\n\n".join([
        rep.header("Paper Table 1, every row", " (one process)"),
        f"Times in ms per step of h = 0.005 s over {res['steps']} steps after 2 warm-up steps "
        "(`t_tot` includes `t_interp`), mean and median of the wall time, and the mean CPU "
        "time of the process per step (the machine is shared by other jobs: the wall times "
        "include their load); the paper's on one core of a 2.8 GHz "
        f"Core i5. Target: every row at least {TARGET_SPEEDUP:g}x faster than the paper's "
        f"t_tot by the mean: **{met} of {len(rows)} rows met**. The bars are the `step` "
        "bench's scenes; every other model is a procedural stand-in of `fem_lb.meshes` "
        "(docs/gallery/README.md) meshed at the paper's #DOFs (within 10 %) and #V(obj) with "
        "its examples posed and meshed independently; `reg.` is the registration (`none`: "
        "the examples' own eigenfunctions, where the automatic correspondences are refused "
        "or were not tried; `coupled`: registered, automatically unless the scene gives "
        "correspondences).",
        table(rows),
    ])  # fmt: skip
    rep.write_section(body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
