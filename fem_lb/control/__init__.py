"""From the target shape to the body: surface-volume coupling and kernel transfer."""

from fem_lb.control.coupling import (
    SurfaceCoupling,
    barycentric_map,
)
from fem_lb.control.transfer import (
    KernelTransfer,
)

__all__ = [
    "KernelTransfer",
    "SurfaceCoupling",
    "barycentric_map",
]
