"""The scene model: the validated scene and its top-level sections (frozen dataclasses).

The sections' parts live in :mod:`fem_lb.scene.sources` (meshes, regions, examples) and
:mod:`fem_lb.scene.environment` (obstacles, loads, triggers); the format is described in
``docs/design/scene.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fem_lb.body import DEFAULT_DT, MAX_HALVINGS
from fem_lb.forms.elasticity import model_names
from fem_lb.scene.constants import (
    BODY_SOLVER_KEYS,
    DEFAULT_CHECKPOINT_EVERY,
    INTERPOLATIONS,
    REGISTRATIONS,
    TRANSFERS,
)
from fem_lb.scene.environment import (
    Box,
    Dirichlet,
    Force,
    Gravity,
    Ground,
    Initial,
    Sphere,
    Spring,
    Torus,
    Trigger,
    Wall,
)
from fem_lb.scene.fields import (
    MAX_DT,
    MAX_DURATION,
    MAX_STEPS,
    MIN_DT,
    FrozenMap,
    format_vec,
    key_field,
)
from fem_lb.scene.sources import Example, LocalRegion, ObjectSpec

__all__ = [
    "Material",
    "Output",
    "Scene",
    "ShapeSpace",
    "Time",
]


@dataclass(frozen=True)
class Material:
    """``[material]``: elastic model and constants (SI units).

    Attributes:
        model: ``"stable_neo_hookean"``, ``"linear"`` or ``"stvk"``.
        E: Young's modulus (Pa).
        nu: Poisson's ratio.
        rho: Density (kg/m^3).
        mass_damping: Rayleigh mass coefficient :math:`a_m` (1/s; 0: none).
        stiffness_damping: Rayleigh stiffness coefficient :math:`a_k` (s; 0: none).
    """

    model: str = key_field("stable_neo_hookean", choices=model_names)
    E: float = key_field(1e7, gt=0.0)
    nu: float = key_field(0.3, ge=0.0, lt=0.5)
    rho: float = key_field(1000.0, gt=0.0)
    mass_damping: float = key_field(0.0, ge=0.0)
    stiffness_damping: float = key_field(0.0, ge=0.0)

    @property
    def damped(self) -> bool:
        """Whether the material has Rayleigh damping."""
        return self.mass_damping > 0 or self.stiffness_damping > 0


@dataclass(frozen=True)
class ShapeSpace:
    """``[shape_space]``: LB shape space and example control (paper Secs. 5, 6).

    Attributes:
        m: Number of eigenfunctions.
        alpha: Control stiffness scale.
        lumped: Lumped LB mass.
        degree: Lagrange degree (1, 2, 3) of the simulation's eigenfunctions (object and
            examples; paper Sec. 5.1 uses cubic); projected consistently (their P1 loads).
        rotation_invariant: Rotation-invariant interpolation (default on, also for clamped
            bodies; why: ``docs/design/scene.md``).
        transfer: ``"kernel"`` or ``"volumetric"`` surface->volume distribution.
        kernel_radius: Kernel support (``None``: the consumer's default).
        registration: ``"none"``, ``"signs"``, ``"procrustes"`` or ``"coupled"``.
        mu: Registration data-term weight.
        initial_set: Example set active at t = 0 (``None``: the first example's set).
        interpolation: ``"energy"`` (the weighted-energy target, Eq. 6) or ``"linear"`` (the
            linear blend of the examples' coefficients, the baseline of Fig. 4).
        parts: Named parts the eigen-surface is restricted to (the object's and every
            example's: the triangles with all corners in them); empty: the whole surface.
            The whole body is simulated; the other parts follow through its elasticity and
            the spread of the control's displacement.
    """

    m: int = key_field(14, ge=1)
    alpha: float = key_field(1.0, ge=0.0)
    lumped: bool = False
    degree: int = key_field(1, ge=1)
    rotation_invariant: bool = True
    transfer: str = key_field("kernel", choices=TRANSFERS)
    kernel_radius: float | None = key_field(None, gt=0.0)
    registration: str = key_field("coupled", choices=REGISTRATIONS)
    mu: float = key_field(1.0, gt=0.0)
    initial_set: str | None = None
    interpolation: str = key_field("energy", choices=INTERPOLATIONS)
    parts: tuple[str, ...] = ()


@dataclass(frozen=True)
class Time:
    """``[time]``: backward-Euler stepping.

    Attributes:
        h: Time step (s).
        duration: Simulated time (s), or ``None`` when :attr:`steps` is given.
        steps: Number of steps, or ``None`` when :attr:`duration` is given.
        max_halvings: Step halvings allowed before a step is given up.
    """

    h: float = key_field(DEFAULT_DT, gt=0.0, ge=MIN_DT, lt=MAX_DT)
    duration: float | None = key_field(1.0, gt=0.0, lt=MAX_DURATION)
    steps: int | None = key_field(None, ge=1, le=MAX_STEPS)
    max_halvings: int = key_field(MAX_HALVINGS, ge=0)

    @property
    def n_steps(self) -> int:
        """Number of steps: :attr:`steps`, or ``duration / h`` rounded up (1e-9 slack)."""
        if self.steps is not None:
            return self.steps
        return max(1, math.ceil(self.duration / self.h - 1e-9))

    @property
    def t_end(self) -> float:
        """End time ``n_steps * h``."""
        return self.n_steps * self.h

    def to_dict(self) -> dict[str, Any]:
        """The ``[time]`` table."""
        out: dict[str, Any] = {"h": self.h}
        if self.steps is not None:
            out["steps"] = self.steps
        else:
            out["duration"] = self.duration
        out["max_halvings"] = self.max_halvings
        return out


@dataclass(frozen=True)
class Output:
    """``[output]``.

    Attributes:
        dir: Output directory (relative: to the working directory at run time).
        vtx: Write VTX (.bp).
        png: Write PNG frames.
        csv: Write a CSV log.
        every: Frame stride.
        checkpoint_every: Write a checkpoint (``fem-lb run --resume``) every this many
            steps (0: only when the run stops).
    """

    dir: Path
    vtx: bool = True
    png: bool = True
    csv: bool = True
    every: int = key_field(1, ge=1)
    checkpoint_every: int = key_field(DEFAULT_CHECKPOINT_EVERY, ge=0)

    def to_dict(self) -> dict[str, Any]:
        """The ``[output]`` table."""
        return {
            "dir": self.dir.as_posix(),
            "vtx": self.vtx,
            "png": self.png,
            "csv": self.csv,
            "every": self.every,
            "checkpoint_every": self.checkpoint_every,
        }


@dataclass(frozen=True)
class Scene:
    """A validated scene (the file format: ``docs/design/scene.md``).

    Attributes:
        path: The scene file (resolved; not compared).
        object: The simulated body.
        material: Elastic material (always present).
        shape_space: Shape-space parameters (always present; used when there are examples).
        examples: The examples (empty: no example control).
        regions: Local-example regions.
        time: Stepping.
        solver: PETSc options without prefix (``refresh_ratio`` not included).
        gravity: Gravity, or ``None``.
        ground: Ground plane, or ``None``.
        walls: Walls.
        spheres: Kinematic spheres.
        forces: User drags.
        dirichlet: Clamps.
        triggers: Example-set switches.
        output: Output settings.
        refresh_ratio: ``[solver] refresh_ratio``: a float, :data:`FULL_NEWTON`, or
            ``None`` when the scene does not set it (the body's default).
        velocity_tol: ``[solver] velocity_tol``: a float, ``"none"`` (no increment test),
            or ``None`` when the scene does not set it (the body's default).
        time_error_ratio: ``[solver] time_error_ratio``: a float (the Newton increment bound
            as a fraction of the step's time-error estimate), ``"none"`` (the velocity bound
            alone), or ``None`` when the scene does not set it (the body's default).
        initial: Initial placement and velocity, or ``None`` (at rest, in place).
        tori: Kinematic tori.
        boxes: Kinematic boxes (plates).
        springs: Handle springs (drags to a moving point).
    """

    path: Path = field(compare=False)
    object: ObjectSpec
    material: Material
    shape_space: ShapeSpace
    examples: tuple[Example, ...]
    regions: tuple[LocalRegion, ...]
    time: Time
    solver: FrozenMap
    gravity: Gravity | None
    ground: Ground | None
    walls: tuple[Wall, ...]
    spheres: tuple[Sphere, ...]
    forces: tuple[Force, ...]
    dirichlet: tuple[Dirichlet, ...]
    triggers: tuple[Trigger, ...]
    output: Output
    refresh_ratio: float | str | None = None
    velocity_tol: float | str | None = None
    time_error_ratio: float | str | None = None
    initial: Initial | None = None
    tori: tuple[Torus, ...] = ()
    boxes: tuple[Box, ...] = ()
    springs: tuple[Spring, ...] = ()

    @property
    def name(self) -> str:
        """The scene file's stem."""
        return self.path.stem

    @property
    def example_sets(self) -> dict[str, tuple[int, ...]]:
        """Set name -> example indices, in order of first appearance."""
        sets: dict[str, list[int]] = {}
        for i, ex in enumerate(self.examples):
            sets.setdefault(ex.set, []).append(i)
        return {k: tuple(v) for k, v in sets.items()}

    @property
    def initial_set(self) -> str | None:
        """The example set active at t = 0 (``None`` without examples)."""
        if self.shape_space.initial_set is not None:
            return self.shape_space.initial_set
        return self.examples[0].set if self.examples else None

    def active_terms(self) -> tuple[str, ...]:
        """Names of the terms/features the scene switches on, in assembly order."""
        terms = ["elasticity", "inertia"]
        checks = [
            ("damping", self.material.damped),
            ("gravity", self.gravity is not None),
            ("ground", self.ground is not None),
            ("walls", bool(self.walls)),
            ("spheres", bool(self.spheres)),
            ("tori", bool(self.tori)),
            ("boxes", bool(self.boxes)),
            ("forces", bool(self.forces)),
            ("springs", bool(self.springs)),
            ("dirichlet", bool(self.dirichlet)),
            ("examples", bool(self.examples)),
            ("local_regions", bool(self.regions)),
            ("triggers", bool(self.triggers)),
            ("initial", self.initial is not None),
        ]
        return tuple(terms + [name for name, on in checks if on])

    def describe(self) -> str:
        """A short human summary: object, material, stepping, active and inactive terms."""
        mat, tm, ss = self.material, self.time, self.shape_space
        surface = (
            "tet boundary" if self.object.surface_h is None else f"h={self.object.surface_h:g}"
        )
        lines = [
            f"scene {self.name} ({self.path})",
            f"  object: {self.object.source.describe()} [eigen surface: {surface}"
            + (f", parts {', '.join(ss.parts)}" if ss.parts else "")
            + "]",
            f"  material: {mat.model} E={mat.E:g} Pa nu={mat.nu:g} rho={mat.rho:g} kg/m^3"
            + (
                f" damping a_m={mat.mass_damping:g}/s a_k={mat.stiffness_damping:g} s"
                if mat.damped
                else ""
            ),
            f"  time: h={tm.h:g} s x {tm.n_steps} steps = {tm.t_end:g} s"
            f" (max {tm.max_halvings} halvings)",
        ]
        active = []
        for term in self.active_terms():
            if term == "gravity":
                active.append(f"gravity {format_vec(self.gravity.g)}")
            elif term == "ground":
                g = self.ground
                friction = f", mu_f={g.friction:g}" if g.friction > 0 else ", frictionless"
                active.append(f"ground z>={g.height:g} (kappa={g.kappa:g}{friction})")
            elif term == "initial":
                i = self.initial
                active.append(
                    f"initial v={format_vec(i.velocity)} w={format_vec(i.angular_velocity)}"
                    f" translate={format_vec(i.translate)}"
                    + (f" rotate {i.rotate.degrees:g} deg" if i.rotate is not None else "")
                )
            elif term in (
                "walls", "spheres", "tori", "boxes", "forces", "springs", "dirichlet", "triggers"
            ):  # fmt: skip
                active.append(f"{term} x{len(getattr(self, term))}")
            elif term == "examples":
                sets = ", ".join(f"{k} x{len(v)}" for k, v in self.example_sets.items())
                active.append(
                    f"examples [{sets}] (m={ss.m}, alpha={ss.alpha:g}, "
                    f"{ss.registration} registration, {ss.transfer} transfer)"
                )
            elif term == "local_regions":
                active.append(f"local regions {', '.join(r.name for r in self.regions)}")
            else:
                active.append(term)
        all_optional = ("gravity", "ground", "walls", "spheres", "tori", "boxes")
        all_optional += ("forces", "springs", "dirichlet")
        all_optional += ("examples", "local_regions", "triggers", "initial")
        inactive = [t for t in all_optional if t not in self.active_terms()]
        lines.append("  active: " + "; ".join(active))
        lines.append("  inactive: " + (", ".join(inactive) if inactive else "-"))
        if self.solver or self._body_solver_keys():
            opts = [f"{k}={v}" for k, v in self.solver.items()]
            if self.time_error_ratio is not None:
                opts.insert(0, f"time_error_ratio={self.time_error_ratio}")
            if self.velocity_tol is not None:
                opts.insert(0, f"velocity_tol={self.velocity_tol}")
            if self.refresh_ratio is not None:
                opts.insert(0, f"refresh_ratio={self.refresh_ratio}")
            lines.append("  solver: " + ", ".join(opts))
        out = self.output
        kinds = [k for k in ("vtx", "png", "csv") if getattr(out, k)]
        lines.append(f"  output: {out.dir} ({', '.join(kinds) or 'nothing'}; every {out.every})")
        return "\n".join(lines)

    def _body_solver_keys(self) -> dict[str, float | str]:
        """The body's ``[solver]`` keys the scene sets (:data:`BODY_SOLVER_KEYS`)."""
        return {k: getattr(self, k) for k in BODY_SOLVER_KEYS if getattr(self, k) is not None}

    def to_dict(self) -> dict[str, Any]:
        """A TOML-ready dict; loading its dump gives an equal :class:`Scene`.

        Paths are written absolute, so the dump loads from any directory; ``None``
        values are left out (TOML has no null).
        """
        out: dict[str, Any] = {
            "object": self.object.to_dict(),
            "material": _plain(self.material),
            "shape_space": {k: v for k, v in _plain(self.shape_space).items()
                            if k != "parts" or v},  # fmt: skip
            "time": self.time.to_dict(),
        }
        if self.examples:
            out["examples"] = [e.to_dict() for e in self.examples]
        if self.regions:
            out["regions"] = [r.to_dict() for r in self.regions]
        if self.solver or self._body_solver_keys():
            out["solver"] = dict(self.solver)
            out["solver"].update(self._body_solver_keys())
        if self.initial is not None:
            out["initial"] = self.initial.to_dict()
        if self.gravity is not None:
            out["gravity"] = {"g": list(self.gravity.g)}
        if self.ground is not None:
            out["ground"] = _plain(self.ground)
            if self.ground.friction == 0.0:
                del out["ground"]["slip_velocity"]
        if self.walls:
            out["walls"] = [_plain(w) for w in self.walls]
            for w, table in zip(self.walls, out["walls"], strict=True):
                if w.friction == 0.0:
                    del table["slip_velocity"]
        if self.spheres:
            out["spheres"] = [s.to_dict() for s in self.spheres]
        if self.tori:
            out["tori"] = [s.to_dict() for s in self.tori]
        if self.boxes:
            out["boxes"] = [s.to_dict() for s in self.boxes]
        if self.forces:
            out["forces"] = [f.to_dict() for f in self.forces]
        if self.springs:
            out["springs"] = [s.to_dict() for s in self.springs]
        if self.dirichlet:
            out["dirichlet"] = [d.to_dict() for d in self.dirichlet]
        if self.triggers:
            out["triggers"] = [t.to_dict() for t in self.triggers]
        out["output"] = self.output.to_dict()
        return out


def _plain(obj: Any) -> dict[str, Any]:
    """Fields of a flat dataclass without ``None`` values, tuples as lists."""
    out = {}
    for name in obj.__dataclass_fields__:
        value = getattr(obj, name)
        if value is None:
            continue
        out[name] = list(value) if isinstance(value, tuple) else value
    return out
