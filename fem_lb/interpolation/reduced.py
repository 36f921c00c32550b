"""The discrete-shells geometry and residual of the reconstruction :math:`x(t)` (Eq. 9)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from fem_lb.interpolation._soa import cross, dot
from fem_lb.interpolation.shells import DiscreteShells, wrap_angle

__all__ = [
    "ReducedGeometry",
    "ResidualWeights",
    "ShellGeometry",
]


class ShellGeometry(NamedTuple):
    """Geometry of one shape, structure of arrays (vectors as ``(3, ·)`` arrays).

    Attributes:
        edges: Edge vectors :math:`x_{e_1} - x_{e_0}`, ``(3, E)``.
        squared_lengths: :math:`l_e^2`, ``(E,)``.
        lengths: :math:`l_e`, ``(E,)``.
        normals: Face normals times twice the areas, ``(3, T)``.
        hinge_normals: ``[n_1 | n_2]`` of the hinges, ``(3, 2H)``.
        angles: Signed dihedral angles, ``(H,)``.
        volume: Enclosed volume (``0.0`` for open surfaces).
    """

    edges: np.ndarray
    squared_lengths: np.ndarray
    lengths: np.ndarray
    normals: np.ndarray
    hinge_normals: np.ndarray
    angles: np.ndarray
    volume: float


class ResidualWeights(NamedTuple):
    r"""The combined weights of one solve: :math:`\sqrt{A}`, :math:`\bar l^\star`, ...

    Attributes:
        sqrt_stretch: :math:`\sqrt{A_e}`, ``(E,)``.
        lengths: :math:`\bar l^\star_e`, ``(E,)``.
        sqrt_bend: :math:`\sqrt{B_h}`, ``(H,)``.
        angles: :math:`\bar\theta^\star_h`, ``(H,)``.
        sqrt_volume: :math:`\sqrt{C}`.
        volume: :math:`\bar V^\star`.
    """

    sqrt_stretch: np.ndarray
    lengths: np.ndarray
    sqrt_bend: np.ndarray
    angles: np.ndarray
    sqrt_volume: float
    volume: float


class ReducedGeometry:
    r"""Geometry and residual of :math:`x(t) = x_{rest} + R(t - c_{rest})`, :math:`R =
    \varphi\,\mathrm{diag}(1/\lambda)`, on a :class:`DiscreteShells` mesh.

    All index arrays are precomputed: one gather per evaluation gives the edge, triangle
    and hinge vertices; the hinge normals are gathered from the face normals.

    Args:
        shells: The mesh's topology and energy weights.
        x_rest: Rest positions ``(n, 3)``.
        r_mat: :math:`R`, ``(n, m)``.
        c_rest: Rest coefficients ``(m, 3)``.

    Attributes:
        shells: The topology.
        n_edges: ``E``.
        n_hinges: ``H``.
        n_residuals: ``E + H`` (``+ 1`` for a closed surface: the volume).
        closed: Whether the surface is closed.
        rt: :math:`R^T`, ``(m, n)``.
        hinge_faces: ``[f_1 | f_2]``, the two faces of every hinge, ``(2H,)``.
        hinge_edges: Edges ``[(x_1,x_2) | (x_0,x_2) | (x_1,x_3) | (x_0,x_3)]`` of every
            hinge, ``(4H,)`` (their lengths give the projections of :math:`x_2, x_3` on
            the hinge edge).
    """

    def __init__(
        self, shells: DiscreteShells, x_rest: np.ndarray, r_mat: np.ndarray, c_rest: np.ndarray
    ) -> None:
        sh = shells
        self.shells = sh
        self.n_edges, self.n_hinges = sh.n_edges, sh.n_hinges
        self.closed = sh.closed
        self.n_residuals = sh.n_edges + sh.n_hinges + (1 if sh.closed else 0)
        # x(t) stored SoA as X = X0 + t^T R^T.
        self.rt = np.ascontiguousarray(r_mat.T)
        self._x0 = np.ascontiguousarray((x_rest - r_mat @ c_rest).T)
        e0, e1 = (np.ascontiguousarray(c) for c in sh.edges.T)
        h, tri = sh.hinges, sh.triangles
        self._nt = tri.shape[0]
        self._gather = np.concatenate([e0, e1, tri[:, 0], tri[:, 1], tri[:, 2], h[:, 3]])
        self.hinge_edges = np.concatenate(
            [
                sh.edge_index(h[:, 1], h[:, 2]),
                sh.edge_index(h[:, 0], h[:, 2]),
                sh.edge_index(h[:, 1], h[:, 3]),
                sh.edge_index(h[:, 0], h[:, 3]),
            ]
        )
        hf1, hf2 = (np.ascontiguousarray(c) for c in sh.hinge_faces.T)
        self.hinge_faces = np.concatenate([hf1, hf2])

    def soa(self, t: np.ndarray) -> np.ndarray:
        """:math:`x(t)` as a ``(3, n)`` array."""
        return self._x0 + t.T @ self.rt

    def positions(self, t: np.ndarray) -> np.ndarray:
        """:math:`x(t)` as an ``(n, 3)`` array."""
        return self.soa(np.asarray(t, dtype=float)).T.copy()

    def geometry(self, xs: np.ndarray) -> ShellGeometry:
        """Edge vectors and lengths, normals, dihedral angles and volume of ``(3, n)`` ``xs``."""
        ne, nh, nt = self.n_edges, self.n_hinges, self._nt
        g = np.take(xs, self._gather, axis=1)  # one gather: [e0 | e1 | t0 | t1 | t2 | h3]
        xe0 = g[:, :ne]
        d = g[:, ne : 2 * ne] - xe0
        ll = dot(d, d)
        ln = np.sqrt(ll)
        o = 2 * ne
        p0 = g[:, o : o + nt]
        u = g[:, o + nt : o + 2 * nt] - p0
        v = g[:, o + 2 * nt : o + 3 * nt] - p0
        nf = cross(u, v)  # (3, T), twice the area times the unit normal
        n12 = np.take(nf, self.hinge_faces, axis=1)  # [n1 | n2]
        n1, n2 = n12[:, :nh], n12[:, nh:]
        b = g[:, o + 3 * nt :] - xe0[:, :nh]
        # e_hat . (n1 x n2) = -|e| (n1 . (x3 - x0))
        theta = np.arctan2(-ln[:nh] * dot(n1, b), dot(n1, n2))
        vol = float(dot(p0, nf).sum()) / 6.0 if self.closed else 0.0
        return ShellGeometry(d, ll, ln, nf, n12, theta, vol)

    def at(self, t: np.ndarray) -> ShellGeometry:
        """:meth:`geometry` of :math:`x(t)`."""
        return self.geometry(self.soa(t))

    def residual(self, t: np.ndarray, weights: ResidualWeights) -> tuple[np.ndarray, ShellGeometry]:
        r"""The residual :math:`r = [\sqrt{A}(l - \bar l^\star);\ \sqrt{B}\,\mathrm{wrap}
        (\theta - \bar\theta^\star);\ \sqrt{C}(V - \bar V^\star)]` at ``t`` and the geometry.

        Args:
            t: Coefficients ``(m, 3)``.
            weights: The combined weights and references.

        Returns:
            ``(r, geometry)``, ``r`` of shape ``(n_residuals,)``.
        """
        ne, nh = self.n_edges, self.n_hinges
        geo = self.at(t)
        r = np.empty(self.n_residuals)
        re = r[:ne]
        np.subtract(geo.lengths, weights.lengths, out=re)
        re *= weights.sqrt_stretch
        rh = r[ne : ne + nh]
        np.subtract(geo.angles, weights.angles, out=rh)
        wrap_angle(rh, out=rh)
        rh *= weights.sqrt_bend
        if self.closed:
            r[-1] = weights.sqrt_volume * (geo.volume - weights.volume)
        return r, geo
