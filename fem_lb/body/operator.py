"""Residual and Jacobian of a soft body's step: the fast operator and the UFL reference.

Usage: ``FastOperator(potential, matrices, state)`` (or :class:`ReferenceOperator`), then
``attach(snes)``; per solve ``prepare(h)`` and ``begin_solve(...)``. Built by the stepper
whenever the potential's terms change. Collective: construction, ``prepare``,
``begin_solve``, ``assemble_jacobian`` and the SNES callbacks.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Callable
from typing import Any

import dolfinx.fem
import dolfinx.fem.petsc
import dolfinx.la
import numpy as np
import ufl
from petsc4py import PETSc

from fem_lb.body.matrices import ConstantMatrices
from fem_lb.body.potential import Potential
from fem_lb.body.state import BodyState

__all__ = ["BlockCSRJacobian", "FastOperator", "Operator", "ReferenceOperator"]

SAME = PETSc.Mat.Structure.SAME_NONZERO_PATTERN


def weak(method: Callable) -> Callable:
    """A callable that forwards to a bound method without keeping its object alive.

    The SNES holds its callbacks where Python's garbage collector cannot see them: weak
    references let a dropped body be freed at once (on every rank alike).
    """
    ref = weakref.WeakMethod(method)

    def call(*args, **kwargs):
        return ref()(*args, **kwargs)

    return call


class Operator:
    """What both operators share: the Jacobian matrix, the vectors, the energy forms.

    Attributes:
        A: Jacobian matrix (symmetric).
        b: Residual vector; ``x``: the SNES solution vector.
        bcs: The Dirichlet conditions.
        elastic_energy: Compiled :math:`W_i` of a non-quadratic material, else ``None``.
        contact_energy: Compiled penalty energy of the obstacles, or ``None``.
        control_energy: Compiled Green-strain control energy, or ``None`` (none, or the
            linear one: a constant matrix).
        jacobian_assemblies: Jacobians assembled so far.
        reuses_jacobian: Whether a solve may keep a Jacobian (modified Newton).
    """

    def __init__(self, potential: Potential, state: BodyState, A: PETSc.Mat, prefix: str):
        self.potential = potential
        self.state = state
        V = potential.V
        self.A = A
        self.A.setOption(PETSc.Mat.Option.SYMMETRIC, True)
        self.A.setOptionsPrefix(f"{prefix}A_")
        self.b: PETSc.Vec = dolfinx.fem.petsc.create_vector(V)
        self.x: PETSc.Vec = dolfinx.fem.petsc.create_vector(V)
        self.b.setOptionsPrefix(f"{prefix}b_")
        self.x.setOptionsPrefix(f"{prefix}x_")
        self.bcs = potential.dirichlet.bcs
        self.elastic_energy: dolfinx.fem.Form | None = None
        if not potential.quadratic:
            self.elastic_energy = dolfinx.fem.form(potential.elastic_energy())
        cen = potential.contact_energy()
        self.contact_energy = dolfinx.fem.form(cen) if cen is not None else None
        self.control_energy: dolfinx.fem.Form | None = None
        if potential.alpha is not None and potential.green_control:
            self.control_energy = dolfinx.fem.form(potential.control_energy())
        self.jacobian_assemblies = 0
        self.reuses_jacobian = False

    def attach(self, snes: PETSc.SNES) -> None:
        """Set the residual and Jacobian callbacks of ``snes``."""
        raise NotImplementedError

    def prepare(self, h: float | None) -> float | None:
        """Per-step data; returns the norm of the step's load (``None``: none computed)."""
        return None

    def begin_solve(self, always_refresh: bool, ratio: float) -> None:
        """Before a solve: the Jacobian reuse policy of this solve."""

    def forget_jacobian(self) -> None:
        """The current Jacobian must not be reused (it may be that of a bad state)."""

    def solve(self, snes: PETSc.SNES) -> None:
        """Run ``snes`` from the state's ``u`` and write the result back into it."""
        u = self.state.u
        dolfinx.fem.petsc.assign(u, self.x)
        snes.solve(None, self.x)
        self.x.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        dolfinx.fem.petsc.assign(self.x, u)


class ReferenceOperator(Operator):
    """DOLFINx's assembly of the whole UFL residual and Jacobian at every iteration."""

    def __init__(self, potential: Potential, state: BodyState, *, prefix: str):
        V = potential.V
        F = ufl.derivative(potential.energy(), state.u, ufl.TestFunction(V))
        self.F = dolfinx.fem.form(F)
        self.J = dolfinx.fem.form(ufl.derivative(F, state.u, ufl.TrialFunction(V)))
        super().__init__(potential, state, dolfinx.fem.petsc.create_matrix(self.J), prefix)

    def attach(self, snes: PETSc.SNES) -> None:
        """DOLFINx's callbacks (the Jacobian's counted)."""
        u, bcs = self.state.u, self.bcs
        ctx = {"u": u, "residual": self.F, "jacobian": self.J, "bcs": bcs}
        snes.setFunction(dolfinx.fem.petsc.assemble_residual, self.b, kargs=ctx)
        ctx = {"u": u, "jacobian": self.J, "preconditioner": None, "bcs": bcs}
        snes.setJacobian(weak(self._counted_jacobian), self.A, None, kargs=ctx)

    def _counted_jacobian(
        self, snes: PETSc.SNES, x: PETSc.Vec, A: PETSc.Mat, P: PETSc.Mat | None, **kwargs: Any
    ) -> None:
        self.jacobian_assemblies += 1
        dolfinx.fem.petsc.assemble_jacobian(snes, x, A, P, **kwargs)


class FastOperator(Operator):
    """Constant parts assembled once, the nonlinear part per iteration (docs/design/body.md).

    Residual :math:`\\mathbf C\\mathbf x - \\mathbf r + \\mathbf R_{nl}(\\mathbf x)` and
    Jacobian :math:`\\mathbf C + \\mathbf J_{nl}(\\mathbf x)` with
    :math:`\\mathbf C = \\rho(w + a_m/h)\\mathbf M_1 + \\mathbf K + (a_k/h)\\mathbf K_{lin}
    + \\alpha\\mathbf K_c + \\mathbf S` (:math:`\\alpha\\mathbf K_c` only for the linear control;
    :math:`w = 1/h^2`; :math:`\\mathbf S` the diagonal of the
    active handle springs; rebuilt only when :math:`h`, :math:`\\alpha`, the damping or the
    active springs change). The Jacobian is reused while the residual norm contracts by the
    refresh ratio. In serial :math:`\\mathbf J_{nl}` goes through :class:`BlockCSRJacobian`.

    Args:
        potential: The terms.
        matrices: The constant matrices.
        state: The state (``u`` is the unknown).
        prefix: Options prefix of the SNES.

    Attributes:
        block_csr: The serial block-CSR path (``None`` in parallel or when not applicable).
    """

    def __init__(
        self, potential: Potential, matrices: ConstantMatrices, state: BodyState, *, prefix: str
    ):
        super().__init__(potential, state, matrices.mass.duplicate(), prefix)
        self.matrices = matrices
        V = potential.V
        self.drag_weights = [
            matrices.mass_weights(d.indicator)
            if d.kind == "body"
            else matrices.facet_weights(d.indicator)
            for d in potential.drags
        ]
        # handle springs: diagonal k/V chi_i m_i (the vertex rule of forms.spring)
        self.spring_weights = [
            sp.stiffness / sp.volume * sp.indicator.x.array[: matrices.n_owned]
            * matrices.nodal_mass
            for sp in potential.springs
        ]  # fmt: skip
        nl = potential.nonlinear_energy()
        self.R_nl: dolfinx.fem.Form | None = None
        self.J_nl: dolfinx.fem.Form | None = None
        if nl is not None:
            R_nl = ufl.derivative(nl, state.u, ufl.TestFunction(V))
            self.R_nl = dolfinx.fem.form(R_nl)
            self.J_nl = dolfinx.fem.form(ufl.derivative(R_nl, state.u, ufl.TrialFunction(V)))
        self.reuses_jacobian = self.J_nl is not None
        self.C_full = matrices.mass.duplicate(copy=True)
        self.C_bc = matrices.mass.duplicate(copy=True)
        self.C_bc.setOption(PETSc.Mat.Option.KEEP_NONZERO_PATTERN, True)
        self._C_key: tuple | None = None
        self._A_key: tuple | None = None
        self.rhs = self.A.createVecLeft()
        self._work = self.A.createVecLeft()
        self._work2 = self.A.createVecLeft()
        self._always_refresh = True
        self._ratio = 0.0
        self._assembled_at_start = False
        self._last_fnorm = 0.0
        #: the next residual evaluation is of an iterate the increment test accepts already:
        #: it is not assembled (``b = 0``), see :meth:`Stepper._precheck
        #: <fem_lb.body.stepper.Stepper>`
        self.skip_next_residual = False
        #: whether the last residual evaluation was skipped
        self.skipped = False
        self.block_csr: BlockCSRJacobian | None = None
        if self.J_nl is not None and potential.mesh.comm.size == 1:
            self.block_csr = BlockCSRJacobian.create(self.J_nl, self.C_bc)

    def attach(self, snes: PETSc.SNES) -> None:
        """The fast residual and Jacobian (weakly referenced)."""
        snes.setFunction(weak(self.residual), self.b)
        snes.setJacobian(weak(self.jacobian), self.A, self.A)

    # ---------------------------------------------------------------------------------
    # per step
    # ---------------------------------------------------------------------------------
    def _update_constant_matrix(self, w: float) -> None:
        """``C`` and its Dirichlet version ``C_bc``, if ``(w, alpha, damping)`` changed."""
        pot, mats = self.potential, self.matrices
        active = tuple(sp.scale.value != 0.0 for sp in pot.springs)
        key = (w, pot.alpha, pot.damping, active)
        if key == self._C_key:
            return
        a_m, a_k = pot.damping if (pot.damping is not None and w > 0) else (0.0, 0.0)
        wd = math.sqrt(w)  # 1/h
        C = self.C_full
        mats.mass.copy(C, SAME)
        C.scale(pot.rho * (w + a_m * wd))
        if mats.stiffness is not None:
            C.axpy(1.0, mats.stiffness, SAME)
        if a_k > 0:
            C.axpy(a_k * wd, mats.damping_stiffness, SAME)
        if pot.alpha is not None and not pot.green_control:
            C.axpy(pot.alpha, mats.control, SAME)
        if any(active):
            diag = C.createVecLeft()
            weights = sum(s for s, on in zip(self.spring_weights, active, strict=True) if on)
            diag.array_w[:] = np.repeat(weights, 3)
            C.setDiagonal(diag, addv=PETSc.InsertMode.ADD_VALUES)
            diag.destroy()
        C.copy(self.C_bc, SAME)
        if self.bcs:  # collective, on every rank alike
            rows = pot.dirichlet.global_rows.astype(PETSc.IntType)
            self.C_bc.zeroRowsColumns(rows, 1.0)
        self._C_key = key

    def prepare(self, h: float | None) -> float:
        """``C`` for this ``h`` and the step's right-hand side
        :math:`\\mathbf r = \\rho\\mathbf M_1(w\\tilde{\\mathbf u} + a_m\\mathbf u_n/h)
        + a_k\\mathbf K_{lin}\\mathbf u_n/h + \\alpha\\mathbf K_c\\mathbf u_{target}
        + \\mathbf S(\\mathbf u_0 + \\mathbf d) + \\mathbf f_{ext} - \\mathbf R(\\mathbf 0)`;
        returns :math:`\\|\\mathbf r\\|`."""
        pot, mats, state = self.potential, self.matrices, self.state
        w = 0.0 if h is None else 1.0 / h**2
        self._update_constant_matrix(w)
        n = mats.n_owned
        rhs, work, work2 = self.rhs, self._work, self._work2
        # inertial prediction u~ = u_n + h v_n; mass damping a_m rho M1 u_n / h
        if w > 0.0:
            a_m, a_k = pot.damping or (0.0, 0.0)
            u_n = state.u_n.x.array[: 3 * n]
            work.array_w[:] = (u_n + h * state.v_n.x.array[: 3 * n]) + a_m * h * u_n
            mats.mass.mult(work, rhs)
            rhs.scale(pot.rho * w)
            if a_k > 0:  # stiffness damping a_k K u_n / h
                work.array_w[:] = u_n
                mats.damping_stiffness.mult(work, work2)
                rhs.axpy(a_k / h, work2)
        else:
            rhs.set(0.0)
        if pot.alpha is not None and not pot.green_control:
            work.array_w[:] = pot.u_target.x.array[: 3 * n]
            mats.control.mult(work, work2)
            rhs.axpy(pot.alpha, work2)
        load = np.zeros((n, 3))
        if pot.gravity is not None:
            load += pot.rho * mats.nodal_mass[:, None] * pot.gravity.value[None, :]
        for d, weights in zip(pot.drags, self.drag_weights, strict=True):
            if d.scale.value != 0.0:
                load += d.scale.value * weights[:, None] * d.force.value[None, :]
        rhs.array_w[:] += load.ravel()
        for sp, weights in zip(pot.springs, self.spring_weights, strict=True):
            if sp.scale.value != 0.0:  # S (u_0 + d(t))
                target = sp.anchor.x.array[: 3 * n].reshape(-1, 3) + sp.offset.value[None, :]
                rhs.array_w[:] += (weights[:, None] * target).ravel()
        if mats.rest_residual is not None:
            rhs.axpy(-1.0, mats.rest_residual)
        return rhs.norm()

    def begin_solve(self, always_refresh: bool, ratio: float) -> None:
        """Set the reuse policy; a Jacobian for another ``C`` is rebuilt here, not left to
        the callback, so that PETSc's lag options cannot keep it."""
        self._always_refresh = always_refresh
        self._ratio = ratio
        self._assembled_at_start = self._A_key != self._C_key
        if self._assembled_at_start:
            self.assemble_jacobian(self.A)

    def forget_jacobian(self) -> None:
        """The next Jacobian callback reassembles."""
        self._A_key = None

    # ---------------------------------------------------------------------------------
    # SNES callbacks
    # ---------------------------------------------------------------------------------
    def residual(self, snes: PETSc.SNES, x: PETSc.Vec, b: PETSc.Vec) -> None:
        """``C x - r + R_nl(x)``, Dirichlet rows ``x - g`` (zero, not assembled, when
        ``skip_next_residual`` is set: the iterate is accepted whatever its residual)."""
        self.skipped = self.skip_next_residual
        self.skip_next_residual = False
        if self.skipped:
            b.set(0.0)
            return
        x.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        dolfinx.fem.petsc.assign(x, self.state.u)
        self.C_full.mult(x, b)
        b.axpy(-1.0, self.rhs)
        if self.R_nl is not None:
            with b.localForm() as bl:
                bl.array_w[3 * self.matrices.n_owned :] = 0.0
            dolfinx.fem.petsc.assemble_vector(b, self.R_nl)
            b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        dolfinx.fem.petsc.set_bc(b, self.bcs, x0=x, alpha=-1.0)

    def jacobian(self, snes: PETSc.SNES, x: PETSc.Vec, A: PETSc.Mat, P: PETSc.Mat) -> None:
        """``C + J_nl(x)``, reused while Newton contracts by the refresh ratio."""
        it = snes.getIterationNumber()
        fnorm = snes.getFunctionNorm()
        if self.J_nl is None:
            refresh = self._A_key != self._C_key
        elif it == 0 and self._assembled_at_start:
            refresh = False  # assembled at this very point by begin_solve
        else:
            refresh = (
                self._A_key != self._C_key
                or self._always_refresh
                or (it > 0 and fnorm > self._ratio * self._last_fnorm)
            )
        self._last_fnorm = fnorm
        if refresh:
            x.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
            dolfinx.fem.petsc.assign(x, self.state.u)
            self.assemble_jacobian(A)

    def assemble_jacobian(self, A: PETSc.Mat, *, block_csr: bool = True) -> None:
        """``A = C_bc + J_nl(u)`` with Dirichlet rows/columns of the identity. Collective.

        Args:
            A: The matrix (the Jacobian's pattern).
            block_csr: Use the serial block-CSR path where there is one; ``False``:
                DOLFINx's PETSc assembly (the path used in parallel).
        """
        if block_csr and self.block_csr is not None:
            self.block_csr.assemble(A, self.C_bc, self._C_key, self.bcs)
        else:
            self.C_bc.copy(A, SAME)
            if self.J_nl is not None:
                dolfinx.fem.petsc.assemble_matrix(A, self.J_nl, self.bcs, diag=1.0)
            A.assemble()
        self._A_key = self._C_key
        self.jacobian_assemblies += 1


class BlockCSRJacobian:
    """Serial :math:`\\mathbf J_{nl}` in a DOLFINx block CSR matrix, copied into PETSc's.

    DOLFINx's insertion into a PETSc AIJ matrix, one cell at a time, costs more than the
    kernels of a P1 Hessian; here :math:`\\mathbf J_{nl}` is assembled into a block CSR
    matrix (3 x 3 blocks, pattern built once) and its values are written into the PETSc
    matrix in one call, at positions in PETSc's scalar AIJ layout looked up (and checked)
    by :meth:`create`.
    """

    def __init__(
        self,
        J_nl: dolfinx.fem.Form,
        Jc: dolfinx.la.MatrixCSR,
        ai: np.ndarray,
        aj: np.ndarray,
        pos: np.ndarray,
    ):
        self.J_nl = J_nl
        self.matrix = Jc
        self._ai, self._aj, self._pos = ai, aj, pos
        self._C_key: tuple | None = None
        self._C_values: np.ndarray | None = None  # C_bc's values at _C_key

    @classmethod
    def create(cls, J_nl: dolfinx.fem.Form, pattern: PETSc.Mat) -> BlockCSRJacobian | None:
        """The block-CSR path for ``J_nl`` into matrices of ``pattern``'s layout, or
        ``None`` where its blocks or entries do not fit that layout."""
        Jc = dolfinx.fem.create_matrix(J_nl, dolfinx.la.BlockMode.compact)
        ai, aj, _ = pattern.getValuesCSR()
        bp, bj = Jc.indptr, Jc.indices
        n = bp.size - 1
        if Jc.block_size != [3, 3] or ai.size != 3 * n + 1:
            return None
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
            return None  # an entry outside PETSc's pattern: keep DOLFINx's PETSc assembly
        return cls(J_nl, Jc, ai, aj, pos)

    def assemble(self, A: PETSc.Mat, C_bc: PETSc.Mat, C_key: tuple | None, bcs: list) -> None:
        """``A = C_bc + J_nl(u)`` (``C_bc``'s values are read again when ``C_key``
        changed)."""
        if self._C_values is None or self._C_key != C_key:
            self._C_values = C_bc.getValuesCSR()[2].copy()
            self._C_key = C_key
        Jc = self.matrix
        Jc.data[:] = 0.0
        dolfinx.fem.assemble_matrix(Jc, self.J_nl, bcs, diag=0.0)
        vals = self._C_values.copy()
        vals[self._pos] += Jc.data
        A.setValuesCSR(self._ai, self._aj, vals)
        A.assemble()
