"""Registration of example eigenfunctions to the object's (paper Section 5.1).

Eigenpairs come from :func:`fem_lb.spectra.eigenpairs` on ``COMM_WORLD`` (distributed
under ``mpiexec -n 2``). Registration is collective: rank 0 computes and writes the cache,
the result is broadcast; the tests share rank 0's temporary directory as cache directory.

Correlation measures: :attr:`Registration.correlation` is the cosine between the
projected correspondence coefficients (:math:`F^TM\\Phi_{obj}` against
:math:`G^TM\\Phi_{ex}A`, per mode). For the cylinder -> cuboid test the functions
themselves are compared: each cuboid vertex is mapped radially onto the circle section
(:math:`(y, z) \\mapsto (y, z)\\,\\max(|y|,|z|)/|(y,z)|`, so the square of half-side
:math:`s` goes to the circle of radius :math:`s`, sides to the cylinder, caps to caps),
takes the registered cylinder function's value at the nearest cylinder vertex, and the
correlation :math:`\\langle f_i, g_i\\rangle_s/(\\|f_i\\|_s\\|g_i\\|_s)` is taken with the
cuboid's mass (:func:`fem_lb.registration.transfer_correlation`).
"""

import numpy as np
import pytest
from mpi4py import MPI
from scipy.spatial import cKDTree

import fem_lb.registration as registration
from fem_lb.geometry import MeshError, SurfaceMesh, from_arrays, from_meshio, vertex_mass
from fem_lb.meshes import bars, primitives
from fem_lb.registration import register, transfer_correlation
from fem_lb.shape_space import ShapeBasis
from fem_lb.spectra import as_spectrum, clusters_of, eigenpairs

COMM = MPI.COMM_WORLD


def random_regions(surface: SurfaceMesh, q: int, size: int, seed: int) -> list[np.ndarray]:
    """``q`` regions: the ``size`` vertices nearest to random seed vertices."""
    rng = np.random.default_rng(seed)
    x = surface.vertices
    seeds = rng.choice(surface.n_vertices, q, replace=False)
    return [np.argsort(np.linalg.norm(x - x[s], axis=1))[:size] for s in seeds]


def random_orthogonal(n: int, rng: np.random.Generator) -> np.ndarray:
    q, r = np.linalg.qr(rng.standard_normal((n, n)))
    return q * np.sign(np.diag(r))


def mix(phi: np.ndarray, clusters: list[list[int]], rng: np.random.Generator) -> np.ndarray:
    """Random orthogonal mixing inside each cluster, then random sign flips."""
    Q = np.zeros((phi.shape[1],) * 2)
    for c in clusters:
        Q[np.ix_(c, c)] = random_orthogonal(len(c), rng)
    signs = rng.choice([-1.0, 1.0], phi.shape[1])
    return phi @ Q * signs


@pytest.fixture
def cache_dir(tmp_path):
    """Rank 0's temporary directory, on every rank."""
    return COMM.bcast(str(tmp_path), root=0)


# ------------------------------------------------------------------ exact recovery
@pytest.fixture(scope="module")
def icosphere():
    surface = from_meshio(primitives.icosphere(subdivisions=3), name="icosphere(3)")
    return surface, eigenpairs(surface, 24, complete_clusters=True)


@pytest.mark.parametrize("method", ["procrustes", "coupled"])
def test_recovers_cluster_mixing_on_icosphere(icosphere, method):
    """Exact clusters (3, 5, 3 + 4, 5, ...): random rotations in each, and sign flips."""
    surface, spec = icosphere
    assert [len(c) for c in spec.clusters][:4] == [3, 5, 3, 4]
    rng = np.random.default_rng(7)
    phi = spec.eigenvectors
    mixed = as_spectrum(spec.eigenvalues, mix(phi, spec.clusters, rng))
    regions = random_regions(surface, 40, 12, seed=8)
    reg = register(surface, spec, surface, mixed, [(r, r) for r in regions], method=method,
                   cache=False)  # fmt: skip
    assert np.linalg.norm(reg.eigenvectors - phi) <= 1e-8
    assert np.allclose(reg.eigenvalues, spec.eigenvalues, rtol=1e-12)
    assert np.min(reg.correlation) > 1 - 1e-12
    assert np.min(np.abs(reg.correlation_before)) < 0.9  # the mixing was not trivial
    # the registered basis gives the object's coefficients for the example's geometry
    obj = ShapeBasis(surface, spec)
    ex = ShapeBasis(surface, reg.spectrum)
    assert np.allclose(ex.coefficients(), obj.coefficients(), atol=1e-8)


def test_recovers_mixing_signs_and_swaps_on_bar():
    """Square-section bar: near-degenerate pairs (the gmsh mesh breaks the symmetry at
    ~1e-4) are mixed, signs flipped and neighbouring eigenspaces swapped; all recovered.

    The swapped example is what a different shape gives: its eigenvalues ascend, but the
    eigenspaces come in another order (L3 after the B2 pair, L4 after the B3 pair)."""
    surface = from_meshio(bars.cuboid_bar(4.0, 1.0, 1.0, h=0.25), name="cuboid bar")
    spec = eigenpairs(surface, 20, complete_clusters=True)
    lam, phi = spec.eigenvalues, spec.eigenvectors
    near = clusters_of(lam, 1e-2)
    assert [len(c) for c in near][:8] == [1, 1, 2, 2, 1, 2, 1, 2]
    rng = np.random.default_rng(11)
    mixed = mix(phi, near, rng)
    perm = np.arange(lam.size)
    perm[6:9] = [7, 8, 6]  # example modes 6, 7 = object's B2 pair, 8 = object's L3
    perm[9:12] = [10, 11, 9]  # example modes 9, 10 = object's B3 pair, 11 = object's L4
    lam_ex = lam.copy()
    lam_ex[6:12] = [4.30, 4.3001, 5.0, 7.60, 7.6002, 8.3]
    assert np.all(np.diff(lam_ex) > 0)
    example = as_spectrum(lam_ex, mixed[:, perm])
    regions = [(r, r) for r in random_regions(surface, 40, 10, seed=12)]
    for method in ("procrustes", "coupled"):
        reg = register(surface, spec, surface, example, regions, method=method, cache=False)
        assert np.linalg.norm(reg.eigenvectors - phi) <= 1e-8, method
        assert reg.assignment[6] == 8 and reg.assignment[9] == 11
        assert set(reg.assignment[7:9].tolist()) == {6, 7}
    flipped = as_spectrum(lam, phi * rng.choice([-1, 1], 20))
    signs = register(surface, spec, surface, flipped, regions, method="signs", cache=False)
    assert np.linalg.norm(signs.eigenvectors - phi) <= 1e-12


# ------------------------------------------------------------------ cylinder -> cuboid
def radial_map(x: np.ndarray) -> np.ndarray:
    """Square cross-section -> disc: (y, z) * max(|y|, |z|) / |(y, z)|."""
    yz = x[:, 1:]
    r = np.linalg.norm(yz, axis=1)
    f = np.where(r > 0, np.abs(yz).max(axis=1) / np.where(r > 0, r, 1.0), 1.0)
    return np.column_stack([x[:, 0], yz * f[:, None]])


def bar_regions(x: np.ndarray, slabs: int = 12, groups: int = 3, sectors: int = 8) -> list:
    """Slabs along the axis plus angular sectors (in ``groups`` thirds of the length) that
    break the cross-section symmetry; ``x`` is on the cylinder (or mapped onto it)."""
    out = []
    edges = np.linspace(0.0, 4.0, slabs + 1)
    edges[-1] += 1e-9
    out += [
        np.flatnonzero((x[:, 0] >= a) & (x[:, 0] < b))
        for a, b in zip(edges[:-1], edges[1:], strict=True)
    ]
    theta = np.arctan2(x[:, 2], x[:, 1])
    rim = np.linalg.norm(x[:, 1:], axis=1) > 0.2
    gx = np.linspace(0.0, 4.0, groups + 1)
    gx[-1] += 1e-9
    for a, b in zip(gx[:-1], gx[1:], strict=True):
        for s in range(sectors):
            lo = -np.pi + 2 * np.pi * s / sectors
            sel = (x[:, 0] >= a) & (x[:, 0] < b) & rim
            out.append(np.flatnonzero(sel & (theta >= lo) & (theta < lo + 2 * np.pi / sectors)))
    return out


@pytest.fixture(scope="module")
def bars_pair():
    cub = from_meshio(bars.cuboid_bar(4.0, 1.0, 1.0, h=0.18), name="cuboid bar")
    cyl = from_meshio(bars.cylinder_bar(4.0, 0.5, h=0.18), name="cylindroid bar")
    s_cub = eigenpairs(cub, 14, complete_clusters=True)
    s_cyl = eigenpairs(cyl, 24, complete_clusters=True)  # extra modes: matches further up
    mapped = radial_map(cub.vertices)
    corr = list(zip(bar_regions(mapped), bar_regions(cyl.vertices), strict=True))
    vmap = cKDTree(cyl.vertices).query(mapped)[1]
    return cub, s_cub, cyl, s_cyl, corr, vmap


def test_cylinder_registered_to_cuboid(bars_pair):
    cub, s_cub, cyl, s_cyl, corr, vmap = bars_pair
    assert s_cub.eigenvalues.size == 14
    results = {
        method: register(
            cub, s_cub, cyl, s_cyl, corr, m=14, method=method, cache=False, vertex_map=vmap
        )  # fmt: skip
        for method in ("signs", "procrustes", "coupled")
    }
    reg = results["coupled"]
    before = reg.transfer_correlation_before
    lines = [f"{'mode':>4} {'lam_cub':>8} {'before':>7} " + " ".join(f"{k:>10}" for k in results)]
    for i in range(14):
        vals = " ".join(f"{r.transfer_correlation[i]:10.3f}" for r in results.values())
        lines.append(f"{i:4d} {s_cub.eigenvalues[i]:8.3f} {before[i]:7.3f} {vals}")
    table = "\n".join(lines)
    if COMM.rank == 0:
        print(f"\ncylinder -> cuboid, transferred correlation:\n{table}")
        print("assignment", reg.assignment.tolist(), "iterations", reg.iterations)
    assert reg.converged
    assert np.min(reg.transfer_correlation) >= 0.9, table
    assert np.min(results["procrustes"].transfer_correlation) >= 0.9, table
    assert np.sum(np.abs(before) < 0.5) >= 5, table  # unregistered bases do not match
    # the correspondence-coefficient correlation agrees in sign and is high too
    assert np.min(reg.correlation) > 0.9
    # swaps found: L3 of the cuboid (index 6) is the cylinder's 3rd mode; the cuboid's
    # cross-section modes (12, 13) are far up the cylinder's spectrum
    assert reg.assignment[6] == 2 and set(reg.assignment[12:].tolist()) <= {15, 16, 17}
    # the same transfer measure recomputed from the public helper
    M = vertex_mass(cub.vertices, cub.corner_triangles)
    rho = transfer_correlation(s_cub.eigenvectors, M, reg.eigenvectors, vmap)
    assert np.allclose(rho, reg.transfer_correlation)


def test_solvers_agree_and_scale_invariance(bars_pair):
    """LM and gradient descent reach the same minimum; a scaled, moved example gives the
    same registration (the data and eigenvalues are normalised)."""
    cub, s_cub, cyl, s_cyl, corr, vmap = bars_pair
    lm = register(cub, s_cub, cyl, s_cyl, corr, cache=False)
    gd = register(cub, s_cub, cyl, s_cyl, corr, solver="gd", cache=False)
    assert lm.converged and gd.converged
    assert abs(lm.objective - gd.objective) <= 1e-9 * lm.objective
    assert np.max(np.abs(lm.rotation - gd.rotation)) < 1e-4
    assert lm.objective < lm.objective_initial
    big = from_arrays(cyl.points * 50.0 + np.array([0.0, 7.0, -3.0]), cyl.triangles, name="big")
    s_big = eigenpairs(big, 24, complete_clusters=True)
    scaled = register(cub, s_cub, big, s_big, corr, cache=False)
    assert np.max(np.abs(scaled.rotation - lm.rotation)) < 1e-6
    assert np.allclose(scaled.eigenvalues * 50.0**2, lm.eigenvalues, rtol=1e-8)


# ------------------------------------------------------------------ cache
def test_cache_hit_and_miss(icosphere, cache_dir):
    surface, spec = icosphere
    rng = np.random.default_rng(5)
    ex = as_spectrum(spec.eigenvalues, mix(spec.eigenvectors, spec.clusters, rng))
    corr = [(r, r) for r in random_regions(surface, 30, 12, seed=6)]
    first = register(surface, spec, surface, ex, corr, cache_dir=cache_dir)
    assert not first.from_cache and first.cache_file.endswith(f"{first.key}.npz")

    def fail(*args, **kwargs):
        raise AssertionError("recomputed although cached")

    second = register(surface, spec, surface, ex, corr, cache_dir=cache_dir, solve_fn=fail)
    assert second.from_cache and second.key == first.key
    assert np.array_equal(second.rotation, first.rotation)
    assert np.array_equal(second.eigenvectors, first.eigenvectors)
    changed = register(surface, spec, surface, ex, corr, mu=2.0, cache_dir=cache_dir)
    assert not changed.from_cache and changed.key != first.key
    moved = [(r, r) for r in random_regions(surface, 30, 12, seed=9)]
    assert not register(surface, spec, surface, ex, moved, cache_dir=cache_dir).from_cache
    if COMM.rank == 0:
        import os

        names = sorted(os.listdir(cache_dir))
        assert len(names) == 3 and all(n.startswith("registration-") for n in names), names
    COMM.barrier()


# ------------------------------------------------------------------ bad input
def test_bad_input(icosphere):
    surface, spec = icosphere
    n = surface.n_vertices
    good = [(np.arange(10), np.arange(10)), (np.arange(20, 30), np.arange(20, 30))]

    def run(*, corr=good, ex_surface=surface, ex_spec=spec, **kw):
        return register(surface, spec, ex_surface, ex_spec, corr, cache=False, **kw)

    with pytest.raises(ValueError, match="no correspondences"):
        run(corr=[])
    with pytest.raises(ValueError, match="correspondence 1: example .* is empty"):
        run(corr=[good[0], (np.arange(5), [])])
    with pytest.raises(ValueError, match="correspondence 0: object region is empty"):
        run(corr=[([], np.arange(5))])
    with pytest.raises(ValueError, match=f"correspondence 1: object region names vertex {n}"):
        run(corr=[good[0], ([1, 2, n], [1, 2, 3])])
    with pytest.raises(ValueError, match="names vertex -1"):
        run(corr=[(np.arange(4), [-1, 0])])
    with pytest.raises(ValueError, match="m = 30 modes requested"):
        run(m=30)
    with pytest.raises(ValueError, match="method must be"):
        run(method="magic")
    nan = SurfaceMesh(surface.points.copy(), surface.triangles, 1, n, "nan sphere")
    nan.points[3, 0] = np.nan
    with pytest.raises(MeshError, match="nan sphere.*vertex 3 has a non-finite"):
        run(ex_surface=nan)
    with pytest.raises(MeshError, match="do not match"):
        run(ex_spec=as_spectrum(spec.eigenvalues, spec.eigenvectors[:-1]))


# ------------------------------------------------------------------ indicator functions
def smooth_bumps(surface: SurfaceMesh, q: int, width: float, seed: int) -> list[np.ndarray]:
    """``q`` smooth non-negative functions: Gaussians of ``width`` around random vertices."""
    rng = np.random.default_rng(seed)
    x = surface.vertices
    seeds = rng.choice(surface.n_vertices, q, replace=False)
    return [np.exp(-np.sum((x - x[s]) ** 2, axis=1) / (2 * width**2)) for s in seeds]


def test_indicator_of_a_region_equals_its_vertex_set(icosphere):
    """Indicator(1 on the region, 0 elsewhere), at any scale, registers exactly like the
    vertex set (same data matrix, same rotation to 1e-10); mixing the forms works too."""
    surface, spec = icosphere
    rng = np.random.default_rng(3)
    mixed = as_spectrum(spec.eigenvalues, mix(spec.eigenvectors, spec.clusters, rng))
    regions = random_regions(surface, 30, 12, seed=5)
    n = surface.n_vertices

    def chi(r, scale=1.0):
        v = np.zeros(n)
        v[r] = scale
        return registration.Indicator(v, name="chi")

    sets = register(surface, spec, surface, mixed, [(r, r) for r in regions], cache=False)
    funcs = register(surface, spec, surface, mixed, [(chi(r), chi(r, 3.5)) for r in regions],
                     cache=False)  # fmt: skip
    both = register(surface, spec, surface, mixed,
                    [(chi(r), r) if i % 2 else (r, chi(r)) for i, r in enumerate(regions)],
                    cache=False)  # fmt: skip
    assert np.abs(funcs.rotation - sets.rotation).max() <= 1e-10
    assert np.abs(both.rotation - sets.rotation).max() <= 1e-10
    assert np.linalg.norm(funcs.eigenvectors - spec.eigenvectors) <= 1e-8
    M = vertex_mass(surface.vertices, surface.corner_triangles)
    F = registration.indicator_functions(n, regions, M)
    G = registration.indicator_functions(n, [chi(r, 0.1) for r in regions], M)
    assert np.abs(F - G).max() <= 1e-12
    # a bool mask is a vertex set; a float index array stays an index array
    mask = np.zeros(n, dtype=bool)
    mask[regions[0]] = True
    idx = regions[0].astype(np.float64)
    assert np.array_equal(registration.indicator_functions(n, [mask, idx], M)[:, 1], F[:, 0])


@pytest.mark.parametrize("width", [0.15, 0.3])
def test_smooth_indicators_recover_cluster_mixing(icosphere, width):
    """Smooth correspondences (Gaussian bumps, as Indicator) recover random orthogonal
    mixings inside the icosphere's exact eigenvalue clusters (and sign flips)."""
    surface, spec = icosphere
    rng = np.random.default_rng(11)
    phi = spec.eigenvectors
    mixed = as_spectrum(spec.eigenvalues, mix(phi, spec.clusters, rng))
    bumps = smooth_bumps(surface, 40, width, seed=4)
    corr = [(registration.Indicator(b), registration.Indicator(b)) for b in bumps]
    for method in ("procrustes", "coupled"):
        reg = register(surface, spec, surface, mixed, corr, method=method, cache=False)
        assert np.linalg.norm(reg.eigenvectors - phi) <= 1e-8, method
        assert np.min(reg.correlation) > 1 - 1e-12
        assert np.min(np.abs(reg.correlation_before)) < 0.9


def test_indicator_errors(icosphere, cache_dir):
    surface, spec = icosphere
    n = surface.n_vertices
    ok = np.ones(n)
    Ind = registration.Indicator

    def run(obj, ex=ok):
        return register(surface, spec, surface, spec, [(np.arange(10), np.arange(10)), (obj, ex)],
                        cache=False)  # fmt: skip

    with pytest.raises(ValueError, match=rf"correspondence 1: object region \(indicator a.npy\): "
                       rf"{n - 1} values, but the mesh has {n} vertices"):  # fmt: skip
        run(Ind(ok[:-1], "a.npy"))
    bad = ok.copy()
    bad[7] = np.nan
    with pytest.raises(
        ValueError, match=r"example .*\(indicator b.txt\): value at vertex 7 is nan"
    ):
        run(Ind(ok), Ind(bad, "b.txt"))
    bad[7] = -0.25
    with pytest.raises(ValueError, match=r"negative value -0.25 at vertex 7 .* must be >= 0"):
        run(Ind(bad))
    with pytest.raises(ValueError, match="zero everywhere"):
        run(Ind(np.zeros(n), "zero.npy"))
    with pytest.raises(ValueError, match="values must be real numbers"):
        run(Ind(np.array(["a"] * n)))
    # the cache tells an indicator from the vertex set of its support
    a = register(surface, spec, surface, spec, [(Ind(ok), Ind(ok))], cache_dir=cache_dir)
    b = register(surface, spec, surface, spec, [(np.arange(n), np.arange(n))], cache_dir=cache_dir)
    assert a.key != b.key and not b.from_cache


def test_restrict_correspondences_to_local_regions():
    """Whole-mesh pairs restricted to a local region on each side, in submesh numbering;
    indicator values follow the submesh's vertices; pairs outside a region are dropped."""
    from fem_lb.shape_space import LocalRegion

    surface = from_meshio(bars.cuboid_bar(4.0, 1.0, 1.0, h=0.5), name="coarse bar")
    x = surface.vertices
    left = np.flatnonzero(x[:, 0] <= 2.0 + 1e-9)
    # the eigenpairs do not matter here, only the submesh numbering
    dummy = as_spectrum(np.ones(1), np.ones((left.size, 1)))
    region = LocalRegion(surface, left, 1, spectrum=dummy)
    inside = np.flatnonzero(x[:, 0] <= 1.0 + 1e-9)
    outside = np.flatnonzero(x[:, 0] >= 3.0 - 1e-9)
    smooth = np.exp(-x[:, 0])
    pairs = registration.restrict_correspondences(
        [(inside, inside), (outside, outside), (registration.Indicator(smooth, "s"), inside)],
        region, region,
    )  # fmt: skip
    assert len(pairs) == 2
    assert np.array_equal(region.vertex_map[pairs[0][0]], inside)
    assert isinstance(pairs[1][0], registration.Indicator)
    assert np.allclose(pairs[1][0].values, smooth[region.vertex_map])
    with pytest.raises(ValueError, match="no correspondence meets both"):
        registration.restrict_correspondences([(outside, outside)], region, region)
