"""Registration of example eigenfunctions to the object's (Sec. 5.1)."""

from fem_lb.registration.driver import (
    DEFAULT_CACHE_DIR,
    METHODS,
    SOLVERS,
    Indicator,
    Registration,
    check_indicator_values,
    cluster_groups,
    correspondence_coefficients,
    indicator_functions,
    register,
    register_region,
    registration_key,
    restrict_correspondences,
    transfer_correlation,
)

__all__ = [
    "DEFAULT_CACHE_DIR",
    "Indicator",
    "METHODS",
    "Registration",
    "SOLVERS",
    "check_indicator_values",
    "cluster_groups",
    "correspondence_coefficients",
    "indicator_functions",
    "register",
    "register_region",
    "registration_key",
    "restrict_correspondences",
    "transfer_correlation",
]
