r"""Volumetric eigenfunctions: the Neumann Laplacian of a tetrahedral mesh (paper Section 5.3).

Section 5.3 notes that the "displacement distribution" from the surface to the interior
"can be bypassed if volumetric meshes are used for eigenfunction computation". This
module solves :math:`K\phi = \lambda M\phi` with

.. math::

    K_{ij} = \int_\Omega \nabla\phi_j \cdot \nabla\phi_i \, dx, \qquad
    M_{ij} = \int_\Omega \phi_j \phi_i \, dx

on a solid :math:`\Omega` given as linear tetrahedra (natural, i.e. Neumann, boundary
conditions). The forms are those of :mod:`fem_lb.forms.laplace_beltrami`, which are
dimension independent, and the eigen-solve is :meth:`fem_lb.spectra.LaplaceBeltrami.solve`
itself (shift-and-invert Krylov–Schur, inertia-verified clusters, one zero mode per
connected component excluded, M-orthonormal eigenvectors): :class:`VolumeLaplacian`
subclasses it and only replaces the mesh set-up and the vertex gather.

The returned :class:`fem_lb.spectra.Spectrum` holds values at the ``N`` input vertices,
in input order, on every rank (``eigenvectors`` has shape ``(N, k)``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fem_lb.mesh import MeshError, boundary_of_tetrahedra
from fem_lb.spectra import LaplaceBeltrami, Spectrum

__all__ = ["TetMesh", "VolumeLaplacian", "validate_tetrahedra", "volume_eigenpairs"]


@dataclass
class TetMesh:
    """A validated linear tetrahedral mesh, identical on every rank.

    It stands where :class:`fem_lb.spectra.LaplaceBeltrami` keeps its surface: the solver
    reads ``name``, ``n_vertices``, ``order`` and ``area()`` from it.

    Attributes:
        points: ``(N, 3)`` vertex coordinates (every one used by some tetrahedron).
        tets: ``(C, 4)`` positively oriented tetrahedra.
        name: Used in messages.
        boundary_area: Area of the boundary triangulation.
    """

    points: np.ndarray
    tets: np.ndarray
    name: str = "<tetra>"
    boundary_area: float = field(default=0.0)
    order: int = 1

    @property
    def n_vertices(self) -> int:
        """Number of vertices ``N``."""
        return int(self.points.shape[0])

    def area(self) -> float:
        """Boundary area: the length scale :meth:`LaplaceBeltrami.solve` sets its shift by.

        The shift :math:`\\sigma = -0.4\\pi / A` only needs to be negative and of the order
        of the first eigenvalue; with the boundary area it scales like :math:`1/L^2`, as the
        Neumann eigenvalues of a solid do.
        """
        return self.boundary_area

    def volumes(self) -> np.ndarray:
        """Signed volumes of the tetrahedra."""
        return _signed_volumes(self.points, self.tets)


def _signed_volumes(points: np.ndarray, tets: np.ndarray) -> np.ndarray:
    p = points[tets]
    e = p[:, 1:] - p[:, :1]
    return np.einsum("ij,ij->i", np.cross(e[:, 0], e[:, 1]), e[:, 2]) / 6.0


def validate_tetrahedra(
    points, tets, *, name: str = "<tetra>", volume_rtol: float = 1e-12
) -> TetMesh:
    """Check a tetrahedral mesh and wrap it as a :class:`TetMesh`.

    Checks: shapes ``(N, 3)`` and ``(C, 4)``; non-empty; finite coordinates; indices in
    ``0..N-1``; every vertex used (an unused one would get no eigenfunction value);
    no inverted tetrahedron (negative signed volume) and no degenerate one (``|V|`` below
    ``volume_rtol`` times its longest edge cubed).

    Raises:
        MeshError: Naming ``name`` and the first offending vertex or tetrahedron.
    """
    points = np.asarray(points, dtype=np.float64)
    tets = np.asarray(tets)
    if points.ndim != 2 or points.shape[1] != 3:
        raise MeshError(f"{name}: points must have shape (N, 3), got {points.shape}")
    if tets.ndim != 2 or tets.shape[1] != 4:
        raise MeshError(f"{name}: tetrahedra must have shape (C, 4), got {tets.shape}")
    if tets.size == 0 or points.shape[0] == 0:
        raise MeshError(f"{name}: empty mesh (no tetrahedra)")
    if not np.issubdtype(tets.dtype, np.integer):
        if not np.all(np.isfinite(tets)) or np.any(tets != np.round(tets)):
            raise MeshError(f"{name}: tetrahedron indices must be integers")
    tets = tets.astype(np.int64)
    bad = np.flatnonzero(~np.isfinite(points).all(axis=1))
    if bad.size:
        raise MeshError(
            f"{name}: vertex {bad[0]} has a non-finite coordinate {points[bad[0]].tolist()}"
            f" ({bad.size} such vertices)"
        )
    n = points.shape[0]
    bad = np.flatnonzero((tets < 0).any(axis=1) | (tets >= n).any(axis=1))
    if bad.size:
        raise MeshError(
            f"{name}: tetrahedron {bad[0]} (vertices {tets[bad[0]].tolist()}) refers to a "
            f"vertex index outside 0..{n - 1} ({bad.size} such tetrahedra)"
        )
    used = np.zeros(n, dtype=bool)
    used[tets.ravel()] = True
    bad = np.flatnonzero(~used)
    if bad.size:
        raise MeshError(
            f"{name}: vertex {bad[0]} belongs to no tetrahedron ({bad.size} unused vertices)"
        )
    vol = _signed_volumes(points, tets)
    p = points[tets]
    pairs = [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)]
    edge = np.sqrt(
        np.stack([((p[:, i] - p[:, j]) ** 2).sum(1) for i, j in pairs], axis=1).max(axis=1)
    )
    bad = np.flatnonzero(~(np.abs(vol) > volume_rtol * edge**3))
    if bad.size:
        t = bad[0]
        raise MeshError(
            f"{name}: tetrahedron {t} (vertices {tets[t].tolist()}) has zero volume "
            f"({vol[t]:.3e}; {bad.size} degenerate tetrahedra)"
        )
    bad = np.flatnonzero(vol < 0)
    if bad.size:
        t = bad[0]
        raise MeshError(
            f"{name}: tetrahedron {t} (vertices {tets[t].tolist()}) is inverted (signed "
            f"volume {vol[t]:.3e}; {bad.size} inverted tetrahedra; swap two vertices)"
        )
    boundary = boundary_of_tetrahedra(points, tets, name=name, check=False)
    return TetMesh(points, tets, name, boundary.area())


def tet_components(n_vertices: int, tets: np.ndarray) -> int:
    """Number of connected components of the vertex graph of a tetrahedral mesh."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    rows = np.concatenate([tets[:, 0], tets[:, 0], tets[:, 0]])
    cols = np.concatenate([tets[:, 1], tets[:, 2], tets[:, 3]])
    g = sp.coo_matrix((np.ones(rows.size), (rows, cols)), shape=(n_vertices, n_vertices))
    return int(connected_components(g, directed=False)[0])


def to_dolfinx_tetrahedra(mesh: TetMesh, comm):
    """A distributed DOLFINx tetrahedral mesh; rank 0 passes the cells. Collective.

    ``geometry.input_global_indices`` index ``mesh.points``.
    """
    import basix.ufl
    import dolfinx.mesh
    import ufl

    coord = basix.ufl.element("Lagrange", "tetrahedron", 1, shape=(3,))
    if comm.rank == 0:
        cells, x = mesh.tets.astype(np.int64), mesh.points
    else:
        cells, x = np.empty((0, 4), dtype=np.int64), np.empty((0, 3), dtype=np.float64)
    return dolfinx.mesh.create_mesh(comm, cells, ufl.Mesh(coord), x)


class VolumeLaplacian(LaplaceBeltrami):
    """Assembled Neumann Laplacian of a tetrahedral mesh, ready for eigen-solves. Collective.

    ``solve(k, ...)`` is :meth:`LaplaceBeltrami.solve` (same options, guarantees and
    errors); its :class:`~fem_lb.spectra.Spectrum` has ``eigenvectors`` of shape
    ``(N, k)`` at the input vertices in input order, on every rank.

    Args:
        points: ``(N, 3)`` vertex coordinates (identical on all ranks).
        tets: ``(C, 4)`` positively oriented tetrahedra.
        comm: MPI communicator.
        degree: Lagrange degree (1, 2 or 3).
        lumped: Lumped (vertex-rule) mass; degree 1 only (the nodal weights of P2 and P3
            tetrahedra are not all positive).
        name: Used in error messages.

    Raises:
        MeshError: The mesh fails :func:`validate_tetrahedra`.
    """

    def __init__(
        self,
        points,
        tets,
        comm,
        *,
        degree: int = 1,
        lumped: bool = False,
        name: str = "<tetra>",
    ):
        if degree not in (1, 2, 3):
            raise ValueError(f"degree must be 1, 2 or 3, got {degree}")
        if lumped and degree != 1:
            raise ValueError(
                f"lumped mass is only available for degree 1 on tetrahedra (degree {degree} "
                "nodal weights are not all positive); use the consistent mass"
            )
        self.surface = validate_tetrahedra(points, tets, name=name)  # what solve() reads
        # (the P1 branch of lb.lumped_mass, the vertex rule, is cell independent)
        self._assemble(to_dolfinx_tetrahedra(self.surface, comm), degree, lumped)
        self.components = tet_components(self.surface.n_vertices, self.surface.tets)
        self._vertex_dofs, self._vertex_ids = self._owned_vertex_dofs()

    @property
    def tet_mesh(self) -> TetMesh:
        """The validated input mesh."""
        return self.surface

    def _owned_vertex_dofs(self) -> tuple[np.ndarray, np.ndarray]:
        """Owned dofs at the tetrahedra's vertices, and those vertices' input indices."""
        geo = self.mesh.geometry
        gdofs = geo.dofmaps[0]
        igi = np.asarray(geo.input_global_indices, dtype=np.int64)
        layout = self.V.dofmap.dof_layout
        local = [layout.entity_dofs(0, i)[0] for i in range(4)]
        dofs = self.V.dofmap.list[:, local].ravel()
        verts = igi[gdofs[:, :4]].ravel()
        owned = dofs < self.V.dofmap.index_map.size_local
        dofs, verts = dofs[owned], verts[owned]
        dofs, first = np.unique(dofs, return_index=True)
        return dofs.astype(np.int32), verts[first]


def volume_eigenpairs(
    points,
    tets,
    k: int,
    *,
    comm=None,
    degree: int = 1,
    lumped: bool = False,
    name: str = "<tetra>",
    **solve_kwargs,
) -> Spectrum:
    """The ``k`` smallest nonzero Neumann eigenpairs of a tetrahedral mesh. Collective.

    Args:
        points: ``(N, 3)`` vertex coordinates.
        tets: ``(C, 4)`` tetrahedra.
        k: Number of nonzero eigenpairs.
        comm: MPI communicator (default ``COMM_WORLD``).
        degree: Lagrange degree 1, 2 or 3.
        lumped: Lumped P1 mass.
        name: Used in error messages.
        **solve_kwargs: Passed to :meth:`LaplaceBeltrami.solve`.
    """
    import time

    from mpi4py import MPI

    t0 = time.perf_counter()
    op = VolumeLaplacian(
        points, tets, comm or MPI.COMM_WORLD, degree=degree, lumped=lumped, name=name
    )
    spec = op.solve(k, **solve_kwargs)
    spec.seconds = time.perf_counter() - t0
    return spec
