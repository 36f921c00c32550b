"""Automatic correspondences and the registration gate (issue 9 item 3).

Per-mode correlation after registration with :func:`fem_lb.registration.automatic_correspondences`
(no bar-specific code), measured as :attr:`Registration.transfer_correlation` through a
vertex map that does not come from the method: cylinder -> cuboid by the radial map of
``tests/test_registration.py``; the creature re-posed by the nearest vertex of its unposed
mesh; the stools by the nearest vertex before the known scale and shift. Then the invariant:
a rest-shape example on another mesh and of another size keeps the clamped body at rest
within the meshes' discretisation difference (falling as both are refined), and
correspondences that cannot orient the modes are refused before the run. Serial and
``mpiexec -n 2`` (spectra and simulations on ``COMM_WORLD``; shapes built on every rank).
"""

from __future__ import annotations

import tomllib

import _reg_pairs as rp
import meshio
import numpy as np
import pytest
from mpi4py import MPI
from scipy.spatial import cKDTree

from fem_lb.geometry import from_arrays, from_meshio
from fem_lb.meshes import bars
from fem_lb.registration import AlignmentError, automatic_correspondences, register
from fem_lb.scene import parse_scene
from fem_lb.simulation import Simulation
from fem_lb.simulation.correspondences import bar_regions
from fem_lb.spectra import eigenpairs

from _mpi_helpers import shared_dir

COMM = MPI.COMM_WORLD
M = 14


def _table(name: str, rows: dict[str, np.ndarray]) -> str:
    lines = [f"{name}: transferred correlation per mode"]
    for k, v in rows.items():
        lines.append(f"  {k:>10}: min {v.min():.3f}  " + " ".join(f"{x:.3f}" for x in v))
    text = "\n".join(lines)
    if COMM.rank == 0:
        print("\n" + text)
    return text


def _registered(obj, ex, truth, pairs=None, spectra=None, **parts):
    if spectra is None:
        spectra = (
            eigenpairs(obj, M, complete_clusters=True),
            eigenpairs(ex, M + 8, complete_clusters=True),
        )
    if pairs is None:
        pairs, _ = automatic_correspondences(
            obj.vertices, ex.vertices, obj.corner_triangles, ex.corner_triangles, **parts
        )
    s_obj, s_ex = spectra
    return register(obj, s_obj, ex, s_ex, pairs, m=M, cache=False, vertex_map=truth, comm=COMM)


def test_cylinder_to_cuboid_without_bar_code():
    """Automatic >= 0.9 on every mode (measured 0.964; the bar slabs and sectors 0.941)."""
    cub = from_meshio(bars.cuboid_bar(4.0, 1.0, 1.0, h=0.2), name="cuboid")
    cyl0 = from_meshio(bars.cylinder_bar(4.0, 0.5, h=0.2), name="cylinder")
    cyl = from_arrays(1.6 * cyl0.vertices + np.array([1.0, -2.0, 0.5]), cyl0.triangles)
    yz = cub.vertices[:, 1:]
    r = np.linalg.norm(yz, axis=1)
    f = np.where(r > 0, np.abs(yz).max(axis=1) / np.where(r > 0, r, 1.0), 1.0)
    truth = cKDTree(cyl0.vertices).query(np.column_stack([cub.vertices[:, 0], yz * f[:, None]]))
    auto = _registered(cub, cyl, truth[1])
    regions = [bar_regions(x, 4.0, 0.5, 0.5) for x in (cub.vertices, cyl0.vertices)]
    slabs = [(a, b) for a, b in zip(*regions, strict=True) if a.size and b.size]
    bar = _registered(cub, cyl0, truth[1], pairs=slabs)
    text = _table(
        "cylinder -> cuboid",
        {"automatic": auto.transfer_correlation, "bar slabs": bar.transfer_correlation},
    )
    assert auto.transfer_correlation.min() >= 0.9, text
    assert bar.transfer_correlation.min() >= 0.9, text
    assert np.sum(np.abs(auto.transfer_correlation_before) < 0.5) >= 3, text  # not trivial


@pytest.fixture(scope="module")
def creatures():
    return rp.creature(0.13), rp.creature(0.1)


def test_creature_remeshed_and_reposed(creatures):
    """The creature of fused ellipsoids against itself meshed finer, re-posed (head nodded,
    front legs swung), rotated by 70 degrees, scaled by 1.7 and moved: >= 0.9 on every mode
    (measured 0.96)."""
    obj, ex0 = creatures
    ex = from_arrays(rp.repose(ex0.vertices), ex0.triangles, name="re-posed creature")
    truth = cKDTree(ex0.vertices).query(obj.vertices)[1]
    spectra = (
        eigenpairs(obj, M, complete_clusters=True),
        eigenpairs(ex, M + 8, complete_clusters=True),
    )
    reg = _registered(obj, ex, truth, spectra=spectra)
    # the generator's named parts (here: nearest ellipsoid), paired by name
    parts = {"parts_obj": _parts(obj.vertices), "parts_ex": _parts(ex0.vertices)}
    named = _registered(obj, ex, truth, spectra=spectra, **parts)
    text = _table(
        "creature -> re-posed creature",
        {"automatic": reg.transfer_correlation, "with parts": named.transfer_correlation},
    )
    assert reg.transfer_correlation.min() >= 0.9, text
    assert named.transfer_correlation.min() >= 0.9, text
    assert np.sum(np.abs(reg.transfer_correlation_before) < 0.9) >= 3, text
    pairs, _ = automatic_correspondences(obj.vertices, ex.vertices, **parts)
    for k, name in enumerate(sorted(rp.CREATURE_PARTS)):  # whole parts first, by name
        assert np.array_equal(pairs[k][0], parts["parts_obj"][name])
        assert np.array_equal(pairs[k][1], parts["parts_ex"][name])


def _parts(x: np.ndarray) -> dict[str, np.ndarray]:
    """Part name -> vertices of the creature (its nearest ellipsoid, unposed coordinates)."""
    d = [np.linalg.norm((x - np.array(c)) / np.array(r), axis=1)
         for c, r in rp.CREATURE_PARTS.values()]  # fmt: skip
    label = np.argmin(np.stack(d, axis=1), axis=1)
    return {name: np.flatnonzero(label == i) for i, name in enumerate(rp.CREATURE_PARTS)}


def test_stool_with_other_legs():
    """Round straight legs against square splayed ones, scaled by 1.7 and moved: >= 0.85 on
    every mode (measured 0.91); the same stool turned by 70 degrees about an oblique axis
    is refused as a symmetry (four legs: a quarter turn fits as well)."""
    obj = rp.stool(0.08, "round")
    ex0 = rp.stool(0.07, "box")
    ex = from_arrays(1.7 * ex0.vertices + np.array([1.0, 2.0, 3.0]), ex0.triangles)
    truth = cKDTree(ex0.vertices).query(obj.vertices)[1]
    reg = _registered(obj, ex, truth)
    text = _table("stool -> stool with other legs", {"automatic": reg.transfer_correlation})
    assert reg.transfer_correlation.min() >= 0.85, text
    with pytest.raises(AlignmentError, match=r"degrees apart fit equally well .*symmetry"):
        automatic_correspondences(obj.vertices, rp.rigid(ex0.vertices), obj.corner_triangles,
                                  ex0.corner_triangles)  # fmt: skip


def test_dissimilar_shapes_are_refused(creatures):
    """A creature is not a stool: one line naming the Chamfer distance."""
    obj = creatures[0]
    stool = rp.stool(0.1)
    with pytest.raises(AlignmentError, match=r"^ex: cannot register automatically: .*Chamfer"):
        automatic_correspondences(obj.vertices, stool.vertices, name="ex")


# ---------------------------------------------------------------------------------------
# the invariant: a rest-shape example keeps the body at rest
# ---------------------------------------------------------------------------------------
CLAMP = "[[dirichlet]]\nregion = { box = [[-0.01, -1.0, -1.0], [0.01, 1.0, 1.0]] }\n"


def _rest_scene(d, h_obj: float, h_ex: float, scale: float, corr: str = "") -> str:
    """The clamped bar with, as its one example, its rest shape as an OBJ of another mesh
    (``h_ex``) and size (``scale``), written by rank 0."""
    name = f"rest_{h_ex}_{scale}.obj"
    if COMM.rank == 0:
        s = from_meshio(bars.cuboid_bar(4.0, 1.0, 1.0, h=h_ex))
        meshio.write_points_cells(
            str(d / name), scale * s.vertices + 1.0, [("triangle", s.corner_triangles)]
        )
    COMM.barrier()
    return (
        '[object]\ngenerator = "cuboid_bar"\n'
        f"params = {{ length = 4.0, width = 1.0, height = 1.0, h = {h_obj} }}\n"
        "[material]\nE = 1.0e7\n[shape_space]\nm = 10\nalpha = 0.5\n"
        f'[[examples]]\nmesh = "{name}"\n{corr}'
        "[time]\nh = 0.005\nsteps = 20\n" + CLAMP
    )


def _boxes(boxes, scale: float) -> str:
    def box(lo, hi, s, example=True):
        lo = [round(float(v) * s + (1.0 if example else 0.0), 6) for v in lo]
        hi = [round(float(v) * s + (1.0 if example else 0.0), 6) for v in hi]
        return f"{{box = [{lo}, {hi}]}}"

    pairs = ", ".join(f"{{object = {box(lo, hi, 1, False)}, example = {box(lo, hi, scale)}}}"
                      for lo, hi in boxes)  # fmt: skip
    return f"correspondences = [{pairs}]\n"


def _max_motion(d, text: str) -> float:
    sim = Simulation(parse_scene(tomllib.loads(text), d / "rest.toml"), COMM, cache_dir=False,
                     progress=False)  # fmt: skip
    worst = 0.0
    for _ in range(sim.scene.time.n_steps):
        sim.step()
        worst = max(worst, float(np.abs(sim.displacement()).max()))
    return worst / 4.0  # of the body size


def test_rest_shape_example_keeps_the_body_at_rest(tmp_path):
    """Automatic correspondences, the example at half size on another mesh: the body moves
    at most 2 % of its size, less on finer meshes (measured 1.0 %, 0.79 %); user boxes that
    see every mode do as well; four slabs (blind to the bending pairs and the twist, which
    they leave in arbitrary orientation: the body was thrown 6.6 m) are refused before the
    run with one line."""
    d = shared_dir(tmp_path)
    coarse = _max_motion(d, _rest_scene(d, 0.5, 0.4, 0.5))
    fine = _max_motion(d, _rest_scene(d, 0.35, 0.25, 0.5))
    if COMM.rank == 0:
        print(f"\nrest-shape example: body moves {coarse:.4f} (h 0.5/0.4), {fine:.4f} (0.35/0.25)")
    assert coarse <= 0.02 and fine <= 0.02
    assert fine < 0.9 * coarse
    edges = np.linspace(-0.01, 4.01, 9)
    slabs = [([a, -1.0, -1.0], [b, 1.0, 1.0]) for a, b in zip(edges[:-1], edges[1:], strict=True)]
    sectors = [
        ([-0.01, 0.2, -1.0], [2.0, 1.0, 1.0]),
        ([-0.01, -1.0, 0.2], [2.0, 1.0, 1.0]),
        ([2.0, -1.0, -1.0], [4.01, -0.2, 1.0]),
        ([2.0, -1.0, -1.0], [4.01, 1.0, -0.2]),
    ]
    user = _max_motion(d, _rest_scene(d, 0.5, 0.4, 1.0, _boxes(slabs + sectors, 1.0)))
    if COMM.rank == 0:
        print(f"user boxes: {user:.4f}")
    assert user <= 0.02, user
    four = [
        ([a, -1.0, -1.0], [b, 1.0, 1.0]) for a, b in zip(edges[:-1:2], edges[2::2], strict=True)
    ]
    text = _rest_scene(d, 0.5, 0.4, 1.0, _boxes(four, 1.0))
    with pytest.raises(ValueError, match=r"\[examples\[0\]\]: the correspondences do not see "
                       r"eigenfunction\(s\) \[.*\] \(visibility 0\.\d\d < 0\.05"):  # fmt: skip
        Simulation(parse_scene(tomllib.loads(text), d / "four.toml"), COMM, cache_dir=False)


def test_degree_two_registration_uses_the_loads():
    """P2 spectra register through their P1 loads (the consistent projection of the
    indicators) and the registered spectrum carries the rotated loads: cylinder -> cuboid
    >= 0.9 on every mode at h = 0.35 (m = 10)."""
    cub = from_meshio(bars.cuboid_bar(4.0, 1.0, 1.0, h=0.35), name="cuboid")
    cyl = from_meshio(bars.cylinder_bar(4.0, 0.5, h=0.35), name="cylinder")
    s_cub = eigenpairs(cub, 10, degree=2, complete_clusters=True)
    s_cyl = eigenpairs(cyl, 18, degree=2, complete_clusters=True)
    pairs, _ = automatic_correspondences(
        cub.vertices, cyl.vertices, cub.corner_triangles, cyl.corner_triangles
    )
    yz = cub.vertices[:, 1:]
    r = np.linalg.norm(yz, axis=1)
    f = np.where(r > 0, np.abs(yz).max(axis=1) / np.where(r > 0, r, 1.0), 1.0)
    truth = cKDTree(cyl.vertices).query(np.column_stack([cub.vertices[:, 0], yz * f[:, None]]))
    reg = register(cub, s_cub, cyl, s_cyl, pairs, m=10, cache=False, vertex_map=truth[1])
    text = _table("P2 cylinder -> cuboid", {"automatic": reg.transfer_correlation})
    assert reg.transfer_correlation.min() >= 0.9, text
    assert np.allclose(reg.spectrum.loads, s_cyl.loads @ reg.rotation, rtol=0, atol=1e-14)
    assert np.min(reg.correlation) > 0.9
