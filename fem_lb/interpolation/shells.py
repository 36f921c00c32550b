"""The discrete-shells energy between a shape and its references."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fem_lb.interpolation._soa import cross, dot

__all__ = [
    "DiscreteShells",
    "ShellReference",
    "wrap_angle",
]


_TWO_PI = 2.0 * np.pi


def wrap_angle(a: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    r"""Wrap angles into :math:`(-\pi, \pi]`.

    Args:
        a: Angles in radians (any shape).
        out: Where to write the result (e.g. ``a`` itself; default a new array).

    Returns:
        :math:`a - 2\pi \lceil (a - \pi) / 2\pi \rceil`, same shape as ``a``.
    """
    return np.subtract(a, _TWO_PI * np.ceil((a - np.pi) / _TWO_PI), out=out)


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

    zero for a flat hinge and positive for a convex one (outward normals). The energy of
    :math:`x` against a reference :math:`\bar x` (FB11 weights, scale invariant) is

    .. math:: E(x, \bar x) = k_s \sum_e \frac{(l_e - \bar l_e)^2}{\bar l_e^2}
              + k_b \sum_{e\ \mathrm{interior}} \frac{3\bar l_e^2}{\bar A_{e,1} + \bar A_{e,2}}
                \,\mathrm{wrap}(\theta_e - \bar\theta_e)^2
              + k_v \frac{(V - \bar V)^2}{\bar V^2}

    (the volume term for closed surfaces only).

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
        return np.sqrt(dot(d, d))

    def _hinge_vectors(self, xs: np.ndarray) -> tuple[np.ndarray, ...]:
        h = self.hinges
        x0 = xs[:, h[:, 0]]
        e = xs[:, h[:, 1]] - x0
        a = xs[:, h[:, 2]] - x0
        b = xs[:, h[:, 3]] - x0
        return e, a, b, cross(e, a), cross(b, e)

    def dihedral(self, x: np.ndarray) -> np.ndarray:
        r"""Signed dihedral angles of the hinges (``atan2``, in :math:`(-\pi, \pi]`).

        Args:
            x: Vertex positions ``(n, 3)``.

        Returns:
            Angles, shape ``(H,)``; 0 for flat, positive for convex hinges.
        """
        e, a, _, n1, n2 = self._hinge_vectors(self._soa(x))
        # e_hat . (n1 x n2) = -|e| (a . n2), because n1 x n2 = -(a . n2) e.
        return np.arctan2(-np.sqrt(dot(e, e)) * dot(a, n2), dot(n1, n2))

    def areas(self, x: np.ndarray) -> np.ndarray:
        """Triangle areas.

        Args:
            x: Vertex positions ``(n, 3)``.

        Returns:
            Areas, shape ``(t,)``.
        """
        xs = self._soa(x)
        p0 = xs[:, self.triangles[:, 0]]
        nrm = cross(xs[:, self.triangles[:, 1]] - p0, xs[:, self.triangles[:, 2]] - p0)
        return 0.5 * np.sqrt(dot(nrm, nrm))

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
        c = cross(xs[:, t[:, 1]], xs[:, t[:, 2]])
        return float(np.sum(dot(xs[:, t[:, 0]], c)) / 6.0)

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
        ee = dot(e, e)
        le = np.sqrt(ee)
        g2 = n1 * (-le / dot(n1, n1))
        g3 = n2 * (-le / dot(n2, n2))
        return g2, g3, dot(a, e) / ee, dot(b, e) / ee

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
        """Reference quantities and FB11 weights of ``x_ref`` (see :class:`DiscreteShells`).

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
        r"""Discrete-shells energy :math:`E(x, \bar x)` (see :class:`DiscreteShells`).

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
