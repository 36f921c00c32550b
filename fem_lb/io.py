"""Writing results: JSON and ``.npz`` files atomically, eigenfunctions for ParaView (VTX).

``write_eigenfunctions`` is collective; the other writers are called by one rank.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import dolfinx.fem
import dolfinx.io
import numpy as np

from fem_lb.spectra import LaplaceBeltrami, Spectrum

__all__ = [
    "write_eigenfunctions",
    "write_json",
    "write_npz",
]


def write_json(data: dict, path: str) -> None:
    """Write ``data`` as JSON to ``path`` (``-`` is standard output), atomically."""
    text = json.dumps(data, indent=2)
    if path == "-":
        print(text)
        return
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.with_name(target.name + ".part")
    tmp.write_text(text + "\n")
    os.replace(tmp, target)


def write_npz(path: str | os.PathLike, **arrays: Any) -> None:
    """Write arrays to ``path`` atomically (no half-written file on failure)."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.with_name(target.name + ".part.npz")
    np.savez(tmp, **arrays)
    os.replace(tmp, target)


def write_eigenfunctions(
    lb: LaplaceBeltrami, spectrum: Spectrum, out_dir: str | os.PathLike, stem: str = "eigs"
) -> list[Path]:
    """Write the eigenfunctions of ``spectrum`` (computed by ``lb``). Collective.

    Writes ``<stem>.bp`` (VTX, ParaView, one field ``phi_<i>`` per eigenfunction) and
    ``<stem>.npz`` with ``eigenvalues``, ``eigenvectors`` (values at the input vertices),
    ``points`` and ``triangles`` (rank 0 writes the npz).

    Args:
        lb: The :class:`fem_lb.spectra.LaplaceBeltrami` that produced ``spectrum``.
        spectrum: Its result.
        out_dir: Output directory (created).
        stem: File name stem.

    Returns:
        The paths written.
    """
    out = Path(out_dir)
    comm = lb.comm
    if comm.rank == 0:
        out.mkdir(parents=True, exist_ok=True)
    comm.barrier()
    funcs = lb.eigenfunctions("phi_")  # in lb.V's layout, whichever assembly solved
    bp = out / f"{stem}.bp"
    with dolfinx.io.VTXWriter(comm, str(bp), funcs, engine="BP4") as w:
        w.write(0.0)
    npz = out / f"{stem}.npz"
    if comm.rank == 0:
        s = lb.surface
        write_npz(
            npz,
            eigenvalues=spectrum.eigenvalues,
            eigenvectors=spectrum.eigenvectors,
            points=s.vertices,
            triangles=s.corner_triangles,
        )
    comm.barrier()
    return [bp, npz]
