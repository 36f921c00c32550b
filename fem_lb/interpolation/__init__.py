"""Run-time interpolation: example weights, alignment, discrete shells, target."""

from fem_lb.interpolation.align import (
    RigidAlignment,
    align_to_examples,
    kabsch,
    rigid_weights,
    rotate_back,
)
from fem_lb.interpolation.interpolator import (
    DEFAULT_SET,
    ExampleInterpolator,
    InterpResult,
    RegionalInterpolator,
    RegionalResult,
)
from fem_lb.interpolation.shells import (
    DiscreteShells,
    ShellReference,
    wrap_angle,
)
from fem_lb.interpolation.target import (
    TargetResult,
    TargetSolver,
)
from fem_lb.interpolation.weights import (
    ExampleWeights,
    WeightsInfo,
    simplex_weights,
)

__all__ = [
    "DEFAULT_SET",
    "DiscreteShells",
    "ExampleInterpolator",
    "ExampleWeights",
    "InterpResult",
    "RegionalInterpolator",
    "RegionalResult",
    "RigidAlignment",
    "ShellReference",
    "TargetResult",
    "TargetSolver",
    "WeightsInfo",
    "align_to_examples",
    "kabsch",
    "rigid_weights",
    "rotate_back",
    "simplex_weights",
    "wrap_angle",
]
