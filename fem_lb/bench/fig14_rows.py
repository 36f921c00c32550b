"""Fig. 14 rows: the m sweeps, variants and dynamic check around :mod:`fem_lb.bench.fig14`.

``fig14_rows`` is what ``bench/fig14.py`` plots and tabulates. The sweeps are collective over
``COMM_WORLD`` (:func:`~fem_lb.bench.fig14.run_case`); the dynamic check is serial.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from mpi4py import MPI

from fem_lb.bench.fig14 import M_VALUES, errors, fig14_scene, pipeline_step, run_case, settle
from fem_lb.simulation import Simulation

__all__ = [
    "DYN_H",
    "DYN_STEPS",
    "OTHER_H",
    "QUICK_M_VALUES",
    "VARIANTS",
    "dynamic_check",
    "fig14_rows",
    "sweep",
]

#: the example on another mesh (the realistic case: registered eigenfunctions)
OTHER_H = 0.2
#: dynamic cross-check: backward-Euler steps of DYN_H from rest, pipeline only
DYN_STEPS, DYN_H = 600, 0.05
#: the m values of ``--quick``
QUICK_M_VALUES = (2, 14, 30)
#: variants at m = 14: name -> keywords of :func:`~fem_lb.bench.fig14.fig14_scene`
VARIANTS = {
    "alpha = 1": {"alpha": 1.0},
    "alpha = 3": {"alpha": 3.0},
    "alpha = 30": {"alpha": 30.0},
    "rotation_invariant = true": {"rotation_invariant": True},
    "twist 45 + bend 45": {"twist": 45.0, "bend": 45.0},
    "linear material": {"model": "linear"},
}


def _line(r: dict[str, Any]) -> str:
    return (
        f"m={r['m']:2d} max {r['max']:.4f} max_t {r['max_t']:.4f} mnorm {r['mnorm']:.4f} "
        f"trunc {r['trunc_max']:.4f}/{r['trunc_mnorm']:.4f} its {r['iterations']} "
        f"res {r['residual']:.1e} {r['seconds']:.1f} s"
    )


def _quiet(line: str) -> None:
    pass


def sweep(
    ms: Sequence[int], log: Callable[[str], None] = _quiet, **scene_kw: Any
) -> tuple[list[dict[str, Any]], dict[int, np.ndarray]]:
    """:func:`~fem_lb.bench.fig14.run_case` for every m: the rows and the settled surfaces."""
    rows, surfaces = [], {}
    for m in ms:
        case = run_case(m, cache_dir=False, **scene_kw)
        rows.append(case["row"])
        surfaces[m] = case["surface"]
        log(_line(case["row"]))
    return rows, surfaces


def dynamic_check(m: int = 14) -> dict[str, Any]:
    """The pure pipeline (no static iteration): :data:`DYN_STEPS` backward-Euler steps from
    rest, its errors, and its distance to the state settled from there. Serial."""
    sim = Simulation(fig14_scene(m), MPI.COMM_SELF, cache_dir=False)
    t0 = time.perf_counter()
    u = sim.body.displacement()
    moves = []
    for _ in range(DYN_STEPS):
        new = pipeline_step(sim, u, DYN_H)
        moves.append(float(np.abs(new - u).max()))
        u = new
    seconds = time.perf_counter() - t0
    x_dyn = sim.coupling.sample(u)
    out = {"m": m, "steps": DYN_STEPS, "h": DYN_H, "seconds": seconds, **errors(sim, x_dyn)}
    out["last_move"] = moves[-1]
    st = settle(sim, 1.0)  # from the dynamic end state: the same fixed point?
    scale = float(np.linalg.norm(x_dyn - sim.coupling.x_rest, axis=1).max())
    out["distance_to_settled"] = float(
        np.linalg.norm(sim.coupling.sample(st.u) - x_dyn, axis=1).max() / scale
    )
    return out


def fig14_rows(*, quick: bool = False, log: Callable[[str], None] = _quiet) -> dict[str, Any]:
    """The Fig. 14 experiment: m sweeps on the object's mesh and on another mesh.

    Args:
        quick: :data:`QUICK_M_VALUES` only, no variants and no dynamic check.
        log: Called with a progress line after each case.

    Returns:
        ``m_values``, the rows ``same_mesh`` and ``other_mesh``, ``m14_vs_m30`` and
        ``other_m14_vs_m30`` (max vertex distance of the settled surfaces relative to the max
        example displacement), ``variants`` (name -> row at m = 14), ``dynamic`` (without
        ``quick``) and ``seconds``.
    """
    ms = QUICK_M_VALUES if quick else M_VALUES
    t0 = time.perf_counter()
    res: dict[str, Any] = {"m_values": list(ms)}
    log("same mesh, alpha = 10")
    res["same_mesh"], surf = sweep(ms, log)
    scale = res["same_mesh"][0]["max_displacement"]
    res["m14_vs_m30"] = float(np.linalg.norm(surf[14] - surf[30], axis=1).max() / scale)
    log(f"m = 14 vs m = 30: {res['m14_vs_m30']:.4f}")
    log(f"example on another mesh (h = {OTHER_H}), alpha = 10")
    res["other_mesh"], surf_o = sweep(ms, log, example_h=OTHER_H)
    res["other_m14_vs_m30"] = float(np.linalg.norm(surf_o[14] - surf_o[30], axis=1).max() / scale)
    variants = {}
    if not quick:
        for name, kw in VARIANTS.items():
            log(name)
            variants[name] = sweep((14,), log, **kw)[0][0]
        log("dynamic check")
        res["dynamic"] = dynamic_check(14)
        log(str(res["dynamic"]))
    res["variants"] = variants
    res["seconds"] = time.perf_counter() - t0
    return res
