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
    :math:`J` itself is never stored: :meth:`gauss_newton_matrix` forms blocks of
    :attr:`BLOCK` rows, transposed (``(3m, b)``, structure of arrays: a few broadcast
    products over contiguous rows), and accumulates :math:`J^TJ` with one symmetric
    (``syrk``) product per block.

    Args:
        geometry: The reduced geometry.
        r_mat: :math:`R = \varphi\,\mathrm{diag}(1/\lambda)`, ``(n, m)``.
        dtype: ``float32`` or ``float64``.

    Raises:
        ValueError: Another ``dtype``.

    Attributes:
        dtype: The precision of :math:`J^TJ`'s factors.
        row_block: ``(3m b,)`` buffer of one block of rows of :math:`J^T` (``b`` =
            :attr:`BLOCK` or fewer).
    """

    #: rows of J per block of the J^T J accumulation
    BLOCK = 16384
    #: largest (E + 3H) m of the dense gradient matrix
    DENSE_GRADIENT = 400_000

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
        # g_a = R_{v_a} - R_{v_0}, a = 1, 2, 3, as (3 [a], m, H)
        dh = np.stack([(r_mat[h[:, a]] - r0).T for a in (1, 2, 3)])
        self._dhg = np.ascontiguousarray(dh, dtype=gd)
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
        # The geometric factors of the rows at the last state evaluated with ``rows``:
        # edges sqrt(A_e) u_e; hinges d theta/d x_{2,3} and the edge parameters -t_1, -t_2
        # (d theta/d x_1 = -t_1 d theta/d x_2 - t_2 d theta/d x_3).
        self._sug = np.empty((3, ne), dtype=gd)
        self._coefg = np.empty((3, 2, nh), dtype=gd)
        self._ttg = np.empty((2, nh), dtype=gd)
        blk = max(min(self.BLOCK, max(ne, nh)), 1)
        self.row_block = np.empty(3 * m * blk, dtype=gd)
        self._scratch = np.empty(3 * m * blk, dtype=gd)
        self._q = np.empty(2 * m * blk, dtype=gd)

    def _gradient_map(
        self, n: int, e0: np.ndarray, e1: np.ndarray, h: np.ndarray, r_mat: np.ndarray
    ) -> tuple[sp.csc_matrix, np.ndarray | None]:
        """The scatter :math:`P` of the row coefficients to the vertices (``(n, E + 3H)``;
        edge: :math:`\\pm` at ``e1``/``e0``; hinge: :math:`\\pm` at ``v_a``/``v_0``) and,
        for small meshes, :math:`P^TR` as one dense matrix. Compressed by columns: the
        product reads the coefficients in order and scatters into the small vertex vector."""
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
        dense = None
        if (ne + 3 * nh) * m <= self.DENSE_GRADIENT:
            dense = np.ascontiguousarray(scatter.T @ r_mat)
        scatter = scatter.tocsc()
        scatter.sort_indices()
        return scatter, dense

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
        np.multiply(coef[:, 1], tt[0], out=coef[:, 0])
        coef[:, 0] += coef[:, 2] * tt[1]
        if rows:
            self._coefg[...] = coef[:, 1:]
            self._ttg[...] = tt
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

    def edge_rows(self, s: int, b: int, out: np.ndarray | None = None) -> np.ndarray:
        r"""Edge rows ``s:s+b`` of J, transposed: ``(3m, b)``, in :attr:`dtype`.

        Row ``e``, column ``d*m + i``: :math:`\sqrt{A_e} u_e[d] (R_{e_1} - R_{e_0})[i]`, one
        broadcast product. ``out``: a buffer of at least ``3mb`` entries (default: new).
        """
        m = self.m
        rows = self._buffer(out, 3 * m * b).reshape(3, m, b)
        np.multiply(self._sug[:, None, s : s + b], self._drg[None, :, s : s + b], out=rows)
        return rows.reshape(3 * m, b)

    def hinge_rows(self, s: int, b: int, out: np.ndarray | None = None) -> np.ndarray:
        r"""Hinge rows ``s:s+b`` of J, transposed: ``(3m, b)``, in :attr:`dtype`.

        With :math:`c_a = \partial\theta/\partial x_a` and
        :math:`c_1 = -t_1 c_2 - t_2 c_3`, row ``h`` is :math:`\sum_a c_a \otimes g_a =
        c_2 \otimes (g_2 - t_1 g_1) + c_3 \otimes (g_3 - t_2 g_1)` (:math:`g_a = R_{v_a}
        - R_{v_0}`): two products of ``(m, b)`` and two of ``(3, m, b)`` broadcasts.
        ``b`` at most the block size (``row_block.size // 3m``; :meth:`dense` forms all).
        """
        m = self.m
        rows = self._buffer(out, 3 * m * b).reshape(3, m, b)
        g, cg, tt = self._dhg[:, :, s : s + b], self._coefg[:, :, s : s + b], self._ttg
        q = self._q[: 2 * m * b].reshape(2, m, b)
        tmp = self._scratch[: 3 * m * b].reshape(3, m, b)
        for a in range(2):
            np.multiply(g[0], tt[a, s : s + b], out=q[a])
            q[a] += g[a + 1]
        np.multiply(cg[:, 0, None, :], q[0][None], out=rows)
        np.multiply(cg[:, 1, None, :], q[1][None], out=tmp)
        rows += tmp
        return rows.reshape(3 * m, b)

    def _buffer(self, out: np.ndarray | None, size: int) -> np.ndarray:
        if out is None:
            return np.empty(size, dtype=self.dtype)
        return out.reshape(-1)[:size]

    def volume_row(self) -> np.ndarray | None:
        """The volume row ``(3m,)`` at the last state (``None`` for an open surface)."""
        return None if self._jv is None else self._jv.ravel()

    def gauss_newton_matrix(self) -> np.ndarray:
        """``J^T J`` at the last state evaluated with ``rows``, double precision.

        Blocks of :attr:`BLOCK` rows (:meth:`edge_rows`, :meth:`hinge_rows`, in
        :attr:`dtype`) and one symmetric product each, accumulated in double precision;
        the volume row as an outer product.
        """
        m3, ne, nh = 3 * self.m, self._ne, self._nh
        blk = self.row_block.size // m3
        hess = np.zeros((m3, m3))
        for count, rows in ((ne, self.edge_rows), (nh, self.hinge_rows)):
            for s in range(0, count, blk):
                jt = rows(s, min(blk, count - s), self.row_block)
                hess += jt @ jt.T
        jv = self.volume_row()
        if jv is not None:
            hess += np.outer(jv, jv)
        return hess

    def dense(self) -> np.ndarray:
        """All rows of :math:`J` at the last state evaluated with ``rows``, ``(N, 3m)``."""
        m, ne, nh = self.m, self._ne, self._nh
        q, scratch = self._q, self._scratch
        self._q = np.empty(2 * m * nh, dtype=self.dtype)
        self._scratch = np.empty(3 * m * nh, dtype=self.dtype)
        try:
            parts = [self.edge_rows(0, ne).T, self.hinge_rows(0, nh).T]
        finally:
            self._q, self._scratch = q, scratch
        jv = self.volume_row()
        if jv is not None:
            parts.append(jv.reshape(1, 3 * m))
        return np.concatenate(parts).astype(np.float64)
