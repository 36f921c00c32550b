"""The terms of a soft body's incremental potential and their Constants.

Usage: ``Potential(V, u, u_n, v_n, material=..., E=..., nu=..., rho=..., ...)``, then
``add_*`` with masks, arrays and numbers (a body selects the vertices); :meth:`energy` is
the UFL potential, :meth:`prepare` sets the Constants of a step. Call every method on all
ranks with the same arguments.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import dolfinx.fem
import numpy as np
import ufl

from fem_lb.body.dirichlet import Prescribed
from fem_lb.forms import contact, control, damping, elasticity, inertia, spring

__all__ = [
    "CONTROL_STRAINS",
    "DEFAULT_DT",
    "DEFAULT_KAPPA",
    "DEFAULT_SLIP_VELOCITY",
    "MATERIALS",
    "Box",
    "Drag",
    "Plane",
    "Potential",
    "Sphere",
    "Spring",
    "Torus",
]

#: Default time step (s).
DEFAULT_DT = 0.005
#: Strains of the example control :math:`W_p`: ``"linear"`` (the paper's linear elasticity
#: of the rest frame), ``"green"`` (the frame-indifferent Green-strain form: no net torque,
#: for free bodies), ``"auto"`` (``"green"`` exactly when no vertex is prescribed).
CONTROL_STRAINS = ("auto", "linear", "green")
#: Elastic models of a body: the canonical names of :data:`fem_lb.forms.elasticity.MODELS`
#: at import (a model registered later is accepted too).
MATERIALS = elasticity.model_names()
#: Default penalty stiffness of ground, walls and spheres (Pa/m); see fem_lb.forms.contact
DEFAULT_KAPPA = 1e7
#: Default regularisation velocity of the smoothed Coulomb friction (m/s).
DEFAULT_SLIP_VELOCITY = 1e-3

Constant = dolfinx.fem.Constant


@dataclass(frozen=True)
class Plane:
    """A contact half-space :math:`\\hat{\\mathbf n}\\cdot\\mathbf x \\ge d`.

    Attributes:
        normal: Unit normal (vector Constant).
        offset: :math:`d` (Constant).
        kappa: Penalty stiffness (Constant).
        kwargs: Keywords of :func:`fem_lb.forms.contact.plane_contact_energy`.
        kind: ``"ground"`` or ``"walls"`` (its name in :attr:`Potential.terms`).
        friction: Coulomb coefficient :math:`\\mu_f` (0: frictionless, no friction form).
        slip_velocity: Regularisation velocity :math:`\\epsilon_v` (m/s).
        friction_c: Constant :math:`\\mu_f` (0 in a static solve).
        slip_c: Constant :math:`\\epsilon_s = \\epsilon_v h`.
    """

    normal: Constant
    offset: Constant
    kappa: Constant
    kwargs: Mapping[str, Any]
    kind: str
    friction: float
    slip_velocity: float
    friction_c: Constant
    slip_c: Constant


@dataclass(frozen=True)
class Sphere:
    """A kinematic sphere obstacle (centre evaluated at the end of each step)."""

    center: Constant
    radius: Constant
    kappa: Constant
    center_fn: Callable[[float], np.ndarray]
    kwargs: Mapping[str, Any]


@dataclass(frozen=True)
class Torus:
    """A kinematic torus obstacle (centre evaluated at the end of each step).

    Attributes:
        center: Centre (vector Constant); ``center_fn``: ``t -> centre``.
        axis: Symmetry axis (unit vector Constant).
        major_radius: :math:`R` (Constant); ``minor_radius``: :math:`r` (Constant).
        kappa: Penalty stiffness (Constant).
        kwargs: Keywords of :func:`fem_lb.forms.contact.torus_contact_energy`.
    """

    center: Constant
    axis: Constant
    major_radius: Constant
    minor_radius: Constant
    kappa: Constant
    center_fn: Callable[[float], np.ndarray]
    kwargs: Mapping[str, Any]


@dataclass(frozen=True)
class Box:
    """A kinematic oriented box obstacle (centre evaluated at the end of each step).

    Attributes:
        center: Centre (vector Constant); ``center_fn``: ``t -> centre``.
        rotation: Box frame to world (3x3 Constant).
        half_extents: Half-extents (vector Constant).
        kappa: Penalty stiffness (Constant).
        kwargs: Keywords of :func:`fem_lb.forms.contact.box_contact_energy`.
    """

    center: Constant
    rotation: Constant
    half_extents: Constant
    kappa: Constant
    center_fn: Callable[[float], np.ndarray]
    kwargs: Mapping[str, Any]


@dataclass(frozen=True)
class Spring:
    """A spring from a region to a moving handle (:func:`fem_lb.forms.spring.spring_energy`).

    Attributes:
        indicator: Scalar P1 Function, 1 at the region's vertices.
        anchor: Displacement at attachment (vector Function).
        offset: Handle minus the region's mean position at attachment (vector Constant).
        stiffness: Total stiffness :math:`k` (N/m, float); ``stiffness_c`` its Constant.
        volume: Region volume :math:`V_\\chi` (float); ``volume_c`` its Constant.
        mean: The region's mean position at attachment (3-vector).
        handle_fn: ``t -> handle position``.
        scale: 0/1 Constant of the time window, set each step.
        t_start: Start of the window.
        t_end: End of the window.
    """

    indicator: dolfinx.fem.Function
    anchor: dolfinx.fem.Function
    offset: Constant
    stiffness: float
    stiffness_c: Constant
    volume: float
    volume_c: Constant
    mean: np.ndarray
    handle_fn: Callable[[float], np.ndarray]
    scale: Constant
    t_start: float
    t_end: float


@dataclass(frozen=True)
class Drag:
    """A dead load on a region, switched on in :math:`t_{start} \\le t < t_{end}`.

    Attributes:
        indicator: Scalar P1 Function, 1 at the selected vertices.
        force: Force density (vector Constant).
        scale: 0/1 Constant, set each step.
        force_fn: ``t -> force``.
        t_start: Start of the window.
        t_end: End of the window.
        kind: ``"body"`` (per rest volume) or ``"traction"`` (per rest area, on the
            boundary facets whose vertices are all selected:
            :func:`fem_lb.forms.inertia.patch_indicator`).
    """

    indicator: dolfinx.fem.Function
    force: Constant
    scale: Constant
    force_fn: Callable[[float], np.ndarray]
    t_start: float
    t_end: float
    kind: str


class Potential:
    """The incremental potential of a backward-Euler step: its terms and Constants.

    Elasticity and inertia are always present; the other terms only once added. Adding a
    term that needs new forms increments :attr:`revision` (the stepper rebuilds its
    operator when it changed); changing a value (gravity, :math:`\\alpha`) does not.

    Args:
        V: P1 vector function space.
        u: Displacement Function (the unknown).
        u_n: Displacement at the step's start.
        v_n: Velocity at the step's start.
        material: A model of :data:`fem_lb.forms.elasticity.MODELS`.
        E: Young's modulus (Pa).
        nu: Poisson's ratio.
        rho: Mass density (kg/m^3).
        node_vertex: Input vertex of every local node.
        n_vertices: Number of input vertices.
        name: Name used in messages.

    Attributes:
        material: The elastic model; ``quadratic``: whether its Jacobian is constant
            (:func:`fem_lb.forms.elasticity.is_quadratic`).
        mu, lmbda: Lame Constants of the body; ``rho``: density (float).
        rho_c, rho_inertia, dt: Constants :math:`\\rho`, the inertia's :math:`\\rho` (0 in a
            static solve) and :math:`h`.
        gravity: Constant :math:`\\mathbf g`, or ``None``.
        planes, spheres, tori, boxes, drags, springs: The obstacles and loads, in the
            order added.
        dirichlet: The :class:`~fem_lb.body.dirichlet.Prescribed` vertices.
        damping: Rayleigh coefficients ``(a_m, a_k)`` or ``None``; ``damping_m``,
            ``damping_k`` their Constants.
        alpha: Example strength or ``None`` (no control); ``alpha_c``, ``control_mu``,
            ``control_lmbda`` its Constants; ``u_target`` the target Function (``None``
            before :meth:`add_control`); ``control_strain`` the strain of :math:`W_p`
            (:data:`CONTROL_STRAINS`).
        revision: Number of changes that need new forms.
    """

    def __init__(
        self,
        V: dolfinx.fem.FunctionSpace,
        u: dolfinx.fem.Function,
        u_n: dolfinx.fem.Function,
        v_n: dolfinx.fem.Function,
        *,
        material: str,
        E: float,
        nu: float,
        rho: float,
        node_vertex: np.ndarray,
        n_vertices: int,
        name: str,
    ):
        self.name = name
        self.V = V
        self.mesh = V.mesh
        self.Q = dolfinx.fem.functionspace(self.mesh, ("Lagrange", 1))
        self.u, self.u_n, self.v_n = u, u_n, v_n
        self.material = material
        self.quadratic = elasticity.is_quadratic(material)
        mu, lmbda = elasticity.lame_from_youngs(E, nu)
        self.mu = self.const(mu)
        self.lmbda = self.const(lmbda)
        self.rho = float(rho)
        self.rho_c = self.const(rho)
        self.rho_inertia = self.const(rho)  # 0 in a static solve
        self.dt = self.const(DEFAULT_DT)
        self.gravity: Constant | None = None
        self.planes: list[Plane] = []
        self.spheres: list[Sphere] = []
        self.tori: list[Torus] = []
        self.boxes: list[Box] = []
        self.drags: list[Drag] = []
        self.springs: list[Spring] = []
        self.dirichlet = Prescribed(V, node_vertex, n_vertices, name)
        self.damping: tuple[float, float] | None = None
        self.damping_m = self.const(0.0)
        self.damping_k = self.const(0.0)
        self.alpha: float | None = None
        self.alpha_c = self.const(0.0)
        self.control_mu = self.const(0.0)
        self.control_lmbda = self.const(0.0)
        self.u_target: dolfinx.fem.Function | None = None
        self.control_strain = "auto"
        self.revision = 0

    # ---------------------------------------------------------------------------------
    # Constants
    # ---------------------------------------------------------------------------------
    def const(self, value: float) -> Constant:
        """A scalar Constant on the body's mesh."""
        return Constant(self.mesh, float(value))

    def vec_const(self, value: Sequence[float] | np.ndarray, what: str) -> Constant:
        """A vector Constant; raises ``ValueError`` unless ``value`` is a finite 3-vector."""
        value = np.asarray(value, dtype=np.float64)
        if value.shape != (3,) or not np.isfinite(value).all():
            raise ValueError(f"{self.name}: {what} must be a finite 3-vector")
        return Constant(self.mesh, value)

    # ---------------------------------------------------------------------------------
    # terms
    # ---------------------------------------------------------------------------------
    def add_gravity(self, g: Sequence[float]) -> None:
        """Uniform gravity (a later call only changes the value)."""
        if self.gravity is not None:  # a new value needs no new forms
            self.gravity.value[:] = self.vec_const(g, "g").value
        else:
            self.gravity = self.vec_const(g, "g")
            self.revision += 1

    def add_plane(
        self,
        normal: Sequence[float],
        offset: float,
        kappa: float,
        kind: str,
        friction: float,
        slip_velocity: float,
        kwargs: Mapping[str, Any],
    ) -> None:
        """A contact half-space, see :meth:`fem_lb.body.SoftBody.add_wall`."""
        n = np.asarray(normal, dtype=np.float64)
        if n.shape != (3,) or not np.isfinite(n).all() or not np.any(n):
            raise ValueError(f"{self.name}: plane normal must be a finite nonzero 3-vector")
        if not (math.isfinite(kappa) and kappa > 0):
            raise ValueError(f"{self.name}: penalty kappa must be > 0, got {kappa}")
        if not (math.isfinite(friction) and friction >= 0):
            raise ValueError(f"{self.name}: friction must be >= 0, got {friction}")
        if not (math.isfinite(slip_velocity) and slip_velocity > 0):
            raise ValueError(f"{self.name}: slip_velocity must be > 0, got {slip_velocity}")
        n = n / np.linalg.norm(n)
        plane = Plane(
            self.vec_const(n, "normal"),
            self.const(offset),
            self.const(kappa),
            dict(kwargs),
            kind,
            float(friction),
            float(slip_velocity),
            self.const(friction),
            self.const(slip_velocity * DEFAULT_DT),
        )
        self.planes.append(plane)
        self.revision += 1

    def add_sphere(
        self,
        center_fn: Callable[[float], Sequence[float]],
        radius: float,
        kappa: float,
        kwargs: Mapping[str, Any],
        t: float,
    ) -> None:
        """A kinematic sphere, its centre ``center_fn(t)`` now."""
        center = self.vec_const(center_fn(t), "sphere centre")
        sphere = Sphere(center, self.const(radius), self.const(kappa), center_fn, dict(kwargs))
        self.spheres.append(sphere)
        self.revision += 1

    def add_torus(
        self,
        center_fn: Callable[[float], Sequence[float]],
        axis: Sequence[float],
        major_radius: float,
        minor_radius: float,
        kappa: float,
        kwargs: Mapping[str, Any],
        t: float,
    ) -> None:
        """A kinematic torus, its centre ``center_fn(t)`` now (``0 < r < R``)."""
        a = self.vec_const(axis, "torus axis").value.copy()
        if not np.any(a):
            raise ValueError(f"{self.name}: torus axis must be nonzero")
        if not (0 < minor_radius < major_radius and math.isfinite(major_radius)):
            raise ValueError(
                f"{self.name}: torus radii need 0 < minor < major, got {minor_radius}, "
                f"{major_radius}"
            )
        self._check_kappa(kappa)
        torus = Torus(
            self.vec_const(center_fn(t), "torus centre"),
            self.vec_const(a / np.linalg.norm(a), "torus axis"),
            self.const(major_radius),
            self.const(minor_radius),
            self.const(kappa),
            center_fn,
            dict(kwargs),
        )
        self.tori.append(torus)
        self.revision += 1

    def add_box(
        self,
        center_fn: Callable[[float], Sequence[float]],
        half_extents: Sequence[float],
        rotation: np.ndarray,
        kappa: float,
        kwargs: Mapping[str, Any],
        t: float,
    ) -> None:
        """A kinematic oriented box, its centre ``center_fn(t)`` now; ``rotation`` (3x3,
        orthogonal) takes the box frame to the world."""
        b = self.vec_const(half_extents, "box half-extents")
        if not (b.value > 0).all():
            raise ValueError(f"{self.name}: box half-extents must be > 0")
        Q = np.asarray(rotation, dtype=np.float64)
        if Q.shape != (3, 3) or not np.allclose(Q.T @ Q, np.eye(3), atol=1e-10):
            raise ValueError(f"{self.name}: box rotation must be an orthogonal 3x3 matrix")
        self._check_kappa(kappa)
        box = Box(
            self.vec_const(center_fn(t), "box centre"),
            Constant(self.mesh, Q.copy()),
            b,
            self.const(kappa),
            center_fn,
            dict(kwargs),
        )
        self.boxes.append(box)
        self.revision += 1

    def _check_kappa(self, kappa: float) -> None:
        if not (math.isfinite(kappa) and kappa > 0):
            raise ValueError(f"{self.name}: penalty kappa must be > 0, got {kappa}")

    def _vertex_integral(self, integrand: ufl.core.expr.Expr) -> np.ndarray | float:
        """:math:`\\int` ``integrand`` :math:`dX` on the vertex rule (global)."""
        dx = ufl.Measure(
            "dx", domain=self.mesh, metadata={"quadrature_rule": "vertex", "quadrature_degree": 1}
        )
        local = dolfinx.fem.assemble_scalar(dolfinx.fem.form(integrand * dx))
        return self.mesh.comm.allreduce(local)

    def add_spring(
        self,
        indicator: np.ndarray,
        handle_fn: Callable[[float], Sequence[float]],
        stiffness: float,
        t_start: float,
        t_end: float,
        t: float,
    ) -> None:
        """A spring of total stiffness ``stiffness`` (N/m) from the local nodes where
        ``indicator`` (local P1 values) is 1 to the handle ``handle_fn(t)``, attached in
        the current displacement (:mod:`fem_lb.forms.spring`)."""
        if not (math.isfinite(stiffness) and stiffness > 0):
            raise ValueError(f"{self.name}: spring stiffness must be > 0, got {stiffness}")
        chi = dolfinx.fem.Function(self.Q, name="spring_region")
        chi.x.array[:] = indicator
        volume = float(self._vertex_integral(chi))
        if not volume > 0:
            raise ValueError(f"{self.name}: a spring region holds no vertex")
        x = ufl.SpatialCoordinate(self.mesh) + self.u
        mean = np.array([self._vertex_integral(chi * x[k]) for k in range(3)]) / volume
        anchor = dolfinx.fem.Function(self.V, name="spring_anchor")
        anchor.x.array[:] = self.u.x.array
        handle = self.vec_const(handle_fn(t), "spring handle").value
        sp = Spring(
            chi, anchor, self.vec_const(handle - mean, "spring offset"), float(stiffness),
            self.const(stiffness), volume, self.const(volume), mean, handle_fn,
            self.const(0.0), float(t_start), float(t_end),
        )  # fmt: skip
        self.springs.append(sp)
        self.revision += 1

    def add_drag(
        self,
        indicator: np.ndarray,
        force_fn: Callable[[float], Sequence[float]],
        t_start: float,
        t_end: float,
        kind: str,
        t: float,
    ) -> None:
        """A drag on the local nodes where ``indicator`` (local P1 values) is 1."""
        if kind not in ("body", "traction"):
            raise ValueError(f"{self.name}: drag kind must be 'body' or 'traction'")
        chi = dolfinx.fem.Function(self.Q, name="drag_region")
        chi.x.array[:] = indicator
        force = self.vec_const(force_fn(t), "force")
        drag = Drag(chi, force, self.const(0.0), force_fn, float(t_start), float(t_end), kind)
        self.drags.append(drag)
        self.revision += 1

    def add_dirichlet(
        self,
        mask: np.ndarray,
        value: Sequence[float] | np.ndarray | None,
        velocity: Sequence[float] | None,
        t: float,
    ) -> None:
        """Prescribed vertices, see :meth:`~fem_lb.body.dirichlet.Prescribed.add` (``value``
        ``None``: the current displacement)."""
        w = np.zeros(3) if velocity is None else self.vec_const(velocity, "velocity").value
        self.dirichlet.add(mask, value, w, t, self.u.x.array)
        self.revision += 1

    def set_damping(self, mass: float, stiffness: float) -> None:
        """Rayleigh coefficients; both zero remove the term."""
        a_m, a_k = float(mass), float(stiffness)
        if not (math.isfinite(a_m) and math.isfinite(a_k) and a_m >= 0 and a_k >= 0):
            raise ValueError(
                f"{self.name}: damping coefficients must be finite and >= 0, got {mass}, "
                f"{stiffness}"
            )
        damping = (a_m, a_k) if (a_m > 0 or a_k > 0) else None
        if (damping is None) != (self.damping is None):
            self.revision += 1  # the term appears or disappears: new forms
        self.damping = damping

    def add_control(self, alpha: float, mu: float, lmbda: float) -> None:
        """The example control with strength ``alpha`` and Lame parameters of its own."""
        self.check_alpha(alpha)
        self.control_mu.value = float(mu)
        self.control_lmbda.value = float(lmbda)
        self.alpha = float(alpha)
        self.alpha_c.value = float(alpha)
        if self.u_target is None:
            self.u_target = dolfinx.fem.Function(self.V, name="u_target")
        self.revision += 1

    def set_control_strain(self, strain: str) -> None:
        """The strain of :math:`W_p`, one of :data:`CONTROL_STRAINS`."""
        if strain not in CONTROL_STRAINS:
            raise ValueError(
                f"{self.name}: control strain must be one of {CONTROL_STRAINS}, got {strain!r}"
            )
        if strain != self.control_strain:
            self.revision += 1
        self.control_strain = strain

    @property
    def green_control(self) -> bool:
        """Whether :math:`W_p` is the frame-indifferent Green-strain form: ``"green"``, or
        ``"auto"`` on a body without prescribed vertices (a free body)."""
        if self.control_strain == "auto":
            return not self.dirichlet.fixed.any()
        return self.control_strain == "green"

    def control_energy(self) -> ufl.Form:
        """:math:`W_p` of the unknown (:attr:`green_control`: the Green-strain form)."""
        if self.u_target is None:
            raise RuntimeError(f"{self.name}: add_control first")
        make = control.green_control_energy if self.green_control else control.control_energy
        return make(self.u, self.u_target, self.control_mu, self.control_lmbda, self.alpha_c)

    def check_alpha(self, alpha: float) -> None:
        """Raise ``ValueError`` unless ``alpha >= 0``."""
        if not alpha >= 0:
            raise ValueError(f"{self.name}: alpha must be >= 0, got {alpha}")

    def set_alpha(self, alpha: float) -> None:
        """Change :math:`\\alpha` (no new forms)."""
        if self.alpha is None:
            raise RuntimeError(f"{self.name}: add_control first")
        self.check_alpha(alpha)
        self.alpha = float(alpha)
        self.alpha_c.value = float(alpha)

    @property
    def terms(self) -> tuple[str, ...]:
        """Names of the terms in the incremental potential, in assembly order.

        ``"elasticity"`` and ``"inertia"`` always; then, only when added, ``"damping"``,
        ``"gravity"``, ``"ground"``, ``"walls"``, ``"friction"`` (a plane with
        :math:`\\mu_f > 0`), ``"spheres"``, ``"tori"``, ``"boxes"``, ``"forces"``
        (drags), ``"springs"`` (handle springs), ``"dirichlet"`` (prescribed vertices) and
        ``"control"`` (:math:`W_p`).
        """
        kinds = {p.kind for p in self.planes}
        checks = (
            ("damping", self.damping is not None),
            ("gravity", self.gravity is not None),
            ("ground", "ground" in kinds),
            ("walls", "walls" in kinds),
            ("friction", any(p.friction > 0 for p in self.planes)),
            ("spheres", bool(self.spheres)),
            ("tori", bool(self.tori)),
            ("boxes", bool(self.boxes)),
            ("forces", bool(self.drags)),
            ("springs", bool(self.springs)),
            ("dirichlet", bool(self.dirichlet.fixed.any())),
            ("control", self.alpha is not None),
        )
        return ("elasticity", "inertia", *(name for name, on in checks if on))

    # ---------------------------------------------------------------------------------
    # per step
    # ---------------------------------------------------------------------------------
    def prepare(self, h: float | None, t_next: float) -> None:
        """Set the Constants of a step of size ``h`` ending at ``t_next`` (``h=None``: a
        static solve, without inertia, damping and friction)."""
        static = h is None
        self.dt.value = 1.0 if static else h
        self.rho_inertia.value = 0.0 if static else self.rho
        if self.damping is not None:
            self.damping_m.value = 0.0 if static else self.damping[0]
            self.damping_k.value = 0.0 if static else self.damping[1]
        for p in self.planes:
            if p.friction > 0:
                p.friction_c.value = 0.0 if static else p.friction
                p.slip_c.value = p.slip_velocity * (1.0 if static else h)
        self.dirichlet.set_time(t_next)
        for s in (*self.spheres, *self.tori, *self.boxes):
            s.center.value[:] = np.asarray(s.center_fn(t_next), dtype=np.float64)
        t_mid = t_next if static else t_next - 0.5 * h
        for sp in self.springs:
            sp.offset.value[:] = np.asarray(sp.handle_fn(t_next), dtype=np.float64) - sp.mean
            sp.scale.value = 1.0 if sp.t_start <= t_mid < sp.t_end else 0.0
        for d in self.drags:
            d.force.value[:] = np.asarray(d.force_fn(t_next), dtype=np.float64)
            d.scale.value = 1.0 if d.t_start <= t_mid < d.t_end else 0.0

    # ---------------------------------------------------------------------------------
    # UFL energies
    # ---------------------------------------------------------------------------------
    def elastic_energy(self, u: dolfinx.fem.Function | None = None) -> ufl.Form:
        """:math:`W_i` of ``u`` (default: the unknown)."""
        u = self.u if u is None else u
        return elasticity.elastic_energy(u, self.mu, self.lmbda, self.material)

    def energy(self) -> ufl.Form:
        """The whole incremental potential (the reference formulation)."""
        u = self.u
        Pi = inertia.inertia_energy(u, self.u_n, self.v_n, self.rho_inertia, self.dt)
        Pi += self.elastic_energy()
        if self.damping is not None:
            Pi += damping.rayleigh_damping_energy(
                u, self.u_n, self.rho_c, self.mu, self.lmbda, self.damping_m, self.damping_k,
                self.dt,
            )  # fmt: skip
        if self.gravity is not None:
            Pi += inertia.gravity_energy(u, self.rho_c, self.gravity)
        for d in self.drags:
            if d.kind == "body":
                Pi += inertia.body_force_energy(u, d.force, scale=d.scale, indicator=d.indicator)
            else:
                patch = inertia.patch_indicator(d.indicator)
                Pi += inertia.traction_energy(u, d.force, scale=d.scale, indicator=patch)
        for sp in self.springs:
            Pi += spring.spring_energy(
                u, sp.indicator, sp.anchor, sp.offset, sp.stiffness_c, sp.volume_c,
                scale=sp.scale,
            )  # fmt: skip
        if self.alpha is not None:
            Pi += self.control_energy()
        for term in (self.contact_energy(), self.friction_energy()):
            if term is not None:
                Pi += term
        return Pi

    def contact_energy(self) -> ufl.Form | None:
        """Penalty energy of all planes, spheres, tori and boxes, ``None`` without
        obstacles."""
        terms = [
            contact.plane_contact_energy(self.u, p.normal, p.offset, p.kappa, **p.kwargs)
            for p in self.planes
        ] + [
            contact.sphere_contact_energy(self.u, s.center, s.radius, s.kappa, **s.kwargs)
            for s in self.spheres
        ]
        terms += [
            contact.torus_contact_energy(
                self.u, s.center, s.axis, s.major_radius, s.minor_radius, s.kappa, **s.kwargs
            )
            for s in self.tori
        ]
        terms += [
            contact.box_contact_energy(
                self.u, b.center, b.rotation, b.half_extents, b.kappa, **b.kwargs
            )
            for b in self.boxes
        ]
        return sum(terms[1:], terms[0]) if terms else None

    def friction_energy(self) -> ufl.Form | None:
        """Lagged smoothed-Coulomb friction of the planes with friction, or ``None``."""
        terms = [
            contact.plane_friction_energy(
                self.u,
                self.u_n,
                self.u_n,
                p.normal,
                p.offset,
                p.kappa,
                p.friction_c,
                p.slip_c,
                **p.kwargs,
            )  # fmt: skip
            for p in self.planes
            if p.friction > 0
        ]
        return sum(terms[1:], terms[0]) if terms else None

    def nonlinear_energy(self) -> ufl.Form | None:
        """The non-quadratic part: elasticity (unless quadratic), contact, friction and the
        Green-strain control (:attr:`green_control`)."""
        nl = None if self.quadratic else self.elastic_energy()
        terms = [self.contact_energy(), self.friction_energy()]
        if self.alpha is not None and self.green_control:
            terms.append(self.control_energy())
        for term in terms:
            if term is not None:
                nl = term if nl is None else nl + term
        return nl
