r"""Volumetric (tetrahedral) Neumann eigenfunctions: fem_lb.spectra.volume, and their registration.

Serial and ``mpiexec -n 2 python -m pytest tests/test_volumetric.py -p no:cacheprovider``.

Registration of volume eigenfunctions (:func:`fem_lb.registration.register` on
:class:`~fem_lb.geometry.TetMesh`: P1 volume mass, regions of volume vertices). For
the cylinder -> cuboid test the functions are compared at every cuboid vertex (interior
ones included): mapped radially onto the circle section (:math:`(y, z) \mapsto (y,
z)\max(|y|,|z|)/|(y,z)|`), the registered cylinder function's value at the nearest cylinder
vertex, correlated in the cuboid's volume mass (``Registration.transfer_correlation``).
"""

from __future__ import annotations

import dolfinx.mesh
import numpy as np
import pytest
import scipy.sparse as sp
from mpi4py import MPI

from fem_lb.geometry import MeshError, TetMesh, tet_mass, validate_tetrahedra
from fem_lb.registration import register
from fem_lb.shape_space import VolumeBasis
from fem_lb.spectra import VolumeLaplacian, as_spectrum, clusters_of, volume_eigenpairs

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
        assert np.max(np.abs(op.gram(op.vectors) - np.eye(k))) < 1e-10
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
    flat = x.copy()
    flat = np.vstack([flat, [0.5, 0.5, 0.0], [0.6, 0.5, 0.0], [0.5, 0.6, 0.0], [0.55, 0.55, 0.0]])
    flat_t = np.vstack([t, [[8, 9, 10, 11]]])
    return [
        ("non-finite", nan, t, "non-finite"),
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


# ------------------------------------------------------------------ registration
def _mix(phi, clusters, rng):
    """Random orthogonal mixing inside each cluster, then random sign flips."""
    Q = np.zeros((phi.shape[1],) * 2)
    for c in clusters:
        q, r = np.linalg.qr(rng.standard_normal((len(c), len(c))))
        Q[np.ix_(c, c)] = q * np.sign(np.diag(r))
    return phi @ Q * rng.choice([-1.0, 1.0], phi.shape[1])


def _tets(mesh):
    x = np.asarray(mesh.points, dtype=np.float64)
    return x, np.concatenate([c.data for c in mesh.cells if c.type == "tetra"]).astype(np.int64)


@pytest.mark.parametrize("method", ["procrustes", "coupled"])
def test_registration_recovers_cluster_mixing_on_a_box(method, tmp_path):
    """Square-section box 2 x 1 x 1: near-degenerate clusters (3 at pi^2, 2 further up)
    mixed by random rotations, signs flipped, 10 extra example modes; all recovered."""
    x, t = box((8, 4, 4), dims=(2.0, 1.0, 1.0))
    mesh = TetMesh(x, t, "box")
    spec = volume_eigenpairs(x, t, 24, comm=COMM, complete_clusters=True)
    lam, phi = spec.eigenvalues, spec.eigenvectors
    clusters = clusters_of(lam, 1e-2)
    assert max(len(c) for c in clusters) == 3
    m = 14
    assert any(m == c[0] for c in clusters)  # no cluster cut by the object's m modes
    obj = as_spectrum(lam[:m], phi[:, :m])
    example = as_spectrum(lam, _mix(phi, clusters, np.random.default_rng(3)))
    rng = np.random.default_rng(4)  # 40 regions: the 12 volume vertices nearest a seed
    seeds = rng.choice(len(x), 40, replace=False)
    corr = [(r, r) for r in (np.argsort(np.linalg.norm(x - x[s], axis=1))[:12] for s in seeds)]
    cache = COMM.bcast(str(tmp_path), root=0)
    reg = register(mesh, obj, mesh, example, corr, method=method, cache_dir=cache)
    assert not reg.from_cache
    assert np.linalg.norm(reg.eigenvectors - phi[:, :m]) <= 1e-8
    # the Rayleigh quotients mix the (near-degenerate) eigenvalues inside each cluster
    for c in clusters:
        for i in (j for j in c if j < m):
            assert lam[c[0]] * (1 - 1e-12) <= reg.eigenvalues[i] <= lam[c[-1]] * (1 + 1e-12)
    assert np.min(np.abs(reg.correlation_before)) < 0.9  # the mixing was not trivial
    # the registered basis projects the box's geometry as the object's: <x, f_i> = c_i/lambda_i
    # (the coefficients c_i themselves carry the Rayleigh quotients, within 4e-4 here)
    a = VolumeBasis(None, None, obj, mesh=mesh).coefficients() / lam[:m, None]
    b = VolumeBasis(None, None, reg.spectrum, mesh=mesh).coefficients()
    b = b / reg.eigenvalues[:, None]
    assert np.max(np.abs(a - b)) <= 1e-8 * np.max(np.abs(a))
    again = register(mesh, obj, mesh, example, corr, method=method, cache_dir=cache)
    assert again.from_cache and again.key == reg.key


def test_registration_refuses_a_surface_against_a_tet_mesh():
    from fem_lb.geometry import from_meshio
    from fem_lb.meshes import bars
    from fem_lb.spectra import eigenpairs

    x, t = box((6, 3, 3), dims=(4.0, 1.0, 1.0))
    vol = volume_eigenpairs(x, t, 6, comm=COMM)
    surface = from_meshio(bars.cuboid_bar(4.0, 1.0, 1.0, h=0.5), name="cuboid surface")
    surf = eigenpairs(surface, 6)
    corr = [(np.arange(10), np.arange(10))]
    with pytest.raises(ValueError, match="tet meshes to tet meshes"):
        register(TetMesh(x, t, "box"), vol, surface, surf, corr, cache=False)
    with pytest.raises(ValueError, match="correspondence 0: example 'box' region is empty"):
        register(TetMesh(x, t, "box"), vol, TetMesh(x, t, "box"), vol,
                 [(np.arange(10), np.zeros(0, dtype=np.int64))], cache=False)  # fmt: skip


def test_cylinder_volume_modes_registered_to_cuboid():
    """Tet cylinder (radius 0.5) -> tet cuboid 4 x 1 x 1, h = 0.25, 14 modes, coupled."""
    from scipy.spatial import cKDTree

    from fem_lb.meshes import bars
    from fem_lb.scene import FrozenMap, MeshSource
    from fem_lb.simulation import VOLUME_BAR_GROUPS, bar_correspondences

    data = None
    if COMM.rank == 0:
        data = (_tets(bars.cuboid_bar(4.0, 1.0, 1.0, h=0.25, volume=True)),
                _tets(bars.cylinder_bar(4.0, 0.5, h=0.25, volume=True)))  # fmt: skip
    (xc, tc), (xy, ty) = COMM.bcast(data, root=0)
    m = 14
    s_cub = volume_eigenpairs(xc, tc, m, comm=COMM, complete_clusters=True)
    s_cyl = volume_eigenpairs(xy, ty, m + 8, comm=COMM, complete_clusters=True)
    src_c = MeshSource(generator="cuboid_bar", params=FrozenMap({"length": 4.0, "h": 0.25}))
    src_y = MeshSource(generator="cylinder_bar", params=FrozenMap({"length": 4.0, "h": 0.25}))
    yz = xc[:, 1:]
    r = np.linalg.norm(yz, axis=1)
    f = np.where(r > 0, np.abs(yz).max(axis=1) / np.where(r > 0, r, 1.0), 1.0)
    vmap = cKDTree(xy).query(np.column_stack([xc[:, 0], yz * f[:, None]]))[1]
    cub, cyl = TetMesh(xc, tc, "cuboid"), TetMesh(xy, ty, "cylinder")
    out = {}
    for groups in (3, VOLUME_BAR_GROUPS):
        corr = bar_correspondences(xc, src_c, xy, src_y, groups=groups)
        out[groups] = register(cub, s_cub, cyl, s_cyl, corr, m=m, cache=False, vertex_map=vmap)
    reg = out[VOLUME_BAR_GROUPS]
    rho = reg.transfer_correlation
    if COMM.rank == 0:
        print("\ncylinder -> cuboid volume modes, transferred correlation (coupled)")
        print("before   ", np.round(reg.transfer_correlation_before, 3).tolist())
        for g, rg in out.items():
            print(f"groups {g}", np.round(rg.transfer_correlation, 3).tolist())
        print("assignment", reg.assignment.tolist(), "iterations", reg.iterations)
    assert reg.converged
    # measured: min 0.943 serial (modes 0-12 >= 0.963; mode 13, the yz mode whose cylinder
    # counterpart is far up, 0.943)
    assert np.min(rho) >= 0.92, rho
    assert np.min(rho[:13]) >= 0.95, rho
    assert np.sum(np.abs(reg.transfer_correlation_before) < 0.8) >= 4  # unregistered: no match
    # sectors in thirds of the length do not see axial wave number 3: modes 11, 12 fail
    thirds = out[3].transfer_correlation
    assert np.min(thirds[:11]) >= 0.94 and np.min(thirds[11:13]) < 0.5, thirds
    # the transferred correlation is in the cuboid's volume mass
    from fem_lb.registration import transfer_correlation

    M = tet_mass(xc, tc)
    np.testing.assert_allclose(transfer_correlation(s_cub.eigenvectors, M, reg.eigenvectors,
                                                    vmap), rho)  # fmt: skip


def _twist_scene(example_h: float, registration: str, steps: int = 60) -> str:
    params = "length = 4.0, width = 1.0, height = 1.0"
    return (
        f'[object]\ngenerator = "cuboid_bar"\nparams = {{ {params}, h = 0.25 }}\n'
        '[material]\nmodel = "stable_neo_hookean"\nE = 1.0e6\n'
        '[shape_space]\nm = 14\nalpha = 2.0\ntransfer = "volumetric"\n'
        f'registration = "{registration}"\n'
        f'[[examples]]\ngenerator = "cuboid_bar"\nparams = {{ {params}, h = {example_h} }}\n'
        'deform = { type = "twist", angle = 90.0 }\n'
        f"[time]\nh = 0.01\nsteps = {steps}\n"
        "[[dirichlet]]\nregion = { box = [[-0.01, -1.0, -1.0], [0.01, 1.0, 1.0]] }\n"
    )


def test_volumetric_example_on_another_mesh_is_registered():
    """A twisted cuboid at h = 0.2 guides the object at h = 0.25 (volume eigenfunctions,
    coupled registration) as the same example on the object's own mesh does."""
    import tomllib
    from pathlib import Path

    from fem_lb.scene import parse_scene
    from fem_lb.simulation import Simulation, twist_angle

    angles, sims = {}, {}
    for key, h, reg in [("own", 0.25, "coupled"), ("other", 0.2, "coupled"),
                        ("none", 0.2, "none")]:  # fmt: skip
        scene = parse_scene(tomllib.loads(_twist_scene(h, reg)), Path(f"twist_{key}.toml"))
        sim = sims[key] = Simulation(scene, COMM, cache_dir=False, progress=False)
        end = np.flatnonzero(sim.points[:, 0] > 4.0 - 1e-9)
        for _ in range(scene.time.n_steps):
            sim.step()
        angles[key] = twist_angle(sim.points, sim.positions(), end)
    if COMM.rank == 0:
        print("\nfree-end twist (deg): " + ", ".join(f"{k} {a:.2f}" for k, a in angles.items()))
    assert sims["own"].registrations == [None] and sims["none"].registrations == [None]
    reg = sims["other"].registrations[0]
    assert reg is not None and reg.converged and reg.method == "coupled"
    assert reg.eigenvectors.shape == (len(sims["other"].examples[0].basis.surface.vertices), 14)
    assert np.min(reg.correlation) > 0.9  # measured 0.955
    # measured: own 83.85, other 85.66 (1.8 deg apart), none -72.90 (the wrong way)
    assert angles["own"] > 45.0
    assert abs(angles["other"] - angles["own"]) <= 5.0, angles
    assert angles["none"] < 0.0, angles


@pytest.mark.parametrize("factor", [2.0, 0.5])
def test_volume_coefficients_are_scale_invariant(factor):
    """Issue 9 item 7: a tet mesh scaled by a (x2, x0.5), with its own volume eigenpairs,
    has the object's coefficients (to the eigensolver's reproducibility), while the plain
    surface formula lambda f^T M x would grow as a^(1/2) on a 3-manifold."""
    x, t = box((5, 4, 3))
    k = 8
    ref = VolumeBasis(x, t, volume_eigenpairs(x, t, k, comm=COMM))
    xs = factor * x + np.array([0.3, -1.0, 2.0])
    spec = volume_eigenpairs(xs, t, k, comm=COMM)
    # the same vertices: the solver's sign choice may differ between the two solves
    signs = np.sign(np.einsum("ij,ij->j", spec.eigenvectors, ref.eigenvectors))
    spec = as_spectrum(spec.eigenvalues, spec.eigenvectors * signs)
    scaled = VolumeBasis(xs, t, spec)
    c0, c1 = ref.coefficients(), scaled.coefficients()
    assert np.abs(c1 - c0).max() <= 1e-8 * np.abs(c0).max()
    # the volume weight is what makes it so: lambda f^T M x alone grows as a^(1/2)
    raw = [b.eigenvalues / b.scale for b in (ref, scaled)]
    plain = [
        r[:, None] * (b.eigenvectors.T @ (b.mass @ (b.x_rest - b.centroid())))
        for r, b in zip(raw, (ref, scaled), strict=True)
    ]
    assert np.allclose(plain[1], np.sqrt(factor) * plain[0], rtol=1e-8, atol=1e-10)
    # displacements bring the size back: the rest shape is reconstructed at its scale
    d = scaled.displacement(c1) + scaled.centroid()
    d0 = factor * (ref.displacement(c0) + ref.centroid()) + np.array([0.3, -1.0, 2.0])
    assert np.abs(d - d0).max() <= 1e-8 * factor


def test_volumetric_scaled_examples_are_the_unscaled_one():
    """Issue 9 item 7 through a scene: with transfer = "volumetric", examples x2 and x0.5
    (a scale deform of the example's tet mesh, registered on it) are the x1 example; before
    the volume weight they differed by a^(1/2)."""
    import tomllib
    from pathlib import Path

    from fem_lb.scene import parse_scene
    from fem_lb.simulation import Simulation

    def example(extra: str) -> str:
        return (
            '[[examples]]\ngenerator = "cuboid_bar"\n'
            "params = { length = 4.0, width = 1.0, height = 1.0, h = 0.45 }\n" + extra
        )

    text = (
        '[object]\ngenerator = "cuboid_bar"\n'
        "params = { length = 4.0, width = 1.0, height = 1.0, h = 0.5 }\n"
        '[shape_space]\nm = 6\ntransfer = "volumetric"\n'
        + example("")
        + example('deform = { type = "scale", factor = 2.0 }\n')
        + example('deform = { type = "scale", factor = 0.5 }\n')
    )
    sim = Simulation(parse_scene(tomllib.loads(text), Path("vol_scale.toml")), COMM,
                     cache_dir=False, progress=False)  # fmt: skip
    ex = sim.interpolator.examples
    scale = float(np.abs(ex[0]).max())
    assert np.abs(ex[1] - ex[0]).max() <= 1e-8 * scale
    assert np.abs(ex[2] - ex[0]).max() <= 1e-8 * scale
