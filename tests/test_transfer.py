"""Surface -> volume displacement transfer by the compact linear kernel (paper 5.3)."""

import os
import subprocess
import sys

import numpy as np
import pytest

from fem_lb.control import KernelTransfer
from fem_lb.geometry import from_meshio
from fem_lb.meshes.bars import cuboid_bar


@pytest.fixture(scope="module")
def bar():
    tet = cuboid_bar(length=2.0, width=0.5, height=0.5, h=0.125, volume=True)
    surface = from_meshio(tet, name="bar")
    return tet.points, surface


def test_surface_values_kept_and_partition_of_unity(bar):
    points, surface = bar
    T = KernelTransfer(points, surface.volume_vertices)
    d = np.random.default_rng(0).normal(size=(surface.n_vertices, 3))
    u = T(d)
    assert np.array_equal(u[surface.volume_vertices], d)
    # rows are convex combinations: constants and rigid translations are reproduced
    assert np.allclose(T.matrix.sum(axis=1), 1.0, rtol=1e-14)
    assert np.allclose(T(np.tile([0.3, -1.0, 2.0], (surface.n_vertices, 1))), [0.3, -1.0, 2.0])
    assert T.matrix.min() >= 0.0


def test_every_interior_vertex_is_reached(bar):
    points, surface = bar
    T = KernelTransfer(points, surface.volume_vertices)
    interior = np.setdiff1d(np.arange(points.shape[0]), surface.volume_vertices)
    assert interior.size > 0
    assert np.all(np.diff(T.matrix.indptr)[interior] >= 1)


def test_linear_field_interpolated_within_kernel_error(bar):
    """A linear field is averaged symmetrically: the error is below the kernel radius times
    the gradient (and zero on the surface)."""
    points, surface = bar
    T = KernelTransfer(points, surface.volume_vertices)
    grad = np.array([[0.1, 0.0, 0.0], [0.0, 0.2, 0.0], [0.0, 0.0, -0.1]])
    u = T(surface.vertices @ grad.T)
    err = np.abs(u - points @ grad.T).max()
    assert err < T.radius * np.abs(grad).max()


def test_too_small_radius_refused(bar):
    points, surface = bar
    with pytest.raises(ValueError, match="leaves interior vertices"):
        KernelTransfer(points, surface.volume_vertices, radius=1e-6)
    with pytest.raises(ValueError, match="index"):
        KernelTransfer(points, np.array([points.shape[0]]))


def _dense_kernel(points, surface_vertices, radius):
    """The plain kernel of one radius, every pair evaluated (the transfer before the
    neighbour cap)."""
    xs = points[surface_vertices]
    w = np.maximum(0.0, 1.0 - np.linalg.norm(points[:, None] - xs[None], axis=2) / radius)
    w[surface_vertices] = np.eye(len(surface_vertices))
    return w / w.sum(axis=1, keepdims=True)


def test_same_as_the_plain_kernel_where_the_cap_does_not_bind(bar):
    """Fewer surface vertices than ``max_neighbours`` in every kernel: the plain kernel,
    to round-off; the cap binds only where more are in range."""
    points, surface = bar
    vv = surface.volume_vertices
    T = KernelTransfer(points, vv)
    assert np.diff(T.matrix.indptr).max() < T.max_neighbours
    ref = _dense_kernel(points, vv, T.radius)
    assert np.abs(T.matrix.toarray() - ref).max() < 1e-15
    capped = KernelTransfer(points, vv, max_neighbours=16)
    counts = np.diff(capped.matrix.indptr)
    assert counts.max() == 16
    plain = np.diff(T.matrix.indptr) <= 16  # rows the cap leaves alone are unchanged
    diff = np.abs(capped.matrix.toarray() - ref).max(axis=1)
    assert diff[plain].max() < 1e-15 and diff[~plain].min() > 0


def test_weights_grow_linearly_in_a_thick_cube():
    """Deep vertices of a cube see the whole surface within the default radius; the
    weights per vertex stay below the cap under refinement."""
    per_vertex = []
    for h in (0.25, 0.125):
        tet = cuboid_bar(length=1.0, width=1.0, height=1.0, h=h, volume=True)
        s = from_meshio(tet)
        T = KernelTransfer(tet.points, s.volume_vertices, max_neighbours=128)
        assert np.allclose(T.matrix.sum(axis=1), 1.0, rtol=1e-14)
        per_vertex.append(T.matrix.nnz / len(tet.points))
    assert max(per_vertex) <= 128
    assert np.diff(T.matrix.indptr).max() == 128  # the cap binds at h = 0.125


def test_control_sits_below_the_body():
    """``fem_lb.control`` imports neither the body nor the simulation (not even indirectly)."""
    launcher = ("PMI_", "PMIX_", "MPI_", "MPICH_", "HYDRA_", "OMPI_")  # a fresh, serial process
    env = {k: v for k, v in os.environ.items() if not k.startswith(launcher)}
    code = (
        "import sys, fem_lb, fem_lb.control; "
        "print(sorted(m for m in sys.modules if m.split('.')[:2] in "
        "(['fem_lb', 'body'], ['fem_lb', 'simulation'])))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env
    )
    assert out.stdout.strip() == "[]", out.stdout
