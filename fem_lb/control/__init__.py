"""From the target shape to the body: coupling, kernel transfer and the example control."""

from fem_lb.control.coupling import (
    SurfaceCoupling,
    barycentric_map,
)
from fem_lb.control.example_control import (
    ExampleControl,
)
from fem_lb.control.transfer import (
    KernelTransfer,
)

__all__ = [
    "ExampleControl",
    "KernelTransfer",
    "SurfaceCoupling",
    "barycentric_map",
]
