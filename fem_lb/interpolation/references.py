"""The examples' discrete-shells references, combined by one product per weight vector."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from fem_lb.interpolation._soa import dot
from fem_lb.interpolation.reduced import ReducedGeometry, ResidualWeights
from fem_lb.interpolation.shells import wrap_angle

__all__ = [
    "CombinedReference",
    "ExampleReferences",
]


class CombinedReference(NamedTuple):
    r"""The examples' references combined for weights :math:`w`.

    :math:`\sum_i w_i E(x, x(e_i)) = \|r\|^2 + const` with the residual of
    :meth:`ReducedGeometry.residual` for these weights.

    Attributes:
        stretch: :math:`A_e = \sum_i w_i a_{ie}`, ``(E,)``.
        lengths: :math:`\bar l^\star_e = \sum_i w_i a_{ie}\bar l_{ie} / A_e`, ``(E,)``.
        bend: :math:`B_h`, ``(H,)``.
        angles: :math:`\bar\theta^\star_h`, ``(H,)``.
        volume_weight: :math:`C`.
        volume: :math:`\bar V^\star`.
        const: The constant.
    """

    stretch: np.ndarray
    lengths: np.ndarray
    bend: np.ndarray
    angles: np.ndarray
    volume_weight: float
    volume: float
    const: float

    def residual_weights(self) -> ResidualWeights:
        """The square-root weights and the references of the residual."""
        return ResidualWeights(
            np.sqrt(self.stretch),
            self.lengths,
            np.sqrt(self.bend),
            self.angles,
            np.sqrt(self.volume_weight),
            self.volume,
        )


class ExampleReferences:
    r"""Per-example references and weights of the discrete-shells energy, as one table.

    Every term of the energy is :math:`a_{ij}(q_j - \bar q_{ij})^2`; the table holds
    :math:`a_{ij}`, :math:`a_{ij}\bar q_{ij}` and :math:`a_{ij}\bar q_{ij}^2` of every
    example :math:`i` (rows) for the edge lengths, the dihedral angles (lifted to the
    branch of the rest angles) and the volume, so :meth:`combine` is one ``w @ table``
    product whatever the number of examples.

    Args:
        geometry: The object's reduced geometry.
        examples: Example coefficients ``(k, m, 3)``.
        c_rest: Rest coefficients ``(m, 3)``.

    Attributes:
        table: ``(k, 3E + 3H + 3)``: ``[a, a l, a l^2, b, b th, b th^2, c, c V, c V^2]``.
        lengths: :math:`\bar l`, ``(k, E)``.
        angles: :math:`\bar\theta`, ``(k, H)``.
        volumes: :math:`\bar V`, ``(k,)`` (zeros for an open surface).
        stretch: :math:`a = k_s/\bar l^2`, ``(k, E)``.
        bend: :math:`b = 3 k_b \bar l^2/(\bar A_1 + \bar A_2)`, ``(k, H)``.
        volume_weights: :math:`c = k_v/\bar V^2`, ``(k,)`` (zeros for an open surface).
    """

    def __init__(self, geometry: ReducedGeometry, examples: np.ndarray, c_rest: np.ndarray):
        sh = geometry.shells
        ne, nh = geometry.n_edges, geometry.n_hinges
        self._ne, self._nh = ne, nh
        self._closed = geometry.closed
        hf1, hf2 = geometry.hinge_faces[:nh], geometry.hinge_faces[nh:]
        theta_rest = geometry.at(c_rest).angles
        k = examples.shape[0]
        lbar, abar, vbar = np.empty((k, ne)), np.empty((k, nh)), np.zeros(k)
        wl, wa, wv = np.empty((k, ne)), np.empty((k, nh)), np.zeros(k)
        for i in range(k):
            _, ll, ln, nf, _, theta, vol = geometry.at(examples[i])
            nfn = np.sqrt(dot(nf, nf))  # twice the triangle areas
            lbar[i] = ln
            abar[i] = theta_rest + wrap_angle(theta - theta_rest)
            wl[i] = sh.k_stretch / ll
            wa[i] = 6.0 * sh.k_bend * ll[:nh] / (nfn[hf1] + nfn[hf2])
            if sh.closed:
                vbar[i], wv[i] = vol, sh.k_volume / vol**2
        self.lengths, self.angles, self.volumes = lbar, abar, vbar
        self.stretch, self.bend, self.volume_weights = wl, wa, wv
        self.table = np.concatenate(
            [wl, wl * lbar, wl * lbar**2, wa, wa * abar, wa * abar**2]
            + [(wv * vbar**p)[:, None] for p in range(3)],
            axis=1,
        )

    def combine(self, w: np.ndarray) -> CombinedReference:
        """The references combined for (validated) weights ``w`` ``(k,)``."""
        row = w @ self.table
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
        return CombinedReference(a, lstar, b, astar, c, vstar, const)

    def energy(self, geometry: ReducedGeometry, t: np.ndarray, w: np.ndarray) -> float:
        """:math:`\\sum_i w_i E(x(t), x(e_i))`, example by example (per-example wrapping)."""
        idx = np.flatnonzero(w)
        _, _, ln, _, _, theta, vol = geometry.at(t)
        dl = ln[None, :] - self.lengths[idx]
        da = wrap_angle(theta[None, :] - self.angles[idx])
        per = np.einsum("ij,ij->i", self.stretch[idx], dl * dl)
        per += np.einsum("ij,ij->i", self.bend[idx], da * da)
        if self._closed:
            per += self.volume_weights[idx] * (vol - self.volumes[idx]) ** 2
        return float(w[idx] @ per)
