"""The example-guided soft body: backward-Euler steps of a tetrahedral P1 body.

Usage: ``SoftBody(comm, points, tets, E=..., nu=..., rho=...)``, ``add_*`` terms, then
``step(h)``; arrays are ``(N, 3)`` in input vertex order on every rank, SI units, z up.
Collective: call every method on all ranks with the same arguments. Design notes:
docs/design/body.md.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import dolfinx.fem
import dolfinx.fem.petsc
import dolfinx.mesh
import numpy as np
import ufl
from mpi4py import MPI
from petsc4py import PETSc

from fem_lb.body.energies import Energies, energies
from fem_lb.body.matrices import ConstantMatrices
from fem_lb.body.potential import (
    DEFAULT_DT,
    DEFAULT_KAPPA,
    DEFAULT_SLIP_VELOCITY,
    Potential,
)
from fem_lb.body.state import BodyState
from fem_lb.body.stepper import (
    DEFAULT_REFRESH_EXCESS,
    DEFAULT_REFRESH_RATIO,
    DEFAULT_TIME_ERROR_RATIO,
    DEFAULT_VELOCITY_TOL,
    MAX_HALVINGS,
    Stepper,
    StepStats,
    check_settings,
)
from fem_lb.forms import elasticity
from fem_lb.geometry import SurfaceMesh, boundary_of_tetrahedra
from fem_lb.geometry.dolfinx_mesh import VertexOrder, distributed_mesh

__all__ = ["SoftBody", "VertexSelection", "vertex_mask"]

#: A vertex selection: ``points (N, 3) -> bool (N,)``, a boolean mask, or vertex indices.
VertexSelection = Callable[[np.ndarray], np.ndarray] | np.ndarray | Sequence[int]


def _checked_input(
    name: str, material: str, E: float, nu: float, rho: float, points: np.ndarray, tets: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Contiguous ``(points, tets)``; ``ValueError`` for an unknown material, bad constants
    or a bad mesh."""
    materials = elasticity.model_names()
    if material not in materials:
        raise ValueError(f"{name}: unknown material {material!r}; choose from {materials}")
    if not (E > 0 and -1.0 < nu < 0.5 and rho > 0):
        raise ValueError(f"{name}: need E > 0, -1 < nu < 1/2, rho > 0 (got {E}, {nu}, {rho})")
    points = np.ascontiguousarray(points, dtype=np.float64)
    tets = np.ascontiguousarray(tets, dtype=np.int64)
    if points.ndim != 2 or points.shape[1] != 3 or not np.isfinite(points).all():
        raise ValueError(f"{name}: points must be a finite (N, 3) array")
    if tets.ndim != 2 or tets.shape[1] != 4 or tets.size == 0:
        raise ValueError(f"{name}: tets must be a non-empty (C, 4) array")
    if tets.min() < 0 or tets.max() >= len(points):
        raise ValueError(f"{name}: a tetrahedron refers to a vertex outside 0..N-1")
    if np.unique(tets).size != len(points):
        raise ValueError(f"{name}: every point must belong to a tetrahedron")
    return points, tets


def vertex_mask(selection: VertexSelection, points: np.ndarray, name: str) -> np.ndarray:
    """Boolean ``(N,)`` mask of a vertex selection of ``points`` (see
    :meth:`SoftBody.vertex_mask`)."""
    n = len(points)
    if callable(selection):
        mask = np.asarray(selection(points), dtype=bool)
    else:
        sel = np.asarray(selection)
        if sel.dtype == bool:
            mask = sel
        else:
            mask = np.zeros(n, dtype=bool)
            mask[sel.astype(np.int64)] = True
    if mask.shape != (n,):
        raise ValueError(f"{name}: vertex selection must give {n} values")
    return mask


def _delegated(part: str, name: str, doc: str) -> property:
    """A read-only property showing the attribute ``name`` of the part ``part``."""
    return property(lambda self: getattr(getattr(self, part), name), doc=doc)


def _constant_in_time(value: Sequence[float]) -> Callable[[float], np.ndarray]:
    """``t -> value`` for a fixed 3-vector."""
    vec = np.array(value, dtype=np.float64)

    def at(t: float) -> np.ndarray:
        return vec

    return at


class SoftBody:
    """A tetrahedral P1 soft body with the backward-Euler step of Eq. (1). Collective.

    The facade of four parts: :attr:`state` (:class:`~fem_lb.body.state.BodyState`),
    :attr:`potential` (:class:`~fem_lb.body.potential.Potential`, the terms),
    :attr:`matrices` (:class:`~fem_lb.body.matrices.ConstantMatrices`) and :attr:`stepper`
    (:class:`~fem_lb.body.stepper.Stepper`, the SNES and its operator).

    Args:
        comm: MPI communicator.
        points: ``(N, 3)`` rest positions (identical on every rank; all must be used).
        tets: ``(C, 4)`` tetrahedra (identical on every rank).
        material: A model of :data:`fem_lb.forms.elasticity.MODELS`:
            ``"stable_neo_hookean"`` (default), ``"linear"``, ``"stvk"`` or one registered.
        E: Young's modulus (Pa).
        nu: Poisson's ratio.
        rho: Mass density (kg/m^3).
        name: Name used in messages.
        options: Caller PETSc options under :data:`~fem_lb.body.stepper.SNES_PREFIX` (keys
            without prefix and ``-``, e.g. ``{"snes_max_it": 5}``); see :meth:`set_options`.
        assembly: ``"fast"`` (default: constant parts assembled once) or ``"ufl"``
            (DOLFINx's assembly of the whole residual and Jacobian each iteration).
        refresh_ratio: Reuse the Jacobian while the residual norm contracts at least
            this much per iteration (``None``: reassemble every iteration).
        max_halvings: Step halvings before :class:`~fem_lb.body.stepper.StepError`.
        velocity_tol: Newton increment tolerance of a time step in body lengths
            (:attr:`size`) per second: converged once the last update has
            :math:`\\|\\delta\\mathbf u\\|_\\infty \\le` ``velocity_tol`` :math:`L h` (besides
            PETSc's ``rtol``/``atol``/``stol``); ``None``: PETSc's tests only.
        time_error_ratio: The increment test also stops once the update is at most this
            fraction of the step's backward-Euler local error estimate
            :math:`\\tfrac12\\|\\mathbf u - \\mathbf u_n - h\\mathbf v_n\\|_\\infty` (default
            :data:`~fem_lb.body.stepper.DEFAULT_TIME_ERROR_RATIO`: the Newton error of a step
            is a hundredth of its time-discretisation error); ``None``: ``velocity_tol``
            alone. No effect with ``velocity_tol=None``.
        predictor: Initial guess of a step: ``"extrapolated"``
            :math:`\\mathbf u_n + h\\mathbf v_n + h^2\\mathbf a_n` with the last step's
            acceleration :math:`\\mathbf a_n` (default), or ``"constant_velocity"``
            :math:`\\mathbf u_n + h\\mathbf v_n`.
        solver: Linear solver of the Newton systems: ``"auto"`` (default: MUMPS below
            :data:`~fem_lb.body.stepper.ITERATIVE_MIN_DOFS` unknowns, CG + GAMG from there
            on), ``"direct"`` or ``"iterative"``; PETSc options override it (see
            :data:`~fem_lb.body.stepper.DIRECT_DEFAULTS`,
            :data:`~fem_lb.body.stepper.ITERATIVE_DEFAULTS`).
        refresh_excess: Budget (Newton iterations) of the count rule of the Jacobian
            refresh, see :class:`~fem_lb.body.stepper.Stepper` (``None``: the ratio rule
            alone).

    Attributes:
        mesh: The distributed DOLFINx mesh; ``V`` its P1 vector space.
        surface: Boundary triangles (identical on every rank) with ``volume_vertices``
            indexing ``points``.
        size: Bounding-box diagonal :math:`L` of the rest shape (the length scale of
            ``velocity_tol``).
        vertex_order: Local nodes (owned first, then ghosts) <-> input vertices.
    """

    def __init__(
        self,
        comm: MPI.Intracomm,
        points: np.ndarray,
        tets: np.ndarray,
        *,
        material: str = "stable_neo_hookean",
        E: float,
        nu: float,
        rho: float,
        name: str = "body",
        options: Mapping[str, Any] | None = None,
        assembly: str = "fast",
        refresh_ratio: float | None = DEFAULT_REFRESH_RATIO,
        max_halvings: int = MAX_HALVINGS,
        velocity_tol: float | None = DEFAULT_VELOCITY_TOL,
        predictor: str = "extrapolated",
        solver: str = "auto",
        refresh_excess: int | None = DEFAULT_REFRESH_EXCESS,
        time_error_ratio: float | None = DEFAULT_TIME_ERROR_RATIO,
    ):
        points, tets = _checked_input(name, material, E, nu, rho, points, tets)
        check_settings(name, assembly, velocity_tol, predictor, solver, time_error_ratio)
        self.comm = comm
        self.name = name
        self.material = material
        self.E, self.nu, self.rho = float(E), float(nu), float(rho)
        self.assembly = assembly
        self.points = points
        self.n_vertices = len(points)
        self.size = float(np.linalg.norm(points.max(axis=0) - points.min(axis=0)))
        self.surface: SurfaceMesh = boundary_of_tetrahedra(points, tets, name=name)
        self.mesh: dolfinx.mesh.Mesh = distributed_mesh(comm, "tetrahedron", points, tets)
        self.V = dolfinx.fem.functionspace(self.mesh, ("Lagrange", 1, (3,)))
        self.vertex_order = VertexOrder(self.V, 4, len(points))
        node_vertex = self.vertex_order.node_vertex
        self._rest = points[node_vertex].reshape(-1)  # rest coordinates of the local dofs
        self.state = BodyState(self.V, self.vertex_order, name)
        s = self.state
        self.u, self.u_n, self.v_n = s.u, s.u_n, s.v_n
        self.potential = Potential(
            self.V, s.u, s.u_n, s.v_n, material=material, E=self.E, nu=self.nu, rho=self.rho,
            node_vertex=node_vertex, n_vertices=self.n_vertices, name=name,
        )  # fmt: skip
        self.matrices = ConstantMatrices(self.V, self.rho)
        if self.potential.quadratic:
            rest = dolfinx.fem.Function(self.V, name="rest")
            self.matrices.set_elastic(self.potential.elastic_energy(rest), rest)
        self.stepper = Stepper(
            s, self.potential, self.matrices, name=name, size=self.size, assembly=assembly,
            options=options, refresh_ratio=refresh_ratio, max_halvings=max_halvings,
            velocity_tol=velocity_tol, predictor=predictor, solver=solver,
            refresh_excess=refresh_excess, time_error_ratio=time_error_ratio,
        )  # fmt: skip

    # -----------------------------------------------------------------------------------
    # state and settings
    # -----------------------------------------------------------------------------------
    t = _delegated("state", "t", "Current time.")
    u_target = _delegated(
        "potential", "u_target", "Target displacement Function of the control (``None`` before "
        ":meth:`add_control`)."
    )  # fmt: skip
    last_stats = _delegated("stepper", "last_stats", ":class:`StepStats` of the last step.")
    refresh_ratio = _delegated(
        "stepper", "refresh_ratio", "Jacobian reuse threshold (``None``: full Newton)."
    )
    refresh_excess = _delegated(
        "stepper", "refresh_excess", "Budget of the Jacobian refresh's count rule (``None``: none)."
    )
    max_halvings = _delegated("stepper", "max_halvings", "Step halvings before a StepError.")
    velocity_tol = _delegated(
        "stepper", "velocity_tol", "Newton increment tolerance (body lengths per second)."
    )
    time_error_ratio = _delegated(
        "stepper", "time_error_ratio", "Newton error allowed per time-discretisation error."
    )
    predictor = _delegated("stepper", "predictor", "Initial guess of a step's Newton solve.")
    linear_solver = _delegated(
        "stepper", "linear_solver", "KSP+PC types of the Newton systems, e.g. ``cg+gamg``."
    )

    @property
    def snes(self) -> PETSc.SNES:
        """The SNES of the step, its operator built for the current terms. Collective."""
        _ = self.stepper.operator
        return self.stepper.snes

    @property
    def n_dofs(self) -> int:
        """Global number of degrees of freedom (3 per vertex)."""
        return 3 * self.V.dofmap.index_map.size_global

    def displacement(self) -> np.ndarray:
        """Displacement ``(N, 3)`` at the input vertices, in input order. Collective."""
        return self.state.displacement()

    def velocity(self) -> np.ndarray:
        """Velocity ``(N, 3)`` at the input vertices, in input order. Collective."""
        return self.state.velocity()

    def positions(self) -> np.ndarray:
        """Deformed positions ``X + u`` ``(N, 3)``, in input order, on every rank. Collective."""
        return self.points + self.displacement()

    def set_state(
        self, displacement: np.ndarray | None = None, velocity: np.ndarray | None = None
    ) -> None:
        """Set the current displacement and/or velocity (``(N, 3)``, input order).

        The displacement becomes both :math:`\\mathbf u` and :math:`\\mathbf u_n`.
        Prescribed vertices (:meth:`add_dirichlet`) keep their prescribed displacement
        and velocity.
        """
        s = self.state
        s.set(displacement, velocity)
        self.potential.dirichlet.impose(s.t, (s.u.x.array, s.u_n.x.array), s.v_n.x.array)

    def vertex_mask(self, selection: VertexSelection) -> np.ndarray:
        """Boolean ``(N,)`` mask of a vertex selection.

        Args:
            selection: A callable ``points (N, 3) -> bool (N,)`` evaluated on the rest
                positions, a boolean mask, or input vertex indices.
        """
        return vertex_mask(selection, self.points, self.name)

    def set_options(self, options: Mapping[str, Any] | None) -> None:
        """Replace the caller's PETSc options (defaults < caller < command line). Collective."""
        self.stepper.set_options(options)

    # -----------------------------------------------------------------------------------
    # terms of the incremental potential
    # -----------------------------------------------------------------------------------
    terms = _delegated(
        "potential", "terms", "Names of the terms in the incremental potential (read-only), in "
        "assembly order; see :attr:`fem_lb.body.potential.Potential.terms`."
    )  # fmt: skip
    damping = _delegated(
        "potential", "damping", "Rayleigh coefficients ``(a_m, a_k)`` or ``None``."
    )

    def add_gravity(self, g: Sequence[float] = (0.0, 0.0, -9.81)) -> SoftBody:
        """Uniform gravity :math:`\\mathbf g` (m/s^2; z up: default ``(0, 0, -9.81)``)."""
        self.potential.add_gravity(g)
        return self

    def add_wall(
        self,
        normal: Sequence[float],
        offset: float,
        kappa: float,
        *,
        friction: float = 0.0,
        slip_velocity: float = DEFAULT_SLIP_VELOCITY,
        **kwargs,
    ) -> SoftBody:
        """Penalty contact with the half-space :math:`\\hat{\\mathbf n}\\cdot\\mathbf x \\ge d`.

        Friction (``friction`` :math:`\\mu_f > 0`) is smoothed Coulomb friction with the
        normal force lagged at the step's start,
        :func:`fem_lb.forms.contact.plane_friction_energy` with :math:`\\mathbf u_{lag} =
        \\mathbf u_n`, regularised below the slip speed :math:`\\epsilon_v`
        (``slip_velocity``; slip tolerance :math:`\\epsilon_s = \\epsilon_v h`); why, and
        the creep it allows: docs/design/body.md. A static solve has no friction.

        Args:
            normal: Plane normal pointing into the free side (normalised).
            offset: :math:`d`.
            kappa: Penalty stiffness (Pa/m), see :mod:`fem_lb.forms.contact`.
            friction: Coulomb coefficient :math:`\\mu_f \\ge 0` (0: frictionless).
            slip_velocity: Regularisation velocity :math:`\\epsilon_v > 0` (m/s).
            **kwargs: ``smoothing_width``, ``quadrature_degree``, ``vertex_quadrature`` of
                :func:`fem_lb.forms.contact.plane_contact_energy` (also used by the
                friction term).
        """
        self.potential.add_plane(normal, offset, kappa, "walls", friction, slip_velocity, kwargs)
        return self

    def add_ground(
        self,
        height: float = 0.0,
        kappa: float = DEFAULT_KAPPA,
        *,
        axis: int = 2,
        friction: float = 0.0,
        slip_velocity: float = DEFAULT_SLIP_VELOCITY,
        **kwargs,
    ) -> SoftBody:
        """Ground plane :math:`x_{axis} \\ge` ``height`` (default z up), see :meth:`add_wall`.

        Args:
            height: Ground height.
            kappa: Penalty stiffness (Pa/m).
            axis: The "up" axis.
            friction: Coulomb coefficient :math:`\\mu_f \\ge 0` (lagged normal force,
                smoothed Coulomb law, see :meth:`add_wall`).
            slip_velocity: Regularisation velocity :math:`\\epsilon_v` (m/s).
            **kwargs: As in :meth:`add_wall`.
        """
        n = np.zeros(3)
        n[axis] = 1.0
        self.potential.add_plane(n, height, kappa, "ground", friction, slip_velocity, kwargs)
        return self

    def add_sphere_obstacle(
        self,
        center_fn: Callable[[float], Sequence[float]] | Sequence[float],
        radius: float,
        kappa: float,
        **kwargs,
    ) -> SoftBody:
        """Kinematic sphere on a prescribed path, frictionless penalty contact.

        Args:
            center_fn: ``t -> centre`` (evaluated at the end time of every step), or a
                fixed centre.
            radius: Sphere radius.
            kappa: Penalty stiffness (Pa/m).
            **kwargs: As in :meth:`add_wall`.
        """
        fn = center_fn if callable(center_fn) else _constant_in_time(center_fn)
        self.potential.add_sphere(fn, radius, kappa, kwargs, self.t)
        return self

    def add_torus_obstacle(
        self,
        center_fn: Callable[[float], Sequence[float]] | Sequence[float],
        axis: Sequence[float],
        major_radius: float,
        minor_radius: float,
        kappa: float,
        **kwargs,
    ) -> SoftBody:
        """Kinematic torus on a prescribed path, frictionless penalty contact
        (:func:`fem_lb.forms.contact.torus_gap`).

        Args:
            center_fn: ``t -> centre`` (evaluated at the end time of every step), or a
                fixed centre.
            axis: Symmetry axis (nonzero; normalised).
            major_radius: :math:`R`, centre to the tube's core circle.
            minor_radius: :math:`r`, the tube's radius (``0 < r < R``).
            kappa: Penalty stiffness (Pa/m).
            **kwargs: As in :meth:`add_wall`.
        """
        fn = center_fn if callable(center_fn) else _constant_in_time(center_fn)
        self.potential.add_torus(fn, axis, major_radius, minor_radius, kappa, kwargs, self.t)
        return self

    def add_box_obstacle(
        self,
        center_fn: Callable[[float], Sequence[float]] | Sequence[float],
        half_extents: Sequence[float],
        kappa: float,
        *,
        rotation: np.ndarray | None = None,
        **kwargs,
    ) -> SoftBody:
        """Kinematic rigid oriented box (a plate) on a prescribed path, frictionless penalty
        contact that keeps the body outside it (:func:`fem_lb.forms.contact.box_gap`).

        Args:
            center_fn: ``t -> centre`` (evaluated at the end time of every step), or a
                fixed centre.
            half_extents: Half-extents along the box's axes (all > 0).
            kappa: Penalty stiffness (Pa/m).
            rotation: 3x3 orthogonal matrix from the box's frame to the world (default
                the identity: axis-aligned).
            **kwargs: As in :meth:`add_wall`.
        """
        fn = center_fn if callable(center_fn) else _constant_in_time(center_fn)
        Q = np.eye(3) if rotation is None else np.asarray(rotation, dtype=np.float64)
        self.potential.add_box(fn, half_extents, Q, kappa, kwargs, self.t)
        return self

    def add_spring(
        self,
        vertices: VertexSelection,
        handle: Callable[[float], Sequence[float]] | Sequence[float],
        stiffness: float,
        t_start: float = 0.0,
        t_end: float = math.inf,
    ) -> SoftBody:
        """A spring that drags a region toward a moving handle (the paper's red lines),
        active while :math:`t_{start} \\le t < t_{end}` (at the midpoint of each step).

        Each selected vertex is pulled toward its position at this call translated by the
        handle's offset from the region's mean position then
        (:mod:`fem_lb.forms.spring`): a rigidly carried region feels the total force
        :math:`k(\\mathbf h(t) - \\bar{\\mathbf x})`, spread by rest volume. Assembled
        into the constant matrix of the fast operator (it is quadratic).

        Args:
            vertices: Selection, see :meth:`vertex_mask`.
            handle: Handle position ``t -> h(t)`` (m; evaluated at the end of each step), or
                a fixed point.
            stiffness: Total stiffness :math:`k > 0` (N/m).
            t_start: Start of the window.
            t_end: End of the window.
        """
        mask = self.vertex_mask(vertices)
        indicator = mask[self.vertex_order.node_vertex].astype(np.float64)
        fn = handle if callable(handle) else _constant_in_time(handle)
        self.potential.add_spring(indicator, fn, stiffness, t_start, t_end, self.t)
        return self

    def add_drag(
        self,
        vertices: VertexSelection,
        force: Callable[[float], Sequence[float]] | Sequence[float],
        t_start: float = 0.0,
        t_end: float = math.inf,
        *,
        kind: str = "body",
    ) -> SoftBody:
        """User drag on a region, active while :math:`t_{start} \\le t < t_{end}`.

        The load is a dead force density times a P1 indicator that is 1 at the selected
        vertices (:func:`~fem_lb.forms.inertia.body_force_energy`, or
        :func:`~fem_lb.forms.inertia.traction_energy` with ``kind="traction"``), switched
        by a 0/1 Constant evaluated at the midpoint of each step.

        Args:
            vertices: Selection, see :meth:`vertex_mask`.
            force: Force per unit rest volume (N/m^3; per rest area for traction), or
                ``t -> force`` (evaluated at the end of each step).
            t_start: Start of the window.
            t_end: End of the window.
            kind: ``"body"`` or ``"traction"`` (on the boundary facets whose vertices are
                all selected, :func:`~fem_lb.forms.inertia.patch_indicator`).
        """
        mask = self.vertex_mask(vertices)
        indicator = mask[self.vertex_order.node_vertex].astype(np.float64)
        fn = force if callable(force) else _constant_in_time(force)
        self.potential.add_drag(indicator, fn, t_start, t_end, kind, self.t)
        return self

    def add_dirichlet(
        self,
        vertices: VertexSelection,
        value: Sequence[float] | np.ndarray | None = None,
        *,
        velocity: Sequence[float] | None = None,
    ) -> SoftBody:
        """Prescribe the displacement of vertices: fixed, or moving at a constant velocity.

        The vertices follow :math:`\\mathbf g(t) = \\mathbf g_0 + \\mathbf w\\,
        (t - t_0)` exactly (:math:`t_0` the body's time at this call, :math:`\\mathbf g_0`
        = ``value``, :math:`\\mathbf w` = ``velocity``): each step (and
        :meth:`solve_static`) imposes :math:`\\mathbf g` at its end time, and their
        velocity is :math:`\\mathbf w`. The displacement of the selected vertices jumps to
        ``value`` at the next step (or :meth:`solve_static`, or :meth:`set_state`).

        Args:
            vertices: Selection, see :meth:`vertex_mask` (calls accumulate; a vertex
                selected again takes the later prescription).
            value: Displacement at :math:`t_0`: a 3-vector for all of them, an ``(N, 3)``
                array (input order; only the selected rows are used), or ``None`` (default)
                for their current displacement (a clamp where they are).
            velocity: Constant velocity :math:`\\mathbf w` (m/s; default zero: fixed).
        """
        self.potential.add_dirichlet(self.vertex_mask(vertices), value, velocity, self.t)
        return self

    def add_damping(self, mass: float = 0.0, stiffness: float = 0.0) -> SoftBody:
        """Rayleigh damping :math:`\\mathbf D = a_m\\mathbf M + a_k\\mathbf K`.

        Adds the dissipation potential :func:`fem_lb.forms.damping.rayleigh_damping_energy`
        (:math:`\\mathbf K` the linear stiffness of the body's Lame parameters at rest,
        for every material model) to each backward-Euler step; in the fast assembly both
        parts are folded into the constant matrix. A later call changes the coefficients;
        with both zero the term is removed. A static solve has no damping.

        Args:
            mass: Mass-proportional coefficient :math:`a_m \\ge 0` (1/s).
            stiffness: Stiffness-proportional coefficient :math:`a_k \\ge 0` (s).
        """
        pot = self.potential
        pot.set_damping(mass, stiffness)
        if pot.damping is not None:
            self.matrices.set_damping_stiffness(pot.mu, pot.lmbda)
        return self

    def add_control(
        self,
        alpha: float,
        *,
        E: float | None = None,
        nu: float | None = None,
        strain: str = "auto",
    ) -> SoftBody:
        """Example control :math:`W_p = \\alpha\\int\\psi_{lin}(\\mathbf u - \\mathbf u_{target})`.

        Args:
            alpha: Example strength :math:`\\alpha \\ge 0` (:meth:`set_alpha` changes it).
            E: Young's modulus of the control material (default: the body's).
            nu: Poisson's ratio of the control material (default: the body's).
            strain: The strain of :math:`W_p` (:data:`~fem_lb.body.potential.CONTROL_STRAINS`):
                ``"linear"`` is the paper's, ``"green"`` the frame-indifferent form of the
                Green strains (no net force or torque: a free body keeps its momenta),
                ``"auto"`` the Green form exactly when no vertex is prescribed
                (docs/design/control.md).
        """
        pot = self.potential
        pot.check_alpha(alpha)
        pot.set_control_strain(strain)
        mu, lmbda = elasticity.lame_from_youngs(
            self.E if E is None else E, self.nu if nu is None else nu
        )
        pot.add_control(alpha, mu, lmbda)
        self.matrices.set_control(pot.control_mu, pot.control_lmbda)
        return self

    def set_alpha(self, alpha: float) -> None:
        """Change the example strength :math:`\\alpha` (no recompilation)."""
        self.potential.set_alpha(alpha)

    def set_target_displacement(self, values: np.ndarray) -> None:
        """Target displacement :math:`\\mathbf u_{target}` at the input vertices ``(N, 3)``."""
        if self.u_target is None:
            raise RuntimeError(f"{self.name}: add_control first")
        self.u_target.x.array[:] = self.state.scatter(values, "target displacement")

    # -----------------------------------------------------------------------------------
    # time stepping, energies and forces
    # -----------------------------------------------------------------------------------
    def step(self, h: float = DEFAULT_DT) -> StepStats:
        """Advance by one backward-Euler step of size ``h`` (halved on failure). Collective.

        Args:
            h: Time step (s).

        Returns:
            The :class:`~fem_lb.body.stepper.StepStats` (also in :attr:`last_stats`).

        Raises:
            StepError: The step failed after ``max_halvings`` halvings; ``u``, ``u_n``,
                ``v_n`` and ``t`` are those of the step's start.
        """
        return self.stepper.step(h)

    def solve_static(self) -> StepStats:
        """Static equilibrium (no inertia) at the current time; sets ``v = 0``. Collective.

        Minimises elastic + gravity + contact + drag + control energy from the current
        displacement. The body must be held (Dirichlet vertices, or a control target)
        against rigid motions, or the Jacobian is singular.

        Raises:
            StepError: SNES did not converge (state unchanged).
        """
        return self.stepper.solve_static()

    def energies(self) -> Energies:
        """Kinetic, elastic, gravity, contact and control energy (global). Collective."""
        return energies(self.potential, self.matrices, self.stepper.operator, self._rest)

    def control_force(self) -> np.ndarray:
        """Control force :math:`-\\alpha\\mathbf K_c(\\mathbf u - \\mathbf u_{target})` (of the
        Green-strain form, :math:`-\\partial W_p^G/\\partial\\mathbf u`, when that is in use).

        Returns:
            ``(N, 3)`` nodal forces in input order on every rank. Collective.
        """
        pot = self.potential
        if pot.alpha is None:
            raise RuntimeError(f"{self.name}: add_control first")
        if pot.green_control:
            form = dolfinx.fem.form(
                ufl.derivative(pot.control_energy(), self.u, ufl.TestFunction(self.V))
            )
            b = dolfinx.fem.petsc.assemble_vector(form)
            b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
            f = -b.array_r.reshape(-1, 3).copy()
            b.destroy()
            return self.state.gather(f)
        d = self.u.x.array - self.u_target.x.array
        return self.state.gather(self.matrices.control_force(d, pot.alpha))
