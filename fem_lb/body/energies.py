"""The global energies of a soft body.

Usage: ``energies(potential, matrices, operator, rest)`` (what
:meth:`fem_lb.body.SoftBody.energies` returns). Collective.
"""

from __future__ import annotations

from dataclasses import dataclass

import dolfinx.fem
import numpy as np

from fem_lb.body.matrices import ConstantMatrices
from fem_lb.body.operator import Operator
from fem_lb.body.potential import Potential
from fem_lb.parallel import allreduce

__all__ = ["Energies", "energies"]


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


def energies(
    potential: Potential, matrices: ConstantMatrices, operator: Operator, rest: np.ndarray
) -> Energies:
    """Kinetic, elastic, gravity, contact and control energy of the current state.

    Args:
        potential: The terms (its ``u``, ``v_n``, ``u_target`` are the state).
        matrices: The constant matrices.
        operator: The operator of the current terms (its compiled energy forms).
        rest: Rest coordinates of the local dofs (flat).
    """
    comm = matrices.comm
    u = potential.u.x.array
    kinetic = matrices.kinetic_energy(potential.v_n.x.array)
    if operator.elastic_energy is None:  # quadratic material
        elastic = matrices.elastic_energy(u)
    else:
        elastic = allreduce(comm, dolfinx.fem.assemble_scalar(operator.elastic_energy))
    gravity = 0.0
    if potential.gravity is not None:
        gravity = matrices.gravity_energy(rest + u, potential.gravity.value)
    contact = 0.0
    if operator.contact_energy is not None:
        contact = allreduce(comm, dolfinx.fem.assemble_scalar(operator.contact_energy))
    control = 0.0
    if operator.control_energy is not None:  # the Green-strain control
        control = allreduce(comm, dolfinx.fem.assemble_scalar(operator.control_energy))
    elif potential.alpha is not None:
        control = matrices.control_energy(u - potential.u_target.x.array, potential.alpha)
    return Energies(float(kinetic), float(elastic), float(gravity), float(contact), control)
