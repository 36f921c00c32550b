"""Flat P1 Laplace–Beltrami matrices straight from the arrays (no DOLFINx mesh).

The cotangent stiffness and the consistent (or vertex-rule lumped) mass of
:mod:`fem_lb.forms.laplace_beltrami` on flat triangles, vectorised over the triangles and
built as PETSc AIJ matrices whose rows are split over the ranks in contiguous ranges of the
input vertex numbering. :class:`RangeOrder` is their vertex order (the counterpart of
:class:`~fem_lb.geometry.dolfinx_mesh.VertexOrder`). Collective where noted.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from mpi4py import MPI
from petsc4py import PETSc

__all__ = [
    "RangeOrder",
    "p1_element_matrices",
    "p1_matrices",
    "row_range",
]


def row_range(n: int, size: int, rank: int) -> tuple[int, int]:
    """The contiguous rows ``[lo, hi)`` of ``rank`` among ``size`` for ``n`` rows (balanced)."""
    base, extra = divmod(n, size)
    lo = rank * base + min(rank, extra)
    return lo, lo + base + (1 if rank < extra else 0)


def p1_element_matrices(
    points: np.ndarray, triangles: np.ndarray, *, lumped: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    r"""Element stiffness and mass of flat P1 triangles, ``(T, 3, 3)`` each.

    :math:`K^e_{ij} = e_i \cdot e_j / (4A)` with :math:`e_i` the edge opposite corner
    :math:`i` (the cotangent formula), :math:`M^e = A/12\,(1 + \delta_{ij})` or, lumped,
    :math:`A/3\,\delta_{ij}` (Eq. 5).

    Args:
        points: ``(N, 3)`` coordinates.
        triangles: ``(T, 3)`` corner indices.
        lumped: The vertex-rule lumped mass instead of the consistent one.
    """
    p0, p1, p2 = (points[triangles[:, i]] for i in range(3))
    e = (p2 - p1, p0 - p2, p1 - p0)  # e_i = x_{i-1} - x_{i+1}, opposite corner i
    normal = np.cross(e[0], e[1])
    area = 0.5 * np.sqrt(np.einsum("td,td->t", normal, normal))
    scale = 0.25 / area
    ke = np.empty((len(area), 3, 3))
    for i in range(3):
        for j in range(i, 3):
            ke[:, i, j] = np.einsum("td,td->t", e[i], e[j]) * scale
            ke[:, j, i] = ke[:, i, j]
    if lumped:
        me = np.zeros_like(ke)
        idx = np.arange(3)
        me[:, idx, idx] = (area / 3.0)[:, None]
    else:
        me = (area / 12.0)[:, None, None] * (np.ones((3, 3)) + np.eye(3))
    return ke, me


def p1_matrices(
    points: np.ndarray, triangles: np.ndarray, comm: MPI.Intracomm, *, lumped: bool = False
) -> tuple[PETSc.Mat, PETSc.Mat, tuple[int, int]]:
    """Assembled P1 stiffness ``K`` and mass ``M`` as PETSc AIJ matrices. Collective.

    The arrays must be identical on every rank; rank ``r`` owns the rows of the vertices
    :func:`row_range` gives it and assembles them from the triangles that touch them. ``K``
    and ``M`` have the pattern of the triangle connectivity (the lumped ``M`` its diagonal).

    Args:
        points: ``(N, 3)`` coordinates.
        triangles: ``(T, 3)`` corner indices into ``points``.
        comm: MPI communicator.
        lumped: Lumped (diagonal) mass.

    Returns:
        ``(K, M, (lo, hi))``: the matrices and this rank's rows.
    """
    n = int(points.shape[0])
    lo, hi = row_range(n, comm.size, comm.rank)
    tri = np.asarray(triangles, dtype=np.int64)
    if comm.size > 1:
        inside = (tri >= lo) & (tri < hi)
        tri = tri[inside.any(axis=1)]
    ke, me = p1_element_matrices(np.asarray(points, dtype=np.float64), tri, lumped=lumped)
    rows = np.repeat(tri, 3, axis=1).ravel()  # (T, i, j) -> tri[t, i]
    cols = np.tile(tri, (1, 3)).ravel()  # (T, i, j) -> tri[t, j]
    keep = (rows >= lo) & (rows < hi) if comm.size > 1 else slice(None)
    rows, cols = rows[keep] - lo, cols[keep]
    shape = (hi - lo, n)
    if lumped:
        K = _csr(rows, cols, ke.ravel()[keep], shape)
        diag = np.arange(3)
        mrows = tri.ravel()
        mk = (mrows >= lo) & (mrows < hi)
        M = _csr(mrows[mk] - lo, mrows[mk], me[:, diag, diag].ravel()[mk], shape)
    else:
        # one conversion for both (same coordinates): K in the real, M in the imaginary part
        KM = _csr(rows, cols, ke.ravel()[keep] + 1j * me.ravel()[keep], shape)
        K = sp.csr_matrix((KM.data.real.copy(), KM.indices, KM.indptr), shape=shape)
        M = sp.csr_matrix((KM.data.imag.copy(), KM.indices, KM.indptr), shape=shape)
    return _petsc(K, comm, lo, hi, n), _petsc(M, comm, lo, hi, n), (lo, hi)


def _csr(rows: np.ndarray, cols: np.ndarray, data: np.ndarray, shape: tuple) -> sp.csr_matrix:
    """Sum duplicates into sorted CSR, explicit zeros kept (the pattern is the mesh's)."""
    A = sp.coo_matrix((data, (rows, cols)), shape=shape).tocsr()
    A.sort_indices()
    return A


def _petsc(A: sp.csr_matrix, comm: MPI.Intracomm, lo: int, hi: int, n: int) -> PETSc.Mat:
    """A PETSc AIJ matrix of this rank's CSR rows (global columns)."""
    mat = PETSc.Mat().createAIJ(
        size=((hi - lo, n), (hi - lo, n)),
        csr=(
            A.indptr.astype(PETSc.IntType, copy=False),
            A.indices.astype(PETSc.IntType, copy=False),
            A.data,
        ),
        comm=comm,
    )
    mat.assemble()
    return mat


class RangeOrder:
    """Vertex order of matrices whose rows are contiguous ranges of the input vertices.

    The same gathering as :class:`~fem_lb.geometry.dolfinx_mesh.VertexOrder` for the
    operators of :func:`p1_matrices`: local row ``i`` is input vertex ``lo + i``.

    Args:
        comm: MPI communicator.
        lo: First owned vertex.
        hi: One past the last owned vertex.
        n_vertices: Number of input vertices (over all ranks).

    Attributes:
        comm: The communicator.
        n_owned: Number of owned rows.
        n_vertices: Number of input vertices.
        node_vertex: ``(n_owned,)`` input vertex of every local row.
    """

    def __init__(self, comm: MPI.Intracomm, lo: int, hi: int, n_vertices: int):
        self.comm: MPI.Intracomm = comm
        self.n_owned = int(hi - lo)
        self.n_vertices = int(n_vertices)
        self.node_vertex = np.arange(lo, hi, dtype=np.int64)
        self.counts = np.asarray(comm.allgather(self.n_owned), dtype=np.int64)

    def gather(self, local: np.ndarray) -> np.ndarray:
        """Values of the owned rows, in input vertex order on every rank. Collective.

        Args:
            local: ``(n_owned, ...)`` values.

        Returns:
            ``(n_vertices, ...)`` values; trailing shape as ``local``'s.
        """
        local = np.ascontiguousarray(local[: self.n_owned], dtype=np.float64)
        tail = local.shape[1:]
        if self.comm.size == 1:
            return local.copy()
        width = int(np.prod(tail, dtype=np.int64))
        out = np.empty((self.n_vertices, *tail))
        self.comm.Allgatherv(local.reshape(-1), (out.reshape(-1), self.counts * width))
        return out

    def scatter(self, values: np.ndarray) -> np.ndarray:
        """Input-order values ``(n_vertices, ...)`` at the owned rows."""
        return np.asarray(values)[self.node_vertex]
