"""Fig. 14 kernel: steady-state error of the simulated bar against the eigenfunction count.

Usage: ``run_case(m, comm)`` builds the scene's :class:`~fem_lb.simulation.Simulation`,
settles it and measures its errors (collective); ``fig14_rows`` runs the m sweeps, the
variants and the dynamic check that ``bench/fig14.py`` plots. The experiment, the steady-state
iteration and the error definitions: docs/design/simulation.md, section "Fig. 14".
"""

from __future__ import annotations

import os
import time
import tomllib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from mpi4py import MPI

from fem_lb.body import StepError
from fem_lb.scene import Scene, parse_scene
from fem_lb.simulation import Simulation

__all__ = [
    "DYN_H",
    "DYN_STEPS",
    "LENGTH",
    "M_VALUES",
    "OTHER_H",
    "QUICK_M_VALUES",
    "Settled",
    "VARIANTS",
    "dynamic_check",
    "errors",
    "example_pose",
    "fig14_rows",
    "fig14_scene",
    "pipeline_step",
    "run_case",
    "settle",
    "sweep",
    "truncation",
]


#: the paper's m values of Fig. 14 (2, 14, 30) and those in between
M_VALUES = (2, 6, 10, 14, 20, 30)
LENGTH = 4.0


def fig14_scene(
    m: int,
    *,
    alpha: float = 10.0,
    h: float = 0.25,
    example_h: float | None = None,
    twist: float = 90.0,
    bend: float = 90.0,
    rotation_invariant: bool = False,
    model: str = "stable_neo_hookean",
    E: float = 1.0e6,
) -> Scene:
    """The Fig. 14 scene (docs/design/simulation.md); ``example_h``: example on another mesh
    size (registered, ``"coupled"``), default the object's own mesh (identity)."""
    ex_h = h if example_h is None else example_h
    text = f"""
[object]
generator = "cuboid_bar"
params = {{ length = {LENGTH}, width = 1.0, height = 1.0, h = {h} }}
[material]
model = "{model}"
E = {E}
nu = 0.3
rho = 1000.0
[shape_space]
m = {m}
alpha = {alpha}
rotation_invariant = {str(rotation_invariant).lower()}
registration = "coupled"
[[examples]]
generator = "cuboid_bar"
params = {{ length = {LENGTH}, width = 1.0, height = 1.0, h = {ex_h} }}
deform = {{ type = "twist_bend", twist = {twist}, bend = {bend}, axis = "y" }}
[[dirichlet]]
region = {{ box = [[-0.01, -1.0, -1.0], [0.01, 1.0, 1.0]] }}
"""
    return parse_scene(tomllib.loads(text), Path(f"fig14_m{m}.toml"))


def pipeline_step(sim: Simulation, u: np.ndarray, h: float | None) -> np.ndarray:
    """:meth:`Simulation.step` items 1-4 from displacement ``u``: the simulation's
    :meth:`ExampleControl.update <fem_lb.control.ExampleControl.update>` (interpolation,
    target ``u + T d_s``), then one backward-Euler step of ``h`` (velocity kept) or, for
    ``h = None``, :meth:`SoftBody.solve_static`. Returns the new displacement. Collective."""
    body = sim.body
    body.set_target_displacement(sim.control.update(u))
    if h is None:
        body.set_state(displacement=u)
        body.solve_static()
    else:
        body.step(h)
    return body.displacement()


@dataclass
class Settled:
    """Result of :func:`settle`.

    Attributes:
        u: Steady displacement ``(N, 3)``.
        steps: Dynamic steps taken (start and fallbacks).
        iterations: Quasi-static iterations (evaluations of :math:`G`).
        residual: Last :math:`\\max|G(u) - u|` / max example displacement.
        converged: ``residual <= tol``.
        seconds: Wall time.
        history: Residual of every iteration.
    """

    u: np.ndarray
    steps: int
    iterations: int
    residual: float
    converged: bool
    seconds: float
    history: list[float] = field(default_factory=list)


def settle(
    sim: Simulation,
    scale: float,
    *,
    h_dynamic: float = 0.05,
    dynamic_steps: int = 40,
    depth: int = 12,
    max_iter: int = 400,
    tol: float = 1e-8,
) -> Settled:
    """Steady state of ``sim`` from rest (docs/design/simulation.md). Collective.

    Args:
        sim: The :class:`~fem_lb.simulation.Simulation` (at rest).
        scale: Displacement scale of the residual (the example's maximal displacement).
        h_dynamic: Step size of the dynamic start.
        dynamic_steps: Backward-Euler steps from rest before the quasi-static iteration.
        depth: Anderson acceleration depth.
        max_iter: Most quasi-static iterations.
        tol: Residual to reach (relative to ``scale``).
    """
    t0 = time.perf_counter()
    body = sim.body
    steps = 0

    def dynamic(u: np.ndarray, n: int) -> np.ndarray:
        nonlocal steps
        body.set_state(displacement=u, velocity=np.zeros_like(u))
        for _ in range(n):
            u = pipeline_step(sim, u, h_dynamic)
            steps += 1
        return u

    u = last = dynamic(body.displacement(), dynamic_steps)
    xs: list[np.ndarray] = []
    fs: list[np.ndarray] = []
    hist: list[float] = []
    for _ in range(max_iter):
        try:
            g = pipeline_step(sim, u, None)
        except StepError:  # an extrapolated state the static solve cannot leave
            xs, fs = [], []
            u = last = dynamic(last, 5)
            continue
        r = (g - u).ravel()
        hist.append(float(np.abs(r).max()) / scale)
        last = g
        if hist[-1] <= tol:
            break
        xs.append(g.ravel())
        fs.append(r)
        if len(fs) > depth + 1:
            xs.pop(0)
            fs.pop(0)
        if len(fs) == 1:
            u = g
            continue
        d_f = np.diff(np.array(fs), axis=0).T
        d_x = np.diff(np.array(xs), axis=0).T
        gamma = np.linalg.lstsq(d_f, r, rcond=None)[0]
        u = (g.ravel() - d_x @ gamma).reshape(g.shape)
    body.set_state(displacement=last, velocity=np.zeros_like(last))
    res = hist[-1] if hist else float("inf")
    return Settled(last, steps, len(hist), res, res <= tol, time.perf_counter() - t0, hist)


def example_pose(sim: Simulation) -> tuple[np.ndarray, np.ndarray]:
    """``(rest, example)`` positions of the body's eigen-surface vertices: the analytic
    example pose on the object's own surface (the reference of every error)."""
    x_rest = sim.coupling.x_rest
    deform = sim.scene.examples[0].source.deform
    return x_rest, deform.apply(x_rest, LENGTH)


def errors(sim: Simulation, x: np.ndarray) -> dict[str, float]:
    """Errors of surface positions ``x`` against the example (docs/design/simulation.md)."""
    x_rest, x_ex = example_pose(sim)
    mass = sim.basis.mass
    w = np.asarray(mass.sum(axis=0)).ravel()
    w /= w.sum()

    def m_norm(a):
        return float(np.sqrt(np.einsum("ij,ij->", a, mass @ a)))

    u_ex = x_ex - x_rest
    u_ex_t = u_ex - w @ u_ex
    e = x - x_ex
    e_t = e - w @ e
    emax = float(np.linalg.norm(e_t, axis=1).max())
    return {
        "max": emax / float(np.linalg.norm(u_ex, axis=1).max()),
        "max_t": emax / float(np.linalg.norm(u_ex_t, axis=1).max()),
        "mnorm": m_norm(e_t) / m_norm(u_ex_t),
    }


def truncation(sim: Simulation) -> np.ndarray:
    """Eq. 9 of the pipeline's example coefficients on the object (surface positions)."""
    return sim.basis.reconstruct_example(sim.interpolator.examples[0])


def run_case(
    m: int,
    comm: MPI.Intracomm | None = None,
    cache_dir: str | os.PathLike | bool | None = None,
    settle_kw: dict[str, Any] | None = None,
    **scene_kw: Any,
) -> dict[str, Any]:
    """One row: build, settle, measure. Collective.

    Args:
        m: Eigenfunctions.
        comm: Communicator (default ``COMM_WORLD``).
        cache_dir: Registration cache (as :class:`~fem_lb.simulation.Simulation`'s).
        settle_kw: Keyword arguments of :func:`settle` (its defaults if ``None``).
        **scene_kw: Keyword arguments of :func:`fig14_scene`.

    Returns:
        ``row`` (the errors and counts), ``surface`` (the settled surface positions) and
        ``sim``.
    """
    comm = comm or MPI.COMM_WORLD
    t0 = time.perf_counter()
    sim = Simulation(fig14_scene(m, **scene_kw), comm, cache_dir=cache_dir)
    setup = time.perf_counter() - t0
    x_rest, x_ex = example_pose(sim)
    scale = float(np.linalg.norm(x_ex - x_rest, axis=1).max())
    st = settle(sim, scale, **(settle_kw or {}))
    x = sim.coupling.sample(st.u)
    row = {"m": m, **errors(sim, x)}
    row.update({f"trunc_{k}": v for k, v in errors(sim, truncation(sim)).items()})
    row.update(
        steps=st.steps,
        iterations=st.iterations,
        residual=st.residual,
        converged=st.converged,
        seconds=st.seconds,
        setup_seconds=setup,
        max_displacement=scale,
        surface_vertices=int(sim.surface.n_vertices),
        dofs=int(sim.n_dofs),
    )
    return {"row": row, "surface": x, "sim": sim}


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
