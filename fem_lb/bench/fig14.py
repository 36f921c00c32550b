"""Fig. 14 kernel: steady-state error of the simulated bar against the eigenfunction count.

Usage: ``run_case(m, comm)`` builds the scene's :class:`~fem_lb.simulation.Simulation`,
settles it and measures its errors (collective). The experiment, the steady-state
iteration and the error definitions: docs/design/simulation.md, section "Fig. 14".
"""

from __future__ import annotations

import os
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from mpi4py import MPI

from fem_lb.body import StepError
from fem_lb.scene import Scene, parse_scene
from fem_lb.simulation import Simulation

__all__ = [
    "LENGTH",
    "M_VALUES",
    "Settled",
    "errors",
    "example_pose",
    "fig14_scene",
    "pipeline_step",
    "run_case",
    "settle",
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
    **scene_kw: Any,
) -> dict[str, Any]:
    """One row: build, settle, measure. Collective.

    Args:
        m: Eigenfunctions.
        comm: Communicator (default ``COMM_WORLD``).
        cache_dir: Registration cache (as :class:`~fem_lb.simulation.Simulation`'s).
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
    st = settle(sim, scale)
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
