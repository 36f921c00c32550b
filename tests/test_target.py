"""Tests of the discrete-shells energy and the target configuration (Eq. 6), fem_lb.interpolation.

Meshes are structured, outward-oriented triangulations of the surface of a centred
``4 x 1 x 1`` box (:func:`box_surface`; ``25 x 6 x 6`` cells give 674 vertices, the size of the
paper's bar).  The reduced basis comes from the independent SciPy cotangent solver in
``tests/_lb_reference.py``.  Everything is deterministic numpy, so every MPI rank runs the
same problems and the file also passes under ``mpiexec -n 2``.

The Fig. 4 test uses a slender capped round tube (:func:`cylinder_surface`) instead, on which
the bends and twists are nearly isometric and representable in the reduced basis (the
construction and the measured numbers: ``docs/design/interpolation.md``).
"""

from __future__ import annotations

import numpy as np
import pytest

from fem_lb.interpolation import (
    DiscreteShells,
    ReducedJacobian,
    SecondOrderTerm,
    TargetSolver,
    wrap_angle,
)
from fem_lb.shape_space import project, reconstruct

from _lb_reference import lb_eigenpairs

LENGTH = 4.0


# ------------------------------------------------------------------------------------------------
# Meshes and analytic deformations
# ------------------------------------------------------------------------------------------------


def box_surface(nx: int, ny: int, nz: int, size=(LENGTH, 1.0, 1.0)):
    """Structured, outward-oriented triangulation of the surface of a centred box.

    Each face quad is split along alternating diagonals.  Returns ``(vertices, triangles)``.
    """
    n = (nx, ny, nz)
    size = np.asarray(size, dtype=float)
    ids = -np.ones((nx + 1, ny + 1, nz + 1), dtype=np.intp)
    i, j, k = np.meshgrid(*(np.arange(c + 1) for c in n), indexing="ij")
    on = (i == 0) | (i == nx) | (j == 0) | (j == ny) | (k == 0) | (k == nz)
    ids[on] = np.arange(on.sum())
    grid = np.stack([i[on], j[on], k[on]], axis=1).astype(float)
    verts = grid / np.asarray(n, dtype=float) * size - 0.5 * size
    tris = []
    for ax in range(3):
        u, v = (a for a in range(3) if a != ax)
        for side in (0, n[ax]):
            a, b = np.meshgrid(np.arange(n[u]), np.arange(n[v]), indexing="ij")
            a, b = a.ravel(), b.ravel()

            def idx(da, db, ax=ax, u=u, v=v, side=side, a=a, b=b):
                c = [None] * 3
                c[ax] = np.full_like(a, side)
                c[u] = a + da
                c[v] = b + db
                return ids[c[0], c[1], c[2]]

            p00, p10, p11, p01 = idx(0, 0), idx(1, 0), idx(1, 1), idx(0, 1)
            alt = ((a + b) % 2 == 0)[:, None]
            t1 = np.where(alt, np.stack([p00, p10, p11], 1), np.stack([p00, p10, p01], 1))
            t2 = np.where(alt, np.stack([p00, p11, p01], 1), np.stack([p10, p11, p01], 1))
            t = np.concatenate([t1, t2])
            normal_sign = 1.0 if (u - ax) % 3 == 1 else -1.0  # e_u x e_v = +-e_ax
            if normal_sign * (1.0 if side == n[ax] else -1.0) < 0:
                t = t[:, ::-1]
            tris.append(t)
    return verts, np.concatenate(tris)


def cylinder_surface(length: float, radius: float, ns: int, nt: int, nc: int = 2):
    """Closed, outward-oriented triangulation of a capped round tube along x, centred.

    ``ns`` axial segments, ``nt`` vertices around, ``nc`` rings per flat cap (the rim, ``nc - 1``
    inner rings -- each rotated by half a step -- and the centre).  Quads of the tube are split
    along alternating diagonals.  Returns ``(vertices, triangles)``.
    """
    th = 2.0 * np.pi * np.arange(nt) / nt
    s = np.linspace(-0.5 * length, 0.5 * length, ns + 1)
    verts = [np.stack([np.full(nt, si), radius * np.cos(th), radius * np.sin(th)], 1) for si in s]
    nv = (ns + 1) * nt
    tris = []
    for j in range(ns):
        a, b = j * nt + np.arange(nt), (j + 1) * nt + np.arange(nt)
        a1, b1 = np.roll(a, -1), np.roll(b, -1)
        alt = ((np.arange(nt) + j) % 2 == 0)[:, None]
        tris.append(np.where(alt, np.stack([a, a1, b1], 1), np.stack([a, a1, b], 1)))
        tris.append(np.where(alt, np.stack([a, b1, b], 1), np.stack([a1, b1, b], 1)))
    for end, x0 in ((0, s[0]), (1, s[-1])):
        prev = np.arange(nt) + (ns * nt if end else 0)
        for k in range(nc - 1, 0, -1):
            r, off = radius * k / nc, np.pi * (nc - k) / nt
            verts.append(np.stack([np.full(nt, x0), r * np.cos(th + off), r * np.sin(th + off)], 1))
            cur = nv + np.arange(nt)
            nv += nt
            p1, c1 = np.roll(prev, -1), np.roll(cur, -1)
            tris.append(np.stack([prev, p1, cur], 1) if end else np.stack([prev, cur, p1], 1))
            tris.append(np.stack([p1, c1, cur], 1) if end else np.stack([p1, cur, c1], 1))
            prev = cur
        verts.append(np.array([[x0, 0.0, 0.0]]))
        ctr = np.full(nt, nv)
        nv += 1
        p1 = np.roll(prev, -1)
        tris.append(np.stack([prev, p1, ctr], 1) if end else np.stack([prev, ctr, p1], 1))
    v, t = np.concatenate(verts), np.concatenate(tris)
    p = v[t]
    if np.einsum("ij,ij->", p[:, 0], np.cross(p[:, 1], p[:, 2])) < 0:  # orient outward
        t = t[:, ::-1]
    return v, np.ascontiguousarray(t)


def bend(x: np.ndarray, angle: float, length: float = LENGTH) -> np.ndarray:
    """Bend the bar (axis x, centred) into a circular arc of total ``angle`` in the x-z plane.

    The centre line keeps its length; fibres at height ``z`` are scaled by ``1 - z / rho``.
    """
    if angle == 0.0:
        return x.copy()
    rho = length / angle
    s, y, z = x.T
    return np.stack([(rho - z) * np.sin(s / rho), y, rho - (rho - z) * np.cos(s / rho)], axis=1)


def twist(x: np.ndarray, angle: float, length: float = LENGTH) -> np.ndarray:
    """Twist the bar about its axis by ``angle`` over its length (linear in x)."""
    s, y, z = x.T
    a = angle * s / length
    return np.stack([s, y * np.cos(a) - z * np.sin(a), y * np.sin(a) + z * np.cos(a)], axis=1)


def rotation(axis, angle: float) -> np.ndarray:
    """Rotation matrix (Rodrigues)."""
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * (k @ k)


HINGE_TRI = np.array([[0, 1, 2], [1, 0, 3]])


def hinge(theta: float) -> np.ndarray:
    """Two unit right-ish triangles on the edge (0,0,0)-(1,0,0); wing x3 folded by ``theta``.

    With the convention of :class:`DiscreteShells` the signed dihedral angle is ``theta``.
    """
    return np.array(
        [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.5, 1.0, 0.0], [0.5, -np.cos(theta), -np.sin(theta)]]
    )


@pytest.fixture(scope="module")
def bar():
    x, tri = box_surface(25, 6, 6)
    lam, phi, mass = lb_eigenpairs(x, tri, 30)
    return x, tri, lam, phi, mass


def _basis(bar, m):
    x, tri, lam, phi, mass = bar
    lam, phi = lam[:m], phi[:, :m]
    return x, tri, lam, phi, mass, project(x, phi, lam, mass)


def _examples(x, phi, lam, mass):
    """Bend +-90 deg, twist +-180 deg and two milder poses, as coefficient matrices."""
    poses = [bend(x, np.pi / 2), bend(x, -np.pi / 2), twist(x, np.pi), twist(x, -np.pi)]
    poses += [bend(twist(x, np.pi / 3), np.pi / 4), twist(bend(x, -np.pi / 5), -np.pi / 2)]
    return np.stack([project(p, phi, lam, mass) for p in poses])


# ------------------------------------------------------------------------------------------------
# 1. Gradients vs central finite differences
# ------------------------------------------------------------------------------------------------


def _fd_check(f, grad, x, verts, h=1e-6, wrap=False):
    """Compare the analytic gradient ``grad`` ((Q, n, 3) dense) at ``verts`` with central FD."""
    scale = np.abs(grad).max()
    worst = 0.0
    for v in verts:
        for d in range(3):
            xp, xm = x.copy(), x.copy()
            xp[v, d] += h
            xm[v, d] -= h
            diff = f(xp) - f(xm)
            if wrap:
                diff = wrap_angle(diff)
            worst = max(worst, float(np.abs(diff / (2 * h) - grad[:, v, d]).max()) / scale)
    return worst


def _dense(sh, local, idx):
    """Scatter per-element gradients (Q, a, 3) at vertex indices idx (Q, a) to (Q, n, 3)."""
    g = np.zeros((local.shape[0], sh.n_vertices, 3))
    for a in range(idx.shape[1]):
        g[np.arange(local.shape[0]), idx[:, a]] += local[:, a]
    return g


def test_length_and_volume_gradients_fd(bar):
    x, tri = bar[0], bar[1]
    sh = DiscreteShells(tri)
    rng = np.random.default_rng(1)
    y = bend(twist(x, 1.0), 0.7) + 0.02 * rng.standard_normal(x.shape)
    verts = rng.choice(x.shape[0], 25, replace=False)
    g = _dense(sh, sh.length_gradient(y), sh.edges)
    assert _fd_check(sh.lengths, g, y, verts) < 1e-6
    gv = sh.volume_gradient(y)[None]
    assert _fd_check(lambda z: np.array([sh.volume(z)]), gv, y, verts) < 1e-6
    # dV/dx_i = (1/6) sum of the face normals around i: a translation does not change V.
    assert abs(gv.sum(axis=1)).max() < 1e-12 * abs(gv).max()


@pytest.mark.parametrize(
    "theta",
    [0.0, 1e-7, -1e-4, 0.3, -1.2, np.pi / 2, np.pi - 1e-3, -(np.pi - 1e-3), np.pi - 1e-7, np.pi],
)
def test_dihedral_angle_and_gradient_fd(theta):
    sh = DiscreteShells(HINGE_TRI)
    rng = np.random.default_rng(7)
    q = rotation(rng.standard_normal(3), 1.1)
    x = hinge(theta) @ q.T + rng.standard_normal(3)
    got = sh.dihedral(x)[0]
    assert abs(wrap_angle(got - theta)) < 1e-12
    assert -np.pi < got <= np.pi
    g = _dense(sh, sh.dihedral_gradient(x), sh.hinges)
    assert _fd_check(sh.dihedral, g, x, range(4), wrap=True) < 1e-6


def test_dihedral_gradient_fd_generic_hinges():
    sh = DiscreteShells(HINGE_TRI)
    rng = np.random.default_rng(3)
    for _ in range(20):
        x = rng.standard_normal((4, 3))
        g = _dense(sh, sh.dihedral_gradient(x), sh.hinges)
        assert _fd_check(sh.dihedral, g, x, range(4), wrap=True) < 1e-6


def test_dihedral_gradient_fd_on_bar(bar):
    x, tri = bar[0], bar[1]
    sh = DiscreteShells(tri)
    assert sh.closed and sh.n_hinges == sh.n_edges
    # Rest bar: flat hinges (0) and the 90 degree box edges (convex, +pi/2).
    np.testing.assert_allclose(np.unique(np.round(sh.dihedral(x), 12)), [0.0, np.pi / 2])
    rng = np.random.default_rng(2)
    y = twist(x, 2.0) + 0.01 * rng.standard_normal(x.shape)
    verts = rng.choice(x.shape[0], 20, replace=False)
    g = _dense(sh, sh.dihedral_gradient(y), sh.hinges)
    assert _fd_check(sh.dihedral, g, y, verts, wrap=True) < 1e-6


@pytest.mark.parametrize("jacobian_dtype", [np.float64, np.float32])
def test_reduced_jacobian_fd(bar, jacobian_dtype):
    x, tri, lam, phi, mass, c_rest = _basis(bar, 14)
    ex = _examples(x, phi, lam, mass)[:3]
    solver = TargetSolver(x, tri, lam, phi, c_rest, ex, jacobian_dtype=jacobian_dtype)
    w = np.array([0.3, 0.5, 0.2])
    rng = np.random.default_rng(5)
    t = solver.linear_interpolation(w) + 0.02 * rng.standard_normal(c_rest.shape)
    r, jac = solver.residual_jacobian(t, w)
    const = solver.combined_reference(w)[-1]
    np.testing.assert_allclose(r @ r + const, solver.energy(t, w), rtol=1e-10)
    # The double-precision gradient used by the solver is J^T r.
    grad = solver.gradient(t, w)
    tol = 1e-12 if jacobian_dtype == np.float64 else 1e-6
    np.testing.assert_allclose(
        grad, np.einsum("nid,n->id", jac, r), rtol=0, atol=tol * abs(grad).max()
    )
    h = 1e-6
    fd = np.empty_like(jac)
    for i in range(t.shape[0]):
        for d in range(3):
            tp, tm = t.copy(), t.copy()
            tp[i, d] += h
            tm[i, d] -= h
            fd[:, i, d] = solver.residual_jacobian(tp, w)[0] - solver.residual_jacobian(tm, w)[0]
    fd /= 2 * h
    assert np.abs(fd - jac).max() < 1e-6 * np.abs(jac).max()


@pytest.mark.parametrize("jacobian_dtype", [np.float64, np.float32])
@pytest.mark.parametrize("block", [None, 97])
def test_gauss_newton_matrix_is_jt_j(bar, jacobian_dtype, block, monkeypatch):
    """The blocked J^T J (transposed row blocks, rank-2 hinge rows, one syrk a block) equals
    J^T J of the rows formed at once, on a random configuration, also with blocks that do
    not divide the edge and hinge counts."""
    if block is not None:
        monkeypatch.setattr(ReducedJacobian, "BLOCK", block)
    x, tri, lam, phi, mass, c_rest = _basis(bar, 14)
    ex = _examples(x, phi, lam, mass)[:3]
    solver = TargetSolver(x, tri, lam, phi, c_rest, ex, jacobian_dtype=jacobian_dtype)
    w = np.array([0.2, 0.3, 0.5])
    t = solver.linear_interpolation(w) + 0.05 * np.random.default_rng(11).standard_normal(
        c_rest.shape
    )
    _, jac = solver.residual_jacobian(t, w)  # also leaves the rows' factors at t
    jflat = jac.transpose(0, 2, 1).reshape(jac.shape[0], 3 * t.shape[0])  # columns d*m + i
    ref = jflat.T @ jflat
    got = solver.jacobian.gauss_newton_matrix()
    tol = 1e-13 if jacobian_dtype == np.float64 else 1e-6
    assert got.dtype == np.float64 and got.shape == ref.shape
    assert np.abs(got - got.T).max() <= tol * np.abs(ref).max()
    assert np.abs(got - ref).max() <= tol * np.abs(ref).max()
    # not trivially equal: the matrix has a spread spectrum
    ev = np.linalg.eigvalsh(ref)
    assert ev[0] > 0.0 and ev[-1] / ev[0] > 10.0


def test_second_order_term_precision(bar):
    """The hinge part of S in single precision equals the double-precision one to its
    round-off (S only steers the step, like J^T J)."""
    x, tri, lam, phi, mass, c_rest = _basis(bar, 8)
    ex = _examples(x, phi, lam, mass)[:3]
    solver = TargetSolver(x, tri, lam, phi, c_rest, ex, jacobian_dtype=np.float64)
    w = np.array([0.3, 0.5, 0.2])
    t = solver.linear_interpolation(w)
    weights = solver.combined_reference(w).residual_weights()
    r, _ = solver.geometry.residual(t, weights)
    s64 = SecondOrderTerm(solver.geometry, phi / lam, np.float64).hinge_term(t, r, weights)
    s32 = SecondOrderTerm(solver.geometry, phi / lam, np.float32).hinge_term(t, r, weights)
    assert s32.dtype == np.float64
    assert np.abs(s64 - s64.T).max() == 0.0
    err = np.abs(s32 - s64).max() / np.abs(s64).max()
    assert 0.0 < err < 1e-5


# ------------------------------------------------------------------------------------------------
# 2. Energy: invariances and hand-computed values
# ------------------------------------------------------------------------------------------------


def test_energy_invariances(bar):
    x, tri = bar[0], bar[1]
    sh = DiscreteShells(tri, k_stretch=1.3, k_bend=0.7, k_volume=2.0)
    rng = np.random.default_rng(11)
    xbar = bend(x, 0.8) + 0.01 * rng.standard_normal(x.shape)
    y = twist(x, 1.5) + 0.01 * rng.standard_normal(x.shape)
    e0 = sh.energy(y, xbar)
    assert e0 > 1.0
    assert sh.energy(xbar, xbar) == 0.0
    q = rotation([1.0, -2.0, 0.5], 2.3)
    b = np.array([3.0, -1.0, 7.0])
    assert abs(sh.energy(y @ q.T + b, xbar @ q.T + b) - e0) < 1e-10 * e0
    assert abs(sh.energy(2.5 * y, 2.5 * xbar) - e0) < 1e-10 * e0  # scale invariance


def test_energy_hand_computed_hinge():
    ks, kb = 1.7, 0.6
    sh = DiscreteShells(HINGE_TRI, k_stretch=ks, k_bend=kb, k_volume=5.0)
    assert not sh.closed and sh.n_edges == 5 and sh.n_hinges == 1
    flat = hinge(0.0)
    for alpha in (0.3, -1.0, 2.5):
        # Folding by alpha keeps all lengths: E = k_b * 3 l^2/(A1 + A2) * alpha^2 = 3 k_b alpha^2.
        assert sh.energy(hinge(alpha), flat) == pytest.approx(3.0 * kb * alpha**2, rel=1e-12)
    # Scaling by (1 + s) keeps the angle: E = k_s * 5 * s^2 (five edges, relative strain s).
    s = 0.1
    assert sh.energy((1 + s) * hinge(0.4), hinge(0.4)) == pytest.approx(5 * ks * s**2, rel=1e-12)
    # Wrap-around: folded by pi - 0.1 vs -(pi - 0.1) differ by 0.2, not 2 pi - 0.2.
    e = sh.energy(hinge(np.pi - 0.1), hinge(-(np.pi - 0.1)))
    assert e == pytest.approx(3.0 * kb * 0.2**2, rel=1e-9)


def test_energy_hand_computed_tetrahedron():
    tet = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    tri = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])  # outward
    sh = DiscreteShells(tri, k_stretch=2.0, k_volume=3.0)
    assert sh.closed and sh.volume(tet) == pytest.approx(1 / 6)
    s = 0.05
    expected = 2.0 * 6 * s**2 + 3.0 * ((1 + s) ** 3 - 1) ** 2
    assert sh.energy((1 + s) * tet, tet) == pytest.approx(expected, rel=1e-12)


def test_topology_errors():
    with pytest.raises(ValueError, match="oriented"):
        DiscreteShells(np.array([[0, 1, 2], [0, 1, 3]]))
    with pytest.raises(ValueError, match="non-manifold"):
        DiscreteShells(np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]]))
    with pytest.raises(ValueError, match="degenerate"):
        DiscreteShells(np.array([[0, 1, 1]]))


def test_project_reconstruct_roundtrip(bar):
    x, tri, lam, phi, mass, c_rest = _basis(bar, 14)
    t = c_rest + np.random.default_rng(0).standard_normal(c_rest.shape)
    np.testing.assert_allclose(
        project(reconstruct(t, x, phi, lam, c_rest), phi, lam, mass), t, atol=1e-10 * abs(t).max()
    )
    np.testing.assert_allclose(reconstruct(c_rest, x, phi, lam, c_rest), x, atol=0)


# ------------------------------------------------------------------------------------------------
# 3. Fixed points
# ------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("jacobian_dtype", [np.float64, np.float32])
def test_fixed_point(bar, jacobian_dtype):
    x, tri, lam, phi, mass, c_rest = _basis(bar, 14)
    ex = _examples(x, phi, lam, mass)
    k = ex.shape[0]
    solver = TargetSolver(
        x, tri, lam, phi, c_rest, ex, tol=1e-12, max_iter=100, jacobian_dtype=jacobian_dtype
    )
    rng = np.random.default_rng(4)
    for i in range(k):
        w = np.eye(k)[i]
        res = solver.solve(w, ex[i])
        assert res.converged and res.iterations <= 1
        assert np.linalg.norm(res.t - ex[i]) <= 1e-8 * np.linalg.norm(ex[i])
        assert res.energy < 1e-9
        start = ex[i] + 0.05 * np.abs(ex[i]).max() * rng.standard_normal(ex[i].shape)
        res = solver.solve(w, start)
        assert res.converged, res
        assert np.linalg.norm(res.t - ex[i]) <= 1e-8 * np.linalg.norm(ex[i])


# ------------------------------------------------------------------------------------------------
# 4. Cost independence of the number of examples
# ------------------------------------------------------------------------------------------------


def test_cost_independent_of_k(bar):
    x, tri, lam, phi, mass, c_rest = _basis(bar, 14)
    ex = _examples(x, phi, lam, mass)[:2]
    w2 = np.array([0.35, 0.65])
    one = TargetSolver(x, tri, lam, phi, c_rest, ex)
    rep = TargetSolver(x, tri, lam, phi, c_rest, np.repeat(ex, 6, axis=0))  # k = 12
    w12 = np.repeat(w2, 6) / 6
    # Everything example-dependent sits in one (k, 3E + 3H + 3) table ...
    sh = one.shells
    assert rep.references.table.shape == (12, 3 * sh.n_edges + 3 * sh.n_hinges + 3)
    # ... combined by one product; the per-iteration buffers do not depend on k.
    for a, b in zip(one.combined_reference(w2)[:-1], rep.combined_reference(w12)[:-1], strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-13)
    jo, jr = one.jacobian, rep.jacobian
    assert jo.row_block.shape == jr.row_block.shape
    start = one.linear_interpolation(w2)
    np.testing.assert_allclose(rep.linear_interpolation(w12), start, rtol=1e-14)
    r1, r12 = one.solve(w2, start), rep.solve(w12, start)
    assert r1.iterations == r12.iterations
    np.testing.assert_allclose(r12.t, r1.t, rtol=0, atol=1e-10 * abs(r1.t).max())
    assert r12.energy == pytest.approx(r1.energy, rel=1e-10)
    assert r1.energy == pytest.approx(one.energy(r1.t, w2), rel=1e-9)


def test_input_validation(bar):
    x, tri, lam, phi, mass, c_rest = _basis(bar, 14)
    ex = _examples(x, phi, lam, mass)[:2]
    solver = TargetSolver(x, tri, lam, phi, c_rest, ex)
    with pytest.raises(ValueError):
        solver.solve(np.array([1.0, 0.0, 0.0]), c_rest)
    with pytest.raises(ValueError):
        solver.solve(np.array([-0.5, 1.5]), c_rest)
    with pytest.raises(ValueError):
        solver.solve(np.array([0.5, 0.5]), c_rest[:5])
    with pytest.raises(ValueError):
        TargetSolver(x, tri, lam, phi, c_rest, ex[:, :5])


def test_open_surface(bar):
    """Open surface (box without its +x cap): no volume term, boundary edges stretch only."""
    x, tri = bar[0], bar[1]
    cap = np.all(x[tri][:, :, 0] > LENGTH / 2 - 1e-9, axis=1)
    used = np.unique(tri[~cap])
    remap = np.full(x.shape[0], -1)
    remap[used] = np.arange(used.size)
    xo, to = x[used], remap[tri[~cap]]
    sh = DiscreteShells(to)
    assert not sh.closed and sh.n_edges > sh.n_hinges
    y = twist(xo, 0.8)
    assert sh.energy(y, y) == 0.0
    assert sh.energy(y, xo) == pytest.approx(DiscreteShells(to, k_volume=0.0).energy(y, xo))
    lam, phi, mass = lb_eigenpairs(xo, to, 14)
    c_rest = project(xo, phi, lam, mass)
    ex = np.stack([project(bend(xo, s * 1.2), phi, lam, mass) for s in (1.0, -1.0)])
    solver = TargetSolver(xo, to, lam, phi, c_rest, ex, tol=1e-12, jacobian_dtype=np.float64)
    w = np.array([0.4, 0.6])
    t = c_rest + 0.1 * (ex[0] - c_rest)
    r, jac = solver.residual_jacobian(t, w)
    assert r.size == sh.n_edges + sh.n_hinges
    h = 1e-6
    for i, d in ((0, 0), (3, 2), (13, 1)):
        tp, tm = t.copy(), t.copy()
        tp[i, d] += h
        tm[i, d] -= h
        fd = (solver.residual_jacobian(tp, w)[0] - solver.residual_jacobian(tm, w)[0]) / (2 * h)
        assert np.abs(fd - jac[:, i, d]).max() < 1e-6 * np.abs(jac).max()
    res = solver.solve(np.array([0.0, 1.0]), c_rest)
    assert res.converged
    assert np.linalg.norm(res.t - ex[1]) <= 1e-8 * np.linalg.norm(ex[1])


# ------------------------------------------------------------------------------------------------
# 5. Paper Fig. 4: bend +-90 deg and twist +-180 deg, linear vs energy-based interpolation
# ------------------------------------------------------------------------------------------------


def _mean_rel(lengths, ref):
    return float(np.mean(np.abs(lengths - ref) / ref))


TUBE_LENGTH, TUBE_RADIUS, TUBE_M = 6.0, 0.25, 30


@pytest.fixture(scope="module")
def tube():
    x, tri = cylinder_surface(TUBE_LENGTH, TUBE_RADIUS, 48, 16, 2)
    lam, phi, mass = lb_eigenpairs(x, tri, TUBE_M)
    return x, tri, lam, phi, mass


def test_fig4_interpolation_preserves_lengths(tube):
    r"""Fig. 4: interpolate two severely deformed poses at w1 = 0.25, 0.5, 0.75.

    A slender capped round tube (length 6, radius 0.25, ``m = 30``) with the analytic bends
    by +-90 deg and twists by +-180 deg as examples. Metric: the mean relative edge-length
    error against the interpolated lengths of the (reduced) examples, ``l_w = sum_i w_i
    l(x(e_i))``, and against the rest lengths. The construction, the reasons for it and the
    measured ratios are in ``docs/design/interpolation.md``, "Fig. 4".

    Asserted: vs ``l_w`` ours <= 1/3 x linear at every w1 for both pairs; vs rest ours < 1/2 x
    linear at every w1 and <= 1/3 x linear at w1 = 0.5 (where the ideal shape, the rest tube,
    is exactly representable).  The numbers are printed.
    """
    x, tri, lam, phi, mass = tube
    c_rest = project(x, phi, lam, mass)
    sh = DiscreteShells(tri)
    assert sh.closed
    l_rest = sh.lengths(x)
    cases = (("bend +-90", bend, np.pi / 2), ("twist +-180", twist, np.pi))
    print(
        f"\nFig. 4, tube n = {x.shape[0]}, m = {TUBE_M}: mean relative length error (lin -> ours)"
    )
    for name, deform, amp in cases:
        poses = [deform(x, s * amp, TUBE_LENGTH) for s in (1.0, -1.0)]
        assert max(_mean_rel(sh.lengths(p), l_rest) for p in poses) < 0.025  # near-isometric
        ex = np.stack([project(p, phi, lam, mass) for p in poses])
        solver = TargetSolver(x, tri, lam, phi, c_rest, ex, tol=1e-6)
        l_ex = np.stack([sh.lengths(solver.positions(e)) for e in ex])
        row, row2 = [], []
        for w1 in (0.25, 0.5, 0.75):
            w = np.array([w1, 1.0 - w1])
            lin = solver.linear_interpolation(w)
            res = solver.solve(w, c_rest)  # the object's (rest) configuration as initial guess
            assert res.converged
            assert res.energy < solver.energy(lin, w)
            l_lin, l_ours = sh.lengths(solver.positions(lin)), sh.lengths(solver.positions(res.t))
            l_w = w @ l_ex
            f_lin, f_ours = _mean_rel(l_lin, l_w), _mean_rel(l_ours, l_w)
            e_lin, e_ours = _mean_rel(l_lin, l_rest), _mean_rel(l_ours, l_rest)
            row.append(
                f"w1={w1}: {f_lin:.4f} -> {f_ours:.4f} ({f_ours / f_lin:.2f}, {res.iterations} it)"
            )
            row2.append(f"w1={w1}: {e_lin:.4f} -> {e_ours:.4f} ({e_ours / e_lin:.2f})")
            assert f_ours <= f_lin / 3
            assert e_ours < e_lin / 2
            if w1 == 0.5:
                assert e_ours <= e_lin / 3
        print(f"  {name:12s} vs l_w:  " + " | ".join(row))
        print(f"  {name:12s} vs rest: " + " | ".join(row2))


# ------------------------------------------------------------------------------------------------
# 6. Newton mode: the exact second-order term, and 12 examples converged within the budget
# ------------------------------------------------------------------------------------------------


def _twelve_examples(x, phi, lam, mass):
    """The six of :func:`_examples` and six more (bends, twists and their compositions)."""
    poses = [bend(x, np.pi / 4), twist(x, np.pi / 2), bend(twist(x, -np.pi / 4), np.pi / 3)]
    poses += [twist(bend(x, np.pi / 5), np.pi / 3), bend(x, -np.pi / 6), twist(x, -np.pi / 3)]
    more = np.stack([project(p, phi, lam, mass) for p in poses])
    return np.concatenate([_examples(x, phi, lam, mass), more])


def test_second_order_term_is_the_exact_hessian(bar):
    """J^T J + S equals the central-difference Hessian of |r|^2 / 2 (no volume term)."""
    x, tri, lam, phi, mass, c_rest = _basis(bar, 6)
    ex = _examples(x, phi, lam, mass)[:3]
    solver = TargetSolver(x, tri, lam, phi, c_rest, ex, k_volume=0.0, jacobian_dtype=np.float64)
    w = np.array([0.3, 0.5, 0.2])
    t = solver.linear_interpolation(w) + 0.02 * np.random.default_rng(7).standard_normal(
        c_rest.shape
    )
    weights = solver.combined_reference(w).residual_weights()
    r, geo = solver.geometry.residual(t, weights)
    _, jac = solver.residual_jacobian(t, w)
    m = t.shape[0]
    jflat = jac.transpose(0, 2, 1).reshape(jac.shape[0], 3 * m)  # columns d*m + i
    model = jflat.T @ jflat + solver.second_order.matrix(t, geo, r, weights)
    h = 1e-6
    fd = np.empty((3 * m, 3 * m))
    for d in range(3):
        for i in range(m):
            tp, tm = t.copy(), t.copy()
            tp[i, d] += h
            tm[i, d] -= h
            fd[:, d * m + i] = (solver.gradient(tp, w) - solver.gradient(tm, w)).T.ravel() / (2 * h)
    assert np.abs(model - model.T).max() < 1e-12 * np.abs(model).max()
    assert np.abs(model - fd).max() < 1e-6 * np.abs(fd).max()
    # the second-order term is not small here: Gauss-Newton alone is off by much more
    assert np.abs(jflat.T @ jflat - fd).max() > 1e-2 * np.abs(fd).max()


def test_newton_mode_converges_within_the_budget_with_twelve_examples(bar):
    """With 12 disagreeing examples Gauss-Newton converges linearly; the Newton mode reaches
    the long-budget target within a few iterations (counts, not times)."""
    x, tri, lam, phi, mass, c_rest = _basis(bar, 14)
    ex = _twelve_examples(x, phi, lam, mass)
    solver = TargetSolver(x, tri, lam, phi, c_rest, ex, tol=1e-13, max_iter=500)
    w = np.full(12, 1.0 / 12)
    ref = solver.solve(w, c_rest)
    assert ref.converged and ref.iterations > 10  # Gauss-Newton: linear convergence
    scale = np.linalg.norm(ref.t - c_rest)
    solver.max_iter = 6
    newton = solver.solve(w, c_rest, second_order=True)
    gn = solver.solve(w, c_rest)
    assert newton.iterations <= 6
    excess = newton.energy - ref.energy
    assert excess <= 1e-12 * ref.energy
    assert gn.energy - ref.energy > 1e3 * max(excess, 1e-14 * ref.energy)
    # (the energy is flat at the minimum: t agrees to about the root of its round-off)
    assert np.linalg.norm(newton.t - ref.t) < 1e-5 * scale
    # one example: the Newton mode keeps the exact fixed point
    one = TargetSolver(x, tri, lam, phi, c_rest, ex[:1], tol=1e-13, max_iter=20)
    res = one.solve(np.ones(1), c_rest, second_order=True)
    assert res.converged
    assert np.linalg.norm(res.t - ex[0]) <= 1e-8 * np.linalg.norm(ex[0])


def test_newton_cg_converges_within_the_budget_with_twelve_examples(bar):
    """Newton-CG (J^T J-preconditioned CG on the exact Hessian, Hessian-vector products by
    differences of the gradient, no S formed) reaches the long-budget minimum within the
    5-iteration budget where Gauss-Newton is still far (counts, not times), and keeps the
    exact one-example fixed point."""
    x, tri, lam, phi, mass, c_rest = _basis(bar, 14)
    ex = _twelve_examples(x, phi, lam, mass)
    solver = TargetSolver(x, tri, lam, phi, c_rest, ex, tol=1e-13, max_iter=500)
    w = np.full(12, 1.0 / 12)
    ref = solver.solve(w, c_rest)
    solver.tol, solver.max_iter = 0.0, 0
    excess0 = solver.solve(w, c_rest).energy - ref.energy
    solver.max_iter = 5
    ncg = solver.solve(w, c_rest, newton_cg_steps=4)
    gn = solver.solve(w, c_rest)
    assert ncg.iterations == gn.iterations == 5
    left_cg = (ncg.energy - ref.energy) / excess0
    left_gn = (gn.energy - ref.energy) / excess0
    assert left_cg < 1e-8
    assert left_gn > 1e3 * max(left_cg, 1e-14)
    # fewer CG steps: between the two
    two = solver.solve(w, c_rest, newton_cg_steps=1)
    assert left_cg < (two.energy - ref.energy) / excess0 < left_gn
    one = TargetSolver(x, tri, lam, phi, c_rest, ex[:1], tol=1e-13, max_iter=50)
    start = ex[0] + 0.02 * np.abs(ex[0]).max() * np.random.default_rng(3).standard_normal(
        ex[0].shape
    )
    res = one.solve(np.ones(1), start, newton_cg_steps=4)
    assert res.converged
    assert np.linalg.norm(res.t - ex[0]) <= 1e-8 * np.linalg.norm(ex[0])
