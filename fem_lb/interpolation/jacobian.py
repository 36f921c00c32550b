"""Gradient :math:`J^Tr` and Gauss--Newton matrix :math:`J^TJ` of the reduced residual."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from fem_lb.interpolation._soa import dot
from fem_lb.interpolation.reduced import ReducedGeometry, ResidualWeights, ShellGeometry

__all__ = [
    "ReducedJacobian",
]


class ReducedJacobian:
    r"""The Jacobian of :meth:`ReducedGeometry.residual` w.r.t. ``t``, in factored form.

    A row of :math:`J` (column ``d*m + i``) is a geometric factor, recomputed at every
    state, times a constant difference of the rows of :math:`R`: :math:`R_{e_1} - R_{e_0}`
    per edge, :math:`R_{v_a} - R_{v_0}` (``a = 1, 2, 3``) per hinge, :math:`R_{t_0} +
    R_{t_1} + R_{t_2}` per triangle (the volume row). The constant factors are stored in
    ``dtype``, which is used only for :math:`J^TJ`; the gradient is double precision.
    :math:`J` itself is never stored: :meth:`gauss_newton_matrix` accumulates
    :math:`J^TJ` block by block (the edge part by its Kronecker structure while its
    constant factor fits in :attr:`KRON_BYTES`).

    Args:
        geometry: The reduced geometry.
        r_mat: :math:`R = \varphi\,\mathrm{diag}(1/\lambda)`, ``(n, m)``.
        dtype: ``float32`` or ``float64``.

    Raises:
        ValueError: Another ``dtype``.

    Attributes:
        dtype: The precision of :math:`J^TJ`'s factors.
        edge_block: ``(3, m, b)`` buffer of the edge rows of one block.
        hinge_block: ``(b, 3, m)`` buffer of the hinge rows of one block.
    """

    #: rows of J per block of the J^T J accumulation
    BLOCK = 2048
    #: largest (E + 3H) m of the dense gradient matrix
    DENSE_GRADIENT = 400_000
    #: largest constant edge factor (bytes) of the Kronecker J^T J
    KRON_BYTES = 64 << 20

    def __init__(self, geometry: ReducedGeometry, r_mat: np.ndarray, dtype: type) -> None:
        gd = np.dtype(dtype)
        if gd not in (np.dtype(np.float32), np.dtype(np.float64)):
            raise ValueError("jacobian_dtype must be float32 or float64")
        self.dtype = gd
        self.geometry = geometry
        sh = geometry.shells
        n, m = r_mat.shape
        ne, nh = geometry.n_edges, geometry.n_hinges
        self.m, self._ne, self._nh = m, ne, nh
        e0, e1 = (np.ascontiguousarray(c) for c in sh.edges.T)
        h, tri = sh.hinges, sh.triangles
        r0 = r_mat[h[:, 0]]
        self._drg = np.ascontiguousarray((r_mat[e1] - r_mat[e0]).T, dtype=gd)  # (m, E)
        dh = np.stack([r_mat[h[:, 1]] - r0, r_mat[h[:, 2]] - r0, r_mat[h[:, 3]] - r0], axis=1)
        self._dhg = np.ascontiguousarray(dh, dtype=gd)  # (H, 3, m)
        del dh, r0
        self._scatter, self._dall = self._gradient_map(n, e0, e1, h, r_mat)
        self._gx = np.empty((3, n))
        self._cvals = np.empty((3, ne + 3 * nh))  # row coefficients times r, SoA
        self._coef = np.empty((3, 3, nh))  # [d, a, h]: sqrt(B_h) d theta_h / d x_{v_a}
        self._rsum = None
        self._jv = None
        if geometry.closed:
            self._rsum = r_mat[tri[:, 0]] + r_mat[tri[:, 1]] + r_mat[tri[:, 2]]  # (T, m)
            self._jv = np.empty((3, m))
        # The geometric factors of the rows at the last state evaluated with ``rows``.
        self._sug = np.empty((3, ne), dtype=gd)
        self._coefg = np.empty((nh, 3, 3), dtype=gd)
        blk = self.BLOCK
        self.edge_block = np.empty((3, m, min(blk, ne)), dtype=gd)
        self.hinge_block = np.empty((max(min(blk, nh), 1), 3, m), dtype=gd)
        self._kron, self._kron_index, self._kron_d = self._kronecker()

    def _gradient_map(
        self, n: int, e0: np.ndarray, e1: np.ndarray, h: np.ndarray, r_mat: np.ndarray
    ) -> tuple[sp.csr_matrix, np.ndarray | None]:
        """The scatter :math:`P` of the row coefficients to the vertices (``(n, E + 3H)``;
        edge: :math:`\\pm` at ``e1``/``e0``; hinge: :math:`\\pm` at ``v_a``/``v_0``) and,
        for small meshes, :math:`P^TR` as one dense matrix."""
        ne, nh, m = self._ne, self._nh, self.m
        ar_e, ar_h = np.arange(ne), ne + np.arange(3 * nh)
        scatter = sp.csr_matrix(
            (
                np.concatenate([np.ones(ne), -np.ones(ne), np.ones(3 * nh), -np.ones(3 * nh)]),
                (
                    np.concatenate([e1, e0, h[:, 1], h[:, 2], h[:, 3], np.tile(h[:, 0], 3)]),
                    np.concatenate([ar_e, ar_e, ar_h, ar_h]),
                ),
            ),
            shape=(n, ne + 3 * nh),
        )
        scatter.sort_indices()
        dense = None
        if (ne + 3 * nh) * m <= self.DENSE_GRADIENT:
            dense = np.ascontiguousarray(scatter.T @ r_mat)
        return scatter, dense

    def _kronecker(self) -> tuple[np.ndarray | None, np.ndarray | None, tuple | None]:
        """The constant factor of the edge part of :math:`J^TJ`, or ``None`` (too large).

        Edge rows are :math:`s_e \\otimes dr_e` (:math:`s_e = \\sqrt{A_e} u_e`), so
        :math:`J_E^TJ_E = \\sum_e (s_es_e^T) \\otimes (dr_e dr_e^T)` = ``unpack(S P)`` with
        the constant ``P[e]``, the upper triangle of :math:`dr_e dr_e^T` (``(E, p)``), and
        ``S[e]`` that of :math:`s_es_e^T` (``(6, E)``). Returns ``(P, index, pairs)``.
        """
        m, ne = self.m, self._ne
        iu, ju = np.triu_indices(m)
        if ne * iu.size * self.dtype.itemsize > self.KRON_BYTES:
            return None, None, None
        drg = self._drg  # (m, E)
        kron = np.ascontiguousarray((drg[iu] * drg[ju]).T)  # (E, p)
        pair = np.zeros((3, 3), dtype=np.intp)
        pair[np.triu_indices(3)] = np.arange(6)
        pair = np.maximum(pair, pair.T)
        tri = np.zeros((m, m), dtype=np.intp)
        tri[iu, ju] = np.arange(iu.size)
        tri = np.maximum(tri, tri.T)
        index = (pair[:, None, :, None] * iu.size + tri[None, :, None, :]).reshape(3 * m, 3 * m)
        return kron, index, np.triu_indices(3)

    def gradient(
        self, geo: ShellGeometry, r: np.ndarray, weights: ResidualWeights, rows: bool = True
    ) -> np.ndarray:
        """The gradient :math:`J^Tr` at the state ``geo`` (residual ``r``), flattened in the
        column order ``d*m + i``, double precision.

        With ``rows`` the rows' geometric factors are kept for :meth:`gauss_newton_matrix`.
        """
        d, ll, ln, nf, n12, _, _ = geo
        nh = self._nh
        # Edge rows: sqrt(A_e) u_e[d] (R_{e1} - R_{e0})[i].
        su = d * (weights.sqrt_stretch / ln)  # (3, E)
        if rows:
            self._sug[...] = su
        # Hinge rows: J[h, d, :] = sum_a coef[d, a, h] (R_{v_a} - R_{v_0}), a = 1, 2, 3, with
        # d theta/d x2 = -|e| n1/|n1|^2, d theta/d x3 = -|e| n2/|n2|^2 and
        # d theta/d x1 = -t1 d theta/d x2 - t2 d theta/d x3 (rotation invariance; t1, t2 are
        # the edge parameters of the projections of x2, x3, computed from edge lengths).
        nn = dot(nf, nf)
        llh = ll[:nh]
        s = -weights.sqrt_bend * ln[:nh]
        coef = self._coef
        hf12 = self.geometry.hinge_faces
        # d theta/d x2, d theta/d x3: (3, 2, H) = n_{1,2} * s / |n_{1,2}|^2
        np.multiply(n12.reshape(3, 2, nh), s / np.take(nn, hf12).reshape(2, nh), out=coef[:, 1:])
        # -t1, -t2 from the edge lengths: (|x2 - x1|^2 - |x2 - x0|^2 - |e|^2) / (2 |e|^2), ...
        lq = np.take(ll, self.geometry.hinge_edges).reshape(2, 2, nh)
        tt = lq[:, 0] - lq[:, 1]
        tt -= llh
        tt *= 0.5 / llh
        np.einsum("dah,ah->dh", coef[:, 1:], tt, out=coef[:, 0])
        if rows:
            self._coefg[...] = coef.transpose(2, 0, 1)  # (H, 3, 3)
        return self._row_gradient(su, coef, nf, r, weights)

    def _row_gradient(
        self,
        su: np.ndarray,
        coef: np.ndarray,
        nf: np.ndarray,
        r: np.ndarray,
        weights: ResidualWeights,
    ) -> np.ndarray:
        """Row coefficients times ``r``, scattered to the vertices, times :math:`R^T`."""
        ne, nh = self._ne, self._nh
        cv = self._cvals  # (3, E + 3H)
        np.multiply(su, r[:ne], out=cv[:, :ne])
        np.multiply(coef, r[ne : ne + nh], out=cv[:, ne:].reshape(3, 3, nh))
        if self._dall is not None:  # small meshes: one dense product (K, m)
            grad = cv @ self._dall
        else:
            gx, scatter = self._gx, self._scatter
            for c in range(3):
                gx[c] = scatter @ cv[c]
            grad = gx @ self.geometry.rt.T  # (3, m)
        if self._jv is not None:  # volume row: dV/dx_i = sum_{T ni i} N_T / 6
            np.multiply(weights.sqrt_volume / 6.0, nf @ self._rsum, out=self._jv)  # (3, m)
            grad += r[-1] * self._jv
        return grad.ravel()

    def edge_rows(self, s: int, b: int, out: np.ndarray) -> np.ndarray:
        """Edge rows ``s:s+b`` of J, transposed: ``(3m, b)`` (``out``: a ``(3, m, b)`` buffer)."""
        np.multiply(self._sug[:, None, s : s + b], self._drg[None, :, s : s + b], out=out)
        return out.reshape(3 * self.m, b)

    def hinge_rows(self, s: int, b: int, out: np.ndarray) -> np.ndarray:
        """Hinge rows ``s:s+b`` of J: ``(b, 3m)`` (``out`` is a ``(b, 3, m)`` buffer)."""
        np.matmul(self._coefg[s : s + b], self._dhg[s : s + b], out=out)
        return out.reshape(b, 3 * self.m)

    def volume_row(self) -> np.ndarray | None:
        """The volume row ``(3m,)`` at the last state (``None`` for an open surface)."""
        return None if self._jv is None else self._jv.ravel()

    def gauss_newton_matrix(self) -> np.ndarray:
        """``J^T J`` at the last state evaluated with ``rows``, double precision."""
        m3, ne, nh, blk = 3 * self.m, self._ne, self._nh, self.BLOCK
        if self._kron is not None:
            su = self._sug  # (3, E)
            da, db = self._kron_d
            hess = (su[da] * su[db] @ self._kron).ravel()[self._kron_index].astype(np.float64)
        else:
            hess = np.zeros((m3, m3))
            for s in range(0, ne, blk):
                b = min(blk, ne - s)
                je = self.edge_rows(s, b, self.edge_block[:, :, :b])
                hess += je @ je.T
        for s in range(0, nh, blk):
            b = min(blk, nh - s)
            jh = self.hinge_rows(s, b, self.hinge_block[:b])
            hess += jh.T @ jh
        jv = self.volume_row()
        if jv is not None:
            hess += np.outer(jv, jv)
        return hess

    def dense(self) -> np.ndarray:
        """All rows of :math:`J` at the last state evaluated with ``rows``, ``(N, 3m)``."""
        m, ne, nh, gd = self.m, self._ne, self._nh, self.dtype
        parts = [
            self.edge_rows(0, ne, np.empty((3, m, ne), dtype=gd)).T,
            self.hinge_rows(0, nh, np.empty((nh, 3, m), dtype=gd)),
        ]
        jv = self.volume_row()
        if jv is not None:
            parts.append(jv.reshape(1, 3 * m))
        return np.concatenate(parts).astype(np.float64)
