"""Tetrahedralization benchmark kernel: time and quality against surface size (gmsh and
fTetWild), and the precompute of a surface-file object (surface -> tets -> spectra ->
registration -> projection) with three examples of other meshes. Serial (``COMM_SELF``).
"""

from __future__ import annotations

import statistics
import tempfile
import time
import tomllib
from pathlib import Path
from typing import Any

import meshio
import numpy as np
from mpi4py import MPI

from fem_lb.control import SurfaceCoupling
from fem_lb.geometry import boundary_of_tetrahedra, tetrahedralize
from fem_lb.interpolation import ExampleInterpolator
from fem_lb.meshes import BENCH_SPHERE_SIZES, sphere
from fem_lb.meshes.bars import cuboid_bar
from fem_lb.scene import parse_scene
from fem_lb.shape_space import ShapeBasis
from fem_lb.simulation.examples import ExampleFactory
from fem_lb.simulation.mesh_sources import read_object
from fem_lb.spectra import eigenpairs

__all__ = [
    "MESHERS_RUN",
    "PRECOMPUTE_EXAMPLES",
    "PRECOMPUTE_H",
    "REPEAT",
    "TETWILD_MAX",
    "mesh_rows",
    "precompute_row",
    "tetrahedralize_rows",
]

#: default number of timed runs (``--repeat``)
REPEAT = 3
#: meshers timed on every sphere (``auto`` on a sphere with one hole: fTetWild)
MESHERS_RUN = ("gmsh", "tetwild", "auto (hole)")
#: largest sphere (vertices) fTetWild runs on (its time grows fastest)
TETWILD_MAX = 700
#: mesh size of the precompute object's 4 x 1 x 1 bar surface (about 10k vertices)
PRECOMPUTE_H = 0.047
#: the examples of the precompute: (mesh size, length, deform) of a cuboid bar surface
PRECOMPUTE_EXAMPLES = (
    (0.08, 4.0, '{ type = "twist", angle = 90.0 }'),
    (0.06, 2.0, '{ type = "bend", angle = 45.0, axis = "z" }'),
    (0.1, 8.0, '{ type = "s_shape", angle = 30.0, axis = "y" }'),
)


def _arrays(mesh: meshio.Mesh) -> tuple[np.ndarray, np.ndarray]:
    return np.asarray(mesh.points, dtype=np.float64), np.asarray(mesh.cells_dict["triangle"])


def tetrahedralize_rows(*, quick: bool = False, repeat: int = REPEAT) -> list[dict[str, Any]]:
    """Time (mean and median of ``repeat`` runs, no warm-up: nothing is cached) and
    quality of :func:`~fem_lb.geometry.tetrahedralize` on unit spheres of increasing size
    (fTetWild up to :data:`TETWILD_MAX` vertices)."""
    rows = []
    sizes = list(BENCH_SPHERE_SIZES.items())[: 1 if quick else 3]
    for n, h in sizes:
        points, tri = _arrays(sphere(h=h))
        for label in MESHERS_RUN:
            if label != "gmsh" and n > TETWILD_MAX:
                continue
            t = tri[1:] if label.startswith("auto") else tri
            mesher = "auto" if label.startswith("auto") else label
            times, res = [], None
            for _ in range(max(1, repeat)):
                t0 = time.perf_counter()
                res = tetrahedralize(points, t, mesher=mesher, name=f"sphere {n}")
                times.append(time.perf_counter() - t0)
            r = res.report
            rows.append(
                {
                    "surface_vertices": int(points.shape[0]),
                    "triangles": int(t.shape[0]),
                    "mesher": label,
                    "used": r.mesher,
                    "h": r.h,
                    "tets": r.tets,
                    "tet_vertices": r.points,
                    "volume_rel_error": abs(r.volume / (4.0 / 3.0 * np.pi) - 1.0),
                    "min_dihedral_deg": r.min_dihedral_deg,
                    "mean_seconds": statistics.mean(times),
                    "median_seconds": statistics.median(times),
                    "runs": len(times),
                }
            )
    return rows


def _corr(length: float) -> str:
    """Slab and quadrant box correspondences of a bar of ``length`` (x) and section 1 x 1
    scaled with the length (the examples are bars of other sizes)."""
    half = 0.51 * length / 4.0
    e = np.linspace(0.0, length, 9)
    e[0], e[-1] = -1e-6, length + 1e-6
    boxes = [((a, -half, -half), (b, half, half)) for a, b in zip(e[:-1], e[1:], strict=True)]
    for a, b in ((e[0], length / 2), (length / 2, e[-1])):
        for sy in (-1, 1):
            for sz in (-1, 1):
                y, z = sorted((0.0, sy * half)), sorted((0.0, sz * half))
                boxes.append(((a, y[0], z[0]), (b, y[1], z[1])))
    return [
        "{box = [[" + ", ".join(f"{v:g}" for v in lo) + "], [" + ", ".join(f"{v:g}" for v in hi)
        + "]]}"
        for lo, hi in boxes
    ]  # fmt: skip


def precompute_row(*, quick: bool = False) -> dict[str, Any]:
    """Wall times of the precompute of a ~10k-vertex OBJ bar (``quick``: ~2.7k) with three
    examples of other meshes and sizes (box correspondences), on one process, no cache:
    tets, the object's spectrum, the examples (their spectra, registration, projection,
    the interpolator); the surface-volume coupling (kernel transfer) is timed apart."""
    comm = MPI.COMM_SELF
    h = PRECOMPUTE_H * (1.9 if quick else 1.0)
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        pts, tri = _arrays(cuboid_bar(length=4.0, width=1.0, height=1.0, h=h))
        meshio.write(d / "object.obj", meshio.Mesh(pts, [("triangle", tri)]))
        examples = []
        obj_corr = _corr(4.0)
        for k, (hx, length, deform) in enumerate(PRECOMPUTE_EXAMPLES):
            w = length / 4.0
            m = cuboid_bar(length=length, width=w, height=w, h=hx * w)
            ex_pts, ex_tri = _arrays(m)
            meshio.write(d / f"ex{k}.obj", meshio.Mesh(ex_pts, [("triangle", ex_tri)]))
            pairs = ", ".join(
                f"{{object = {a}, example = {b}}}"
                for a, b in zip(obj_corr, _corr(length), strict=True)
            )
            examples.append(
                f'[[examples]]\nmesh = "ex{k}.obj"\ndeform = {deform}\n'
                f"correspondences = [{pairs}]\n"
            )
        text = '[object]\nmesh = "object.obj"\n[shape_space]\nm = 14\n' + "".join(examples)
        scene = parse_scene(tomllib.loads(text), d / "scene.toml")
        ss = scene.shape_space
        t0 = time.perf_counter()
        obj = read_object(scene.object, comm, cache_dir=False)
        t_tets = time.perf_counter() - t0
        t0 = time.perf_counter()
        spectrum = eigenpairs(obj.surface, ss.m, comm=comm, complete_clusters=True)
        basis = ShapeBasis(obj.surface, spectrum, ss.m)
        t_spec = time.perf_counter() - t0
        factory = ExampleFactory(
            scene, comm, obj.points, obj.tets, obj.surface, spectrum, basis, None, False
        )
        t0 = time.perf_counter()
        pairs = [factory.example(i) for i in range(len(scene.examples))]
        interp = ExampleInterpolator(basis, {"default": [e for e, _ in pairs]})
        t_examples = time.perf_counter() - t0
        del interp
        boundary = boundary_of_tetrahedra(obj.points, obj.tets, check=False)
        t0 = time.perf_counter()
        SurfaceCoupling(obj.points, boundary, obj.surface)
        t_coupling = time.perf_counter() - t0
    regs = [r for _, r in pairs]
    t_reg = float(sum(r.seconds for r in regs))
    return {
        "surface_vertices": int(pts.shape[0]),
        "tet_vertices": int(obj.points.shape[0]),
        "tets": int(obj.tets.shape[0]),
        "mesher": obj.report.mesher,
        "examples": len(regs),
        "example_vertices": [int(r.spectrum.n_vertices) for r in regs],
        "min_correlation": [float(np.min(r.correlation)) for r in regs],
        "median_correlation": [float(np.median(r.correlation)) for r in regs],
        "tets_seconds": t_tets,
        "object_spectrum_seconds": t_spec,
        "registration_seconds": t_reg,
        "examples_spectra_projection_seconds": t_examples - t_reg,
        "total_seconds": t_tets + t_spec + t_examples,
        "coupling_seconds": t_coupling,
    }


def mesh_rows(*, quick: bool = False, repeat: int = REPEAT) -> dict[str, Any]:
    """Both parts: ``{"rows": tetrahedralization rows, "precompute": row}``."""
    return {
        "rows": tetrahedralize_rows(quick=quick, repeat=repeat),
        "precompute": precompute_row(quick=quick),
    }
