"""Registration of example eigenfunctions to the object's (Sec. 5.1; numpy layer)."""

from fem_lb.registration.automatic import (
    AUTO_REGIONS,
    CHAMFER_BOUND,
    AlignmentError,
    ShapeAlignment,
    align_shapes,
    automatic_correspondences,
    vertex_weights,
)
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
from fem_lb.registration.quality import (
    MIN_TRANSFER,
    MIN_VISIBILITY,
    RegistrationError,
    alignment_correlation,
    check_registration,
)
from fem_lb.registration.solvers import (
    METHODS,
    SOLVERS,
    compute_rotation,
)

__all__ = [
    "AUTO_REGIONS",
    "AlignmentError",
    "CHAMFER_BOUND",
    "MIN_TRANSFER",
    "MIN_VISIBILITY",
    "RegistrationError",
    "ShapeAlignment",
    "align_shapes",
    "alignment_correlation",
    "automatic_correspondences",
    "check_registration",
    "vertex_weights",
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
