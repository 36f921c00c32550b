"""Tests of :class:`fem_lb.interpolation.ExampleWeights`, the example-weights QP (Eq. 7).

The reference is cvxpy with CLARABEL at tight tolerances. CLARABEL is handed the exact
reformulation :math:`\\min \\tfrac12\\|\\sum_i w_i (e_i - e_1)/s - (c - e_1)/s\\|^2`
(valid because :math:`\\sum_i w_i = 1`; :math:`s = \\max_i\\|e_i - e_1\\|`), because the
raw problem with :math:`\\|c\\| \\sim 10^6` makes it report "infeasible". Its answer is
projected onto the simplex (clip, renormalise) so that both objectives are of feasible
points, and both are evaluated in the input units as :math:`\\tfrac12\\|Ew - c\\|^2`.

Relative objective gap: :math:`(f_{ours} - f_{cvx}) / \\max(|f_{cvx}|, \\tfrac12 D^2)`
with the example-set diameter :math:`D = \\max_{ij}\\|e_i - e_j\\|`. :math:`\\tfrac12 D^2`
is the size of the objective's variation over the simplex (for ``c`` in the hull, where
the optimum is 0, objective values below it are round-off of the data); for ``c`` far
outside the hull :math:`|f_{cvx}|` dominates. For ``k = 1`` (``D = 0``) the gap is absolute.

Every rank runs the same deterministic problems (pure numpy; fixed seeds), so the tests
also pass under ``mpiexec -n 2``.
"""

from __future__ import annotations

import time
import warnings

import cvxpy as cp
import numpy as np
import pytest

from fem_lb.interpolation import ExampleWeights, WeightsInfo, simplex_weights

KS = (1, 2, 3, 5, 12, 50)
DIMS = (3, 42, 90)
GAP_TOL = 1e-9
SEED = 20240607

_CLARABEL_TRIES = (
    {"tol_gap_abs": 1e-12, "tol_gap_rel": 1e-12, "tol_feas": 1e-12, "tol_ktratio": 1e-10},
    {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10, "tol_ktratio": 1e-8},
    {},
)
WORST_GAP: dict[str, float] = {}


# ---------------------------------------------------------------------- helpers
def _shape(rng: np.random.Generator, k: int, d: int, e: np.ndarray) -> np.ndarray:
    """Return ``(k, d)`` examples as ``(k, d/3, 3)`` half of the time."""
    return e.reshape(k, d // 3, 3) if rng.random() < 0.5 else e


def _flat(examples: np.ndarray) -> np.ndarray:
    return examples.reshape(examples.shape[0], -1)


def _objective(examples: np.ndarray, c: np.ndarray, w: np.ndarray) -> float:
    r = w @ _flat(examples) - c.reshape(-1)
    return 0.5 * float(r @ r)


def _diameter(examples: np.ndarray) -> float:
    e = _flat(examples)
    return max(float(np.max(np.linalg.norm(e - e[i], axis=1))) for i in range(e.shape[0]))


def _reference(examples: np.ndarray, c: np.ndarray) -> np.ndarray:
    """cvxpy / CLARABEL minimiser, projected onto the simplex.

    Tries the least-squares form first, then (CLARABEL reports "infeasible" for some
    ``||c|| ~ 1e6`` problems in that form) the equivalent QP
    :math:`(\\tfrac12 w^T A^T A w - (A^T c)^T w) / \\max(1, \\|A^T c\\|)`, each at tight
    and then at looser tolerances.
    """
    e = _flat(examples)
    k = e.shape[0]
    scale = float(np.max(np.linalg.norm(e - e[0], axis=1))) or 1.0
    a = ((e - e[0]) / scale).T
    ct = (c.reshape(-1) - e[0]) / scale
    b = a.T @ ct
    x = cp.Variable(k)
    constraints = [x >= 0, cp.sum(x) == 1]
    objectives = (
        0.5 * cp.sum_squares(a @ x - ct),
        (0.5 * cp.quad_form(x, cp.psd_wrap(a.T @ a)) - b @ x) / max(1.0, np.linalg.norm(b)),
    )
    prob = None
    for opts in _CLARABEL_TRIES:
        for objective in objectives:
            prob = cp.Problem(cp.Minimize(objective), constraints)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                try:
                    prob.solve(solver=cp.CLARABEL, max_iter=500, **opts)
                except cp.error.SolverError:
                    continue
            if prob.status == cp.OPTIMAL and x.value is not None:
                w = np.clip(np.asarray(x.value, dtype=float), 0.0, None)
                return w / w.sum()
    pytest.fail(f"cvxpy reference failed (status {prob.status}) for k={k}, d={e.shape[1]}")


def _general(rng: np.random.Generator, k: int, d: int) -> np.ndarray:
    return rng.standard_normal((k, d))


def _config(rng: np.random.Generator, e: np.ndarray, where: str) -> np.ndarray:
    """A configuration inside the hull, outside it, or far (1e6) outside."""
    k, d = e.shape
    if where == "far":
        return 1e6 * rng.standard_normal(d)
    c = rng.dirichlet(np.full(k, 0.5)) @ e
    if where == "outside":
        c = c + rng.standard_normal(d) * max(_diameter(e), 1.0)
    return c


def _problems(category: str) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """Deterministic random problems ``(label, examples, c)`` of one category."""
    rng = np.random.default_rng([SEED, sum(map(ord, category))])
    out: list[tuple[str, np.ndarray, np.ndarray]] = []
    wheres = ("inside", "outside", "far")
    if category == "general":  # 6 * 3 * 3 * 3 = 162 problems
        for k in KS:
            for d in DIMS:
                for where in wheres:
                    for rep in range(3):
                        e = _general(rng, k, d)
                        out.append(
                            (
                                f"k={k} d={d} {where} #{rep}",
                                _shape(rng, k, d, e),
                                _config(rng, e, where),
                            )
                        )
    elif category == "duplicates":  # 4 * 3 * 3 = 36 (+ near duplicates)
        for k in (2, 3, 5, 12):
            for d in DIMS:
                for where in wheres:
                    e = _general(rng, k, d)
                    e[-1] = e[0]
                    if k >= 5:
                        e[1] = e[2] = e[3]
                    out.append(
                        (f"dup k={k} d={d} {where}", _shape(rng, k, d, e), _config(rng, e, where))
                    )
                    near = e.copy()
                    near[-1] = e[0] + 1e-9 * rng.standard_normal(d)
                    out.append((f"near-dup k={k} d={d} {where}", near, _config(rng, near, where)))
    elif category == "collinear":  # 3 * 3 * 2 * 3 = 54
        for k in (3, 5, 12):
            for d in DIMS:
                for kind in ("mid", "extrap"):
                    for where in wheres:
                        e = _general(rng, k, d)
                        e[2] = (e[0] + e[1]) / 2 if kind == "mid" else 2 * e[0] - e[1]
                        if k >= 5:
                            e[4] = 3 * e[1] - 2 * e[3]
                        out.append(
                            (
                                f"{kind} k={k} d={d} {where}",
                                _shape(rng, k, d, e),
                                _config(rng, e, where),
                            )
                        )
    elif category == "rank_deficient":  # k > d, or examples in a low-dim affine subspace
        for k, d, r in ((5, 3, 3), (12, 3, 3), (50, 3, 3), (50, 42, 42), (12, 42, 2), (50, 90, 4)):
            for where in wheres:
                for _ in range(2):
                    basis = rng.standard_normal((r, d))
                    e = rng.standard_normal((k, r)) @ basis + rng.standard_normal(d)
                    out.append(
                        (
                            f"rank k={k} d={d} r={r} {where}",
                            _shape(rng, k, d, e),
                            _config(rng, e, where),
                        )
                    )
    elif category == "magnitudes":  # examples of very different norms; translated sets
        for k in (2, 3, 5, 12, 50):
            for d in DIMS:
                e = _general(rng, k, d) * 10.0 ** rng.uniform(-6, 6, size=(k, 1))
                out.append((f"mag k={k} d={d}", e, _config(rng, e, "outside")))
                t = _general(rng, k, d) + 1e4 * rng.standard_normal(d)
                out.append((f"translated k={k} d={d}", t, _config(rng, t, "inside")))
    else:
        raise AssertionError(category)
    return out


CATEGORIES = ("general", "duplicates", "collinear", "rank_deficient", "magnitudes")


def _check_feasible(w: np.ndarray, k: int, label: str) -> None:
    assert w.shape == (k,), label
    assert np.all(w >= -1e-14), f"{label}: negative weight {w.min()}"
    assert abs(w.sum() - 1.0) <= 1e-12, f"{label}: sum {w.sum()!r}"


# ---------------------------------------------------------------------- vs cvxpy
def test_problem_count() -> None:
    assert sum(len(_problems(cat)) for cat in CATEGORIES) >= 200


@pytest.mark.parametrize("category", CATEGORIES)
def test_matches_cvxpy(category: str) -> None:
    worst = -np.inf
    for label, examples, c in _problems(category):
        k = examples.shape[0]
        solver = ExampleWeights(examples)
        w = solver.solve(c)
        _check_feasible(w, k, label)
        info = solver.last_info
        assert info is not None and info.kkt_residual <= 1e-10, label
        assert info.iterations <= solver.max_iter
        w_ref = _reference(examples, c)
        f_ours = _objective(examples, c, w)
        f_ref = _objective(examples, c, w_ref)
        denom = max(abs(f_ref), 0.5 * _diameter(examples) ** 2) or 1.0
        gap = (f_ours - f_ref) / denom
        worst = max(worst, gap)
        assert gap <= GAP_TOL, f"{label}: objective {f_ours!r} vs cvxpy {f_ref!r} (gap {gap:.3e})"
        assert info.objective == pytest.approx(f_ours, rel=1e-9, abs=1e-12 * denom)
    WORST_GAP[category] = worst
    print(f"\n[weights] {category}: worst relative objective gap vs cvxpy {worst:.3e}")


# ---------------------------------------------------------------------- special cases
def test_single_example() -> None:
    rng = np.random.default_rng(1)
    for shape in ((1, 3), (1, 14, 3), (1, 90)):
        e = rng.standard_normal(shape)
        for c in (e[0], rng.standard_normal(shape[1:]), 1e6 * rng.standard_normal(shape[1:])):
            w = simplex_weights(e, c)
            assert w.tolist() == [1.0]


def test_fixed_points_exact() -> None:
    rng = np.random.default_rng(2)
    cases = [(rng.standard_normal((k, d)), True) for k in KS for d in DIMS]
    cases.append((rng.standard_normal((3, 14, 3)), True))
    # Ill-posed in the Gram matrix: differences below ~1e-8 of the spread are round-off
    # there, so only the cold start (which begins at the nearest example) is exact.
    cases.append((rng.standard_normal((5, 42)) * 10.0 ** rng.uniform(-6, 6, size=(5, 1)), False))
    cases.append((rng.standard_normal((12, 42)) + 1e4, False))
    for e, well_posed in cases:
        solver = ExampleWeights(e)
        k = e.shape[0]
        for j in range(k):
            w = solver.solve(e[j])
            delta = np.eye(k)[j]
            assert np.max(np.abs(w - delta)) <= 1e-12, (e.shape, j, w)
            if well_posed and k <= _flat(e).shape[1] + 1:  # unique: also from a warm start
                w_warm = solver.solve(e[j], warm_start=np.full(k, 1.0 / k))
                assert np.max(np.abs(w_warm - delta)) <= 1e-12, (e.shape, j, w_warm)


def _unique_problems(n: int, seed: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """Problems with a unique minimiser: general examples with ``k <= d + 1``."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        k = int(rng.choice([2, 3, 5, 12, 40]))
        d = int(rng.choice([d for d in DIMS if d + 1 >= k]))
        e = rng.standard_normal((k, d))
        out.append((e, _config(rng, e, str(rng.choice(["inside", "outside", "far"])))))
    return out


@pytest.mark.parametrize("factor", [1e-3, 1e3])
def test_scale_and_translation_invariance(factor: float) -> None:
    for e, c in _unique_problems(30, 3):
        w = simplex_weights(e, c)
        np.testing.assert_allclose(simplex_weights(factor * e, factor * c), w, rtol=0, atol=1e-10)
        shift = factor * np.random.default_rng(4).standard_normal(e.shape[1])
        np.testing.assert_allclose(simplex_weights(e + shift, c + shift), w, rtol=0, atol=1e-9)


def test_permutation_equivariance() -> None:
    rng = np.random.default_rng(5)
    for e, c in _unique_problems(30, 6):
        perm = rng.permutation(e.shape[0])
        w = simplex_weights(e, c)
        np.testing.assert_allclose(simplex_weights(e[perm], c), w[perm], rtol=0, atol=1e-10)
    for label, e, c in _problems("duplicates")[:12]:  # non-unique: same optimal value
        perm = rng.permutation(e.shape[0])
        w = simplex_weights(e, c)
        wp = simplex_weights(e[perm], c)
        f, fp = _objective(e, c, w), _objective(e[perm], c, wp)
        assert fp == pytest.approx(f, rel=1e-12, abs=1e-13 * _diameter(e) ** 2), label


def test_warm_start_matches_cold() -> None:
    rng = np.random.default_rng(7)
    for k, d in ((3, 3), (5, 42), (12, 42), (40, 90)):
        e = rng.standard_normal((k, d))
        solver = ExampleWeights(e)
        cold_solver = ExampleWeights(e)
        # A slowly moving configuration that leaves and re-enters the hull.
        a, b = rng.standard_normal(d), rng.standard_normal(d)
        prev = None
        it_cold = it_warm = 0
        for t in np.linspace(0.0, 1.0, 40):
            c = e.mean(axis=0) + 2.0 * np.cos(3 * t) * a + 2.0 * np.sin(5 * t) * b
            w_cold = cold_solver.solve(c)
            w_true = solver.solve(c, warm_start=True)
            assert solver.last_info is not None and cold_solver.last_info is not None
            it_cold += cold_solver.last_info.iterations
            it_warm += solver.last_info.iterations
            np.testing.assert_allclose(w_true, w_cold, rtol=0, atol=1e-10)
            if prev is not None:
                w_prev = ExampleWeights(e).solve(c, warm_start=prev)
                np.testing.assert_allclose(w_prev, w_cold, rtol=0, atol=1e-10)
            prev = w_cold
        assert it_warm <= it_cold
    # Non-unique minimisers: a warm start reaches the same optimal value.
    for label, e, c in _problems("rank_deficient")[:12] + _problems("collinear")[:12]:
        solver = ExampleWeights(e)
        w_cold = solver.solve(c)
        k = e.shape[0]
        w_warm = solver.solve(c, warm_start=rng.dirichlet(np.ones(k)))
        _check_feasible(w_warm, k, label)
        f_cold, f_warm = _objective(e, c, w_cold), _objective(e, c, w_warm)
        denom = max(abs(f_cold), 0.5 * _diameter(e) ** 2)
        assert abs(f_warm - f_cold) <= 1e-10 * denom, label


def test_last_info_kkt() -> None:
    rng = np.random.default_rng(8)
    for label, e, c in _problems("general")[::7] + _problems("collinear")[::5]:
        solver = ExampleWeights(e)
        w = solver.solve(c)
        info = solver.last_info
        assert isinstance(info, WeightsInfo)
        k = e.shape[0]
        assert sorted(info.free + info.active) == list(range(k)), label
        assert np.all(w[list(info.active)] == 0.0) and np.all(w[list(info.free)] > 0.0)
        assert np.all(info.multipliers >= 0.0) and np.all(info.multipliers[list(info.free)] == 0)
        # Stationarity in the input units: grad f(w) - lambda is a multiple of 1.
        ef = _flat(e)
        grad = ef @ (w @ ef - c.reshape(-1))
        gscale = max(_diameter(e), 1e-300) * (
            _diameter(e) + np.linalg.norm(c.reshape(-1) - ef.mean(axis=0))
        )
        assert np.ptp(grad - info.multipliers) <= 1e-9 * gscale, label
        assert not info.warm_started
    solver = ExampleWeights(rng.standard_normal((4, 6)))
    solver.solve(np.zeros(6), warm_start=np.ones(4))
    assert solver.last_info is not None and solver.last_info.warm_started


def test_shapes_and_function() -> None:
    rng = np.random.default_rng(9)
    e = rng.standard_normal((5, 7, 3))
    c = rng.standard_normal((7, 3))
    w = simplex_weights(e, c)
    np.testing.assert_array_equal(simplex_weights(e, c.reshape(-1)), w)
    np.testing.assert_array_equal(simplex_weights(e.reshape(5, 21), c), w)
    np.testing.assert_array_equal(ExampleWeights(e).solve(c), w)


def test_iteration_bound_raises() -> None:
    rng = np.random.default_rng(10)
    e = rng.standard_normal((12, 42))
    c = rng.dirichlet(np.ones(12)) @ e
    with pytest.raises(RuntimeError, match="iteration bound"):
        ExampleWeights(e, max_iter=2).solve(c)


def test_bad_input() -> None:
    e = np.random.default_rng(11).standard_normal((3, 4, 3))
    c = np.zeros((4, 3))
    with pytest.raises(ValueError, match="no examples"):
        ExampleWeights(np.empty((0, 4, 3)))
    with pytest.raises(ValueError, match="no examples"):
        simplex_weights(np.empty((0, 12)), np.zeros(12))
    with pytest.raises(ValueError, match="stacked"):
        ExampleWeights(np.ones(5))
    with pytest.raises(ValueError, match="dimension zero"):
        ExampleWeights(np.empty((3, 0)))
    for bad_c in (np.zeros((5, 3)), np.zeros(13), np.zeros((3, 4)), np.zeros((2, 2, 3))):
        with pytest.raises(ValueError, match="does not match"):
            simplex_weights(e, bad_c)
    for value in (np.nan, np.inf, -np.inf):
        bad_e = e.copy()
        bad_e[1, 2, 0] = value
        with pytest.raises(ValueError, match="examples contains NaN or inf"):
            ExampleWeights(bad_e)
        bad_c = c.copy()
        bad_c[3, 1] = value
        with pytest.raises(ValueError, match="c contains NaN or inf"):
            simplex_weights(e, bad_c)
    with pytest.raises(ValueError, match="real"):
        simplex_weights(e.astype(complex), c)
    solver = ExampleWeights(e)
    with pytest.raises(ValueError, match="warm_start must hold"):
        solver.solve(c, warm_start=np.ones(4))
    with pytest.raises(ValueError, match="no positive weight"):
        solver.solve(c, warm_start=-np.ones(3))
    with pytest.raises(ValueError, match="warm_start contains NaN"):
        solver.solve(c, warm_start=np.array([np.nan, 1.0, 0.0]))
    with pytest.raises(ValueError, match="max_iter"):
        ExampleWeights(e, max_iter=0)


# ---------------------------------------------------------------------- timing (not a test)
def _time_solves() -> None:
    """Print the time per solve for k = 3, 12, 50 (cold and warm); run this file as a script."""
    rng = np.random.default_rng(12)
    for k in (3, 12, 50):
        for d in (42, 90):
            e = rng.standard_normal((k, d))
            solver = ExampleWeights(e)
            cs = [_config(rng, e, w) for w in ("inside", "outside") * 50]
            start = time.perf_counter()
            for c in cs:
                solver.solve(c)
            cold = (time.perf_counter() - start) / len(cs)
            base = rng.dirichlet(np.ones(k)) @ e + 0.5 * rng.standard_normal(d)
            drift = 1e-3 * rng.standard_normal(d)
            solver.solve(base)
            start = time.perf_counter()
            for step in range(100):
                solver.solve(base + step * drift, warm_start=True)
            warm = (time.perf_counter() - start) / 100
            print(
                f"k={k:2d} d={d}: cold {1e6 * cold:8.1f} us/solve, warm {1e6 * warm:8.1f} us/solve"
            )


if __name__ == "__main__":
    _time_solves()
