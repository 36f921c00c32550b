"""The state of a soft body: displacement, velocity, last acceleration and time.

Usage: ``state.displacement()``, ``state.velocity()`` and ``state.set(u, v)`` exchange
``(N, 3)`` arrays in input vertex order; ``state.u``, ``state.u_n``, ``state.v_n`` are the
DOLFINx Functions of the forms. Collective: ``displacement`` and ``velocity`` (they gather
to every rank); the rest is local.
"""

from __future__ import annotations

import dolfinx.fem
import numpy as np

from fem_lb.geometry.dolfinx_mesh import VertexOrder

__all__ = ["BodyState", "Snapshot"]

#: ``(u, u_n, v_n, t, acceleration)`` arrays of :meth:`BodyState.snapshot`.
Snapshot = tuple[np.ndarray, np.ndarray, np.ndarray, float, np.ndarray | None]


class BodyState:
    """Displacements, velocity and time of a P1 vector space, in input vertex order.

    Args:
        V: P1 vector function space.
        order: Its owned vertex nodes in input order.
        name: Name used in messages.

    Attributes:
        u: Displacement (at :math:`t_{n+1}` after a step: the unknown of the solves).
        u_n: Displacement at the start of the next step.
        v_n: Velocity.
        acceleration: The last step's acceleration :math:`(\\mathbf v_n - \\mathbf v_{n-1})
            / h_n` at the local dofs (owned, then ghosts: the layout of ``u.x.array``) for
            the extrapolated predictor; ``None`` without a history (at the start and after
            :meth:`set`). May be copied between bodies on the same mesh and partition.
        t: Current time.
        order: The :class:`~fem_lb.geometry.dolfinx_mesh.VertexOrder`.
    """

    def __init__(self, V: dolfinx.fem.FunctionSpace, order: VertexOrder, name: str):
        self.name = name
        self.order = order
        self.u = dolfinx.fem.Function(V, name="u")
        self.u_n = dolfinx.fem.Function(V, name="u_n")
        self.v_n = dolfinx.fem.Function(V, name="v_n")
        self.acceleration: np.ndarray | None = None
        self.t = 0.0

    @property
    def n_vertices(self) -> int:
        """Number of input vertices."""
        return self.order.n_vertices

    def gather(self, local: np.ndarray) -> np.ndarray:
        """Owned nodal values ``(n_local, 3)`` to ``(N, 3)`` in input order. Collective."""
        return self.order.gather(local)

    def scatter(self, values: np.ndarray, what: str) -> np.ndarray:
        """``(N, 3)`` input-order values to a flat local dof array (ghosts included).

        Raises:
            ValueError: ``values`` has not the shape ``(N, 3)``.
        """
        values = np.asarray(values, dtype=np.float64)
        if values.shape != (self.n_vertices, 3):
            raise ValueError(f"{self.name}: {what} must have shape ({self.n_vertices}, 3)")
        return self.order.scatter(values).reshape(-1)

    def displacement(self) -> np.ndarray:
        """Displacement ``(N, 3)`` at the input vertices, in input order. Collective."""
        return self.gather(self.u.x.array.reshape(-1, 3))

    def velocity(self) -> np.ndarray:
        """Velocity ``(N, 3)`` at the input vertices, in input order. Collective."""
        return self.gather(self.v_n.x.array.reshape(-1, 3))

    def set(self, displacement: np.ndarray | None, velocity: np.ndarray | None) -> None:
        """Set ``u`` and ``u_n`` and/or ``v_n`` from ``(N, 3)`` arrays; forget the
        acceleration history."""
        if displacement is not None:
            arr = self.scatter(displacement, "displacement")
            self.u.x.array[:] = arr
            self.u_n.x.array[:] = arr
        if velocity is not None:
            self.v_n.x.array[:] = self.scatter(velocity, "velocity")
        self.acceleration = None

    def accept(self, h: float, *, keep_acceleration: bool) -> None:
        """Accept the solved ``u`` as the end of a step of size ``h``.

        Args:
            h: The step.
            keep_acceleration: Record :attr:`acceleration` (for the extrapolated predictor).
        """
        u = self.u.x.array
        v = (u - self.u_n.x.array) / h
        if keep_acceleration:
            self.acceleration = (v - self.v_n.x.array) / h
        self.v_n.x.array[:] = v
        self.u_n.x.array[:] = u
        self.t += h

    def snapshot(self) -> Snapshot:
        """Copies of everything a failed step may change."""
        a_n = None if self.acceleration is None else self.acceleration.copy()
        return (self.u.x.array.copy(), self.u_n.x.array.copy(), self.v_n.x.array.copy(),
                self.t, a_n)  # fmt: skip

    def restore(self, snap: Snapshot) -> None:
        """Go back to a :meth:`snapshot`."""
        u, u_n, v_n, t, a_n = snap
        self.u.x.array[:] = u
        self.u_n.x.array[:] = u_n
        self.v_n.x.array[:] = v_n
        self.t = t
        self.acceleration = a_n
