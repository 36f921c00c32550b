"""The bridge to DOLFINx: distributed meshes from surface and tet arrays."""

from __future__ import annotations

import numpy as np

from fem_lb.geometry.surface import SurfaceMesh
from fem_lb.geometry.tets import TetMesh

__all__ = [
    "to_dolfinx",
    "to_dolfinx_tetrahedra",
]


def to_dolfinx(surface: SurfaceMesh, comm):
    """Create a distributed DOLFINx manifold mesh (tdim 2, gdim 3). Collective.

    Rank 0 passes the cells; DOLFINx partitions them. Node ordering is converted from
    gmsh to DOLFINx for curved (order 2, 3) geometry.

    Args:
        surface: The mesh (identical on all ranks).
        comm: MPI communicator.

    Returns:
        A ``dolfinx.mesh.Mesh``; ``geometry.input_global_indices`` index ``surface.points``.
    """
    import basix.ufl
    import dolfinx.io.gmsh
    import dolfinx.mesh
    import ufl

    coord = basix.ufl.element(
        "Lagrange", "triangle", surface.order, basix.LagrangeVariant.equispaced, shape=(3,)
    )
    perm = dolfinx.io.gmsh.cell_perm_array(
        dolfinx.mesh.CellType.triangle, surface.triangles.shape[1]
    )
    if comm.rank == 0:
        cells = surface.triangles[:, perm].astype(np.int64)
        x = surface.points
    else:
        cells = np.empty((0, surface.triangles.shape[1]), dtype=np.int64)
        x = np.empty((0, 3), dtype=np.float64)
    return dolfinx.mesh.create_mesh(comm, cells, ufl.Mesh(coord), x)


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
