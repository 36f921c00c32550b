"""LB spectra: error vs time on unit spheres, fem-lb against LaPy and robust_laplacian.

Run: ``make bench`` or ``.venv/bin/python bench/spectra.py [--quick] [--repeat N]``.
Writes the ``spectra`` section of BENCHMARKS.md, bench/spectra.png and bench/spectra.json.
"""

import argparse
import json
import os
import sys

import fem_lb  # noqa: F401  (dolfinx_solver first)
from fem_lb.bench.common import machine, write_section
from fem_lb.bench.spectra import N_EIGS, spectra_rows

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)


def plot(rows, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 5.5), dpi=110)
    methods = list(dict.fromkeys(r["method"] for r in rows))
    for m in methods:
        rs = sorted((r for r in rows if r["method"] == m), key=lambda r: r["n_vertices"])
        peer = not m.startswith("fem-lb")
        ax.loglog(
            [r["seconds"] for r in rs],
            [r["max_rel_error"] for r in rs],
            "s--" if peer else "o-",
            label=m,
            lw=1.5 if peer else 2,
        )
    ax.set_xlabel("seconds (mesh arrays to eigenpairs, median, 1 process)")
    ax.set_ylabel(f"max relative error, first {N_EIGS} nonzero eigenvalues")
    ax.set_title("Unit sphere, unstructured gmsh meshes (~0.7k, 2.7k, 10.7k, 42.6k vertices)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def table(rows):
    out = [
        "| method | vertices | P | geom. order | max rel. error | seconds (total) | "
        "seconds (solve only) |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for r in sorted(rows, key=lambda r: (r["n_vertices"], r["method"])):
        out.append(
            f"| {r['method']} | {r['n_vertices']} | {r['degree']} | "
            f"{r['geometry_order']} | {r['max_rel_error']:.3e} | {r['seconds']:.3f} | "
            f"{r['solve_seconds']:.3f} |"
        )
    return "\n".join(out)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--quick", action="store_true", help="the smallest spheres only")
    p.add_argument("--repeat", type=int, default=3)
    args = p.parse_args(argv)
    rows = spectra_rows(quick=args.quick, repeat=args.repeat)
    info = machine()
    with open(os.path.join(HERE, "spectra.json"), "w") as f:
        json.dump({"machine": info, "rows": rows}, f, indent=1)
    plot(rows, os.path.join(HERE, "spectra.png"))
    cmd = "python bench/spectra.py" + (" --quick" if args.quick else "")
    body = f"""## Laplace–Beltrami spectra (`bench/spectra.py`)

Machine: {info["cpu"]}, {info["cores"]} cores (shared), Python {info["python"]},
DOLFINx {info["dolfinx"]}, PETSc {info["petsc"]}, SLEPc {info["slepc"]}; {info["date"]}.
Command: `{cmd}` (median of {args.repeat} runs, one process).

Error: max relative error of the first {N_EIGS} nonzero eigenvalues against l(l+1).
"Total" is from the mesh arrays to the eigenpairs (assembly included, for every method);
"solve only" starts from assembled matrices. Peers: LaPy (FEM, CHOLMOD through
cholespy), robust_laplacian (intrinsic Delaunay, lumped mass) with scipy `eigsh`.
"fem-lb P1" includes the inertia count that proves no eigenvalue was skipped; "no inertia
check" is the like-for-like comparison with the peers, which do not check.

![error vs time](bench/spectra.png)

{table(rows)}
"""
    write_section(os.path.join(ROOT, "BENCHMARKS.md"), "spectra", body)
    print(table(rows))


if __name__ == "__main__":
    sys.exit(main())
