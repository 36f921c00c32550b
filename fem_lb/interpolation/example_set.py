"""One example set of an interpolator: examples, QP, target solver and warm-start state."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fem_lb.interpolation.align import best_single_fit, face_newton
from fem_lb.interpolation.target import TargetSolver
from fem_lb.interpolation.weights import ExampleWeights

__all__ = [
    "ExampleSet",
    "WarmState",
]


@dataclass
class WarmState:
    """What one step of an example set leaves for the next (all ``None`` when cold).

    Attributes:
        w_prev: ``(k,)`` the previous weights.
        rot_prev: ``(3, 3)`` the previous rotation.
        rot_prev2: ``(3, 3)`` the rotation the step before.
        t_prev: ``(m, 3)`` the previous target (world frame).
        lin_prev: ``(m, 3)`` the previous linear blend (world frame).
        off_prev2: ``(m, 3)`` the target's offset from its blend the step before (world
            frame).
        curvature: The quasi-Newton :math:`S` of the previous solve (aligned frame).
        gauss_newton: The quasi-Newton :math:`H_0 = J^TJ` (aligned frame).
        gn_age: Steps since :math:`H_0` was evaluated.
    """

    w_prev: np.ndarray | None = None
    rot_prev: np.ndarray | None = None
    rot_prev2: np.ndarray | None = None
    t_prev: np.ndarray | None = None
    lin_prev: np.ndarray | None = None
    off_prev2: np.ndarray | None = None
    curvature: np.ndarray | None = None
    gauss_newton: np.ndarray | None = None
    gn_age: int = 0

    def record(self, w: np.ndarray, rot: np.ndarray, t: np.ndarray, lin: np.ndarray) -> None:
        """Keep a step's weights, rotation, target and blend (both world frame)."""
        self.w_prev, self.rot_prev2, self.rot_prev = w, self.rot_prev, rot
        self.off_prev2 = None if self.t_prev is None else self.t_prev - self.lin_prev
        self.t_prev, self.lin_prev = t, lin


class ExampleSet:
    """One example set: its matrix, QP, target solver, face cache and warm-start state.

    Args:
        name: The set's name.
        examples: ``(k, m, 3)`` coefficients.
        solver: The precomputed target solver (``None``: linear blend).
        qp: The precomputed weights QP.

    Attributes:
        name: See above.
        examples: See above.
        flat: ``(k, 3m)`` the examples flattened.
        solver: See above.
        qp: See above.
        state: The :class:`WarmState` (reset by :meth:`reset`).
    """

    def __init__(
        self, name: str, examples: np.ndarray, solver: TargetSolver | None, qp: ExampleWeights
    ) -> None:
        self.name = name
        self.examples = examples
        self.flat = np.ascontiguousarray(examples.reshape(examples.shape[0], -1))
        self.solver = solver
        self.qp = qp
        self._faces: dict[tuple[int, ...], tuple] = {}
        self.state = WarmState()

    def reset(self) -> None:
        """Forget the warm-start state (the next step is cold)."""
        self.state = WarmState()

    # ------------------------------------------------------------------ faces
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

    # ------------------------------------------------------------------ weights
    def blend(self, w: np.ndarray) -> np.ndarray:
        r"""The linear blend :math:`\sum_i w_i e_i`, ``(m, 3)``."""
        return (w @ self.flat).reshape(self.examples.shape[1], 3)

    def weights(self, y: np.ndarray, warm: bool) -> np.ndarray:
        """The QP (7) weights of ``y``: the previous face's in closed form if still optimal."""
        st = self.state
        w = None
        if warm and st.w_prev is not None:  # the previous active set, if still optimal
            w = self.face_weights(y, np.flatnonzero(st.w_prev > 0.0))
        if w is None:
            w = self.qp.solve(y, warm_start=st.w_prev if warm else None)
        return w

    def align(
        self, c: np.ndarray, warm: bool, *, tol: float, max_iter: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
        """Joint rotation and weights of ``c``: ``(R, w, cR, blend, Newton iterations)``.

        Newton on the current face of the simplex (:func:`face_newton`, no QP inside), then
        the weights at the new rotation; repeated (rarely) when their support differs from
        the face. Warm: from the previous rotation, extrapolated at constant angular
        velocity; cold: from :func:`best_single_fit`.
        """
        st = self.state
        if warm and st.rot_prev is not None:
            rot, w = st.rot_prev, st.w_prev
            if st.rot_prev2 is not None:  # constant angular velocity
                rot = rot @ st.rot_prev2.T @ rot
                u, _, vt = np.linalg.svd(rot)
                rot = u @ vt
        else:  # the best single-example Kabsch fit (equivariant)
            rot = best_single_fit(c, self.examples)
            w = self.qp.solve(c @ rot)
        its = 0
        for _ in range(8):
            face = np.flatnonzero(w > 0.0)
            e0, q = self.face_basis(face)
            rot, n_it = face_newton(c, rot, e0, q, tol=tol, max_iter=max_iter)
            its += n_it
            y = c @ rot
            w_face = self.face_weights(y, face)
            if w_face is not None:  # the face is optimal: the QP's answer (KKT verified)
                w = w_face
                break
            w_new = self.qp.solve(y, warm_start=w)
            same = np.array_equal(np.flatnonzero(w_new > 0.0), face)
            w = w_new
            if same:
                break
        return rot, w, y, self.blend(w), its
