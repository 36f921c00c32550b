"""The on-disk registration cache: sha256 keys, atomic ``.npz`` files.

Local: under MPI only rank 0 reads and writes (:func:`~fem_lb.registration.register`). A
file that cannot be read (truncated, corrupt, not an ``.npz``) is a cache miss with one
warning; the recomputed result then replaces it atomically.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "DEFAULT_CACHE_DIR",
    "cache_file",
    "load_cached",
    "registration_key",
    "save_cached",
]


DEFAULT_CACHE_DIR = ".fem_lb_cache"
_CACHE_VERSION = "fem_lb.registration.v1"

_log = logging.getLogger("fem_lb")


def registration_key(arrays: Sequence[np.ndarray], params: dict) -> str:
    """sha256 of arrays (dtype, shape and bytes) and JSON parameters."""
    h = hashlib.sha256(_CACHE_VERSION.encode())
    h.update(json.dumps(params, sort_keys=True).encode())
    for arr in arrays:
        x = np.ascontiguousarray(arr)
        h.update(f"|{x.dtype.str}{x.shape}|".encode())
        h.update(x.tobytes())
    return h.hexdigest()


def cache_file(cache_dir: str | os.PathLike | None, key: str) -> Path:
    """The file of ``key`` under ``cache_dir`` (default ``.fem_lb_cache``)."""
    path = Path(cache_dir if cache_dir is not None else DEFAULT_CACHE_DIR)
    return path / f"registration-{key}.npz"


def load_cached(path: Path, key: str, shape: tuple[int, int]) -> dict[str, np.ndarray] | None:
    """The arrays stored under ``key``, or ``None`` (no file, unreadable, another key, or a
    ``rotation`` of another ``shape``). An unreadable file is logged as a warning."""
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except Exception as exc:  # noqa: BLE001 - BadZipFile, zlib.error, EOFError, OSError...
        reason = " ".join(str(exc).split()) or type(exc).__name__
        _log.warning("registration cache %s unreadable (%s); recomputing", path, reason)
        return None
    if str(data.get("key", "")) != key or data.get("rotation", np.zeros(0)).shape != shape:
        return None
    return data


def save_cached(path: Path, **arrays: Any) -> None:
    """Write ``arrays`` to ``path`` atomically (unique temporary file + rename)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}-", suffix=".npz")
    try:
        with os.fdopen(fd, "wb") as fh:
            np.savez(fh, **arrays)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
