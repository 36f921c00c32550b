"""Table 1 kernel: one simulation per row of the paper's Table 1, timed step by step.

Usage: ``table1_rows(quick=False)`` builds every row's scene (:data:`ROWS`; the bars as in
the ``step`` bench, the other models from the procedural stand-ins of ``fem_lb.meshes`` at
the paper's #DOFs, #V(obj) and #Eigen), runs it on ``COMM_SELF`` and returns the times of
the steps after a warm-up: ``t_interp`` and ``t_tot`` as mean and median, the paper's row
and the ratio. Serial (every rank runs every row on its own). Which rows use registered
eigenfunctions and which use ``registration = "none"``: docs/gallery/README.md.
"""

from __future__ import annotations

import copy
import statistics
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from mpi4py import MPI

from fem_lb.bench.step import SCENES as STEP_SCENES
from fem_lb.scene import parse_scene
from fem_lb.simulation import Simulation

__all__ = [
    "PAPER",
    "QUICK_STEPS",
    "ROWS",
    "STEPS",
    "TARGET_SPEEDUP",
    "WARMUP",
    "run_row",
    "table1_rows",
    "table1_scene",
]

#: The paper's Table 1: model -> (#DOFs, #V(obj), #Eigen, t_interp ms, t_tot ms).
PAPER: dict[str, tuple[int, int, int, float, float]] = {
    "Gorilla": (4659, 2225, 5, 227.3, 247.6),
    "Armadillo": (7814, 3170, 5, 357.4, 396.5),
    "Bar (cuboid ex.)": (981, 682, 14, 51.2, 55.5),
    "Bar (cylindroid ex.)": (981, 5811, 15, 266.8, 271.6),
    "Stool": (1608, 11447, 3, 111.7, 121.4),
    "Teddy arms up": (2571, 11273, 6, 86.7, 105.2),
    "Teddy head down": (1773, 11273, 6, 70.3, 83.5),
    "Teddy local ex.": (1773, 11273, 6, 302.8, 313.7),
    "Cross": (4683, 682, 14, 564.1, 592.4),
    "Car": (2181, 9441, 4, 207.7, 221.6),
    "Plane": (7701, 4728, 5, 340.6, 424.9),
    "E": (6501, 4199, 4, 186.9, 232.7),
    "G": (3129, 5633, 4, 335.0, 351.5),
    "2": (2364, 4467, 4, 318.6, 328.3),
    "0": (2445, 4430, 4, 301.7, 314.4),
    "1": (2421, 2995, 4, 177.8, 189.9),
    "4": (4887, 3365, 4, 272.9, 303.6),
}
#: Target: every row at least this many times faster than the paper's t_tot (by the mean).
TARGET_SPEEDUP = 10.0
#: Timed steps per row (``--quick``: :data:`QUICK_STEPS`), after :data:`WARMUP` steps.
STEPS, QUICK_STEPS, WARMUP = 50, 12, 2

_MATERIAL = {"model": "stable_neo_hookean", "E": 1.0e6, "nu": 0.3, "rho": 1000.0}
_TIME = {"h": 0.005, "steps": STEPS}


def _doc(obj: dict, m: int, examples: list[dict], **extra: Any) -> dict[str, Any]:
    """A scene document: object, material, shape space (m, registration none), examples."""
    ss = {"m": m, "alpha": 0.5, "registration": extra.pop("registration", "none")}
    ss.update(extra.pop("shape_space", {}))
    doc = {"object": obj, "material": dict(_MATERIAL), "shape_space": ss, "examples": examples,
           "time": dict(_TIME), "gravity": {"g": [0.0, 0.0, -9.81]}}  # fmt: skip
    doc.update(extra)
    return doc


def _gen(name: str, h: float, **params: float) -> dict[str, Any]:
    return {"generator": name, "params": {**params, "h": h}}


def _obj(name: str, h: float, surface_h: float, **params: float) -> dict[str, Any]:
    return {**_gen(name, h, **params), "surface_h": surface_h}


def _bar_cuboid() -> dict[str, Any]:
    return copy.deepcopy(STEP_SCENES["bar"])


def _bar_cylindroid() -> dict[str, Any]:
    doc = copy.deepcopy(STEP_SCENES["bar"])
    doc["object"]["surface_h"] = 0.0625  # ~5811 eigen-surface vertices
    doc["shape_space"]["m"] = 15
    doc["examples"] = [{**_gen("cylinder_bar", 0.2, length=4.0, radius=0.5),
                        "deform": {"type": "twist", "angle": 90.0, "axis": "x"}}]  # fmt: skip
    return doc


def _stool_boxes() -> list[dict[str, Any]]:
    """Seat and the four legs (quadrants below the seat) on both stools (rest positions)."""
    boxes = [[[-1.0, -1.0, 0.8], [1.0, 1.0, 1.0]]]
    for sx, sy in ((1, 1), (-1, 1), (-1, -1), (1, -1)):
        lo = [min(0.0, sx * 1.0), min(0.0, sy * 1.0), -0.1]
        hi = [max(0.0, sx * 1.0), max(0.0, sy * 1.0), 0.79]
        boxes.append([lo, hi])
    return [{"object": {"box": b}, "example": {"box": b}} for b in boxes]


def _stool() -> dict[str, Any]:
    ex = {**_gen("square_stool", 0.07, leg_bend=35.0), "correspondences": _stool_boxes()}
    return _doc(_obj("round_stool", 0.13, 0.0183), 3, [ex], registration="coupled",
                ground={"height": 0.0, "friction": 0.3},
                spheres=[{"radius": 0.3, "path": {"type": "keyframes", "times": [0.0, 1.0],
                          "positions": [[0.0, 0.0, 1.3], [0.0, 0.0, 0.95]]}}])  # fmt: skip


def _teddy(dofs_h: float, pose: dict[str, float], local: bool = False) -> dict[str, Any]:
    ex = _gen("teddy", 0.045, **pose)
    arms = {"box": [[-1.0, -0.3, 0.45], [1.0, 0.3, 0.9]]}
    extra: dict[str, Any] = {
        "ground": {"height": 0.0},
        "forces": [
            {"region": arms, "force": [0.0, 0.0, 3.0e4], "t_start": 0.0, "t_end": 0.2}
        ],  # fmt: skip
    }
    if local:
        extra["regions"] = [
            {"name": "left", "box": [[0.0, -1.0, -1.0], [1.0, 1.0, 2.0]], "examples": [0]},
            {"name": "right", "box": [[-1.0, -1.0, -1.0], [0.0, 1.0, 2.0]], "examples": [0]},
        ]
    if local:  # registered (see the armadillo row): unregistered, its first step fails
        extra["registration"] = "coupled"
    return _doc(_obj("teddy", dofs_h, 0.0127), 6, [ex], **extra)


def _cross() -> dict[str, Any]:
    """scenes/fig05_cross.toml at the paper's sizes (global example, see its comment): the
    automatic correspondences, as the scene (slab boxes through the thickness cannot see the
    modes across it, and the registration gate refuses them)."""
    ex = _gen("cross", 0.1, twist=60.0, vertical_twist=45.0)
    return _doc(_obj("cross", 0.0858, 0.132), 14, [ex], registration="coupled",
                dirichlet=[{"region": {"box": [[-0.21, -1.0, -0.21], [0.21, 1.0, 0.21]]}}],
                forces=[{"region": {"box": [[0.8, -1, -1], [1.01, 1, 1]]},
                         "force": [-2.0e3, 0.0, 0.0], "t_end": 0.25},
                        {"region": {"box": [[-1.01, -1, -1], [-0.8, 1, 1]]},
                         "force": [2.0e3, 0.0, 0.0], "t_end": 0.25}])  # fmt: skip


def _car() -> dict[str, Any]:
    return _doc(_obj("sports_car", 0.127, 0.0283), 4, [_gen("sports_car", 0.1, arc=30.0)],
                ground={"height": 0.0},
                walls=[{"normal": [1.0, 0.0, 0.0], "offset": -1.2}],
                forces=[{"region": {"box": [[-2, -2, -1], [2, 2, 2]]},
                         "force": [-3.0e3, 0.0, 0.0]}])  # fmt: skip


def _plane() -> dict[str, Any]:
    examples = [{**_gen("bird", 0.06, flap=30.0), "set": "takeoff"},
                {**_gen("fish", 0.06, bend=40.0), "set": "turn"}]  # fmt: skip
    return _doc(_obj("toy_plane", 0.0499, 0.032), 5, examples,
                gravity={"g": [0.0, 0.0, 0.0]},
                forces=[{"region": {"box": [[-2, -2, -1], [2, 2, 1]]},
                         "force": [-2.0e3, 0.0, 0.0]}],
                triggers=[{"when": {"centroid_axis": "x", "crosses": -0.002,
                                    "direction": "down"},
                           "then": {"example_set": "turn"}}])  # fmt: skip


def _creature(name: str, h: float, surface_h: float, registration: str = "none") -> dict[str, Any]:
    ex = _gen(name, 0.05, arm_raise=60.0, leg_spread=15.0)
    return _doc(_obj(name, h, surface_h), 5, [ex], ground={"height": -0.05},
                registration=registration)  # fmt: skip


#: glyph -> (generator, tet h, surface h, pose of the example, crushed with the bottom fixed)
_LETTERS = {
    "E": ("letter_e", 0.049, 0.0288, {"lean": 30.0}, True),
    "G": ("letter_g", 0.0673, 0.0242, {"lean": 40.0}, False),
    "2": ("digit_2", 0.0743, 0.0265, {"twist": 60.0}, True),
    "0": ("digit_0", 0.0694, 0.0246, {"twist": 90.0}, False),
    "1": ("digit_1", 0.0639, 0.0272, {"lean": 30.0}, True),
    "4": ("digit_4", 0.05, 0.0282, {"twist": 45.0}, False),
}


def _letter(glyph: str) -> dict[str, Any]:
    gen, h, sh, pose, crushed = _LETTERS[glyph]
    extra: dict[str, Any] = {"ground": {"height": -0.05 if not crushed else 0.0}}
    if crushed:  # bottom fixed, a heavy ball comes down on it
        extra["dirichlet"] = [{"region": {"box": [[-1.0, -1.0, -0.01], [2.0, 1.0, 0.01]]}}]
        extra["spheres"] = [{"radius": 0.3, "path": {"type": "linear", "start": [0.4, 0.0, 1.35],
                                                    "velocity": [0.0, 0.0, -0.5]}}]  # fmt: skip
    return _doc(_obj(gen, h, sh), 4, [_gen(gen, 0.06, **pose)], **extra)


#: model (the paper's row name) -> scene document builder.
ROWS: dict[str, Callable[[], dict[str, Any]]] = {
    "Gorilla": lambda: _creature("gorilla", 0.0801, 0.0518),
    # registered automatically: unregistered, the free armadillo's Green-strain control
    # pulls it at rest towards a distorted reconstruction its first step cannot solve (the
    # gorilla's pose is too far for the automatic correspondences)
    "Armadillo": lambda: _creature("armadillo", 0.0524, 0.0388, registration="coupled"),
    "Bar (cuboid ex.)": _bar_cuboid,
    "Bar (cylindroid ex.)": _bar_cylindroid,
    "Stool": _stool,
    "Teddy arms up": lambda: _teddy(0.06, {"arms_up": 80.0}),
    "Teddy head down": lambda: _teddy(0.0705, {"head_down": 35.0}),
    "Teddy local ex.": lambda: _teddy(0.0705, {"arms_up": 80.0}, local=True),
    "Cross": _cross,
    "Car": _car,
    "Plane": _plane,
    **{g: (lambda g=g: _letter(g)) for g in _LETTERS},
}


def table1_scene(model: str, steps: int = STEPS) -> Any:
    """The :class:`~fem_lb.scene.Scene` of a Table 1 row with ``steps`` steps, no output."""
    if model not in ROWS:
        raise ValueError(f"table1: unknown model {model!r} (one of {', '.join(ROWS)})")
    doc = ROWS[model]()
    doc["time"] = {"h": 0.005, "steps": steps}
    doc["output"] = {"vtx": False, "png": False, "csv": False}
    return parse_scene(doc, Path(f"table1_{model}.toml"))


def run_row(model: str, steps: int = STEPS, warmup: int = WARMUP) -> dict[str, Any]:
    """Build and run one row on ``COMM_SELF``; its sizes and step times (ms).

    Returns:
        The JSON row: ``model``, ``dofs``, ``surface_vertices``, ``eigen``,
        ``t_interp_mean_ms``, ``t_interp_median_ms``, ``t_tot_mean_ms``,
        ``t_tot_median_ms`` (wall times of the step records), ``t_tot_cpu_mean_ms`` and
        ``t_tot_cpu_median_ms`` (CPU time of this process per step), ``paper_*``,
        ``speedup_mean`` (paper t_tot / mean t_tot) and ``speedup_cpu_mean``, the relative
        DOF difference, ``setup_s`` and the ``steps`` timed.
    """
    t0 = time.perf_counter()
    sim = Simulation(table1_scene(model, steps + warmup), MPI.COMM_SELF, cache_dir=False,
                     progress=False)  # fmt: skip
    setup = time.perf_counter() - t0
    cpu = []  # CPU seconds of this process per step: what the shared machine's load hides
    for _ in range(steps + warmup):
        c0 = time.process_time()
        sim.step()
        cpu.append(1e3 * (time.process_time() - c0))
    timed = sim.records[warmup:]
    cpu = cpu[warmup:]
    dofs, nv, m, p_interp, p_tot = PAPER[model]
    t_tot = [r.t_tot_ms for r in timed]
    t_int = [r.t_interp_ms for r in timed]
    row = {
        "model": model,
        "dofs": int(sim.n_dofs),
        "surface_vertices": int(sim.surface.n_vertices),
        "eigen": int(sim.basis.m),
        "t_interp_mean_ms": statistics.fmean(t_int),
        "t_interp_median_ms": statistics.median(t_int),
        "t_tot_mean_ms": statistics.fmean(t_tot),
        "t_tot_median_ms": statistics.median(t_tot),
        "t_tot_cpu_mean_ms": statistics.fmean(cpu),
        "t_tot_cpu_median_ms": statistics.median(cpu),
        "paper_dofs": dofs,
        "paper_surface_vertices": nv,
        "paper_eigen": m,
        "paper_t_interp_ms": p_interp,
        "paper_t_tot_ms": p_tot,
        "dofs_rel": sim.n_dofs / dofs - 1.0,
        "steps": len(timed),
        "setup_s": setup,
        "registration": sim.scene.shape_space.registration,
    }
    row["speedup_mean"] = p_tot / row["t_tot_mean_ms"]
    row["speedup_cpu_mean"] = p_tot / row["t_tot_cpu_mean_ms"]
    row["met"] = row["speedup_mean"] >= TARGET_SPEEDUP
    return row


def table1_rows(*, quick: bool = False, models: list[str] | None = None,
                log: Callable[[str], None] | None = None) -> dict[str, Any]:  # fmt: skip
    """Every row of :data:`ROWS` (or ``models``). Serial on every rank.

    Args:
        quick: Time :data:`QUICK_STEPS` steps instead of :data:`STEPS`.
        models: Rows to run (default all 17).
        log: Called with one line per finished row.

    Returns:
        ``{"rows": [...], "steps": n, "target_speedup": 10}``.
    """
    steps = QUICK_STEPS if quick else STEPS
    rows = []
    for model in models or list(ROWS):
        row = run_row(model, steps)
        rows.append(row)
        if log is not None:
            log(f"{model}: {row['dofs']} DOFs, {row['surface_vertices']} V, "
                f"m={row['eigen']}, t_tot mean {row['t_tot_mean_ms']:.2f} ms "
                f"(x{row['speedup_mean']:.1f})")  # fmt: skip
    return {"rows": rows, "steps": steps, "target_speedup": TARGET_SPEEDUP}
