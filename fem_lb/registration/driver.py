"""Registration of an example's eigenfunctions to the object's (paper Section 5.1).

``register(object, object_spectrum, example, example_spectrum, correspondences)`` rotates the
example's eigenfunctions so that mode :math:`i` corresponds to the object's; surfaces or
tetrahedral meshes; results cached on disk. Collective (rank 0 computes, the result is
broadcast). Design: ``docs/design/registration.md``.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from fem_lb.geometry import (
    MeshError,
    SurfaceMesh,
    TetMesh,
    check_positions,
    region_vertices,
    tet_mass,
    vertex_mass,
)
from fem_lb.parallel import Comm, default_comm, log
from fem_lb.registration.cache import cache_file, load_cached, registration_key, save_cached
from fem_lb.registration.correspondences import (
    Indicator,
    correspondence_coefficients,
    indicator_functions,
    transfer_correlation,
)
from fem_lb.registration.solvers import METHODS, SOLVERS, compute_rotation
from fem_lb.spectra import Spectrum, replace_eigenpairs

__all__ = [
    "Registration",
    "RotationSolver",
    "register",
    "register_region",
    "restrict_correspondences",
]

#: the registration proper: :func:`~fem_lb.registration.compute_rotation`'s signature
RotationSolver = Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict], dict]


@dataclass
class Registration:
    """A registered example basis.

    Attributes:
        rotation: ``(p, m)`` matrix :math:`A` with :math:`A^TA = I`.
        eigenvectors: ``(n_ex, m)`` registered example functions :math:`\\Phi_{ex}A`.
        eigenvalues: ``(m,)`` their Rayleigh quotients :math:`\\mathrm{diag}(A^T\\Lambda A)`.
        spectrum: The example's spectrum with these eigenpairs (for
            :class:`fem_lb.shape_space.ShapeBasis`); ``clusters`` are the object's.
        assignment: ``(m,)`` example mode with the largest weight in each column of the
            (b) initialisation (the reordering found).
        correlation_before: ``(m,)`` correspondence cosine with :math:`A = I`.
        correlation: ``(m,)`` correspondence cosine after registration.
        transfer_correlation: ``(m,)`` correlation of transferred functions (only when
            ``vertex_map`` was given), else ``None``.
        transfer_correlation_before: The same for the unregistered basis.
        visibility: ``(m,)`` how much of each object mode the correspondences see:
            :math:`\\|a_i\\|` with s-normalised indicators and eigenfunctions (0: the
            regions cannot orient the mode; about 1 for regions that tile the mesh).
        method: ``"signs"``, ``"procrustes"`` or ``"coupled"``.
        mu: Weight of the data term.
        objective_initial: :math:`E` of the (b) initialisation (for ``"coupled"``).
        objective: :math:`E(A)` at the end.
        off: Off-diagonal (eigen-residual) term at the end.
        data: Relative data misfit :math:`\\|a - bA\\|_F^2/\\|a\\|_F^2` at the end.
        iterations: Riemannian iterations (0 for (a), (b)).
        converged: Whether the gradient tolerance or the stall criterion was met.
        from_cache: Whether the result was read from the cache.
        cache_file: The cache file (``None`` without cache).
        key: The sha256 cache key.
        seconds: Wall time of the call.
    """

    rotation: np.ndarray
    eigenvectors: np.ndarray
    eigenvalues: np.ndarray
    spectrum: Spectrum
    assignment: np.ndarray
    correlation_before: np.ndarray
    correlation: np.ndarray
    method: str
    mu: float
    objective_initial: float
    objective: float
    off: float
    data: float
    iterations: int
    converged: bool
    from_cache: bool = False
    cache_file: str | None = None
    key: str = ""
    seconds: float = 0.0
    transfer_correlation: np.ndarray | None = None
    transfer_correlation_before: np.ndarray | None = field(default=None, repr=False)
    visibility: np.ndarray | None = None

    def to_json(self) -> dict:
        """A JSON-serialisable summary (no eigenvectors)."""
        out = {
            "method": self.method,
            "mu": float(self.mu),
            "m": int(self.rotation.shape[1]),
            "p": int(self.rotation.shape[0]),
            "assignment": [int(i) for i in self.assignment],
            "correlation_before": [float(x) for x in self.correlation_before],
            "correlation": [float(x) for x in self.correlation],
            "objective_initial": float(self.objective_initial),
            "objective": float(self.objective),
            "off": float(self.off),
            "data": float(self.data),
            "iterations": int(self.iterations),
            "converged": bool(self.converged),
            "from_cache": bool(self.from_cache),
            "key": self.key,
            "seconds": float(self.seconds),
        }
        if self.visibility is not None:
            out["visibility"] = [float(x) for x in self.visibility]
        if self.transfer_correlation is not None:
            out["transfer_correlation"] = [float(x) for x in self.transfer_correlation]
        return out


def register(
    object_surface: SurfaceMesh | TetMesh,
    object_spectrum: Spectrum,
    example_surface: SurfaceMesh | TetMesh,
    example_spectrum: Spectrum,
    correspondences: Sequence[tuple[ArrayLike | Indicator, ArrayLike | Indicator]],
    *,
    m: int | None = None,
    method: str = "coupled",
    mu: float = 1.0,
    cluster_rtol: float = 1e-2,
    reorder_window: int = 4,
    reorder_ratio: float = 2.0,
    average_clusters: bool = True,
    solver: str = "lm",
    mass: str | None = None,
    max_iter: int | None = None,
    gtol: float = 1e-12,
    vertex_map: ArrayLike | None = None,
    cache: bool = True,
    cache_dir: str | os.PathLike | None = None,
    comm: Comm | None = None,
    solve_fn: RotationSolver = compute_rotation,
) -> Registration:
    r"""Register an example's eigenfunctions to the object's (Section 5.1). Collective.

    Surfaces (:class:`~fem_lb.geometry.SurfaceMesh`, LB eigenpairs) or tetrahedral meshes
    (:class:`~fem_lb.geometry.TetMesh`, volumetric eigenpairs
    :func:`fem_lb.spectra.volume_eigenpairs`; P1 volume mass, regions of volume
    vertices); the methods are described in ``docs/design/registration.md``.

    Args:
        object_surface: The object's mesh (a surface, or a mesh with ``vertices`` and
            ``tets``).
        object_spectrum: Its eigenpairs (:func:`fem_lb.spectra.eigenpairs`, or
            :func:`fem_lb.spectra.volume_eigenpairs` for a tet mesh).
        example_surface: The example's mesh (of the same kind).
        example_spectrum: Its eigenpairs; at least ``m`` of them (a few more let object
            modes match example modes further up, e.g. ``m + 8``).
        correspondences: ``q`` pairs ``(object_region, example_region)`` of
            corresponding regions: vertex-index arrays, boolean masks, or real-valued
            per-vertex functions wrapped in :class:`Indicator` (any mix).
        m: Number of object modes registered (default all the object's).
        method: ``"signs"`` (a), ``"procrustes"`` (b) or ``"coupled"`` (c).
        mu: Weight :math:`\mu` of the data term in (c).
        cluster_rtol: Relative eigenvalue gap that separates clusters (b, c).
        reorder_window: Largest index shift of a reordering (b).
        reorder_ratio: Largest eigenvalue ratio (after the scale fit) of a reordering (b).
        average_clusters: Average the eigenvalues of each near-degenerate example cluster
            in the off-diagonal term of (c).
        solver: ``"lm"`` (Riemannian Levenberg–Marquardt) or ``"gd"`` (Riemannian
            gradient descent with Armijo steps) for (c).
        mass: ``"consistent"`` or ``"lumped"`` vertex mass (default: as the spectra).
        max_iter: Iteration bound of (c) (default 200 for LM, 20000 for GD).
        gtol: Riemannian gradient tolerance of (c).
        vertex_map: Optional ``(n_obj,)`` example vertex of each object vertex, for
            :attr:`Registration.transfer_correlation`.
        cache: Read/write the on-disk cache.
        cache_dir: Cache directory (default ``.fem_lb_cache`` in the working directory;
            rank 0's value is used).
        comm: MPI communicator (default ``COMM_WORLD``); ``MPI.COMM_SELF`` for a call
            made by one rank alone.
        solve_fn: The registration proper, called on rank 0 where the cache has no result
            (default :func:`~fem_lb.registration.compute_rotation`; not part of the cache
            key). A test passes one that fails to check that a cached result is reused.

    Returns:
        The :class:`Registration`.

    Raises:
        ValueError: No correspondences, an empty region or one naming a missing vertex,
            ``m`` larger than either spectrum, bad parameters, a surface registered to a
            tet mesh.
        MeshError: Spectra that do not match their meshes, NaN coordinates.
    """
    t0 = time.perf_counter()
    comm = default_comm(comm)
    max_iter = _check_options(
        method, mu, solver, max_iter, cluster_rtol, reorder_window, reorder_ratio
    )
    lam_o, phi_o = _spectrum_arrays(object_surface, object_spectrum, "object")
    lam_e, phi_e = _spectrum_arrays(example_surface, example_spectrum, "example")
    if m is None:
        m = lam_o.size
    if not isinstance(m, int | np.integer) or m < 1:
        raise ValueError(f"m must be a positive integer, got {m!r}")
    if m > lam_o.size or m > lam_e.size:
        raise ValueError(
            f"m = {m} modes requested, but the object {object_surface.name!r} has "
            f"{lam_o.size} and the example {example_surface.name!r} {lam_e.size} eigenpairs"
        )
    obj_regions, ex_regions = _split_pairs(correspondences)
    lam_o, phi_o = lam_o[:m], phi_o[:, :m]
    p = lam_e.size
    if mass is None:
        mass = "lumped" if getattr(object_spectrum, "lumped", False) else "consistent"
    if mass not in ("consistent", "lumped"):
        raise ValueError(f"mass must be 'consistent' or 'lumped', got {mass!r}")
    lumped = mass == "lumped"
    mass_o, cells_o, kind_o = _mass_and_cells(object_surface, lumped)
    mass_e, cells_e, kind_e = _mass_and_cells(example_surface, lumped)
    if kind_o != kind_e:
        raise ValueError(
            f"object {object_surface.name!r} is a {kind_o} mesh and example "
            f"{example_surface.name!r} a {kind_e} mesh: register surfaces to surfaces and "
            "tet meshes to tet meshes"
        )
    F = indicator_functions(
        object_surface.n_vertices, obj_regions, mass_o, name="object", cell=kind_o
    )
    G = indicator_functions(
        example_surface.n_vertices,
        ex_regions,
        mass_e,
        name=f"example {example_surface.name!r}",
        cell=kind_e,
    )
    loads_o = _loads(object_spectrum, m)
    loads_e = _loads(example_spectrum, None)
    # degree 2, 3: the consistent projection of the P1 indicators (F^T loads)
    a = correspondence_coefficients(phi_o, mass_o, F) if loads_o is None else F.T @ loads_o
    b = correspondence_coefficients(phi_e, mass_e, G) if loads_e is None else G.T @ loads_e
    vmap = _check_vertex_map(vertex_map, object_surface.n_vertices, example_surface.n_vertices)

    params = {
        "m": int(m),
        "p": int(p),
        "method": method,
        "mu": float(mu),
        "cluster_rtol": float(cluster_rtol),
        "reorder_window": int(reorder_window),
        "reorder_ratio": float(reorder_ratio),
        "average_clusters": bool(average_clusters),
        "solver": solver,
        "mass": mass,
        "max_iter": int(max_iter),
        "gtol": float(gtol),
    }
    meshes = [object_surface.vertices, cells_o, lam_o, phi_o]
    meshes += [example_surface.vertices, cells_e, lam_e, phi_e]
    n_o, n_e = object_surface.n_vertices, example_surface.n_vertices
    key = registration_key(meshes + _regions_key(obj_regions, ex_regions, n_o, n_e), params)
    path = cache_file(cache_dir, key) if cache else None
    result, path_s = _on_rank0(
        comm, path, key, (p, m), lambda: solve_fn(a, b, lam_o, lam_e, params)
    )

    A = np.asarray(result["rotation"], dtype=np.float64)
    phi_reg = phi_e @ A
    lam_reg = np.einsum("ij,i,ij->j", A, lam_e, A)
    clusters = [list(map(int, c)) for c in getattr(object_spectrum, "clusters", [])]
    clusters = [[i for i in c if i < m] for c in clusters]
    clusters = [c for c in clusters if c] or [[i] for i in range(m)]
    spec = replace_eigenpairs(
        example_spectrum, lam_reg, phi_reg, clusters, None if loads_e is None else loads_e @ A
    )
    A_id = np.eye(p, m)
    reg = Registration(
        rotation=A,
        eigenvectors=phi_reg,
        eigenvalues=lam_reg,
        spectrum=spec,
        assignment=np.asarray(result["assignment"], dtype=np.int64),
        correlation_before=_cosines(a, b @ A_id),
        correlation=_cosines(a, b @ A),
        method=method,
        mu=float(mu),
        objective_initial=float(result["objective_initial"]),
        objective=float(result["objective"]),
        off=float(result["off"]),
        data=float(result["data"]),
        iterations=int(result["iterations"]),
        converged=bool(result["converged"]),
        from_cache=bool(result["from_cache"]),
        cache_file=path_s,
        key=key,
        visibility=np.linalg.norm(a, axis=0),
    )
    if vmap is not None:
        reg.transfer_correlation = transfer_correlation(phi_o, mass_o, phi_reg, vmap)
        reg.transfer_correlation_before = transfer_correlation(phi_o, mass_o, phi_e[:, :m], vmap)
    reg.seconds = time.perf_counter() - t0
    return reg


def _loads(spectrum: Spectrum, m: int | None) -> np.ndarray | None:
    """The spectrum's P1 loads (degree 2, 3; first ``m`` columns), or ``None``."""
    loads = getattr(spectrum, "loads", None)
    if loads is None:
        return None
    loads = np.asarray(loads, dtype=np.float64)
    return loads if m is None else loads[:, :m]


def _check_options(
    method: str,
    mu: float,
    solver: str,
    max_iter: int | None,
    cluster_rtol: float,
    reorder_window: int,
    reorder_ratio: float,
) -> int:
    """Refuse bad parameters of :func:`register`; the iteration bound (default by solver)."""
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    if not (np.isfinite(mu) and mu > 0):
        raise ValueError(f"mu must be positive, got {mu}")
    if solver not in SOLVERS:
        raise ValueError(f"solver must be one of {SOLVERS}, got {solver!r}")
    if max_iter is None:
        max_iter = 200 if solver == "lm" else 20000
    if not cluster_rtol >= 0 or reorder_window < 0 or not reorder_ratio >= 1:
        raise ValueError("need cluster_rtol >= 0, reorder_window >= 0, reorder_ratio >= 1")
    return max_iter


def _split_pairs(correspondences: Sequence[Any]) -> tuple[list[Any], list[Any]]:
    """``(object regions, example regions)`` of the region pairs."""
    if len(correspondences) == 0:
        raise ValueError("no correspondences given: at least one region pair is required")
    obj_regions, ex_regions = [], []
    for r, pair in enumerate(correspondences):
        if len(pair) != 2:
            raise ValueError(f"correspondence {r} must be a pair (object, example) of regions")
        obj_regions.append(pair[0])
        ex_regions.append(pair[1])
    return obj_regions, ex_regions


def _check_vertex_map(vertex_map: ArrayLike | None, n_obj: int, n_ex: int) -> np.ndarray | None:
    """The validated ``(n_obj,)`` example vertex of each object vertex, or ``None``."""
    if vertex_map is None:
        return None
    vmap = np.asarray(vertex_map, dtype=np.int64)
    if vmap.shape != (n_obj,) or vmap.min() < 0:
        raise ValueError("vertex_map must hold one example vertex per object vertex")
    if vmap.max() >= n_ex:
        raise ValueError("vertex_map names vertices outside the example mesh")
    return vmap


def _regions_key(
    obj_regions: Sequence[Any], ex_regions: Sequence[Any], n_obj: int, n_ex: int
) -> list[np.ndarray]:
    """What the cache key holds of the region pairs: sorted vertices or indicator values."""

    def one(region: Any, n_vertices: int) -> np.ndarray:
        if isinstance(region, Indicator):
            return region.check(n_vertices)
        return region_vertices(region, n_vertices)

    out = []
    for ro, re in zip(obj_regions, ex_regions, strict=True):
        out.append(one(ro, n_obj))
        out.append(one(re, n_ex))
    return out


def _on_rank0(
    comm: Comm,
    path: Path | None,
    key: str,
    shape: tuple[int, int],
    compute: Callable[[], dict],
) -> tuple[dict, str | None]:
    """Rank 0 reads the cache at ``path`` (none: ``None``) or computes and writes it; every
    rank gets the result and the file name. Collective; rank 0's error is raised on all."""
    result = None
    if comm.rank == 0:
        if path is not None:
            hit = load_cached(path, key, shape)
            if hit is not None:
                result = dict(hit, from_cache=True)
        if result is None:
            try:
                result = dict(compute(), from_cache=False)
                if path is not None:
                    stored = {k: np.asarray(v) for k, v in result.items() if k != "from_cache"}
                    try:
                        save_cached(path, key=np.array(key), **stored)
                    except OSError as exc:  # an unwritable cache costs a recomputation only
                        log.warning("registration cache not written (%s): %s", path, exc)
            except Exception as exc:  # noqa: BLE001 - re-raised on every rank below
                result = {"error": exc}
    result = comm.bcast(result, root=0)
    path_s = comm.bcast(None if path is None else str(path), root=0)
    comm.barrier()
    if "error" in result:
        raise result["error"]
    return result, path_s


def _cosines(a: np.ndarray, ba: np.ndarray) -> np.ndarray:
    """Column-wise cosine between ``a`` and ``ba`` (0 where either vanishes)."""
    num = np.einsum("ij,ij->j", a, ba)
    den = np.linalg.norm(a, axis=0) * np.linalg.norm(ba, axis=0)
    return np.where(den > 0, num / np.where(den > 0, den, 1.0), 0.0)


def _mass_and_cells(mesh: Any, lumped: bool) -> tuple[Any, np.ndarray, str]:
    """``(vertex mass, cells for the cache key, cell kind)`` of a surface or a tet mesh.

    A mesh with ``tets`` (:class:`~fem_lb.geometry.TetMesh`) gets the P1 volume mass
    (:func:`~fem_lb.geometry.tet_mass`); any other the surface mass of its
    ``corner_triangles`` (:func:`~fem_lb.geometry.vertex_mass`).
    """
    tets = getattr(mesh, "tets", None)
    if tets is not None:
        tets = np.asarray(tets, dtype=np.int64)
        n = mesh.n_vertices
        if tets.ndim != 2 or tets.shape[1] != 4 or tets.size == 0:
            raise MeshError(f"{mesh.name!r}: tetrahedra must have shape (C, 4), got {tets.shape}")
        if tets.min() < 0 or tets.max() >= n:
            raise MeshError(
                f"{mesh.name!r}: a tetrahedron refers to a vertex index outside 0..{n - 1}"
            )
        return tet_mass(mesh.vertices, tets, lumped=lumped), tets, "tetrahedron"
    tri = mesh.corner_triangles.astype(np.int64)
    return vertex_mass(mesh.vertices, mesh.corner_triangles, lumped=lumped), tri, "triangle"


def _spectrum_arrays(
    surface: SurfaceMesh | TetMesh, spectrum: Spectrum, what: str
) -> tuple[np.ndarray, np.ndarray]:
    lam = np.asarray(spectrum.eigenvalues, dtype=np.float64).reshape(-1)
    phi = np.asarray(spectrum.eigenvectors, dtype=np.float64)
    n = surface.n_vertices
    if phi.shape != (n, lam.size):
        raise MeshError(
            f"{what} {surface.name!r}: eigenvectors of shape {phi.shape} do not match its "
            f"{n} vertices and {lam.size} eigenvalues"
        )
    if not (np.all(np.isfinite(lam)) and np.all(lam > 0) and np.all(np.isfinite(phi))):
        raise ValueError(f"{what} {surface.name!r}: eigenpairs must be finite, eigenvalues > 0")
    check_positions(surface.vertices, n, name=f"{what} {surface.name!r}")
    return lam, phi


def restrict_correspondences(
    correspondences: Sequence[tuple[Any, Any]], object_region: Any, example_region: Any
) -> list[tuple[Any, Any]]:
    """Region pairs on two whole meshes, restricted to a local region on each.

    Each side is intersected with its :class:`~fem_lb.shape_space.LocalRegion` and renumbered
    to the region's submesh (an :class:`Indicator` keeps its values at the submesh's
    vertices); pairs with an empty (or all-zero) side are dropped.

    Args:
        correspondences: ``(object_region, example_region)`` pairs in whole-mesh numbering
            (vertex indices, boolean masks or :class:`Indicator`).
        object_region: The object's local region.
        example_region: The example's counterpart region.

    Returns:
        The pairs in submesh numbering.

    Raises:
        ValueError: No pair meets both regions.
    """

    def restrict(reg: Any, region: Any, what: str) -> Any:
        n = region.surface.n_vertices
        if isinstance(reg, Indicator):
            vals = reg.check(n, what)[region.vertex_map]
            return Indicator(vals, reg.name) if np.any(vals > 0) else None
        idx = np.asarray(reg)
        if idx.dtype == bool or idx.size:
            sub = region.to_submesh(region_vertices(reg, n, name=what))
            return sub if sub.size else None
        return None

    out = []
    for r, (ro, re) in enumerate(correspondences):
        a = restrict(ro, object_region, f"correspondence {r}: object region")
        b = restrict(re, example_region, f"correspondence {r}: example region")
        if a is not None and b is not None:
            out.append((a, b))
    if not out:
        raise ValueError(
            f"no correspondence meets both {object_region.name!r} and {example_region.name!r} "
            f"({len(correspondences)} given): give correspondences inside the regions"
        )
    return out


def register_region(
    object_region: Any,
    example_region: Any,
    correspondences: Sequence[tuple[Any, Any]],
    **kwargs: Any,
) -> tuple[Any, Registration]:
    r"""Register an example region's local eigenfunctions to the object region's. Collective.

    Both are :class:`~fem_lb.shape_space.LocalRegion` (eigenpairs of their submeshes; give
    the example's a few more modes than the object's ``m``, e.g. ``m + 8``). The
    correspondences (whole meshes) are restricted to the regions
    (:func:`restrict_correspondences`) and :func:`register` runs on the submeshes.

    Args:
        object_region: The object's local region (its ``m`` modes are registered).
        example_region: The counterpart region on the example mesh.
        correspondences: Region pairs on the whole meshes.
        **kwargs: Passed to :func:`register` (``method``, ``mu``, ``cache``, ``comm``, ...).

    Returns:
        ``(registered example region, Registration)``: the example region with the
        registered submesh spectrum (``m`` modes, mode :math:`i` corresponding to the object
        region's mode :math:`i`).
    """
    pairs = restrict_correspondences(correspondences, object_region, example_region)
    kwargs.setdefault("m", object_region.m)
    reg = register(
        object_region.submesh,
        object_region.spectrum,
        example_region.submesh,
        example_region.spectrum,
        pairs,
        **kwargs,
    )
    return example_region.with_spectrum(reg.spectrum), reg
