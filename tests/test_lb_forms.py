"""Structural checks of the Laplace–Beltrami forms on surfaces (any degree, curved geometry).

K symmetric, K·1 = 0 (constants are in the kernel), 1ᵀM1 = area, lumped M diagonal and
positive (degree 1 = Eq. 5), nodal-rule weights sum to the reference area.
"""

import basix.ufl
import dolfinx.fem
import dolfinx.fem.petsc
import numpy as np
import pytest
import ufl
from mpi4py import MPI

from fem_lb.forms import laplace_beltrami as lb
from fem_lb.geometry import from_meshio
from fem_lb.geometry.dolfinx_mesh import to_dolfinx
from fem_lb.meshes import primitives
from fem_lb.parallel import allreduce

COMM = MPI.COMM_WORLD


def _assemble(surface, degree, lumped=False):
    msh = to_dolfinx(surface, COMM)
    V = dolfinx.fem.functionspace(msh, ("Lagrange", degree))
    u, v = ufl.TrialFunction(V), ufl.TestFunction(V)
    K = dolfinx.fem.petsc.assemble_matrix(dolfinx.fem.form(lb.stiffness(u, v)))
    K.assemble()
    m = lb.lumped_mass(u, v) if lumped else lb.mass(u, v)
    M = dolfinx.fem.petsc.assemble_matrix(dolfinx.fem.form(m))
    M.assemble()
    return V, K, M


@pytest.mark.parametrize("degree", [1, 2, 3])
@pytest.mark.parametrize("order", [1, 2, 3])
def test_stiffness_and_mass_structure(degree, order):
    surface = from_meshio(primitives.sphere(h=0.5, order=order), name="sphere")
    V, K, M = _assemble(surface, degree)
    assert K.isSymmetric(1e-12) and M.isSymmetric(1e-12)
    one = K.createVecRight()
    one.set(1.0)
    k1 = K.createVecLeft()
    K.mult(one, k1)
    assert k1.norm() < 1e-12 * K.norm()
    m1 = M.createVecLeft()
    M.mult(one, m1)
    area = m1.sum()
    # the curved (order k) sphere converges to 4π much faster than the flat one
    exact = 4 * np.pi
    tol = {1: 0.1, 2: 5e-3, 3: 5e-3}[order]
    assert abs(area - exact) < tol * exact
    # the discrete area is that of the geometry, independent of the degree (exactly on flat
    # triangles; curved ones have a non-polynomial area element, so quadrature differs)
    q = ufl.dx(domain=V.mesh)
    geo_area = allreduce(COMM, dolfinx.fem.assemble_scalar(dolfinx.fem.form(1.0 * q)))
    assert area == pytest.approx(geo_area, rel=1e-12 if order == 1 else 1e-6)


@pytest.mark.parametrize("degree", [1, 3])
def test_lumped_mass_is_diagonal_positive(degree):
    surface = from_meshio(primitives.sphere(h=0.5), name="sphere")
    V, _, M = _assemble(surface, degree, lumped=True)  # keep V: it owns the communicator
    Vc, _, Mc = _assemble(surface, degree)
    d = M.getDiagonal()
    assert d.min()[1] > 0
    indptr, indices, values = M.getValuesCSR()
    rows = np.repeat(np.arange(indptr.size - 1) + M.getOwnershipRange()[0], np.diff(indptr))
    assert np.all(values[indices != rows] == 0.0)  # exactly diagonal
    one = M.createVecRight()
    one.set(1.0)
    a, b = M.createVecLeft(), Mc.createVecLeft()
    M.mult(one, a)
    Mc.mult(one, b)
    assert a.sum() == pytest.approx(b.sum(), rel=1e-12)  # the same area


def test_lumped_p1_is_vertex_area():
    """Degree 1 lumping = Eq. 5: s(x_i) is a third of the incident triangle areas."""
    surface = from_meshio(primitives.sphere(h=0.5), name="sphere")
    V, _, M = _assemble(surface, 1, lumped=True)
    tri = surface.corner_triangles
    p = surface.vertices[tri]
    area = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
    s = np.bincount(tri.ravel(), np.repeat(area / 3, 3), surface.n_vertices)
    d = M.getDiagonal().array
    igi = np.asarray(V.mesh.geometry.input_global_indices)
    nloc = V.dofmap.index_map.size_local
    cells = V.dofmap.list
    gd = V.mesh.geometry.dofmaps[0]
    dof_to_input = np.empty(cells.max() + 1, dtype=np.int64)
    dof_to_input[cells.ravel()] = igi[gd.ravel()]
    assert np.allclose(d[:nloc], s[dof_to_input[:nloc]], rtol=1e-12)


@pytest.mark.parametrize("degree", [1, 2, 3])
def test_nodal_rule_weights(degree):
    element = basix.ufl.element("Lagrange", "triangle", degree)
    points, weights = lb.nodal_rule(element)
    assert points.shape == (element.dim, 2)
    assert weights.sum() == pytest.approx(0.5, rel=1e-14)
    if degree == 2:
        assert np.allclose(weights[:3], 0.0, atol=1e-15)  # why lumped P2 is refused
    else:
        assert weights.min() > 0
