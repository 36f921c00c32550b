"""The bridge to DOLFINx: distributed meshes from arrays, and input vertex order.

Creators (``distributed_mesh``, ``to_dolfinx``, ``to_dolfinx_tetrahedra``) take ``comm`` and
are collective; :class:`VertexOrder` reads ``mesh.comm`` (``gather`` collective, ``scatter``
local). Design: ``docs/design/geometry.md``.
"""

from __future__ import annotations

import basix.ufl
import dolfinx.fem
import dolfinx.io.gmsh
import dolfinx.mesh
import numpy as np
import ufl
from mpi4py import MPI

from fem_lb.geometry.surface import SurfaceMesh
from fem_lb.geometry.tets import TetMesh

__all__ = [
    "VertexOrder",
    "distributed_mesh",
    "to_dolfinx",
    "to_dolfinx_tetrahedra",
]


def distributed_mesh(
    comm: MPI.Intracomm,
    cell: str,
    points: np.ndarray,
    cells: np.ndarray,
    *,
    order: int = 1,
    variant: basix.LagrangeVariant | None = None,
) -> dolfinx.mesh.Mesh:
    """A distributed DOLFINx mesh of ``cells`` (DOLFINx node order) on ``points``. Collective.

    Rank 0 passes the cells and points, DOLFINx partitions them; the arrays need only be
    valid on rank 0. ``geometry.input_global_indices`` index ``points``.

    Args:
        comm: MPI communicator.
        cell: ``"triangle"`` (embedded in 3D) or ``"tetrahedron"``.
        points: ``(N, 3)`` coordinates.
        cells: ``(C, nodes)`` node indices.
        order: Geometry degree.
        variant: Lagrange variant of the coordinate element (curved geometry).
    """
    kw = {} if variant is None else {"lagrange_variant": variant}
    coord = basix.ufl.element("Lagrange", cell, order, shape=(3,), **kw)
    if comm.rank == 0:
        c = np.ascontiguousarray(cells, dtype=np.int64)
        x = np.ascontiguousarray(points, dtype=np.float64)
    else:
        c = np.empty((0, np.shape(cells)[1]), dtype=np.int64)
        x = np.empty((0, 3), dtype=np.float64)
    return dolfinx.mesh.create_mesh(comm, c, ufl.Mesh(coord), x)


def to_dolfinx(surface: SurfaceMesh, comm: MPI.Intracomm) -> dolfinx.mesh.Mesh:
    """A distributed DOLFINx manifold mesh (tdim 2, gdim 3) of a surface. Collective.

    Node ordering is converted from gmsh to DOLFINx for curved (order 2, 3) geometry;
    ``geometry.input_global_indices`` index ``surface.points``.
    """
    perm = dolfinx.io.gmsh.cell_perm_array(
        dolfinx.mesh.CellType.triangle, surface.triangles.shape[1]
    )
    return distributed_mesh(
        comm,
        "triangle",
        surface.points,
        surface.triangles[:, perm],
        order=surface.order,
        variant=basix.LagrangeVariant.equispaced,
    )


def to_dolfinx_tetrahedra(mesh: TetMesh, comm: MPI.Intracomm) -> dolfinx.mesh.Mesh:
    """A distributed DOLFINx tetrahedral mesh. Collective.

    ``geometry.input_global_indices`` index ``mesh.points``.
    """
    return distributed_mesh(comm, "tetrahedron", mesh.points, mesh.tets)


class VertexOrder:
    """Owned vertex nodes of a function space in the input vertex order.

    Built collectively from a Lagrange space on a mesh made by :func:`distributed_mesh` (or
    the wrappers): the nodes at the cells' ``corners`` vertices are matched to the input
    vertices through ``geometry.input_global_indices``. Nodes that are not at a vertex
    (edge and face nodes of P2/P3) have no input vertex.

    Attributes:
        node_vertex: ``(n_local_nodes,)`` input vertex of every local node (owned first,
            then ghosts), -1 off the vertices.
        n_owned: Number of owned nodes.
        n_vertices: Number of input vertices (over all ranks).
    """

    def __init__(self, V: dolfinx.fem.FunctionSpace, corners: int, n_vertices: int):
        mesh = V.mesh
        geo = mesh.geometry
        igi = np.asarray(geo.input_global_indices, dtype=np.int64)
        im = V.dofmap.index_map
        self.comm: MPI.Intracomm = mesh.comm
        self.n_owned = int(im.size_local)
        self.n_vertices = int(n_vertices)
        layout = V.dofmap.dof_layout
        local = [layout.entity_dofs(0, i)[0] for i in range(corners)]
        nodes = np.asarray(V.dofmap.list)[:, local].ravel()
        verts = igi[np.asarray(geo.dofmaps[0])[:, :corners]].ravel()
        self.node_vertex = np.full(im.size_local + im.num_ghosts, -1, dtype=np.int64)
        self.node_vertex[nodes] = verts
        #: owned nodes at vertices, ascending, and their input vertices
        self.owned_nodes = np.flatnonzero(self.node_vertex[: self.n_owned] >= 0).astype(np.int32)
        owned_vertices = self.node_vertex[self.owned_nodes]
        counts = np.asarray(self.comm.allgather(owned_vertices.size), dtype=np.int64)
        self._counts = counts
        self._order = np.empty(int(counts.sum()), dtype=np.int64)
        self.comm.Allgatherv(owned_vertices, (self._order, counts))

    def gather(self, local: np.ndarray) -> np.ndarray:
        """Values at the owned vertex nodes, in input vertex order on every rank. Collective.

        Args:
            local: ``(n, ...)`` values of the local nodes, ``n >= n_owned`` (ghosts ignored).

        Returns:
            ``(n_vertices, ...)`` values; trailing shape as ``local``'s.
        """
        local = np.asarray(local, dtype=np.float64)
        tail = local.shape[1:]
        width = int(np.prod(tail, dtype=np.int64))
        sent = np.ascontiguousarray(local[self.owned_nodes]).reshape(-1)
        buf = np.empty(int(self._counts.sum()) * width)
        self.comm.Allgatherv(sent, (buf, self._counts * width))
        out = np.empty((self.n_vertices, *tail))
        out[self._order] = buf.reshape(-1, *tail)
        return out

    def scatter(self, values: np.ndarray) -> np.ndarray:
        """Input-order values ``(n_vertices, ...)`` at the local vertex nodes (ghosts too).

        Only for spaces whose every node is at a vertex (P1): raises otherwise.
        """
        if (self.node_vertex < 0).any():
            raise ValueError("scatter needs a space whose nodes are all at vertices (P1)")
        return np.asarray(values)[self.node_vertex]
