"""Checkpoints of a run: everything the next step depends on, in one atomic ``.npz``.

A checkpoint holds the body state (``u_n``, ``v_n``, the last acceleration of the
extrapolated predictor, ``t``) gathered to rank 0 in input vertex order, so it does not
depend on DOLFINx's partition; the centroid of the trigger test, the step records and
example-set switches; and every example set's warm-start state with the active set of
each interpolator. Rank 0 writes it (unique temporary name, then rename) and every rank
reads it back. A checkpoint records the sha256 of the scene file and the rank count and is
refused by a run with another scene or rank count. Collective: :func:`write_checkpoint`,
:func:`read_checkpoint`, :func:`restore_checkpoint`.

It is a plain numpy file rather than adios4dolfinx (not installed) because the state is
small (three ``(N, 3)`` arrays and the shape-space warm state, which is not a DOLFINx
function at all) and the rank-0 layout makes a resumed run independent of the partition.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from fem_lb.interpolation import ExampleInterpolator, WarmState
from fem_lb.io import atomic_file
from fem_lb.parallel import on_root
from fem_lb.scene import Scene
from fem_lb.simulation.output import StepRecord

if TYPE_CHECKING:
    from fem_lb.simulation.core import Simulation

__all__ = [
    "CHECKPOINT_VERSION",
    "read_checkpoint",
    "restore_checkpoint",
    "scene_digest",
    "write_checkpoint",
]

#: Format version of the checkpoint files.
CHECKPOINT_VERSION = 1
_WARM = tuple(f.name for f in dataclasses.fields(WarmState))


def scene_digest(scene: Scene) -> str:
    """sha256 of the scene file's bytes (a scene without a file: of its tables)."""
    if scene.path.is_file():
        return hashlib.sha256(scene.path.read_bytes()).hexdigest()
    text = json.dumps(scene.to_dict(), sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def _interpolators(sim: Simulation) -> dict[str, ExampleInterpolator]:
    interp = sim.interpolator
    if interp is None:
        return {}
    if isinstance(interp, ExampleInterpolator):
        return {"": interp}
    return dict(interp.interpolators)


def _state_arrays(sim: Simulation) -> dict[str, np.ndarray]:
    """The body state in input order on every rank. Collective."""
    st = sim.body.state
    order = st.order
    out = {
        "u_n": st.gather(st.u_n.x.array.reshape(-1, 3)),
        "v_n": st.gather(st.v_n.x.array.reshape(-1, 3)),
    }
    if st.acceleration is not None:
        out["acceleration"] = order.gather(st.acceleration.reshape(-1, 3))
    return out


def write_checkpoint(sim: Simulation, path: str | os.PathLike, digest: str) -> None:
    """Write ``sim``'s state to ``path`` atomically. Collective.

    Args:
        sim: The simulation, at a step boundary.
        path: The ``.npz`` file.
        digest: :func:`scene_digest` of the scene.

    Raises:
        OSError: The file cannot be written (on every rank).
    """
    arrays = _state_arrays(sim)  # collective: before rank 0 writes
    target = Path(path)

    def write() -> None:
        sets: dict[str, str] = {}
        gn_age: dict[str, int] = {}
        for key, it in _interpolators(sim).items():
            sets[key] = it.current_set
            for name in it.set_names:
                ws = it.example_set(name).state
                gn_age[f"{key}/{name}"] = int(ws.gn_age)
                for f in _WARM:
                    value = getattr(ws, f)
                    if isinstance(value, np.ndarray):
                        arrays[f"warm/{key}/{name}/{f}"] = value
        meta = {
            "version": CHECKPOINT_VERSION,
            "scene": digest,
            "ranks": sim.comm.size,
            "n_vertices": int(sim.points.shape[0]),
            "t": float(sim.body.t),
            "steps": len(sim.records),
            "sets": sets,
            "gn_age": gn_age,
            "switches": [list(s) for s in sim.switches],
            "records": [dataclasses.asdict(r) for r in sim.records],
        }
        arrays["centroid"] = np.asarray(sim.centroid())
        with atomic_file(target, ".part.npz") as fh:
            np.savez(fh, meta=np.array(json.dumps(meta)), **arrays)

    on_root(sim.comm, write)


def read_checkpoint(
    path: str | os.PathLike, comm: Any, digest: str, n_vertices: int
) -> dict[str, Any]:
    """Rank 0 reads and checks a checkpoint; every rank gets its contents. Collective.

    Raises:
        OSError: No checkpoint, or it cannot be read.
        ValueError: A checkpoint of another scene file, rank count, mesh or format.
    """
    target = Path(path)

    def read() -> dict[str, Any]:
        if not target.is_file():
            raise OSError(f"{target}: no checkpoint to resume from (run without --resume)")
        try:
            with np.load(target, allow_pickle=False) as z:
                data = {k: z[k] for k in z.files}
            meta = json.loads(str(data.pop("meta")))
        except Exception as exc:  # noqa: BLE001 - one line for any unreadable file
            raise OSError(f"{target}: unreadable checkpoint ({exc})") from exc
        why = None
        if meta.get("version") != CHECKPOINT_VERSION:
            why = f"format {meta.get('version')}, not {CHECKPOINT_VERSION}"
        elif meta.get("scene") != digest:
            why = "another scene file (its sha256 differs)"
        elif meta.get("ranks") != comm.size:
            why = f"{meta.get('ranks')} MPI rank(s), this run has {comm.size}"
        elif meta.get("n_vertices") != n_vertices:
            why = f"a mesh of {meta.get('n_vertices')} vertices, not {n_vertices}"
        if why is not None:
            raise ValueError(f"{target}: checkpoint of {why}; run without --resume")
        data["meta"] = meta
        return data

    return on_root(comm, read, share=True)


def restore_checkpoint(sim: Simulation, data: dict[str, Any]) -> None:
    """Put a :func:`read_checkpoint` result into ``sim`` (every rank). Collective."""
    meta = data["meta"]
    st = sim.body.state
    st.u_n.x.array[:] = st.scatter(data["u_n"], "displacement")
    st.u.x.array[:] = st.u_n.x.array
    st.v_n.x.array[:] = st.scatter(data["v_n"], "velocity")
    acc = data.get("acceleration")
    st.acceleration = None if acc is None else st.scatter(acc, "acceleration")
    st.t = float(meta["t"])
    sim.body.stepper.operator.forget_jacobian()
    for key, it in _interpolators(sim).items():
        it.use_set(meta["sets"][key])  # first: a switch forgets the warm state
        for name in it.set_names:
            ws = WarmState(gn_age=int(meta["gn_age"].get(f"{key}/{name}", 0)))
            for f in _WARM:
                arr = data.get(f"warm/{key}/{name}/{f}")
                if arr is not None:
                    setattr(ws, f, np.array(arr))
            it.example_set(name).state = ws
    sim.resume_from(
        [StepRecord(**{**r, "weights": tuple(r["weights"])}) for r in meta["records"]],
        [(int(s), str(n)) for s, n in meta["switches"]],
        np.asarray(data["centroid"]),
    )
