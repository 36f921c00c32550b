"""The benchmark kernels by name: what ``fem-lb bench NAME`` runs and writes as JSON.

Each kernel is collective where its module says so (most run serially on ``COMM_SELF``).
"""

from __future__ import annotations

from typing import Any

from fem_lb.bench.fig14 import fig14_rows
from fem_lb.bench.interp import REPEAT as INTERP_REPEAT
from fem_lb.bench.interp import interp_rows
from fem_lb.bench.mesh import REPEAT as MESH_REPEAT
from fem_lb.bench.mesh import mesh_rows
from fem_lb.bench.rates import rates_rows
from fem_lb.bench.scale import scale_rows
from fem_lb.bench.spectra import REPEAT as SPECTRA_REPEAT
from fem_lb.bench.spectra import spectra_rows
from fem_lb.bench.step import step_rows
from fem_lb.bench.table1 import table1_rows

__all__ = [
    "KERNELS",
    "run_kernel",
]

#: names of the kernels, in the order ``make bench`` runs their scripts
KERNELS = ("spectra", "rates", "interp", "step", "scale", "fig14", "mesh", "table1")


def run_kernel(name: str, *, quick: bool = False, repeat: int | None = None) -> dict[str, Any]:
    """Run the kernel ``name`` of :data:`KERNELS`.

    Args:
        name: The kernel.
        quick: Its short variant (ignored by ``rates``).
        repeat: Its ``--repeat`` (default the kernel's; ignored by ``rates``, ``fig14`` and
            ``table1``).

    Returns:
        The JSON document of the rows (without the machine record).
    """
    if name == "spectra":
        return {
            "rows": spectra_rows(quick=quick, repeat=SPECTRA_REPEAT if repeat is None else repeat)
        }
    if name == "interp":
        return interp_rows(quick=quick, repeat=INTERP_REPEAT if repeat is None else repeat)
    if name == "step":
        return step_rows(quick=quick, repeat=repeat)
    if name == "scale":
        return scale_rows(quick=quick, repeat=repeat)
    if name == "rates":
        return rates_rows()
    if name == "fig14":
        return fig14_rows(quick=quick)
    if name == "mesh":
        return mesh_rows(quick=quick, repeat=MESH_REPEAT if repeat is None else repeat)
    if name == "table1":
        return table1_rows(quick=quick)
    raise ValueError(f"unknown benchmark {name!r}; known: {', '.join(KERNELS)}")
