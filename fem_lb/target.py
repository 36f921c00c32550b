r"""Target configuration in the reduced Laplace--Beltrami shape space (paper Sections 5--6).

Shape space (Sections 5.2, 5.3, Eq. 9)
--------------------------------------
With the object's leading non-constant eigenpairs :math:`(\lambda_i, \varphi_i)`,
:math:`\varphi^T M \varphi = I` in the *consistent* mass matrix :math:`M`, a vertex field
:math:`x \in \mathbb{R}^{n\times 3}` is projected to the :math:`m \times 3` coefficient matrix

.. math:: c_{id} = \lambda_i \langle x_d, \varphi_i \rangle_M \qquad (:func:`project`)

and a coefficient matrix :math:`t` is reconstructed on the object's mesh with Eq. (9),

.. math:: x(t) = x_{rest} + R\,(t - c_{rest}), \qquad R = \varphi\,\mathrm{diag}(1/\lambda)
          \qquad (:func:`reconstruct`).

Target configuration (Eq. 6)
----------------------------
Given :math:`k` examples :math:`e_i` (coefficient matrices) and weights :math:`w`, the target
:math:`t^\star = \arg\min_t \sum_i w_i E(x(t), x(e_i))` is found with the discrete-shells
energy :math:`E` of Froehlich & Botsch 2011 (:class:`DiscreteShells`).  All three terms are of
the form :math:`\sum_j a_{ij}(q_j(x) - \bar q_{ij})^2` (edge lengths, dihedral angles, volume),
and

.. math:: \sum_i w_i a_{ij} (q_j - \bar q_{ij})^2 = A_j (q_j - \bar q^\star_j)^2 + \mathrm{const},
          \qquad A_j = \sum_i w_i a_{ij}, \quad
          \bar q^\star_j = \frac{\sum_i w_i a_{ij} \bar q_{ij}}{A_j},

so :class:`TargetSolver` stores, per example, :math:`a_{ij}`, :math:`a_{ij}\bar q_{ij}` and
:math:`a_{ij}\bar q_{ij}^2` (the latter only for the constant, i.e. the reported energy) in one
``(k, 3E + 3H + 3)`` table -- computed once, as they only depend on the fixed reconstructions
:math:`x(e_i)` -- and each solve combines them with **one** ``w @ table`` product.
The Gauss--Newton / Levenberg--Marquardt iterations then work on a single least-squares
problem whose size is independent of :math:`k`: the residual vector
:math:`r = [\sqrt{A}(l - \bar l^\star);\ \sqrt{B}(\theta - \bar\theta^\star);\
\sqrt{C}(V - \bar V^\star)]` and its analytic Jacobian :math:`\partial r/\partial t =
\partial r/\partial x \cdot R` (``3m`` columns), :math:`J^T J` and :math:`J^T r` are assembled
directly in the reduced space.  The paper (Section 6) calls the objective "quadratic" and solves
"a simple linear system" with CG; it is a non-linear least-squares problem, and one such linear
system is one Gauss--Newton step, which is what is iterated here.

Angles.  Dihedral angles are signed, computed with ``atan2`` (robust near :math:`0` and
:math:`\pm\pi`).  Example angles are lifted to the branch closest to the object's rest angles
before they are averaged, and every angle difference is wrapped into :math:`(-\pi, \pi]`.

Relation to the joint problem (8)
---------------------------------
Problem (8) minimises :math:`\sum_i w_i E(t, e_i)` over :math:`(t, w)` subject to the
constraints of the weights QP (7).  With :math:`Q(w) = \tfrac12\|\sum_i w_i e_i - c\|_F^2`,
:math:`\partial Q/\partial w_j = (\sum_i w_i e_i - c) \cdot e_j` (Frobenius product), so the
equality constraints of (8) are exactly :math:`\nabla_w Q = 0`, the stationarity condition of
(7); the KKT stationarity of (7) in full reads
:math:`(\sum_i w_i e_i - c)\cdot e_j + \nu - \mu_j + \eta_j = 0` with the multipliers
:math:`\nu` of :math:`\sum_i w_i = 1` and :math:`\mu_j, \eta_j \ge 0` of :math:`0 \le w_j \le 1`
(complementary), which reduces to the constraint of (8) when they vanish; read with them, the
constraints of (8) are the KKT system of (7).  (7) is a convex QP, so its KKT points are exactly
its minimisers -- unique when the examples are linearly independent (positive definite Gram
matrix :math:`e_i \cdot e_j`).  These constraints involve :math:`w` only, so the feasible
:math:`w` of (8) is the QP minimiser whatever :math:`t` is, and (8) decouples exactly into a
block-coordinate sequence: solve (7) for :math:`w` (:mod:`fem_lb.weights`), then (6) for
:math:`t` with :math:`w` fixed (this module).  Only for a singular Gram matrix (e.g. duplicated
examples) would (8) choose among several QP minimisers by energy; the decoupled scheme takes the
QP solver's choice (the same target when the ambiguous examples coincide).

Energy weights (FB11, scale invariant)
--------------------------------------
For a reference shape :math:`\bar x` (edge lengths :math:`\bar l_e`, dihedral angles
:math:`\bar\theta_e`, triangle areas, enclosed volume :math:`\bar V`):

.. math:: E(x, \bar x) = k_s \sum_e \frac{(l_e - \bar l_e)^2}{\bar l_e^2}
          + k_b \sum_{e\ \mathrm{interior}} \frac{\bar l_e^2}{\bar A_e}
            \,\mathrm{wrap}(\theta_e - \bar\theta_e)^2
          + k_v \frac{(V - \bar V)^2}{\bar V^2},
          \qquad \bar A_e = \tfrac13 (\bar A_{e,1} + \bar A_{e,2}),

i.e. stretching weight :math:`a_e = 1/\bar l_e^2` (relative strain, FB11), bending weight
:math:`b_e = 3\bar l_e^2/(\bar A_1 + \bar A_2)` (the Grinspun et al. 2003 / FB11 "edge length
over dual height" weight: :math:`\bar l_e^2/\bar A_e \approx \bar l_e / \bar h_e`, so the bending
sum approximates :math:`\int (H - \bar H)^2\,dA`) and volume weight :math:`c = 1/\bar V^2` (closed
surfaces only; skipped for open ones).  Every term is dimensionless, so :math:`E` is invariant to
rigid motions and to a common scaling of :math:`x` and :math:`\bar x`.  Default user weights:
:math:`k_s = 1`, :math:`k_b = 1`, :math:`k_v = 1`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.linalg.lapack import dposv as _dposv

__all__ = [
    "DiscreteShells",
    "ShellReference",
    "TargetResult",
    "TargetSolver",
    "project",
    "reconstruct",
    "wrap_angle",
]

_TWO_PI = 2.0 * np.pi


def wrap_angle(a: np.ndarray) -> np.ndarray:
    r"""Wrap angles into :math:`(-\pi, \pi]`.

    Args:
        a: Angles in radians (any shape).

    Returns:
        :math:`a - 2\pi \lceil (a - \pi) / 2\pi \rceil`, same shape as ``a``.
    """
    return a - _TWO_PI * np.ceil((a - np.pi) / _TWO_PI)


def project(x: np.ndarray, phi: np.ndarray, lam: np.ndarray, M: sp.spmatrix) -> np.ndarray:
    r"""Project vertex positions onto the scaled eigenfunctions (Section 5.2).

    .. math:: c_{id} = \lambda_i \langle x_d, \varphi_i \rangle_M = \lambda_i\,(\varphi^T M x)_{id}

    Args:
        x: Vertex positions, shape ``(n, 3)``.
        phi: :math:`M`-orthonormal eigenfunctions, shape ``(n, m)``.
        lam: Eigenvalues, shape ``(m,)``, non-zero.
        M: Consistent mass matrix, ``(n, n)`` (sparse or dense).

    Returns:
        Coefficient matrix, shape ``(m, 3)``.
    """
    return np.asarray(lam)[:, None] * (phi.T @ (M @ np.asarray(x, dtype=float)))


def reconstruct(
    t: np.ndarray, x_rest: np.ndarray, phi: np.ndarray, lam: np.ndarray, c_rest: np.ndarray
) -> np.ndarray:
    r"""Reconstruct positions on the object's mesh from coefficients (Eq. 9).

    .. math:: x(t) = x_{rest} + \varphi\,\mathrm{diag}(1/\lambda)\,(t - c_{rest})

    Args:
        t: Coefficient matrix, shape ``(m, 3)``.
        x_rest: Object rest positions, shape ``(n, 3)``.
        phi: Object eigenfunctions, shape ``(n, m)``.
        lam: Object eigenvalues, shape ``(m,)``.
        c_rest: Rest coefficients ``project(x_rest, ...)``, shape ``(m, 3)``.

    Returns:
        Vertex positions, shape ``(n, 3)``.
    """
    return x_rest + (phi / lam) @ (np.asarray(t, dtype=float) - c_rest)


# --------------------------------------------------------------------------------------------
# Small structure-of-arrays helpers: vectors are stored as (3, N) arrays.
# --------------------------------------------------------------------------------------------


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    out = np.empty_like(a)
    np.multiply(a[1], b[2], out=out[0])
    out[0] -= a[2] * b[1]
    np.multiply(a[2], b[0], out=out[1])
    out[1] -= a[0] * b[2]
    np.multiply(a[0], b[1], out=out[2])
    out[2] -= a[1] * b[0]
    return out


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    out = a[0] * b[0]
    out += a[1] * b[1]
    out += a[2] * b[2]
    return out


@dataclass(frozen=True)
class ShellReference:
    """Reference quantities and FB11 weights of one reference shape.

    Attributes:
        lengths: Edge lengths :math:`\\bar l`, shape ``(E,)``.
        angles: Signed dihedral angles :math:`\\bar\\theta` of the hinges, shape ``(H,)``.
        volume: Enclosed volume :math:`\\bar V` (``0.0`` for open surfaces).
        stretch_weights: :math:`k_s / \\bar l_e^2`, shape ``(E,)``.
        bend_weights: :math:`3 k_b \\bar l_e^2 / (\\bar A_1 + \\bar A_2)`, shape ``(H,)``.
        volume_weight: :math:`k_v / \\bar V^2` (``0.0`` for open surfaces).
    """

    lengths: np.ndarray
    angles: np.ndarray
    volume: float
    stretch_weights: np.ndarray
    bend_weights: np.ndarray
    volume_weight: float


class DiscreteShells:
    r"""Discrete-shells energy (Grinspun et al. 2003, Froehlich & Botsch 2011) on a fixed mesh.

    Topology is built once from the triangles: ``edges`` ``(E, 2)`` with the ``H`` interior
    edges first, ``hinges`` ``(H, 4)`` = ``(v0, v1, v2, v3)`` where ``(v0, v1, v2)`` and
    ``(v1, v0, v3)`` are the two (consistently oriented) triangles of interior edge ``h`` and
    ``edges[h] == hinges[h, :2]``, and ``hinge_faces`` ``(H, 2)``.  With
    :math:`e = x_1 - x_0`, :math:`n_1 = e \times (x_2 - x_0)`, :math:`n_2 = (x_3 - x_0) \times e`
    the signed dihedral angle is

    .. math:: \theta = \operatorname{atan2}\big(\hat e \cdot (n_1 \times n_2),\ n_1 \cdot n_2\big),

    zero for a flat hinge and positive for a convex one (outward normals).

    Args:
        triangles: Triangle vertex indices ``(t, 3)``, consistently oriented, edge-manifold.
        n_vertices: Number of vertices (default ``triangles.max() + 1``).
        k_stretch: Stretching weight :math:`k_s`.
        k_bend: Bending weight :math:`k_b`.
        k_volume: Volume weight :math:`k_v` (ignored for open surfaces).

    Raises:
        ValueError: Degenerate triangles, non-manifold edges or inconsistent orientation.
    """

    def __init__(
        self,
        triangles: np.ndarray,
        n_vertices: int | None = None,
        *,
        k_stretch: float = 1.0,
        k_bend: float = 1.0,
        k_volume: float = 1.0,
    ) -> None:
        tri = np.ascontiguousarray(triangles, dtype=np.intp)
        if tri.ndim != 2 or tri.shape[1] != 3 or tri.shape[0] == 0:
            raise ValueError("triangles must have shape (t, 3) with t > 0")
        n = int(tri.max()) + 1 if n_vertices is None else int(n_vertices)
        if tri.min() < 0 or tri.max() >= n:
            raise ValueError("triangle indices out of range")
        src = tri.ravel()
        dst = np.roll(tri, -1, axis=1).ravel()
        opp = np.roll(tri, -2, axis=1).ravel()
        if np.any(src == dst) or np.any(src == opp) or np.any(dst == opp):
            raise ValueError("degenerate triangle (repeated vertex)")
        key = np.minimum(src, dst) * n + np.maximum(src, dst)
        order = np.argsort(key, kind="stable")
        _, start, counts = np.unique(key[order], return_index=True, return_counts=True)
        if counts.max() > 2:
            raise ValueError("non-manifold edge (more than two incident triangles)")
        inner = counts == 2
        h1 = order[start[inner]]
        h2 = order[start[inner] + 1]
        if np.any(src[h2] != dst[h1]):
            raise ValueError("triangles are not consistently oriented")
        hb = order[start[~inner]]
        self.triangles = tri
        self.n_vertices = n
        self.hinges = np.stack([src[h1], dst[h1], opp[h1], opp[h2]], axis=1)
        self.hinge_faces = np.stack([h1 // 3, h2 // 3], axis=1)
        self.edges = np.concatenate([self.hinges[:, :2], np.stack([src[hb], dst[hb]], axis=1)])
        self.n_edges = self.edges.shape[0]
        self.n_hinges = self.hinges.shape[0]
        self.closed = bool(hb.size == 0)
        self.k_stretch = float(k_stretch)
        self.k_bend = float(k_bend)
        self.k_volume = float(k_volume)
        ekey = np.minimum(self.edges[:, 0], self.edges[:, 1]) * n + self.edges.max(axis=1)
        self._ekey_order = np.argsort(ekey)
        self._ekey_sorted = ekey[self._ekey_order]

    def edge_index(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Indices into :attr:`edges` of the unordered vertex pairs ``(a, b)``.

        Args:
            a: First vertices (array of ints).
            b: Second vertices, same shape.

        Returns:
            Edge indices, same shape as ``a``.

        Raises:
            KeyError: If a pair is not an edge of the mesh.
        """
        a = np.asarray(a, dtype=np.intp)
        b = np.asarray(b, dtype=np.intp)
        key = np.minimum(a, b) * self.n_vertices + np.maximum(a, b)
        pos = np.searchsorted(self._ekey_sorted, key)
        pos = np.minimum(pos, self._ekey_sorted.size - 1)
        if np.any(self._ekey_sorted[pos] != key):
            raise KeyError("vertex pair is not an edge")
        return self._ekey_order[pos]

    # ---- geometry ------------------------------------------------------------------------

    def _soa(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if x.shape != (self.n_vertices, 3):
            raise ValueError(f"x must have shape ({self.n_vertices}, 3), got {x.shape}")
        return np.ascontiguousarray(x.T)

    def lengths(self, x: np.ndarray) -> np.ndarray:
        """Edge lengths.

        Args:
            x: Vertex positions ``(n, 3)``.

        Returns:
            :math:`l_e = \\|x_{e_1} - x_{e_0}\\|`, shape ``(E,)``.
        """
        xs = self._soa(x)
        d = xs[:, self.edges[:, 1]] - xs[:, self.edges[:, 0]]
        return np.sqrt(_dot(d, d))

    def _hinge_vectors(self, xs: np.ndarray) -> tuple[np.ndarray, ...]:
        h = self.hinges
        x0 = xs[:, h[:, 0]]
        e = xs[:, h[:, 1]] - x0
        a = xs[:, h[:, 2]] - x0
        b = xs[:, h[:, 3]] - x0
        return e, a, b, _cross(e, a), _cross(b, e)

    def dihedral(self, x: np.ndarray) -> np.ndarray:
        r"""Signed dihedral angles of the hinges (``atan2``, in :math:`(-\pi, \pi]`).

        Args:
            x: Vertex positions ``(n, 3)``.

        Returns:
            Angles, shape ``(H,)``; 0 for flat, positive for convex hinges.
        """
        e, a, _, n1, n2 = self._hinge_vectors(self._soa(x))
        # e_hat . (n1 x n2) = -|e| (a . n2), because n1 x n2 = -(a . n2) e.
        return np.arctan2(-np.sqrt(_dot(e, e)) * _dot(a, n2), _dot(n1, n2))

    def areas(self, x: np.ndarray) -> np.ndarray:
        """Triangle areas.

        Args:
            x: Vertex positions ``(n, 3)``.

        Returns:
            Areas, shape ``(t,)``.
        """
        xs = self._soa(x)
        p0 = xs[:, self.triangles[:, 0]]
        nrm = _cross(xs[:, self.triangles[:, 1]] - p0, xs[:, self.triangles[:, 2]] - p0)
        return 0.5 * np.sqrt(_dot(nrm, nrm))

    def volume(self, x: np.ndarray) -> float:
        r"""Signed enclosed volume :math:`V = \tfrac16 \sum_T x_0 \cdot (x_1 \times x_2)`.

        Meaningful for closed surfaces only (positive for outward orientation).

        Args:
            x: Vertex positions ``(n, 3)``.

        Returns:
            The volume.
        """
        xs = self._soa(x)
        t = self.triangles
        c = _cross(xs[:, t[:, 1]], xs[:, t[:, 2]])
        return float(np.sum(_dot(xs[:, t[:, 0]], c)) / 6.0)

    # ---- vertex-space gradients ------------------------------------------------------------

    def length_gradient(self, x: np.ndarray) -> np.ndarray:
        r"""Gradient of each edge length w.r.t. its two vertices.

        Args:
            x: Vertex positions ``(n, 3)``.

        Returns:
            ``(E, 2, 3)``: :math:`\partial l_e/\partial x_{e_0} = -u_e`,
            :math:`\partial l_e/\partial x_{e_1} = u_e` with the unit vector :math:`u_e`.
        """
        x = np.asarray(x, dtype=float)
        d = x[self.edges[:, 1]] - x[self.edges[:, 0]]
        u = d / np.linalg.norm(d, axis=1)[:, None]
        return np.stack([-u, u], axis=1)

    @staticmethod
    def _dihedral_grad_parts(
        e: np.ndarray, a: np.ndarray, b: np.ndarray, n1: np.ndarray, n2: np.ndarray
    ) -> tuple[np.ndarray, ...]:
        """Closed-form hinge gradient pieces (SoA): g2, g3 and the projections t1, t2."""
        ee = _dot(e, e)
        le = np.sqrt(ee)
        g2 = n1 * (-le / _dot(n1, n1))
        g3 = n2 * (-le / _dot(n2, n2))
        return g2, g3, _dot(a, e) / ee, _dot(b, e) / ee

    def dihedral_gradient(self, x: np.ndarray) -> np.ndarray:
        r"""Closed-form gradient of the signed dihedral angles w.r.t. the 4 hinge vertices.

        With heights :math:`h_{1,2} = |n_{1,2}|/|e|` and the edge parameters
        :math:`t_1 = (x_2 - x_0)\cdot e/|e|^2`, :math:`t_2 = (x_3 - x_0)\cdot e/|e|^2`:
        :math:`\partial\theta/\partial x_2 = -\hat n_1/h_1`,
        :math:`\partial\theta/\partial x_3 = -\hat n_2/h_2`,
        :math:`\partial\theta/\partial x_0 = -(1-t_1)\,\partial_{x_2}\theta - (1-t_2)\,
        \partial_{x_3}\theta`, :math:`\partial\theta/\partial x_1 = -t_1\,\partial_{x_2}\theta
        - t_2\,\partial_{x_3}\theta` (translation and rotation invariance).

        Args:
            x: Vertex positions ``(n, 3)``.

        Returns:
            ``(H, 4, 3)`` gradient w.r.t. ``x[hinges[:, j]]``, ``j = 0..3``.
        """
        g2, g3, t1, t2 = self._dihedral_grad_parts(*self._hinge_vectors(self._soa(x)))
        g0 = -(1.0 - t1) * g2 - (1.0 - t2) * g3
        g1 = -t1 * g2 - t2 * g3
        return np.stack([g0, g1, g2, g3], axis=0).transpose(2, 0, 1)

    def volume_gradient(self, x: np.ndarray) -> np.ndarray:
        r"""Gradient of the enclosed volume, :math:`\partial V/\partial x_i =
        \sum_{T \ni i} (x_j \times x_k)/6` with :math:`(i, j, k)` cyclic in :math:`T`.

        Args:
            x: Vertex positions ``(n, 3)``.

        Returns:
            ``(n, 3)`` gradient.
        """
        x = np.asarray(x, dtype=float)
        g = np.zeros((self.n_vertices, 3))
        t = self.triangles
        for k in range(3):
            c = np.cross(x[t[:, (k + 1) % 3]], x[t[:, (k + 2) % 3]]) / 6.0
            for d in range(3):
                g[:, d] += np.bincount(t[:, k], weights=c[:, d], minlength=self.n_vertices)
        return g

    # ---- energy ------------------------------------------------------------------------------

    def reference(self, x_ref: np.ndarray) -> ShellReference:
        """Reference quantities and FB11 weights of ``x_ref`` (see the module docstring).

        Args:
            x_ref: Reference vertex positions ``(n, 3)``.

        Returns:
            The :class:`ShellReference`.
        """
        lengths = self.lengths(x_ref)
        angles = self.dihedral(x_ref)
        area = self.areas(x_ref)
        la = lengths[: self.n_hinges]
        bend_w = 3.0 * self.k_bend * la * la / area[self.hinge_faces].sum(axis=1)
        if self.closed:
            vol = self.volume(x_ref)
            vol_w = self.k_volume / vol**2
        else:
            vol, vol_w = 0.0, 0.0
        return ShellReference(lengths, angles, vol, self.k_stretch / lengths**2, bend_w, vol_w)

    def energy(self, x: np.ndarray, x_ref: np.ndarray | ShellReference) -> float:
        r"""Discrete-shells energy :math:`E(x, \bar x)` (module docstring).

        Args:
            x: Vertex positions ``(n, 3)``.
            x_ref: Reference positions ``(n, 3)`` or a precomputed :class:`ShellReference`.

        Returns:
            The energy (``0`` for ``x == x_ref``; rigid-motion and scale invariant).
        """
        ref = x_ref if isinstance(x_ref, ShellReference) else self.reference(x_ref)
        dl = self.lengths(x) - ref.lengths
        da = wrap_angle(self.dihedral(x) - ref.angles)
        en = float(ref.stretch_weights @ (dl * dl) + ref.bend_weights @ (da * da))
        if self.closed:
            en += ref.volume_weight * (self.volume(x) - ref.volume) ** 2
        return en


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
