"""The per-step example control: the body's displacement to its control target.

Usage::

    control = ExampleControl(interpolator, points, coupling)
    body.set_target_displacement(control.update(body.displacement()))

Local computation on every rank (same input arrays, same result); no communication.
docs/design/control.md describes the pipeline.
"""

from __future__ import annotations

import time

import numpy as np

from fem_lb.control.coupling import SurfaceCoupling
from fem_lb.interpolation import (
    ExampleInterpolator,
    InterpResult,
    RegionalInterpolator,
    RegionalResult,
)

__all__ = [
    "ExampleControl",
]


class ExampleControl:
    r"""Example control of a body: :math:`u \mapsto u_{target} = u + d`.

    :meth:`update` is the per-step pipeline: the current shape's coefficients, the example
    weights (Eq. 7), the target (Eq. 6) and its surface displacement
    :math:`d_s = \sum_i (t - c)^i f_i/\lambda_i` (the interpolator's
    :meth:`~fem_lb.interpolation.ExampleInterpolator.step`), then the volume displacement
    :math:`d` of the body.

    Args:
        interpolator: The example interpolator (a
            :class:`~fem_lb.interpolation.RegionalInterpolator` for local examples).
        points: ``(N, 3)`` rest positions of the body's tet mesh.
        coupling: The eigen-surface's :class:`SurfaceCoupling` (samples the surface, spreads
            :math:`d_s` into the volume); ``None`` for volume eigenfunctions, where the
            interpolator takes the tet mesh's positions and returns :math:`d` at every
            volume vertex.

    Attributes:
        interpolator: The interpolator.
        points: The rest positions.
        coupling: The coupling (``None``: volumetric).
        result: The interpolator's result of the last :meth:`update` (``None`` before).
        seconds: Wall time of the last update's interpolation (sampling included, the
            volume spread excluded; 0 before).
    """

    def __init__(
        self,
        interpolator: ExampleInterpolator | RegionalInterpolator,
        points: np.ndarray,
        coupling: SurfaceCoupling | None = None,
    ):
        self.interpolator = interpolator
        self.points = points
        self.coupling = coupling
        self.result: InterpResult | RegionalResult | None = None
        self.seconds = 0.0

    @property
    def volumetric(self) -> bool:
        """Whether the interpolator works on the tet mesh (no coupling)."""
        return self.coupling is None

    def update(self, displacement: np.ndarray) -> np.ndarray:
        """The control target :math:`u + d` of the body displacement ``u``.

        Args:
            displacement: ``(N, 3)`` current body displacement (input order).

        Returns:
            ``(N, 3)`` target displacement for
            :meth:`~fem_lb.body.SoftBody.set_target_displacement`.
        """
        u = displacement
        t0 = time.perf_counter()
        if self.coupling is None:  # volume eigenfunctions: the displacement is volumetric
            res = self.interpolator.step(self.points + u)
            self.seconds = time.perf_counter() - t0
            d = res.displacement
        else:
            res = self.interpolator.step(self.coupling.sample(u))
            self.seconds = time.perf_counter() - t0
            d = self.coupling.spread(res.displacement)
        self.result = res
        return u + d
