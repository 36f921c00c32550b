"""Prescribed vertices of a soft body: fixed, or moving at a constant velocity.

Usage: ``Prescribed(V, node_vertex, n_vertices, name).add(mask, value, w, t, u)``; ``bcs``
for the assembly, ``impose`` on the state. Call ``add`` on every rank with the same mask.
"""

from __future__ import annotations

from collections.abc import Sequence

import dolfinx.fem
import numpy as np

__all__ = ["Prescribed"]


class Prescribed:
    """Vertices following :math:`\\mathbf g(t) = \\mathbf g_0 + \\mathbf w\\,(t - t_0)`.

    Args:
        V: P1 vector function space.
        node_vertex: Input vertex of every local node (owned first, then ghosts).
        n_vertices: Number of input vertices.
        name: Name used in messages.

    Attributes:
        fixed: ``(N,)`` input-order mask of the prescribed vertices (identical on every
            rank, so ``fixed.any()`` is a global decision).
        moving: Whether some prescribed velocity is nonzero.
        value: The Function :math:`\\mathbf g` of the boundary condition (set by
            :meth:`set_time`).
        bcs: ``[DirichletBC]`` over all prescribed vertices, ``[]`` without any.
        dofs: Local dofs (owned and ghosts) of the prescribed vertices.
        global_rows: Global rows of the owned prescribed dofs.
    """

    def __init__(
        self, V: dolfinx.fem.FunctionSpace, node_vertex: np.ndarray, n_vertices: int, name: str
    ):
        self.name = name
        self._V = V
        self._node_vertex = node_vertex
        n_local = 3 * node_vertex.size
        self.fixed = np.zeros(n_vertices, dtype=bool)
        self.moving = False
        self._base = np.zeros(n_local)
        self._velocity = np.zeros(n_local)
        self.value = dolfinx.fem.Function(V, name="prescribed")
        self.bcs: list[dolfinx.fem.DirichletBC] = []
        self.dofs = np.empty(0, dtype=np.int64)
        self.global_rows = np.empty(0, dtype=np.int64)

    def local_dofs(self, mask: np.ndarray) -> np.ndarray:
        """Local dofs (owned and ghosts) of the vertices of an ``(N,)`` mask."""
        local = mask[self._node_vertex]
        return (3 * np.flatnonzero(local)[:, None] + np.arange(3)).ravel()

    def add(
        self,
        mask: np.ndarray,
        value: Sequence[float] | np.ndarray | None,
        w: np.ndarray,
        t: float,
        current: np.ndarray,
    ) -> None:
        """Prescribe ``value`` at time ``t`` and velocity ``w`` at the vertices of ``mask``.

        Args:
            mask: ``(N,)`` input-order mask (a vertex given again takes the new values).
            value: Displacement at ``t``: a 3-vector, an ``(N, 3)`` input-order array (rows
                of ``mask`` used), or ``None`` for ``current``.
            w: Velocity (3-vector).
            t: :math:`t_0`.
            current: The current local displacement (flat).
        """
        dofs = self.local_dofs(mask)
        if value is None:
            g0 = current[dofs]
        else:
            n = self.fixed.size
            arr = np.asarray(value, dtype=np.float64)
            if arr.shape == (3,):
                arr = np.tile(arr, (n, 1))
            if arr.shape != (n, 3):
                raise ValueError(f"{self.name}: Dirichlet value must have shape ({n}, 3)")
            g0 = arr[self._node_vertex].reshape(-1)[dofs]
            if not np.isfinite(g0).all():
                raise ValueError(f"{self.name}: Dirichlet value must be finite")
        w_dofs = np.tile(w, dofs.size // 3)
        self._velocity[dofs] = w_dofs
        self._base[dofs] = g0 - w_dofs * t
        self.moving = self.moving or bool(np.any(w))
        self.fixed |= mask
        V = self._V
        nodes = np.flatnonzero(self.fixed[self._node_vertex]).astype(np.int32)
        self.value.x.array[:] = self.values(t)
        self.bcs = [dolfinx.fem.dirichletbc(self.value, nodes)]
        self.dofs = (3 * nodes[:, None] + np.arange(3)).ravel()
        im = V.dofmap.index_map
        owned = nodes[nodes < im.size_local].astype(np.int64)
        start = im.local_range[0]
        self.global_rows = (3 * (start + owned)[:, None] + np.arange(3)).ravel()

    def values(self, t: float) -> np.ndarray:
        """Prescribed displacement :math:`\\mathbf g(t)` at every local dof (0 where free)."""
        if not self.moving:
            return self._base.copy()
        return self._base + self._velocity * t

    def set_time(self, t: float) -> None:
        """The boundary condition's :attr:`value` at time ``t``."""
        if self.moving and self.bcs:
            self.value.x.array[:] = self.values(t)

    def impose(self, t: float, displacements: tuple[np.ndarray, ...], velocity: np.ndarray) -> None:
        """Write :math:`\\mathbf g(t)` into local displacement arrays and :math:`\\mathbf w`
        into a local velocity array, at the prescribed dofs."""
        if not self.dofs.size:
            return
        g = self.values(t)[self.dofs]
        for arr in displacements:
            arr[self.dofs] = g
        velocity[self.dofs] = self._velocity[self.dofs]
