"""LB spectra: error vs time on unit spheres, fem-lb against LaPy and robust_laplacian.

Run: ``make bench`` or ``.venv/bin/python bench/spectra.py [--quick] [--repeat N]``.
Writes the ``spectra`` section of BENCHMARKS.md, bench/spectra.png and bench/spectra.json.
"""

import sys

import fem_lb  # noqa: F401  (dolfinx_solver first; one BLAS thread)
from fem_lb.bench.common import Report, markdown_table, new_figure, save_figure
from fem_lb.bench.spectra import N_EIGS, REPEAT, spectra_rows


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
        ["method", "vertices", "P", "geom. order", "max rel. error", "seconds (total)",
         "seconds (solve only)"],
        [[r["method"], r["n_vertices"], r["degree"], r["geometry_order"],
          f"{r['max_rel_error']:.3e}", f"{r['seconds']:.3f}", f"{r['solve_seconds']:.3f}"]
         for r in sorted(rows, key=lambda r: (r["n_vertices"], r["method"]))],
        "lrrrrrr",
    )  # fmt: skip


def main(argv=None):
    rep = Report(__file__, argv, description=__doc__, quick="the smallest spheres only",
                 repeat=REPEAT, repeat_help="timed runs of each method (median)")  # fmt: skip
    rows = spectra_rows(quick=rep.quick, repeat=rep.repeat)
    rep.save({"rows": rows}, {"spectra.png": plot})
    head = rep.header("Laplace–Beltrami spectra", f" (median of {rep.repeat} runs, one process)")
    rep.write_section(f"""{head}

Error: max relative error of the first {N_EIGS} nonzero eigenvalues against l(l+1).
"Total" is from the mesh arrays to the eigenpairs (assembly included, for every method);
"solve only" starts from assembled matrices. Peers: LaPy (FEM, CHOLMOD through
cholespy), robust_laplacian (intrinsic Delaunay, lumped mass) with scipy `eigsh`.
"fem-lb P1" includes the inertia count that proves no eigenvalue was skipped; "no inertia
check" is the like-for-like comparison with the peers, which do not check.

![error vs time](bench/spectra.png)

{table(rows)}
""")
    print(table(rows))


if __name__ == "__main__":
    sys.exit(main())
