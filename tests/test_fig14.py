"""Paper Fig. 14: the simulated bar guided by a twisted-and-bent example, m eigenfunctions.

The 4 x 1 x 1 bar (h = 0.25: 386 surface vertices, 1404 DOFs), clamped at x = 0, no
gravity, stable neo-Hookean (E = 1e6, nu = 0.3), alpha = 10, one example: the same bar
twisted by 90 degrees, then bent by 90 degrees (relative to the clamped end; max
displacement 3.62), ``rotation_invariant = false`` (the bar is clamped). Run to its steady
state with the scene pipeline (:mod:`fem_lb.bench.fig14`: 40 backward-Euler steps of 0.05 s
from rest, then the quasi-static map with Anderson acceleration to a residual of 1e-8; m = 2
stops at 400 iterations near 6e-8).
Error of the body's surface against the example pose, translation removed, over the
example's max displacement (clamped frame).

Measured (serial and ``mpiexec -n 2`` alike; the test runs m = 2, 6, 14, 30 of these),
m = 2, 6, 10, 14, 20, 30:
body max .289 .060 .055 .046 .040 .029, M-norm .432 .047 .034 .028 .024 .021;
the truncated reconstruction (Eq. 9 alone, ``tests/test_shape_space.py``) of the same
example: max .348 .194 .132 .102 .084 .071. m = 14 against m = 30: .018 of the max
displacement. Over the max displacement with its translation removed too (2.59 instead of
3.62) the body's errors are 1.4 times larger: .064 at m = 14 (see ``bench/fig14.py`` and
BENCHMARKS.md, section fig14, for that, other alphas and the example on another mesh).
"""

import numpy as np
import pytest
from mpi4py import MPI

from fem_lb.bench.fig14 import run_case

COMM = MPI.COMM_WORLD
#: slack of "non-increasing with m" (fraction of the max displacement)
SLACK = 0.005
#: the m values of the test: the bench's ends and the paper's 14 (the bench adds 10 and 20)
M_VALUES = (2, 6, 14, 30)
#: m = 2 converges slowly (its error is stable to 1e-4 long before): settled to 1e-6
SETTLE_M2 = {"tol": 1e-6}


@pytest.fixture(scope="module")
def cases():
    return {
        m: run_case(m, COMM, cache_dir=False, settle_kw=SETTLE_M2 if m == 2 else None)
        for m in M_VALUES
    }


def _table(cases) -> str:
    return "\n".join(
        f"m={m:2d} max {c['row']['max']:.4f} mnorm {c['row']['mnorm']:.4f} "
        f"trunc {c['row']['trunc_max']:.4f} its {c['row']['iterations']} "
        f"res {c['row']['residual']:.1e}"
        for m, c in cases.items()
    )


def test_steady_state_reached(cases):
    table = _table(cases)
    for m, c in cases.items():
        r = c["row"]
        if m == 2:  # slow, settled to 1e-6 only (SETTLE_M2); on 2 ranks the iteration
            # varies from run to run (measured up to 4.5e-6 at 400 iterations)
            assert r["residual"] < (1e-6 if COMM.size == 1 else 1e-5), table
        else:
            assert r["converged"] and r["residual"] <= 1e-8, table


def test_error_decreases_with_m_and_14_modes_reach_5_percent(cases):
    table = _table(cases)
    if COMM.rank == 0:
        print(f"\nFig. 14, simulated body (alpha = 10):\n{table}")
    mx = np.array([cases[m]["row"]["max"] for m in M_VALUES])
    mn = np.array([cases[m]["row"]["mnorm"] for m in M_VALUES])
    assert np.all(np.diff(mx) <= SLACK), table
    assert np.all(np.diff(mn) <= SLACK), table
    e14 = cases[14]["row"]
    assert mx[0] > 0.25, table  # two modes fail to capture the twist (measured .289)
    assert e14["max"] < 0.05, table  # measured .046
    assert e14["mnorm"] < 0.032, table  # measured .028
    assert cases[30]["row"]["max"] < 0.035, table  # measured .029
    # the body is much closer than the truncated reconstruction of the same coordinates
    for m in M_VALUES[1:]:
        r = cases[m]["row"]
        assert r["max"] < 0.6 * r["trunc_max"], table
    assert e14["trunc_max"] > 0.09, table  # truncation alone: .102 at m = 14


def test_14_and_30_modes_give_nearly_the_same_body(cases):
    """The paper: 30 eigenfunctions are "visually identical" to 14."""
    scale = cases[14]["row"]["max_displacement"]
    diff = np.linalg.norm(cases[14]["surface"] - cases[30]["surface"], axis=1).max() / scale
    assert diff < 0.025, diff  # measured .018


def test_twist_bend_deform_is_a_twist_then_a_bend():
    """The scene deform of the coupled example (``fem_lb.scene``, ``type = "twist_bend"``)."""
    import tomllib
    from pathlib import Path

    from fem_lb.bench.fig14 import fig14_scene
    from fem_lb.scene import Deform, parse_scene

    d = fig14_scene(14).examples[0].source.deform
    assert d == Deform("twist_bend", angle=90.0, axis="y", bend=90.0)
    p = np.random.default_rng(0).uniform([0.0, -0.5, -0.5], [4.0, 0.5, 0.5], (50, 3))
    ref = Deform("bend", angle=90.0, axis="y").apply(Deform("twist", angle=90.0).apply(p, 4.0), 4.0)
    assert np.allclose(d.apply(p, 4.0), ref, rtol=0, atol=1e-14)
    assert np.allclose(d.apply(p[:1] * [0, 1, 1], 4.0), p[:1] * [0, 1, 1])  # clamped end fixed
    assert d.describe() == "twist 90 deg, then bend 90 deg about y"
    # the deform table round-trips through the scene parser
    text = (
        '[object]\ngenerator = "cuboid_bar"\n[[examples]]\ngenerator = "cuboid_bar"\n'
        "deform = { type = 'twist_bend', twist = 30, bend = -20, axis = 'z' }\n"
    )
    ex = parse_scene(tomllib.loads(text), Path("t.toml")).examples[0]
    assert ex.source.deform.to_dict() == {"type": "twist_bend", "twist": 30.0, "bend": -20.0,
                                          "axis": "z"}  # fmt: skip
