"""Run-time interpolation: example weights, alignment, discrete shells, target.

Usage: ``ExampleInterpolator(basis, examples).step(x)`` once per time step (its
``displacement`` drives the control energy). Numpy only, no collective calls: every rank
computes the same. Design notes: ``docs/design/interpolation.md``.
"""

from fem_lb.interpolation.align import (
    RigidAlignment,
    align_to_examples,
    best_single_fit,
    face_newton,
    kabsch,
    rigid_weights,
    rotate_back,
)
from fem_lb.interpolation.example_set import (
    ExampleSet,
    WarmState,
)
from fem_lb.interpolation.interpolator import (
    DEFAULT_SET,
    ExampleInterpolator,
    InterpResult,
)
from fem_lb.interpolation.jacobian import (
    ReducedJacobian,
)
from fem_lb.interpolation.newton import (
    LeastSquaresProblem,
    LeastSquaresResult,
    levenberg_marquardt,
    newton_cg,
    newton_or_gauss_newton,
)
from fem_lb.interpolation.reduced import (
    ReducedGeometry,
    ResidualWeights,
    ShellGeometry,
)
from fem_lb.interpolation.references import (
    CombinedReference,
    ExampleReferences,
)
from fem_lb.interpolation.regional import (
    RegionalInterpolator,
    RegionalResult,
)
from fem_lb.interpolation.second_order import (
    SecondOrderTerm,
    dihedral_gradient,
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
    "CombinedReference",
    "DEFAULT_SET",
    "DiscreteShells",
    "ExampleInterpolator",
    "ExampleReferences",
    "ExampleSet",
    "ExampleWeights",
    "InterpResult",
    "LeastSquaresProblem",
    "LeastSquaresResult",
    "ReducedGeometry",
    "ReducedJacobian",
    "SecondOrderTerm",
    "RegionalInterpolator",
    "RegionalResult",
    "ResidualWeights",
    "RigidAlignment",
    "ShellGeometry",
    "ShellReference",
    "TargetResult",
    "TargetSolver",
    "WarmState",
    "WeightsInfo",
    "align_to_examples",
    "best_single_fit",
    "dihedral_gradient",
    "face_newton",
    "kabsch",
    "levenberg_marquardt",
    "newton_cg",
    "newton_or_gauss_newton",
    "rigid_weights",
    "rotate_back",
    "simplex_weights",
    "wrap_angle",
]
