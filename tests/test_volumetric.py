"""Volumetric (tetrahedral) Neumann eigenfunctions: fem_lb.volumetric.

Serial and ``mpiexec -n 2 python -m pytest tests/test_volumetric.py -p no:cacheprovider``.
"""

from __future__ import annotations

import dolfinx.mesh
import numpy as np
import pytest
import scipy.sparse as sp
from mpi4py import MPI

from fem_lb.mesh import MeshError
from fem_lb.spectra import clusters_of
from fem_lb.volumetric import VolumeLaplacian, validate_tetrahedra, volume_eigenpairs

COMM = MPI.COMM_WORLD
DIMS = (1.0, 0.8, 0.6)


def box(n, dims=DIMS):
    """Points and tets of a structured box mesh (identical on every rank)."""
    msh = dolfinx.mesh.create_box(
        MPI.COMM_SELF, [[0.0, 0.0, 0.0], list(dims)], list(n), dolfinx.mesh.CellType.tetrahedron
    )
    x = msh.geometry.x.copy()
    t = msh.geometry.dofmaps[0].astype(np.int64)
    vol = _volumes(x, t)
    t[vol < 0] = t[vol < 0][:, [0, 2, 1, 3]]
    return x, t


def _volumes(x, t):
    e = x[t][:, 1:] - x[t][:, :1]
    return np.einsum("ij,ij->i", np.cross(e[:, 0], e[:, 1]), e[:, 2]) / 6.0


def box_eigenvalues(dims, k):
    """The k smallest nonzero Neumann eigenvalues of a box."""
    a, b, c = dims
    r = range(8)
    lam = sorted(
        np.pi**2 * (p * p / a**2 + q * q / b**2 + s * s / c**2) for p in r for q in r for s in r
    )
    return np.array(lam[1 : k + 1])


def p1_matrices(x, t):
    """Reference P1 stiffness and consistent mass of a tet mesh (numpy/scipy)."""
    n = x.shape[0]
    vol = np.abs(_volumes(x, t))
    # gradients of the barycentric coordinates: rows of inv([1 x]^T)
    A = np.concatenate([np.ones((t.shape[0], 4, 1)), x[t]], axis=2)  # (C, 4, 4)
    G = np.linalg.inv(A)[:, 1:, :]  # (C, 3, 4): column j = grad of lambda_j
    ke = vol[:, None, None] * np.einsum("cdi,cdj->cij", G, G)
    me = vol[:, None, None] * (np.ones((4, 4)) + np.eye(4))[None] / 20.0
    rows = np.repeat(t, 4, axis=1).ravel()
    cols = np.tile(t, (1, 4)).ravel()
    K = sp.csr_matrix((ke.ravel(), (rows, cols)), shape=(n, n))
    M = sp.csr_matrix((me.ravel(), (rows, cols)), shape=(n, n))
    return K, M


def _gram(op: VolumeLaplacian) -> np.ndarray:
    """Global M-Gram matrix of the last solve's (owned-dof) eigenvectors."""
    x = op.M.createVecRight()
    y = op.M.createVecLeft()
    X = np.column_stack(op.vectors)
    MX = np.empty_like(X)
    for j in range(X.shape[1]):
        x.array[:] = X[:, j]
        op.M.mult(x, y)
        MX[:, j] = y.array
    x.destroy()
    y.destroy()
    return op.comm.allreduce(X.T @ MX, op=MPI.SUM)


@pytest.mark.parametrize(("degree", "sizes", "rate"), [(1, (1, 2, 4), 1.8), (2, (1, 2, 3), 3.5)])
def test_box_convergence_and_orthonormality(degree, sizes, rate):
    """Neumann box eigenvalues pi^2 (p^2/a^2 + q^2/b^2 + r^2/c^2) at the expected rate."""
    k = 6
    exact = box_eigenvalues(DIMS, k)
    errors = []
    for m in sizes:
        x, t = box((5 * m, 4 * m, 3 * m))
        op = VolumeLaplacian(x, t, COMM, degree=degree, name="box")
        spec = op.solve(k)
        assert spec.verified and spec.components == 1
        assert spec.eigenvectors.shape == (x.shape[0], k)
        assert np.all(spec.eigenvalues > 0)
        assert np.max(np.abs(_gram(op) - np.eye(k))) < 1e-10
        errors.append(np.abs(spec.eigenvalues - exact) / exact)
    logh = np.log(1.0 / np.array(sizes))
    loge = np.log(np.array(errors))
    rates = [np.polyfit(logh, loge[:, j], 1)[0] for j in range(k)]
    assert min(rates) >= rate, rates


def test_one_zero_mode_per_component():
    """Two disjoint boxes: two zero modes excluded, every box eigenvalue twice."""
    x, t = box((5, 4, 3))
    x2 = np.vstack([x, x + [3.0, 0.0, 0.0]])
    t2 = np.vstack([t, t + x.shape[0]])
    single = volume_eigenpairs(x, t, 3, comm=COMM, name="one")
    spec = volume_eigenpairs(x2, t2, 6, comm=COMM, name="two")
    assert spec.components == 2
    np.testing.assert_allclose(spec.eigenvalues[::2], single.eigenvalues, rtol=1e-9)
    np.testing.assert_allclose(spec.eigenvalues[1::2], single.eigenvalues, rtol=1e-9)
    assert spec.eigenvalues[0] > 1.0


def test_values_at_input_vertices_in_input_order():
    """K phi = lambda M phi with an independent P1 assembly, on a vertex-permuted box."""
    x, t = box((5, 4, 3))
    rng = np.random.default_rng(7)
    perm = rng.permutation(x.shape[0])  # new vertex i is old vertex perm[i]
    inv = np.empty_like(perm)
    inv[perm] = np.arange(perm.size)
    xp, tp = x[perm], inv[t][rng.permutation(t.shape[0])]
    spec = volume_eigenpairs(xp, tp, 8, comm=COMM, name="permuted box")
    K, M = p1_matrices(xp, tp)
    phi, lam = spec.eigenvectors, spec.eigenvalues
    res = np.linalg.norm(K @ phi - (M @ phi) * lam, axis=0) / np.linalg.norm(
        (M @ phi) * lam, axis=0
    )
    assert np.max(res) < 1e-7, res
    assert np.max(np.abs(phi.T @ (M @ phi) - np.eye(8))) < 1e-10
    # the same eigenvalues as the unpermuted mesh
    ref = volume_eigenpairs(x, t, 8, comm=COMM, name="box")
    np.testing.assert_allclose(spec.eigenvalues, ref.eigenvalues, rtol=1e-10)


@pytest.mark.parametrize("degree", [1, 2])
def test_parallel_matches_serial(degree):
    """Distributed solve = a COMM_SELF solve on every rank (unit cube: repeated clusters)."""
    x, t = box((4, 4, 4), dims=(1.0, 1.0, 1.0))
    dist = volume_eigenpairs(x, t, 10, comm=COMM, degree=degree, name="cube")
    self_ = volume_eigenpairs(x, t, 10, comm=MPI.COMM_SELF, degree=degree, name="cube")
    assert np.max(np.abs(dist.eigenvalues - self_.eigenvalues) / self_.eigenvalues) < 1e-10
    _, M = p1_matrices(x, t)
    L = np.linalg.cholesky(M.toarray())

    def basis(X):
        return np.linalg.qr(L.T @ X)[0]

    assert any(len(g) > 1 for g in clusters_of(self_.eigenvalues, 1e-6))
    for g in clusters_of(self_.eigenvalues, 1e-6):
        A, B = basis(dist.eigenvectors[:, g]), basis(self_.eigenvectors[:, g])
        s = np.linalg.svd(A.T @ B, compute_uv=False)  # cosines of the principal angles
        assert np.min(s) > 1 - 1e-8


def test_lumped_p1_mass_is_vertex_volumes():
    """Lumped P1: M-orthonormal in the weights vol/4 of the incident tetrahedra."""
    x, t = box((10, 8, 6))
    spec = volume_eigenpairs(x, t, 5, comm=COMM, lumped=True, name="box")
    w = np.bincount(t.ravel(), np.repeat(_volumes(x, t) / 4, 4), x.shape[0])
    gram = spec.eigenvectors.T @ (w[:, None] * spec.eigenvectors)
    assert np.max(np.abs(gram - np.eye(5))) < 1e-10
    exact = box_eigenvalues(DIMS, 5)
    assert np.max(np.abs(spec.eigenvalues - exact) / exact) < 0.05
    with pytest.raises(ValueError, match="lumped"):
        VolumeLaplacian(x, t, COMM, degree=2, lumped=True)


def test_cuboid_bar_volume_matches_box():
    """gmsh's cuboid_bar(volume=True) has the eigenvalues of the same box."""
    from fem_lb.meshes import bars

    dims = (2.2, 1.0, 0.7)
    data = None
    if COMM.rank == 0:
        m = bars.cuboid_bar(*dims, h=0.2, volume=True)
        data = (
            np.asarray(m.points),
            np.concatenate([c.data for c in m.cells if c.type == "tetra"]),
        )
    x, t = COMM.bcast(data, root=0)
    exact = box_eigenvalues(dims, 6)
    p1 = volume_eigenpairs(x, t, 6, comm=COMM, name="cuboid_bar")
    assert p1.eigenvectors.shape == (x.shape[0], 6)
    assert np.all(p1.eigenvalues >= exact * (1 - 1e-10))  # conforming P1: upper bounds
    assert np.max((p1.eigenvalues - exact) / exact) < 0.1
    # the structured box of the same dimensions at a similar size agrees as closely
    xb, tb = box((11, 5, 4), dims=dims)
    ref = volume_eigenpairs(xb, tb, 6, comm=COMM, name="box")
    assert np.max(np.abs(p1.eigenvalues - ref.eigenvalues) / ref.eigenvalues) < 0.05
    p2 = volume_eigenpairs(x, t, 6, comm=COMM, degree=2, name="cuboid_bar")
    assert np.max(np.abs(p2.eigenvalues - exact) / exact) < 5e-3


def _bad_meshes():
    x, t = box((1, 1, 1), dims=(1.0, 1.0, 1.0))
    nan = x.copy()
    nan[3, 1] = np.nan
    inverted = t.copy()
    inverted[2] = inverted[2][[1, 0, 2, 3]]
    flat = x.copy()
    flat = np.vstack([flat, [0.5, 0.5, 0.0], [0.6, 0.5, 0.0], [0.5, 0.6, 0.0], [0.55, 0.55, 0.0]])
    flat_t = np.vstack([t, [[8, 9, 10, 11]]])
    return [
        ("non-finite", nan, t, "non-finite"),
        ("inverted", x, inverted, "inverted"),
        ("flat", flat, flat_t, "zero volume"),
        ("out-of-range", x, np.vstack([t, [[0, 1, 2, 99]]]), "outside"),
        ("negative-index", x, np.vstack([t, [[0, 1, 2, -1]]]), "outside"),
        ("empty", x, np.empty((0, 4), dtype=np.int64), "empty"),
        ("unused", np.vstack([x, [[5.0, 5.0, 5.0]]]), t, "belongs to no"),
        ("triangles", x, t[:, :3], "shape"),
        ("2d-points", x[:, :2], t, "shape"),
    ]


@pytest.mark.parametrize(("name", "x", "t", "message"), _bad_meshes(), ids=lambda v: str(v)[:12])
def test_invalid_meshes_are_refused(name, x, t, message):
    """MeshError naming the mesh and the problem."""
    with pytest.raises(MeshError, match=message) as err:
        validate_tetrahedra(x, t, name=f"mesh-{name}")
    assert f"mesh-{name}" in str(err.value)
    with pytest.raises(MeshError, match=message):
        VolumeLaplacian(x, t, COMM, name=f"mesh-{name}")


def test_too_many_eigenpairs_refused():
    x, t = box((1, 1, 1))
    with pytest.raises(MeshError, match="degrees of freedom"):
        volume_eigenpairs(x, t, 8, comm=COMM, name="tiny")
