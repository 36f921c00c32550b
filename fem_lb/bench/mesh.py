"""Tetrahedralization benchmark kernel: time and quality against surface size (gmsh and
fTetWild), and the precompute of a surface-file object (surface -> tets -> spectra ->
registration -> projection) with three examples of other meshes. Serial (``COMM_SELF``).
"""

from __future__ import annotations

import os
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
    "PRECOMPUTE_STAGES",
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


class _TimedFactory(ExampleFactory):
    """:class:`~fem_lb.simulation.examples.ExampleFactory` that adds up the wall and CPU
    time of its registrations."""

    wall = 0.0
    cpu = 0.0

    def _register(self, *args: Any) -> Any:
        w0, c0 = time.perf_counter(), time.process_time()
        try:
            return super()._register(*args)
        finally:
            self.wall += time.perf_counter() - w0
            self.cpu += time.process_time() - c0


#: stages of the precompute, in order (``examples``: spectra, projection, interpolator)
PRECOMPUTE_STAGES = ("tets", "object_spectrum", "registration", "examples", "total")


def _precompute_once(
    text: str, d: Path, comm: MPI.Intracomm
) -> tuple[dict[str, tuple[float, float]], dict[str, Any]]:
    """One timed precompute: ``{stage: (wall, cpu)}`` and what it built."""
    scene = parse_scene(tomllib.loads(text), d / "scene.toml")
    ss = scene.shape_space
    t: dict[str, tuple[float, float]] = {}

    def clock() -> tuple[float, float]:
        return time.perf_counter(), time.process_time()

    w0, c0 = clock()
    obj = read_object(scene.object, comm, cache_dir=False)
    w1, c1 = clock()
    t["tets"] = (w1 - w0, c1 - c0)
    spectrum = eigenpairs(obj.surface, ss.m, comm=comm, complete_clusters=True)
    basis = ShapeBasis(obj.surface, spectrum, ss.m)
    w2, c2 = clock()
    t["object_spectrum"] = (w2 - w1, c2 - c1)
    factory = _TimedFactory(
        scene, comm, obj.points, obj.tets, obj.surface, spectrum, basis, None, False
    )
    pairs = [factory.example(i) for i in range(len(scene.examples))]
    interp = ExampleInterpolator(basis, {"default": [e for e, _ in pairs]})
    w3, c3 = clock()
    del interp
    t["registration"] = (factory.wall, factory.cpu)
    t["examples"] = (w3 - w2 - factory.wall, c3 - c2 - factory.cpu)
    t["total"] = (w3 - w0, c3 - c0)
    return t, {"obj": obj, "regs": [r for _, r in pairs]}


def _stats(values: list[float]) -> dict[str, float]:
    """Mean, median and the standard error of the mean (0 for one run)."""
    n = len(values)
    sem = statistics.stdev(values) / np.sqrt(n) if n > 1 else 0.0
    return {"mean": statistics.mean(values), "median": statistics.median(values), "sem": sem}


def precompute_row(*, quick: bool = False, repeat: int = 1) -> dict[str, Any]:
    """Wall and CPU times (mean, median, standard error of ``repeat`` runs) of the
    precompute of a ~10k-vertex OBJ bar (``quick``: ~2.7k) with three examples of other
    meshes and sizes (box correspondences), on one process, no cache: tets, the object's
    spectrum, the registrations, the rest of the examples (their spectra, projection, the
    interpolator); the surface-volume coupling (kernel transfer) is timed apart, once. The
    load average (1 min) before and after is recorded: under load the CPU times are the
    fair measure."""
    comm = MPI.COMM_SELF
    h = PRECOMPUTE_H * (1.9 if quick else 1.0)
    load = [os.getloadavg()[0]]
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
        runs = [_precompute_once(text, d, comm) for _ in range(max(1, repeat))]
        built = runs[-1][1]
        obj = built["obj"]
        boundary = boundary_of_tetrahedra(obj.points, obj.tets, check=False)
        t0 = time.perf_counter()
        SurfaceCoupling(obj.points, boundary, obj.surface)
        t_coupling = time.perf_counter() - t0
    load.append(os.getloadavg()[0])
    regs = built["regs"]
    times = {
        stage: {
            "wall": _stats([r[0][stage][0] for r in runs]),
            "cpu": _stats([r[0][stage][1] for r in runs]),
        }
        for stage in PRECOMPUTE_STAGES
    }
    return {
        "surface_vertices": int(pts.shape[0]),
        "tet_vertices": int(obj.points.shape[0]),
        "tets": int(obj.tets.shape[0]),
        "mesher": obj.report.mesher,
        "examples": len(regs),
        "example_vertices": [int(r.spectrum.n_vertices) for r in regs],
        "min_correlation": [float(np.min(r.correlation)) for r in regs],
        "median_correlation": [float(np.median(r.correlation)) for r in regs],
        "runs": len(runs),
        "times": times,
        "load_1min": load,
        "tets_seconds": times["tets"]["wall"]["median"],
        "object_spectrum_seconds": times["object_spectrum"]["wall"]["median"],
        "registration_seconds": times["registration"]["wall"]["median"],
        "examples_spectra_projection_seconds": times["examples"]["wall"]["median"],
        "total_seconds": times["total"]["wall"]["median"],
        "total_cpu_seconds": times["total"]["cpu"]["median"],
        "coupling_seconds": t_coupling,
    }


def mesh_rows(*, quick: bool = False, repeat: int = REPEAT) -> dict[str, Any]:
    """Both parts: ``{"rows": tetrahedralization rows, "precompute": row}`` (``repeat``
    timed runs of each)."""
    return {
        "rows": tetrahedralize_rows(quick=quick, repeat=repeat),
        "precompute": precompute_row(quick=quick, repeat=repeat),
    }
