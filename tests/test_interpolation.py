"""Tests of :mod:`fem_lb.interpolation` (the per-time-step example interpolation).

The object is a small ``4 x 1 x 1`` cuboid bar (``h = 0.25``, 386 vertices) with 14
eigenfunctions from :func:`fem_lb.spectra.eigenpairs` (collective on ``COMM_WORLD``, so the
file also runs under ``mpiexec -n 2``: every rank then solves the same small problems).
Examples are analytic poses of the object's own mesh projected on its basis.
"""

from __future__ import annotations

import numpy as np
import pytest
from mpi4py import MPI

from fem_lb.geometry import MeshError, from_meshio
from fem_lb.interpolation import (
    DEFAULT_SET,
    ExampleInterpolator,
    InterpResult,
    RegionalInterpolator,
    RegionalResult,
    rigid_weights,
)
from fem_lb.meshes import bars
from fem_lb.shape_space import (
    Example,
    LocalRegion,
    MaskedBasis,
    MaskedRegion,
    RegionExample,
    ShapeBasis,
)
from fem_lb.simulation import bar_regions, twist_angle
from fem_lb.spectra import eigenpairs

LENGTH = 4.0
COMM = MPI.COMM_WORLD


def rotation(axis, angle: float) -> np.ndarray:
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * (k @ k)


def pose(x: np.ndarray, twist: float = 0.0, bend: float = 0.0) -> np.ndarray:
    """Twist about the axis (linear in x), then a circular bend of total angle ``bend``."""
    s, y, z = x[:, 0], x[:, 1], x[:, 2]
    a = twist * s / LENGTH
    y, z = y * np.cos(a) - z * np.sin(a), y * np.sin(a) + z * np.cos(a)
    if bend == 0.0:
        return np.stack([s, y, z], axis=1)
    rho = LENGTH / bend
    u = s - LENGTH / 2
    return np.stack([(rho - z) * np.sin(u / rho), y, rho - (rho - z) * np.cos(u / rho)], axis=1)


POSES = [(np.pi / 2, 0.0), (0.0, np.pi / 3), (-np.pi / 3, -np.pi / 4)]
Q = rotation([0.3, -1.0, 0.6], 1.1)
SHIFT = np.array([2.0, -1.0, 0.5])


@pytest.fixture(scope="module")
def basis():
    surface = from_meshio(bars.cuboid_bar(LENGTH, 1.0, 1.0, h=0.25), name="small bar")
    return ShapeBasis(surface, eigenpairs(surface, 14))


@pytest.fixture(scope="module")
def examples(basis):
    return np.stack([basis.coefficients(pose(basis.x_rest, *p)) for p in POSES])


def current(basis, u: float) -> np.ndarray:
    """A configuration off the example manifold: pose parameters between the examples."""
    (t0, b0), (t1, b1) = POSES[0], POSES[1]
    return pose(basis.x_rest, (1 - u) * t0 + u * t1, (1 - u) * b0 + u * b1)


def rel(a, b) -> float:
    return float(np.linalg.norm(np.asarray(a) - np.asarray(b)) / max(np.linalg.norm(b), 1e-300))


# ------------------------------------------------------------------ fixed point
@pytest.mark.parametrize("rotation_invariant", [True, False])
def test_fixed_point(basis, examples, rotation_invariant):
    """x = reconstruction of example k: w = delta_k, t = e_k, (almost) no displacement."""
    interp = ExampleInterpolator(basis, examples, rotation_invariant=rotation_invariant)
    scale = float(np.abs(basis.x_rest).max())
    for k, e in enumerate(examples):
        interp.reset()
        x = basis.reconstruct_example(e)
        res = interp.step(x)
        assert isinstance(res, InterpResult)
        assert np.max(np.abs(res.weights - np.eye(len(examples))[k])) <= 1e-8
        assert rel(res.target_coefficients, e) <= 1e-8
        assert np.abs(res.displacement).max() <= 1e-8 * scale
        # the displacement is the reconstruction of t - c: x(t) - x_current
        assert np.allclose(
            res.displacement, basis.reconstruct_example(res.t) - x, rtol=0, atol=1e-10 * scale
        )
        assert res.converged and res.iterations <= 1
        assert res.energy < 1e-12
        if rotation_invariant:
            assert np.allclose(res.rotation, np.eye(3), atol=1e-8)


def test_fixed_point_rotated(basis, examples):
    """A rigidly moved example: same weights, the rotated example as target, no displacement."""
    interp = ExampleInterpolator(basis, examples)
    for k, e in enumerate(examples):
        interp.reset()
        res = interp.step(basis.reconstruct_example(e) @ Q.T + SHIFT)
        assert np.max(np.abs(res.weights - np.eye(len(examples))[k])) <= 1e-8
        assert rel(res.t, e @ Q.T) <= 1e-8
        assert np.allclose(res.rotation, Q, atol=1e-8)
        assert np.abs(res.displacement).max() <= 1e-8 * LENGTH


# ------------------------------------------------------------------ rotation invariance
def test_rotated_configuration(basis, examples):
    """Rotated current configuration: same weights, rotated target and displacement."""
    x = current(basis, 0.4)
    a = ExampleInterpolator(basis, examples).step(x)
    b = ExampleInterpolator(basis, examples).step(x @ Q.T + SHIFT)
    assert a.iterations >= 2 and 0.05 < a.weights.max() < 0.95  # a real blend
    assert np.max(np.abs(b.weights - a.weights)) <= 1e-8
    assert rel(b.t, a.t @ Q.T) <= 1e-8
    assert (
        np.abs(b.displacement - a.displacement @ Q.T).max() <= 1e-8 * np.abs(a.displacement).max()
    )
    assert np.allclose(b.rotation, Q @ a.rotation, atol=1e-8)
    assert b.iterations == a.iterations
    assert b.energy == pytest.approx(a.energy, rel=1e-8)
    # without alignment the rotated configuration gets other weights
    plain = ExampleInterpolator(basis, examples, rotation_invariant=False)
    assert np.max(np.abs(plain.step(x @ Q.T).weights - a.weights)) > 1e-2


def test_rotated_trajectory_warm(basis, examples):
    """Warm starts (weights, rotation, target, curvature) are equivariant too."""
    a = ExampleInterpolator(basis, examples)
    b = ExampleInterpolator(basis, examples)
    for i, u in enumerate(np.linspace(0.0, 1.0, 6)):
        move = rotation([1.0, 0.2, -0.4], 0.05 * i)  # the bar also turns along the way
        x = current(basis, u) @ move.T
        ra, rb = a.step(x), b.step(x @ Q.T + SHIFT)
        assert np.max(np.abs(rb.weights - ra.weights)) <= 1e-8
        assert rel(rb.t, ra.t @ Q.T) <= 1e-8
        scale = max(np.abs(ra.displacement).max(), 1e-3)
        assert np.abs(rb.displacement - ra.displacement @ Q.T).max() <= 1e-8 * scale
        assert ra.warm_started == (i > 0)


def test_alignment_matches_rigid_weights(basis, examples):
    """The Newton alignment finds the minimum of the alternation of shape_space."""
    for u in (0.2, 0.7):
        x = current(basis, u) @ Q.T
        res = ExampleInterpolator(basis, examples).step(x)
        ref = rigid_weights(basis.coefficients(x), examples)
        assert np.max(np.abs(res.weights - ref.weights)) <= 1e-6
        assert np.allclose(res.rotation, ref.rotation, atol=1e-5)


# ------------------------------------------------------------------ linear mode
def test_linear_mode(basis, examples):
    x = current(basis, 0.5) @ Q.T
    lin = ExampleInterpolator(basis, examples, linear=True).step(x)
    blend = np.tensordot(lin.weights, examples, axes=1)
    assert rel(lin.t, blend @ lin.rotation.T) <= 1e-12
    assert lin.iterations == 0 and np.isnan(lin.energy) and lin.converged
    assert np.allclose(lin.displacement, basis.displacement(lin.t - lin.coefficients))
    plain = ExampleInterpolator(basis, examples, linear=True, rotation_invariant=False)
    res = plain.step(current(basis, 0.5))
    assert rel(res.t, np.tensordot(res.weights, examples, axes=1)) <= 1e-14
    # the energy-based target has a lower energy than the linear blend (same weights)
    ours = ExampleInterpolator(basis, examples)
    full = ours.step(x)
    assert np.max(np.abs(full.weights - lin.weights)) <= 1e-12
    solver = ours.solver()
    assert full.energy < solver.energy(blend, lin.weights)
    assert full.energy == pytest.approx(
        solver.energy(full.t @ full.rotation, full.weights), rel=1e-9
    )


# ------------------------------------------------------------------ example sets
def test_set_switching(basis, examples):
    twists = np.stack(
        [basis.coefficients(pose(basis.x_rest, tw, 0.0)) for tw in (np.pi / 2, -np.pi / 2)]
    )
    sets = {"mixed": examples, "twists": twists}
    interp = ExampleInterpolator(basis, sets)
    assert interp.set_names == ["mixed", "twists"] and interp.current_set == "mixed"
    solvers = {n: interp.solver(n) for n in sets}
    x = [current(basis, u) for u in (0.2, 0.3, 0.4, 0.5)]
    r0 = interp.step(x[0])
    interp.step(x[1])
    interp.use_set("twists")  # precomputed: nothing is rebuilt
    assert all(interp.solver(n) is solvers[n] for n in sets)
    r2 = interp.step(x[2])
    assert r2.example_set == "twists" and r2.weights.shape == (2,) and not r2.warm_started
    fresh = ExampleInterpolator(basis, twists).step(x[2])
    assert np.max(np.abs(r2.weights - fresh.weights)) <= 1e-12
    assert rel(r2.t, fresh.t) <= 1e-12
    interp.use_set("mixed")
    r3 = interp.step(x[3])
    fresh = ExampleInterpolator(basis, examples).step(x[3])
    assert r3.example_set == "mixed" and rel(r3.t, fresh.t) <= 1e-12
    assert r0.example_set == "mixed" and r0.weights.shape == (3,)
    with pytest.raises(KeyError, match="unknown example set"):
        interp.use_set("nope")
    single = ExampleInterpolator(basis, examples)
    assert single.set_names == [DEFAULT_SET]


def test_example_objects(basis, examples):
    """Examples given as Example objects (and (m, 3) matrices) give the same matrix."""
    objs = [Example(basis, positions=pose(basis.x_rest, *p)) for p in POSES[:2]]
    interp = ExampleInterpolator(basis, objs + [examples[2]])
    assert np.allclose(interp.examples, examples, rtol=0, atol=1e-13)


# ------------------------------------------------------------------ warm start
@pytest.mark.parametrize("quasi_newton", [True, False])
def test_warm_start_same_as_cold(basis, examples, quasi_newton):
    """Warm-started steps give the cold answer, to the solver tolerance."""
    kw = {"quasi_newton": quasi_newton, "tol": 1e-11, "max_iter": 200}
    warm = ExampleInterpolator(basis, examples, **kw)
    cold = ExampleInterpolator(basis, examples, warm_start=False, **kw)
    move = rotation([0.0, 1.0, 0.3], 0.4)
    for i, u in enumerate(np.linspace(0.1, 0.9, 5)):
        x = current(basis, u) @ rotation([0.0, 1.0, 0.3], 0.1 * i).T
        a, b = warm.step(x), cold.step(x)
        assert np.max(np.abs(a.weights - b.weights)) <= 1e-10
        assert np.allclose(a.rotation, b.rotation, atol=1e-10)
        assert rel(a.t, b.t) <= 1e-6
        assert a.energy == pytest.approx(b.energy, rel=1e-10)
        assert a.converged and b.converged
    del move
    # at the default tolerance the difference stays at the solver's accuracy
    warm = ExampleInterpolator(basis, examples, quasi_newton=quasi_newton)
    ref = ExampleInterpolator(basis, examples, warm_start=False, **kw)
    for u in np.linspace(0.1, 0.9, 5):
        x = current(basis, u)
        a, b = warm.step(x), ref.step(x)
        assert np.linalg.norm(a.t - b.t) <= 1e-2 * np.linalg.norm(b.t - basis.rest_coefficients)
        assert a.energy == pytest.approx(b.energy, rel=1e-4)


def test_quasi_newton_and_candidates(basis, examples):
    """TargetSolver: the quasi-Newton solve reaches the Gauss-Newton minimum; of several
    starts the lower-energy one is used; a given J^T J skips its evaluation."""
    solver = ExampleInterpolator(basis, examples).solver()
    w = np.array([0.3, 0.5, 0.2])
    lin = np.tensordot(w, examples, axes=1)
    tol, max_iter = solver.tol, solver.max_iter
    try:
        solver.tol, solver.max_iter = 1e-12, 300
        gn = solver.solve(w, lin)
        m3 = 3 * basis.m
        qn = solver.solve(w, lin, curvature=np.zeros((m3, m3)))
        assert gn.curvature is None and qn.curvature.shape == (m3, m3)
        assert rel(qn.t, gn.t) <= 1e-5 and qn.energy == pytest.approx(gn.energy, rel=1e-10)
        again = solver.solve(w, lin, curvature=qn.curvature, gauss_newton=qn.gauss_newton)
        assert rel(again.t, gn.t) <= 1e-5
        far = basis.rest_coefficients
        both = solver.solve(w, np.stack([far, gn.t]))
        assert both.iterations <= 1 and rel(both.t, gn.t) <= 1e-5  # started at gn.t
        with pytest.raises(ValueError):
            solver.solve(w, lin[:5])
    finally:
        solver.tol, solver.max_iter = tol, max_iter


def test_blend_is_a_start_candidate(basis, examples):
    """One example: the minimiser of E(x(t), x(e)) is t = e, which the linear blend (a start
    candidate of every solve) reaches with no iteration from any configuration, warm or
    cold; without it the solve iterates from cR. Several examples: never above the blend."""
    x_far = pose(basis.x_rest, -np.pi / 2, -np.pi / 3) @ Q.T + SHIFT
    one = ExampleInterpolator(basis, examples[:1])
    for warm in (False, True):
        one.warm_start = warm
        res = one.step(x_far)
        assert res.iterations == 0 and res.converged
        assert res.energy <= 1e-10  # round-off of |r|^2 + const
        np.testing.assert_allclose(res.t @ res.rotation, examples[0], atol=1e-12)
    plain = ExampleInterpolator(basis, examples[:1], warm_start=False)
    plain.blend_start = False
    res = plain.step(x_far)
    assert res.iterations > 0 and res.energy > 0.0
    both = ExampleInterpolator(basis, examples, warm_start=False)
    res = both.step(current(basis, 0.5) @ Q.T + SHIFT)
    assert np.count_nonzero(res.weights) > 1
    lin = np.tensordot(res.weights, examples, axes=1)
    assert res.energy < both.solver().energy(lin, res.weights)


# ------------------------------------------------------------------ input validation
def test_bad_input(basis, examples):
    interp = ExampleInterpolator(basis, examples)
    with pytest.raises(MeshError):
        interp.step(basis.x_rest[:-1])
    bad = basis.x_rest.copy()
    bad[3, 1] = np.nan
    with pytest.raises(MeshError):
        interp.step(bad)
    with pytest.raises(ValueError):
        ExampleInterpolator(basis, examples[:, :5])
    with pytest.raises(ValueError):
        ExampleInterpolator(basis, {})
    with pytest.raises(ValueError):
        ExampleInterpolator(basis, [])


# ------------------------------------------------------------------ local regions (Sec. 7)
@pytest.fixture(scope="module")
def halves(basis):
    """Two disjoint local regions (x <= 1.5, x >= 2.5) with a gap in between, and one
    overlapping the right one (1.5 <= x <= 3)."""
    x = basis.x_rest
    left = LocalRegion(basis.surface, np.flatnonzero(x[:, 0] <= 1.5 + 1e-9), 14, name="left")
    right = LocalRegion(basis.surface, np.flatnonzero(x[:, 0] >= 2.5 - 1e-9), 14, name="right")
    mid = np.flatnonzero((x[:, 0] >= 1.5 - 1e-9) & (x[:, 0] <= 3.0 + 1e-9))
    middle = LocalRegion(basis.surface, mid, 14, name="middle")
    return left, right, middle


def region_poses(basis):
    x = basis.x_rest
    return [pose(x, *p) for p in POSES]


def two_region_pose(x: np.ndarray, *parts) -> np.ndarray:
    """``x`` with each ``(region, pose)`` of ``parts`` taking that pose on its vertices."""
    y = x.copy()
    for region, p in parts:
        y[region.vertex_map] = p[region.vertex_map]
    return y


def test_regional_fixed_point_per_region(basis, halves):
    """The current region = example k restricted to it: that region's weight is delta_k, its
    displacement zero; another region's example j at the same time: delta_j there."""
    left, right, _ = halves
    poses = region_poses(basis)
    x = basis.x_rest
    scale = float(np.abs(x).max())
    interp = RegionalInterpolator({"left": left, "right": right},
                                  {"left": poses, "right": poses})  # fmt: skip
    k = len(poses)
    for i in range(k):
        j = (i + 1) % k
        y = two_region_pose(x, (left, poses[i]), (right, poses[j]))
        interp.reset()
        res = interp.step(y)
        assert isinstance(res, RegionalResult)
        w = res.region_weights
        assert np.max(np.abs(w["left"] - np.eye(k)[i])) <= 1e-8, w
        assert np.max(np.abs(w["right"] - np.eye(k)[j])) <= 1e-8, w
        # two regions with different current shapes get different weights
        assert np.abs(w["left"] - w["right"]).max() > 0.5
        assert res.weights.shape == (2 * k,)
        assert np.abs(res.displacement).max() <= 1e-8 * scale
        for name, region in (("left", left), ("right", right)):
            r = res.results[name]
            assert r.converged and r.iterations <= 1
            assert r.displacement.shape == (region.basis.n_vertices, 3)


def test_regional_displacement_zero_outside_and_local(basis, halves):
    """Off the example manifold: nonzero inside the regions, exactly zero outside; each
    region's displacement is that of its own interpolator on its submesh."""
    left, right, _ = halves
    poses = region_poses(basis)
    x_cur = current(basis, 0.4)
    interp = RegionalInterpolator(
        [("left", left), ("right", right)], {"left": poses[:2], "right": poses[1:]}
    )
    res = interp.step(x_cur)
    outside = ~(left.mask | right.mask)
    assert outside.sum() > 0
    assert np.all(res.displacement[outside] == 0.0)
    for name, region in (("left", left), ("right", right)):
        assert np.abs(res.displacement[region.vertex_map]).max() > 1e-3
        alone = ExampleInterpolator(region.basis, region_examples(region, poses, name))
        ref = alone.step(x_cur[region.vertex_map])
        assert np.allclose(res.displacement[region.vertex_map], ref.displacement,
                           rtol=0, atol=1e-10)  # fmt: skip
        assert np.allclose(res.region_weights[name], ref.weights, atol=1e-10)
    # different examples per region: different weights (and a different number of them)
    assert res.region_weights["left"].shape == (2,) and res.region_weights["right"].shape == (2,)
    assert np.abs(res.region_weights["left"] - res.region_weights["right"]).max() > 1e-2


def region_examples(region, poses, name):
    sel = poses[:2] if name == "left" else poses[1:]
    return np.stack([region.coefficients(p) for p in sel])


def test_regional_overlap_is_averaged(basis, halves):
    _, right, middle = halves
    poses = region_poses(basis)
    interp = RegionalInterpolator({"right": right, "middle": middle},
                                  {"right": poses, "middle": poses[::-1]})  # fmt: skip
    res = interp.step(current(basis, 0.7))
    n = basis.n_vertices
    full = {}
    for name, region in (("right", right), ("middle", middle)):
        d = np.zeros((n, 3))
        d[region.vertex_map] = res.results[name].displacement
        full[name] = d
    both = right.mask & middle.mask
    assert both.sum() > 0
    assert np.allclose(res.displacement[both], 0.5 * (full["right"] + full["middle"])[both])
    only = right.mask & ~middle.mask
    assert np.allclose(res.displacement[only], full["right"][only])


def test_regional_bad_input(basis, halves):
    left, _, _ = halves
    poses = region_poses(basis)
    with pytest.raises(TypeError, match="LocalRegion or a MaskedRegion, got ShapeBasis"):
        RegionalInterpolator({"a": basis}, {"a": poses})
    masked = MaskedRegion(basis, left.vertex_map, name="masked left")
    with pytest.raises(ValueError, match="a masked region takes whole-surface positions"):
        RegionalInterpolator({"a": masked}, {"a": [Example(basis, positions=poses[0])]})
    with pytest.raises(ValueError, match="no triangle has all three vertices"):
        RegionalInterpolator({"a": MaskedRegion(basis, [0, 1])}, {"a": poses})
    with pytest.raises(ValueError, match="sets every region's shell"):
        RegionalInterpolator({"a": masked}, {"a": poses}, shell=masked.shell)
    with pytest.raises(ValueError, match="no examples"):
        RegionalInterpolator({"a": left}, {})
    with pytest.raises(ValueError, match="at least one region"):
        RegionalInterpolator({}, {})
    with pytest.raises(ValueError, match="expected whole-surface"):
        RegionalInterpolator({"a": left}, {"a": [np.zeros((5, 3))]})
    # (m, 3) coefficients and Example objects on the region's basis are accepted
    e = left.coefficients(poses[0])
    ex = Example(left.basis, positions=poses[1][left.vertex_map])
    interp = RegionalInterpolator({"a": left}, {"a": [e, ex]})
    res = interp.step(basis.x_rest.copy())
    assert res.region_weights["a"].shape == (2,)
    assert interp.names == ["a"]


# ------------------------------------------------------------------ masked regions (Sec. 7)
def masked_halves(basis, kinds=("masked", "masked")):
    """The disjoint halves of :func:`halves` (x <= 1.5, x >= 2.5) as regions of ``kinds``."""
    x = basis.x_rest
    sel = (np.flatnonzero(x[:, 0] <= 1.5 + 1e-9), np.flatnonzero(x[:, 0] >= 2.5 - 1e-9))
    out = []
    for kind, idx, name in zip(kinds, sel, ("left", "right"), strict=True):
        if kind == "masked":
            out.append(MaskedRegion(basis, idx, name=name))
        else:
            out.append(LocalRegion(basis.surface, idx, basis.m, name=name))
    return out


@pytest.mark.parametrize("kinds", [("masked", "masked"), ("masked", "local")])
def test_masked_regional_fixed_point_per_region(basis, kinds):
    """Masked regions on the global basis (mixed with a local one): the current region =
    example k there gives that region's weight delta_k and zero displacement (1e-8)."""
    left, right = masked_halves(basis, kinds)
    poses = region_poses(basis)
    x = basis.x_rest
    interp = RegionalInterpolator({"left": left, "right": right},
                                  {"left": poses, "right": poses})  # fmt: skip
    assert isinstance(interp.interpolators["left"].basis, MaskedBasis)
    k = len(poses)
    for i in range(k):
        j = (i + 2) % k
        y = two_region_pose(x, (left, poses[i]), (right, poses[j]))
        for rotated in (False, True):
            yy = y @ Q.T + SHIFT if rotated else y
            interp.reset()
            res = interp.step(yy)
            w = res.region_weights
            assert np.max(np.abs(w["left"] - np.eye(k)[i])) <= 1e-8, w
            assert np.max(np.abs(w["right"] - np.eye(k)[j])) <= 1e-8, w
            assert np.abs(res.displacement).max() <= 1e-8 * LENGTH
            assert all(r.converged and r.iterations <= 1 for r in res.results.values())
        assert res.results["left"].displacement.shape == (left.vertices.size, 3)


def test_masked_region_displacement_zero_outside_and_own_interpolator(basis):
    """Off the example manifold: nonzero in the regions, exactly zero outside; a masked
    region's part is its own ExampleInterpolator on the MaskedBasis (region triangles as
    the shell), whose coefficients are the masked projection; rotation equivariant."""
    left, right = masked_halves(basis)
    poses = region_poses(basis)
    x_cur = current(basis, 0.4)
    ex = {"left": poses[:2], "right": poses[1:]}
    interp = RegionalInterpolator([("left", left), ("right", right)], ex)
    res = interp.step(x_cur)
    outside = ~(left.mask | right.mask)
    assert outside.sum() > 0 and np.all(res.displacement[outside] == 0.0)
    for name, region in (("left", left), ("right", right)):
        rb = region.region_basis
        assert np.allclose(rb.coefficients(x_cur[region.vertices]), region.coefficients(x_cur),
                           rtol=0, atol=1e-12)  # fmt: skip
        assert np.abs(res.displacement[region.vertices]).max() > 1e-3
        alone = ExampleInterpolator(rb, [region.coefficients(p) for p in ex[name]],
                                    shell=region.shell)  # fmt: skip
        ref = alone.step(x_cur[region.vertices])
        assert np.allclose(res.displacement[region.vertices], ref.displacement, rtol=0, atol=1e-10)
        assert np.allclose(ref.coefficients, region.coefficients(x_cur), rtol=0, atol=1e-12)
        # the region's displacement is the global reconstruction of t - c, restricted
        full = region.displacement(ref.t - ref.coefficients)
        assert np.allclose(full[region.vertices], ref.displacement, rtol=0, atol=1e-12)
        assert np.all(full[~region.mask] == 0.0)
    assert np.abs(res.region_weights["left"] - res.region_weights["right"]).max() > 1e-2
    # a rigid motion of the whole configuration: same weights, rotated displacement
    rot = RegionalInterpolator([("left", left), ("right", right)], ex).step(x_cur @ Q.T + SHIFT)
    assert np.allclose(rot.weights, res.weights, rtol=0, atol=1e-8)
    scale = np.abs(res.displacement).max()
    assert np.abs(rot.displacement - res.displacement @ Q.T).max() <= 1e-7 * scale


def test_masked_two_half_bar_follows_each_example(basis):
    """Left half (x <= 2) guided by the bar twisted by 90 deg, right half (x >= 2) by the
    bar bent by 60 deg, both masked on the global 14 modes: the rest bar's displacement
    twists the left half like its example (relative twist between x = 0.5 and 1.5: 22.7
    deg measured, the example's 22.5) and leaves the right half untwisted (0.02 deg at
    x = 3); it bends the right half (sagitta 0.076 of the example's 0.131 over x in 2..4)
    far more than the left one (0.021; the twisted example's own is 0.018)."""
    x = basis.x_rest
    left = MaskedRegion(basis, np.flatnonzero(x[:, 0] <= 2.0 + 1e-9), name="left")
    right = MaskedRegion(basis, np.flatnonzero(x[:, 0] >= 2.0 - 1e-9), name="right")
    twisted, bent = pose(x, np.pi / 2, 0.0), pose(x, 0.0, np.pi / 3)
    res = RegionalInterpolator({"left": left, "right": right},
                               {"left": [twisted], "right": [bent]}).step(x)  # fmt: skip
    y = x + res.displacement
    assert res.converged

    def sec(a):
        return np.flatnonzero(np.abs(x[:, 0] - a) < 1e-9)

    def sag(p, a, b):  # centre-line midpoint off the chord, x in a..b
        ca, cm, cb = (p[sec(s)].mean(axis=0) for s in (a, 0.5 * (a + b), b))
        d, chord = cm - 0.5 * (ca + cb), cb - ca
        return float(np.linalg.norm(d - chord * (d @ chord) / (chord @ chord)))

    twist = twist_angle(x, y, sec(1.5)) - twist_angle(x, y, sec(0.5))
    assert twist == pytest.approx(22.5, abs=3.0)  # measured 22.67
    assert abs(twist_angle(x, y, sec(3.0))) < 1.0  # measured 0.02
    assert abs(twist_angle(x, y, sec(3.5)) - twist_angle(x, y, sec(2.5))) < 1.0
    s_left, s_right = sag(y, 0.0, 2.0), sag(y, 2.0, 4.0)
    assert sag(bent, 2.0, 4.0) == pytest.approx(0.1307, abs=1e-3)
    assert 0.05 < s_right < 0.14  # measured 0.076
    assert s_right > 3.0 * s_left  # measured 0.021


# ------------------------------------------------------------------ region examples on other meshes
def bar_pairs(x: np.ndarray, xo: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """Corresponding regions of two 4 x 1 x 1 bars (the scene bars' correspondences)."""
    pairs = zip(bar_regions(x, LENGTH, 0.5, 0.5), bar_regions(xo, LENGTH, 0.5, 0.5), strict=True)
    return [(a, b) for a, b in pairs if a.size and b.size]


@pytest.mark.parametrize("kind", ["local", "masked"])
def test_region_example_on_another_resolution(basis, kind):
    """The left half's examples given on a bar of another resolution (h = 0.2, 663
    vertices, against the object's 0.25, 386): the counterpart region -- a LocalRegion
    of the other bar registered to the object region's submesh basis with the bar
    correspondences restricted to the halves (register_region), or a MaskedRegion on the
    other bar's global basis registered to the object's -- gives nearly the same per-region
    result as the same poses on the object's mesh (measured: docs/design/interpolation.md)."""
    from fem_lb.registration import register, register_region

    surface, x = basis.surface, basis.x_rest
    other = from_meshio(bars.cuboid_bar(LENGTH, 1.0, 1.0, h=0.2), name="finer bar")
    xo = other.vertices
    corr = bar_pairs(x, xo)
    half = lambda p: np.flatnonzero(p[:, 0] <= 2.0 + 1e-9)  # noqa: E731
    if kind == "local":
        obj = LocalRegion(surface, half(x), 14, name="left")
        counterpart, reg = register_region(
            obj, LocalRegion(other, half(xo), 22, name="left, finer"), corr, cache=False
        )
        assert reg.converged and reg.correlation.min() > 0.9
        assert counterpart.basis.m == 14 and counterpart.surface is other
    else:
        reg = register(surface, basis.spectrum, other, eigenpairs(other, 22), corr, m=14,
                       cache=False)  # fmt: skip
        obj = MaskedRegion(basis, half(x), name="left")
        counterpart = MaskedRegion(ShapeBasis(other, reg.spectrum), half(xo), name="left, finer")
    same = np.stack([obj.coefficients(pose(x, *p)) for p in POSES])
    absolute = [RegionExample(counterpart, positions=pose(xo, *p)) for p in POSES]
    relative = [RegionExample(counterpart, positions=pose(xo, *p), rest=xo) for p in POSES]
    e_abs = np.stack([e.coefficients(obj) for e in absolute])
    e_rel = np.stack([e.coefficients(obj) for e in relative])
    err_rel = max(rel(e_rel[i], same[i]) for i in range(len(POSES)))
    err_abs = max(rel(e_abs[i], same[i]) for i in range(len(POSES)))
    x_cur = current(basis, 0.4)
    a = RegionalInterpolator({"left": obj}, {"left": same}).step(x_cur)
    b = RegionalInterpolator({"left": obj}, {"left": relative}).step(x_cur)
    dw = float(np.abs(a.weights - b.weights).max())
    amp = float(np.abs(x_cur - x)[obj.vertex_map].max())
    du = float(np.abs(a.displacement - b.displacement).max()) / amp
    if COMM.rank == 0:
        print(f"\n{kind}: relative {err_rel:.4f}, absolute {err_abs:.4f}, dw {dw:.4f}, du {du:.4f}")
    assert err_rel <= 0.07 and err_abs <= 0.12
    assert 0.3 < a.weights[0] < 0.7 and dw <= 0.02
    assert du <= 0.02
    assert np.all(b.displacement[~obj.mask] == 0.0)
    # a RegionExample of the wrong kind is refused
    wrong = MaskedRegion(basis, half(x)) if kind == "local" else LocalRegion(surface, half(x), 14)
    with pytest.raises(ValueError, match="example for a"):
        RegionExample(wrong, positions=x).coefficients(obj)
