"""Registration of an example's eigenfunctions to the object's."""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from fem_lb.geometry import (
    MeshError,
    SurfaceMesh,
    check_positions,
    region_vertices,
    tet_mass,
    vertex_mass,
)
from fem_lb.parallel import log
from fem_lb.spectra import Spectrum, replace_eigenpairs

__all__ = [
    "DEFAULT_CACHE_DIR",
    "Indicator",
    "METHODS",
    "Registration",
    "SOLVERS",
    "check_indicator_values",
    "cluster_groups",
    "correspondence_coefficients",
    "indicator_functions",
    "register",
    "register_region",
    "registration_key",
    "restrict_correspondences",
    "transfer_correlation",
]


DEFAULT_CACHE_DIR = ".fem_lb_cache"
METHODS = ("signs", "procrustes", "coupled")
SOLVERS = ("lm", "gd")
_CACHE_VERSION = "fem_lb.registration.v1"
_ARMIJO = 1e-4


# --------------------------------------------------------------------------- data
def check_indicator_values(values: np.ndarray, label: str) -> np.ndarray:
    """Check per-vertex indicator values: finite, non-negative, not all zero.

    Args:
        values: ``(n,)`` float array.
        label: What they are (a file, a correspondence), the start of every message.

    Returns:
        ``values``.

    Raises:
        ValueError: ``"{label}: value at vertex i is nan (k NaN/inf values)"``, a negative
            value, or values that are zero everywhere.
    """
    bad = np.flatnonzero(~np.isfinite(values))
    if bad.size:
        raise ValueError(
            f"{label}: value at vertex {bad[0]} is {values[bad[0]]} ({bad.size} NaN/inf values)"
        )
    neg = np.flatnonzero(values < 0)
    if neg.size:
        raise ValueError(
            f"{label}: negative value {values[neg[0]]:.6g} at vertex {neg[0]} ({neg.size} "
            "negative values; indicator functions must be >= 0)"
        )
    if not np.any(values > 0):
        raise ValueError(f"{label}: zero everywhere (no vertex has a positive value)")
    return values


@dataclass(frozen=True)
class Indicator:
    r"""A correspondence given directly as a real-valued per-vertex function.

    Instead of a vertex set (whose indicator is 1 on it, 0 elsewhere), any non-negative
    function :math:`\chi` with one value per vertex -- a smooth weight, a soft or fuzzy
    selection -- P1-interpolated and, like a vertex set's indicator, normalised to
    :math:`\|\chi\|_s = 1` (so its overall scale does not matter). Wrap the values in
    this class to mark them as function values: a plain float array is read as vertex
    indices.

    Attributes:
        values: ``(n,)`` non-negative finite values, not all zero, one per vertex of the
            mesh it is given on.
        name: What it is (e.g. its file), used in messages.
    """

    values: ArrayLike
    name: str = ""

    def check(self, n_vertices: int, what: str = "indicator") -> np.ndarray:
        """The validated values as float64 ``(n,)``.

        Args:
            n_vertices: Number of vertices of the mesh.
            what: The correspondence it belongs to (e.g. ``"correspondence 2: object
                region"``), used in messages.

        Raises:
            ValueError: Not one real value per vertex, NaN/inf, a negative value, or zero
                everywhere (each message names ``what`` and :attr:`name`).
        """
        label = f"{what} (indicator {self.name})" if self.name else f"{what} (indicator)"
        arr = np.asarray(self.values)
        if np.iscomplexobj(arr) or not (np.issubdtype(arr.dtype, np.number) or arr.dtype == bool):
            raise ValueError(f"{label}: values must be real numbers, got dtype {arr.dtype}")
        arr = np.asarray(arr, dtype=np.float64).reshape(-1) if arr.ndim <= 1 else arr
        if arr.shape != (n_vertices,):
            raise ValueError(
                f"{label}: {arr.size if arr.ndim == 1 else arr.shape} values, but the mesh "
                f"has {n_vertices} vertices (one value per vertex)"
            )
        return check_indicator_values(arr, label)


def _region_values(region: Any, n_vertices: int, what: str) -> np.ndarray:
    """``(n,)`` values of a region: its indicator (0/1), or an :class:`Indicator`'s."""
    if isinstance(region, Indicator):
        return region.check(n_vertices, what)
    out = np.zeros(n_vertices)
    out[region_vertices(region, n_vertices, name=what)] = 1.0
    return out


def _region_key(region: Any, n_vertices: int) -> np.ndarray:
    """What the cache key holds of a region: its sorted vertices or indicator values."""
    if isinstance(region, Indicator):
        return region.check(n_vertices)
    return region_vertices(region, n_vertices)


def indicator_functions(
    n_vertices: int,
    regions: Sequence[ArrayLike | Indicator],
    mass: Any,
    *,
    name: str = "mesh",
    cell: str = "triangle",
) -> np.ndarray:
    r"""Indicator functions of regions, normalised to :math:`\|\chi_r\|_s = 1`.

    Args:
        n_vertices: Number of vertices of the mesh.
        regions: ``q`` vertex-index arrays, boolean masks or :class:`Indicator` functions.
        mass: ``(n, n)`` vertex mass matrix.
        name: Used in messages (``"object"``, ``"example 'cyl'"``).
        cell: ``"triangle"`` or ``"tetrahedron"``: the mesh's cells, used in messages.

    Returns:
        ``(n, q)`` dense matrix.

    Raises:
        ValueError: A region is empty or names a vertex outside ``0..n-1``; an invalid
            :class:`Indicator` (:meth:`Indicator.check`).
    """
    out = np.zeros((n_vertices, len(regions)))
    for r, reg in enumerate(regions):
        out[:, r] = _region_values(reg, n_vertices, f"correspondence {r}: {name} region")
    norms = np.sqrt(np.einsum("ir,ir->r", out, mass @ out))
    bad = np.flatnonzero(~(norms > 0))
    if bad.size:
        measure = "volume" if cell == "tetrahedron" else "area"
        raise ValueError(
            f"correspondence {bad[0]}: {name} region has zero {measure} (its vertices belong "
            f"to no {cell})"
        )
    return out / norms


def correspondence_coefficients(phi: np.ndarray, mass: Any, indicators: np.ndarray) -> np.ndarray:
    r""":math:`F^T M \Phi`: the correspondences projected onto the eigenfunctions, ``(q, k)``."""
    return indicators.T @ (mass @ phi)


def transfer_correlation(
    phi_obj: np.ndarray, mass_obj: Any, phi_ex: np.ndarray, vertex_map: ArrayLike
) -> np.ndarray:
    r"""Correlation of object eigenfunctions with example functions transferred by a map.

    :math:`g_i = (\Phi_{ex})_{\pi(v), i}` at each object vertex :math:`v`, and
    :math:`\rho_i = \langle f_i, g_i\rangle_s / (\|f_i\|_s \|g_i\|_s)` in the object's mass.

    Args:
        phi_obj: ``(n_obj, m)`` object eigenfunctions.
        mass_obj: ``(n_obj, n_obj)`` object vertex mass.
        phi_ex: ``(n_ex, m)`` (registered) example functions.
        vertex_map: ``(n_obj,)`` example vertex index of each object vertex.

    Returns:
        ``(m,)`` signed correlations in ``[-1, 1]``.
    """
    vmap = np.asarray(vertex_map, dtype=np.int64)
    if vmap.shape != (phi_obj.shape[0],):
        raise ValueError(f"vertex_map must have shape ({phi_obj.shape[0]},), got {vmap.shape}")
    if vmap.min() < 0 or vmap.max() >= phi_ex.shape[0]:
        raise ValueError(f"vertex_map names vertices outside 0..{phi_ex.shape[0] - 1}")
    m = min(phi_obj.shape[1], phi_ex.shape[1])
    f = phi_obj[:, :m]
    g = phi_ex[vmap, :m]
    mg = mass_obj @ g
    num = np.einsum("ij,ij->j", f, mg)
    den = np.sqrt(np.einsum("ij,ij->j", f, mass_obj @ f) * np.einsum("ij,ij->j", g, mg))
    return num / np.where(den > 0, den, 1.0)


def cluster_groups(values: np.ndarray, rtol: float) -> list[list[int]]:
    """Groups of consecutive ascending values with relative gaps ``<= rtol`` (chained)."""
    groups: list[list[int]] = []
    for i, v in enumerate(values):
        if groups and abs(v - values[groups[-1][-1]]) <= rtol * abs(v):
            groups[-1].append(i)
        else:
            groups.append([i])
    return groups


def _cosines(a: np.ndarray, ba: np.ndarray) -> np.ndarray:
    """Column-wise cosine between ``a`` and ``ba`` (0 where either vanishes)."""
    num = np.einsum("ij,ij->j", a, ba)
    den = np.linalg.norm(a, axis=0) * np.linalg.norm(ba, axis=0)
    return np.where(den > 0, num / np.where(den > 0, den, 1.0), 0.0)


# --------------------------------------------------------------------------- result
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
        if self.transfer_correlation is not None:
            out["transfer_correlation"] = [float(x) for x in self.transfer_correlation]
        return out


# --------------------------------------------------------------------------- algorithms
def _sign_init(a: np.ndarray, b: np.ndarray, p: int, m: int) -> np.ndarray:
    A = np.zeros((p, m))
    s = np.sign(np.einsum("ij,ij->j", a, b[:, :m]))
    s[s == 0] = 1.0
    A[np.arange(m), np.arange(m)] = s
    return A


def _procrustes_init(
    a: np.ndarray,
    b: np.ndarray,
    lam_obj: np.ndarray,
    lam_ex: np.ndarray,
    cluster_rtol: float,
    window: int,
    ratio: float,
) -> np.ndarray:
    """(b): assignment to example clusters, then Procrustes inside each cluster."""
    from scipy.optimize import linear_sum_assignment

    q, m = a.shape
    p = b.shape[1]
    groups = cluster_groups(lam_ex, cluster_rtol)
    slot_cluster = np.empty(p, dtype=np.int64)
    for g, members in enumerate(groups):
        slot_cluster[members] = g
    # rho(i, C) = |P_C a_i| / |a_i|
    an = np.linalg.norm(a, axis=0)
    rho = np.zeros((m, len(groups)))
    for g, members in enumerate(groups):
        u, s, _ = np.linalg.svd(b[:, members], full_matrices=False)
        tol = max(b.shape) * np.finfo(float).eps * (s[0] if s.size else 0.0)
        u = u[:, s > tol]
        if u.shape[1]:
            rho[:, g] = np.linalg.norm(u.T @ a, axis=0) / np.where(an > 0, an, 1.0)
    scale = float(np.exp(np.median(np.log(lam_obj[:m] / lam_ex[:m]))))
    i = np.arange(m)[:, None]
    j = np.arange(p)[None, :]
    logr = np.abs(np.log(lam_obj[:m, None] / (scale * lam_ex[None, :])))
    allowed = ((np.abs(i - j) <= window) & (logr <= np.log(ratio))) | (i == j)
    cost = -rho[:, slot_cluster] + 1e-9 * np.abs(i - j)  # ties: keep the order
    cost = np.where(allowed, cost, 1e6)
    rows, cols = linear_sum_assignment(cost)
    A = np.zeros((p, m))
    for members in groups:
        objs = rows[np.isin(cols, members)]
        if objs.size == 0:
            continue
        u, _, vt = np.linalg.svd(b[:, members].T @ a[:, objs], full_matrices=False)
        A[np.ix_(members, objs)] = u @ vt
    return A


def _residuals(A: np.ndarray, lam: np.ndarray, a: np.ndarray, b: np.ndarray):
    """Residuals of (c): eigen-residuals :math:`\\bar\\Lambda a_i - d_i a_i`, data ``bA - a``."""
    LA = lam[:, None] * A
    d = np.einsum("ij,ij->j", A, LA)
    r_off = LA - A * d
    r_data = b @ A - a
    return r_off, r_data, d


def _objective(A: np.ndarray, lam: np.ndarray, a: np.ndarray, b: np.ndarray, mu: float):
    """``(E, off, data, Euclidean gradient)`` of (c)."""
    r_off, r_data, d = _residuals(A, lam, a, b)
    off = float(np.sum(r_off * r_off))
    data = float(np.sum(r_data * r_data))
    # d|LA - A d|^2 = 2<r, L dA - dA d - A dd>,  dd_i = 2 a_i^T L da_i;  <r_i, a_i> = 0
    grad = 2.0 * (lam[:, None] * r_off - r_off * d) + 2.0 * mu * (b.T @ r_data)
    return off + mu * data, off, data, grad


def _retract(A: np.ndarray, X: np.ndarray) -> np.ndarray:
    """QR retraction :math:`\\mathrm{qf}(A + X)` with a positive diagonal of :math:`R`."""
    Q, R = np.linalg.qr(A + X)
    d = np.sign(np.diag(R))
    d[d == 0] = 1.0
    return Q * d


def _tangent_basis(A: np.ndarray) -> np.ndarray:
    """Orthonormal basis of the tangent space at ``A``: ``(dim, p, m)``.

    :math:`\\xi = A\\Omega + A_\\perp K` with :math:`\\Omega` skew (entries
    :math:`\\pm 1/\\sqrt2`) and :math:`K` of unit entries; ``dim = pm - m(m+1)/2``.
    """
    p, m = A.shape
    Q = np.linalg.qr(A, mode="complete")[0]
    perp = Q[:, m:]
    iu, ju = np.triu_indices(m, 1)
    n_skew = iu.size
    out = np.zeros((n_skew + (p - m) * m, p, m))
    s = 1.0 / np.sqrt(2.0)
    k = np.arange(n_skew)
    out[k, :, ju] = s * A[:, iu].T  # (A Omega)[:, j] = sum_i A[:, i] Omega[i, j]
    out[k, :, iu] = -s * A[:, ju].T
    if p > m:
        rr, cc = np.meshgrid(np.arange(p - m), np.arange(m), indexing="ij")
        k = n_skew + np.arange((p - m) * m)
        out[k, :, cc.ravel()] = perp[:, rr.ravel()].T
    return out


def _levenberg_marquardt(
    A: np.ndarray,
    lam: np.ndarray,
    a: np.ndarray,
    b: np.ndarray,
    mu: float,
    max_iter: int,
    gtol: float,
) -> tuple[np.ndarray, int, bool]:
    """(c) by Riemannian Levenberg–Marquardt (a trust-region Gauss–Newton method)."""
    sq = np.sqrt(mu)

    def stacked(A):
        r_off, r_data, d = _residuals(A, lam, a, b)
        return np.concatenate([r_off.ravel(), sq * r_data.ravel()]), d

    r, d = stacked(A)
    f = float(r @ r)
    nu = None
    factor = 2.0
    it = 0
    for it in range(1, max_iter + 1):  # noqa: B007
        T = _tangent_basis(A)  # (dim, p, m)
        LT = lam[None, :, None] * T
        dd = 2.0 * np.einsum("pm,kpm->km", lam[:, None] * A, T)
        J_off = LT - T * d[None, None, :] - A[None] * dd[:, None, :]
        J_data = sq * np.einsum("qp,kpm->kqm", b, T)
        J = np.concatenate([J_off.reshape(T.shape[0], -1), J_data.reshape(T.shape[0], -1)], 1).T
        g = J.T @ r  # the Riemannian gradient of E is 2 g in these coordinates
        if 2.0 * np.linalg.norm(g) <= gtol:
            return A, it - 1, True
        H = J.T @ J
        if nu is None:
            nu = 1e-6 * max(float(np.max(np.diag(H))), 1e-300)
        while True:
            step = -np.linalg.solve(H + nu * np.eye(H.shape[0]), g)
            A_new = _retract(A, np.tensordot(step, T, axes=1))
            r_new, d_new = stacked(A_new)
            f_new = float(r_new @ r_new)
            predicted = float(step @ (nu * step - g))  # = f - model(step), > 0
            rho = (f - f_new) / predicted if predicted > 0 else -1.0
            if rho > 0:
                nu *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
                factor = 2.0
                break
            nu *= factor
            factor *= 2.0
            if np.linalg.norm(step) <= 1e-15 * np.sqrt(A.shape[1]) or not np.isfinite(nu):
                return A, it - 1, True  # no decrease possible at round-off level
        small = f - f_new <= 1e-15 * max(f, 1e-300) and np.linalg.norm(step) <= 1e-10
        A, r, d, f = A_new, r_new, d_new, f_new
        if small:
            return A, it, True
    return A, it, False


def _riemannian_descent(
    A: np.ndarray,
    lam: np.ndarray,
    a: np.ndarray,
    b: np.ndarray,
    mu: float,
    max_iter: int,
    gtol: float,
) -> tuple[np.ndarray, int, bool]:
    """(c) by Riemannian gradient descent, Armijo backtracking from a BB trial step."""
    f, _, _, G = _objective(A, lam, a, b, mu)
    g = G - A @ (0.5 * (A.T @ G + G.T @ A))
    gn2 = float(np.sum(g * g))
    step = 1.0 / max(np.sqrt(gn2), 1e-300)
    history = [f]
    it = 0
    for it in range(1, max_iter + 1):  # noqa: B007
        if np.sqrt(gn2) <= gtol:
            return A, it - 1, True
        t = step
        for _ in range(60):
            A_new = _retract(A, -t * g)
            f_new, _, _, G_new = _objective(A_new, lam, a, b, mu)
            if f_new <= f - _ARMIJO * t * gn2:
                break
            t *= 0.5
        else:
            return A, it - 1, True  # no decrease possible at round-off level
        g_new = G_new - A_new @ (0.5 * (A_new.T @ G_new + G_new.T @ A_new))
        s = A_new - A
        y = g_new - g
        sy = abs(float(np.sum(s * y)))
        step = float(np.sum(s * s)) / sy if sy > 0 else 2.0 * t
        step = min(max(step, 1e-3 * t), 1e3 * t)
        A, f, g = A_new, f_new, g_new
        gn2 = float(np.sum(g * g))
        history.append(f)
        if len(history) > 20 and history[-21] - f <= 1e-15 * max(abs(f), 1e-300):
            return A, it, True
    return A, it, bool(np.sqrt(gn2) <= gtol)


# --------------------------------------------------------------------------- cache
def registration_key(arrays: Sequence[np.ndarray], params: dict) -> str:
    """sha256 of arrays (dtype, shape and bytes) and JSON parameters."""
    h = hashlib.sha256(_CACHE_VERSION.encode())
    h.update(json.dumps(params, sort_keys=True).encode())
    for arr in arrays:
        x = np.ascontiguousarray(arr)
        h.update(f"|{x.dtype.str}{x.shape}|".encode())
        h.update(x.tobytes())
    return h.hexdigest()


def _load(path: Path, key: str, shape: tuple[int, int]) -> dict | None:
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError):
        return None
    if str(data.get("key", "")) != key or data.get("rotation", np.zeros(0)).shape != shape:
        return None
    return data


def _save(path: Path, **arrays: Any) -> None:
    """Write ``arrays`` to ``path`` atomically (unique temporary file + rename)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}-", suffix=".npz")
    try:
        with os.fdopen(fd, "wb") as fh:
            np.savez(fh, **arrays)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


# --------------------------------------------------------------------------- driver
def _mass_and_cells(mesh: Any, lumped: bool) -> tuple[Any, np.ndarray, str]:
    """``(vertex mass, cells for the cache key, cell kind)`` of a surface or a tet mesh.

    A mesh with ``tets`` (:class:`~fem_lb.shape_space.VolumeMesh`) gets the P1 volume mass
    (:func:`~fem_lb.shape_space.tet_mass`); any other the surface mass of its
    ``corner_triangles`` (:func:`~fem_lb.shape_space.vertex_mass`).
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


def _spectrum_arrays(surface: SurfaceMesh, spectrum: Spectrum, what: str):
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


def register(
    object_surface: SurfaceMesh,
    object_spectrum: Spectrum,
    example_surface: SurfaceMesh,
    example_spectrum: Spectrum,
    correspondences: Sequence[tuple[ArrayLike, ArrayLike]],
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
    comm: Any = None,
) -> Registration:
    r"""Register an example's eigenfunctions to the object's (Section 5.1). Collective.

    Surfaces (:class:`~fem_lb.mesh.SurfaceMesh`, LB eigenpairs) or tetrahedral meshes
    (:class:`~fem_lb.shape_space.VolumeMesh`, volumetric eigenpairs
    :func:`fem_lb.volumetric.volume_eigenpairs`; P1 volume mass, regions of volume
    vertices), see the module.

    Args:
        object_surface: The object's mesh (a surface, or a mesh with ``vertices`` and
            ``tets``).
        object_spectrum: Its eigenpairs (:func:`fem_lb.spectra.eigenpairs`, or
            :func:`fem_lb.volumetric.volume_eigenpairs` for a tet mesh).
        example_surface: The example's mesh (of the same kind).
        example_spectrum: Its eigenpairs; at least ``m`` of them (a few more let object
            modes match example modes further up, e.g. ``m + 8``).
        correspondences: ``q`` pairs ``(object_region, example_region)`` of
            corresponding regions: vertex-index arrays, boolean masks, or real-valued
            per-vertex functions wrapped in :class:`Indicator` (any mix).
        m: Number of object modes registered (default all the object's).
        method: ``"signs"`` (a), ``"procrustes"`` (b) or ``"coupled"`` (c); see the module.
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

    Returns:
        The :class:`Registration`.

    Raises:
        ValueError: No correspondences, an empty region or one naming a missing vertex,
            ``m`` larger than either spectrum, bad parameters, a surface registered to a
            tet mesh.
        MeshError: Spectra that do not match their meshes, NaN coordinates.
    """
    from mpi4py import MPI

    t0 = time.perf_counter()
    comm = comm or MPI.COMM_WORLD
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
    if len(correspondences) == 0:
        raise ValueError("no correspondences given: at least one region pair is required")
    obj_regions, ex_regions = [], []
    for r, pair in enumerate(correspondences):
        if len(pair) != 2:
            raise ValueError(f"correspondence {r} must be a pair (object, example) of regions")
        obj_regions.append(pair[0])
        ex_regions.append(pair[1])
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
    a = correspondence_coefficients(phi_o, mass_o, F)
    b = correspondence_coefficients(phi_e, mass_e, G)
    vmap = None
    if vertex_map is not None:
        vmap = np.asarray(vertex_map, dtype=np.int64)
        if vmap.shape != (object_surface.n_vertices,) or vmap.min() < 0:
            raise ValueError("vertex_map must hold one example vertex per object vertex")
        if vmap.max() >= example_surface.n_vertices:
            raise ValueError("vertex_map names vertices outside the example mesh")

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
    arrays = [
        object_surface.vertices,
        cells_o,
        lam_o,
        phi_o,
        example_surface.vertices,
        cells_e,
        lam_e,
        phi_e,
    ]
    for ro, re in zip(obj_regions, ex_regions, strict=True):
        arrays.append(_region_key(ro, object_surface.n_vertices))
        arrays.append(_region_key(re, example_surface.n_vertices))
    key = registration_key(arrays, params)

    result = None
    path = None
    if comm.rank == 0:
        if cache:
            path = Path(cache_dir if cache_dir is not None else DEFAULT_CACHE_DIR)
            path = path / f"registration-{key}.npz"
            hit = _load(path, key, (p, m))
            if hit is not None:
                result = dict(hit, from_cache=True)
        if result is None:
            try:
                result = dict(_compute(a, b, lam_o, lam_e, params), from_cache=False)
                if cache:
                    stored = {k: np.asarray(v) for k, v in result.items() if k != "from_cache"}
                    try:
                        _save(path, key=np.array(key), **stored)
                    except OSError as exc:  # an unwritable cache costs a recomputation only
                        log.warning("registration cache not written (%s): %s", path, exc)
            except Exception as exc:  # noqa: BLE001 - re-raised on every rank below
                result = {"error": exc}
    result = comm.bcast(result, root=0)
    path_s = comm.bcast(None if path is None else str(path), root=0)
    comm.barrier()
    if "error" in result:
        raise result["error"]

    A = np.asarray(result["rotation"], dtype=np.float64)
    phi_reg = phi_e @ A
    lam_reg = np.einsum("ij,i,ij->j", A, lam_e, A)
    clusters = [list(map(int, c)) for c in getattr(object_spectrum, "clusters", [])]
    clusters = [[i for i in c if i < m] for c in clusters]
    clusters = [c for c in clusters if c] or [[i] for i in range(m)]
    spec = replace_eigenpairs(example_spectrum, lam_reg, phi_reg, clusters)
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
    )
    if vmap is not None:
        reg.transfer_correlation = transfer_correlation(phi_o, mass_o, phi_reg, vmap)
        reg.transfer_correlation_before = transfer_correlation(phi_o, mass_o, phi_e[:, :m], vmap)
    reg.seconds = time.perf_counter() - t0
    return reg


# --------------------------------------------------------------------------- local regions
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


def _compute(a: np.ndarray, b: np.ndarray, lam_o: np.ndarray, lam_e: np.ndarray, prm: dict) -> dict:
    """The registration proper (rank 0)."""
    m, p, mu, method = prm["m"], prm["p"], prm["mu"], prm["method"]
    cluster_rtol = prm["cluster_rtol"]
    scale = float(np.linalg.norm(a))
    if not scale > 0:
        raise ValueError(
            "the object's correspondence regions are orthogonal to all its eigenfunctions "
            "(every region's indicator has zero projection); use other regions"
        )
    a, b = a / scale, b / scale  # data term relative to |a|_F^2
    lam = lam_e / lam_e[m - 1]
    if prm[
        "average_clusters"
    ]:  # near-degenerate example clusters count as degenerate in the off term
        lam = lam.copy()
        for members in cluster_groups(lam_e, cluster_rtol):
            lam[members] = lam[members].mean()
    if method == "signs":
        A = _sign_init(a, b, p, m)
    else:
        A = _procrustes_init(
            a, b, lam_o, lam_e, cluster_rtol, prm["reorder_window"], prm["reorder_ratio"]
        )
    assignment = np.argmax(np.abs(A), axis=0)
    f0, off, data, _ = _objective(A, lam, a, b, mu)
    iterations, converged = 0, True
    if method == "coupled":
        descend = _levenberg_marquardt if prm["solver"] == "lm" else _riemannian_descent
        A, iterations, converged = descend(A, lam, a, b, mu, prm["max_iter"], prm["gtol"])
    f, off, data, _ = _objective(A, lam, a, b, mu)
    return {
        "rotation": A,
        "assignment": assignment,
        "objective_initial": f0,
        "objective": f,
        "off": off,
        "data": data,
        "iterations": iterations,
        "converged": converged,
    }
