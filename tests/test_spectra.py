"""Laplace–Beltrami spectra against analytic eigenvalues, invariances and hard meshes.

Every test runs serially and under ``mpiexec -n 2`` (the mesh is distributed; the
results are gathered at the input vertices on every rank).
"""

import numpy as np
import pytest
import scipy.linalg
from mpi4py import MPI

from fem_lb.geometry import from_arrays, from_meshio
from fem_lb.meshes import hard, primitives
from fem_lb.meshes.exact import rectangle_eigenvalues, sphere_eigenvalues
from fem_lb.parallel import allreduce
from fem_lb.spectra import LaplaceBeltrami, clusters_of, eigenpairs
from fem_lb.spectra import laplace_beltrami as lb_module
from fem_lb.spectra.p1 import p1_element_matrices

from _lb_reference import cotan_laplacian

COMM = MPI.COMM_WORLD


def fitted_rate(h: list[float], err: list[float]) -> float:
    return float(np.polyfit(np.log(h), np.log(err), 1)[0])


def max_rel_error(lam: np.ndarray, exact: np.ndarray) -> float:
    return float(np.max(np.abs(lam - exact) / exact))


@pytest.mark.parametrize(
    ("degree", "order", "sizes", "min_rate"),
    [
        (1, 1, [0.4, 0.2, 0.1], 1.8),
        (2, 2, [0.6, 0.4, 0.2], 2.8),
        (3, 3, [0.6, 0.45, 0.3], 3.6),
    ],
)
def test_sphere_convergence_rate(degree, order, sizes, min_rate):
    """Unit sphere, λ = l(l+1) with multiplicity 2l+1 (l = 1..3, 15 eigenvalues)."""
    exact = sphere_eigenvalues(3)
    errors = []
    for h in sizes:
        surface = from_meshio(primitives.sphere(h=h, order=order), name=f"sphere h={h}")
        spec = eigenpairs(surface, exact.size, degree=degree)
        errors.append(max_rel_error(spec.eigenvalues, exact))
    rate = fitted_rate(sizes, errors)
    assert rate >= min_rate, (errors, rate)


def test_flat_geometry_limits_high_degree():
    """P3 on flat triangles stops at the polyhedral-geometry error (O(h^2))."""
    exact = sphere_eigenvalues(2)
    sizes = [0.4, 0.2]
    err = [
        max_rel_error(
            eigenpairs(from_meshio(primitives.sphere(h=h)), 8, degree=3).eigenvalues, exact
        )
        for h in sizes
    ]
    assert 1.5 < fitted_rate(sizes, err) < 2.6


ROTATION = scipy.linalg.expm(np.array([[0, -0.3, 0.7], [0.3, 0, -1.1], [-0.7, 1.1, 0]]))


@pytest.mark.parametrize(
    ("degree", "sizes", "min_rate"), [(1, [0.2, 0.1, 0.05], 1.8), (3, [0.15, 0.1, 0.075], 5.0)]
)
def test_rotated_neumann_rectangle(degree, sizes, min_rate):
    """Flat rectangle a×b at an arbitrary rotation: λ = π²(p²/a² + q²/b²)."""
    a, b = 1.0, 0.6
    exact = rectangle_eigenvalues(a, b, 10)
    errors = []
    for h in sizes:
        m = primitives.rectangle(a, b, h=h, rotation=ROTATION, translation=(0.3, -2.0, 5.0))
        spec = eigenpairs(from_meshio(m), exact.size, degree=degree)
        errors.append(max_rel_error(spec.eigenvalues, exact))
    assert fitted_rate(sizes, errors) >= min_rate, errors


def test_hemisphere_neumann_multiplicities():
    """Open hemisphere (Neumann): λ = l(l+1) with multiplicity l+1."""
    exact = sphere_eigenvalues(4, multiplicity=lambda deg: deg + 1)
    spec = eigenpairs(from_meshio(primitives.hemisphere(h=0.15, order=2)), exact.size, degree=2)
    assert max_rel_error(spec.eigenvalues, exact) < 2e-3
    assert [len(c) for c in clusters_of(spec.eigenvalues, 0.05)] == [2, 3, 4, 5]
    assert spec.components == 1


@pytest.fixture(scope="module")
def small_sphere():
    return from_meshio(primitives.sphere(h=0.3), name="sphere h=0.3")


def test_rigid_motion_invariance(small_sphere):
    ref = eigenpairs(small_sphere, 12)
    moved = from_arrays(
        small_sphere.points @ ROTATION.T + np.array([10.0, -3.0, 7.0]), small_sphere.triangles
    )
    lam = eigenpairs(moved, 12).eigenvalues
    assert np.max(np.abs(lam - ref.eigenvalues) / ref.eigenvalues) < 1e-10


@pytest.mark.parametrize("scale", [1e-3, 1e3])
def test_scale_invariance(small_sphere, scale):
    """Scaling by a multiplies λ by 1/a² (λ·a² constant to 1e-10) and f by 1/a."""
    ref = eigenpairs(small_sphere, 12)
    spec = eigenpairs(from_arrays(small_sphere.points * scale, small_sphere.triangles), 12)
    assert np.max(np.abs(spec.eigenvalues * scale**2 - ref.eigenvalues) / ref.eigenvalues) < 1e-10
    # s-normalised eigenfunctions scale by 1/a (compare invariant subspace projectors)
    P_ref = ref.eigenvectors[:, :3] @ ref.eigenvectors[:, :3].T
    P = (spec.eigenvectors[:, :3] * scale) @ (spec.eigenvectors[:, :3] * scale).T
    assert np.max(np.abs(P - P_ref)) < 1e-8 * np.max(np.abs(P_ref))


def test_two_disjoint_spheres():
    """Two components: both zero modes excluded, each sphere's spectrum appears twice."""
    m = primitives.two_spheres(distance=3.0, radius=1.0, h=0.3)
    spec = eigenpairs(from_meshio(m), 6)
    assert spec.components == 2
    single = eigenpairs(from_meshio(primitives.sphere(h=0.3)), 3)
    assert np.all(spec.eigenvalues > 1.0)
    # the first nonzero eigenvalue (l = 1) has multiplicity 3 on each sphere
    assert np.allclose(spec.eigenvalues, np.repeat(single.eigenvalues, 2)[:6], rtol=0.05)


def _dense_reference(surface):
    K, M = cotan_laplacian(surface.vertices, surface.corner_triangles)
    return scipy.linalg.eigh(K.toarray(), M.toarray(), eigvals_only=True), K, M


@pytest.mark.parametrize("k", [3, 7, 12, 20, 30])
def test_icosphere_clusters_complete(k):
    """Exactly repeated clusters (icosahedral symmetry): nothing skipped, M-orthonormal."""
    surface = from_meshio(primitives.icosphere(subdivisions=2), name="icosphere")
    exact, K, M = _dense_reference(surface)
    lb = LaplaceBeltrami(surface, COMM)
    spec = lb.solve(k, complete_clusters=True)
    n = spec.eigenvalues.size
    assert n >= k
    assert spec.verified
    assert np.max(np.abs(spec.eigenvalues - exact[1 : n + 1]) / exact[1 : n + 1]) < 1e-10
    # the last returned cluster is whole
    assert (exact[n + 1] - exact[n]) > 1e-6 * exact[n]
    phi = spec.eigenvectors
    gram = phi.T @ (M @ phi)
    assert np.max(np.abs(gram - np.eye(n))) < 1e-10
    # values are at the input vertices in input order: K φ = λ M φ there
    res = K @ phi - (M @ phi) * spec.eigenvalues
    assert np.max(np.abs(res)) < 1e-8 * spec.eigenvalues.max()


def test_inertia_count_matches_dense_reference():
    """Sylvester's inertia counts eigenvalues below θ exactly (the completeness check)."""
    surface = from_meshio(primitives.icosphere(subdivisions=2), name="icosphere")
    exact, _, _ = _dense_reference(surface)
    lb = LaplaceBeltrami(surface, COMM)
    gaps = [i for i in range(60) if exact[i + 1] - exact[i] > 1e-6 * exact[i + 1]]
    assert len(gaps) > 8  # clusters of 3, 5, 4, ... exactly repeated values in between
    for i in gaps[:: max(1, len(gaps) // 8)]:
        theta = 0.5 * (exact[i] + exact[i + 1])
        assert lb.count_below(theta) == i + 1


def _no_fresh_count(*args, **kwargs):
    raise AssertionError("the kept factorisation was not reused")


def test_skipped_cluster_member_is_detected_and_repaired(monkeypatch):
    """If SLEPc skips a member of a repeated cluster, the solve notices and repeats; the
    count that notices is the one of the default path (the shift-and-invert's factor,
    refactorised at the count's shift: the fresh count is never reached)."""
    surface = from_meshio(primitives.icosphere(subdivisions=3), name="icosphere")
    exact, _, _ = _dense_reference(surface)
    lb = LaplaceBeltrami(surface, COMM)
    monkeypatch.setattr(lb_module, "_inertia_count", _no_fresh_count)
    real = lb.krylov_schur
    calls = []

    def skipping(*args, **kwargs):
        lam, vecs, res, its = real(*args, **kwargs)
        calls.append(len(lam))
        if len(calls) == 1:  # drop the second member of the l = 2 cluster, as SLEPc can
            keep = [i for i in range(len(lam)) if i != 5]
            lam = lam[keep]
            res = res[[i for i in keep if i < len(res)]]
            vecs = [vecs[i] for i in keep if i < len(vecs)]
        return lam, vecs, res, its

    spec = lb.solve(24, eigensolve=skipping)
    assert spec.attempts == 2 and spec.verified
    assert np.max(np.abs(spec.eigenvalues - exact[1:25]) / exact[1:25]) < 1e-10


def test_small_ncv_still_complete():
    """A caller's tight subspace (ncv close to nev) still gives every cluster member."""
    surface = from_meshio(primitives.icosphere(subdivisions=3), name="icosphere")
    exact, _, _ = _dense_reference(surface)
    lb = LaplaceBeltrami(surface, COMM)
    for ncv in (20, 27, 40):
        spec = lb.solve(24, options={"eps_ncv": ncv})
        assert spec.verified
        assert np.max(np.abs(spec.eigenvalues - exact[1:25]) / exact[1:25]) < 1e-10


@pytest.mark.parametrize("degree", [1, 2, 3])
def test_parallel_matches_serial(degree):
    """Distributed solve = a COMM_SELF solve on every rank: eigenvalues and eigenspaces."""
    surface = from_meshio(primitives.sphere(h=0.3), name="sphere")
    dist = eigenpairs(surface, 15, degree=degree, comm=COMM)
    self_ = eigenpairs(surface, 15, degree=degree, comm=MPI.COMM_SELF)
    assert np.max(np.abs(dist.eigenvalues - self_.eigenvalues) / self_.eigenvalues) < 1e-10
    _, _, M = _dense_reference(surface)
    L = np.linalg.cholesky(M.toarray())  # M-orthonormalise the vertex values (P1 mass)

    def basis(X):
        return np.linalg.qr(L.T @ X)[0]

    for g in clusters_of(self_.eigenvalues, 1e-6):
        A, B = basis(dist.eigenvectors[:, g]), basis(self_.eigenvectors[:, g])
        s = np.linalg.svd(A.T @ B, compute_uv=False)  # cosines of the principal angles
        assert np.min(s) > 1 - 1e-8


def test_lumped_p1_matches_vertex_areas(small_sphere):
    """Lumped P1 mass is Eq. 5: M-orthonormal with s(x_i) = area/3 of the incident faces."""
    spec = eigenpairs(small_sphere, 8, lumped=True)
    tri = small_sphere.corner_triangles
    p = small_sphere.vertices[tri]
    area = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
    s = np.bincount(tri.ravel(), np.repeat(area / 3, 3), small_sphere.n_vertices)
    gram = spec.eigenvectors.T @ (s[:, None] * spec.eigenvectors)
    assert np.max(np.abs(gram - np.eye(8))) < 1e-10
    assert max_rel_error(spec.eigenvalues, sphere_eigenvalues(2)[:8]) < 0.1


def test_lumped_degree2_refused(small_sphere):
    with pytest.raises(ValueError, match="singular for degree 2"):
        eigenpairs(small_sphere, 4, degree=2, lumped=True)


# --- hard meshes ---------------------------------------------------------------------


def test_sliver_rectangle_is_finite_and_accurate():
    """Aspect ratio 1e3 slivers (760 of 1560 triangles): finite, within 3% of exact.

    (A well-shaped mesh of the same h = 0.05 is within 0.5%; the slivers cost accuracy
    but nothing breaks.)
    """
    m = hard.sliver_rectangle(a=1.0, b=1.0, aspect=1e3)
    assert hard.aspect_ratios(m).max() > 999
    spec = eigenpairs(from_meshio(m, name="slivers"), 8)
    exact = rectangle_eigenvalues(1.0, 1.0, 8)
    assert np.all(np.isfinite(spec.eigenvalues)) and np.all(np.isfinite(spec.eigenvectors))
    assert max_rel_error(spec.eigenvalues, exact) < 3e-2


def test_needle_sphere_is_finite_and_accurate():
    """Needles (aspect ratio ~1e3): finite spectra within 2% of l(l+1)."""
    m = hard.needle_sphere()
    assert hard.aspect_ratios(m).max() > 999
    spec = eigenpairs(from_meshio(m, name="needles"), 8)
    assert np.all(np.isfinite(spec.eigenvalues))
    assert max_rel_error(spec.eigenvalues, sphere_eigenvalues(2)[:8]) < 2e-2


def test_non_delaunay_rectangle_converges():
    """All diagonals non-Delaunay (opposite angles sum to 270°, negative cotan weights).

    P1 still converges at rate 2 (measured 1.86 on h = 0.04, 0.02, 0.01; with the sharper
    default anisotropy 4 the same rate is reached only below h = 0.005).
    """
    exact = rectangle_eigenvalues(1.0, 1.0, 6)
    sizes = [0.04, 0.02, 0.01]
    errors = []
    for h in sizes:
        m = hard.non_delaunay_rectangle(1.0, 1.0, h=h, anisotropy=2.0)
        assert hard.delaunay_angle_sums(m)[1].max() > np.radians(269)
        spec = eigenpairs(from_meshio(m, name="non-delaunay"), 6)
        assert np.all(np.isfinite(spec.eigenvalues))
        errors.append(max_rel_error(spec.eigenvalues, exact))
    assert fitted_rate(sizes, errors) >= 1.8, errors


# --- the P1 assembly from the arrays and the reused factorisation ------------------------


def test_p1_element_matrices_hand_computed():
    """Right isosceles triangle of legs 1: cotangent stiffness and (lumped) mass by hand."""
    pts = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    ke, me = p1_element_matrices(pts, np.array([[0, 1, 2]]))
    k_hand = np.array([[1.0, -0.5, -0.5], [-0.5, 0.5, 0.0], [-0.5, 0.0, 0.5]])
    np.testing.assert_allclose(ke[0], k_hand, atol=1e-15)
    np.testing.assert_allclose(me[0], (0.5 / 12) * (np.ones((3, 3)) + np.eye(3)), atol=1e-16)
    _, ml = p1_element_matrices(pts, np.array([[0, 1, 2]]), lumped=True)
    np.testing.assert_allclose(ml[0], np.eye(3) / 6, atol=1e-16)


def _apply(lb, values):
    """K and M of ``lb`` applied to vertex values, gathered at the input vertices."""
    order = lb.vertex_order
    x = lb.K.createVecRight()
    out = []
    for A in (lb.K, lb.M):
        x.array[:] = values[order.node_vertex[: order.n_owned]]
        y = A.createVecLeft()
        A.mult(x, y)
        out.append(order.gather(y.array))
    return out


@pytest.mark.parametrize("lumped", [False, True])
@pytest.mark.parametrize("mesh", ["sphere", "rectangle"])
def test_arrays_assembly_equals_dolfinx(mesh, lumped):
    """The cotangent assembly from the arrays is the DOLFINx assembly of the UFL forms, to
    round-off, on every rank (rows split differently), closed and open surfaces."""
    surface = (
        from_meshio(primitives.sphere(h=0.4), name="sphere")
        if mesh == "sphere"
        else from_meshio(hard.non_delaunay_rectangle(h=0.3), name="rectangle")
    )
    fast = LaplaceBeltrami(surface, COMM, lumped=lumped)
    ref = LaplaceBeltrami(surface, COMM, lumped=lumped, assembly="dolfinx")
    assert (fast.assembly, ref.assembly) == ("arrays", "dolfinx")
    assert fast.n_dofs == ref.n_dofs == surface.n_vertices
    values = np.random.default_rng(3).standard_normal((surface.n_vertices, 1))[:, 0]
    for a, b in zip(_apply(fast, values), _apply(ref, values), strict=True):
        assert np.max(np.abs(a - b)) < 1e-13 * np.max(np.abs(b))
    # the patterns agree too (explicit zeros of right angles kept)
    nnz = [allreduce(COMM, A.getInfo()["nz_used"]) for A in (fast.K, ref.K)]
    assert nnz[0] == nnz[1]
    with pytest.raises(ValueError, match="P1 on flat triangles"):
        LaplaceBeltrami(surface, COMM, degree=2, assembly="arrays")


def test_reused_factorisation_counts_like_dense_reference(monkeypatch):
    """The inertia from the shift-and-invert's own factorisation, refactorised at each theta,
    counts exactly (serially PETSc's Cholesky, under MPI MUMPS); the fresh count (the
    fallback) is never reached."""
    surface = from_meshio(primitives.icosphere(subdivisions=2), name="icosphere")
    exact, _, _ = _dense_reference(surface)
    lb = LaplaceBeltrami(surface, COMM)
    monkeypatch.setattr(lb_module, "_inertia_count", _no_fresh_count)
    lb.krylov_schur(12, 34, -0.1, 1e-10, None, want=12)  # keeps its factorisation
    gaps = [i for i in range(60) if exact[i + 1] - exact[i] > 1e-6 * exact[i + 1]]
    for i in gaps[:: max(1, len(gaps) // 8)]:
        assert lb.count_below(0.5 * (exact[i] + exact[i + 1])) == i + 1


def test_large_problems_count_with_a_fresh_factorisation(monkeypatch):
    """From ``FRESH_COUNT_DOFS`` on, one process counts with a fresh MUMPS LDL^T of
    K - theta M (the kept Cholesky released first), and a solve through it is verified and
    equals the default one; under MPI the solve's MUMPS factor is still reused. Both paths
    count exactly (dense reference)."""
    surface = from_meshio(primitives.icosphere(subdivisions=2), name="icosphere")
    exact, _, _ = _dense_reference(surface)
    default = LaplaceBeltrami(surface, COMM).solve(20)
    monkeypatch.setattr(lb_module, "FRESH_COUNT_DOFS", 1)
    fresh = []
    real = lb_module._inertia_count

    def counting(*args, **kwargs):
        fresh.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(lb_module, "_inertia_count", counting)
    lb = LaplaceBeltrami(surface, COMM)
    lb.krylov_schur(12, 34, -0.1, 1e-10, None, want=12)  # keeps its factorisation
    gaps = [i for i in range(60) if exact[i + 1] - exact[i] > 1e-6 * exact[i + 1]]
    thetas = gaps[:: max(1, len(gaps) // 6)]
    for i in thetas:
        assert lb.count_below(0.5 * (exact[i] + exact[i + 1])) == i + 1
    assert len(fresh) == (len(thetas) if COMM.size == 1 else 0)
    spec = lb.solve(20)
    assert spec.verified and spec.attempts == default.attempts
    assert np.max(np.abs(spec.eigenvalues - default.eigenvalues) / default.eigenvalues) < 1e-10


def test_eigenfunctions_of_both_assemblies_agree():
    """``eigenfunctions()`` (DOLFINx functions, as fem_lb.io writes them) hold the same values
    whichever assembly solved (a 2.5 x 1 rectangle: simple eigenvalues, signs fixed)."""
    rect = hard.non_delaunay_rectangle(2.5, 1.0, h=0.1, anisotropy=1.0)
    surface = from_meshio(rect, name="rectangle")
    fast = LaplaceBeltrami(surface, COMM)
    ref = LaplaceBeltrami(surface, COMM, assembly="dolfinx")
    sf, sr = fast.solve(3), ref.solve(3)
    np.testing.assert_allclose(sf.eigenvalues, np.pi**2 * np.array([0.16, 0.64, 1.0]), rtol=0.05)
    assert np.max(np.abs(sf.eigenvalues - sr.eigenvalues) / sr.eigenvalues) < 1e-10
    assert np.max(np.abs(sf.eigenvectors - sr.eigenvectors)) < 1e-8
    for f, g in zip(fast.eigenfunctions(), ref.eigenfunctions(), strict=True):
        assert f.name == g.name
        diff = allreduce(COMM, float(np.max(np.abs(f.x.array - g.x.array))), op="max")
        assert diff < 1e-8


def test_default_subspace_matches_the_previous_one():
    """The default subspace (``default_ncv``) gives the eigenpairs of the previous default
    ``2 nev + 10`` to the solver's tolerance, verified by the same count (a 2.5 x 1
    rectangle: simple eigenvalues, signs fixed; an icosphere: repeated clusters)."""
    from fem_lb.spectra.laplace_beltrami import default_ncv

    rect = from_meshio(hard.non_delaunay_rectangle(2.5, 1.0, h=0.1, anisotropy=1.0), name="r")
    sphere = from_meshio(primitives.icosphere(subdivisions=3), name="icosphere")
    for surface, k in ((rect, 8), (sphere, 30)):
        lb = LaplaceBeltrami(surface, COMM)
        nev = k + 1 + max(3, (k + 1) // 10)
        assert default_ncv(nev) < 2 * nev + 10
        new, old = lb.solve(k), lb.solve(k, ncv=2 * nev + 10)
        assert new.verified and old.verified
        assert np.max(np.abs(new.eigenvalues - old.eigenvalues) / old.eigenvalues) < 1e-10
        if surface is rect:
            assert np.max(np.abs(new.eigenvectors - old.eigenvectors)) < 1e-7
