r"""The Laplace–Beltrami shape space: projection, reconstruction, examples (Sections 5.2–7).

A shape :math:`x \in \mathbb{R}^{n\times 3}` (coordinates at the vertices of a mesh
with leading non-constant, s-normalised eigenpairs :math:`(\lambda_i, f_i)`,
:math:`f^T M f = I`) is represented by the :math:`m\times 3` coefficient matrix

.. math:: c_{id} = \langle x_d - \bar x_d,\ \lambda_i f_i\rangle_s
          = \lambda_i\,\big(f^T M (x - 1\bar x^T)\big)_{id}, \qquad 1 \le i \le m

(:meth:`ShapeBasis.coefficients`, Section 5.2), and a coefficient displacement
:math:`d` is brought back to the vertices with :math:`\sum_i d^i f_i / \lambda_i`
(:meth:`ShapeBasis.displacement`, Section 5.3). Eq. (9) reconstructs any point
:math:`e` of the shape space on the object's mesh,
:math:`x = x_{rest} + \sum_i (e^i - c^i_{rest}) f_i/\lambda_i`
(:meth:`ShapeBasis.reconstruct_example`).

Mass matrix. :math:`M` is the vertex mass of the s-inner product (Eqs. 4, 5): the P1
consistent mass :math:`M_{ij} = \sum_T |T|(1 + \delta_{ij})/12`, or the lumped (Eq. 5)
:math:`M_{ii} = s(x_i) = \sum_{T \ni i}|T|/3` (:func:`vertex_mass`). By default the one
the spectrum was computed with is used, so :math:`f^T M f = I` holds exactly for P1
spectra and the projection followed by the reconstruction is the :math:`M`-orthogonal
projection onto :math:`\mathrm{span}(f_1..f_m)`. (For degree 2/3 spectra only the corner
values are used and the P1 vertex mass is an approximation of the FEM inner product.)

Invariances.

* Scale: scaling a shape by :math:`a` scales :math:`\lambda` by :math:`a^{-2}`, :math:`f`
  by :math:`a^{-1}` and :math:`M` by :math:`a^2`, so :math:`c` is unchanged (exactly in
  exact arithmetic; to the eigensolver's reproducibility, :math:`\sim 10^{-12}`, in
  practice).
* Translation: the constant eigenfunction (the only one that sees a translation) is
  excluded, and :math:`\langle 1, f_i\rangle_s = 0` for the others, so :math:`c` does
  not depend on the position of the shape. Numerically :math:`\langle 1, f_i\rangle_s`
  is zero only to the accuracy of the eigenvectors' orthogonality to the zero mode, and a
  translation by :math:`t` leaks :math:`\lambda_i \langle 1, f_i\rangle_s\,t` into
  :math:`c`, linearly in :math:`|t|` (measured with the SLEPc solver on a 4x1x1 bar:
  :math:`|\langle 1, f_i\rangle_s| \approx 5\cdot 10^{-15}`, a change of
  :math:`1.5\cdot 10^{-14}` per unit of :math:`|t|` against coefficients of size 4;
  eigenvectors from a looser solver would leak more). :meth:`ShapeBasis.coefficients`
  therefore subtracts the :math:`M`-weighted centroid :math:`\bar x` first, which changes
  nothing mathematically and makes :math:`c` translation invariant to round-off for any
  basis. The centroid is what the excluded constant mode carries;
  :meth:`ShapeBasis.reconstruct` takes it back as an argument.
* Rotation: :math:`c(xQ) = c(x)\,Q` for any orthogonal :math:`Q` (rows are points), so a
  rigid rotation of a shape acts on its coefficient matrix from the right;
  :func:`kabsch` and :func:`rigid_weights` (item 5) remove it.

Examples (Section 6): :class:`Example` is an absolute example (a pose projected onto its
own, registered, basis) or a relative one (a ``(rest, deformed)`` pair of poses of one
example mesh, contributing :math:`c_{rest} + (e_{def} - e_{rest})`); :func:`example_matrix`
stacks them for :mod:`fem_lb.weights`.

Local examples (Section 7): :class:`MaskedRegion` projects the geometry of a region (zero
outside it) onto the object's global eigenfunctions; :class:`LocalRegion` projects it onto
local-support eigenfunctions computed on the region's submesh (:func:`region_submesh`).
Each has its own coefficients, and its reconstructed displacement is restricted to it.
:class:`MaskedBasis` is a masked region's view of the global basis at its vertices (what
:class:`fem_lb.interpolation.RegionalInterpolator` interpolates in), and
:class:`RegionExample` an example of a region given on another mesh (its counterpart
region there, on a registered basis).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike

from fem_lb.mesh import (
    MeshError,
    SurfaceMesh,
    boundary_of_tetrahedra,
    from_arrays,
    triangle_areas,
)
from fem_lb.spectra import Spectrum, clusters_of

__all__ = [
    "Example",
    "LocalRegion",
    "MaskedBasis",
    "MaskedRegion",
    "RegionExample",
    "RigidAlignment",
    "ShapeBasis",
    "VolumeBasis",
    "VolumeMesh",
    "align_to_examples",
    "as_spectrum",
    "check_positions",
    "example_matrix",
    "kabsch",
    "region_submesh",
    "region_vertices",
    "replace_eigenpairs",
    "rigid_weights",
    "rotate_back",
    "tet_mass",
    "vertex_mass",
]

MASS_KINDS = ("consistent", "lumped")


# --------------------------------------------------------------------------- helpers
def vertex_mass(
    vertices: ArrayLike, triangles: ArrayLike, *, lumped: bool = False
) -> sp.csr_matrix:
    r"""The P1 vertex mass matrix of the s-inner product (Eqs. 4, 5), vectorised.

    Consistent: :math:`M_{ij} = \sum_{T \ni i,j} |T|\,(1 + \delta_{ij})/12`. Lumped (Eq. 5):
    :math:`M_{ii} = s(x_i) = \sum_{T \ni i} |T|/3`, the row sums of the consistent one; the
    :math:`s(x_i)` add up to the area of the mesh.

    Args:
        vertices: ``(n, 3)`` corner vertex coordinates.
        triangles: ``(T, 3)`` (or higher-order ``(T, 6|10)``; only the corners are used).
        lumped: Return the diagonal (lumped) mass.

    Returns:
        ``(n, n)`` symmetric CSR matrix.
    """
    x = np.asarray(vertices, dtype=np.float64)
    tri = np.asarray(triangles, dtype=np.int64)[:, :3]
    n = x.shape[0]
    area = triangle_areas(x, tri)
    if lumped:
        s = np.bincount(tri.ravel(), weights=np.repeat(area / 3.0, 3), minlength=n)
        return sp.diags(s, format="csr")
    rows = np.repeat(tri, 3, axis=1).ravel()
    cols = np.tile(tri, (1, 3)).ravel()
    local = (np.ones((3, 3)) + np.eye(3)).ravel() / 12.0
    vals = (area[:, None] * local[None, :]).ravel()
    return sp.coo_matrix((vals, (rows, cols)), shape=(n, n)).tocsr()


def as_spectrum(
    eigenvalues: ArrayLike,
    eigenvectors: ArrayLike,
    *,
    lumped: bool = False,
    clusters: list[list[int]] | None = None,
) -> Spectrum:
    """Wrap eigenpairs from elsewhere (a dense reference, a registration) as a Spectrum.

    Args:
        eigenvalues: ``(k,)`` positive eigenvalues.
        eigenvectors: ``(n, k)`` s-normalised eigenfunctions at the vertices.
        lumped: Whether they are orthonormal in the lumped mass.
        clusters: Index groups of equal eigenvalues (default: :func:`clusters_of`).
    """
    lam = np.asarray(eigenvalues, dtype=np.float64).reshape(-1)
    vec = np.asarray(eigenvectors, dtype=np.float64)
    if vec.ndim != 2 or vec.shape[1] != lam.size:
        raise ValueError(
            f"eigenvectors must have shape (n, {lam.size}) to match the eigenvalues, "
            f"got {vec.shape}"
        )
    if clusters is None:
        clusters = clusters_of(lam) if np.all(np.diff(lam) >= 0) else [[i] for i in range(lam.size)]
    return Spectrum(
        eigenvalues=lam,
        eigenvectors=vec,
        components=1,
        n_vertices=vec.shape[0],
        n_dofs=vec.shape[0],
        degree=1,
        geometry_order=1,
        lumped=lumped,
        seconds=0.0,
        clusters=clusters,
    )


def check_positions(x: ArrayLike, n: int, *, name: str = "positions") -> np.ndarray:
    """Validate vertex positions: shape ``(n, 3)``, real and finite.

    Args:
        x: The positions.
        n: Expected number of vertices.
        name: What they are (used in the message, e.g. ``"example 'twist'"``).

    Returns:
        A float64 ``(n, 3)`` array.

    Raises:
        MeshError: Wrong shape, or a NaN/inf coordinate (the message names the first vertex).
    """
    arr = np.asarray(x)
    if np.iscomplexobj(arr):
        raise MeshError(f"{name}: coordinates must be real, got dtype {arr.dtype}")
    arr = np.asarray(arr, dtype=np.float64)
    if arr.shape != (n, 3):
        raise MeshError(f"{name}: expected positions of shape ({n}, 3), got {arr.shape}")
    bad = np.flatnonzero(~np.isfinite(arr).all(axis=1))
    if bad.size:
        raise MeshError(
            f"{name}: vertex {bad[0]} has a non-finite coordinate {arr[bad[0]].tolist()} "
            f"({bad.size} such vertices)"
        )
    return arr


def _check_matrix(d: ArrayLike, m: int, name: str) -> np.ndarray:
    arr = np.asarray(d, dtype=np.float64)
    if arr.shape != (m, 3):
        raise ValueError(f"{name} must have shape ({m}, 3), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
    return arr


def region_vertices(region: ArrayLike, n: int, *, name: str = "region") -> np.ndarray:
    """Validate a vertex-index set: non-empty integers in ``0..n-1``; sorted and unique.

    A boolean mask of length ``n`` is accepted too.

    Raises:
        ValueError: Empty, non-integer, or naming a vertex outside ``0..n-1``.
    """
    arr = np.asarray(region)
    if arr.dtype == bool:
        if arr.shape != (n,):
            raise ValueError(f"{name}: a boolean mask must have length {n}, got {arr.shape}")
        arr = np.flatnonzero(arr)
    arr = arr.reshape(-1)
    if arr.size == 0:
        raise ValueError(f"{name} is empty (no vertices)")
    if not np.issubdtype(arr.dtype, np.integer):
        if np.issubdtype(arr.dtype, np.floating) and np.all(arr == np.round(arr)):
            arr = arr.astype(np.int64)
        else:
            raise ValueError(f"{name}: vertex indices must be integers, got dtype {arr.dtype}")
    arr = np.unique(arr.astype(np.int64))
    if arr[0] < 0 or arr[-1] >= n:
        bad = arr[0] if arr[0] < 0 else arr[-1]
        raise ValueError(
            f"{name} names vertex {int(bad)}, but the mesh has {n} vertices (0..{n - 1})"
        )
    return arr


# --------------------------------------------------------------------------- the basis
class ShapeBasis:
    r"""Projection onto, and reconstruction from, the scaled eigenfunctions of one mesh.

    Args:
        surface: The mesh (its corner vertices are the rest configuration
            :math:`x_{rest}`).
        spectrum: Its eigenpairs (:func:`fem_lb.spectra.eigenpairs`, or a registered
            spectrum from :func:`fem_lb.registration.register`): ``eigenvalues (k,)``,
            ``eigenvectors (n_vertices, k)``.
        m: Number of leading eigenpairs used (default all ``k``).
        mass: ``"consistent"`` (P1), ``"lumped"`` (Eq. 5), an explicit ``(n, n)`` matrix,
            or ``None``: the kind the spectrum was computed with (``spectrum.lumped``).

    Raises:
        ValueError: ``m`` out of ``1..k``, non-positive or non-finite eigenvalues,
            an unknown mass kind.
        MeshError: Eigenvectors that do not match the mesh's vertices.

    Attributes:
        surface: The mesh.
        m: Number of modes.
        eigenvalues: ``(m,)``.
        eigenvectors: ``(n, m)``.
        mass: ``(n, n)`` CSR vertex mass.
        mass_kind: ``"consistent"``, ``"lumped"`` or ``"given"``.
        x_rest: ``(n, 3)`` rest positions (a copy of the corner vertices).
    """

    def __init__(
        self,
        surface: SurfaceMesh,
        spectrum: Spectrum,
        m: int | None = None,
        *,
        mass: str | sp.spmatrix | np.ndarray | None = None,
    ) -> None:
        name = surface.name
        lam = np.asarray(spectrum.eigenvalues, dtype=np.float64).reshape(-1)
        phi = np.asarray(spectrum.eigenvectors, dtype=np.float64)
        n = surface.n_vertices
        k = lam.size
        if phi.ndim != 2 or phi.shape != (n, k):
            raise MeshError(
                f"{name}: eigenvectors of shape {phi.shape} do not match the mesh's {n} "
                f"vertices and {k} eigenvalues (expected ({n}, {k}))"
            )
        if m is None:
            m = k
        if not isinstance(m, int | np.integer) or m < 1:
            raise ValueError(f"{name}: m must be a positive integer, got {m!r}")
        if m > k:
            raise ValueError(
                f"{name}: m = {m} modes requested, but the spectrum has only {k} eigenpairs "
                f"(compute at least {m} with fem_lb.spectra.eigenpairs)"
            )
        lam = lam[:m]
        if not np.all(np.isfinite(lam)) or np.any(lam <= 0):
            raise ValueError(
                f"{name}: eigenvalues must be positive and finite (the constant mode is "
                f"excluded), got {lam[~(np.isfinite(lam) & (lam > 0))][:3].tolist()}"
            )
        if not np.all(np.isfinite(phi[:, :m])):
            raise ValueError(f"{name}: eigenvectors contain NaN or inf")
        self.surface = surface
        self.m = int(m)
        self.eigenvalues = lam.copy()
        self.eigenvectors = np.ascontiguousarray(phi[:, :m])
        self.spectrum = spectrum
        self.x_rest = check_positions(surface.vertices, n, name=f"{name}: rest vertices")
        self.mass_kind, self.mass = self._mass(mass, bool(getattr(spectrum, "lumped", False)))
        self._ones_mass = np.asarray(self.mass.sum(axis=0)).ravel()  # 1^T M
        self._total = float(self._ones_mass.sum())
        self._rest: np.ndarray | None = None

    def _mass(self, mass: Any, lumped: bool) -> tuple[str, sp.csr_matrix]:
        n = self.n_vertices
        tri = self.surface.corner_triangles
        if mass is None:
            mass = "lumped" if lumped else "consistent"
        if isinstance(mass, str):
            if mass not in MASS_KINDS:
                raise ValueError(f"mass must be one of {MASS_KINDS} or a matrix, got {mass!r}")
            return mass, vertex_mass(self.x_rest, tri, lumped=mass == "lumped")
        mat = sp.csr_matrix(mass, dtype=np.float64)
        if mat.shape != (n, n):
            raise ValueError(f"{self.name}: mass must be ({n}, {n}), got {mat.shape}")
        return "given", mat

    # ------------------------------------------------------------------ properties
    @property
    def name(self) -> str:
        """The mesh name (used in messages)."""
        return self.surface.name

    @property
    def n_vertices(self) -> int:
        """Number of vertices of the mesh."""
        return self.surface.n_vertices

    @property
    def area(self) -> float:
        """Total mass :math:`1^T M 1` (the surface area)."""
        return self._total

    @property
    def rest_coefficients(self) -> np.ndarray:
        """:math:`c_{rest}`, the coefficients of the rest configuration, ``(m, 3)``."""
        if self._rest is None:
            self._rest = self.coefficients(self.x_rest)
        return self._rest

    def truncate(self, m: int) -> ShapeBasis:
        """The same basis with only the first ``m`` modes (shares the mass matrix)."""
        out = ShapeBasis.__new__(ShapeBasis)
        out.__dict__.update(self.__dict__)
        if not 1 <= m <= self.m:
            raise ValueError(f"{self.name}: cannot truncate {self.m} modes to m = {m}")
        out.m = int(m)
        out.eigenvalues = self.eigenvalues[:m].copy()
        out.eigenvectors = np.ascontiguousarray(self.eigenvectors[:, :m])
        out._rest = None if self._rest is None else self._rest[:m].copy()
        return out

    # ------------------------------------------------------------------ projection
    def positions(self, x: ArrayLike | None = None, *, name: str | None = None) -> np.ndarray:
        """Validated ``(n, 3)`` positions (``None``: the rest configuration)."""
        if x is None:
            return self.x_rest
        return check_positions(x, self.n_vertices, name=name or f"{self.name}: positions")

    def centroid(self, x: ArrayLike | None = None) -> np.ndarray:
        r"""The :math:`M`-weighted centroid :math:`\bar x = 1^T M x / 1^T M 1`, ``(3,)``."""
        return (self._ones_mass @ self.positions(x)) / self._total

    def coefficients(self, x: ArrayLike | None = None, *, name: str | None = None) -> np.ndarray:
        r"""Coefficients :math:`c_{id} = \lambda_i \langle x_d - \bar x_d, f_i\rangle_s`.

        Args:
            x: ``(n, 3)`` positions on this mesh (default the rest configuration).
            name: What ``x`` is, for error messages.

        Returns:
            ``(m, 3)`` coefficient matrix; invariant to translating and scaling the shape
            together with its eigenpairs, and ``c(x Q) = c(x) Q`` for orthogonal ``Q``.

        Raises:
            MeshError: ``x`` of the wrong shape or with NaN/inf coordinates.
        """
        xs = self.positions(x, name=name)
        xc = xs - self.centroid(xs)
        return self.eigenvalues[:, None] * (self.eigenvectors.T @ (self.mass @ xc))

    def projector(self) -> tuple[np.ndarray, np.ndarray]:
        r"""The linear map of :meth:`coefficients`: ``(P, w)`` with :math:`c = P(x - 1 w^Tx)`.

        :math:`P = \mathrm{diag}(\lambda) f^T M` (``(m, n)``) and :math:`w = M1/1^TM1`
        (``(n,)``, the centroid's weights).
        """
        proj = self.eigenvalues[:, None] * (self.mass.T @ self.eigenvectors).T
        return np.ascontiguousarray(proj), self._ones_mass / self._total

    def displacement(self, d: ArrayLike) -> np.ndarray:
        r"""Displacement :math:`\sum_i d^i f_i/\lambda_i` at the vertices (Section 5.3).

        Args:
            d: ``(m, 3)`` displacement in the shape space.

        Returns:
            ``(n, 3)``.
        """
        dd = _check_matrix(d, self.m, "displacement coefficients")
        return (self.eigenvectors / self.eigenvalues) @ dd

    def reconstruct(self, c: ArrayLike, centroid: ArrayLike = (0.0, 0.0, 0.0)) -> np.ndarray:
        r"""The shape :math:`\bar x + \sum_i c^i f_i/\lambda_i` with given centroid.

        With all non-constant modes and ``centroid = self.centroid(x)`` this inverts
        :meth:`coefficients`; with ``m`` modes it is the :math:`M`-orthogonal projection
        of ``x`` onto constants :math:`\oplus\,\mathrm{span}(f_1..f_m)`.
        """
        return self.displacement(c) + np.asarray(centroid, dtype=np.float64).reshape(1, 3)

    def reconstruct_example(self, e: ArrayLike) -> np.ndarray:
        r"""Eq. (9): :math:`x = x_{rest} + \sum_i (e^i - c^i_{rest}) f_i / \lambda_i`.

        Args:
            e: ``(m, 3)`` coefficients of any shape (an example, the target), expressed in
                this object's (registered) shape space.

        Returns:
            ``(n, 3)`` positions on this mesh.
        """
        ee = _check_matrix(e, self.m, "example coefficients")
        return self.x_rest + self.displacement(ee - self.rest_coefficients)

    def projection_error(self, x: ArrayLike) -> np.ndarray:
        """Per-vertex residual of reconstructing ``x`` from its coefficients, ``(n, 3)``.

        ``x - reconstruct(coefficients(x), centroid(x))``: translation removed (the
        centroid is kept), what the first ``m`` modes miss.
        """
        xs = self.positions(x)
        return xs - self.reconstruct(self.coefficients(xs), self.centroid(xs))


# --------------------------------------------------------------------------- examples
@dataclass
class Example:
    r"""An example shape for the example manifold (Section 6).

    Absolute (``rest is None``): :math:`e = c(\text{positions})` in the example's basis.
    Relative (``rest`` given): the example is the deformation ``rest -> positions`` of the
    example mesh, applied to the object: :math:`e = c_{rest}^{obj} + (e_{def} - e_{rest})`,
    with both poses projected onto the same example basis.

    Attributes:
        basis: The example's :class:`ShapeBasis`, registered to the object (its mode
            :math:`i` corresponds to the object's mode :math:`i`), with at least the
            object's ``m`` modes.
        positions: ``(n_ex, 3)`` deformed pose (default the basis mesh's vertices).
        rest: ``(n_ex, 3)`` rest pose of a relative example (``None``: absolute).
        name: Used in messages.
    """

    basis: ShapeBasis
    positions: ArrayLike | None = None
    rest: ArrayLike | None = None
    name: str = ""

    @property
    def relative(self) -> bool:
        """Whether this is a relative ``(rest, deformed)`` example."""
        return self.rest is not None

    def coefficients(self, obj: ShapeBasis) -> np.ndarray:
        """This example's point in the object's shape space, ``(obj.m, 3)``.

        Raises:
            ValueError: The example basis has fewer modes than the object's.
            MeshError: Positions of the wrong shape or with NaN/inf coordinates.
        """
        label = f"example {self.name or self.basis.name!r}"
        if self.basis.m < obj.m:
            raise ValueError(
                f"{label}: its basis has {self.basis.m} modes, the object uses m = {obj.m}"
            )
        e_def = self.basis.coefficients(self.positions, name=f"{label}: positions")[: obj.m]
        if self.rest is None:
            return e_def
        e_rest = self.basis.coefficients(self.rest, name=f"{label}: rest positions")[: obj.m]
        return obj.rest_coefficients + (e_def - e_rest)


def example_matrix(obj: ShapeBasis, examples: Sequence[Example | ArrayLike]) -> np.ndarray:
    """Stack the examples' coefficients, ``(k, m, 3)``, for :mod:`fem_lb.weights`.

    Args:
        obj: The object's basis.
        examples: :class:`Example` objects or ready ``(m, 3)`` coefficient matrices.

    Raises:
        ValueError: No examples, or one of the wrong shape / with NaN.
    """
    if len(examples) == 0:
        raise ValueError("no examples given: at least one example is required")
    out = []
    for i, ex in enumerate(examples):
        if isinstance(ex, Example | RegionExample):
            out.append(ex.coefficients(obj))
        else:
            out.append(_check_matrix(ex, obj.m, f"example {i}"))
    return np.stack(out)


# --------------------------------------------------------------------------- rigid
def kabsch(c: ArrayLike, e: ArrayLike) -> np.ndarray:
    r"""The rotation :math:`R` (det +1) minimising :math:`\|c R - e\|_F` (Kabsch).

    With :math:`c^T e = U S V^T`: :math:`R = U\,\mathrm{diag}(1, 1, \det(UV^T))\,V^T`.
    Unique when :math:`c^T e` has rank :math:`\ge 2`.

    Args:
        c: ``(m, 3)`` coefficient matrix (rows are modes, columns x, y, z).
        e: ``(m, 3)`` target matrix.
    """
    a = np.asarray(c, dtype=np.float64)
    b = np.asarray(e, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 3 or a.shape != b.shape:
        raise ValueError(f"kabsch needs two (m, 3) matrices, got {a.shape} and {b.shape}")
    u, _, vt = np.linalg.svd(a.T @ b)
    d = np.sign(np.linalg.det(u @ vt)) or 1.0
    return (u * np.array([1.0, 1.0, d])) @ vt


def rotate_back(t: ArrayLike, rotation: ArrayLike) -> np.ndarray:
    r"""Undo an alignment: the aligned frame is :math:`cR`, so :math:`t \mapsto t R^T`."""
    return np.asarray(t, dtype=np.float64) @ np.asarray(rotation, dtype=np.float64).T


def align_to_examples(
    c: ArrayLike, examples: ArrayLike
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Align ``c`` to each example separately.

    Args:
        c: ``(m, 3)`` current configuration.
        examples: ``(k, m, 3)`` examples.

    Returns:
        ``(rotations (k, 3, 3), aligned (k, m, 3) = c R_i, residuals (k,) = |c R_i - e_i|)``.
    """
    cc = np.asarray(c, dtype=np.float64)
    ex = _stack(examples, cc.shape)
    rots = np.stack([kabsch(cc, e) for e in ex])
    aligned = np.einsum("mj,kjl->kml", cc, rots)
    res = np.linalg.norm((aligned - ex).reshape(ex.shape[0], -1), axis=1)
    return rots, aligned, res


def _stack(examples: ArrayLike, shape: tuple[int, ...]) -> np.ndarray:
    ex = np.asarray(examples, dtype=np.float64)
    if ex.ndim == 2:
        ex = ex[None]
    if ex.ndim != 3 or ex.shape[0] == 0:
        raise ValueError(f"no examples given or wrong shape {ex.shape}: need (k, m, 3) with k >= 1")
    if ex.shape[1:] != tuple(shape):
        raise ValueError(f"examples of shape {ex.shape[1:]} do not match c of shape {shape}")
    if not np.all(np.isfinite(ex)):
        raise ValueError("examples contain NaN or inf")
    return ex


@dataclass(frozen=True)
class RigidAlignment:
    """Result of :func:`rigid_weights`.

    Attributes:
        rotation: ``(3, 3)``, det +1: the aligned configuration is ``c @ rotation``.
        weights: ``(k,)`` example weights of the aligned configuration (Eq. 7).
        aligned: ``(m, 3)`` ``c @ rotation``.
        residual: :math:`\\|\\sum_i w_i e_i - cR\\|_F`.
        iterations: Alternations performed.
    """

    rotation: np.ndarray
    weights: np.ndarray
    aligned: np.ndarray
    residual: float
    iterations: int

    def rotate_back(self, t: ArrayLike) -> np.ndarray:
        """A shape-space point of the aligned frame (e.g. the target) in ``c``'s frame."""
        return rotate_back(t, self.rotation)


def rigid_weights(
    c: ArrayLike,
    examples: ArrayLike,
    *,
    solver: Callable[[np.ndarray], np.ndarray] | None = None,
    max_iter: int = 50,
    rtol: float = 1e-13,
) -> RigidAlignment:
    r"""Rotation-invariant example weights: :math:`\min_{R \in SO(3),\,w \in \Delta}
    \|\sum_i w_i e_i - cR\|_F` by alternation (item 5).

    Start from the rotation of the best single-example Kabsch fit; then alternate
    :math:`w \leftarrow` Eq. (7) for :math:`cR` (:class:`fem_lb.weights.ExampleWeights`,
    warm-started) and :math:`R \leftarrow` :func:`kabsch` (:math:`c`,
    :math:`\sum_i w_i e_i`). The objective never increases; the loop stops when it
    decreases by less than ``rtol`` times :math:`\|c\|_F^2`. Every step is equivariant,
    so :math:`c Q` gives :math:`R' = Q^T R`, the same weights and the same aligned
    configuration (to round-off): the target computed in the aligned frame, rotated back
    with :meth:`RigidAlignment.rotate_back`, is the rotated target.

    Args:
        c: ``(m, 3)`` current configuration.
        examples: ``(k, m, 3)`` example coefficient matrices.
        solver: ``w = solver(c_aligned)`` (default :class:`~fem_lb.weights.ExampleWeights`).
        max_iter: Bound on the alternations.
        rtol: Relative decrease below which the alternation stops.

    Raises:
        ValueError: No examples, or shapes that do not match.
    """
    from fem_lb.weights import ExampleWeights

    cc = np.asarray(c, dtype=np.float64)
    if cc.ndim != 2 or cc.shape[1] != 3 or not np.all(np.isfinite(cc)):
        raise ValueError(f"c must be a finite (m, 3) matrix, got shape {cc.shape}")
    ex = _stack(examples, cc.shape)
    if solver is None:
        qp = ExampleWeights(ex)

        def solver(x: np.ndarray) -> np.ndarray:
            return qp.solve(x, warm_start=True)

    rots, _, res = align_to_examples(cc, ex)
    rot = rots[int(np.argmin(res))]
    scale = max(float(np.sum(cc * cc)), 1e-300)
    prev = np.inf
    it = 0
    w = np.zeros(ex.shape[0])
    for it in range(1, max_iter + 1):  # noqa: B007
        w = solver(cc @ rot)
        target = np.tensordot(w, ex, axes=1)
        rot = kabsch(cc, target)
        obj = float(np.sum((cc @ rot - target) ** 2))
        if prev - obj <= rtol * scale:
            break
        prev = obj
    aligned = cc @ rot
    resid = float(np.linalg.norm(np.tensordot(w, ex, axes=1) - aligned))
    return RigidAlignment(rot, w, aligned, resid, it)


# --------------------------------------------------------------------------- local regions
class MaskedRegion:
    r"""A local region projected onto the object's global eigenfunctions (Section 7).

    :math:`c^R_{id} = \lambda_i \langle \chi_R (x_d - \bar x^R_d), f_i\rangle_s` with the
    region's indicator :math:`\chi_R` (1 at its vertices, 0 elsewhere) and, with
    ``center=True``, the region's :math:`M`-weighted centroid
    :math:`\bar x^R = \chi_R^T M x/\chi_R^T M 1`. Centring matters here: unlike the whole
    shape, :math:`\langle\chi_R, f_i\rangle_s \ne 0`, so without it the coefficients of a
    region depend on where the shape is (an example region at another position would
    look different). ``center=False`` masks the raw coordinates as the paper describes.
    The displacement :math:`\sum_i d^i f_i/\lambda_i` is restricted to the region (zero
    elsewhere). Both are linear in the region's positions: :math:`c^R(xQ) = c^R(x)Q` for
    orthogonal :math:`Q`, and (centred) independent of a translation, so the example
    interpolation's rotation alignment applies unchanged.

    :attr:`region_basis` is the region's view used by
    :class:`fem_lb.interpolation.RegionalInterpolator` (:class:`MaskedBasis`: the global
    eigenfunctions at the region's vertices); the region's triangles (all three corners in
    the region, :attr:`triangles`) carry its target energy.

    Args:
        basis: The object's (or an example's, registered) global basis.
        vertices: Vertex indices (or a boolean mask) of the region on that mesh.
        center: Subtract the region's centroid before masking.
        name: Used in messages.

    Attributes:
        basis: The global basis.
        surface: Its mesh.
        vertices: ``(n_R,)`` sorted region vertices (also :attr:`vertex_map`).
        mask: ``(n,)`` boolean indicator of the region.
        triangles: ``(T_R, 3)`` the triangles with all corners in the region, in region
            numbering (indices into :attr:`vertices`); may be empty.
    """

    def __init__(
        self, basis: ShapeBasis, vertices: ArrayLike, *, center: bool = True, name: str = ""
    ) -> None:
        self.name = name or f"{basis.name} region"
        self.basis = basis
        self.vertices = region_vertices(vertices, basis.n_vertices, name=self.name)
        self.mask = np.zeros(basis.n_vertices, dtype=bool)
        self.mask[self.vertices] = True
        self.center = center
        self._chi_mass = basis.mass @ self.mask.astype(np.float64)  # M chi
        self._weight = float(self._chi_mass[self.mask].sum())
        if not self._weight > 0:
            raise MeshError(f"{self.name}: the region has zero area (no triangle touches it)")
        tri = np.asarray(basis.surface.corner_triangles, dtype=np.int64)
        local = np.full(basis.n_vertices, -1, dtype=np.int64)
        local[self.vertices] = np.arange(self.vertices.size)
        self.triangles = local[tri[self.mask[tri].all(axis=1)]]
        self._rest: np.ndarray | None = None
        self._region_basis: MaskedBasis | None = None

    @property
    def m(self) -> int:
        """Number of modes."""
        return self.basis.m

    @property
    def surface(self) -> Any:
        """The global basis' mesh."""
        return self.basis.surface

    @property
    def vertex_map(self) -> np.ndarray:
        """The region's vertices on the whole mesh (as :attr:`LocalRegion.vertex_map`)."""
        return self.vertices

    @property
    def shell(self) -> tuple[np.ndarray, np.ndarray]:
        """``(rows, triangles)`` of the target energy in :attr:`region_basis` numbering.

        ``rows``: the region vertices that belong to a region triangle; ``triangles`` in
        ``rows`` numbering (the ``shell`` argument of
        :class:`fem_lb.interpolation.ExampleInterpolator`).

        Raises:
            MeshError: No triangle lies entirely in the region.
        """
        if self.triangles.size == 0:
            raise MeshError(f"{self.name}: no triangle has all three vertices in the region")
        rows = np.unique(self.triangles)
        local = np.full(self.vertices.size, -1, dtype=np.int64)
        local[rows] = np.arange(rows.size)
        return rows, local[self.triangles]

    @property
    def rest_coefficients(self) -> np.ndarray:
        """Coefficients of the region of the rest configuration, ``(m, 3)``."""
        if self._rest is None:
            self._rest = self.coefficients()
        return self._rest

    @property
    def region_basis(self) -> MaskedBasis:
        """The region's view of the global basis (:class:`MaskedBasis`)."""
        if self._region_basis is None:
            self._region_basis = MaskedBasis(self)
        return self._region_basis

    def projector(self) -> tuple[np.ndarray, np.ndarray]:
        r"""``(P, w)`` with :math:`c^R = P(x_R - 1 w^T x_R)` for the region's positions
        :math:`x_R`: :math:`P = \mathrm{diag}(\lambda)\,((Mf)_R)^T` (``(m, n_R)``) and
        :math:`w = (M\chi_R)_R/\chi_R^TM1` (zero without centring)."""
        b = self.basis
        proj = b.eigenvalues[:, None] * (b.mass @ b.eigenvectors)[self.vertices].T
        if self.center:
            w = self._chi_mass[self.vertices] / self._weight
        else:
            w = np.zeros(self.vertices.size)
        return np.ascontiguousarray(proj), w

    def coefficients(self, x: ArrayLike | None = None) -> np.ndarray:
        """The region's coefficients, ``(m, 3)``; ``x`` is the whole mesh's ``(n, 3)``."""
        b = self.basis
        xs = b.positions(x, name=f"{self.name}: positions")
        if self.center:
            xs = xs - (self._chi_mass[self.mask] @ xs[self.mask]) / self._weight
        masked = np.where(self.mask[:, None], xs, 0.0)
        return b.eigenvalues[:, None] * (b.eigenvectors.T @ (b.mass @ masked))

    def displacement(self, d: ArrayLike) -> np.ndarray:
        """``(n, 3)`` displacement of ``d``, zero outside the region."""
        u = self.basis.displacement(d)
        u[~self.mask] = 0.0
        return u

    def reconstruct_example(self, e: ArrayLike) -> np.ndarray:
        """Eq. (9) for the region: rest positions plus the region's displacement."""
        ee = _check_matrix(e, self.m, "example coefficients")
        return self.basis.x_rest + self.displacement(ee - self.rest_coefficients)


class MaskedBasis:
    r"""The global eigenfunctions seen from a :class:`MaskedRegion` (its vertices only).

    Duck-types the parts of :class:`ShapeBasis` that
    :class:`fem_lb.interpolation.ExampleInterpolator` and :func:`example_matrix` use:
    positions are the region's ``(n_R, 3)``; :meth:`coefficients` is the masked projection
    (:meth:`MaskedRegion.projector`); :meth:`displacement` is
    :math:`\sum_i d^i f_i/\lambda_i` at the region's vertices; Eq. (9) on the region is
    :math:`x_R(t) = x_{rest,R} + (f/\lambda)_R(t - c^R_{rest})`.

    Args:
        region: The masked region.
    """

    def __init__(self, region: MaskedRegion) -> None:
        b = region.basis
        self.region = region
        self.name = region.name
        self.m = b.m
        self.eigenvalues = b.eigenvalues
        self.eigenvectors = np.ascontiguousarray(b.eigenvectors[region.vertices])
        self.x_rest = b.x_rest[region.vertices]
        self._proj, self._w = region.projector()

    @property
    def n_vertices(self) -> int:
        """Number of region vertices."""
        return int(self.x_rest.shape[0])

    @property
    def rest_coefficients(self) -> np.ndarray:
        """:math:`c^R_{rest}`, ``(m, 3)``."""
        return self.region.rest_coefficients

    def projector(self) -> tuple[np.ndarray, np.ndarray]:
        """``(P, w)`` of :meth:`MaskedRegion.projector`."""
        return self._proj, self._w

    def coefficients(self, x: ArrayLike | None = None, *, name: str | None = None) -> np.ndarray:
        """The region's coefficients of its ``(n_R, 3)`` positions (default: rest)."""
        if x is None:
            return self.rest_coefficients
        xs = check_positions(x, self.n_vertices, name=name or f"{self.name}: positions")
        return self._proj @ (xs - self._w @ xs)

    def displacement(self, d: ArrayLike) -> np.ndarray:
        r"""``(n_R, 3)`` displacement :math:`\sum_i d^i f_i/\lambda_i` at the region."""
        dd = _check_matrix(d, self.m, "displacement coefficients")
        return (self.eigenvectors / self.eigenvalues) @ dd


def region_submesh(
    surface: SurfaceMesh, vertices: ArrayLike, *, name: str | None = None
) -> tuple[SurfaceMesh, np.ndarray]:
    """The submesh of the triangles whose three corners lie in a region.

    Region vertices that belong to no such triangle are not in the submesh (local
    eigenfunctions cannot be defined there; :class:`LocalRegion` gives them zero
    displacement).

    Args:
        surface: The mesh.
        vertices: Vertex indices (or a boolean mask) of the region.
        name: Name of the submesh (default ``"<surface> [region]"``).

    Returns:
        ``(submesh, vertex_map)``: a validated :class:`SurfaceMesh` (order 1) and, for
        each of its vertices, the index of that vertex on ``surface``.

    Raises:
        ValueError: An invalid region.
        MeshError: No triangle lies entirely in the region.
    """
    n = surface.n_vertices
    label = name or f"{surface.name} [region]"
    verts = region_vertices(vertices, n, name=label)
    mask = np.zeros(n, dtype=bool)
    mask[verts] = True
    tri = surface.corner_triangles
    keep = mask[tri].all(axis=1)
    if not keep.any():
        raise MeshError(f"{label}: no triangle has all three vertices in the region")
    used = np.unique(tri[keep])
    local = np.full(n, -1, dtype=np.int64)
    local[used] = np.arange(used.size)
    sub = from_arrays(surface.vertices[used], local[tri[keep]], name=label, merge_tol=0.0)
    vmap = used[sub.input_index]
    return sub, vmap


class LocalRegion:
    r"""A local region with its own local-support eigenfunctions (Section 7).

    The eigenpairs are those of the region's submesh (:func:`region_submesh`, Neumann
    boundary). The region's coefficients are those of its vertices' positions in that
    basis (:meth:`ShapeBasis.coefficients` on the submesh: centred, translation and scale
    invariant); its displacement lives on the submesh's vertices and is zero elsewhere.
    Collective (over ``comm``) when ``spectrum`` is not given.

    For examples with a different mesh, build the counterpart region on the example mesh
    and register the submesh spectra with :func:`fem_lb.registration.register` (use
    :meth:`to_submesh` for the correspondences), then :meth:`with_spectrum`.

    Args:
        surface: The whole mesh.
        vertices: Vertex indices (or a boolean mask) of the region.
        m: Number of local modes.
        spectrum: Eigenpairs of the submesh (default: computed). Collective when computed.
        comm: MPI communicator of the eigen-solve (default ``COMM_WORLD``).
        mass: Mass kind for the submesh basis (see :class:`ShapeBasis`).
        name: Used in messages.
        **eig_kwargs: Passed to :func:`fem_lb.spectra.eigenpairs` (e.g. ``lumped``).
    """

    def __init__(
        self,
        surface: SurfaceMesh,
        vertices: ArrayLike,
        m: int,
        *,
        spectrum: Spectrum | None = None,
        comm: Any = None,
        mass: str | None = None,
        name: str = "",
        **eig_kwargs: Any,
    ) -> None:
        self.name = name or f"{surface.name} [local region]"
        self.surface = surface
        self.submesh, self.vertex_map = region_submesh(surface, vertices, name=self.name)
        self.mask = np.zeros(surface.n_vertices, dtype=bool)
        self.mask[self.vertex_map] = True
        if spectrum is None:
            from fem_lb.spectra import eigenpairs

            spectrum = eigenpairs(self.submesh, m, comm=comm, **eig_kwargs)
        self.spectrum = spectrum
        self.basis = ShapeBasis(self.submesh, spectrum, m, mass=mass)

    @property
    def m(self) -> int:
        """Number of local modes."""
        return self.basis.m

    @property
    def region_basis(self) -> ShapeBasis:
        """The basis the region is interpolated in: the submesh's (:attr:`basis`)."""
        return self.basis

    @property
    def rest_coefficients(self) -> np.ndarray:
        """Coefficients of the region of the rest configuration, ``(m, 3)``."""
        return self.basis.rest_coefficients

    def with_spectrum(self, spectrum: Spectrum, m: int | None = None) -> LocalRegion:
        """The same region with other (e.g. registered) submesh eigenpairs.

        Args:
            spectrum: Eigenpairs on :attr:`submesh`.
            m: Number of modes (default all of ``spectrum``'s).
        """
        out = LocalRegion.__new__(LocalRegion)
        out.__dict__.update(self.__dict__)
        out.spectrum = spectrum
        out.basis = ShapeBasis(self.submesh, spectrum, m, mass=self.basis.mass_kind)
        return out

    def to_submesh(self, vertices: ArrayLike) -> np.ndarray:
        """Submesh indices of those of ``vertices`` (whole-mesh indices) in the submesh."""
        local = np.full(self.surface.n_vertices, -1, dtype=np.int64)
        local[self.vertex_map] = np.arange(self.vertex_map.size)
        idx = region_vertices(vertices, self.surface.n_vertices, name=f"{self.name}: vertices")
        out = local[idx]
        return out[out >= 0]

    def coefficients(self, x: ArrayLike | None = None) -> np.ndarray:
        """The region's local coefficients, ``(m, 3)``; ``x`` is the whole mesh's ``(n, 3)``."""
        if x is None:
            return self.basis.rest_coefficients
        xs = check_positions(x, self.surface.n_vertices, name=f"{self.name}: positions")
        return self.basis.coefficients(xs[self.vertex_map])

    def displacement(self, d: ArrayLike) -> np.ndarray:
        """``(n, 3)`` displacement of ``d`` on the whole mesh, zero outside the region."""
        out = np.zeros((self.surface.n_vertices, 3))
        out[self.vertex_map] = self.basis.displacement(d)
        return out

    def reconstruct_example(self, e: ArrayLike) -> np.ndarray:
        """Eq. (9) for the region: rest positions plus the region's displacement."""
        ee = _check_matrix(e, self.m, "example coefficients")
        return self.surface.vertices + self.displacement(ee - self.rest_coefficients)


@dataclass
class RegionExample:
    r"""An example of a local region given on its own mesh (Section 7).

    The example's counterpart region (a :class:`MaskedRegion` on the example's global
    basis registered to the object's, or a :class:`LocalRegion` of the example mesh whose
    submesh spectrum is registered to the object region's, e.g. with
    :func:`fem_lb.registration.register_region`) projects the example's whole-mesh pose.
    Absolute: :math:`e = c^R_{ex}(\text{positions})`; relative (``rest`` given):
    :math:`e = c^R_{rest,obj} + c^R_{ex}(\text{positions}) - c^R_{ex}(\text{rest})`.

    Attributes:
        region: The counterpart region on the example mesh (mode :math:`i` of its basis
            corresponds to mode :math:`i` of the object region's).
        positions: ``(n_ex, 3)`` pose of the whole example mesh (default its rest vertices).
        rest: ``(n_ex, 3)`` rest pose of a relative example (``None``: absolute).
        name: Used in messages.
    """

    region: MaskedRegion | LocalRegion
    positions: ArrayLike | None = None
    rest: ArrayLike | None = None
    name: str = ""

    def coefficients(self, obj: MaskedRegion | LocalRegion | Any) -> np.ndarray:
        """This example's point in the object region's shape space, ``(obj.m, 3)``.

        Raises:
            ValueError: The example region has fewer modes than the object region's, or
                the two regions are of different kinds.
        """
        label = f"region example {self.name or self.region.name!r}"
        if self.region.m < obj.m:
            raise ValueError(
                f"{label}: its region basis has {self.region.m} modes, the object region "
                f"uses m = {obj.m}"
            )
        kind = getattr(obj, "region", obj)  # a MaskedBasis stands for its region
        if isinstance(kind, MaskedRegion | LocalRegion) and type(kind) is not type(self.region):
            raise ValueError(
                f"{label}: a {type(self.region).__name__} example for a "
                f"{type(kind).__name__} object region"
            )
        e_def = self.region.coefficients(self.positions)[: obj.m]
        if self.rest is None:
            return e_def
        e_rest = self.region.coefficients(self.rest)[: obj.m]
        return obj.rest_coefficients + (e_def - e_rest)


def replace_eigenpairs(spectrum: Spectrum, eigenvalues: np.ndarray, eigenvectors: np.ndarray,
                       clusters: list[list[int]] | None = None) -> Spectrum:  # fmt: skip
    """A copy of ``spectrum`` with other eigenpairs (e.g. registered ones)."""
    if isinstance(spectrum, Spectrum):
        return dataclasses.replace(
            spectrum,
            eigenvalues=np.asarray(eigenvalues, dtype=np.float64),
            eigenvectors=np.asarray(eigenvectors, dtype=np.float64),
            clusters=clusters if clusters is not None else [[i] for i in range(len(eigenvalues))],
            residuals=None,
        )
    return as_spectrum(
        eigenvalues, eigenvectors, lumped=bool(getattr(spectrum, "lumped", False)),
        clusters=clusters,
    )  # fmt: skip


# --------------------------------------------------------------------------- volumetric
def tet_mass(points: ArrayLike, tets: ArrayLike, *, lumped: bool = False) -> sp.csr_matrix:
    r"""The P1 mass matrix of a tetrahedral mesh (the s-inner product over the volume).

    Consistent: :math:`M_{ij} = \sum_{T \ni i,j} |T|\,(1 + \delta_{ij})/20`; lumped: its row
    sums :math:`\sum_{T \ni i}|T|/4` on the diagonal.
    """
    x = np.asarray(points, dtype=np.float64)
    t = np.asarray(tets, dtype=np.int64)
    n = x.shape[0]
    p = x[t]
    e = p[:, 1:] - p[:, :1]
    vol = np.abs(np.einsum("ij,ij->i", np.cross(e[:, 0], e[:, 1]), e[:, 2])) / 6.0
    if lumped:
        return sp.diags(np.bincount(t.ravel(), weights=np.repeat(vol / 4.0, 4), minlength=n),
                        format="csr")  # fmt: skip
    rows = np.repeat(t, 4, axis=1).ravel()
    cols = np.tile(t, (1, 4)).ravel()
    local = (np.ones((4, 4)) + np.eye(4)).ravel() / 20.0
    vals = (vol[:, None] * local[None, :]).ravel()
    return sp.coo_matrix((vals, (rows, cols)), shape=(n, n)).tocsr()


@dataclass
class VolumeMesh:
    """A tetrahedral mesh standing where :class:`ShapeBasis` keeps its surface.

    Attributes:
        vertices: ``(N, 3)`` rest positions.
        tets: ``(C, 4)`` tetrahedra.
        name: Used in messages.
        boundary_rows: Volume vertex of each boundary vertex, ``(n_b,)``.
        boundary_triangles: Boundary triangles in boundary numbering, ``(T, 3)``.
    """

    vertices: np.ndarray
    tets: np.ndarray
    name: str = "<tetra>"
    boundary_rows: np.ndarray | None = None
    boundary_triangles: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.boundary_rows is None or self.boundary_triangles is None:
            b = boundary_of_tetrahedra(self.vertices, self.tets, name=self.name, check=False)
            self.boundary_rows = np.asarray(b.volume_vertices, dtype=np.int64)
            self.boundary_triangles = np.asarray(b.corner_triangles, dtype=np.int64)

    @property
    def n_vertices(self) -> int:
        """Number of volume vertices."""
        return int(self.vertices.shape[0])

    @property
    def corner_triangles(self) -> np.ndarray:
        """Boundary triangles in volume numbering."""
        return self.boundary_rows[self.boundary_triangles]


class VolumeBasis(ShapeBasis):
    r"""A :class:`ShapeBasis` of volumetric eigenfunctions (Sec. 5.3, last paragraph).

    The eigenfunctions (:func:`fem_lb.volumetric.volume_eigenpairs`) live at all the tet
    mesh's vertices and the s-inner product is over the volume (:func:`tet_mass`), so
    :math:`c = \langle x, \lambda_i f_i\rangle` and the displacement
    :math:`\sum_i d^i f_i/\lambda_i` is at every volume vertex -- no surface-to-volume
    transfer. ``surface`` is a :class:`VolumeMesh`; its boundary (``boundary_rows``,
    ``boundary_triangles``) carries the discrete-shells target energy.

    Args:
        points: ``(N, 3)`` rest positions of the tet mesh.
        tets: ``(C, 4)`` tetrahedra.
        spectrum: Its volume eigenpairs (eigenvectors ``(N, k)``, input order).
        m: Number of modes used.
        name: Used in messages.
        mesh: A prepared :class:`VolumeMesh` (``points``/``tets`` then ignored).
    """

    def __init__(self, points, tets, spectrum: Spectrum, m: int | None = None, *,
                 name: str = "<tetra>", mesh: VolumeMesh | None = None) -> None:  # fmt: skip
        if mesh is None:
            mesh = VolumeMesh(np.asarray(points, dtype=np.float64),
                              np.asarray(tets, dtype=np.int64), name)  # fmt: skip
        lumped = bool(getattr(spectrum, "lumped", False))
        super().__init__(mesh, spectrum, m, mass=tet_mass(mesh.vertices, mesh.tets, lumped=lumped))
        self.mass_kind = "lumped" if lumped else "consistent"

    @property
    def shell(self) -> tuple[np.ndarray, np.ndarray]:
        """``(rows, triangles)`` of the boundary surface (for the target energy)."""
        return self.surface.boundary_rows, self.surface.boundary_triangles
