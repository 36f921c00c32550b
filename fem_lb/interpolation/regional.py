"""Local examples (Section 7): one example interpolation per region of the surface."""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from fem_lb.geometry import check_positions
from fem_lb.interpolation.interpolator import ExampleInterpolator, InterpResult
from fem_lb.shape_space import Example, LocalRegion, MaskedRegion, RegionExample

__all__ = [
    "RegionalInterpolator",
    "RegionalResult",
]


@dataclass(frozen=True)
class RegionalResult:
    """Result of :meth:`RegionalInterpolator.step`.

    Attributes:
        displacement: ``(n, 3)`` on the whole surface: every region's displacement
            scattered back (zero outside all regions, averaged where regions overlap).
        results: ``name -> InterpResult`` of every region (its ``displacement`` lives on
            the region's vertices: a local region's submesh, a masked region's vertices).
        seconds: Wall time of the whole step.
    """

    displacement: np.ndarray
    results: dict[str, InterpResult]
    seconds: float

    @property
    def region_weights(self) -> dict[str, np.ndarray]:
        """``name -> (k_r,)`` weights of every region."""
        return {k: r.weights for k, r in self.results.items()}

    @property
    def weights(self) -> np.ndarray:
        """All regions' weights, concatenated in region order."""
        return np.concatenate([r.weights for r in self.results.values()])

    @property
    def iterations(self) -> int:
        """Target-solve iterations, summed over the regions."""
        return int(sum(r.iterations for r in self.results.values()))

    @property
    def converged(self) -> bool:
        """Whether every region's target solve converged."""
        return all(r.converged for r in self.results.values())

    @property
    def example_set(self) -> str:
        """``region:set`` of every region, ``;``-separated."""
        return ";".join(f"{k}:{r.example_set}" for k, r in self.results.items())


class RegionalInterpolator:
    r"""Local examples (paper Section 7): separate weights and targets per region.

    Every region has its own examples and its own :class:`ExampleInterpolator`, so weights
    (Eq. 7), targets (Eq. 6) and the displacement (Section 5.3) are those of the region
    alone. Two kinds of regions, mixed freely in one interpolator:

    * :class:`~fem_lb.shape_space.LocalRegion` (Sec. 7, second paragraph): local-support
      eigenfunctions of the region's submesh; the interpolator works on the submesh basis
      and its target energy is the discrete-shells energy of the submesh.
    * :class:`~fem_lb.shape_space.MaskedRegion` (Sec. 7, first paragraph): the region's
      geometry, zero outside it (centred on the region's centroid), projected onto the
      object's *global* (registered) eigenfunctions,
      :math:`c^R = \lambda f^T M \chi_R(x - \bar x^R)`; the interpolator works on the
      :class:`~fem_lb.shape_space.MaskedBasis` (the global eigenfunctions at the region's
      vertices). Target energy: the discrete-shells energy of the
      region's triangles only (all three corners in the region; an open surface, so no
      volume term), evaluated on the region's Eq. (9) reconstruction
      :math:`x_R(t) = x_{rest,R} + (f/\lambda)_R(t - c^R_{rest})`. The energy outside the
      region is left out on purpose: there the masked coefficients carry no geometry (it
      is zero), and the region's displacement is not applied there either. The
      displacement :math:`(f/\lambda)_R(t - c^R)` is restricted to the region's vertices.

    :meth:`step` projects each region's part of the current surface and scatters every
    region's displacement back to the whole surface: zero outside all regions, the mean
    of the regions' displacements where regions overlap.

    Args:
        regions: ``name -> region`` (all on the same surface), or a sequence of
            ``(name, region)``.
        examples: ``name -> examples`` of every region. An example is one of: a ``(m_r, 3)``
            coefficient matrix in the region's basis; a ``(k, m_r, 3)`` stack of them; a
            ``(n, 3)`` array of positions of the *whole* surface (same-mesh example: its
            region is projected with the region's ``coefficients``); a
            :class:`~fem_lb.shape_space.RegionExample` (the counterpart region on another
            mesh, registered, and that mesh's pose); for a ``LocalRegion``, an
            :class:`~fem_lb.shape_space.Example` whose basis is registered to the region's
            submesh basis.
        **kwargs: Passed to every region's :class:`ExampleInterpolator`
            (``rotation_invariant``, ``linear``, ``tol``, ...; not ``shell``).

    Raises:
        TypeError: A region that is neither a ``LocalRegion`` nor a ``MaskedRegion``.
        ValueError: No regions, regions on different surfaces, a region without examples
            or with examples of the wrong shape or kind, a masked region without triangles.
    """

    def __init__(
        self,
        regions: Mapping[str, Any] | Sequence[tuple[str, Any]],
        examples: Mapping[str, Any],
        **kwargs: Any,
    ) -> None:
        items = list(regions.items() if isinstance(regions, Mapping) else regions)
        if not items:
            raise ValueError("RegionalInterpolator needs at least one region")
        if "shell" in kwargs:
            raise ValueError("RegionalInterpolator sets every region's shell itself")
        self.regions: dict[str, LocalRegion | MaskedRegion] = {}
        self.interpolators: dict[str, ExampleInterpolator] = {}
        n = None
        for name, region in items:
            if not isinstance(region, LocalRegion | MaskedRegion):
                raise TypeError(
                    f"region {name!r}: expected a LocalRegion or a MaskedRegion, got "
                    f"{type(region).__name__}"
                )
            if name in self.regions:
                raise ValueError(f"region name {name!r} is used twice")
            nv = region.surface.n_vertices
            if n is not None and nv != n:
                raise ValueError(f"region {name!r}: its surface has {nv} vertices, the others' {n}")
            n = nv
            if name not in examples:
                raise ValueError(f"region {name!r} has no examples")
            self.regions[name] = region
            ex = self._region_examples(name, region, examples[name])
            shell = None
            if isinstance(region, MaskedRegion):
                try:
                    shell = region.shell
                except Exception as exc:
                    raise ValueError(f"region {name!r}: {exc}") from None
            self.interpolators[name] = ExampleInterpolator(
                region.region_basis, ex, shell=shell, **kwargs
            )
        self.n_vertices = int(n)
        count = np.zeros(self.n_vertices)
        for region in self.regions.values():
            count[region.vertex_map] += 1.0
        self.mask = count > 0
        self._inv_count = np.where(self.mask, 1.0 / np.maximum(count, 1.0), 0.0)

    @staticmethod
    def _region_examples(name: str, region: Any, examples: Any) -> Any:
        m, n = region.m, region.surface.n_vertices
        if isinstance(examples, np.ndarray) and examples.ndim == 3 and examples.shape[1:] == (m, 3):
            return examples
        if isinstance(examples, Example | RegionExample) or (
            isinstance(examples, np.ndarray) and examples.ndim == 2
        ):
            examples = [examples]
        out: list[Any] = []
        for i, ex in enumerate(examples):
            if isinstance(ex, RegionExample):
                out.append(ex.coefficients(region))
                continue
            if isinstance(ex, Example):
                if isinstance(region, MaskedRegion):
                    raise ValueError(
                        f"region {name!r}: example {i} is an Example; a masked region takes "
                        "whole-surface positions, coefficients or a RegionExample (its "
                        "counterpart MaskedRegion on the example's registered global basis)"
                    )
                out.append(ex)
                continue
            a = np.asarray(ex, dtype=np.float64)
            if a.shape == (n, 3):
                out.append(region.coefficients(a))
            elif a.shape == (m, 3):
                out.append(a)
            else:
                raise ValueError(
                    f"region {name!r}: example {i} has shape {a.shape}; expected whole-surface "
                    f"positions ({n}, 3) or region coefficients ({m}, 3)"
                )
        if not out:
            raise ValueError(f"region {name!r}: no examples given")
        return out

    @property
    def names(self) -> list[str]:
        """Region names, in order."""
        return list(self.regions)

    def reset(self) -> None:
        """Forget every region's warm-start state."""
        for it in self.interpolators.values():
            it.reset()

    def step(self, x_surface: ArrayLike) -> RegionalResult:
        """One time step of every region.

        Args:
            x_surface: ``(n, 3)`` current positions of the whole surface.

        Returns:
            The :class:`RegionalResult`.
        """
        t0 = time.perf_counter()
        x = check_positions(x_surface, self.n_vertices, name="regions: current positions")
        disp = np.zeros((self.n_vertices, 3))
        results: dict[str, InterpResult] = {}
        for name, region in self.regions.items():
            res = self.interpolators[name].step(x[region.vertex_map])
            disp[region.vertex_map] += res.displacement
            results[name] = res
        disp *= self._inv_count[:, None]
        return RegionalResult(disp, results, time.perf_counter() - t0)
