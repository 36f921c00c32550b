r"""The second-order term :math:`S = \sum_j r_j \nabla^2 r_j` of the reduced residual.

With it, :math:`J^TJ + S` is the exact Hessian of :math:`\tfrac12\|r\|^2` in the ``3m``
reduced unknowns (the volume row's term excepted), so that Newton's method converges
quadratically also where the residual at the minimum is large (examples that disagree),
where Gauss--Newton converges only linearly. Design: ``docs/design/interpolation.md``.
"""

from __future__ import annotations

import numpy as np

from fem_lb.interpolation._soa import cross
from fem_lb.interpolation.reduced import ReducedGeometry, ResidualWeights, ShellGeometry

__all__ = [
    "SecondOrderTerm",
    "dihedral_gradient",
]

#: complex-step size (derivatives exact to round-off; relative to the hinge edge length)
_STEP = 1e-30


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def dihedral_gradient(y1: np.ndarray, y2: np.ndarray, y3: np.ndarray) -> np.ndarray:
    r"""Gradient of the signed dihedral angle w.r.t. :math:`y_a = x_a - x_0`.

    The formulas of :class:`~fem_lb.interpolation.jacobian.ReducedJacobian` (no complex
    conjugates, so that a complex step differentiates them once more): with
    :math:`e = y_1`, :math:`n_1 = y_1 \times y_2`, :math:`n_2 = y_3 \times y_1`,
    :math:`\partial\theta/\partial y_2 = -|e| n_1/|n_1|^2`, :math:`\partial\theta/\partial y_3
    = -|e| n_2/|n_2|^2` and :math:`\partial\theta/\partial y_1 = -(e\cdot y_2)/|e|^2\,
    \partial\theta/\partial y_2 - (e\cdot y_3)/|e|^2\,\partial\theta/\partial y_3`.

    Args:
        y1: ``(3, ...)`` hinge edge vectors.
        y2: ``(3, ...)``.
        y3: ``(3, ...)``.

    Returns:
        ``(3 [a], 3 [coordinate], ...)``.
    """
    ll = _dot(y1, y1)
    ln = np.sqrt(ll)
    out = np.empty((3, *y1.shape), dtype=np.result_type(y1, y2, y3))
    g1, g2, g3 = out
    cross(y1, y2, out=g2)  # n1
    cross(y3, y1, out=g3)  # n2
    g2 *= -ln / _dot(g2, g2)
    g3 *= -ln / _dot(g3, g3)
    np.multiply(g2, -_dot(y1, y2) / ll, out=g1)
    g1 -= g3 * (_dot(y1, y3) / ll)
    return out


class SecondOrderTerm:
    r""":math:`S` of :meth:`ReducedGeometry.residual`'s stretch and bending rows.

    Edge rows :math:`r_e = \sqrt{A_e}(l_e - \bar l^\star_e)`: :math:`\nabla^2 l_e =
    (I - u_eu_e^T)/l_e` on :math:`dr_e = R_{e_1} - R_{e_0}`, so :math:`S_E = \sum_e
    \rho_e (I - u_eu_e^T) \otimes dr_e dr_e^T`, :math:`\rho_e = r_e\sqrt{A_e}/l_e`, one
    ``(6, E) @ (E, m(m+1)/2)`` product with the constant factor of the Gauss--Newton matrix.
    Hinge rows :math:`r_h = \sqrt{B_h}\,\mathrm{wrap}(\theta_h - \bar\theta^\star_h)`: the
    ``9 x 9`` Hessians :math:`W_h` of :math:`\theta_h` in :math:`(y_1, y_2, y_3)` by a complex
    step of :func:`dihedral_gradient` (9 directions, vectorised over the hinges), then
    :math:`S_H[d i, d' j] = \sum_{h,a,b} \rho_h W_h[a d, b d'] g_{ha i} g_{hb j}` with
    :math:`g_{ha} = R_{v_a} - R_{v_0}` and :math:`\rho_h = r_h \sqrt{B_h}`, as one matrix
    product. The volume row's term is left out.

    Args:
        geometry: The reduced geometry.
        r_mat: :math:`R`, ``(n, m)``.
        dtype: Precision of the hinge part's two products (``float32`` or ``float64``; the
            Hessians :math:`W_h` and the edge part are double precision). :math:`S` only
            steers the step, as :math:`J^TJ` does.

    Attributes:
        m: Number of modes.
    """

    def __init__(
        self, geometry: ReducedGeometry, r_mat: np.ndarray, dtype: type = np.float64
    ) -> None:
        sh = geometry.shells
        self.m = int(r_mat.shape[1])
        self._geometry = geometry
        self._ne, self._nh = geometry.n_edges, geometry.n_hinges
        e0, e1 = sh.edges[:, 0], sh.edges[:, 1]
        h = sh.hinges
        self._hinges = np.ascontiguousarray(h.T)  # (4, H)
        self._dr = np.ascontiguousarray(r_mat[e1] - r_mat[e0])  # (E, m)
        r0 = r_mat[h[:, 0]]
        g = np.stack([r_mat[h[:, a]] - r0 for a in (1, 2, 3)], axis=1)  # (H, 3, m)
        self._g = np.ascontiguousarray(g, dtype=dtype)
        iu, ju = np.triu_indices(self.m)
        self._iu, self._ju = iu, ju
        self._kron = np.ascontiguousarray(self._dr[:, iu] * self._dr[:, ju])  # (E, p)
        # the 9 complex-step directions (b, d'): perturb y_b along coordinate d'
        self._yc = np.empty((3, 3, 9, self._nh), dtype=complex)  # [y index, coord, dir, H]

    def matrix(self, t: np.ndarray, geo: ShellGeometry, r: np.ndarray, weights: ResidualWeights):
        """:math:`S` at ``t`` (geometry ``geo``, residual ``r``), ``(3m, 3m)``, column order
        ``d*m + i``."""
        return self.edge_term(geo, r, weights) + self.hinge_term(t, r, weights)

    def edge_term(self, geo: ShellGeometry, r: np.ndarray, weights: ResidualWeights):
        """The stretch rows' part of :math:`S`, ``(3m, 3m)``."""
        m, ne = self.m, self._ne
        u = geo.edges / geo.lengths
        rho = r[:ne] * weights.sqrt_stretch / geo.lengths
        da, db = np.triu_indices(3)
        coef = rho * ((da == db)[:, None] - u[da] * u[db])  # (6, E)
        packed = coef @ self._kron  # (6, p)
        out = np.empty((3, m, 3, m))
        full = np.empty((m, m))
        for q, (a, b) in enumerate(zip(da, db, strict=True)):
            full[self._iu, self._ju] = packed[q]
            full[self._ju, self._iu] = packed[q]
            out[a, :, b, :] = full
            out[b, :, a, :] = full
        return out.reshape(3 * m, 3 * m)

    def hinge_term(self, t: np.ndarray, r: np.ndarray, weights: ResidualWeights):
        """The bending rows' part of :math:`S`, ``(3m, 3m)``."""
        m, ne, nh = self.m, self._ne, self._nh
        if nh == 0:
            return np.zeros((3 * m, 3 * m))
        xs = self._geometry.soa(t)
        xh = np.take(xs, self._hinges, axis=1)  # (3 coord, 4, H)
        y = (xh[:, 1:] - xh[:, :1]).transpose(1, 0, 2)  # (3 [y], 3 [coord], H)
        scale = np.sqrt(_dot(y[0], y[0]))  # the step is relative to the edge length
        # direction (b, d') perturbs y_b along d'
        yc = self._yc
        yc[...] = y[:, :, None, :]
        for b in range(3):
            for d in range(3):
                yc[b, d, 3 * b + d].imag = _STEP * scale
        grad = dihedral_gradient(yc[0], yc[1], yc[2])
        # grad: (3 a, 3 d, 9 (b, d'), H); W = Im / (step * scale)
        rho = r[ne : ne + nh] * weights.sqrt_bend / (_STEP * scale)
        w = (grad.imag * rho).reshape(3, 3, 3, 3, nh)  # rho W, (a, d, b, d', H)
        # Z[h, (a, d, d'), j] = sum_b rho W[a d b d'] g[h, b, j]: one batched product
        g = self._g  # (H, 3, m)
        wt = np.ascontiguousarray(w.transpose(4, 0, 1, 3, 2), dtype=g.dtype).reshape(nh, 27, 3)
        z = np.matmul(wt, g).reshape(3 * nh, 9 * m)
        s = g.reshape(3 * nh, m).T @ z  # (m [i], (d, d', j))
        s = s.reshape(m, 3, 3, m).transpose(1, 0, 2, 3).reshape(3 * m, 3 * m)
        s = s.astype(np.float64)
        return 0.5 * (s + s.T)  # symmetric up to round-off
