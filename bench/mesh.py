"""Tetrahedralization: time and quality against surface size, and the precompute of a
surface-file object with three examples of other meshes (wall and CPU time per stage).

Run: ``.venv/bin/python bench/mesh.py [--quick] [--repeat N]`` (or ``fem-lb bench mesh``).
Writes the ``mesh`` section of BENCHMARKS.md and bench/mesh.json.
"""

import fem_lb  # noqa: F401  (dolfinx_solver first; one BLAS thread)
from fem_lb.bench.common import Report, markdown_table
from fem_lb.bench.mesh import PRECOMPUTE_EXAMPLES, REPEAT, mesh_rows


def table(rows):
    return markdown_table(
        ["surface vertices", "mesher", "used", "h", "tets", "tet vertices", "volume rel. error",
         "min dihedral (deg)", "mean s", "median s"],
        [[r["surface_vertices"], r["mesher"], r["used"], f"{r['h']:.4f}", r["tets"],
          r["tet_vertices"], f"{r['volume_rel_error']:.2e}", f"{r['min_dihedral_deg']:.1f}",
          f"{r['mean_seconds']:.3f}", f"{r['median_seconds']:.3f}"] for r in rows],
        "rlrrrrrrrr",
    )  # fmt: skip


def precompute_table(p):
    stages = [
        ("tets", "surface -> tets (read, diagnose, gmsh, boundary check)"),
        ("object_spectrum", "object spectrum (m = 14, on the user surface)"),
        ("registration", "registration (3 examples)"),
        ("examples", "example spectra (m + 8), projection, interpolator"),
        ("total", "**total**"),
    ]
    t = p["times"]

    def cell(s):
        return f"{s['mean']:.2f} ± {s['sem']:.2f}"

    rows = [[label, cell(t[k]["wall"]), f"{t[k]['wall']['median']:.2f}", cell(t[k]["cpu"]),
             f"{t[k]['cpu']['median']:.2f}"] for k, label in stages]  # fmt: skip
    rows.append(["(apart, one run) surface-volume coupling: kernel transfer",
                 f"{p['coupling_seconds']:.2f}", "", "", ""])  # fmt: skip
    return markdown_table(
        ["stage", "wall mean ± s.e. (s)", "wall median", "CPU mean ± s.e. (s)", "CPU median"],
        rows,
        "lrrrr",
    )


def main(argv=None):
    rep = Report(__file__, argv, description=__doc__, quick="the smallest sphere, a 2.7k object",
                 repeat=REPEAT, repeat_help="timed runs (meshers, precompute)")  # fmt: skip
    res = mesh_rows(quick=rep.quick, repeat=rep.repeat)
    rep.save(res)
    p = res["precompute"]
    exs = ", ".join(f"{h:g}/{length:g}" for h, length, _ in PRECOMPUTE_EXAMPLES)
    head = rep.header("Tetrahedralization", f" ({rep.repeat} runs each, one process)")
    corr = ", ".join(
        f"{a:.2f}/{b:.2f}"
        for a, b in zip(p["median_correlation"], p["min_correlation"], strict=True)
    )
    rep.write_section(f"""{head}

`fem_lb.geometry.tetrahedralize` on unit spheres (gmsh surfaces): gmsh (HXT, the surface
kept), fTetWild (`pytetwild`, quality `default`) forced, and `auto` on the sphere with
one triangle removed (a hole: fTetWild). Time from the arrays to the checked tets
(diagnosis included); the volume error is against 4/3 pi (the polygonal surface's own
error included).

{table(res["rows"])}

Precompute of a surface-file object: a {p["surface_vertices"]}-vertex OBJ bar 4 x 1 x 1 ->
{p["tets"]} tets ({p["tet_vertices"]} vertices, {p["mesher"]}) -> its LB spectrum on its own
surface -> three OBJ examples of other meshes and sizes (h/length {exs}; twist, bend,
s_shape; {", ".join(str(v) for v in p["example_vertices"])} vertices) registered
(`coupled`, 16 box correspondences; per-mode correlation median/min {corr}) -> projection.
One process, no cache (target: 10 s), {p["runs"]} runs; load average (1 min) {p["load_1min"][0]:.1f}
before, {p["load_1min"][1]:.1f} after: above about 1 the wall times include waiting for the
other processes, and the CPU times (this process's, `time.process_time`) are the fair
measure. The coupling of the user surface to the tets (the
kernel transfer of Sec. 5.3, `fem_lb/control/transfer.py`, built by every simulation with
kernel transfer) is timed apart: it grows with interior vertices times surface vertices
within its radius.

{precompute_table(p)}
""")


if __name__ == "__main__":
    main()
