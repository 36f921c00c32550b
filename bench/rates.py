"""Fitted convergence rates of the LB eigenvalues (the cases tests/test_spectra.py asserts).

Run: ``.venv/bin/python bench/rates.py``; writes the ``rates`` section of BENCHMARKS.md.
"""

import os
import time

# isort: off
import fem_lb  # noqa: F401  (first: dolfinx_solver, one BLAS thread)
import numpy as np
import scipy.linalg

# isort: on
from fem_lb.bench.common import machine, write_section
from fem_lb.geometry import from_meshio
from fem_lb.meshes import hard, primitives
from fem_lb.meshes.exact import rectangle_eigenvalues, sphere_eigenvalues
from fem_lb.spectra import eigenpairs

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ROTATION = scipy.linalg.expm(np.array([[0, -0.3, 0.7], [0.3, 0, -1.1], [-0.7, 1.1, 0]]))


CASES = [
    # label, mesh factory(h), degree, sizes, exact, asserted minimum rate
    (
        "unit sphere, P1 flat",
        lambda h: primitives.sphere(h=h),
        1,
        [0.4, 0.2, 0.1],
        sphere_eigenvalues(3),
        1.8,
    ),
    (
        "unit sphere, P2 on order-2 geometry",
        lambda h: primitives.sphere(h=h, order=2),
        2,
        [0.6, 0.4, 0.2],
        sphere_eigenvalues(3),
        2.8,
    ),
    (
        "unit sphere, P3 on order-3 geometry",
        lambda h: primitives.sphere(h=h, order=3),
        3,
        [0.6, 0.45, 0.3],
        sphere_eigenvalues(3),
        3.6,
    ),
    (
        "unit sphere, P3 on flat triangles",
        lambda h: primitives.sphere(h=h),
        3,
        [0.4, 0.2],
        sphere_eigenvalues(2),
        None,
    ),
    (
        "rotated Neumann rectangle 1x0.6, P1",
        lambda h: primitives.rectangle(1.0, 0.6, h=h, rotation=ROTATION),
        1,
        [0.2, 0.1, 0.05],
        rectangle_eigenvalues(1.0, 0.6, 10),
        1.8,
    ),
    (
        "rotated Neumann rectangle 1x0.6, P3",
        lambda h: primitives.rectangle(1.0, 0.6, h=h, rotation=ROTATION),
        3,
        [0.15, 0.1, 0.075],
        rectangle_eigenvalues(1.0, 0.6, 10),
        5.0,
    ),
    (
        "non-Delaunay rectangle (270 deg), P1",
        lambda h: hard.non_delaunay_rectangle(1.0, 1.0, h=h, anisotropy=2.0),
        1,
        [0.04, 0.02, 0.01],
        rectangle_eigenvalues(1.0, 1.0, 6),
        1.8,
    ),
]


def main():
    lines = [
        "| case | h | max rel. error (first k) | fitted rate | asserted |",
        "|---|---|---|---:|---:|",
    ]
    t0 = time.perf_counter()
    for label, make, degree, sizes, exact, minimum in CASES:
        errs = []
        for h in sizes:
            spec = eigenpairs(from_meshio(make(h)), exact.size, degree=degree)
            errs.append(float(np.max(np.abs(spec.eigenvalues - exact) / exact)))
        rate = float(np.polyfit(np.log(sizes), np.log(errs), 1)[0])
        lines.append(
            f"| {label} (k = {exact.size}) | {', '.join(map(str, sizes))} | "
            f"{', '.join(f'{e:.2e}' for e in errs)} | {rate:.2f} | "
            f"{'≥ ' + str(minimum) if minimum else '—'} |"
        )
    hemi = eigenpairs(from_meshio(primitives.hemisphere(h=0.15, order=2)), 14, degree=2)
    ex = sphere_eigenvalues(4, lambda d: d + 1)
    herr = float(np.max(np.abs(hemi.eigenvalues - ex) / ex))
    info = machine()
    body = f"""## Convergence rates (`bench/rates.py`)

Machine: {info["cpu"]}, {info["cores"]} cores; {info["date"]}. Command:
`python bench/rates.py` ({time.perf_counter() - t0:.0f} s). The same cases are asserted in
`tests/test_spectra.py` (serial and `mpiexec -n 2`).

{chr(10).join(lines)}

Hemisphere (open, Neumann), P2 on order-2 geometry, h = 0.15: λ = l(l+1) with
multiplicity l+1 (l = 1..4), max relative error {herr:.2e}.
"""
    write_section(os.path.join(ROOT, "BENCHMARKS.md"), "rates", body)
    print(body)


if __name__ == "__main__":
    main()
