"""Shape bases: coefficients of a shape and displacements from coefficients."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike

from fem_lb.geometry import (
    MASS_KINDS,
    MeshError,
    SurfaceMesh,
    TetMesh,
    check_positions,
    tet_mass,
    vertex_mass,
)

if TYPE_CHECKING:
    from fem_lb.spectra import Spectrum

__all__ = [
    "ShapeBasis",
    "VolumeBasis",
    "check_coefficients",
]


def check_coefficients(d: ArrayLike, m: int, name: str) -> np.ndarray:
    """A validated ``(m, 3)`` coefficient matrix (float64).

    Args:
        d: The matrix.
        m: Number of modes.
        name: What ``d`` is, for error messages.

    Raises:
        ValueError: Another shape, or NaN/inf entries.
    """
    arr = np.asarray(d, dtype=np.float64)
    if arr.shape != (m, 3):
        raise ValueError(f"{name} must have shape ({m}, 3), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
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
        ones_mass: :math:`1^T M`, ``(n,)`` (each vertex's share of the total mass).
        loads: ``(n, m)`` :math:`\int f_i \phi_v` against each vertex's P1 hat function:
            :math:`M f` for P1 eigenfunctions, the spectrum's ``loads`` for degree 2, 3
            (their consistent projection; the corner values reconstruct).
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
        self.ones_mass = np.asarray(self.mass.sum(axis=0)).ravel()  # 1^T M
        loads = getattr(spectrum, "loads", None)
        if loads is not None:  # degree 2, 3: the consistent projection (any mass: centroid)
            loads = np.asarray(loads, dtype=np.float64)[:, :m]
            if loads.shape != (n, m):
                raise MeshError(f"{name}: spectrum loads of shape {loads.shape}, expected {(n, m)}")
            self.loads = np.ascontiguousarray(loads)
        else:
            self.loads = np.ascontiguousarray(self.mass.T @ self.eigenvectors)
        self._total = float(self.ones_mass.sum())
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
        out.loads = np.ascontiguousarray(self.loads[:, :m])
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
        return (self.ones_mass @ self.positions(x)) / self._total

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
        return self.eigenvalues[:, None] * (self.loads.T @ xc)

    def projector(self) -> tuple[np.ndarray, np.ndarray]:
        r"""The linear map of :meth:`coefficients`: ``(P, w)`` with :math:`c = P(x - 1 w^Tx)`.

        :math:`P = \mathrm{diag}(\lambda) f^T M` (``(m, n)``) and :math:`w = M1/1^TM1`
        (``(n,)``, the centroid's weights).
        """
        proj = self.eigenvalues[:, None] * self.loads.T
        return np.ascontiguousarray(proj), self.ones_mass / self._total

    def displacement(self, d: ArrayLike) -> np.ndarray:
        r"""Displacement :math:`\sum_i d^i f_i/\lambda_i` at the vertices (Section 5.3).

        Args:
            d: ``(m, 3)`` displacement in the shape space.

        Returns:
            ``(n, 3)``.
        """
        dd = check_coefficients(d, self.m, "displacement coefficients")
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
        ee = check_coefficients(e, self.m, "example coefficients")
        return self.x_rest + self.displacement(ee - self.rest_coefficients)

    def projection_error(self, x: ArrayLike) -> np.ndarray:
        """Per-vertex residual of reconstructing ``x`` from its coefficients, ``(n, 3)``.

        ``x - reconstruct(coefficients(x), centroid(x))``: translation removed (the
        centroid is kept), what the first ``m`` modes miss.
        """
        xs = self.positions(x)
        return xs - self.reconstruct(self.coefficients(xs), self.centroid(xs))


class VolumeBasis(ShapeBasis):
    r"""A :class:`ShapeBasis` of volumetric eigenfunctions (Sec. 5.3, last paragraph).

    The eigenfunctions (:func:`fem_lb.spectra.volume_eigenpairs`) live at all the tet
    mesh's vertices and the s-inner product is over the volume (:func:`tet_mass`), so
    :math:`c = \langle x, \lambda_i f_i\rangle` and the displacement
    :math:`\sum_i d^i f_i/\lambda_i` is at every volume vertex -- no surface-to-volume
    transfer. ``surface`` is a :class:`TetMesh`; its boundary (``boundary_rows``,
    ``boundary_triangles``) carries the discrete-shells target energy.

    Scale: on a 3-manifold scaled by :math:`a`, :math:`\lambda \to a^{-2}\lambda`, the
    s-normalised :math:`f \to a^{-3/2} f` and :math:`M \to a^3 M`, so
    :math:`\lambda f^TMx` grows as :math:`a^{1/2}`. The projection weights
    (:attr:`eigenvalues`) are therefore :math:`\lambda_i |\Omega|^{-1/6}` (volume
    :math:`|\Omega|`): the coefficients are scale invariant, and the displacement
    :math:`\sum_i d^i f_i / (\lambda_i |\Omega|^{-1/6})` carries the size back (the
    surface weights :math:`\lambda_i` are the special case :math:`|S|^0`).

    Args:
        points: ``(N, 3)`` rest positions of the tet mesh.
        tets: ``(C, 4)`` tetrahedra.
        spectrum: Its volume eigenpairs (eigenvectors ``(N, k)``, input order).
        m: Number of modes used.
        name: Used in messages.
        mesh: A prepared :class:`TetMesh` (``points``/``tets`` then ignored).
    """

    def __init__(
        self,
        points: ArrayLike,
        tets: ArrayLike,
        spectrum: Spectrum,
        m: int | None = None,
        *,
        name: str = "<tetra>",
        mesh: TetMesh | None = None,
    ) -> None:
        if mesh is None:
            pts = np.asarray(points, dtype=np.float64)
            mesh = TetMesh(pts, np.asarray(tets, dtype=np.int64), name)
        lumped = bool(getattr(spectrum, "lumped", False))
        super().__init__(mesh, spectrum, m, mass=tet_mass(mesh.vertices, mesh.tets, lumped=lumped))
        self.mass_kind = "lumped" if lumped else "consistent"
        # |Omega|^(-1/6): the projection weights are scale * lambda (scale invariance)
        self.scale = float(self.area) ** (-1.0 / 6.0)
        self.eigenvalues = self.eigenvalues * self.scale

    @property
    def shell(self) -> tuple[np.ndarray, np.ndarray]:
        """``(rows, triangles)`` of the boundary surface (for the target energy)."""
        return self.surface.boundary_rows, self.surface.boundary_triangles
