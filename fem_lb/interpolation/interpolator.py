"""Per-step example interpolation: weights, alignment and target."""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from fem_lb.geometry import check_positions
from fem_lb.interpolation.align import kabsch
from fem_lb.interpolation.target import TargetSolver
from fem_lb.interpolation.weights import ExampleWeights
from fem_lb.shape_space import Example, ShapeBasis, example_matrix

__all__ = [
    "DEFAULT_SET",
    "ExampleInterpolator",
    "InterpResult",
    "RegionalInterpolator",
    "RegionalResult",
]


#: name of the example set given as a plain array or list
DEFAULT_SET = "default"
# Skew generators [e_j]_x, j = 0, 1, 2: [w]_x = sum_j w_j _GEN[j].
_GEN = np.array(
    [
        [[0.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]],
        [[0.0, 0.0, 1.0], [0.0, 0.0, 0.0], [-1.0, 0.0, 0.0]],
        [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]],
    ]
)


def _rodrigues(omega: np.ndarray) -> np.ndarray:
    """:math:`\\exp([\\omega]_\\times)`."""
    theta = float(np.sqrt(omega @ omega))
    k = np.tensordot(omega, _GEN, axes=1)
    if theta < 1e-8:
        return np.eye(3) + k + 0.5 * (k @ k)
    return np.eye(3) + (np.sin(theta) / theta) * k + ((1.0 - np.cos(theta)) / theta**2) * (k @ k)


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
            solve starts from the lower-energy of it and ``cR``).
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


class _ExampleSet:
    """One example set: its matrix, QP, target solver and warm-start state."""

    def __init__(
        self, name: str, examples: np.ndarray, solver: TargetSolver | None, qp: ExampleWeights
    ) -> None:
        self.name = name
        self.examples = examples
        self.flat = np.ascontiguousarray(examples.reshape(examples.shape[0], -1))
        self.solver = solver
        self.qp = qp
        self._faces: dict[tuple[int, ...], tuple[np.ndarray, np.ndarray | None]] = {}
        self.reset()

    def _face(self, face: np.ndarray) -> tuple:
        key = tuple(int(i) for i in face)
        hit = self._faces.get(key)
        if hit is None:
            e0 = self.examples[face[0]]
            q = pinv = None
            full_rank = True
            if face.size > 1:
                dmat = (self.flat[face[1:]] - self.flat[face[0]]).T  # (3m, |F| - 1)
                u, s, vt = np.linalg.svd(dmat, full_matrices=False)
                keep = s > 1e-12 * max(float(s[0]), 1e-300)
                full_rank = bool(keep.all())
                q = np.ascontiguousarray(u[:, keep]) if keep.any() else None
                if full_rank:
                    pinv = (vt.T / s) @ u.T  # (|F| - 1, 3m)
            out = np.setdiff1d(np.arange(self.examples.shape[0]), face)
            hit = self._faces[key] = (e0, q, pinv, full_rank, out)
        return hit

    def face_basis(self, face: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """``(e_{i0}, Q)``: Q an orthonormal basis of span{e_i - e_{i0}} (cached per face)."""
        return self._face(face)[:2]

    def face_weights(self, y: np.ndarray, face: np.ndarray) -> np.ndarray | None:
        r"""The QP (7) minimiser for ``y`` if its support is ``face`` (else ``None``).

        The affine-hull weights of the face, :math:`w_F = (1 - 1^T\alpha, \alpha)` with
        :math:`\alpha = D^+(y - e_{i_0})`, are the QP's answer when they are positive and the
        bound multipliers of the other examples, :math:`\langle e_{i_0} - e_i, r\rangle` with
        :math:`r = y - \sum_i w_i e_i`, are non-negative (KKT of the convex QP). This is the
        QP warm-started from the previous active set, in closed form.
        """
        e0, _, pinv, full_rank, out = self._face(face)
        if not full_rank:
            return None
        w = np.zeros(self.examples.shape[0])
        yf = y.ravel()
        if face.size == 1:
            w[face[0]] = 1.0
        else:
            alpha = pinv @ (yf - e0.ravel())
            w0 = 1.0 - float(alpha.sum())
            if w0 <= 0.0 or np.any(alpha <= 0.0):
                return None
            w[face[0]] = w0
            w[face[1:]] = alpha
        if out.size:
            r = yf - w @ self.flat
            lam = (self.flat[face[0]] - self.flat[out]) @ r
            if np.any(lam < -1e-12 * (1.0 + float(yf @ yf))):
                return None
        return w

    def reset(self) -> None:
        self.w_prev: np.ndarray | None = None
        self.rot_prev: np.ndarray | None = None
        self.rot_prev2: np.ndarray | None = None
        self.t_prev: np.ndarray | None = None  # world frame
        self.lin_prev: np.ndarray | None = None  # world frame
        self.off_prev2: np.ndarray | None = None  # world frame, the step before
        self.curvature: np.ndarray | None = None  # quasi-Newton S, aligned frame
        self.gauss_newton: np.ndarray | None = None  # quasi-Newton H0 = J^T J, aligned frame
        self.gn_age = 0  # steps since H0 was evaluated


class ExampleInterpolator:
    r"""Example interpolation of one object, once per time step (module docstring).

    Args:
        basis: The object's :class:`~fem_lb.shape_space.ShapeBasis` (its ``m`` modes), or a
            masked region's :class:`~fem_lb.shape_space.MaskedBasis` (with its ``shell``).
        examples: The examples in the object's shape space: a ``(k, m, 3)`` coefficient
            matrix, a list of :class:`~fem_lb.shape_space.Example` (registered to the object)
            or ``(m, 3)`` matrices, or a mapping ``name -> such examples`` for several sets
            (switched with :meth:`use_set`; the first is active).
        rotation_invariant: Align the current configuration to the examples (item 2).
        linear: Use the linear blend :math:`\sum_i w_i e_i` as the target (no energy).
        warm_start: Warm-start the weights, the rotation and the target from the previous
            step (module docstring); ``False`` makes every step cold.
        quasi_newton: Solve the target with the structured quasi-Newton correction of
            :meth:`fem_lb.target.TargetSolver.solve` (its curvature estimate is carried from
            step to step when warm); ``False``: plain Gauss--Newton / Levenberg--Marquardt.
        gauss_newton_every: With ``quasi_newton``: evaluate :math:`J^TJ` at most every this
            many steps (the secant estimate absorbs its change in between); also after a
            solve that took more than 3 iterations or did not converge.
        warm_radius: The current configuration is offered as a second start only when the
            weights changed by more than this (1-norm) since the previous step.
        k_stretch: Stretching weight of the discrete-shells energy (:mod:`fem_lb.target`).
        k_bend: Bending weight.
        k_volume: Volume weight (closed surfaces).
        tol: Tolerance of the target solve (:class:`~fem_lb.target.TargetSolver`).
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
        self._sets: dict[str, _ExampleSet] = {}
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

    def solver(self, name: str | None = None) -> TargetSolver | None:
        """The precomputed :class:`~fem_lb.target.TargetSolver` of a set (``None``: linear)."""
        return self._set(name).solver

    def add_set(self, name: str, examples: ArrayLike | Sequence[Example | ArrayLike]) -> None:
        """Add (or replace) an example set; precomputes its QP and target solver.

        The first set added becomes the active one.

        Raises:
            ValueError: An empty name, no examples or examples of the wrong shape.
        """
        if not isinstance(name, str) or not name:
            raise ValueError(f"an example set needs a non-empty name, got {name!r}")
        ex = self._example_matrix(examples)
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
        self._sets[name] = _ExampleSet(name, ex, solver, ExampleWeights(ex))
        if self._current is None or self._current == name:
            self._current = name
            self._sets[name].reset()

    def use_set(self, name: str) -> None:
        """Switch to the example set ``name`` (no computation; the next step is cold).

        Raises:
            KeyError: An unknown set.
        """
        st = self._set(name)
        if name != self._current:
            st.reset()
            self._current = name

    def reset(self) -> None:
        """Forget the warm-start state of the active set (the next step is cold)."""
        self._sets[self.current_set].reset()

    def _set(self, name: str | None) -> _ExampleSet:
        key = self.current_set if name is None else name
        if key not in self._sets:
            raise KeyError(f"unknown example set {key!r}; known: {self.set_names}")
        return self._sets[key]

    def _example_matrix(self, examples: Any) -> np.ndarray:
        if isinstance(examples, np.ndarray) and examples.ndim == 3:
            ex = np.asarray(examples, dtype=np.float64)
            if ex.shape[0] == 0:
                raise ValueError("no examples given: at least one example is required")
            if ex.shape[1:] != (self.m, 3):
                raise ValueError(
                    f"examples of shape {ex.shape[1:]} do not match the basis' ({self.m}, 3)"
                )
            if not np.all(np.isfinite(ex)):
                raise ValueError("examples contain NaN or inf")
            return ex.copy()
        return example_matrix(self.basis, list(examples))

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
            rot, w, y, lin, align_it = self._align(c, st, warm)
        else:
            rot, y, align_it = np.eye(3), c, 0
            w = None
            if warm and st.w_prev is not None:  # the previous active set, if still optimal
                w = st.face_weights(y, np.flatnonzero(st.w_prev > 0.0))
            if w is None:
                w = st.qp.solve(y, warm_start=st.w_prev if warm else None)
            lin = (w @ st.flat).reshape(self.m, 3)
        warm_started = False
        if self._linear or st.solver is None:
            t_al, iters, energy, converged = lin, 0, float("nan"), True
        else:
            starts = y[None]
            if warm and st.t_prev is not None:
                off = st.t_prev - st.lin_prev  # the target's offset from its linear blend
                if st.off_prev2 is not None and self.extrapolate:
                    off = 2.0 * off - st.off_prev2
                pred = off @ rot + lin
                warm_started = True
                near = float(np.abs(w - st.w_prev).sum()) <= self.warm_radius
                starts = pred[None] if near else np.stack([pred, y])
            curv = gn = None
            if self.quasi_newton:
                m3 = 3 * self.m
                if warm and st.curvature is not None:
                    curv = st.curvature
                    if st.gn_age < self.gauss_newton_every:
                        gn = st.gauss_newton
                else:
                    curv = np.zeros((m3, m3))
            res = st.solver.solve(w, starts, curvature=curv, gauss_newton=gn)
            t_al, iters, energy, converged = res.t, res.iterations, res.energy, res.converged
            if self.quasi_newton:
                st.gn_age = st.gn_age + 1 if gn is not None else 1
                if not converged or iters > 3:  # refresh J^T J at the next step
                    st.gn_age = self.gauss_newton_every
                st.curvature, st.gauss_newton = res.curvature, res.gauss_newton
        t = t_al @ rot.T
        disp = self._reconstruct @ (t - c)  # = b.displacement(t - c)
        st.w_prev, st.rot_prev2, st.rot_prev = w, st.rot_prev, rot
        st.off_prev2 = None if st.t_prev is None else st.t_prev - st.lin_prev
        st.t_prev, st.lin_prev = t, lin @ rot.T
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

    # ------------------------------------------------------------------ alignment
    def _align(
        self, c: np.ndarray, st: _ExampleSet, warm: bool
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
        """Joint rotation and weights (module docstring). Returns ``(R, w, cR, blend, its)``.

        Newton on the current face of the simplex (no QP inside), then one QP at the new
        rotation; repeated (rarely) when the QP's support differs from the face.
        """
        ex, flat, qp, m = st.examples, st.flat, st.qp, self.m
        if warm and st.rot_prev is not None:
            rot, w = st.rot_prev, st.w_prev
            if st.rot_prev2 is not None:  # constant angular velocity
                rot = rot @ st.rot_prev2.T @ rot
                u, _, vt = np.linalg.svd(rot)
                rot = u @ vt
        else:  # the best single-example Kabsch fit (equivariant)
            best = np.inf
            rot = np.eye(3)
            for e in ex:
                r_e = kabsch(c, e)
                res = float(np.sum((c @ r_e - e) ** 2))
                if res < best:
                    best, rot = res, r_e
            w = qp.solve(c @ rot)
        its = 0
        for _ in range(8):
            face = np.flatnonzero(w > 0.0)
            rot, n_it = self._face_newton(c, rot, st, face)
            its += n_it
            y = c @ rot
            w_face = st.face_weights(y, face)
            if w_face is not None:  # the face is optimal: the QP's answer (KKT verified)
                w = w_face
                break
            w_new = qp.solve(y, warm_start=w)
            same = np.array_equal(np.flatnonzero(w_new > 0.0), face)
            w = w_new
            if same:
                break
        lin = (w @ flat).reshape(m, 3)
        return rot, w, y, lin, its

    def _face_newton(
        self, c: np.ndarray, rot: np.ndarray, st: _ExampleSet, face: np.ndarray
    ) -> tuple[np.ndarray, int]:
        r"""Minimise :math:`\|P(cR - e_{i_0})\|_F^2` over :math:`R` on a fixed face.

        :math:`P` projects onto the complement of :math:`\mathrm{span}\{e_i - e_{i_0}\}_{i \in
        F}`. With :math:`y = cR`, :math:`r = P(y - e_{i_0})`, :math:`K = y^Tr` and
        :math:`A = y^Ty` (3x3): gradient :math:`g = (K_{21} - K_{12}, K_{02} - K_{20},
        K_{10} - K_{01})`, :math:`B^TB = \mathrm{tr}(A) I - A`, the projected part
        :math:`(Q^TB)^T(Q^TB)` is subtracted, and the second-order term is
        :math:`\mathrm{sym}(K) - \mathrm{tr}(K) I`. A step that increases the objective is
        replaced by the Kabsch step to the current projection (never increases it).
        """
        e0, q = st.face_basis(face)
        tol = self.align_tol
        f_prev = np.inf
        rot_prev, r_prev = rot, np.zeros_like(c)
        eye = np.eye(3)
        for it in range(1, self.align_max_iter + 1):
            y = c @ rot
            r = y - e0
            if q is not None:
                r = r - (q @ (q.T @ r.ravel())).reshape(r.shape)
            f = float(np.sum(r * r))
            if f > f_prev * (1.0 + 1e-12) + 1e-300:  # safeguard: alternation step instead
                rot = kabsch(c, c @ rot_prev - r_prev)
                y = c @ rot
                r = y - e0
                if q is not None:
                    r = r - (q @ (q.T @ r.ravel())).reshape(r.shape)
                f = float(np.sum(r * r))
                if not f < f_prev:
                    return rot_prev, it
            kk = y.T @ r
            aa = y.T @ y
            grad = np.array([kk[2, 1] - kk[1, 2], kk[0, 2] - kk[2, 0], kk[1, 0] - kk[0, 1]])
            gn = np.trace(aa) * eye - aa
            if q is not None:
                # B_j = y G_j: columns (0, y2, -y1), (-y2, 0, y0), (y1, -y0, 0)
                y0, y1, y2 = y[:, 0], y[:, 1], y[:, 2]
                z = np.zeros_like(y0)
                bmat = np.stack(
                    [
                        np.stack([z, y2, -y1], 1),
                        np.stack([-y2, z, y0], 1),
                        np.stack([y1, -y0, z], 1),
                    ]
                ).reshape(3, -1)
                qb = bmat @ q
                gn -= qb @ qb.T
            hess = gn + 0.5 * (kk + kk.T) - np.trace(kk) * eye
            scale = float(np.trace(aa)) * 1e-14 + 1e-300
            try:
                np.linalg.cholesky(hess)
            except np.linalg.LinAlgError:
                hess = gn
            try:
                omega = -np.linalg.solve(hess + scale * eye, grad)
            except np.linalg.LinAlgError:
                return rot, it
            f_prev, rot_prev, r_prev = f, rot, r
            rot = rot @ _rodrigues(omega)
            if float(np.sqrt(omega @ omega)) <= tol:
                return rot, it
        return rot, self.align_max_iter


# --------------------------------------------------------------------------- local regions
@dataclass(frozen=True)
class RegionalResult:
    """Result of :meth:`RegionalInterpolator.step`.

    Attributes:
        displacement: ``(n, 3)`` on the whole surface: every region's displacement
            scattered back (zero outside all regions, averaged where regions overlap).
        results: ``name -> InterpResult`` of every region (its ``displacement`` lives on
            the region's vertices: a local region's submesh, a masked region's vertices).
        seconds: Wall time of the whole step.
    """

    displacement: np.ndarray
    results: dict[str, InterpResult]
    seconds: float

    @property
    def region_weights(self) -> dict[str, np.ndarray]:
        """``name -> (k_r,)`` weights of every region."""
        return {k: r.weights for k, r in self.results.items()}

    @property
    def weights(self) -> np.ndarray:
        """All regions' weights, concatenated in region order."""
        return np.concatenate([r.weights for r in self.results.values()])

    @property
    def iterations(self) -> int:
        """Target-solve iterations, summed over the regions."""
        return int(sum(r.iterations for r in self.results.values()))

    @property
    def converged(self) -> bool:
        """Whether every region's target solve converged."""
        return all(r.converged for r in self.results.values())

    @property
    def example_set(self) -> str:
        """``region:set`` of every region, ``;``-separated."""
        return ";".join(f"{k}:{r.example_set}" for k, r in self.results.items())


class RegionalInterpolator:
    r"""Local examples (paper Section 7): separate weights and targets per region.

    Every region has its own examples and its own :class:`ExampleInterpolator`, so weights
    (Eq. 7), targets (Eq. 6) and the displacement (Section 5.3) are those of the region
    alone. Two kinds of regions, mixed freely in one interpolator:

    * :class:`~fem_lb.shape_space.LocalRegion` (Sec. 7, second paragraph): local-support
      eigenfunctions of the region's submesh; the interpolator works on the submesh basis
      and its target energy is the discrete-shells energy of the submesh.
    * :class:`~fem_lb.shape_space.MaskedRegion` (Sec. 7, first paragraph): the region's
      geometry, zero outside it (centred on the region's centroid), projected onto the
      object's *global* (registered) eigenfunctions,
      :math:`c^R = \lambda f^T M \chi_R(x - \bar x^R)`; the interpolator works on the
      :class:`~fem_lb.shape_space.MaskedBasis` (the global eigenfunctions at the region's
      vertices). Target energy: the discrete-shells energy (:mod:`fem_lb.target`) of the
      region's triangles only (all three corners in the region; an open surface, so no
      volume term), evaluated on the region's Eq. (9) reconstruction
      :math:`x_R(t) = x_{rest,R} + (f/\lambda)_R(t - c^R_{rest})`. The energy outside the
      region is left out on purpose: there the masked coefficients carry no geometry (it
      is zero), and the region's displacement is not applied there either. The
      displacement :math:`(f/\lambda)_R(t - c^R)` is restricted to the region's vertices.

    :meth:`step` projects each region's part of the current surface and scatters every
    region's displacement back to the whole surface: zero outside all regions, the mean
    of the regions' displacements where regions overlap.

    Args:
        regions: ``name -> region`` (all on the same surface), or a sequence of
            ``(name, region)``.
        examples: ``name -> examples`` of every region. An example is one of: a ``(m_r, 3)``
            coefficient matrix in the region's basis; a ``(k, m_r, 3)`` stack of them; a
            ``(n, 3)`` array of positions of the *whole* surface (same-mesh example: its
            region is projected with the region's ``coefficients``); a
            :class:`~fem_lb.shape_space.RegionExample` (the counterpart region on another
            mesh, registered, and that mesh's pose); for a ``LocalRegion``, an
            :class:`~fem_lb.shape_space.Example` whose basis is registered to the region's
            submesh basis.
        **kwargs: Passed to every region's :class:`ExampleInterpolator`
            (``rotation_invariant``, ``linear``, ``tol``, ...; not ``shell``).

    Raises:
        TypeError: A region that is neither a ``LocalRegion`` nor a ``MaskedRegion``.
        ValueError: No regions, regions on different surfaces, a region without examples
            or with examples of the wrong shape or kind, a masked region without triangles.
    """

    def __init__(
        self,
        regions: Mapping[str, Any] | Sequence[tuple[str, Any]],
        examples: Mapping[str, Any],
        **kwargs: Any,
    ) -> None:
        from fem_lb.shape_space import LocalRegion, MaskedRegion

        items = list(regions.items() if isinstance(regions, Mapping) else regions)
        if not items:
            raise ValueError("RegionalInterpolator needs at least one region")
        if "shell" in kwargs:
            raise ValueError("RegionalInterpolator sets every region's shell itself")
        self.regions: dict[str, LocalRegion | MaskedRegion] = {}
        self.interpolators: dict[str, ExampleInterpolator] = {}
        n = None
        for name, region in items:
            if not isinstance(region, LocalRegion | MaskedRegion):
                raise TypeError(
                    f"region {name!r}: expected a LocalRegion or a MaskedRegion, got "
                    f"{type(region).__name__}"
                )
            if name in self.regions:
                raise ValueError(f"region name {name!r} is used twice")
            nv = region.surface.n_vertices
            if n is not None and nv != n:
                raise ValueError(f"region {name!r}: its surface has {nv} vertices, the others' {n}")
            n = nv
            if name not in examples:
                raise ValueError(f"region {name!r} has no examples")
            self.regions[name] = region
            ex = self._region_examples(name, region, examples[name])
            shell = None
            if isinstance(region, MaskedRegion):
                try:
                    shell = region.shell
                except Exception as exc:
                    raise ValueError(f"region {name!r}: {exc}") from None
            self.interpolators[name] = ExampleInterpolator(
                region.region_basis, ex, shell=shell, **kwargs
            )
        self.n_vertices = int(n)
        count = np.zeros(self.n_vertices)
        for region in self.regions.values():
            count[region.vertex_map] += 1.0
        self.mask = count > 0
        self._inv_count = np.where(self.mask, 1.0 / np.maximum(count, 1.0), 0.0)

    @staticmethod
    def _region_examples(name: str, region: Any, examples: Any) -> Any:
        from fem_lb.shape_space import MaskedRegion, RegionExample

        m, n = region.m, region.surface.n_vertices
        if isinstance(examples, np.ndarray) and examples.ndim == 3 and examples.shape[1:] == (m, 3):
            return examples
        if isinstance(examples, Example | RegionExample) or (
            isinstance(examples, np.ndarray) and examples.ndim == 2
        ):
            examples = [examples]
        out: list[Any] = []
        for i, ex in enumerate(examples):
            if isinstance(ex, RegionExample):
                out.append(ex.coefficients(region))
                continue
            if isinstance(ex, Example):
                if isinstance(region, MaskedRegion):
                    raise ValueError(
                        f"region {name!r}: example {i} is an Example; a masked region takes "
                        "whole-surface positions, coefficients or a RegionExample (its "
                        "counterpart MaskedRegion on the example's registered global basis)"
                    )
                out.append(ex)
                continue
            a = np.asarray(ex, dtype=np.float64)
            if a.shape == (n, 3):
                out.append(region.coefficients(a))
            elif a.shape == (m, 3):
                out.append(a)
            else:
                raise ValueError(
                    f"region {name!r}: example {i} has shape {a.shape}; expected whole-surface "
                    f"positions ({n}, 3) or region coefficients ({m}, 3)"
                )
        if not out:
            raise ValueError(f"region {name!r}: no examples given")
        return out

    @property
    def names(self) -> list[str]:
        """Region names, in order."""
        return list(self.regions)

    def reset(self) -> None:
        """Forget every region's warm-start state."""
        for it in self.interpolators.values():
            it.reset()

    def step(self, x_surface: ArrayLike) -> RegionalResult:
        """One time step of every region.

        Args:
            x_surface: ``(n, 3)`` current positions of the whole surface.

        Returns:
            The :class:`RegionalResult`.
        """
        t0 = time.perf_counter()
        x = check_positions(x_surface, self.n_vertices, name="regions: current positions")
        disp = np.zeros((self.n_vertices, 3))
        results: dict[str, InterpResult] = {}
        for name, region in self.regions.items():
            res = self.interpolators[name].step(x[region.vertex_map])
            disp[region.vertex_map] += res.displacement
            results[name] = res
        disp *= self._inv_count[:, None]
        return RegionalResult(disp, results, time.perf_counter() - t0)
