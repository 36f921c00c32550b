"""The constant matrices of a soft body: unit mass, linear stiffnesses, control stiffness.

Usage: ``ConstantMatrices(V, rho)`` assembles the unit-density mass matrix; ``set_elastic``,
``set_damping_stiffness``, ``set_control`` assemble the others once, all with the pattern
of the Jacobian. Collective: every method (assembly and global products).
"""

from __future__ import annotations

import math

import dolfinx.fem
import dolfinx.fem.petsc
import numpy as np
import ufl
from mpi4py import MPI
from petsc4py import PETSc

from fem_lb.forms import control, inertia
from fem_lb.parallel import allreduce

__all__ = ["ConstantMatrices"]


class ConstantMatrices:
    """Matrices that do not change during a run, with the P1 Jacobian's sparsity pattern.

    Args:
        V: P1 vector function space.
        rho: Mass density (kg/m^3).

    Attributes:
        mass: Unit-density consistent mass matrix :math:`\\mathbf M_1` (degree 2, exact).
        nodal_mass: ``(n_owned,)`` row sums :math:`\\int\\phi_i\\,dX` of one component.
        weight_norm: :math:`\\|\\rho\\,\\mathbf M_1\\mathbf 1\\|_2` (all components, global):
            the norm of the nodal weights at 1 m/s^2.
        stiffness: Constant Hessian :math:`\\mathbf K` of a quadratic material (else
            ``None``), with ``rest_residual`` :math:`\\mathbf R(\\mathbf 0)` and
            ``rest_energy`` :math:`W_i(\\mathbf 0)`: :math:`W_i(\\mathbf u) = W_i(\\mathbf 0)
            + \\mathbf R(\\mathbf 0)\\cdot\\mathbf u + \\frac12\\mathbf u^T\\mathbf K\\mathbf u`.
        damping_stiffness: Linear-elastic stiffness at rest of the Rayleigh damping.
        control: Unit control stiffness :math:`\\mathbf K_c`.
        n_dofs: Global number of unknowns (3 per vertex).
        near_nullspace: Rigid-body modes of the rest shape (set on every Jacobian: the
            near-nullspace of PETSc's GAMG).
    """

    def __init__(self, V: dolfinx.fem.FunctionSpace, rho: float):
        self.V = V
        self.comm: MPI.Intracomm = V.mesh.comm
        self.rho = float(rho)
        self.n_owned = V.dofmap.index_map.size_local
        du, v = ufl.TrialFunction(V), ufl.TestFunction(V)
        dx = ufl.dx(metadata={"quadrature_degree": 2})
        mass_form = dolfinx.fem.form(ufl.inner(du, v) * dx)
        self.mass: PETSc.Mat = dolfinx.fem.petsc.create_matrix(mass_form)
        dolfinx.fem.petsc.assemble_matrix(self.mass, mass_form)
        self.mass.assemble()
        ones = self.mass.createVecRight()
        ones.set(1.0)
        m1 = self.mass.createVecLeft()  # int phi_i dX per component
        self.mass.mult(ones, m1)
        self.nodal_mass = m1.array_r.reshape(-1, 3)[:, 0].copy()
        ones.destroy()
        m1.destroy()
        self.weight_norm = math.sqrt(
            allreduce(self.comm, float(3.0 * np.sum((self.rho * self.nodal_mass) ** 2)))
        )
        self.stiffness: PETSc.Mat | None = None
        self.rest_residual: PETSc.Vec | None = None
        self.rest_energy = 0.0
        self.damping_stiffness: PETSc.Mat | None = None
        self.control: PETSc.Mat | None = None
        self.n_dofs = self.mass.getSize()[0]
        self.near_nullspace = self.rigid_body_modes()

    def rigid_body_modes(self) -> PETSc.NullSpace:
        """The six rigid-body modes of the rest coordinates (the near-nullspace of algebraic
        multigrid), as ``MatNullSpaceCreateRigidBody`` builds them."""
        xyz = self.V.tabulate_dof_coordinates()[: self.n_owned]
        coords = self.mass.createVecRight()
        coords.setBlockSize(3)
        coords.array_w[:] = xyz.ravel()
        modes = PETSc.NullSpace().createRigidBody(coords)
        coords.destroy()
        return modes

    def assemble_like(self, form: dolfinx.fem.Form) -> PETSc.Mat:
        """A new matrix with the Jacobian's sparsity pattern holding a bilinear form."""
        M = self.mass.duplicate()
        M.zeroEntries()
        dolfinx.fem.petsc.assemble_matrix(M, form)
        M.assemble()
        return M

    def vec(self, arr: np.ndarray) -> PETSc.Vec:
        """A new vector with the owned part of a local nodal array."""
        x = self.mass.createVecRight()
        x.array_w[:] = arr[: 3 * self.n_owned]
        return x

    def set_elastic(self, energy: ufl.Form, rest: dolfinx.fem.Function) -> None:
        """Assemble the constant Hessian of a quadratic elastic energy of ``rest`` (zero).

        Args:
            energy: :math:`W_i` as a form of ``rest``.
            rest: A zero displacement Function.
        """
        v, du = ufl.TestFunction(self.V), ufl.TrialFunction(self.V)
        residual = ufl.derivative(energy, rest, v)
        self.stiffness = self.assemble_like(dolfinx.fem.form(ufl.derivative(residual, rest, du)))
        b = dolfinx.fem.petsc.assemble_vector(dolfinx.fem.form(residual))
        b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        self.rest_residual = self.vec(b.array_r)
        b.destroy()
        local = dolfinx.fem.assemble_scalar(dolfinx.fem.form(energy))
        self.rest_energy = float(allreduce(self.comm, local))

    def set_damping_stiffness(self, mu: dolfinx.fem.Constant, lmbda: dolfinx.fem.Constant) -> None:
        """Assemble the rest stiffness :math:`\\mathbf K` of the damping (once)."""
        if self.damping_stiffness is None:
            k = control.control_hessian(self.V, mu, lmbda, 1.0)
            self.damping_stiffness = self.assemble_like(dolfinx.fem.form(k))

    def set_control(self, mu: dolfinx.fem.Constant, lmbda: dolfinx.fem.Constant) -> None:
        """Assemble the unit control stiffness :math:`\\mathbf K_c` of ``(mu, lmbda)``."""
        k = control.control_hessian(self.V, mu, lmbda, 1.0)
        self.control = self.assemble_like(dolfinx.fem.form(k))

    # ---------------------------------------------------------------------------------
    # nodal weights of the loads
    # ---------------------------------------------------------------------------------
    def mass_weights(self, chi: dolfinx.fem.Function) -> np.ndarray:
        """Owned nodal weights :math:`\\int\\chi\\phi_i\\,dX` (exact for a P1 indicator)."""
        x = self.mass.createVecRight()
        y = self.mass.createVecLeft()
        x.array_w[:] = np.repeat(chi.x.array[: self.n_owned], 3)
        self.mass.mult(x, y)
        w = y.array_r.reshape(-1, 3)[:, 0].copy()
        x.destroy()
        y.destroy()
        return w

    @staticmethod
    def facet_weights(chi: dolfinx.fem.Function) -> np.ndarray:
        """Owned nodal weights :math:`\\int_{\\gamma}\\phi_i\\,dA` on the patch
        :math:`\\gamma` of boundary facets fully selected by ``chi``
        (:func:`fem_lb.forms.inertia.patch_indicator`; degree 2)."""
        Q = chi.function_space
        q = ufl.TestFunction(Q)
        ds = ufl.ds(domain=Q.mesh, metadata={"quadrature_degree": 2})
        patch = inertia.patch_indicator(chi)
        b = dolfinx.fem.petsc.assemble_vector(dolfinx.fem.form(patch * q * ds))
        b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        w = b.array_r.copy()
        b.destroy()
        return w

    # ---------------------------------------------------------------------------------
    # energies and forces (global)
    # ---------------------------------------------------------------------------------
    def _quadratic(self, M: PETSc.Mat, arr: np.ndarray) -> float:
        """:math:`\\mathbf x^T\\mathbf M\\mathbf x` of the owned part of ``arr``."""
        x = self.vec(arr)
        y = M.createVecLeft()
        M.mult(x, y)
        value = x.dot(y)
        x.destroy()
        y.destroy()
        return value

    def kinetic_energy(self, v: np.ndarray) -> float:
        """:math:`\\frac12\\rho\\,\\mathbf v^T\\mathbf M_1\\mathbf v` of a local array."""
        return 0.5 * self.rho * self._quadratic(self.mass, v)

    def elastic_energy(self, u: np.ndarray) -> float:
        """:math:`W_i(\\mathbf u)` of a quadratic material (:meth:`set_elastic`)."""
        x = self.vec(u)
        linear = self.rest_residual.dot(x)
        x.destroy()
        return self.rest_energy + linear + 0.5 * self._quadratic(self.stiffness, u)

    def control_energy(self, d: np.ndarray, alpha: float) -> float:
        """:math:`\\frac\\alpha2\\mathbf d^T\\mathbf K_c\\mathbf d`, ``d = u - u_target``."""
        return 0.5 * alpha * self._quadratic(self.control, d)

    def control_force(self, d: np.ndarray, alpha: float) -> np.ndarray:
        """Owned nodal forces :math:`-\\alpha\\mathbf K_c\\mathbf d` ``(n_owned, 3)``."""
        x = self.vec(d)
        y = self.control.createVecLeft()
        self.control.mult(x, y)
        f = -alpha * y.array_r.reshape(-1, 3)
        x.destroy()
        y.destroy()
        return f

    def gravity_energy(self, x: np.ndarray, g: np.ndarray) -> float:
        """:math:`-\\rho\\,\\mathbf g\\cdot\\int(\\mathbf X + \\mathbf u)` of the local
        positions ``x`` (flat)."""
        n = self.n_owned
        gx = np.dot(np.tile(g, n) * np.repeat(self.nodal_mass, 3), x[: 3 * n])
        return -self.rho * allreduce(self.comm, float(gx))
