"""The tetrahedral soft body and its backward-Euler step with PETSc SNES.

:class:`SoftBody` is the facade; its parts are the state (:mod:`~fem_lb.body.state`), the
terms of the potential (:mod:`~fem_lb.body.potential`, :mod:`~fem_lb.body.dirichlet`), the
constant matrices (:mod:`~fem_lb.body.matrices`), the residual/Jacobian operators
(:mod:`~fem_lb.body.operator`) and the stepper (:mod:`~fem_lb.body.stepper`).
"""

from fem_lb.body.dirichlet import Prescribed
from fem_lb.body.energies import Energies, energies
from fem_lb.body.matrices import ConstantMatrices
from fem_lb.body.operator import BlockCSRJacobian, FastOperator, Operator, ReferenceOperator
from fem_lb.body.potential import (
    CONTROL_STRAINS,
    DEFAULT_DT,
    DEFAULT_KAPPA,
    DEFAULT_SLIP_VELOCITY,
    MATERIALS,
    Drag,
    Plane,
    Potential,
    Sphere,
)
from fem_lb.body.soft_body import SoftBody, VertexSelection, vertex_mask
from fem_lb.body.state import BodyState, Snapshot
from fem_lb.body.stepper import (
    ATOL_PER_WEIGHT,
    DEFAULT_REFRESH_RATIO,
    DEFAULT_TIME_ERROR_RATIO,
    DEFAULT_VELOCITY_TOL,
    DIRECT_DEFAULTS,
    ITERATIVE_DEFAULTS,
    ITERATIVE_MIN_DOFS,
    ITERATIVE_MIN_DOFS_CONSTANT,
    MAX_HALVINGS,
    PREDICTORS,
    ROUNDING_FLOOR,
    SNES_DEFAULTS,
    SNES_PREFIX,
    SOLVERS,
    StepError,
    Stepper,
    StepStats,
)

__all__ = [
    "ATOL_PER_WEIGHT",
    "CONTROL_STRAINS",
    "DEFAULT_DT",
    "DEFAULT_KAPPA",
    "DEFAULT_REFRESH_RATIO",
    "DEFAULT_TIME_ERROR_RATIO",
    "DEFAULT_SLIP_VELOCITY",
    "DEFAULT_VELOCITY_TOL",
    "DIRECT_DEFAULTS",
    "ITERATIVE_DEFAULTS",
    "ITERATIVE_MIN_DOFS",
    "ITERATIVE_MIN_DOFS_CONSTANT",
    "MATERIALS",
    "MAX_HALVINGS",
    "PREDICTORS",
    "ROUNDING_FLOOR",
    "SNES_DEFAULTS",
    "SNES_PREFIX",
    "SOLVERS",
    "BlockCSRJacobian",
    "BodyState",
    "ConstantMatrices",
    "Drag",
    "Energies",
    "FastOperator",
    "Operator",
    "Plane",
    "Potential",
    "Prescribed",
    "ReferenceOperator",
    "Snapshot",
    "SoftBody",
    "Sphere",
    "StepError",
    "StepStats",
    "Stepper",
    "VertexSelection",
    "energies",
    "vertex_mask",
]
