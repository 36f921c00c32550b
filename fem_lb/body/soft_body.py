"""The example-guided soft body: backward-Euler steps with PETSc SNES."""

from __future__ import annotations

import math
import time
import weakref
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from fem_lb.geometry import SurfaceMesh, boundary_of_tetrahedra
from fem_lb.geometry.dolfinx_mesh import VertexOrder, distributed_mesh
from fem_lb.parallel import allreduce, info, petsc_options

__all__ = [
    "ATOL_PER_WEIGHT",
    "DEFAULT_DT",
    "DEFAULT_KAPPA",
    "DEFAULT_REFRESH_RATIO",
    "DEFAULT_SLIP_VELOCITY",
    "DEFAULT_VELOCITY_TOL",
    "Energies",
    "MATERIALS",
    "MAX_HALVINGS",
    "PREDICTORS",
    "ROUNDING_FLOOR",
    "SNES_DEFAULTS",
    "SNES_PREFIX",
    "SoftBody",
    "StepError",
    "StepStats",
    "VertexSelection",
]


#: Options prefix of the SNES (and its KSP/PC) of every :class:`SoftBody`.
SNES_PREFIX = "fem_lb_snes_"
#: Default time step (s).
DEFAULT_DT = 0.005
#: Elastic models understood by :class:`SoftBody`.
MATERIALS = ("stable_neo_hookean", "linear", "stvk")
#: Default penalty stiffness of ground, walls and spheres (Pa/m); see fem_lb.forms.contact
DEFAULT_KAPPA = 1e7
#: Default number of step halvings before a step is given up.
MAX_HALVINGS = 4
#: Default Jacobian reuse threshold of the modified Newton method (see the module docstring).
DEFAULT_REFRESH_RATIO = 0.5
#: Default Newton increment tolerance, in body lengths per second (see the module docstring).
DEFAULT_VELOCITY_TOL = 1e-5
#: Initial guesses of a time step's Newton iteration.
PREDICTORS = ("extrapolated", "constant_velocity")
#: Default regularisation velocity of the smoothed Coulomb friction (m/s), see
#: :meth:`SoftBody.add_wall`.
DEFAULT_SLIP_VELOCITY = 1e-3
#: Library defaults under :data:`SNES_PREFIX` (``snes_atol`` is set from the body's mass).
SNES_DEFAULTS: dict[str, Any] = {
    "snes_type": "newtonls",
    "snes_linesearch_type": "bt",
    "snes_rtol": 1e-8,
    "snes_stol": 1e-12,
    "snes_max_it": 50,
    "ksp_type": "preonly",
    "pc_type": "cholesky",  # the Jacobian is an energy Hessian: symmetric
    "pc_factor_mat_solver_type": "mumps",  # LDL^T with pivoting: indefinite is fine
}
#: ``snes_atol`` default = this times the norm of the nodal weight at 1 m/s^2
#: (residual accuracy of 1e-10 m/s^2 in acceleration)
ATOL_PER_WEIGHT = 1e-10
#: the absolute tolerance is never set below this many rounding units of the step's load
ROUNDING_FLOOR = 1e3 * np.finfo(float).eps


class StepError(RuntimeError):
    """A time step failed even after the allowed halvings (state left at its start)."""


@dataclass
class StepStats:
    """What one :meth:`SoftBody.step` (or :meth:`SoftBody.solve_static`) did.

    Attributes:
        h: The requested step.
        substeps: Number of accepted (sub)steps taken to cover ``h``.
        halvings: Deepest halving level used (0: the step went through at once).
        newton_iterations: SNES iterations over all attempts, failed ones included.
        jacobian_assemblies: Jacobians assembled (each one also means a factorisation).
        failed_solves: SNES solves that did not converge (then retried).
        seconds: Wall time.
        reasons: SNES converged reason (name) of each solve, in order.
    """

    h: float
    substeps: int = 0
    halvings: int = 0
    newton_iterations: int = 0
    jacobian_assemblies: int = 0
    failed_solves: int = 0
    seconds: float = 0.0
    reasons: list[str] = field(default_factory=list)


@dataclass
class Energies:
    """Global energies of the body (J), see :meth:`SoftBody.energies`.

    Attributes:
        kinetic: :math:`\\frac12\\mathbf v^T\\mathbf M\\mathbf v`.
        elastic: :math:`W_i(\\mathbf u)`.
        gravity: :math:`-\\int_\\Omega\\rho\\,\\mathbf g\\cdot(\\mathbf X + \\mathbf u)\\,dX`
            (zero at the coordinate origin, i.e. :math:`m g z_c` for z up).
        contact: Penalty energy of all obstacles at their current positions.
        control: Example-control energy :math:`W_p` (not part of :attr:`total`).
    """

    kinetic: float
    elastic: float
    gravity: float
    contact: float
    control: float = 0.0

    @property
    def total(self) -> float:
        """Mechanical energy of the passive body: kinetic + elastic + gravity + contact."""
        return self.kinetic + self.elastic + self.gravity + self.contact


_REASONS: dict[int, str] = {}


def _reason_name(reason: int) -> str:
    from petsc4py import PETSc

    if not _REASONS:
        for key, val in vars(PETSc.SNES.ConvergedReason).items():
            if not key.startswith("_") and isinstance(val, int):
                _REASONS.setdefault(val, key)
    return _REASONS.get(int(reason), str(reason))


VertexSelection = Callable[[np.ndarray], np.ndarray] | np.ndarray | Sequence[int]


@dataclass
class _Plane:
    normal: Any
    offset: Any
    kappa: Any
    kwargs: dict
    kind: str = "walls"  # "ground" or "walls" (for SoftBody.terms)
    friction: float = 0.0  # Coulomb coefficient mu_f (0: frictionless, no friction form)
    slip_velocity: float = 0.0  # regularisation velocity eps_v (m/s)
    friction_c: Any = None  # Constant mu_f (0 in a static solve)
    slip_c: Any = None  # Constant eps_s = eps_v h


@dataclass
class _Sphere:
    center: Any
    radius: Any
    kappa: Any
    center_fn: Callable[[float], np.ndarray]
    kwargs: dict


@dataclass
class _Drag:
    indicator: Any  # scalar P1 Function (0/1 at the selected vertices)
    force: Any  # vector Constant
    scale: Any  # Constant set to 0/1 each step
    force_fn: Callable[[float], np.ndarray]
    t_start: float
    t_end: float
    kind: str
    weights: np.ndarray  # owned nodal weights: load = weights[:, None] * force


class SoftBody:
    """A tetrahedral P1 soft body with the backward-Euler step of Eq. (1). Collective.

    Args:
        comm: MPI communicator.
        points: ``(N, 3)`` rest positions (identical on every rank; all must be used).
        tets: ``(C, 4)`` tetrahedra (identical on every rank).
        material: ``"stable_neo_hookean"`` (default), ``"linear"`` or ``"stvk"``.
        E: Young's modulus (Pa).
        nu: Poisson's ratio.
        rho: Mass density (kg/m^3).
        name: Name used in messages.
        options: Caller PETSc options under :data:`SNES_PREFIX` (keys without prefix and
            ``-``, e.g. ``{"snes_max_it": 5}``); see :meth:`set_options`.
        assembly: ``"fast"`` (default, see module docstring) or ``"ufl"`` (DOLFINx's
            assembly of the whole residual and Jacobian each iteration).
        refresh_ratio: Reuse the Jacobian while the residual norm contracts at least
            this much per iteration (``None``: reassemble every iteration).
        max_halvings: Step halvings before :class:`StepError`.
        velocity_tol: Newton increment tolerance of a time step in body lengths
            (:attr:`size`) per second: converged once the last update has
            :math:`\\|\\delta\\mathbf u\\|_\\infty \\le` ``velocity_tol`` :math:`L h` (besides
            PETSc's ``rtol``/``atol``/``stol``); ``None``: PETSc's tests only.
        predictor: Initial guess of a step: ``"extrapolated"``
            :math:`\\mathbf u_n + h\\mathbf v_n + h^2\\mathbf a_n` with the last step's
            acceleration :math:`\\mathbf a_n = (\\mathbf v_n - \\mathbf v_{n-1})/h_n`
            (default), or ``"constant_velocity"`` :math:`\\mathbf u_n + h\\mathbf v_n`.

    Attributes:
        mesh: The distributed DOLFINx mesh.
        V: P1 vector space; ``u``, ``u_n``, ``v_n`` its displacement (at :math:`t_{n+1}`
            after a step), previous displacement and velocity.
        surface: Boundary triangles (:class:`~fem_lb.mesh.SurfaceMesh`, identical on every
            rank) with ``volume_vertices`` indexing ``points``.
        t: Current time.
        size: Bounding-box diagonal :math:`L` of the rest shape (the length scale of
            ``velocity_tol``).
        last_stats: :class:`StepStats` of the last step.
    """

    def __init__(
        self,
        comm,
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
    ):
        import dolfinx.fem
        import dolfinx.mesh

        from fem_lb.forms.elasticity import lame_from_youngs

        if material not in MATERIALS:
            raise ValueError(f"{name}: unknown material {material!r}; choose from {MATERIALS}")
        if assembly not in ("fast", "ufl"):
            raise ValueError(f"{name}: assembly must be 'fast' or 'ufl', got {assembly!r}")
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
        self.comm = comm
        self.name = name
        self.material = material
        self.E, self.nu, self.rho = float(E), float(nu), float(rho)
        self.assembly = assembly
        self.refresh_ratio = refresh_ratio
        self.max_halvings = int(max_halvings)
        if velocity_tol is not None and not velocity_tol >= 0:
            raise ValueError(f"{name}: velocity_tol must be >= 0 or None, got {velocity_tol}")
        self.velocity_tol = velocity_tol
        if predictor not in PREDICTORS:
            raise ValueError(f"{name}: predictor must be one of {PREDICTORS}, got {predictor!r}")
        self.predictor = predictor
        self._a_n: np.ndarray | None = None  # last step's acceleration (v_n - v_{n-1}) / h
        self.points = points
        self.n_vertices = len(points)
        #: bounding-box diagonal of the rest shape (the length scale of the tolerances)
        self.size = float(np.linalg.norm(points.max(axis=0) - points.min(axis=0)))
        self.surface: SurfaceMesh = boundary_of_tetrahedra(points, tets, name=name)

        self.mesh = distributed_mesh(comm, "tetrahedron", points, tets)
        self.V = dolfinx.fem.functionspace(self.mesh, ("Lagrange", 1, (3,)))
        self._Q = dolfinx.fem.functionspace(self.mesh, ("Lagrange", 1))
        self.u = dolfinx.fem.Function(self.V, name="u")
        self.u_n = dolfinx.fem.Function(self.V, name="u_n")
        self.v_n = dolfinx.fem.Function(self.V, name="v_n")

        #: local nodes (owned first, then ghosts) <-> input vertices
        self.vertex_order = VertexOrder(self.V, 4, len(points))
        self._n_owned = self.vertex_order.n_owned
        n_local = self.vertex_order.node_vertex.size
        node_input = self.vertex_order.node_vertex
        #: input vertex of every local node (owned first, then ghosts)
        self._node_input = node_input
        #: rest coordinates of the local nodes (from the input, bit-identical)
        self._X = points[node_input]

        mu, lmbda = lame_from_youngs(self.E, self.nu)
        const = dolfinx.fem.Constant
        self._mu = const(self.mesh, float(mu))
        self._lmbda = const(self.mesh, float(lmbda))
        self._rho = const(self.mesh, self.rho)
        self._rho_inertia = const(self.mesh, self.rho)  # 0 in a static solve
        self._dt = const(self.mesh, DEFAULT_DT)
        self._gravity = None
        self._planes: list[_Plane] = []
        self._spheres: list[_Sphere] = []
        self._drags: list[_Drag] = []
        self._fixed = np.zeros(self.n_vertices, dtype=bool)
        # prescribed displacement g(t) = base + velocity t at the fixed local dofs
        self._dirichlet_base = np.zeros(3 * n_local)
        self._dirichlet_velocity = np.zeros(3 * n_local)
        self._dirichlet_moving = False
        self._damping: tuple[float, float] | None = None  # Rayleigh (a_m, a_k)
        self._alpha: float | None = None
        self.u_target = None
        self._options = dict(options or {})
        self.t = 0.0
        self.last_stats: StepStats | None = None
        self._problem = None
        self._mass_matrix = None
        self._control_matrix = None
        self._dirty = True

    # -----------------------------------------------------------------------------------
    # vertex data in input order
    # -----------------------------------------------------------------------------------
    @property
    def snes(self):
        """The ``petsc4py.PETSc.SNES`` of the step (built on first use). Collective."""
        if self._dirty:
            self._build()
        return self._problem.solver

    @property
    def n_dofs(self) -> int:
        """Global number of degrees of freedom (3 per vertex)."""
        return 3 * self.V.dofmap.index_map.size_global

    def _gather(self, local: np.ndarray) -> np.ndarray:
        """Owned nodal values ``(n_local, 3)`` to ``(N, 3)`` in input order. Collective."""
        return self.vertex_order.gather(local)

    def _scatter(self, values: np.ndarray, what: str) -> np.ndarray:
        """``(N, 3)`` input-order values to the local nodal array (ghosts included)."""
        values = np.asarray(values, dtype=np.float64)
        if values.shape != (self.n_vertices, 3):
            raise ValueError(f"{self.name}: {what} must have shape ({self.n_vertices}, 3)")
        return self.vertex_order.scatter(values).reshape(-1)

    def displacement(self) -> np.ndarray:
        """Displacement ``(N, 3)`` at the input vertices, in input order. Collective."""
        return self._gather(self.u.x.array.reshape(-1, 3))

    def velocity(self) -> np.ndarray:
        """Velocity ``(N, 3)`` at the input vertices, in input order. Collective."""
        return self._gather(self.v_n.x.array.reshape(-1, 3))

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
        if displacement is not None:
            arr = self._scatter(displacement, "displacement")
            self.u.x.array[:] = arr
            self.u_n.x.array[:] = arr
        if velocity is not None:
            self.v_n.x.array[:] = self._scatter(velocity, "velocity")
        self._a_n = None  # no acceleration history for a state set from outside
        if self._problem is not None and self._bcs:
            for f in (self.u, self.u_n):
                self._bcs[0].set(f.x.array)
            self._set_fixed_velocity(self.v_n.x.array)

    def vertex_mask(self, selection: VertexSelection) -> np.ndarray:
        """Boolean ``(N,)`` mask of a vertex selection.

        Args:
            selection: A callable ``points (N, 3) -> bool (N,)`` evaluated on the rest
                positions, a boolean mask, or input vertex indices.
        """
        if callable(selection):
            mask = np.asarray(selection(self.points), dtype=bool)
        else:
            sel = np.asarray(selection)
            if sel.dtype == bool:
                mask = sel
            else:
                mask = np.zeros(self.n_vertices, dtype=bool)
                mask[sel.astype(np.int64)] = True
        if mask.shape != (self.n_vertices,):
            raise ValueError(f"{self.name}: vertex selection must give {self.n_vertices} values")
        return mask

    # -----------------------------------------------------------------------------------
    # terms of the incremental potential
    # -----------------------------------------------------------------------------------
    def _vec_const(self, value, what: str):
        import dolfinx.fem

        value = np.asarray(value, dtype=np.float64)
        if value.shape != (3,) or not np.isfinite(value).all():
            raise ValueError(f"{self.name}: {what} must be a finite 3-vector")
        return dolfinx.fem.Constant(self.mesh, value)

    def _const(self, value: float):
        import dolfinx.fem

        return dolfinx.fem.Constant(self.mesh, float(value))

    def add_gravity(self, g: Sequence[float] = (0.0, 0.0, -9.81)) -> SoftBody:
        """Uniform gravity :math:`\\mathbf g` (m/s^2; z up: default ``(0, 0, -9.81)``)."""
        if self._gravity is not None:  # a new value needs no new forms
            self._gravity.value[:] = self._vec_const(g, "g").value
        else:
            self._gravity = self._vec_const(g, "g")
            self._dirty = True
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

        Friction (``friction`` :math:`\\mu_f > 0`) is smoothed Coulomb friction with a
        lagged normal force, :func:`fem_lb.forms.contact.plane_friction_energy` with
        :math:`\\mathbf u_{lag} = \\mathbf u_n`: the normal pressure is that of the
        step's start, the slip :math:`\\mathbf s` that of the step, and the Coulomb
        law is regularised below the slip speed :math:`\\epsilon_v` (``slip_velocity``;
        slip tolerance :math:`\\epsilon_s = \\epsilon_v h`). Why: with the normal force
        lagged the friction force is the gradient of a convex potential in
        :math:`\\mathbf u`, so the step stays the minimisation of an incremental
        potential (symmetric Jacobian, Cholesky, line search) at the cost of an
        :math:`O(h)` lag of the normal force; the regularisation makes that potential
        smooth (at :math:`|\\mathbf v| \\ll \\epsilon_v` the friction is a viscous
        force :math:`\\mu_f\\lambda_n\\mathbf v/\\epsilon_v`, so a body "at rest" creeps
        at speeds below about :math:`\\epsilon_v` times its tangential load over
        :math:`\\mu_f\\lambda_n`). A static solve has no friction.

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
        return self._add_plane(normal, offset, kappa, "walls", friction, slip_velocity, kwargs)

    def _add_plane(
        self, normal, offset, kappa, kind: str, friction: float, slip_velocity: float, kwargs
    ) -> SoftBody:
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
        plane = _Plane(
            self._vec_const(n, "normal"),
            self._const(offset),
            self._const(kappa),
            kwargs,
            kind,
            float(friction),
            float(slip_velocity),
        )
        if friction > 0:
            plane.friction_c = self._const(friction)
            plane.slip_c = self._const(slip_velocity * DEFAULT_DT)
        self._planes.append(plane)
        self._dirty = True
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
        return self._add_plane(n, height, kappa, "ground", friction, slip_velocity, kwargs)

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
        center = self._vec_const(fn(self.t), "sphere centre")
        self._spheres.append(_Sphere(center, self._const(radius), self._const(kappa), fn, kwargs))
        self._dirty = True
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
            kind: ``"body"`` or ``"traction"`` (boundary facets only).
        """
        import dolfinx.fem

        if kind not in ("body", "traction"):
            raise ValueError(f"{self.name}: drag kind must be 'body' or 'traction'")
        mask = self.vertex_mask(vertices)
        chi = dolfinx.fem.Function(self._Q, name="drag_region")
        chi.x.array[:] = mask[self._node_input].astype(np.float64)
        fn = force if callable(force) else _constant_in_time(force)
        self._drags.append(
            _Drag(
                chi,
                self._vec_const(fn(self.t), "force"),
                self._const(0.0),
                fn,
                float(t_start),
                float(t_end),
                kind,
                np.empty(0),
            )
        )
        self._dirty = True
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
        mask = self.vertex_mask(vertices)
        local = mask[self._node_input]
        dofs = (3 * np.flatnonzero(local)[:, None] + np.arange(3)).ravel()
        if value is None:
            g0 = self.u.x.array[dofs]
        else:
            arr = np.asarray(value, dtype=np.float64)
            if arr.shape == (3,):
                arr = np.tile(arr, (self.n_vertices, 1))
            g0 = self._scatter(arr, "Dirichlet value")[dofs]
            if not np.isfinite(g0).all():
                raise ValueError(f"{self.name}: Dirichlet value must be finite")
        w = np.zeros(3) if velocity is None else self._vec_const(velocity, "velocity").value
        w_dofs = np.tile(w, dofs.size // 3)
        self._dirichlet_velocity[dofs] = w_dofs
        self._dirichlet_base[dofs] = g0 - w_dofs * self.t
        self._dirichlet_moving = self._dirichlet_moving or bool(np.any(w))
        self._fixed |= mask
        self._dirty = True
        return self

    def _dirichlet_values(self, t: float) -> np.ndarray:
        """Prescribed displacement :math:`\\mathbf g(t)` at every local dof (0 where free)."""
        if not self._dirichlet_moving:
            return self._dirichlet_base.copy()
        return self._dirichlet_base + self._dirichlet_velocity * t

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
        a_m, a_k = float(mass), float(stiffness)
        if not (math.isfinite(a_m) and math.isfinite(a_k) and a_m >= 0 and a_k >= 0):
            raise ValueError(
                f"{self.name}: damping coefficients must be finite and >= 0, got {mass}, "
                f"{stiffness}"
            )
        damping = (a_m, a_k) if (a_m > 0 or a_k > 0) else None
        if (damping is None) != (self._damping is None):
            self._dirty = True  # the term appears or disappears: new forms
            if damping is not None:
                self._damping_m = self._const(a_m)
                self._damping_k = self._const(a_k)
        self._damping = damping
        return self

    @property
    def damping(self) -> tuple[float, float] | None:
        """Rayleigh coefficients :math:`(a_m, a_k)`, ``None`` without damping."""
        return self._damping

    @property
    def terms(self) -> tuple[str, ...]:
        """Names of the terms in the incremental potential (read-only), in assembly order.

        ``"elasticity"`` and ``"inertia"`` always; then, only when added, ``"damping"``,
        ``"gravity"``, ``"ground"``, ``"walls"``, ``"friction"`` (a plane with
        :math:`\\mu_f > 0`), ``"spheres"``, ``"forces"`` (drags), ``"dirichlet"``
        (prescribed vertices) and ``"control"`` (:math:`W_p`).
        """
        out = ["elasticity", "inertia"]
        kinds = {p.kind for p in self._planes}
        checks = (
            ("damping", self._damping is not None),
            ("gravity", self._gravity is not None),
            ("ground", "ground" in kinds),
            ("walls", "walls" in kinds),
            ("friction", any(p.friction > 0 for p in self._planes)),
            ("spheres", bool(self._spheres)),
            ("forces", bool(self._drags)),
            ("dirichlet", bool(self._fixed.any())),
            ("control", self._alpha is not None),
        )
        return tuple(out + [name for name, on in checks if on])

    def add_control(self, alpha: float, *, E: float | None = None, nu: float | None = None):
        """Example control :math:`W_p = \\alpha\\int\\psi_{lin}(\\mathbf u - \\mathbf u_{target})`.

        Args:
            alpha: Example strength :math:`\\alpha \\ge 0` (:meth:`set_alpha` changes it).
            E: Young's modulus of the control material (default: the body's).
            nu: Poisson's ratio of the control material (default: the body's).
        """
        import dolfinx.fem

        from fem_lb.forms.elasticity import lame_from_youngs

        if not alpha >= 0:
            raise ValueError(f"{self.name}: alpha must be >= 0, got {alpha}")
        mu, lmbda = lame_from_youngs(self.E if E is None else E, self.nu if nu is None else nu)
        self._control_mu = self._const(mu)
        self._control_lmbda = self._const(lmbda)
        self._alpha_c = self._const(alpha)
        self._alpha = float(alpha)
        if self.u_target is None:
            self.u_target = dolfinx.fem.Function(self.V, name="u_target")
        self._control_matrix = None
        self._dirty = True
        return self

    def set_alpha(self, alpha: float) -> None:
        """Change the example strength :math:`\\alpha` (no recompilation)."""
        if self._alpha is None:
            raise RuntimeError(f"{self.name}: add_control first")
        if not alpha >= 0:
            raise ValueError(f"{self.name}: alpha must be >= 0, got {alpha}")
        self._alpha = float(alpha)
        self._alpha_c.value = float(alpha)

    def set_target_displacement(self, values: np.ndarray) -> None:
        """Target displacement :math:`\\mathbf u_{target}` at the input vertices ``(N, 3)``."""
        if self.u_target is None:
            raise RuntimeError(f"{self.name}: add_control first")
        self.u_target.x.array[:] = self._scatter(values, "target displacement")

    def set_options(self, options: Mapping[str, Any] | None) -> None:
        """Replace the caller's PETSc options (applied at the next step). Collective."""
        self._options = dict(options or {})
        if self._problem is not None:
            self._configure_snes()

    # -----------------------------------------------------------------------------------
    # set-up
    # -----------------------------------------------------------------------------------
    def _potential(self):
        """The UFL incremental potential of all terms (reference formulation)."""
        from fem_lb.forms import control, elasticity, inertia

        u = self.u
        Pi = inertia.inertia_energy(u, self.u_n, self.v_n, self._rho_inertia, self._dt)
        Pi += elasticity.elastic_energy(u, self._mu, self._lmbda, self.material)
        damping_energy = self._damping_energy()
        if damping_energy is not None:
            Pi += damping_energy
        if self._gravity is not None:
            Pi += inertia.gravity_energy(u, self._rho, self._gravity)
        for d in self._drags:
            energy = inertia.body_force_energy if d.kind == "body" else inertia.traction_energy
            Pi += energy(u, d.force, scale=d.scale, indicator=d.indicator)
        if self._alpha is not None:
            Pi += control.control_energy(
                u, self.u_target, self._control_mu, self._control_lmbda, self._alpha_c
            )
        contact_energy = self._contact_energy()
        if contact_energy is not None:
            Pi += contact_energy
        friction_energy = self._friction_energy()
        if friction_energy is not None:
            Pi += friction_energy
        return Pi

    def _damping_energy(self):
        """Rayleigh dissipation potential (UFL), ``None`` without damping."""
        from fem_lb.forms import damping

        if self._damping is None:
            return None
        return damping.rayleigh_damping_energy(
            self.u,
            self.u_n,
            self._rho,
            self._mu,
            self._lmbda,
            self._damping_m,
            self._damping_k,
            self._dt,
        )

    def _friction_energy(self):
        """Lagged smoothed-Coulomb friction of the planes with friction, or ``None``."""
        from fem_lb.forms import contact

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
            )
            for p in self._planes
            if p.friction > 0
        ]
        return sum(terms[1:], terms[0]) if terms else None

    def _contact_energy(self):
        from fem_lb.forms import contact

        terms = [
            contact.plane_contact_energy(self.u, p.normal, p.offset, p.kappa, **p.kwargs)
            for p in self._planes
        ] + [
            contact.sphere_contact_energy(self.u, s.center, s.radius, s.kappa, **s.kwargs)
            for s in self._spheres
        ]
        return sum(terms[1:], terms[0]) if terms else None

    def _build(self) -> None:
        """Compile the forms, assemble the constant parts, create the SNES. Collective."""
        import dolfinx.fem
        import dolfinx.fem.petsc
        import ufl

        from fem_lb.forms import control, elasticity

        V = self.V
        fixed_local = self._fixed[self._node_input]
        nodes = np.flatnonzero(fixed_local).astype(np.int32)
        self._bcs = []
        self._fixed_scalar = np.empty(0, dtype=np.int64)
        if self._fixed.any():  # global decision: the bc set-up below is collective
            g = dolfinx.fem.Function(V, name="prescribed")
            g.x.array[:] = self._dirichlet_values(self.t)
            self._bc_value = g
            self._bcs = [dolfinx.fem.dirichletbc(g, nodes)]
            self._fixed_scalar = (3 * nodes[:, None] + np.arange(3)).ravel()
            owned = nodes[nodes < self._n_owned].astype(np.int64)
            start = V.dofmap.index_map.local_range[0]
            self._fixed_global_rows = (3 * (start + owned)[:, None] + np.arange(3)).ravel()
            for f in (self.u, self.u_n):
                self._bcs[0].set(f.x.array)
            self._set_fixed_velocity(self.v_n.x.array)

        Pi = self._potential()
        F = ufl.derivative(Pi, self.u, ufl.TestFunction(V))
        J = ufl.derivative(F, self.u, ufl.TrialFunction(V))
        self._problem = None  # free the old SNES first
        self._problem = dolfinx.fem.petsc.NonlinearProblem(
            F, self.u, J=J, bcs=self._bcs, petsc_options_prefix=SNES_PREFIX
        )
        A = self._problem.A
        A.setOption(A.Option.SYMMETRIC, True)

        # -- constant parts (same sparsity as the Jacobian) --------------------------
        du, v = ufl.TrialFunction(V), ufl.TestFunction(V)
        if self._mass_matrix is None:
            self._mass_form = dolfinx.fem.form(
                ufl.inner(du, v) * ufl.dx(metadata={"quadrature_degree": 2})
            )
        # give A its (full P1) pattern and an assembled state
        A.zeroEntries()
        dolfinx.fem.petsc.assemble_matrix(A, self._mass_form)
        A.assemble()
        if self._mass_matrix is None:
            self._mass_matrix = A.duplicate(copy=True)
            ones = self._mass_matrix.createVecRight()
            ones.set(1.0)
            self._nodal_mass1 = self._mass_matrix.createVecLeft()  # int phi_i dX per comp
            self._mass_matrix.mult(ones, self._nodal_mass1)
            ones.destroy()
            if self.material == "linear":
                k = control.control_hessian(V, self._mu, self._lmbda, 1.0)
                self._stiffness = self._assemble_like(dolfinx.fem.form(k))
            else:
                self._stiffness = None
        if self._alpha is not None and self._control_matrix is None:
            k = control.control_hessian(V, self._control_mu, self._control_lmbda, 1.0)
            self._control_matrix = self._assemble_like(dolfinx.fem.form(k))
        self._damping_stiffness = None  # K of the stiffness-proportional damping
        if self._damping is not None:
            if self._stiffness is not None:
                self._damping_stiffness = self._stiffness
            else:
                if getattr(self, "_rest_stiffness", None) is None:
                    k = control.control_hessian(V, self._mu, self._lmbda, 1.0)
                    self._rest_stiffness = self._assemble_like(dolfinx.fem.form(k))
                self._damping_stiffness = self._rest_stiffness
        m1 = self._nodal_mass1.array_r.reshape(-1, 3)[:, 0].copy()
        for d in self._drags:
            if d.kind == "body":
                d.weights = self._mass_matrix_weights(d.indicator)
            else:
                d.weights = self._facet_weights(d.indicator)
        self._m1 = m1
        self._weight_norm = math.sqrt(
            allreduce(self.comm, float(3.0 * np.sum((self.rho * m1) ** 2)))
        )

        # -- nonlinear part: elastic (non-quadratic material) + contact ------------------
        nl = None
        if self.material != "linear":
            nl = elasticity.elastic_energy(self.u, self._mu, self._lmbda, self.material)
            self._elastic_energy_form = dolfinx.fem.form(nl)
        cen = self._contact_energy()
        self._contact_energy_form = dolfinx.fem.form(cen) if cen is not None else None
        if cen is not None:
            nl = cen if nl is None else nl + cen
        fen = self._friction_energy()
        if fen is not None:
            nl = fen if nl is None else nl + fen
        if nl is not None:
            R_nl = ufl.derivative(nl, self.u, v)
            self._R_nl = dolfinx.fem.form(R_nl)
            self._J_nl = dolfinx.fem.form(ufl.derivative(R_nl, self.u, du))
        else:
            self._R_nl = self._J_nl = None

        self._C_full = self._mass_matrix.duplicate(copy=True)  # rho w M1 + K_lin + alpha K_c
        self._C_bc = self._mass_matrix.duplicate(copy=True)
        self._C_bc.setOption(A.Option.KEEP_NONZERO_PATTERN, True)
        self._C_key = None
        self._A_key = None
        self._rhs = A.createVecLeft()
        self._work = A.createVecLeft()
        # the SNES holds its callbacks where Python's garbage collector cannot see them:
        # weak references, so that a dropped body is freed at once (on every rank alike)
        snes = self._problem.solver
        if self.assembly == "fast":
            snes.setFunction(_weak(self._residual), self._problem.b)
            snes.setJacobian(_weak(self._jacobian), A, A)
        else:  # DOLFINx's own callback, counted
            ctx = {
                "u": self.u,
                "jacobian": self._problem.J,
                "preconditioner": None,
                "bcs": self._bcs,
            }
            snes.setJacobian(_weak(self._counted_jacobian), A, self._problem.P_mat, kargs=ctx)
        self._configure_snes()
        self._init_csr_jacobian()
        self._dirty = False

    def _counted_jacobian(self, snes, x, A, P, **kwargs) -> None:
        import dolfinx.fem.petsc

        self._stats.jacobian_assemblies += 1
        dolfinx.fem.petsc.assemble_jacobian(snes, x, A, P, **kwargs)

    def _assemble_like(self, form):
        """Assemble a bilinear form into a matrix with the Jacobian's sparsity."""
        import dolfinx.fem.petsc

        M = self._mass_matrix.duplicate()
        M.zeroEntries()
        dolfinx.fem.petsc.assemble_matrix(M, form)
        M.assemble()
        return M

    def _mass_matrix_weights(self, chi) -> np.ndarray:
        """Owned nodal weights ``int chi phi_i dX`` (exact for a P1 indicator)."""
        x = self._mass_matrix.createVecRight()
        y = self._mass_matrix.createVecLeft()
        x.array_w[:] = np.repeat(chi.x.array[: self._n_owned], 3)
        self._mass_matrix.mult(x, y)
        w = y.array_r.reshape(-1, 3)[:, 0].copy()
        x.destroy()
        y.destroy()
        return w

    def _facet_weights(self, chi) -> np.ndarray:
        """Owned nodal weights ``int_dOmega chi phi_i dA`` (degree 2, exact for P1)."""
        import dolfinx.fem
        import dolfinx.fem.petsc
        import ufl

        q = ufl.TestFunction(self._Q)
        ds = ufl.ds(domain=self.mesh, metadata={"quadrature_degree": 2})
        b = dolfinx.fem.petsc.assemble_vector(dolfinx.fem.form(chi * q * ds))
        b.ghostUpdate(addv=_add(), mode=_reverse())
        w = b.array_r.copy()
        b.destroy()
        return w

    def _snes_defaults(self) -> dict[str, Any]:
        """:data:`SNES_DEFAULTS` with the body's absolute tolerance."""
        return dict(SNES_DEFAULTS, snes_atol=ATOL_PER_WEIGHT * self._weight_norm)

    def _configure_snes(self) -> None:
        """Apply defaults < caller options < command line to the SNES. Collective."""
        snes = self._problem.solver
        with petsc_options(SNES_PREFIX, self._snes_defaults(), self._options):
            snes.setFromOptions()
        self._tolerances = snes.getTolerances()
        snes.setConvergenceTest(_weak(self._converged))

    def _set_fixed_velocity(self, arr: np.ndarray) -> None:
        """The prescribed velocity at the Dirichlet dofs of a local velocity array."""
        if self._fixed_scalar.size:
            arr[self._fixed_scalar] = self._dirichlet_velocity[self._fixed_scalar]

    # -----------------------------------------------------------------------------------
    # per-step data and SNES callbacks
    # -----------------------------------------------------------------------------------
    def _update_constant_matrix(self, w: float) -> None:
        """``C = rho (w + a_m/h) M1 + K_lin + (a_k/h) K + alpha K_c`` and its Dirichlet
        version, if changed (``w = 1/h^2``; static: no inertia, no damping)."""
        from petsc4py import PETSc

        key = (w, self._alpha, self._damping)
        if key == self._C_key:
            return
        same = PETSc.Mat.Structure.SAME_NONZERO_PATTERN
        a_m, a_k = self._damping if (self._damping is not None and w > 0) else (0.0, 0.0)
        wd = math.sqrt(w)  # 1/h
        C = self._C_full
        self._mass_matrix.copy(C, same)
        C.scale(self.rho * (w + a_m * wd))
        if self._stiffness is not None:
            C.axpy(1.0, self._stiffness, same)
        if a_k > 0:
            C.axpy(a_k * wd, self._damping_stiffness, same)
        if self._alpha is not None:
            C.axpy(self._alpha, self._control_matrix, same)
        C.copy(self._C_bc, same)
        if self._bcs:  # collective, on every rank alike
            self._C_bc.zeroRowsColumns(self._fixed_global_rows.astype(PETSc.IntType), 1.0)
        self._C_key = key

    def _prepare(self, h: float | None, t_next: float) -> None:
        """Set the time-dependent Constants and the step's right-hand side."""
        static = h is None
        w = 0.0 if static else 1.0 / h**2
        self._w = w
        self._dt.value = 1.0 if static else h
        self._rho_inertia.value = 0.0 if static else self.rho
        if self._damping is not None:  # no damping in a static solve
            self._damping_m.value = 0.0 if static else self._damping[0]
            self._damping_k.value = 0.0 if static else self._damping[1]
        for p in self._planes:
            if p.friction > 0:  # no friction in a static solve
                p.friction_c.value = 0.0 if static else p.friction
                p.slip_c.value = p.slip_velocity * (1.0 if static else h)
        if self._dirichlet_moving and self._bcs:
            self._bc_value.x.array[:] = self._dirichlet_values(t_next)
        for s in self._spheres:
            s.center.value[:] = np.asarray(s.center_fn(t_next), dtype=np.float64)
        t_mid = t_next if static else t_next - 0.5 * h
        for d in self._drags:
            d.force.value[:] = np.asarray(d.force_fn(t_next), dtype=np.float64)
            d.scale.value = 1.0 if d.t_start <= t_mid < d.t_end else 0.0
        if self.assembly != "fast":
            return
        self._update_constant_matrix(w)
        n = self._n_owned
        rhs = self._rhs
        # inertial prediction u~ = u_n + h v_n; mass damping a_m rho M1 u_n / h
        if w > 0.0:
            a_m, a_k = self._damping or (0.0, 0.0)
            u_n = self.u_n.x.array[: 3 * n]
            self._work.array_w[:] = (u_n + h * self.v_n.x.array[: 3 * n]) + a_m * h * u_n
            self._mass_matrix.mult(self._work, rhs)
            rhs.scale(self.rho * w)
            if a_k > 0:  # stiffness damping a_k K u_n / h
                self._work.array_w[:] = u_n
                self._damping_stiffness.mult(self._work, self._w_vec())
                rhs.axpy(a_k / h, self._w_vec())
        else:
            rhs.set(0.0)
        if self._alpha is not None:
            self._work.array_w[:] = self.u_target.x.array[: 3 * n]
            self._control_matrix.mult(self._work, self._w_vec())
            rhs.axpy(self._alpha, self._w_vec())
        load = np.zeros((n, 3))
        if self._gravity is not None:
            load += self.rho * self._m1[:, None] * self._gravity.value[None, :]
        for d in self._drags:
            if d.scale.value != 0.0:
                load += d.scale.value * d.weights[:, None] * d.force.value[None, :]
        rhs.array_w[:] += load.ravel()
        # rounding floor of the absolute tolerance
        rtol, atol, stol, max_it = self._tolerances
        floor = ROUNDING_FLOOR * rhs.norm()
        self._problem.solver.setTolerances(atol=max(atol, floor))

    def _converged(self, snes, it: int, norms) -> int:
        r"""PETSc's default test (atol, rtol, stol, divtol) plus the increment test.

        Increment test (time steps only, ``velocity_tol`` not ``None``): converged when
        the last Newton update satisfies :math:`\|\delta\mathbf u\|_\infty \le`
        ``velocity_tol`` :math:`\cdot L\,h` (:math:`L` = :attr:`size`), i.e. the step's
        velocity is known to ``velocity_tol`` body lengths per second.
        """
        xnorm, ynorm, fnorm = norms
        R = snes.ConvergedReason
        rtol, atol, stol, _ = snes.getTolerances()
        if it == 0:
            self._f0 = fnorm
        if not math.isfinite(fnorm):
            return R.DIVERGED_FUNCTION_NANORINF
        if fnorm < atol:
            return R.CONVERGED_FNORM_ABS
        if it == 0:
            return R.ITERATING
        if fnorm <= rtol * self._f0:
            return R.CONVERGED_FNORM_RELATIVE
        if ynorm < stol * xnorm:
            return R.CONVERGED_SNORM_RELATIVE
        divtol = snes.getDivergenceTolerance()
        if divtol > 0 and fnorm > divtol * self._f0:
            return R.DIVERGED_DTOL
        if self.velocity_tol is not None and self._w > 0.0:
            dinf = snes.getSolutionUpdate().norm(_norm_inf())
            if dinf <= self.velocity_tol * self.size / math.sqrt(self._w):
                return R.CONVERGED_SNORM_RELATIVE
        return R.ITERATING

    def _w_vec(self):
        if not hasattr(self, "_work2"):
            self._work2 = self._rhs.duplicate()
        return self._work2

    def _residual(self, snes, x, b) -> None:
        """Fast residual ``C x - r + R_nl(x)``, Dirichlet rows ``x - g``."""
        import dolfinx.fem.petsc

        x.ghostUpdate(addv=_insert(), mode=_forward())
        dolfinx.fem.petsc.assign(x, self.u)
        self._C_full.mult(x, b)
        b.axpy(-1.0, self._rhs)
        if self._R_nl is not None:
            with b.localForm() as bl:
                bl.array_w[3 * self._n_owned :] = 0.0
            dolfinx.fem.petsc.assemble_vector(b, self._R_nl)
            b.ghostUpdate(addv=_add(), mode=_reverse())
        dolfinx.fem.petsc.set_bc(b, self._bcs, x0=x, alpha=-1.0)

    def _jacobian(self, snes, x, A, P) -> None:
        """Fast Jacobian ``C + J_nl(x)``; reused while Newton contracts (module docstring)."""
        import dolfinx.fem.petsc

        it = snes.getIterationNumber()
        fnorm = snes.getFunctionNorm()
        if self._J_nl is None:
            refresh = self._A_key != self._C_key
        elif it == 0 and self._assembled_at_start:
            refresh = False  # assembled at this very point by _solve
        else:
            refresh = (
                self._A_key != self._C_key
                or self._always_refresh
                or (it > 0 and fnorm > self._ratio * self._last_fnorm)
            )
        self._last_fnorm = fnorm
        if refresh:
            x.ghostUpdate(addv=_insert(), mode=_forward())
            dolfinx.fem.petsc.assign(x, self.u)
            self._assemble_jacobian(A)

    def _init_csr_jacobian(self) -> None:
        r"""Serial fast path of :meth:`_assemble_jacobian` (set up once per build).

        DOLFINx's insertion into a PETSc AIJ matrix, one cell at a time, costs more than
        the kernels of a P1 Hessian (measured on the 8k-DOF benchmark body: 29 ms against
        12 ms). In serial :math:`\mathbf J_{nl}` is therefore assembled into a DOLFINx
        block CSR matrix (3 x 3 blocks, pattern built once) and its values are written into
        the PETSc matrix in one call, at positions in PETSc's scalar AIJ layout that are
        looked up (and checked) here; in parallel DOLFINx's PETSc assembly is used.
        """
        self._csr = None
        if self.assembly != "fast" or self._J_nl is None or self.comm.size > 1:
            return
        import dolfinx.fem
        import dolfinx.la

        Jc = dolfinx.fem.create_matrix(self._J_nl, dolfinx.la.BlockMode.compact)
        ai, aj, _ = self._C_bc.getValuesCSR()
        bp, bj = Jc.indptr, Jc.indices
        n = bp.size - 1
        if Jc.block_size != [3, 3] or ai.size != 3 * n + 1:
            return
        # the AIJ position of entry (a, b) of block (I, J): row 3I + a, column 3J + b,
        # found among PETSc's (row, column) keys, which ascend (a superset is fine)
        rows = np.repeat(np.arange(n), np.diff(bp))  # block row of each block
        a = np.arange(3)
        r = 3 * rows[:, None, None] + a[None, :, None]
        c = 3 * bj[:, None, None].astype(np.int64) + a[None, None, :]
        ncol = 3 * n + 1
        keys = (np.repeat(np.arange(ai.size - 1), np.diff(ai)) * ncol + aj).astype(np.int64)
        want = (r * ncol + c).ravel()
        pos = np.searchsorted(keys, want)
        if pos.size and (pos.max() >= keys.size or not np.array_equal(keys[pos], want)):
            return  # an entry outside PETSc's pattern: keep DOLFINx's PETSc assembly
        self._csr = {"J": Jc, "ai": ai, "aj": aj, "pos": pos, "key": None, "C": None}

    def _assemble_jacobian(self, A) -> None:
        """``A = C_bc + J_nl(u)`` with Dirichlet rows/columns of the identity. Collective."""
        import dolfinx.fem.petsc
        from petsc4py import PETSc

        csr = getattr(self, "_csr", None)
        if csr is not None:
            if csr["key"] != self._C_key:
                csr["C"] = self._C_bc.getValuesCSR()[2].copy()
                csr["key"] = self._C_key
            Jc = csr["J"]
            Jc.data[:] = 0.0
            dolfinx.fem.assemble_matrix(Jc, self._J_nl, self._bcs, diag=0.0)
            vals = csr["C"].copy()
            vals[csr["pos"]] += Jc.data
            A.setValuesCSR(csr["ai"], csr["aj"], vals)
            A.assemble()
            self._A_key = self._C_key
            self._stats.jacobian_assemblies += 1
            return
        self._C_bc.copy(A, PETSc.Mat.Structure.SAME_NONZERO_PATTERN)
        if self._J_nl is not None:
            dolfinx.fem.petsc.assemble_matrix(A, self._J_nl, self._bcs, diag=1.0)
        A.assemble()
        self._A_key = self._C_key
        self._stats.jacobian_assemblies += 1

    # -----------------------------------------------------------------------------------
    # time stepping
    # -----------------------------------------------------------------------------------
    def _snapshot(self) -> tuple:
        a_n = None if self._a_n is None else self._a_n.copy()
        return (self.u.x.array.copy(), self.u_n.x.array.copy(), self.v_n.x.array.copy(), self.t,
                a_n)  # fmt: skip

    def _restore(self, snap: tuple) -> None:
        u, u_n, v_n, t, a_n = snap
        self.u.x.array[:] = u
        self.u_n.x.array[:] = u_n
        self.v_n.x.array[:] = v_n
        self.t = t
        self._a_n = a_n

    def _solve(self, h: float | None, fresh: bool) -> tuple[bool, str]:
        """One SNES solve from the prediction; ``u`` is reset to ``u_n`` on failure."""
        t_next = self.t if h is None else self.t + h
        self._prepare(h, t_next)
        if h is not None:
            self.u.x.array[:] = self.u_n.x.array + h * self.v_n.x.array
            if self.predictor == "extrapolated" and self._a_n is not None:
                self.u.x.array[:] += h * h * self._a_n
        if self._bcs:
            self._bcs[0].set(self.u.x.array)
        self._always_refresh = fresh or self.refresh_ratio is None
        self._ratio = self.refresh_ratio or 0.0
        # a Jacobian for another (h, alpha) is rebuilt here, not left to the callback, so
        # that PETSc's lag options cannot keep it
        self._assembled_at_start = self.assembly == "fast" and self._A_key != self._C_key
        if self._assembled_at_start:
            self._assemble_jacobian(self._problem.A)
        snes = self._problem.solver
        with petsc_options(SNES_PREFIX, self._snes_defaults(), self._options):
            self._problem.solve()
        reason = snes.getConvergedReason()
        self._stats.newton_iterations += snes.getIterationNumber()
        finite = bool(allreduce(self.comm, int(np.isfinite(self.u.x.array).all()), "min"))
        ok = reason > 0 and finite
        name = _reason_name(reason) if finite else f"{_reason_name(reason)} (non-finite u)"
        self._stats.reasons.append(name)
        if not ok:
            self._stats.failed_solves += 1
            self.u.x.array[:] = self.u_n.x.array
            self._A_key = None  # the Jacobian may be that of a bad state
        return ok, name

    def _advance(self, h: float, depth: int) -> None:
        reuse = self._J_nl is not None and self.refresh_ratio is not None
        ok, reason = self._solve(h, fresh=False)
        if not ok and reuse and self.assembly == "fast":
            ok, reason = self._solve(h, fresh=True)
        if ok:
            u = self.u.x.array
            v = (u - self.u_n.x.array) / h
            if self.predictor == "extrapolated":  # the next step's guess needs a_n
                self._a_n = (v - self.v_n.x.array) / h
            self.v_n.x.array[:] = v
            self.u_n.x.array[:] = u
            self.t += h
            self._stats.substeps += 1
            return
        if depth >= self.max_halvings:
            raise StepError(
                f"{self.name}: backward-Euler step failed at t = {self.t:.9g} with h = {h:.3g} "
                f"after {depth} halvings (SNES: {reason}); state restored to the start of "
                f"the step"
            )
        info(
            self.comm,
            "%s: step at t = %.9g, h = %.3g failed (%s); retrying as 2 steps of %.3g",
            self.name,
            self.t,
            h,
            reason,
            h / 2,
        )
        self._stats.halvings = max(self._stats.halvings, depth + 1)
        self._advance(0.5 * h, depth + 1)
        self._advance(0.5 * h, depth + 1)

    def step(self, h: float = DEFAULT_DT) -> StepStats:
        """Advance by one backward-Euler step of size ``h`` (halved on failure). Collective.

        Args:
            h: Time step (s).

        Returns:
            The :class:`StepStats` (also in :attr:`last_stats`).

        Raises:
            StepError: The step failed after ``max_halvings`` halvings; ``u``, ``u_n``,
                ``v_n`` and ``t`` are those of the step's start.
        """
        if not h > 0:
            raise ValueError(f"{self.name}: time step must be positive, got {h}")
        t0 = time.perf_counter()
        if self._dirty:
            self._build()
        self._stats = StepStats(h=h)
        snap = self._snapshot()
        try:
            self._advance(float(h), 0)
        except BaseException:
            self._restore(snap)
            self._A_key = None
            raise
        finally:
            self._stats.seconds = time.perf_counter() - t0
            self.last_stats = self._stats
        return self._stats

    def solve_static(self) -> StepStats:
        """Static equilibrium (no inertia) at the current time; sets ``v = 0``. Collective.

        Minimises elastic + gravity + contact + drag + control energy from the current
        displacement. The body must be held (Dirichlet vertices, or a control target)
        against rigid motions, or the Jacobian is singular.

        Raises:
            StepError: SNES did not converge (state unchanged).
        """
        t0 = time.perf_counter()
        if self._dirty:
            self._build()
        self._stats = StepStats(h=0.0)
        self.u_n.x.array[:] = self.u.x.array
        try:
            ok, reason = self._solve(None, fresh=True)
        finally:
            self._stats.seconds = time.perf_counter() - t0
            self.last_stats = self._stats
        if not ok:
            raise StepError(f"{self.name}: static solve failed (SNES: {reason})")
        self.u_n.x.array[:] = self.u.x.array
        self.v_n.x.array[:] = 0.0
        self._stats.substeps = 1
        return self._stats

    # -----------------------------------------------------------------------------------
    # energies and forces
    # -----------------------------------------------------------------------------------
    def _vec(self, arr: np.ndarray):
        """A (new) PETSc vector with the owned part of a local nodal array."""
        x = self._mass_matrix.createVecRight()
        x.array_w[:] = arr[: 3 * self._n_owned]
        return x

    def energies(self) -> Energies:
        """Kinetic, elastic, gravity, contact and control energy (global). Collective."""
        import dolfinx.fem

        if self._dirty:
            self._build()
        M = self._mass_matrix
        u = self._vec(self.u.x.array)
        y = M.createVecLeft()
        v = self._vec(self.v_n.x.array)
        M.mult(v, y)
        kinetic = 0.5 * self.rho * v.dot(y)
        if self._stiffness is not None:
            self._stiffness.mult(u, y)
            elastic = 0.5 * u.dot(y)
        else:
            elastic = allreduce(self.comm, dolfinx.fem.assemble_scalar(self._elastic_energy_form))
        gravity = 0.0
        if self._gravity is not None:
            x = self._vec(self._X.reshape(-1) + self.u.x.array)
            g = np.tile(self._gravity.value, self._n_owned)
            gravity = -self.rho * allreduce(
                self.comm, float(np.dot(g * np.repeat(self._m1, 3), x.array_r))
            )
            x.destroy()
        contact = 0.0
        if self._contact_energy_form is not None:
            contact = allreduce(self.comm, dolfinx.fem.assemble_scalar(self._contact_energy_form))
        control = 0.0
        if self._alpha is not None:
            d = self._vec(self.u.x.array - self.u_target.x.array)
            self._control_matrix.mult(d, y)
            control = 0.5 * self._alpha * d.dot(y)
            d.destroy()
        for vec in (u, y, v):
            vec.destroy()
        return Energies(float(kinetic), float(elastic), float(gravity), float(contact), control)

    def control_force(self) -> np.ndarray:
        """Control force :math:`-\\alpha\\mathbf K_c(\\mathbf u - \\mathbf u_{target})`.

        Returns:
            ``(N, 3)`` nodal forces in input order on every rank. Collective.
        """
        if self._alpha is None:
            raise RuntimeError(f"{self.name}: add_control first")
        if self._dirty:
            self._build()
        d = self._vec(self.u.x.array - self.u_target.x.array)
        y = self._control_matrix.createVecLeft()
        self._control_matrix.mult(d, y)
        f = -self._alpha * y.array_r.reshape(-1, 3)
        d.destroy()
        y.destroy()
        return self._gather(f)


def _constant_in_time(value: Sequence[float]) -> Callable[[float], np.ndarray]:
    """``t -> value`` for a fixed 3-vector."""
    vec = np.array(value, dtype=np.float64)

    def at(t: float) -> np.ndarray:
        return vec

    return at


def _weak(method: Callable) -> Callable:
    """A callable that forwards to a bound method without keeping its object alive."""
    ref = weakref.WeakMethod(method)

    def call(*args, **kwargs):
        return ref()(*args, **kwargs)

    return call


def _norm_inf():
    from petsc4py import PETSc

    return PETSc.NormType.NORM_INFINITY


def _insert():
    from petsc4py import PETSc

    return PETSc.InsertMode.INSERT


def _add():
    from petsc4py import PETSc

    return PETSc.InsertMode.ADD


def _forward():
    from petsc4py import PETSc

    return PETSc.ScatterMode.FORWARD


def _reverse():
    from petsc4py import PETSc

    return PETSc.ScatterMode.REVERSE
