"""The target shape: minimiser of the weighted discrete-shells energy."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.linalg.lapack import dposv as _dposv

from fem_lb.interpolation.shells import _TWO_PI, DiscreteShells, _cross, _dot, wrap_angle

__all__ = [
    "TargetResult",
    "TargetSolver",
]


@dataclass(frozen=True)
class TargetResult:
    """Result of :meth:`TargetSolver.solve`.

    Attributes:
        t: Target coefficients, shape ``(m, 3)``.
        iterations: Number of Gauss--Newton iterations (Jacobian evaluations).
        energy: Final :math:`\\sum_i w_i E(x(t), x(e_i))` (from the combined references).
        converged: Whether a stopping criterion was met before ``max_iter``.
        curvature: The updated second-order estimate :math:`S` of a quasi-Newton solve
            (``(3m, 3m)``), ``None`` for Gauss--Newton (see :meth:`TargetSolver.solve`).
        gauss_newton: The :math:`H_0` (:math:`J^TJ`) a quasi-Newton solve used (``None``
            for Gauss--Newton).
    """

    t: np.ndarray
    iterations: int
    energy: float
    converged: bool
    curvature: np.ndarray | None = None
    gauss_newton: np.ndarray | None = None


class TargetSolver:
    r"""Solve Eq. (6), :math:`\min_t \sum_i w_i E(x(t), x(e_i))`, in the reduced shape space.

    All example-dependent data are precomputed here; :meth:`solve` combines them with one
    ``w @ table`` product and runs Levenberg--Marquardt (pure Gauss--Newton until a step fails;
    Marquardt scaling, Nielsen's damping update) on the ``3m`` unknowns with the analytic
    Jacobian.  The cost of an iteration does not depend on the number of examples.

    Hot path (per iteration, ``N = E + H + 1`` residuals, all index arrays precomputed).
    Only the geometric factors change between iterations; everything that involves the basis
    :math:`R = \varphi\,\mathrm{diag}(1/\lambda)` alone is precomputed (in the Jacobian
    precision, contiguous): :math:`R_{e_1} - R_{e_0}` per edge, :math:`R_{v_a} - R_{v_0}`
    per hinge, :math:`R_{t_0} + R_{t_1} + R_{t_2}` per triangle and the edge Kronecker factor
    below.  Per iteration: one ``(3, m) @ (m, n)`` product for :math:`x(t)`, one ``np.take``
    gather, face normals (the hinge normals are gathered from them, in one ``take``),
    then

    * :math:`J^T J`, edges: an edge row is :math:`s_e \otimes (R_{e_1} - R_{e_0})` with
      :math:`s_e = \sqrt{A_e}\,u_e`, so :math:`J_E^TJ_E = \sum_e (s_es_e^T) \otimes
      (dr_e dr_e^T)` is one thin ``(6, E) @ (E, m(m+1)/2)`` product with the constant
      upper triangles of :math:`dr_e dr_e^T` (no edge rows are formed; used while that
      factor fits in 64 MB, else the rows are formed transposed, block by block);
    * :math:`J^T J`, hinges: the rows as batched ``(b, 3, 3) @ (b, 3, m)`` matmuls with the
      constant :math:`R_{v_a} - R_{v_0}` and symmetric (``syrk``) products, accumulated over
      blocks of 2048 rows that stay in cache (:math:`J` is never stored); the volume row as
      one ``(3, T) @ (T, m)`` product;
    * the gradient :math:`J^T r` in double precision: the row coefficients times :math:`r`
      through a fixed sparse scatter :math:`P` to the vertices, then :math:`R^T`
      (:math:`R^T P` as one dense matrix for small meshes).

    The :math:`J^T J` products (:math:`\approx 27 m^2 n` flops) dominate for large meshes;
    the quasi-Newton mode of :meth:`solve` evaluates :math:`J^T J` once per solve (or never,
    given one).  These BLAS products are small: on oversubscribed cores (MPI ranks = cores,
    other jobs) a multithreaded OpenBLAS spin-waits and slows them by up to 10x -- run with
    ``OPENBLAS_NUM_THREADS=1`` (``import fem_lb`` sets it by default) there.

    Args:
        x_rest: Object rest positions ``(n, 3)``.
        triangles: Object surface triangles ``(t, 3)`` (consistently oriented).
        lam: Eigenvalues ``(m,)``, ascending, non-zero.
        phi: :math:`M`-orthonormal eigenfunctions ``(n, m)``.
        c_rest: Rest coefficients ``(m, 3)`` (``project(x_rest, phi, lam, M)``).
        examples: Example coefficients ``(k, m, 3)``, registered to the object's basis.
        k_stretch: Stretching weight :math:`k_s`.
        k_bend: Bending weight :math:`k_b`.
        k_volume: Volume weight :math:`k_v` (closed surfaces only).
        tol: Relative tolerance on the step (:math:`\|\delta\| \le tol\,\|t\|`) and on the
            energy decrease of the last step (:math:`f_{old} - f_{new} \le tol\, f_{old}`).
            Gauss--Newton converges linearly here (large residuals; the energy error shrinks
            about 4x per iteration on the bars); the default ``1e-4`` leaves the energy within
            about ``1e-5`` (relative) of the minimum on the bars of the benchmark.
        max_iter: Maximum number of Gauss--Newton iterations (Jacobian evaluations; rejected
            damped trial steps cost one residual evaluation each and are not counted).
        jacobian_dtype: Precision of the stored Jacobian, which is used only to accumulate the
            Gauss--Newton matrix :math:`J^T J` (``float32`` halves the dominant cost; the
            residuals, the gradient :math:`J^T r`, the energy and hence the converged
            solution stay double precision -- :math:`J^T J` only steers the step and is well
            conditioned here, :math:`\kappa \approx 10^2`).  ``float64`` gives the exact
            Gauss--Newton matrix.
    """

    _BLOCK = 2048  # rows of J per block of the J^T J accumulation
    _DENSE_GRADIENT = 400_000  # largest (E + 3H) m of the dense gradient matrix
    _KRON_BYTES = 64 << 20  # largest constant edge factor of the Kronecker J^T J

    def __init__(
        self,
        x_rest: np.ndarray,
        triangles: np.ndarray,
        lam: np.ndarray,
        phi: np.ndarray,
        c_rest: np.ndarray,
        examples: np.ndarray,
        *,
        k_stretch: float = 1.0,
        k_bend: float = 1.0,
        k_volume: float = 1.0,
        tol: float = 1e-4,
        max_iter: int = 50,
        jacobian_dtype: type = np.float32,
    ) -> None:
        x_rest = np.asarray(x_rest, dtype=float)
        lam = np.asarray(lam, dtype=float)
        phi = np.asarray(phi, dtype=float)
        c_rest = np.asarray(c_rest, dtype=float)
        examples = np.asarray(examples, dtype=float)
        if phi.ndim != 2:
            raise ValueError("phi must have shape (n, m)")
        n, m = phi.shape
        if x_rest.shape != (n, 3) or lam.shape != (m,) or c_rest.shape != (m, 3):
            raise ValueError("inconsistent shapes of x_rest, lam, phi, c_rest")
        if examples.ndim != 3 or examples.shape[1:] != (m, 3) or examples.shape[0] == 0:
            raise ValueError(f"examples must have shape (k, {m}, 3) with k > 0")
        if np.any(lam == 0.0):
            raise ValueError("eigenvalues must be non-zero (drop the constant mode)")
        sh = DiscreteShells(triangles, n, k_stretch=k_stretch, k_bend=k_bend, k_volume=k_volume)
        self.shells = sh
        self.tol = float(tol)
        self.max_iter = int(max_iter)
        self.examples = examples
        self.x_rest = x_rest
        self.c_rest = c_rest
        self.m = m
        ne, nh = sh.n_edges, sh.n_hinges
        self._ne, self._nh = ne, nh
        self._closed = sh.closed
        self._nres = ne + nh + (1 if sh.closed else 0)

        # Constant reduced-space data: x(t) = x0 + R t, stored SoA as X = X0 + t^T R^T.
        r_mat = phi / lam
        self._rt = np.ascontiguousarray(r_mat.T)
        self._x0 = np.ascontiguousarray((x_rest - r_mat @ c_rest).T)
        e0, e1 = (np.ascontiguousarray(c) for c in sh.edges.T)
        h = sh.hinges
        tri = sh.triangles
        self._e0, self._e1 = e0, e1
        self._hf1, self._hf2 = (np.ascontiguousarray(c) for c in sh.hinge_faces.T)
        self._nt = tri.shape[0]
        self._gather = np.concatenate([e0, e1, tri[:, 0], tri[:, 1], tri[:, 2], h[:, 3]])
        # Edges (x0,x2), (x1,x2), (x0,x3), (x1,x3) of every hinge: t1, t2 from edge lengths.
        self._e02 = sh.edge_index(h[:, 0], h[:, 2])
        self._e12 = sh.edge_index(h[:, 1], h[:, 2])
        self._e03 = sh.edge_index(h[:, 0], h[:, 3])
        self._e13 = sh.edge_index(h[:, 1], h[:, 3])
        self._e_t = np.concatenate([self._e12, self._e02, self._e13, self._e03])
        self._hf12 = np.concatenate([self._hf1, self._hf2])
        # Constant Jacobian factors, stored in the Jacobian precision: the edge differences
        # R_{e1} - R_{e0} (transposed, (m, E)), the hinge differences R_{v_a} - R_{v_0},
        # a = 1, 2, 3 ((H, 3, m), for the batched matmul) and, for the volume row,
        # R_{t0} + R_{t1} + R_{t2} ((T, m)).  Only the geometric factors change per iteration.
        gd = np.dtype(jacobian_dtype)
        if gd not in (np.dtype(np.float32), np.dtype(np.float64)):
            raise ValueError("jacobian_dtype must be float32 or float64")
        self.jacobian_dtype = gd
        r0 = r_mat[h[:, 0]]
        self._drg = np.ascontiguousarray((r_mat[e1] - r_mat[e0]).T, dtype=gd)  # (m, E)
        dh = np.stack([r_mat[h[:, 1]] - r0, r_mat[h[:, 2]] - r0, r_mat[h[:, 3]] - r0], axis=1)
        self._dhg = np.ascontiguousarray(dh, dtype=gd)  # (H, 3, m)
        del dh, r0
        # Gradient J^T r = R^T (P c): P (n, E + 3H) scatters the per-row coefficients c (edge:
        # +-sqrt(A) r u at e1/e0; hinge: coef[a] r at v_a and -coef[a] r at v_0) to the
        # vertices, so the gradient is computed in double precision at O(E + H + n m) cost.
        ar_e, ar_h = np.arange(ne), ne + np.arange(3 * nh)
        self._scatter = sp.csr_matrix(
            (
                np.concatenate([np.ones(ne), -np.ones(ne), np.ones(3 * nh), -np.ones(3 * nh)]),
                (
                    np.concatenate([e1, e0, h[:, 1], h[:, 2], h[:, 3], np.tile(h[:, 0], 3)]),
                    np.concatenate([ar_e, ar_e, ar_h, ar_h]),
                ),
            ),
            shape=(n, ne + 3 * nh),
        )
        self._scatter.sort_indices()
        self._gx = np.empty((3, n))
        # Small meshes: the scatter and R^T folded into one dense (E + 3H, m) matrix (one
        # BLAS product instead of three sparse ones; for large meshes the sparse form reads
        # less memory).
        self._dall = None
        if (ne + 3 * nh) * m <= self._DENSE_GRADIENT:
            self._dall = np.ascontiguousarray(self._scatter.T @ r_mat)
        # Row coefficients times r (SoA): [edges | a=1 | a=2 | a=3] for each component d.
        self._cvals = np.empty((3, ne + 3 * nh))
        if sh.closed:
            self._rsum = r_mat[tri[:, 0]] + r_mat[tri[:, 1]] + r_mat[tri[:, 2]]  # (T, m)
        # J (column index d*m + i) is only needed for J^T J, which is accumulated block by block
        # (``_BLOCK`` rows, so that a block stays in cache; J is never stored), one symmetric
        # product per block: edge rows are formed transposed ("d-major", contiguous along the
        # edges: long vectorised loops), hinge rows "h-major" by a batched matmul.
        blk = self._BLOCK
        self._je_blk = np.empty((3, m, min(blk, ne)), dtype=gd)
        self._jh_blk = np.empty((max(min(blk, nh), 1), 3, m), dtype=gd)
        # Edge part of J^T J by its Kronecker structure: the edge rows are s_e (x) dr_e
        # (s_e = sqrt(A_e) u_e, dr_e = R_{e1} - R_{e0}), so J_E^T J_E = sum_e (s_e s_e^T) (x)
        # (dr_e dr_e^T) = unpack(S P) with the constant P[e] = upper triangle of dr_e dr_e^T
        # ((E, m(m+1)/2)) and S[e] = upper triangle of s_e s_e^T ((6, E)): one thin product,
        # no edge rows formed.  Used while P fits in ``_KRON_BYTES``.
        self._kron = None
        iu, ju = np.triu_indices(m)
        if ne * iu.size * gd.itemsize <= self._KRON_BYTES:
            drg = self._drg  # (m, E)
            self._kron = np.ascontiguousarray((drg[iu] * drg[ju]).T)  # (E, p)
            pair = np.zeros((3, 3), dtype=np.intp)
            pair[np.triu_indices(3)] = np.arange(6)
            pair = np.maximum(pair, pair.T)
            tri = np.zeros((m, m), dtype=np.intp)
            tri[iu, ju] = np.arange(iu.size)
            tri = np.maximum(tri, tri.T)
            self._kron_index = (pair[:, None, :, None] * iu.size + tri[None, :, None, :]).reshape(
                3 * m, 3 * m
            )
            self._kron_d = np.triu_indices(3)
        self._coef = np.empty((3, 3, nh))  # [d, a, h]: sqrt(B_h) d theta_h / d x_{v_a}
        self._jv = None

        # Per-example references (computed once), angles lifted to the rest angles' branch.
        theta_rest = self._geometry(self._xs(c_rest))[5]
        k = examples.shape[0]
        lbar, abar, vbar = np.empty((k, ne)), np.empty((k, nh)), np.zeros(k)
        wl, wa, wv = np.empty((k, ne)), np.empty((k, nh)), np.zeros(k)
        for i in range(k):
            d, ll, ln, nf, _, theta, vol = self._geometry(self._xs(examples[i]))
            nfn = np.sqrt(_dot(nf, nf))  # twice the triangle areas
            lbar[i] = ln
            abar[i] = theta_rest + wrap_angle(theta - theta_rest)
            wl[i] = sh.k_stretch / ll
            wa[i] = 6.0 * sh.k_bend * ll[:nh] / (nfn[self._hf1] + nfn[self._hf2])
            if sh.closed:
                vbar[i], wv[i] = vol, sh.k_volume / vol**2
        self._lbar, self._abar, self._vbar = lbar, abar, vbar
        self._wl, self._wa, self._wv = wl, wa, wv
        # One table [a, a l, a l^2, b, b th, b th^2, c, c V, c V^2]: combined by one w @ table.
        self._table = np.concatenate(
            [wl, wl * lbar, wl * lbar**2, wa, wa * abar, wa * abar**2]
            + [(wv * vbar**p)[:, None] for p in range(3)],
            axis=1,
        )

    @property
    def n_examples(self) -> int:
        """Number of examples ``k``."""
        return self.examples.shape[0]

    # ---- public helpers ------------------------------------------------------------------------

    def linear_interpolation(self, w: np.ndarray) -> np.ndarray:
        r"""Linear interpolation :math:`\sum_i w_i e_i` of the example coefficients.

        Args:
            w: Weights ``(k,)``.

        Returns:
            Coefficients ``(m, 3)``.
        """
        return np.tensordot(self._check_w(w), self.examples, axes=1)

    def positions(self, t: np.ndarray) -> np.ndarray:
        """Reconstructed positions :math:`x(t)` (Eq. 9), shape ``(n, 3)``."""
        return self._xs(np.asarray(t, dtype=float)).T.copy()

    def energy(self, t: np.ndarray, w: np.ndarray) -> float:
        r"""Weighted energy :math:`\sum_i w_i E(x(t), x(e_i))`, evaluated example by example.

        (Reference evaluation with per-example angle wrapping; :meth:`solve` reports the same
        quantity through the combined references.)

        Args:
            t: Coefficients ``(m, 3)``.
            w: Weights ``(k,)``.

        Returns:
            The weighted energy.
        """
        w = self._check_w(w)
        idx = np.flatnonzero(w)
        _, _, ln, _, _, theta, vol = self._geometry(self._xs(np.asarray(t, dtype=float)))
        dl = ln[None, :] - self._lbar[idx]
        da = wrap_angle(theta[None, :] - self._abar[idx])
        per = np.einsum("ij,ij->i", self._wl[idx], dl * dl)
        per += np.einsum("ij,ij->i", self._wa[idx], da * da)
        if self._closed:
            per += self._wv[idx] * (vol - self._vbar[idx]) ** 2
        return float(w[idx] @ per)

    def combined_reference(self, w: np.ndarray) -> tuple:
        r"""Combined weights and references for weights ``w`` -- one ``w @ table`` product.

        Args:
            w: Weights ``(k,)``, non-negative with positive sum.

        Returns:
            ``(A, lstar, B, thetastar, C, Vstar, const)``: :math:`A_e = \sum_i w_i a_{ie}`
            ``(E,)``, :math:`\bar l^\star` ``(E,)``, :math:`B` and :math:`\bar\theta^\star`
            ``(H,)``, :math:`C`, :math:`\bar V^\star` (floats) and the constant with
            :math:`\sum_i w_i E_i = \|r\|^2 + const`.
        """
        row = self._check_w(w) @ self._table
        ne, nh = self._ne, self._nh
        a, al, al2 = row[:ne], row[ne : 2 * ne], row[2 * ne : 3 * ne]
        o = 3 * ne
        b, bt, bt2 = row[o : o + nh], row[o + nh : o + 2 * nh], row[o + 2 * nh : o + 3 * nh]
        c, cv, cv2 = (float(v) for v in row[-3:])
        lstar = al / a
        astar = bt / b
        const = float(al2.sum() - al @ lstar + bt2.sum() - bt @ astar)
        vstar = 0.0
        if c > 0.0:
            vstar = cv / c
            const += cv2 - cv * vstar
        return a, lstar, b, astar, c, vstar, const

    def residual_jacobian(self, t: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Residual vector and its analytic Jacobian w.r.t. ``t`` (tests and diagnostics).

        Args:
            t: Coefficients ``(m, 3)``.
            w: Weights ``(k,)``.

        Returns:
            ``(r, J)``, ``r`` of shape ``(N,)`` and ``J`` of shape ``(N, m, 3)``,
            ``N = E + H (+ 1 if closed)``.
        """
        self._setup(w)
        r, geo = self._residual(np.asarray(t, dtype=float))
        self._jacobian(geo, r)
        m, ne, nh = self.m, self._ne, self._nh
        gd = self.jacobian_dtype
        parts = [
            self._edge_rows(0, ne, np.empty((3, m, ne), dtype=gd)).T,
            self._hinge_rows(0, nh, np.empty((nh, 3, m), dtype=gd)),
        ]
        if self._jv is not None:
            parts.append(self._jv.reshape(1, 3 * m))
        jac = np.concatenate(parts).astype(np.float64)
        return r, jac.reshape(-1, 3, m).transpose(0, 2, 1).copy()

    # ---- internals ---------------------------------------------------------------------------

    def _check_w(self, w: np.ndarray) -> np.ndarray:
        w = np.asarray(w, dtype=float)
        if w.shape != (self.n_examples,):
            raise ValueError(f"w must have shape ({self.n_examples},)")
        if np.any(w < 0.0) or not w.sum() > 0.0:
            raise ValueError("weights must be non-negative with positive sum")
        return w

    def _setup(self, w: np.ndarray) -> float:
        a, lstar, b, astar, c, vstar, const = self.combined_reference(w)
        self._sa, self._lstar = np.sqrt(a), lstar
        self._sb, self._astar = np.sqrt(b), astar
        self._sc, self._vstar = np.sqrt(c), vstar
        return const

    def _xs(self, t: np.ndarray) -> np.ndarray:
        return self._x0 + t.T @ self._rt  # (3, n)

    def _geometry(self, xs: np.ndarray) -> tuple:
        """Edge vectors/lengths, face normals, hinge normals, dihedral angles, volume (SoA)."""
        ne, nh, nt = self._ne, self._nh, self._nt
        g = np.take(xs, self._gather, axis=1)  # one gather: [e0 | e1 | t0 | t1 | t2 | h3]
        xe0 = g[:, :ne]
        d = g[:, ne : 2 * ne] - xe0
        ll = _dot(d, d)
        ln = np.sqrt(ll)
        o = 2 * ne
        p0 = g[:, o : o + nt]
        u = g[:, o + nt : o + 2 * nt] - p0
        v = g[:, o + 2 * nt : o + 3 * nt] - p0
        nf = _cross(u, v)  # (3, T), twice the area times the unit normal
        n12 = np.take(nf, self._hf12, axis=1)  # [n1 | n2]: n1 = e x (x2 - x0), n2 = (x3 - x0) x e
        n1, n2 = n12[:, :nh], n12[:, nh:]
        b = g[:, o + 3 * nt :] - xe0[:, :nh]
        # e_hat . (n1 x n2) = -|e| (n1 . (x3 - x0))
        theta = np.arctan2(-ln[:nh] * _dot(n1, b), _dot(n1, n2))
        vol = float(_dot(p0, nf).sum()) / 6.0 if self._closed else 0.0
        return d, ll, ln, nf, n12, theta, vol

    def _residual(self, t: np.ndarray) -> tuple[np.ndarray, tuple]:
        ne, nh = self._ne, self._nh
        geo = self._geometry(self._xs(t))
        ln, theta, vol = geo[2], geo[5], geo[6]
        r = np.empty(self._nres)
        re = r[:ne]
        np.subtract(ln, self._lstar, out=re)
        re *= self._sa
        rh = r[ne : ne + nh]
        np.subtract(theta, self._astar, out=rh)
        rh -= _TWO_PI * np.ceil((rh - np.pi) / _TWO_PI)  # wrap into (-pi, pi]
        rh *= self._sb
        if self._closed:
            r[-1] = self._sc * (vol - self._vstar)
        return r, geo

    def _jacobian(self, geo: tuple, r: np.ndarray, rows: bool = True) -> np.ndarray:
        """Fill the Jacobian factors at the state ``geo``; return the gradient ``J^T r``.

        The gradient is computed in double precision from the factored rows (coefficients
        scattered to the vertices, then multiplied by :math:`R^T`), independently of
        ``jacobian_dtype``; it is returned flattened in the column order ``d*m + i``.
        """
        d, ll, ln, nf, n12, _, _ = geo
        ne, nh = self._ne, self._nh
        gd = self.jacobian_dtype
        # Edge rows: sqrt(A_e) u_e[d] (R_{e1} - R_{e0})[i].
        su = d * (self._sa / ln)  # (3, E)
        if rows:
            self._sug = su.astype(gd)
        # Hinge rows: J[h, d, :] = sum_a coef[d, a, h] (R_{v_a} - R_{v_0}), a = 1, 2, 3, with
        # d theta/d x2 = -|e| n1/|n1|^2, d theta/d x3 = -|e| n2/|n2|^2 and
        # d theta/d x1 = -t1 d theta/d x2 - t2 d theta/d x3 (rotation invariance; t1, t2 are
        # the edge parameters of the projections of x2, x3, computed from edge lengths).
        nn = _dot(nf, nf)
        llh = ll[:nh]
        s = -self._sb * ln[:nh]
        coef = self._coef
        # d theta/d x2, d theta/d x3: (3, 2, H) = n_{1,2} * s / |n_{1,2}|^2
        np.multiply(n12.reshape(3, 2, nh), s / np.take(nn, self._hf12).reshape(2, nh),
                    out=coef[:, 1:])  # fmt: skip
        # -t1, -t2 from the edge lengths: (|x2 - x1|^2 - |x2 - x0|^2 - |e|^2) / (2 |e|^2), ...
        lq = np.take(ll, self._e_t).reshape(2, 2, nh)
        tt = lq[:, 0] - lq[:, 1]
        tt -= llh
        tt *= 0.5 / llh
        np.einsum("dah,ah->dh", coef[:, 1:], tt, out=coef[:, 0])
        if rows:
            self._coefg = np.ascontiguousarray(coef.transpose(2, 0, 1), dtype=gd)  # (H, 3, 3)
        # Gradient (double precision): row coefficients times r, times the differences.
        cv = self._cvals  # (3, E + 3H)
        np.multiply(su, r[:ne], out=cv[:, :ne])
        np.multiply(coef, r[ne : ne + nh], out=cv[:, ne:].reshape(3, 3, nh))
        if self._dall is not None:  # small meshes: one dense product (K, m)
            grad = cv @ self._dall
        else:
            gx, scatter = self._gx, self._scatter
            for c in range(3):
                gx[c] = scatter @ cv[c]
            grad = gx @ self._rt.T  # (3, m)
        # Volume row: dV/dx_i = sum_{T ni i} N_T / 6.
        self._jv = None
        if self._closed:
            self._jv = (self._sc / 6.0) * (nf @ self._rsum)  # (3, m)
            grad += r[-1] * self._jv
        return grad.ravel()

    def _edge_rows(self, s: int, b: int, out: np.ndarray) -> np.ndarray:
        """Edge rows ``s:s+b`` of J, transposed: ``(3m, b)`` (``out``: a ``(3, m, b)`` buffer)."""
        np.multiply(self._sug[:, None, s : s + b], self._drg[None, :, s : s + b], out=out)
        return out.reshape(3 * self.m, b)

    def _hinge_rows(self, s: int, b: int, out: np.ndarray) -> np.ndarray:
        """Hinge rows ``s:s+b`` of J: ``(b, 3m)`` (``out`` is a ``(b, 3, m)`` buffer)."""
        np.matmul(self._coefg[s : s + b], self._dhg[s : s + b], out=out)
        return out.reshape(b, 3 * self.m)

    def _gauss_newton_matrix(self) -> np.ndarray:
        """``J^T J`` (double precision result), accumulated with symmetric products per block."""
        m3, ne, nh, blk = 3 * self.m, self._ne, self._nh, self._BLOCK
        if self._kron is not None:
            su = self._sug  # (3, E)
            da, db = self._kron_d
            hess = (su[da] * su[db] @ self._kron).ravel()[self._kron_index].astype(np.float64)
        else:
            hess = np.zeros((m3, m3))
            for s in range(0, ne, blk):
                b = min(blk, ne - s)
                je = self._edge_rows(s, b, self._je_blk[:, :, :b])
                hess += je @ je.T
        for s in range(0, nh, blk):
            b = min(blk, nh - s)
            jh = self._hinge_rows(s, b, self._jh_blk[:b])
            hess += jh.T @ jh
        if self._jv is not None:
            jv = self._jv.ravel()
            hess += np.outer(jv, jv)
        return hess

    # ---- solve -------------------------------------------------------------------------------

    def solve(
        self,
        w: np.ndarray,
        c_init: np.ndarray,
        *,
        curvature: np.ndarray | None = None,
        gauss_newton: np.ndarray | None = None,
    ) -> TargetResult:
        r"""Find the target configuration for weights ``w`` starting from ``c_init``.

        Levenberg--Marquardt: starts as pure Gauss--Newton; a step that increases the energy
        is rejected and the damping (Marquardt scaling by ``diag(J^T J)``) raised.  Stops when
        the relative step or the relative energy decrease falls below ``tol`` or the residual
        vanishes (round-off level).

        Structured quasi-Newton (``curvature`` given).  The residual at the minimum is not
        small here (the examples disagree), so Gauss--Newton converges only linearly (energy
        error reduced about 4x per iteration on the bars).  With ``curvature`` the model
        matrix is :math:`H_0 + S`: :math:`H_0 = J^TJ` evaluated once, at the first iteration
        (or ``gauss_newton``, e.g. the previous time step's, which skips it), and :math:`S`
        estimated from the iterates by the secant update of Dennis, Gay and Welsch (NL2SOL,
        with their sizing factor; :math:`y^\# = J_+^Tr_+ - J^Tr - H_0 s`), so that it
        absorbs both the second-order term :math:`\sum_j r_j \nabla^2 r_j` and the change of
        :math:`J^TJ`; it starts from ``curvature`` (e.g. the previous time step's
        :attr:`TargetResult.curvature`, or zeros) and is returned updated.  Later iterations
        then cost a gradient and a residual only.  Where :math:`H_0 + S` is not positive
        definite the step falls back to :math:`H_0`.  The fixed point (zero gradient,
        computed in double precision) is the same; only the path to it changes.

        Args:
            w: Weights ``(k,)`` (e.g. from the QP (7)); non-negative, positive sum.
            c_init: Initial coefficients ``(m, 3)``, usually the current configuration; or
                ``(j, m, 3)`` candidates (e.g. a warm start and the current configuration),
                of which the one with the lowest energy is used (one residual each).
            curvature: ``None`` (Gauss--Newton) or a ``(3m, 3m)`` start for :math:`S` (in
                the column order ``d*m + i`` of the Jacobian).
            gauss_newton: With ``curvature``: a ``(3m, 3m)`` :math:`H_0` to use instead of
                evaluating :math:`J^TJ` (``None``: evaluated at the first iteration).

        Returns:
            The :class:`TargetResult`.
        """
        const = self._setup(w)
        m3 = 3 * self.m
        tol = self.tol
        cand = np.asarray(c_init, dtype=float)
        if cand.shape == (self.m, 3):
            cand = cand[None]
        if cand.ndim != 3 or cand.shape[1:] != (self.m, 3) or cand.shape[0] == 0:
            raise ValueError(f"c_init must have shape ({self.m}, 3) or (j, {self.m}, 3)")
        t = r = geo = None
        f = np.inf
        for c0 in cand:
            r0, g0 = self._residual(c0)
            f0 = float(r0 @ r0)
            if f0 < f or t is None:
                t, r, geo, f = c0.copy(), r0, g0, f0
        secant = curvature is not None
        hess = None
        if secant:
            smat = np.array(curvature, dtype=float)
            if smat.shape != (m3, m3):
                raise ValueError(f"curvature must have shape ({m3}, {m3})")
            if gauss_newton is not None:
                hess = np.asarray(gauss_newton, dtype=float)
                if hess.shape != (m3, m3):
                    raise ValueError(f"gauss_newton must have shape ({m3}, {m3})")
        tiny = 1e-28 * self._nres
        it = 0  # Gauss--Newton iterations = Jacobian evaluations
        rejected = 0  # consecutive rejected (damped) trial steps
        converged = f <= tiny
        mu, nu = 0.0, 2.0
        need_jac = True
        g_old = step = None
        diag = None
        stale = fresh = False
        while not converged:
            if need_jac:
                if it == self.max_iter:
                    break
                it += 1
                fresh = hess is None or not secant or stale
                stale = False
                grad = self._jacobian(geo, r, rows=fresh)
                if fresh:
                    hess = self._gauss_newton_matrix()
                if diag is None or fresh:
                    diag = np.diag(hess).copy()
                    np.maximum(diag, 1e-12 * diag.max(), out=diag)
                need_jac = False
                model = hess
                if secant:
                    if g_old is not None:
                        _secant_update(smat, step, grad - g_old, hess @ step)
                    model = hess + smat
            lhs = model
            if mu > 0.0:
                lhs = model.copy()
                lhs.flat[:: m3 + 1] += mu * diag
            delta, info = _spd_solve(lhs, -grad)
            if info != 0 and secant:  # J^T J + S not positive definite: Gauss--Newton step
                model = lhs = hess
                if mu > 0.0:
                    lhs = hess.copy()
                    lhs.flat[:: m3 + 1] += mu * diag
                delta, info = _spd_solve(lhs, -grad)
            if info != 0:
                delta = np.linalg.solve(lhs, -grad)
            small_step = float(np.linalg.norm(delta)) <= tol * (float(np.linalg.norm(t)) + tol)
            t_new = t + delta.reshape(3, self.m).T
            r_new, geo_new = self._residual(t_new)
            f_new = float(r_new @ r_new)
            if f_new <= f:
                pred = -(2.0 * float(grad @ delta) + float(delta @ (model @ delta)))
                rho = (f - f_new) / pred if pred > 0.0 else 1.0
                rel = (f - f_new) / f
                # With a quasi-Newton model a small decrease means convergence only where the
                # model predicted it (a stale H_0 can make a poor step far from the minimum).
                settled = rel <= tol and (not secant or pred <= 4.0 * tol * f)
                t, r, geo, f = t_new, r_new, geo_new, f_new
                if small_step or settled or f <= tiny:
                    converged = True
                    break
                mu *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
                nu = 2.0
                rejected = 0
                need_jac = True
                g_old, step = grad, delta
                stale = secant and not fresh and rho < 0.25  # re-evaluate H_0 next
            else:
                rejected += 1
                if small_step:  # no further progress possible at round-off level
                    converged = True
                    break
                if rejected > 60:
                    break
                if secant and not fresh:  # a poor model: re-evaluate H_0 here first
                    stale = need_jac = True
                    g_old = None
                    continue
                mu = max(mu * nu, 1e-4)
                nu *= 2.0
        return TargetResult(
            t, it, max(f + const, 0.0), converged, smat if secant else None,
            hess if secant else None,
        )  # fmt: skip


def _spd_solve(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, int]:
    """Cholesky solve (LAPACK ``dposv``); ``info != 0`` when ``a`` is not positive definite."""
    _, x, info = _dposv(a, b)
    return x, int(info)


def _secant_update(smat: np.ndarray, s: np.ndarray, y: np.ndarray, hs: np.ndarray) -> None:
    r"""Dennis--Gay--Welsch update of :math:`S` in place (NL2SOL).

    With the step :math:`s`, :math:`y = \nabla\phi_+ - \nabla\phi` (:math:`\phi = \tfrac12
    |r|^2`) and :math:`y^\# = y - J_+^TJ_+ s`: :math:`S \leftarrow \tau S`,
    :math:`\tau = \min(1, |s^Ty^\#| / |s^TSs|)`, then the symmetric rank-two update that
    makes :math:`(S s = y^\#)` hold, weighted by :math:`y` (skipped unless :math:`y^Ts > 0`).
    """
    ys = float(y @ s)
    if not ys > 0.0:
        return
    ysh = y - hs
    ss = smat @ s
    sss = float(s @ ss)
    if sss != 0.0:
        tau = min(1.0, abs(float(s @ ysh)) / abs(sss))
        smat *= tau
        ss *= tau
    z = ysh - ss
    smat += (np.outer(z, y) + np.outer(y, z)) / ys - (float(z @ s) / ys**2) * np.outer(y, y)
