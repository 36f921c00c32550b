"""Eigenpairs of the Neumann Laplacian of a tetrahedral mesh (volumetric eigenfunctions).

``volume_eigenpairs(points, tets, k)`` (or :class:`VolumeLaplacian`): the solve of
:class:`~fem_lb.spectra.LaplaceBeltrami` on a solid, values at the input vertices on every
rank. Collective. Design: ``docs/design/spectra.md``.
"""

from __future__ import annotations

import time
from typing import Any

from mpi4py import MPI
from numpy.typing import ArrayLike

from fem_lb.geometry import TetMesh, tet_components, validate_tetrahedra
from fem_lb.geometry.dolfinx_mesh import to_dolfinx_tetrahedra
from fem_lb.parallel import default_comm
from fem_lb.spectra.laplace_beltrami import LaplaceBeltrami
from fem_lb.spectra.spectrum import Spectrum

__all__ = [
    "VolumeLaplacian",
    "volume_eigenpairs",
]


class VolumeLaplacian(LaplaceBeltrami):
    """Assembled Neumann Laplacian of a tetrahedral mesh, ready for eigen-solves. Collective.

    ``solve(k, ...)`` is :meth:`LaplaceBeltrami.solve` (same options, guarantees and
    errors); its :class:`~fem_lb.spectra.Spectrum` has ``eigenvectors`` of shape
    ``(N, k)`` at the input vertices in input order, on every rank. ``surface`` is the
    validated :class:`~fem_lb.geometry.TetMesh`.

    Args:
        points: ``(N, 3)`` vertex coordinates (identical on all ranks).
        tets: ``(C, 4)`` positively oriented tetrahedra.
        comm: MPI communicator.
        degree: Lagrange degree (1, 2 or 3).
        lumped: Lumped (vertex-rule) mass; degree 1 only (the nodal weights of P2 and P3
            tetrahedra are not all positive).
        name: Used in error messages.

    Raises:
        MeshError: The mesh fails :func:`~fem_lb.geometry.validate_tetrahedra`.
    """

    def __init__(
        self,
        points: ArrayLike,
        tets: ArrayLike,
        comm: MPI.Intracomm,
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
        mesh = validate_tetrahedra(points, tets, name=name)
        # (the P1 branch of lb.lumped_mass, the vertex rule, is cell independent)
        dolfinx_mesh = to_dolfinx_tetrahedra(mesh, comm)
        components = tet_components(mesh.n_vertices, mesh.tets)
        self._setup(mesh, dolfinx_mesh, degree, lumped, components, 4)

    @property
    def tet_mesh(self) -> TetMesh:
        """The validated input mesh."""
        return self.surface


def volume_eigenpairs(
    points: ArrayLike,
    tets: ArrayLike,
    k: int,
    *,
    comm: MPI.Intracomm | None = None,
    degree: int = 1,
    lumped: bool = False,
    name: str = "<tetra>",
    **solve_kwargs: Any,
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
    t0 = time.perf_counter()
    op = VolumeLaplacian(points, tets, default_comm(comm), degree=degree, lumped=lumped, name=name)
    spec = op.solve(k, **solve_kwargs)
    spec.seconds = time.perf_counter() - t0
    return spec
