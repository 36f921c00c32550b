"""LB spectra: error vs time on unit spheres, fem-lb against LaPy and robust_laplacian.

Run: ``make bench`` or ``.venv/bin/python bench/spectra.py [--quick] [--repeat N]``.
Writes the ``spectra`` section of BENCHMARKS.md, bench/spectra.png and bench/spectra.json.
"""

import json
import os
import sys

import fem_lb  # noqa: F401  (dolfinx_solver first; one BLAS thread)
from fem_lb.bench.common import Report, markdown_table, new_figure, save_figure
from fem_lb.bench.spectra import (
    LARGE_K,
    N_EIGS,
    REPEAT,
    large_rows,
    phase_rows,
    spectra_rows,
    versus_rows,
)


def plot(res, path):
    rows = res["rows"]
    fig = new_figure(8, 5.5)
    ax = fig.subplots()
    for m in dict.fromkeys(r["method"] for r in rows):
        rs = sorted((r for r in rows if r["method"] == m), key=lambda r: r["n_vertices"])
        peer = not m.startswith("fem-lb")
        ax.loglog([r["seconds"] for r in rs], [r["max_rel_error"] for r in rs],
                  "s--" if peer else "o-", label=m, lw=1.5 if peer else 2)  # fmt: skip
    ax.set_xlabel("seconds (mesh arrays to eigenpairs, median, 1 process)")
    ax.set_ylabel(f"max relative error, first {N_EIGS} nonzero eigenvalues")
    ax.set_title("Unit sphere, unstructured gmsh meshes (~0.7k, 2.7k, 10.7k, 42.6k vertices)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    save_figure(fig, path)


def table(rows):
    return markdown_table(
        ["method", "vertices", "P", "geom. order", "max rel. error",
         "seconds total (median / mean)", "seconds solve only (median / mean)"],
        [[r["method"], r["n_vertices"], r["degree"], r["geometry_order"],
          f"{r['max_rel_error']:.3e}", f"{r['seconds']:.3f} / {r['seconds_mean']:.3f}",
          f"{r['solve_seconds']:.3f} / {r['solve_seconds_mean']:.3f}"]
         for r in sorted(rows, key=lambda r: (r["n_vertices"], r["method"]))],
        "lrrrrrr",
    )  # fmt: skip


def _cpu(r, key):
    return "" if r.get(key) is None else f"{r[key]:.3f}"


def versus_table(rows):
    return markdown_table(
        ["vertices", "fem-lb P1 s (median / mean)", "LaPy+CHOLMOD s (median / mean)",
         "ratio (median / mean)", "CPU s fem-lb / LaPy (median)", "CPU ratio",
         "fem-lb error", "LaPy error", "target ratio <= 1"],
        [[r["n_vertices"], f"{r['seconds']:.3f} / {r['seconds_mean']:.3f}",
          f"{r['peer_seconds']:.3f} / {r['peer_seconds_mean']:.3f}",
          f"{r['ratio']:.2f} / {r['ratio_mean']:.2f}",
          f"{_cpu(r, 'cpu_seconds')} / {_cpu(r, 'peer_cpu_seconds')}",
          "" if r.get("ratio_cpu") is None else f"{r['ratio_cpu']:.2f}",
          f"{r['max_rel_error']:.3e}", f"{r['peer_max_rel_error']:.3e}",
          "**met**" if r["ratio"] <= 1.0 and r["ratio_mean"] <= 1.0 else "**missed**"]
         for r in rows],
        "rrrrrrrrl",
    )  # fmt: skip


PHASES = ("dolfinx_mesh", "dolfinx_assembly", "arrays_assembly", "factorisation", "eps",
          "inertia_reused", "inertia_mumps", "total")  # fmt: skip


def phase_table(rows):
    return markdown_table(
        ["vertices", *PHASES],
        [[r["n_vertices"], *(f"{r[p]:.3f}" for p in PHASES)] for r in rows],
        "r" * (len(PHASES) + 1),
    )


def large_table(rows):
    def cell(v, fmt):
        return "" if v is None else format(v, fmt)

    return markdown_table(
        ["method", "vertices", "k", "seconds", "CPU seconds", "of which mesh object (CPU)",
         "peak memory (MB)", "max rel. error", "verified", "failure"],
        [[r["method"], r["n_vertices"], r["k"], cell(r["seconds"], ".2f"),
          cell(r.get("cpu_seconds"), ".2f"),
          f"{cell(r.get('mesh_seconds'), '.2f')} ({cell(r.get('mesh_cpu_seconds'), '.2f')})",
          cell(r["peak_mb"], ".0f"), cell(r["max_rel_error"], ".3e"),
          "yes" if r["verified"] else "no", r["failure"] or ""] for r in rows],
        "lrrrrrrrll",
    )  # fmt: skip


#: ``--p1-vs-lapy``: only the P1 rows and the peers (the fem-lb P2/P3 variants skipped)
P1_VS_LAPY = ["fem-lb P1", "fem-lb P1 (no inertia check)", "LaPy+CHOLMOD"]


def main(argv=None):
    argv = list(sys.argv[1:] if argv is None else argv)
    p1_only = "--p1-vs-lapy" in argv
    large_only = "--large-only" in argv
    argv = [a for a in argv if a not in ("--p1-vs-lapy", "--large-only")]
    rep = Report(__file__, argv, description=__doc__, quick="the smallest spheres only",
                 repeat=REPEAT, repeat_help="timed runs of each method (median)")  # fmt: skip
    if large_only:  # rerun only the 200k sphere into the last run's JSON
        with open(rep.root / "bench" / "spectra.json") as f:
            last = json.load(f)
        last.pop("machine", None)
        last["large"] = large_rows()
        last["large_load_average"] = os.getloadavg()
        return _write(rep, last, p1_only=last.get("p1_only", False), large_rerun=True)
    load = [os.getloadavg()]
    rows = spectra_rows(quick=rep.quick, repeat=rep.repeat, methods=P1_VS_LAPY if p1_only else None)
    versus = versus_rows(rows)
    phases = phase_rows((10700,) if rep.quick else (10700, 42600))
    large = [] if rep.quick else large_rows()
    load.append(os.getloadavg())
    res = {"rows": rows, "versus": versus, "phases": phases, "large": large,
           "load_average": load, "p1_only": p1_only}  # fmt: skip
    return _write(rep, res, p1_only=p1_only)


def _write(rep, res, *, p1_only, large_rerun=False):
    rows, versus, phases, large, load = (
        res[k] for k in ("rows", "versus", "phases", "large", "load_average")
    )
    rep.save(res, {"spectra.png": plot})
    head = rep.header(
        "Laplace–Beltrami spectra",
        (" `--p1-vs-lapy` (only the P1 rows and the peers)" if p1_only else "")
        + f" (round robin, {rep.repeat} timed runs of each method after a warm-up, one process;"
        f" 1-minute load average {load[0][0]:.1f} at the start, {load[1][0]:.1f} at the end)",
    )
    rerun = (
        f"Rerun alone (`--large-only`; 1-minute load average {res['large_load_average'][0]:.1f}"
        " at its end). "
        if large_rerun
        else ""
    )
    large_text = (
        f"""
### A 200k-vertex sphere, k = {LARGE_K}

{rerun}Each method in its own process from the mesh arrays (fem-lb: `from_arrays` merging and
validation, assembly, solve, inertia check; LaPy: `TriaMesh`, `Solver`, `eigs`), one run,
timed after the imports; "of which mesh object" is `from_arrays` / `TriaMesh`; CPU seconds
are the process time (the fairer number on a loaded machine); peak memory is the process's
maximum resident set (Python, libraries and mesh included); error against l(l+1) over the
first {LARGE_K} nonzero eigenvalues.

{large_table(large)}
"""
        if large
        else ""
    )
    loads = [x[0] for x in load] + [res.get("large_load_average", [0.0])[0]]
    loaded = (
        f"**Loaded machine** (1-minute load average up to {max(loads):.1f} on"
        f" {os.cpu_count()} cores): wall times are inflated several fold and noisy; compare"
        " the CPU (process) times and the ratios within the run.\n\n"
        if max(loads) > (os.cpu_count() or 1)
        else ""
    )
    rep.write_section(f"""{head}

{loaded}Error: max relative error of the first {N_EIGS} nonzero eigenvalues against l(l+1).
"Total" is from the mesh arrays to the eigenpairs (assembly included, for every method);
"solve only" starts from assembled matrices; CPU seconds are process times of the same
runs (one thread each; on a loaded machine the fairer comparison). Peers: LaPy (FEM, CHOLMOD through
cholespy), robust_laplacian (intrinsic Delaunay, lumped mass) with scipy `eigsh`.
"fem-lb P1" includes the inertia count that proves no eigenvalue was skipped; "no inertia
check" is the like-for-like comparison with the peers, which do not check. fem-lb P1 on
flat triangles is assembled from the arrays (cotangent formula straight into PETSc AIJ,
no DOLFINx mesh); its shift-and-invert is PETSc's Cholesky with METIS nested dissection
and its inertia count refactorises that Cholesky numerically at the count's shift (from
100k degrees of freedom a fresh MUMPS LDL^T; docs/design/spectra.md).

### fem-lb P1 (verified) against LaPy+CHOLMOD, total time

{versus_table(versus)}

### Where the time goes (fem-lb P1, medians of 3, seconds)

`dolfinx_mesh` + `dolfinx_assembly` is the set-up the arrays assembly replaced;
`inertia_mumps` the fresh MUMPS count the reused factorisation replaced.

{phase_table(phases)}
{large_text}
![error vs time](bench/spectra.png)

{table(rows)}
""")
    print(versus_table(versus))
    print(phase_table(phases))
    if large:
        print(large_table(large))
    print(table(rows))


if __name__ == "__main__":
    sys.exit(main())
