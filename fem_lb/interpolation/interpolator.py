"""Per-step example interpolation: weights, alignment and target."""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from fem_lb.geometry import check_positions
from fem_lb.interpolation.example_set import ExampleSet
from fem_lb.interpolation.target import TargetResult, TargetSolver
from fem_lb.interpolation.weights import ExampleWeights
from fem_lb.shape_space import Example, ShapeBasis, example_matrix

__all__ = [
    "DEFAULT_SET",
    "ExampleInterpolator",
    "InterpResult",
]


#: name of the example set given as a plain array or list
DEFAULT_SET = "default"


@dataclass(frozen=True)
class InterpResult:
    """Result of :meth:`ExampleInterpolator.step`.

    Attributes:
        weights: ``(k,)`` example weights (Eq. 7) of the current set.
        target_coefficients: ``(m, 3)`` target :math:`t` in the current configuration's
            frame (rotated back).
        displacement: ``(n, 3)`` :math:`\\sum_i d^i f_i/\\lambda_i`, :math:`d = t - c`, at the
            object's surface vertices (Section 5.3).
        rotation: ``(3, 3)`` alignment :math:`R` (the aligned configuration is ``c @ R``;
            the identity without rotation invariance).
        iterations: Gauss--Newton iterations of the target solve (0 in linear mode).
        energy: :math:`\\sum_i w_i E(x(t^\\star), x(e_i))` (NaN in linear mode).
        seconds: Wall time of the whole step.
        coefficients: ``(m, 3)`` the current configuration's coefficients :math:`c`.
        converged: Whether the target solve met its tolerance (``True`` in linear mode).
        alignment_iterations: Newton iterations of the rotation alignment (0 without).
        warm_started: Whether the previous target's predictor was offered as a start (the
            solve starts from the lowest-energy of it, ``cR`` and the linear blend).
        example_set: Name of the example set used.
    """

    weights: np.ndarray
    target_coefficients: np.ndarray
    displacement: np.ndarray
    rotation: np.ndarray
    iterations: int
    energy: float
    seconds: float
    coefficients: np.ndarray
    converged: bool = True
    alignment_iterations: int = 0
    warm_started: bool = False
    example_set: str = DEFAULT_SET

    @property
    def t(self) -> np.ndarray:
        """Alias of :attr:`target_coefficients`."""
        return self.target_coefficients


class ExampleInterpolator:
    r"""Example interpolation of one object, once per time step.

    Per step: the coefficients :math:`c` of the current positions, the rotation
    :math:`R` and weights :math:`w` (Eq. 7) of the aligned :math:`cR`, the target
    (Eq. 6) in the aligned frame, rotated back, and the displacement (Section 5.3);
    ``docs/design/interpolation.md`` has the details.

    Args:
        basis: The object's :class:`~fem_lb.shape_space.ShapeBasis` (its ``m`` modes), or a
            masked region's :class:`~fem_lb.shape_space.MaskedBasis` (with its ``shell``).
        examples: The examples in the object's shape space: a ``(k, m, 3)`` coefficient
            matrix, a list of :class:`~fem_lb.shape_space.Example` (registered to the object)
            or ``(m, 3)`` matrices, or a mapping ``name -> such examples`` for several sets
            (switched with :meth:`use_set`; the first is active).
        rotation_invariant: Align the current configuration to the examples.
        linear: Use the linear blend :math:`\sum_i w_i e_i` as the target (no energy).
        warm_start: Warm-start the weights, the rotation and the target from the previous
            step; ``False`` makes every step cold.
        quasi_newton: Solve the target with the structured quasi-Newton correction of
            :meth:`TargetSolver.solve` (its curvature estimate is carried from
            step to step when warm); ``False``: plain Gauss--Newton / Levenberg--Marquardt.
        gauss_newton_every: With ``quasi_newton``: evaluate :math:`J^TJ` at most every this
            many steps (the secant estimate absorbs its change in between); also after a
            solve that took more than 3 iterations or did not converge.
        warm_radius: The current configuration is offered as a second start only when the
            weights changed by more than this (1-norm) since the previous step.
        k_stretch: Stretching weight of the discrete-shells energy (:class:`TargetSolver`).
        k_bend: Bending weight.
        k_volume: Volume weight (closed surfaces).
        tol: Tolerance of the target solve (:class:`TargetSolver`).
        max_iter: Gauss--Newton iteration bound of the target solve.
        jacobian_dtype: Precision of the Jacobian in :math:`J^TJ` (``float32`` default).
        align_tol: The alignment stops when the Newton step is below this angle (radians).
        align_max_iter: Iteration bound of the alignment.
        shell: ``(rows, triangles)``: the surface that carries the target energy is the basis
            vertices ``rows`` with ``triangles`` in ``rows`` numbering (a volumetric basis,
            :class:`~fem_lb.shape_space.VolumeBasis`: its boundary, positions
            :math:`x_{rest}[rows] + (f/\lambda)[rows](t - c_{rest})`). Default: all the
            basis vertices with ``basis.surface.corner_triangles``.

    Raises:
        ValueError: No examples, examples of the wrong shape, an empty set name.

    Attributes:
        basis: The object's basis.
        m: Number of modes.
        rotation_invariant: See above.
        linear: See above.
        warm_start: See above (may be changed between steps).
        blend_start: Offer the linear blend :math:`\sum_i w_i e_i` as a start of every
            target solve, evaluated first (default ``True``; may be changed between steps).
            With one example it is the minimiser, found with no iteration.
    """

    def __init__(
        self,
        basis: ShapeBasis,
        examples: ArrayLike | Sequence[Example | ArrayLike] | Mapping[str, Any],
        *,
        rotation_invariant: bool = True,
        linear: bool = False,
        warm_start: bool = True,
        quasi_newton: bool = True,
        gauss_newton_every: int = 8,
        warm_radius: float = 0.25,
        k_stretch: float = 1.0,
        k_bend: float = 1.0,
        k_volume: float = 1.0,
        tol: float = 1e-4,
        max_iter: int = 50,
        jacobian_dtype: type = np.float32,
        align_tol: float = 1e-7,
        align_max_iter: int = 30,
        shell: tuple[ArrayLike, ArrayLike] | None = None,
    ) -> None:
        self.basis = basis
        self.m = basis.m
        self.rotation_invariant = bool(rotation_invariant)
        self._linear = bool(linear)
        self.warm_start = bool(warm_start)
        self.quasi_newton = bool(quasi_newton)
        self.gauss_newton_every = max(int(gauss_newton_every), 1)
        self.warm_radius = float(warm_radius)
        self.extrapolate = True
        self.blend_start = True
        self.align_tol = float(align_tol)
        self.align_max_iter = int(align_max_iter)
        self._solver_kw = {
            "k_stretch": k_stretch,
            "k_bend": k_bend,
            "k_volume": k_volume,
            "tol": tol,
            "max_iter": max_iter,
            "jacobian_dtype": jacobian_dtype,
        }
        if shell is None:
            self._rows = None
            self._tri = basis.surface.corner_triangles
        else:
            self._rows = np.asarray(shell[0], dtype=np.int64)
            self._tri = np.asarray(shell[1], dtype=np.int64)
        lam, phi = basis.eigenvalues, basis.eigenvectors
        # c = P (x - 1 w^T x): lambda f^T M and the centroid weights (a masked region's own)
        self._project, self._center = basis.projector()  # (m, n), (n,)
        self._reconstruct = np.ascontiguousarray(phi / lam)  # (n, m)
        self._sets: dict[str, ExampleSet] = {}
        self._current: str | None = None
        if isinstance(examples, Mapping):
            if not examples:
                raise ValueError("no example sets given")
            for name, ex in examples.items():
                self.add_set(name, ex)
        else:
            self.add_set(DEFAULT_SET, examples)

    # ------------------------------------------------------------------ sets
    @property
    def linear(self) -> bool:
        """Whether the target is the linear blend (fixed at construction)."""
        return self._linear

    @property
    def set_names(self) -> list[str]:
        """Names of the example sets, in the order they were added."""
        return list(self._sets)

    @property
    def current_set(self) -> str:
        """Name of the active example set."""
        assert self._current is not None
        return self._current

    @property
    def examples(self) -> np.ndarray:
        """``(k, m, 3)`` examples of the active set."""
        return self._sets[self.current_set].examples

    @property
    def k(self) -> int:
        """Number of examples of the active set."""
        return self.examples.shape[0]

    def example_set(self, name: str | None = None) -> ExampleSet:
        """The :class:`ExampleSet` ``name`` (default: the active one).

        Raises:
            KeyError: An unknown set.
        """
        key = self.current_set if name is None else name
        if key not in self._sets:
            raise KeyError(f"unknown example set {key!r}; known: {self.set_names}")
        return self._sets[key]

    def solver(self, name: str | None = None) -> TargetSolver | None:
        """The precomputed :class:`TargetSolver` of a set (``None``: linear)."""
        return self.example_set(name).solver

    def add_set(self, name: str, examples: ArrayLike | Sequence[Example | ArrayLike]) -> None:
        """Add (or replace) an example set; precomputes its QP and target solver.

        The first set added becomes the active one.

        Raises:
            ValueError: An empty name, no examples or examples of the wrong shape.
        """
        if not isinstance(name, str) or not name:
            raise ValueError(f"an example set needs a non-empty name, got {name!r}")
        ex = example_matrix(self.basis, examples)
        solver = None
        if not self._linear:
            b = self.basis
            rows = slice(None) if self._rows is None else self._rows
            solver = TargetSolver(
                b.x_rest[rows],
                self._tri,
                b.eigenvalues,
                b.eigenvectors[rows],
                b.rest_coefficients,
                ex,
                **self._solver_kw,
            )
        self._sets[name] = ExampleSet(name, ex, solver, ExampleWeights(ex))
        if self._current is None or self._current == name:
            self._current = name
            self._sets[name].reset()

    def use_set(self, name: str) -> None:
        """Switch to the example set ``name`` (no computation; the next step is cold).

        Raises:
            KeyError: An unknown set.
        """
        st = self.example_set(name)
        if name != self._current:
            st.reset()
            self._current = name

    def reset(self) -> None:
        """Forget the warm-start state of the active set (the next step is cold)."""
        self._sets[self.current_set].reset()

    # ------------------------------------------------------------------ step
    def step(self, x_current: ArrayLike) -> InterpResult:
        """One time step: weights, target and displacement for the current positions.

        Args:
            x_current: ``(n, 3)`` current positions of the object's surface vertices (the
                basis mesh's vertices).

        Returns:
            The :class:`InterpResult`.

        Raises:
            MeshError: Positions of the wrong shape or with NaN/inf.
        """
        t0 = time.perf_counter()
        b = self.basis
        x = check_positions(x_current, b.n_vertices, name=f"{b.name}: current positions")
        # = b.coefficients(x): lambda_i f_i^T M (x - centroid), with lambda f^T M precomputed
        c = self._project @ (x - self._center @ x)
        st = self._sets[self.current_set]
        warm = self.warm_start
        if self.rotation_invariant:
            rot, w, y, lin, align_it = st.align(
                c, warm, tol=self.align_tol, max_iter=self.align_max_iter
            )
        else:
            rot, y, align_it = np.eye(3), c, 0
            w = st.weights(y, warm)
            lin = st.blend(w)
        warm_started = False
        if self._linear or st.solver is None:
            t_al, iters, energy, converged = lin, 0, float("nan"), True
        else:
            res, warm_started = self._target(st, w, y, lin, rot, warm)
            t_al, iters, energy, converged = res.t, res.iterations, res.energy, res.converged
        t = t_al @ rot.T
        disp = self._reconstruct @ (t - c)  # = b.displacement(t - c)
        st.state.record(w, rot, t, lin @ rot.T)
        return InterpResult(
            weights=w,
            target_coefficients=t,
            displacement=disp,
            rotation=rot,
            iterations=int(iters),
            energy=float(energy),
            seconds=time.perf_counter() - t0,
            coefficients=c,
            converged=bool(converged),
            alignment_iterations=int(align_it),
            warm_started=warm_started,
            example_set=st.name,
        )

    def _target(
        self,
        st: ExampleSet,
        w: np.ndarray,
        y: np.ndarray,
        lin: np.ndarray,
        rot: np.ndarray,
        warm: bool,
    ) -> tuple[TargetResult, bool]:
        """The target solve in the aligned frame, warm-started; ``(result, warm_started)``.

        Predictor: the previous target's offset from its blend, extrapolated (constant
        rate) and carried to the new blend; also the aligned configuration ``y`` unless the
        weights moved by at most :attr:`warm_radius`; and the blend (:attr:`blend_start`).
        Quasi-Newton: the previous solve's :math:`S` and (while younger than
        :attr:`gauss_newton_every`) its :math:`H_0`.
        """
        ws = st.state
        starts = [y]
        warm_started = False
        if warm and ws.t_prev is not None:
            off = ws.t_prev - ws.lin_prev  # the target's offset from its linear blend
            if ws.off_prev2 is not None and self.extrapolate:
                off = 2.0 * off - ws.off_prev2
            pred = off @ rot + lin
            warm_started = True
            near = float(np.abs(w - ws.w_prev).sum()) <= self.warm_radius
            starts = [pred] if near else [pred, y]
        if self.blend_start:  # first: with one example it is the minimiser (no other residual)
            starts.insert(0, lin)
        curv = gn = None
        if self.quasi_newton:
            m3 = 3 * self.m
            if warm and ws.curvature is not None:
                curv = ws.curvature
                if ws.gn_age < self.gauss_newton_every:
                    gn = ws.gauss_newton
            else:
                curv = np.zeros((m3, m3))
        res = st.solver.solve(w, np.stack(starts), curvature=curv, gauss_newton=gn)
        if self.quasi_newton:
            ws.gn_age = ws.gn_age + 1 if gn is not None else 1
            if not res.converged or res.iterations > 3:  # refresh J^T J at the next step
                ws.gn_age = self.gauss_newton_every
            ws.curvature, ws.gauss_newton = res.curvature, res.gauss_newton
        return res, warm_started
