"""Shape space (paper Sections 5.2, 5.3, 6, 7): projection, reconstruction, examples.

Eigenpairs come from :func:`fem_lb.spectra.eigenpairs` on ``COMM_WORLD`` (the SLEPc path,
distributed under ``mpiexec -n 2``; results are gathered at the vertices on every rank),
except for the full-basis exactness checks, which need all ``n - 1`` non-constant modes
and use a dense SciPy solve of the reference P1 matrices (:mod:`_lb_reference`).
"""

import numpy as np
import pytest
import scipy.linalg
from mpi4py import MPI

from fem_lb.geometry import MeshError, SurfaceMesh, from_arrays, from_meshio, vertex_mass
from fem_lb.interpolation import (
    align_to_examples,
    kabsch,
    rigid_weights,
    rotate_back,
    simplex_weights,
)
from fem_lb.meshes import bars, primitives
from fem_lb.shape_space import (
    Example,
    LocalRegion,
    MaskedRegion,
    ShapeBasis,
    example_matrix,
    region_submesh,
)
from fem_lb.spectra import as_spectrum, eigenpairs

from _lb_reference import cotan_laplacian

COMM = MPI.COMM_WORLD
LENGTH = 4.0
ROTATION = scipy.linalg.expm(np.array([[0, -0.3, 0.7], [0.3, 0, -1.1], [-0.7, 1.1, 0]]))


def twist_bend(x: np.ndarray, twist: float, bend: float) -> np.ndarray:
    """Twist by ``twist`` (radians over the length) about the axis, then bend the axis
    into a circular arc of total angle ``bend`` in the x-z plane (length preserved)."""
    px, py, pz = x.T
    th = twist * px / LENGTH
    y = np.cos(th) * py - np.sin(th) * pz
    z = np.sin(th) * py + np.cos(th) * pz
    if bend == 0:
        return np.column_stack([px, y, z])
    radius = LENGTH / bend
    phi = (px - LENGTH / 2) / radius
    return np.column_stack(
        [LENGTH / 2 + (radius - z) * np.sin(phi), y, radius - (radius - z) * np.cos(phi)]
    )


def dense_basis(surface: SurfaceMesh, lumped: bool = False) -> ShapeBasis:
    """All n - 1 non-constant eigenpairs (dense), as a ShapeBasis."""
    K, M = cotan_laplacian(surface.vertices, surface.corner_triangles)
    if lumped:
        M = vertex_mass(surface.vertices, surface.corner_triangles, lumped=True)
    lam, phi = scipy.linalg.eigh(K.toarray(), M.toarray())
    return ShapeBasis(surface, as_spectrum(lam[1:], phi[:, 1:], lumped=lumped))


def m_norm(basis: ShapeBasis, u: np.ndarray) -> float:
    return float(np.sqrt(np.einsum("ij,ij->", u, basis.mass @ u)))


@pytest.fixture(scope="module")
def bar():
    """Cuboid bar 4x1x1 with ~700 surface vertices (paper Table 1: 682) and 40 modes."""
    surface = from_meshio(bars.cuboid_bar(LENGTH, 1.0, 1.0, h=0.18), name="cuboid bar")
    return surface, eigenpairs(surface, 40)


@pytest.fixture(scope="module")
def tiny():
    return from_meshio(primitives.icosphere(subdivisions=1), name="icosphere(1)")


# ------------------------------------------------------------------ mass, exactness
def test_vertex_mass_matches_reference(bar):
    surface, _ = bar
    x, tri = surface.vertices, surface.corner_triangles
    M = vertex_mass(x, tri)
    _, M_ref = cotan_laplacian(x, tri)
    assert abs(M - M_ref).max() < 1e-15 * abs(M_ref).max()
    L = vertex_mass(x, tri, lumped=True)
    assert np.allclose(L.diagonal(), np.asarray(M.sum(axis=1)).ravel(), rtol=1e-13)
    assert np.isclose(L.sum(), surface.area(), rtol=1e-13)
    assert abs(L - np.diag(L.diagonal())).max() == 0


@pytest.mark.parametrize("lumped", [False, True])
def test_full_basis_reconstructs_exactly(tiny, lumped):
    """With all n - 1 non-constant modes, projection + reconstruction is the identity."""
    basis = dense_basis(tiny, lumped)
    assert basis.mass_kind == ("lumped" if lumped else "consistent")
    rng = np.random.default_rng(1)
    x = tiny.vertices + 0.1 * rng.standard_normal(tiny.vertices.shape)
    c = basis.coefficients(x)
    back = basis.reconstruct(c, basis.centroid(x))
    assert np.max(np.abs(back - x)) <= 1e-10 * np.max(np.abs(x))
    # Eq. (9) with e = c(x): x with its centroid moved to the rest configuration's
    e9 = basis.reconstruct_example(c)
    shift = basis.centroid(x) - basis.centroid()
    assert np.max(np.abs(e9 + shift - x)) <= 1e-10 * np.max(np.abs(x))
    assert (
        np.max(np.abs(basis.reconstruct_example(basis.rest_coefficients) - tiny.vertices)) < 1e-14
    )


def test_error_decreases_with_m(tiny):
    """The M-norm projection error never grows with m and vanishes with the full basis."""
    basis = dense_basis(tiny)
    x = tiny.vertices * np.array([1.0, 0.7, 1.3]) + 0.2 * tiny.vertices[:, [1]] ** 2
    errors = [m_norm(basis, basis.truncate(m).projection_error(x)) for m in range(1, basis.m + 1)]
    assert np.all(np.diff(errors) <= 1e-13 * errors[0])
    assert errors[-1] <= 1e-10 * errors[0] and errors[10] < 0.5 * errors[0]


# ------------------------------------------------------------------ invariances
@pytest.fixture(scope="module")
def small_bar():
    surface = from_meshio(bars.cuboid_bar(LENGTH, 1.0, 1.0, h=0.25), name="small bar")
    return surface, ShapeBasis(surface, eigenpairs(surface, 14))


@pytest.mark.parametrize("scale", [1e-2, 1e2])
def test_scale_invariance(small_bar, scale):
    """A scaled example (own eigenpairs) has the same coefficients, to <= 1e-8 relative."""
    surface, basis = small_bar
    scaled = from_arrays(surface.points * scale, surface.triangles, name=f"bar x{scale}")
    other = ShapeBasis(scaled, eigenpairs(scaled, 14))
    c, cs = basis.coefficients(), other.coefficients()
    assert np.linalg.norm(cs - c) <= 1e-8 * np.linalg.norm(c)
    # and deformed poses of the scaled mesh, reconstructed on the object (Eq. 9)
    y = twist_bend(surface.vertices, 0.8, 0.5)
    e = other.coefficients(y * scale + np.array([5.0, -1.0, 2.0]) * scale)
    assert np.linalg.norm(e - basis.coefficients(y)) <= 1e-8 * np.linalg.norm(e)
    u = basis.reconstruct_example(e) - surface.vertices
    u_ref = basis.reconstruct_example(basis.coefficients(y)) - surface.vertices
    assert np.max(np.abs(u - u_ref)) <= 1e-8 * np.max(np.abs(u_ref))


def test_translation_and_rotation(small_bar):
    """c(x + t) = c(x) (the constant mode is excluded); c(x Q) = c(x) Q."""
    surface, basis = small_bar
    x = twist_bend(surface.vertices, 1.0, 0.7)
    c = basis.coefficients(x)
    for t in ([1e3, -2e3, 5e2], [0.3, 0.1, -0.2]):
        assert np.max(np.abs(basis.coefficients(x + np.array(t)) - c)) <= 1e-12 * np.max(
            np.abs(c)
        ) * (1 + np.linalg.norm(t))
    assert np.max(np.abs(basis.coefficients(x @ ROTATION) - c @ ROTATION)) < 1e-12 * np.abs(c).max()
    # without the centring the leak is lambda_i <1, f_i>_s t: round-off for SLEPc's vectors
    leak = np.abs(basis.ones_mass @ basis.eigenvectors).max()
    assert leak < 1e-12


# ------------------------------------------------------------------ Fig. 14
def test_fig14_twist_bend_reconstruction(bar):
    r"""Coupled twist + bend of the 4x1x1 bar, reconstructed with m modes (Eq. 9).

    Error: the reconstructed displacement minus the exact one, translation removed (the
    constant mode is excluded, so both are compared with their M-mean subtracted),
    relative to the maximal displacement (max over vertices) and in the M-norm. This is
    the truncated reconstruction only, not the paper's Fig. 14 quantity (the simulated bar,
    ``tests/test_fig14.py``). The study behind the bounds (other bars, poses, meshes and
    the measured errors) is in ``docs/design/shape_space.md``, "Fig. 14".
    """
    surface, spec = bar
    basis = ShapeBasis(surface, spec)
    x = surface.vertices
    y = twist_bend(x, np.pi / 2, np.pi / 2)
    w = basis.ones_mass / basis.area
    u = (y - x) - w @ (y - x)
    umax = float(np.linalg.norm(u, axis=1).max())
    rows = []
    for m in (2, 4, 6, 8, 10, 12, 14, 20, 30, 40):
        b = basis.truncate(m)
        d = b.reconstruct_example(b.coefficients(y)) - x
        err = (d - w @ d) - u
        rows.append((m, np.linalg.norm(err, axis=1).max() / umax, m_norm(b, err) / m_norm(b, u)))
    table = "\n".join(f"m={m:2d}  max {e:.3f}  M-norm {r:.3f}" for m, e, r in rows)
    if COMM.rank == 0:
        print(f"\nFig. 14 reconstruction (max displacement {umax:.3f}):\n{table}")
    l2 = np.array([r for _, _, r in rows])
    mx = dict((m, e) for m, e, _ in rows)
    assert np.all(np.diff(l2) <= 1e-12), table  # nested M-orthogonal projections
    assert l2[-1] < 0.5 * l2[0], table
    assert mx[2] > 0.6, table  # two modes fail to capture the twist
    assert mx[14] < 0.27 and l2[6] < 0.15, table  # measured 0.244 / 0.137, not 5 %
    assert mx[40] < 0.16 and l2[-1] < 0.07, table


# ------------------------------------------------------------------ examples
def test_absolute_and_relative_examples(small_bar):
    surface, basis = small_bar
    x = surface.vertices
    y = twist_bend(x, 1.2, 0.6)
    c_y = basis.coefficients(y)
    # an example mesh that is the object scaled and moved, with its own eigenpairs
    a, t = 30.0, np.array([10.0, 0.0, -4.0])
    ex_mesh = from_arrays(surface.points * a + t, surface.triangles, name="big bar")
    ex = ShapeBasis(ex_mesh, eigenpairs(ex_mesh, 16))
    absolute = Example(ex, positions=y * a + t, name="abs")
    assert np.linalg.norm(absolute.coefficients(basis) - c_y) < 1e-8 * np.linalg.norm(c_y)
    # relative: (rest, deformed) pair of a bent example -> c_rest + e_def - e_rest
    rest_pose = twist_bend(x, 0.0, 1.0) * a + t
    def_pose = twist_bend(x, 1.2, 1.0) * a + t
    rel = Example(ex, positions=def_pose, rest=rest_pose, name="rel")
    expected = (
        basis.rest_coefficients
        + basis.coefficients(twist_bend(x, 1.2, 1.0))
        - basis.coefficients(twist_bend(x, 0.0, 1.0))
    )
    assert rel.relative and not absolute.relative
    assert np.linalg.norm(rel.coefficients(basis) - expected) < 1e-8 * np.linalg.norm(expected)
    # a relative example on the object itself, from its rest pose, is absolute
    same = Example(basis, positions=y, rest=x)
    assert np.allclose(same.coefficients(basis), c_y, rtol=0, atol=1e-12 * np.abs(c_y).max())
    E = example_matrix(basis, [absolute, rel, c_y])
    assert E.shape == (3, basis.m, 3)


# ------------------------------------------------------------------ rigid invariance
def test_kabsch():
    rng = np.random.default_rng(3)
    c = rng.standard_normal((14, 3))
    R = kabsch(c, c @ ROTATION)
    assert np.allclose(R, ROTATION, atol=1e-13) and np.isclose(np.linalg.det(R), 1.0)
    # the best orthogonal map is a reflection: Kabsch still returns a rotation
    reflect = np.diag([1.0, 1.0, -1.0])
    R = kabsch(c, c @ reflect)
    assert np.isclose(np.linalg.det(R), 1.0) and np.allclose(R.T @ R, np.eye(3), atol=1e-14)
    rots, aligned, res = align_to_examples(c, np.stack([c @ ROTATION, c]))
    assert np.allclose(res, 0, atol=1e-12) and np.allclose(aligned[0], c @ ROTATION)


def test_rigidly_rotated_configuration_gives_same_weights(small_bar):
    """c(x Q) = c(x) Q: after alignment, the same weights and the rotated target."""
    surface, basis = small_bar
    x = surface.vertices
    examples = example_matrix(
        basis,
        [basis.coefficients(twist_bend(x, tw, be)) for tw, be in
         [(0.0, 0.0), (1.5, 0.0), (0.0, 1.2), (-1.0, 0.8), (1.0, -1.0)]],
    )  # fmt: skip
    current = twist_bend(x, 0.6, 0.4)
    rotated = current @ ROTATION.T + np.array([3.0, 1.0, -2.0])  # a rigid motion
    c, c_rot = basis.coefficients(current), basis.coefficients(rotated)
    assert np.allclose(c_rot, c @ ROTATION.T, atol=1e-12 * np.abs(c).max())
    ref = rigid_weights(c, examples)
    got = rigid_weights(c_rot, examples)
    assert np.max(np.abs(got.weights - ref.weights)) < 1e-10
    assert np.allclose(got.rotation, ROTATION @ ref.rotation, atol=1e-10)
    assert np.allclose(got.aligned, ref.aligned, atol=1e-10 * np.abs(c).max())
    assert np.allclose(ref.weights, simplex_weights(examples, ref.aligned), atol=1e-12)
    # the target (here the linear blend; TargetSolver would be used alike) rotates back
    target = np.tensordot(ref.weights, examples, axes=1)
    t_ref, t_rot = ref.rotate_back(target), got.rotate_back(target)
    assert np.allclose(t_rot, t_ref @ ROTATION.T, atol=1e-10 * np.abs(target).max())
    assert np.allclose(rotate_back(target, got.rotation), t_rot)
    # without alignment the rotated configuration gets other weights
    assert np.max(np.abs(simplex_weights(examples, c_rot) - ref.weights)) > 1e-2


# ------------------------------------------------------------------ local examples
def test_masked_regions(small_bar, tiny):
    surface, basis = small_bar
    x = surface.vertices
    left = x[:, 0] < 2.0
    r1 = MaskedRegion(basis, np.flatnonzero(left), center=False, name="left")
    r2 = MaskedRegion(basis, ~left, center=False, name="right")
    y = twist_bend(x, 1.0, 0.5)
    # linearity: the two regions' raw coefficients add up to the global ones
    assert np.allclose(r1.coefficients(y) + r2.coefficients(y), basis.coefficients(y), atol=1e-12)
    # separate coefficients; each region's displacement vanishes outside it
    assert np.linalg.norm(r1.coefficients(y) - r2.coefficients(y)) > 0.1
    d = r1.displacement(r1.coefficients(y) - r1.rest_coefficients)
    assert np.all(d[~left] == 0) and np.abs(d[left]).max() > 0.05
    # a deformation of the right half only does not change the left region's coefficients
    y_right = np.where(left[:, None], x, y)
    assert np.allclose(r1.coefficients(y_right), r1.rest_coefficients, atol=1e-13)
    # centred regions are translation invariant, raw ones are not
    c1 = MaskedRegion(basis, left)
    t = np.array([2.0, -1.0, 3.0])
    assert np.allclose(c1.coefficients(y + t), c1.coefficients(y), atol=1e-12)
    assert np.abs(r1.coefficients(y + t) - r1.coefficients(y)).max() > 1e-2
    # full basis: the masked geometry is reconstructed exactly
    full = dense_basis(tiny)
    top = tiny.vertices[:, 2] > 0.2
    reg = MaskedRegion(full, top, center=False)
    masked = np.where(top[:, None], tiny.vertices, 0.0)
    back = full.reconstruct(reg.coefficients(), full.centroid(masked))
    assert np.max(np.abs(back - masked)) < 1e-10
    assert np.max(np.abs(reg.reconstruct_example(reg.rest_coefficients) - tiny.vertices)) < 1e-14


def test_local_region_submesh(bar):
    """Local-support eigenfunctions on the left half's submesh (collective eigen-solve)."""
    surface, _ = bar
    x = surface.vertices
    left = np.flatnonzero(x[:, 0] < 2.0)
    sub, vmap = region_submesh(surface, left)
    assert np.array_equal(np.sort(vmap), left) and np.allclose(sub.vertices, x[vmap])
    assert sub.n_vertices == left.size and sub.corner_triangles.shape[0] > 0
    region = LocalRegion(surface, left, 30, name="left half")
    assert region.basis.n_vertices == left.size
    # deform the left half only (twist about the axis growing towards x = 0)
    y = x.copy()
    th = 0.8 * (2.0 - x[left, 0]) / 2.0
    y[left, 1] = np.cos(th) * x[left, 1] - np.sin(th) * x[left, 2]
    y[left, 2] = np.sin(th) * x[left, 1] + np.cos(th) * x[left, 2]
    e = region.coefficients(y)
    # what happens outside the region does not matter
    assert np.allclose(region.coefficients(np.where(np.isin(np.arange(len(x)), left)[:, None],
                                                    y, 2 * x)), e, atol=1e-13)  # fmt: skip
    d = region.displacement(e - region.rest_coefficients)
    outside = np.setdiff1d(np.arange(len(x)), left)
    assert np.all(d[outside] == 0)
    u = y - x
    errs = []
    for m in (4, 10, 30):
        r = region.with_spectrum(as_spectrum(region.spectrum.eigenvalues[:m],
                                             region.spectrum.eigenvectors[:, :m]))  # fmt: skip
        rec = r.reconstruct_example(r.coefficients(y)) - x
        err = (rec - u)[left]
        errs.append(np.linalg.norm(err - err.mean(0), axis=1).max())
    assert errs[0] > errs[1] > errs[2], errs
    assert np.array_equal(region.to_submesh(left[:5]), np.searchsorted(vmap, left[:5]))


# ------------------------------------------------------------------ bad input
def test_bad_input(small_bar):
    surface, basis = small_bar
    spec = basis.spectrum
    with pytest.raises(ValueError, match="m = 15 modes requested.*only 14"):
        ShapeBasis(surface, spec, 15)
    with pytest.raises(ValueError, match="positive integer"):
        ShapeBasis(surface, spec, 0)
    with pytest.raises(MeshError, match="do not match"):
        ShapeBasis(surface, as_spectrum(spec.eigenvalues, spec.eigenvectors[:-1]))
    bad = surface.vertices.copy()
    bad[7, 1] = np.nan
    with pytest.raises(MeshError, match="example 'nan'.*vertex 7 has a non-finite"):
        Example(basis, positions=bad, name="nan").coefficients(basis)
    with pytest.raises(MeshError, match="rest positions: vertex 7"):
        Example(basis, positions=surface.vertices, rest=bad).coefficients(basis)
    with pytest.raises(MeshError, match=r"shape \(\d+, 3\)"):
        basis.coefficients(surface.vertices[:-1])
    with pytest.raises(ValueError, match="no examples"):
        example_matrix(basis, [])
    with pytest.raises(ValueError, match="no examples"):
        rigid_weights(basis.rest_coefficients, np.zeros((0, basis.m, 3)))
    with pytest.raises(ValueError, match="its basis has 4 modes"):
        Example(basis.truncate(4)).coefficients(basis)
    with pytest.raises(ValueError, match="is empty"):
        MaskedRegion(basis, [])
    with pytest.raises(ValueError, match=f"names vertex {surface.n_vertices}"):
        MaskedRegion(basis, [0, surface.n_vertices])
    with pytest.raises(MeshError, match="no triangle has all three vertices"):
        region_submesh(surface, [0])
    with pytest.raises(ValueError, match="shape"):
        basis.reconstruct_example(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="mass must be"):
        ShapeBasis(surface, spec, mass="diagonal")


# ------------------------------------------------------------------ degree 2, 3 (issue 9.6)
def _eq9_error(surface, spec, m, y):
    """(max, M-norm) relative error of Eq. (9) on the object's own basis, translation out."""
    basis = ShapeBasis(surface, spec).truncate(m)
    x = surface.vertices
    w = basis.ones_mass / basis.area
    u = (y - x) - w @ (y - x)
    d = basis.reconstruct_example(basis.coefficients(y)) - x
    err = (d - w @ d) - u
    return np.linalg.norm(err, axis=1).max() / np.linalg.norm(u, axis=1).max(), m_norm(
        basis, err
    ) / m_norm(basis, u)


def _cluster_alignment(lam: np.ndarray, f: np.ndarray, g: np.ndarray, rel: float = 1e-5):
    """Block-diagonal orthogonal ``R`` with ``f @ R`` closest to ``g``: one block per cluster of
    eigenvalues within ``rel`` of each other (the polar factor of ``f_C^T g_C``)."""
    rot = np.zeros((len(lam), len(lam)))
    start = 0
    for j in range(1, len(lam) + 1):
        if j == len(lam) or abs(lam[j] - lam[j - 1]) > rel * abs(lam[j]):
            c = slice(start, j)
            u, _, vt = np.linalg.svd(f[:, c].T @ g[:, c])
            rot[c, c] = u @ vt
            start = j
    return rot


def test_cluster_alignment_undoes_a_rotation_within_a_pair():
    """The test helper: a pair rotated by 30 degrees and a flipped single are restored."""
    rng = np.random.default_rng(1)
    g = np.linalg.qr(rng.standard_normal((40, 3)))[0]
    t = np.radians(30.0)
    r = np.array([[np.cos(t), -np.sin(t), 0.0], [np.sin(t), np.cos(t), 0.0], [0.0, 0.0, -1.0]])
    f = g @ r
    rot = _cluster_alignment(np.array([1.0, 1.0 + 1e-9, 2.0]), f, g)
    assert np.abs(f @ rot - g).max() <= 1e-12
    rot = _cluster_alignment(np.array([1.0, 1.5, 2.0]), f, g)  # no pair: signs only
    assert np.abs(f @ rot - g).max() > 0.1


def test_higher_degree_projection_is_consistent():
    """P2/P3 eigenfunctions enter through their P1 loads (int f phi_v): orthogonal to the
    constants to round-off (the corner values with a P1 mass leak O(h^2)), and scale
    invariant as P1."""
    import dataclasses

    surface = from_meshio(bars.cuboid_bar(LENGTH, 1.0, 1.0, h=0.35), name="bar")
    for degree in (2, 3):
        spec = eigenpairs(surface, 8, degree=degree)
        assert spec.loads.shape == (surface.n_vertices, 8)
        basis = ShapeBasis(surface, spec)
        corners = ShapeBasis(surface, dataclasses.replace(spec, loads=None))
        assert np.abs(spec.loads.sum(axis=0)).max() <= 1e-10
        assert np.abs(corners.ones_mass @ corners.eigenvectors).max() >= 1e-5
        x = twist_bend(surface.vertices, 0.8, 0.5)
        c = basis.coefficients(x)
        assert np.abs(basis.coefficients(x + 3.0) - c).max() <= 1e-12 * np.abs(c).max()
        big = from_arrays(surface.points * 2.0, surface.triangles, name="bar x2")
        s_big = eigenpairs(big, 8, degree=degree)
        # the square bar's eigenvalues come in pairs: within a pair the solver's basis is
        # arbitrary (it differs between runs and rank counts), so the scaled basis is aligned
        # to the first by an orthogonal map per cluster (Procrustes), a sign for a single one
        rot = _cluster_alignment(s_big.eigenvalues * 4.0, s_big.eigenvectors, spec.eigenvectors)
        s_big = dataclasses.replace(
            s_big, eigenvectors=s_big.eigenvectors @ rot, loads=s_big.loads @ rot
        )
        assert (
            np.abs(ShapeBasis(big, s_big).coefficients(2.0 * x) - c).max() <= 1e-8 * np.abs(c).max()
        )


def test_higher_degree_eq9_error_against_p1():
    """Eq. (9) at equal m (twist 90 + bend 90, m = 14): P2 gives P1's M-norm error (the
    truncation dominates, 0.137) and is mesh independent (max error 0.250 at h = 0.3 and
    0.18, where P1 moves 0.236 -> 0.244); the consistent projection beats the corner values
    with a P1 mass. Numbers: docs/design/shape_space.md."""
    import dataclasses

    rows = {}
    for h in (0.3, 0.18):
        surface = from_meshio(bars.cuboid_bar(LENGTH, 1.0, 1.0, h=h), name=f"bar h={h}")
        y = twist_bend(surface.vertices, np.pi / 2, np.pi / 2)
        for degree in (1, 2):
            spec = eigenpairs(surface, 14, degree=degree)
            rows[h, degree] = _eq9_error(surface, spec, 14, y)
            if degree == 2:
                rows[h, "corners"] = _eq9_error(
                    surface, dataclasses.replace(spec, loads=None), 14, y
                )
    table = "\n".join(
        f"h={k[0]} P{k[1]}: max {v[0]:.4f}  M-norm {v[1]:.4f}" for k, v in rows.items()
    )
    if COMM.rank == 0:
        print(f"\nEq. 9 at m = 14:\n{table}")
    for h in (0.3, 0.18):
        assert abs(rows[h, 2][1] - rows[h, 1][1]) <= 0.01, table
        assert rows[h, 2][0] < rows[h, "corners"][0], table
    p1_moves = abs(rows[0.3, 1][0] - rows[0.18, 1][0])
    assert abs(rows[0.3, 2][0] - rows[0.18, 2][0]) <= 0.5 * p1_moves, table


def test_degree_key_refusals():
    """[shape_space] degree: 1, 2, 3; lumped needs 1 or 3; [[regions]] need 1."""
    import tomllib
    from pathlib import Path

    from fem_lb.scene import SceneError, parse_scene
    from fem_lb.simulation import check_scene

    base = (
        '[object]\ngenerator = "cuboid_bar"\nparams = { h = 0.5 }\n[shape_space]\nm = 6\n'
        '[[examples]]\ngenerator = "cuboid_bar"\nparams = { h = 0.45 }\n'
    )

    def parse(extra: str):
        text = base.replace("m = 6\n", "m = 6\n" + extra)
        return parse_scene(tomllib.loads(text), Path("deg.toml"))

    assert parse("degree = 3\n").shape_space.degree == 3
    with pytest.raises(SceneError, match=r"deg.toml: \[shape_space\] degree must be 1, 2 or 3"):
        parse("degree = 4\n")
    with pytest.raises(SceneError, match="lumped = true needs degree 1 or 3"):
        parse("degree = 2\nlumped = true\n")
    import dataclasses

    regions = dataclasses.replace(parse("degree = 2\n"), regions=[object()])
    with pytest.raises(ValueError, match=r"\[\[regions\]\] .* need \[shape_space\] degree = 1"):
        check_scene(regions)
