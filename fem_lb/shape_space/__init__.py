"""The LB shape space: projection, bases, examples and regions (Secs. 5.2-7).

Usage: ``ShapeBasis(surface, spectrum, m).coefficients(x)``. Numpy only and local, except
a :class:`LocalRegion` built without a spectrum (its eigen-solve is collective). Design
notes: ``docs/design/shape_space.md``.
"""

from fem_lb.shape_space.basis import (
    ShapeBasis,
    VolumeBasis,
    check_coefficients,
)
from fem_lb.shape_space.examples import (
    Example,
    example_matrix,
)
from fem_lb.shape_space.projection import (
    project,
    reconstruct,
)
from fem_lb.shape_space.regions import (
    LocalRegion,
    MaskedBasis,
    MaskedRegion,
    RegionExample,
    region_submesh,
)

__all__ = [
    "Example",
    "LocalRegion",
    "MaskedBasis",
    "MaskedRegion",
    "RegionExample",
    "ShapeBasis",
    "VolumeBasis",
    "check_coefficients",
    "example_matrix",
    "project",
    "reconstruct",
    "region_submesh",
]
