"""Writing results: JSON and ``.npz`` files atomically, eigenfunctions for ParaView (VTX).

``write_eigenfunctions`` is collective (rank 0's folder and ``.npz`` outcome is broadcast:
an I/O error is raised on every rank); the other writers are called by one rank. Atomic:
a temporary file with a unique name in the target's folder, then a rename.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any

import dolfinx.fem
import dolfinx.io
import numpy as np

from fem_lb.parallel import on_root
from fem_lb.spectra import LaplaceBeltrami, Spectrum

__all__ = [
    "atomic_file",
    "make_dir",
    "write_eigenfunctions",
    "write_json",
    "write_npz",
]


@contextmanager
def atomic_file(path: str | os.PathLike, suffix: str) -> Iterator[IO[bytes]]:
    """A binary file that becomes ``path`` (``~`` expanded) when the block ends without error.

    The temporary file has a unique name beside ``path`` (so concurrent writers never
    share one) and the permissions of a plain ``open`` (umask applied).
    """
    target = Path(path).expanduser()
    if target.is_dir():
        raise IsADirectoryError(f"{target} is a folder; cannot write a file there")
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OSError(f"{target}: cannot create its folder ({exc.strerror or exc})") from exc
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}-", suffix=suffix)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)
    try:
        with os.fdopen(fd, "wb") as fh:
            yield fh
        os.replace(tmp, target)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_json(data: dict, path: str) -> None:
    """Write ``data`` as JSON to ``path`` (``-`` is standard output), atomically."""
    text = json.dumps(data, indent=2)
    if path == "-":
        print(text)
        return
    with atomic_file(path, ".part") as fh:
        fh.write((text + "\n").encode())


def write_npz(path: str | os.PathLike, **arrays: Any) -> None:
    """Write arrays to ``path`` atomically (no half-written file on failure)."""
    with atomic_file(path, ".part.npz") as fh:
        np.savez(fh, **arrays)


def make_dir(comm: Any, path: str | os.PathLike) -> Path:
    """Rank 0 creates the folder ``path`` (``~`` expanded); its outcome on every rank.

    Collective.

    Raises:
        OSError: It cannot be created or is not writable (on every rank).
    """
    out = Path(path).expanduser()

    def make() -> None:
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OSError(f"output folder {out} cannot be created ({exc.strerror or exc})") from exc
        if not os.access(out, os.W_OK | os.X_OK):
            raise OSError(f"output folder {out} is not writable")

    on_root(comm, make)
    return out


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
    comm = lb.comm
    out = make_dir(comm, out_dir)
    funcs = lb.eigenfunctions("phi_")  # in lb.V's layout, whichever assembly solved
    bp = out / f"{stem}.bp"
    with dolfinx.io.VTXWriter(comm, str(bp), funcs, engine="BP4") as w:
        w.write(0.0)
    npz = out / f"{stem}.npz"
    s = lb.surface
    on_root(
        comm,
        lambda: write_npz(
            npz,
            eigenvalues=spectrum.eigenvalues,
            eigenvectors=spectrum.eigenvectors,
            points=s.vertices,
            triangles=s.corner_triangles,
        ),
    )
    return [bp, npz]
