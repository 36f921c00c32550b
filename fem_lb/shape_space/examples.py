"""Examples in the shape space: absolute and relative poses."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from fem_lb.shape_space.basis import ShapeBasis, check_coefficients
from fem_lb.shape_space.regions import RegionExample

__all__ = [
    "Example",
    "example_matrix",
]


# --------------------------------------------------------------------------- examples
@dataclass
class Example:
    r"""An example shape for the example manifold (Section 6).

    Absolute (``rest is None``): :math:`e = c(\text{positions})` in the example's basis.
    Relative (``rest`` given): the example is the deformation ``rest -> positions`` of the
    example mesh, applied to the object: :math:`e = c_{rest}^{obj} + (e_{def} - e_{rest})`,
    with both poses projected onto the same example basis.

    Attributes:
        basis: The example's :class:`ShapeBasis`, registered to the object (its mode
            :math:`i` corresponds to the object's mode :math:`i`), with at least the
            object's ``m`` modes.
        positions: ``(n_ex, 3)`` deformed pose (default the basis mesh's vertices).
        rest: ``(n_ex, 3)`` rest pose of a relative example (``None``: absolute).
        name: Used in messages.
    """

    basis: ShapeBasis
    positions: ArrayLike | None = None
    rest: ArrayLike | None = None
    name: str = ""

    @property
    def relative(self) -> bool:
        """Whether this is a relative ``(rest, deformed)`` example."""
        return self.rest is not None

    def coefficients(self, obj: ShapeBasis) -> np.ndarray:
        """This example's point in the object's shape space, ``(obj.m, 3)``.

        Raises:
            ValueError: The example basis has fewer modes than the object's.
            MeshError: Positions of the wrong shape or with NaN/inf coordinates.
        """
        label = f"example {self.name or self.basis.name!r}"
        if self.basis.m < obj.m:
            raise ValueError(
                f"{label}: its basis has {self.basis.m} modes, the object uses m = {obj.m}"
            )
        e_def = self.basis.coefficients(self.positions, name=f"{label}: positions")[: obj.m]
        if self.rest is None:
            return e_def
        e_rest = self.basis.coefficients(self.rest, name=f"{label}: rest positions")[: obj.m]
        return obj.rest_coefficients + (e_def - e_rest)


def example_matrix(
    obj: ShapeBasis, examples: Sequence[Example | RegionExample | ArrayLike] | np.ndarray
) -> np.ndarray:
    """Stack the examples' coefficients, ``(k, m, 3)`` (the weights QP's input).

    Args:
        obj: The object's basis.
        examples: :class:`Example` (or :class:`RegionExample`) objects or ready ``(m, 3)``
            coefficient matrices; or a ready ``(k, m, 3)`` array (copied).

    Raises:
        ValueError: No examples, or one of the wrong shape / with NaN.
    """
    if isinstance(examples, np.ndarray) and examples.ndim == 3:
        ex = np.asarray(examples, dtype=np.float64)
        if ex.shape[0] == 0:
            raise ValueError("no examples given: at least one example is required")
        if ex.shape[1:] != (obj.m, 3):
            raise ValueError(
                f"examples of shape {ex.shape[1:]} do not match the basis' ({obj.m}, 3)"
            )
        if not np.all(np.isfinite(ex)):
            raise ValueError("examples contain NaN or inf")
        return ex.copy()
    examples = list(examples)
    if len(examples) == 0:
        raise ValueError("no examples given: at least one example is required")
    out = []
    for i, ex in enumerate(examples):
        if isinstance(ex, Example | RegionExample):
            out.append(ex.coefficients(obj))
        else:
            out.append(check_coefficients(ex, obj.m, f"example {i}"))
    return np.stack(out)
