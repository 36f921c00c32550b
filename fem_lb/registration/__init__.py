"""Registration of example eigenfunctions to the object's (Sec. 5.1; numpy layer)."""

from fem_lb.registration.cache import (
    DEFAULT_CACHE_DIR,
    cache_file,
    load_cached,
    registration_key,
    save_cached,
)
from fem_lb.registration.correspondences import (
    Indicator,
    check_indicator_values,
    correspondence_coefficients,
    indicator_functions,
    transfer_correlation,
)
from fem_lb.registration.driver import (
    Registration,
    RotationSolver,
    register,
    register_region,
    restrict_correspondences,
)
from fem_lb.registration.solvers import (
    METHODS,
    SOLVERS,
    compute_rotation,
)

__all__ = [
    "DEFAULT_CACHE_DIR",
    "Indicator",
    "METHODS",
    "Registration",
    "RotationSolver",
    "SOLVERS",
    "cache_file",
    "check_indicator_values",
    "compute_rotation",
    "correspondence_coefficients",
    "indicator_functions",
    "load_cached",
    "register",
    "register_region",
    "registration_key",
    "restrict_correspondences",
    "save_cached",
    "transfer_correlation",
]
