"""The deformed user surface of every output frame, as artists load it: an OBJ sequence.

A surface-file object (:class:`~fem_lb.simulation.mesh_sources.ObjectMesh` with
``input_points``) gets ``surface_000000.obj``, ``surface_000004.obj``, ... in the output
directory at the frames of the VTX file (step 0 and every ``[output] every`` steps): the
file's own vertices, in its order (unreferenced ones at rest, duplicates where their
first copy moves), and its triangles, so that the sequence loads as shape keys or a mesh
cache in a DCC tool. Each user vertex follows the body through the barycentric
coordinates of its point in the tet mesh. Written on rank 0 (positions are on every rank).
"""

from __future__ import annotations

from pathlib import Path

import meshio
import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

from fem_lb.control import barycentric_map
from fem_lb.simulation.mesh_sources import ObjectMesh

__all__ = [
    "SURFACE_PATTERN",
    "SurfaceFrames",
    "tet_point_map",
]

#: File name of the surface of output step ``k``.
SURFACE_PATTERN = "surface_{:06d}.obj"
#: Tetrahedra (nearest centroids) tested per point.
CANDIDATES = 16


def tet_point_map(query: np.ndarray, points: np.ndarray, tets: np.ndarray) -> sp.csr_matrix:
    """Sparse ``(n_query, N)`` map: each query point as barycentric weights of the tet that
    holds it (a tet vertex it coincides with: that vertex alone; outside the mesh: its
    closest point on the tet boundary).

    Args:
        query: ``(n, 3)`` points.
        points: ``(N, 3)`` tet-mesh vertices.
        tets: ``(C, 4)`` tetrahedra.
    """
    q = np.asarray(query, dtype=np.float64)
    n = q.shape[0]
    size = float(np.ptp(points, axis=0).max()) or 1.0
    dist, near = cKDTree(points).query(q)
    on_vertex = dist <= 1e-10 * size
    rows = [np.flatnonzero(on_vertex)]
    cols = [near[on_vertex]]
    vals = [np.ones(int(on_vertex.sum()))]
    rest = np.flatnonzero(~on_vertex)
    if rest.size:
        k = min(CANDIDATES, tets.shape[0])
        _, cand = cKDTree(points[tets].mean(axis=1)).query(q[rest], k=k)
        cand = cand.reshape(rest.size, k)
        best = np.full(rest.size, -np.inf)
        bary = np.zeros((rest.size, 4))
        owner = np.zeros(rest.size, dtype=np.int64)
        for j in range(k):
            t = tets[cand[:, j]]
            p = points[t]
            mat = np.stack([p[:, 1] - p[:, 0], p[:, 2] - p[:, 0], p[:, 3] - p[:, 0]], axis=2)
            lam = np.linalg.solve(mat, (q[rest] - p[:, 0])[:, :, None])[:, :, 0]
            b = np.column_stack([1.0 - lam.sum(axis=1), lam])
            score = b.min(axis=1)
            better = score > best
            best = np.where(better, score, best)
            bary = np.where(better[:, None], b, bary)
            owner = np.where(better, cand[:, j], owner)
        inside = best >= -1e-8
        idx = rest[inside]
        rows.append(np.repeat(idx, 4))
        cols.append(tets[owner[inside]].ravel())
        vals.append(bary[inside].ravel())
        out = rest[~inside]
        if out.size:  # closest point on the boundary
            faces = np.sort(tets[:, [[1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2]]].reshape(-1, 3), 1)
            uniq, counts = np.unique(faces, axis=0, return_counts=True)
            m = barycentric_map(q[out], points, uniq[counts == 1]).tocoo()
            rows.append(out[m.row])
            cols.append(m.col)
            vals.append(m.data)
    mat = sp.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
        shape=(n, points.shape[0]),
    )
    mat.sum_duplicates()
    return mat


class SurfaceFrames:
    """Writer of the deformed user surface (:data:`SURFACE_PATTERN` files).

    Args:
        out: The output directory.
        obj: The object's mesh (``input_points`` and ``input_triangles`` set).

    Attributes:
        out: The output directory.
        points: ``(n, 3)`` rest vertices of the user's file.
        triangles: ``(T, 3)`` its triangles.
        rest: ``(N, 3)`` rest positions of the tet mesh.
        map: ``(n, N)`` :func:`tet_point_map` of the referenced user vertices (rows of
            unreferenced ones empty: they stay at rest).
    """

    def __init__(self, out: Path, obj: ObjectMesh):
        self.out = Path(out)
        self.points = np.asarray(obj.input_points, dtype=np.float64)
        self.triangles = np.asarray(obj.input_triangles, dtype=np.int64)
        self.rest = obj.points
        used = np.flatnonzero(obj.vertex_of_input >= 0)
        m = tet_point_map(self.points[used], obj.points, obj.tets).tocoo()
        self.map = sp.csr_matrix(
            (m.data, (used[m.row], m.col)), shape=(len(self.points), len(obj.points))
        )

    @classmethod
    def of(cls, sim, out: Path) -> SurfaceFrames | None:
        """The writer of a simulation's user surface, ``None`` when the object is not a
        surface file (a generator or a tet mesh)."""
        obj = getattr(sim, "object_mesh", None)
        if obj is None or obj.input_points is None:
            return None
        return cls(out, obj)

    def positions(self, positions: np.ndarray) -> np.ndarray:
        """The user's vertices ``(n, 3)`` for body positions ``(N, 3)``."""
        return self.points + self.map @ (np.asarray(positions) - self.rest)

    def write(self, step: int, positions: np.ndarray) -> str:
        """Write the surface of output step ``step``; returns its path."""
        path = self.out / SURFACE_PATTERN.format(step)
        cells = [("triangle", self.triangles)]
        meshio.write(str(path), meshio.Mesh(self.positions(positions), cells), file_format="obj")
        return str(path)
