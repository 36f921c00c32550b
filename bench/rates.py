"""Fitted convergence rates of the LB eigenvalues (the cases tests/test_spectra.py asserts).

Run: ``.venv/bin/python bench/rates.py``; writes the ``rates`` section of BENCHMARKS.md
(``--json PATH``: the rows as JSON too).
"""

import sys
import time

import fem_lb  # noqa: F401  (dolfinx_solver first; one BLAS thread)
from fem_lb.bench.common import Report, markdown_table
from fem_lb.bench.rates import HEMISPHERE_H, rates_rows


def table(rows):
    return markdown_table(
        ["case", "h", "max rel. error (first k)", "fitted rate", "asserted"],
        [[f"{r['label']} (k = {r['k']})", ", ".join(map(str, r["sizes"])),
          ", ".join(f"{e:.2e}" for e in r["errors"]), f"{r['rate']:.2f}",
          "—" if r["minimum"] is None else f"≥ {r['minimum']}"] for r in rows],
        "lllrr",
    )  # fmt: skip


def main(argv=None):
    rep = Report(__file__, argv, description=__doc__, json_file=False)
    t0 = time.perf_counter()
    res = rates_rows()
    seconds = time.perf_counter() - t0
    rep.save({**res, "seconds": seconds})
    body = f"""{rep.header("Convergence rates", f" ({seconds:.0f} s)")}
The same cases are asserted in `tests/test_spectra.py` (serial and `mpiexec -n 2`).

{table(res["rows"])}

Hemisphere (open, Neumann), P2 on order-2 geometry, h = {HEMISPHERE_H}: λ = l(l+1) with
multiplicity l+1 (l = 1..4), max relative error {res["hemisphere_error"]:.2e}.
"""
    rep.write_section(body)
    print(body)


if __name__ == "__main__":
    sys.exit(main())
