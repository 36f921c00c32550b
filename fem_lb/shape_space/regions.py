"""Local examples: masked and local-support regions of the object."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from fem_lb.geometry import MeshError, SurfaceMesh, check_positions, from_arrays, region_vertices
from fem_lb.shape_space.basis import ShapeBasis, check_coefficients

if TYPE_CHECKING:
    from mpi4py import MPI

    from fem_lb.spectra import Spectrum

__all__ = [
    "LocalRegion",
    "MaskedBasis",
    "MaskedRegion",
    "RegionExample",
    "region_submesh",
]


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
    def surface(self) -> SurfaceMesh:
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
        ee = check_coefficients(e, self.m, "example coefficients")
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
        dd = check_coefficients(d, self.m, "displacement coefficients")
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
        comm: MPI.Intracomm | None = None,
        mass: str | None = None,
        name: str = "",
        **eig_kwargs: Any,
    ) -> None:
        self.name = name or f"{surface.name} [local region]"
        self.surface = surface
        self.submesh, self.vertex_map = region_submesh(surface, vertices, name=self.name)
        self.mask = np.zeros(surface.n_vertices, dtype=bool)
        self.mask[self.vertex_map] = True
        if spectrum is None:  # the package's one DOLFINx-layer call (kept for the callers)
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
        ee = check_coefficients(e, self.m, "example coefficients")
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
