"""A user's triangle surface tetrahedralized: gmsh for clean closed manifolds, fTetWild else.

Usage::

    result = tetrahedralize(points, triangles, h=0.1)  # local
    result = cached_tetrahedralize(points, triangles, h=0.1, cache_dir=d, comm=comm)

The surface is diagnosed and cleaned first (:func:`~fem_lb.geometry.diagnose_surface`).
``mesher = "auto"`` takes gmsh where the cleaned surface is closed, manifold, orientable
and its components lie apart: gmsh then fills each component with tetrahedra and keeps the
surface triangles as the tet boundary. Anything else (holes, non-manifold edges or
vertices, touching, nested or overlapping parts, self-intersections gmsh gives up on) goes
to fTetWild (``pytetwild``), which meshes the region the surface's winding number
encloses. Numpy layer: the mesher runs on one process; :func:`cached_tetrahedralize`
broadcasts what rank 0 computed or read from the cache.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import os
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fem_lb.geometry.diagnose import CleanSurface, SurfaceReport, diagnose_surface
from fem_lb.geometry.simplices import tet_volumes
from fem_lb.geometry.surface import MeshError, unique_edges
from fem_lb.geometry.tets import tet_components

__all__ = [
    "CACHE_VERSION",
    "MESHERS",
    "QUALITIES",
    "TetReport",
    "TetResult",
    "cached_tetrahedralize",
    "default_cache_dir",
    "min_dihedral_angles",
    "tetrahedralize",
]

#: ``mesher`` values.
MESHERS = ("auto", "gmsh", "tetwild")
#: ``quality`` -> (fTetWild stop energy, optimisation passes, envelope (of the bounding-box
#: diagonal), gmsh Netgen pass).
QUALITIES: dict[str, tuple[float, int, float, bool]] = {
    "fast": (40.0, 20, 4e-3, False),
    "default": (10.0, 80, 1e-3, False),
    "high": (5.0, 200, 5e-4, True),
}
#: gmsh's 3D algorithm (10: HXT, much faster than 1: Delaunay; see BENCHMARKS.md).
GMSH_ALGORITHM_3D = 10
#: Bumped when the meshers' output for the same input changes (cache key).
CACHE_VERSION = 1


@dataclass
class TetReport:
    """What :func:`tetrahedralize` made.

    Attributes:
        mesher: ``"gmsh"`` or ``"tetwild"``.
        reason: Why that mesher.
        h: Target edge length used.
        quality: The ``quality`` setting.
        points: Vertices of the tet mesh.
        tets: Tetrahedra.
        volume: Volume of the tet mesh.
        components: Connected components of the tet mesh.
        genus: Genus of each surface component.
        min_dihedral_deg: Smallest dihedral angle of any tetrahedron (degrees).
        seconds: Wall time of the meshing (of the original computation when cached).
        cached: Whether the tets came from the cache.
        surface: The diagnosis of the input surface.
    """

    mesher: str = ""
    reason: str = ""
    h: float = 0.0
    quality: str = "default"
    points: int = 0
    tets: int = 0
    volume: float = 0.0
    components: int = 0
    genus: list[int] = field(default_factory=list)
    min_dihedral_deg: float = 0.0
    seconds: float = 0.0
    cached: bool = False
    surface: SurfaceReport = field(default_factory=SurfaceReport)

    def to_json(self) -> dict[str, Any]:
        """The report as JSON types."""
        out = asdict(self)
        out["surface"] = self.surface.to_json()
        return out

    def lines(self) -> list[str]:
        """One line per quantity (``fem-lb mesh``)."""
        problems = self.surface.problems()
        return [
            f"surface: {self.surface.input_vertices} vertices, {self.surface.input_triangles} "
            f"triangles ({'; '.join(problems) if problems else 'clean closed manifold'})",
            f"mesher: {self.mesher} ({self.reason}), h = {self.h:.4g}, quality {self.quality}",
            f"tets: {self.tets} tetrahedra, {self.points} vertices",
            f"volume: {self.volume:.6g}",
            f"components: {self.components}",
            f"genus: {', '.join(str(g) for g in self.genus)}",
            f"min dihedral angle: {self.min_dihedral_deg:.2f} deg",
            f"time: {self.seconds:.3f} s" + (" (cached)" if self.cached else ""),
        ]


@dataclass
class TetResult:
    """A tet mesh and how it was made.

    Attributes:
        points: ``(N, 3)`` vertices.
        tets: ``(C, 4)`` positively oriented tetrahedra (every vertex used).
        surface: The cleaned input surface.
        report: The :class:`TetReport`.
    """

    points: np.ndarray
    tets: np.ndarray
    surface: CleanSurface
    report: TetReport


def min_dihedral_angles(points: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """Smallest dihedral angle (degrees) of every tetrahedron ``(C,)``."""
    p = np.asarray(points, dtype=np.float64)[np.asarray(tets)]
    faces = ((1, 2, 3), (0, 3, 2), (0, 1, 3), (0, 2, 1))  # outward for a positive tet
    normals = []
    for a, b, c in faces:
        n = np.cross(p[:, b] - p[:, a], p[:, c] - p[:, a])
        normals.append(n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300))
    worst = np.full(p.shape[0], 180.0)
    for i in range(4):
        for j in range(i + 1, 4):
            cos = np.clip(-np.einsum("ij,ij->i", normals[i], normals[j]), -1.0, 1.0)
            worst = np.minimum(worst, np.degrees(np.arccos(cos)))
    return worst


def _mean_edge(points: np.ndarray, triangles: np.ndarray) -> float:
    e, _ = unique_edges(triangles)
    return float(np.linalg.norm(points[e[:, 0]] - points[e[:, 1]], axis=1).mean())


def _compact(points: np.ndarray, tets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unused vertices dropped, every tetrahedron positively oriented."""
    tets = np.asarray(tets, dtype=np.int64)
    used = np.unique(tets)
    new = np.full(points.shape[0], -1, dtype=np.int64)
    new[used] = np.arange(used.size)
    pts, tets = np.ascontiguousarray(points[used], dtype=np.float64), new[tets]
    neg = tet_volumes(pts, tets) < 0
    tets[neg] = tets[neg][:, [0, 2, 1, 3]]
    return pts, np.ascontiguousarray(tets)


def _gmsh(
    surface: CleanSurface, h: float, netgen: bool, name: str
) -> tuple[np.ndarray, np.ndarray]:
    """Each closed component filled by gmsh's Delaunay mesher, its triangles kept."""
    import gmsh

    own = not gmsh.isInitialized()
    if own:
        gmsh.initialize(readConfigFiles=False, interruptible=False)
    options = {
        "General.Terminal": 0,
        "General.Verbosity": 1,
        "General.NumThreads": 1,
        "Mesh.Algorithm3D": GMSH_ALGORITHM_3D,
        "Mesh.RandomSeed": 1,
        "Mesh.MeshSizeMax": float(h),
        "Mesh.Optimize": 1,
        "Mesh.OptimizeNetgen": int(netgen),
    }
    saved = {k: gmsh.option.getNumber(k) for k in options}
    try:
        for k, v in options.items():
            gmsh.option.setNumber(k, v)
        gmsh.model.add(f"fem_lb_tetrahedralize_{id(surface):x}")
        try:
            n = surface.points.shape[0]
            loops = []
            for c in range(int(surface.component.max()) + 1):
                tri = surface.triangles[surface.component == c]
                s = gmsh.model.addDiscreteEntity(2)
                verts = np.unique(tri)
                gmsh.model.mesh.addNodes(2, s, (verts + 1).tolist(), surface.points[verts].ravel())
                gmsh.model.mesh.addElementsByType(s, 2, [], (tri + 1).ravel().tolist())
                loops.append(gmsh.model.geo.addSurfaceLoop([s]))
            for loop in loops:
                gmsh.model.geo.addVolume([loop])
            gmsh.model.geo.synchronize()
            gmsh.model.mesh.generate(3)
            tags, coords, _ = gmsh.model.mesh.getNodes()
            pts = np.zeros((int(tags.max()), 3))
            pts[tags.astype(np.int64) - 1] = coords.reshape(-1, 3)
            _, nodes = gmsh.model.mesh.getElementsByType(4)
            tets = nodes.astype(np.int64).reshape(-1, 4) - 1
            if tets.size == 0:
                raise MeshError(f"{name}: gmsh made no tetrahedra")
            if not np.allclose(pts[:n], surface.points):
                raise MeshError(f"{name}: gmsh moved the surface vertices")
        finally:
            gmsh.model.remove()
    finally:
        for k, v in saved.items():
            gmsh.option.setNumber(k, v)
        if own:
            gmsh.finalize()
    return pts, tets


def _tetwild(
    surface: CleanSurface, h: float, quality: str, name: str
) -> tuple[np.ndarray, np.ndarray]:
    """fTetWild's mesh of the region the surface's winding number encloses."""
    # fTetWild writes a '_tracked_surface.stl' into the working directory: a private one
    with (
        tempfile.TemporaryDirectory(prefix="fem_lb_tetwild_") as tmp,
        contextlib.chdir(tmp),
        contextlib.redirect_stdout(io.StringIO()),
    ):
        import pytetwild

        stop, passes, epsilon, _ = QUALITIES[quality]
        pts, tets = pytetwild.tetrahedralize(
            surface.points,
            surface.triangles.astype(np.int32),
            edge_length_abs=float(h),
            stop_energy=stop,
            num_opt_iter=passes,
            epsilon=epsilon,
            num_threads=1,
            quiet=True,
        )
    if tets is None or len(tets) == 0:
        raise MeshError(f"{name}: the surface encloses no volume (fTetWild made no tetrahedra)")
    return np.asarray(pts, dtype=np.float64), np.asarray(tets, dtype=np.int64)


def tetrahedralize(
    points: np.ndarray,
    triangles: np.ndarray,
    *,
    h: float | None = None,
    quality: str = "default",
    mesher: str = "auto",
    name: str = "<surface>",
) -> TetResult:
    """Diagnose, clean and tetrahedralize a triangle surface. Local.

    Args:
        points: ``(N, 3)`` surface vertices.
        triangles: ``(T, 3)`` triangles.
        h: Target tet edge length (default: the mean edge length of the cleaned surface;
            for fTetWild at least 1/50 of the bounding-box diagonal).
        quality: A key of :data:`QUALITIES`.
        mesher: ``"auto"`` (gmsh for clean closed manifolds, else fTetWild), ``"gmsh"``
            or ``"tetwild"``.
        name: The surface (file name), in messages.

    Raises:
        MeshError: A surface that cannot be meshed: one line naming ``name`` and why.
        ValueError: Bad ``h``, ``quality`` or ``mesher``.
    """
    if mesher not in MESHERS:
        raise ValueError(f"mesher must be one of {', '.join(MESHERS)}, got {mesher!r}")
    if quality not in QUALITIES:
        raise ValueError(f"quality must be one of {', '.join(QUALITIES)}, got {quality!r}")
    if h is not None and not (np.isfinite(h) and h > 0):
        raise ValueError(f"h must be > 0, got {h}")
    t0 = time.perf_counter()
    clean, diag = diagnose_surface(points, triangles, name=name)
    if mesher == "gmsh" and not diag.clean:
        raise MeshError(
            f"{name}: mesher = 'gmsh' needs a clean closed manifold surface "
            f"({'; '.join(diag.problems())}); use mesher = 'tetwild' or 'auto'"
        )
    use = mesher if mesher != "auto" else ("gmsh" if diag.clean else "tetwild")
    reason = (
        "chosen"
        if mesher != "auto"
        else ("clean closed manifold" if use == "gmsh" else "; ".join(diag.problems()))
    )
    mean = _mean_edge(clean.points, clean.triangles)
    diagonal = float(np.linalg.norm(np.ptp(clean.points, axis=0)))
    if use == "gmsh":
        h_used = mean if h is None else float(h)
        try:
            pts, tets = _gmsh(clean, h_used, QUALITIES[quality][3], name)
        except Exception as exc:  # gmsh gives up on self-intersecting input: fTetWild
            if mesher == "gmsh":
                raise MeshError(f"{name}: gmsh failed ({str(exc).splitlines()[0]})") from None
            use, reason = "tetwild", f"gmsh failed: {str(exc).splitlines()[0]}"
    if use == "tetwild":
        h_used = max(mean, diagonal / 50.0) if h is None else float(h)
        pts, tets = _tetwild(clean, h_used, quality, name)
    pts, tets = _compact(pts, tets)
    vol = tet_volumes(pts, tets)
    report = TetReport(
        mesher=use,
        reason=reason,
        h=h_used,
        quality=quality,
        points=int(pts.shape[0]),
        tets=int(tets.shape[0]),
        volume=float(vol.sum()),
        components=tet_components(pts.shape[0], tets),
        genus=list(diag.genus),
        min_dihedral_deg=float(min_dihedral_angles(pts, tets).min()),
        seconds=time.perf_counter() - t0,
        surface=diag,
    )
    return TetResult(pts, tets, clean, report)


def default_cache_dir() -> Path:
    """``$XDG_CACHE_HOME/fem-lb/tets`` (default ``~/.cache/fem-lb/tets``)."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "fem-lb" / "tets"


def _key(points: np.ndarray, triangles: np.ndarray, params: dict[str, Any]) -> str:
    d = hashlib.sha256()
    d.update(np.ascontiguousarray(points, dtype=np.float64).tobytes())
    d.update(np.ascontiguousarray(triangles, dtype=np.int64).tobytes())
    d.update(json.dumps({**params, "version": CACHE_VERSION}, sort_keys=True).encode())
    return d.hexdigest()[:32]


def _load(path: Path) -> tuple[np.ndarray, np.ndarray, dict[str, Any]] | None:
    """A cache entry, or ``None`` when it is missing or unreadable (a miss)."""
    try:
        with np.load(path, allow_pickle=False) as z:
            pts, tets = np.asarray(z["points"], np.float64), np.asarray(z["tets"], np.int64)
            meta = json.loads(str(z["report"]))
        ok = (
            pts.ndim == 2
            and pts.shape[1] == 3
            and tets.ndim == 2
            and tets.shape[1] == 4
            and tets.size > 0
            and tets.min() >= 0
            and tets.max() < len(pts)
            and np.isfinite(pts).all()
        )
        return (pts, tets, meta) if ok else None
    except Exception:  # a corrupt or foreign file is a miss
        return None


def _store(path: Path, pts: np.ndarray, tets: np.ndarray, report: TetReport) -> None:
    """Write atomically (temporary file, then ``os.replace``); failures are ignored."""
    meta = {"mesher": report.mesher, "reason": report.reason, "h": report.h}
    meta["seconds"] = report.seconds
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tets-", suffix=".npz")
        try:
            with os.fdopen(fd, "wb") as f:
                np.savez(f, points=pts, tets=tets, report=json.dumps(meta))
            os.replace(tmp, path)
        finally:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
    except OSError:
        pass


def cached_tetrahedralize(
    points: np.ndarray,
    triangles: np.ndarray,
    *,
    h: float | None = None,
    quality: str = "default",
    mesher: str = "auto",
    name: str = "<surface>",
    cache_dir: str | os.PathLike | bool | None = None,
    comm: Any = None,
) -> TetResult:
    """:func:`tetrahedralize` with an on-disk cache, safe under MPI. Collective on ``comm``.

    The entry is keyed by a hash of the input arrays and the parameters. Rank 0 reads it
    or meshes and writes it (temporary file + ``os.replace``; a corrupt entry is a miss),
    then broadcasts the outcome: the arrays, or the error every rank raises.

    Args:
        points: ``(N, 3)`` surface vertices.
        triangles: ``(T, 3)`` triangles.
        h: See :func:`tetrahedralize`.
        quality: See :func:`tetrahedralize`.
        mesher: See :func:`tetrahedralize`.
        name: See :func:`tetrahedralize`.
        cache_dir: Directory of the cache; ``None`` or ``True``: :func:`default_cache_dir`;
            ``False``: no cache.
        comm: An ``mpi4py`` communicator (``None``: this process alone).

    Raises:
        MeshError: As :func:`tetrahedralize`, on every rank.
    """
    rank = 0 if comm is None else comm.rank
    params = {"h": h, "quality": quality, "mesher": mesher}
    outcome: tuple[str, Any]
    if rank == 0:
        try:
            outcome = ("ok", _rank0(points, triangles, params, name, cache_dir))
        except (ValueError, OSError) as exc:
            outcome = ("error", (type(exc) is MeshError, str(exc)))
    else:
        outcome = ("", None)
    if comm is not None and comm.size > 1:
        outcome = comm.bcast(outcome, root=0)
    kind, value = outcome
    if kind == "error":
        is_mesh, message = value
        raise (MeshError if is_mesh else ValueError)(message)
    return value


def _rank0(
    points: np.ndarray,
    triangles: np.ndarray,
    params: dict[str, Any],
    name: str,
    cache_dir: str | os.PathLike | bool | None,
) -> TetResult:
    if cache_dir is False:
        return tetrahedralize(points, triangles, name=name, **params)
    folder = default_cache_dir() if cache_dir in (None, True) else Path(cache_dir)
    path = folder / f"tets-{_key(points, triangles, params)}.npz"
    hit = _load(path)
    if hit is None:
        result = tetrahedralize(points, triangles, name=name, **params)
        _store(path, result.points, result.tets, result.report)
        return result
    t0 = time.perf_counter()
    pts, tets, meta = hit
    clean, diag = diagnose_surface(points, triangles, name=name)
    report = TetReport(
        mesher=str(meta.get("mesher", "")),
        reason=str(meta.get("reason", "")),
        h=float(meta.get("h", 0.0)),
        quality=params["quality"],
        points=int(pts.shape[0]),
        tets=int(tets.shape[0]),
        volume=float(tet_volumes(pts, tets).sum()),
        components=tet_components(pts.shape[0], tets),
        genus=list(diag.genus),
        min_dihedral_deg=float(min_dihedral_angles(pts, tets).min()),
        seconds=time.perf_counter() - t0,
        cached=True,
        surface=diag,
    )
    return TetResult(pts, tets, clean, report)
