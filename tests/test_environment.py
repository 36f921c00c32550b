"""The scene environment of issue 10: initial state, handle springs, tori, boxes, trigger
chains, wall friction and traction drags, from the forms to the scene files."""

import math

import dolfinx.fem
import numpy as np
import pytest
import ufl
from mpi4py import MPI

from fem_lb.body import SoftBody
from fem_lb.forms import contact, inertia, spring
from fem_lb.geometry import tet_volumes
from fem_lb.meshes.bars import cuboid_bar
from fem_lb.scene import Rotation, SceneError, Trigger, parse_scene
from fem_lb.simulation import Simulation

COMM = MPI.COMM_WORLD
RHO = 1000.0


def block(length=0.4, width=0.3, height=0.3, h=0.15):
    mesh = cuboid_bar(length, width, height, h=h, volume=True)
    return mesh.points, mesh.cells[0].data


def vertex_volumes(points, tets):
    vol = np.abs(tet_volumes(points, tets))
    return np.bincount(tets.ravel(), weights=np.repeat(vol / 4.0, 4), minlength=len(points))


def body_of(points, tets, **kwargs):
    args = {"material": "linear", "E": 1e5, "nu": 0.3, "rho": RHO} | kwargs
    return SoftBody(COMM, points, tets, **args)


def scene_of(text, tmp_path):
    import tomllib

    return parse_scene(tomllib.loads(text), tmp_path / "scene.toml")


# ------------------------------------------------------------------ gaps (UFL, by hand)
def torus_ref(x, c, a, R, r):
    a = np.asarray(a, float) / np.linalg.norm(a)
    d = x - c
    along = d @ a
    radial = np.linalg.norm(d - along[:, None] * a, axis=1)
    return np.hypot(radial - R, along) - r


def box_ref(x, c, Q, half):
    q = np.abs((x - c) @ Q) - half
    return np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)


def test_reference_gaps_at_hand_picked_points():
    pts = np.array([[2, 0, 0], [3, 0, 0], [0, 0, 0], [0, 0, 1], [2, 0, 1], [0, -1.5, 0.0]])
    want = [-0.5, 0.5, 1.5, math.sqrt(5) - 0.5, 0.5, 0.0]
    assert np.allclose(torus_ref(pts, np.zeros(3), (0, 0, 3), 2.0, 0.5), want, atol=1e-15)
    half = np.array([1.0, 2.0, 3.0])
    pts = np.array([[0, 0, 0], [2, 0, 0], [2, 3, 0], [0.5, 0, 0], [0, 0, -3.5], [2, 3, 5]])
    want = [-1.0, 1.0, math.sqrt(2), -0.5, 0.5, math.sqrt(6)]
    assert np.allclose(box_ref(pts, np.zeros(3), np.eye(3), half), want, atol=1e-15)
    Q = Rotation((0.0, 0.0, 1.0), 90.0).matrix()  # box x axis along world y
    assert np.allclose(Q @ [1, 0, 0], [0, 1, 0], atol=1e-15)
    got = box_ref(np.array([[0.0, 1.5, 0.0], [1.5, 0.0, 0.0]]), np.zeros(3), Q, half)
    assert np.allclose(got, [0.5, -0.5], atol=1e-15)


def _gap_at_nodes(gap_of, points, tets):
    """The UFL gap at the nodes of a mesh moved by an affine displacement, and the
    moved node positions."""
    body = body_of(points, tets)
    V, Q = body.V, body.potential.Q
    A = np.array([[1.3, 0.2, 0.0], [-0.1, 0.9, 0.4], [0.3, 0.0, 1.1]])
    b = np.array([-0.2, 0.1, 0.05])
    u = dolfinx.fem.Function(V)
    u.interpolate(lambda X: (A - np.eye(3)) @ X + b[:, None])
    g = dolfinx.fem.Function(Q)
    g.interpolate(dolfinx.fem.Expression(gap_of(u, body.mesh), Q.element.interpolation_points))
    x = Q.tabulate_dof_coordinates() @ A.T + b
    return g.x.array, x, body


def test_torus_and_box_gaps_of_the_forms():
    points, tets = block(1.0, 1.0, 1.0, 0.25)
    c, axis, R, r = np.array([0.3, -0.1, 0.2]), np.array([0.2, 0.1, 1.0]), 0.6, 0.2

    def torus(u, mesh):
        return contact.torus_gap(
            u, dolfinx.fem.Constant(mesh, c), dolfinx.fem.Constant(mesh, axis), R, r
        )

    g, x, _ = _gap_at_nodes(torus, points, tets)
    assert np.allclose(g, torus_ref(x, c, axis, R, r), atol=1e-12)
    Q = Rotation((1.0, 1.0, 0.0), 30.0).matrix()
    half = np.array([0.3, 0.2, 0.25])

    def box(u, mesh):
        return contact.box_gap(
            u, dolfinx.fem.Constant(mesh, c), dolfinx.fem.Constant(mesh, Q),
            dolfinx.fem.Constant(mesh, half),
        )  # fmt: skip

    g, x, _ = _gap_at_nodes(box, points, tets)
    ref = box_ref(x, c, Q, half)
    assert np.allclose(g, ref, atol=1e-12)
    assert COMM.allreduce(int((ref < 0).sum())) > 0  # some nodes inside the box


def test_contact_forces_finite_on_the_torus_axis_and_inside_a_box():
    """A boundary point on the torus axis, deep inside a box: finite residuals."""
    points, tets = block(1.0, 1.0, 1.0, 0.25)  # x in [0, 1], y, z in [-0.5, 0.5]
    body = body_of(points, tets)
    u, mesh = body.u, body.mesh
    const = lambda v: dolfinx.fem.Constant(mesh, np.asarray(v, dtype=np.float64))  # noqa: E731
    for energy in (
        contact.torus_contact_energy(
            u, const([0.5, 0.0, 0.0]), const([1.0, 0.0, 0.0]), const(0.3), const(0.1), 1e6
        ),
        contact.box_contact_energy(
            u, const([0.5, 0.0, 0.0]), const(np.eye(3)), const([0.6, 0.6, 0.6]), 1e6
        ),
    ):
        R = dolfinx.fem.assemble_vector(
            dolfinx.fem.form(ufl.derivative(energy, u, ufl.TestFunction(body.V)))
        )
        assert np.isfinite(R.array).all()
    R.scatter_reverse(dolfinx.la.InsertMode.add)
    # the box holds the whole body: the penalty pushes every face outward
    assert COMM.allreduce(float(np.abs(R.array).sum())) > 0


# ------------------------------------------------------------------ springs
def test_spring_energy_by_hand():
    points, tets = block()
    body = body_of(points, tets)
    sel = points[:, 0] > 0.3
    handle = np.array([0.7, 0.2, -0.1])
    body.add_spring(sel, handle, 50.0)
    u = 0.01 * np.sin(3.0 * points) + 0.02 * points[:, [1, 2, 0]]
    body.set_state(u)
    sp = body.potential.springs[0]
    sp.offset.value[:] = handle - sp.mean  # as prepare() sets it
    sp.scale.value = 1.0
    form = spring.spring_energy(
        body.u, sp.indicator, sp.anchor, sp.offset, sp.stiffness_c, sp.volume_c, scale=sp.scale
    )
    got = COMM.allreduce(dolfinx.fem.assemble_scalar(dolfinx.fem.form(form)))
    m = vertex_volumes(points, tets) * sel
    V = m.sum()
    mean = m @ points / V  # attached at rest (u0 = 0)
    want = 50.0 / (2 * V) * np.sum(m * np.sum((u - (handle - mean)) ** 2, axis=1))
    assert math.isclose(sp.volume, V, rel_tol=1e-12)
    assert np.allclose(sp.mean, mean, atol=1e-14)
    assert math.isclose(got, want, rel_tol=1e-12)


@pytest.mark.parametrize("assembly", ["fast", "ufl"])
def test_spring_static_fixed_point_is_exact(assembly):
    """Spring on every vertex + gravity: the equilibrium is the rigid translation
    u = h - X_mean + m g / k (no strain), whatever the material."""
    points, tets = block()
    body = body_of(points, tets, material="stable_neo_hookean", assembly=assembly)
    k, handle, g = 2e3, np.array([0.5, 0.1, 0.2]), np.array([0.0, 0.0, -9.81])
    body.add_gravity(g).add_spring(lambda p: np.ones(len(p), bool), handle, k)
    body.solve_static()
    vol = vertex_volumes(points, tets)
    mean = vol @ points / vol.sum()
    want = handle - mean + RHO * vol.sum() * g / k
    assert np.allclose(body.displacement(), want, atol=1e-9)


def test_spring_dynamics_match_the_discrete_oscillator():
    """A body-wide spring: backward Euler of m x'' = -k (x - d) for the rigid translation,
    step by step (and the window: after t_end the body coasts)."""
    points, tets = block()
    body = body_of(points, tets)
    k, h, d = 400.0, 0.01, np.array([0.05, 0.0, -0.02])
    vol = vertex_volumes(points, tets)
    mean = vol @ points / vol.sum()
    body.add_spring(lambda p: np.ones(len(p), bool), mean + d, k, t_end=0.1)
    m = RHO * vol.sum()
    x, v = np.zeros(3), np.zeros(3)
    for n in range(15):
        body.step(h)
        spring_on = (n + 0.5) * h < 0.1
        kk = k if spring_on else 0.0
        x_new = (m / h**2 * (x + h * v) + kk * d) / (m / h**2 + kk)
        x, v = x_new, (x_new - x) / h
        assert np.allclose(body.displacement(), x, atol=1e-10), n
    assert np.allclose(body.velocity(), v, atol=1e-8)


# ------------------------------------------------------------------ traction
def test_traction_total_force_is_traction_times_area():
    points, tets = block(0.4, 0.3, 0.2, 0.1)  # the face x = 0.4 has area 0.06
    f = np.array([2.0, -1.0, 0.5])
    for assembly in ("fast", "ufl"):
        body = body_of(points, tets, assembly=assembly)
        body.add_drag(lambda p: p[:, 0] > 0.4 - 1e-9, f, kind="traction")
        d = body.potential.drags[0]
        w = body.matrices.facet_weights(d.indicator)
        assert math.isclose(COMM.allreduce(float(w.sum())), 0.06, rel_tol=1e-12)
        d.scale.value = 1.0
        energy = inertia.traction_energy(
            body.u, d.force, scale=d.scale, indicator=inertia.patch_indicator(d.indicator)
        )
        b = dolfinx.fem.assemble_vector(
            dolfinx.fem.form(ufl.derivative(energy, body.u, ufl.TestFunction(body.V)))
        )
        b.scatter_reverse(dolfinx.la.InsertMode.add)
        n = body.V.dofmap.index_map.size_local
        total = COMM.allreduce(b.array[: 3 * n].reshape(-1, 3).sum(axis=0))
        assert np.allclose(-total, f * 0.06, rtol=1e-12, atol=1e-15)


# ------------------------------------------------------------------ scenes
BAR = """
[object]
generator = "cuboid_bar"
params = {length = 0.4, width = 0.3, height = 0.3, h = 0.15}
[material]
model = "stable_neo_hookean"
E = 1e5
rho = 1000.0
[output]
vtx = false
png = false
csv = false
"""


def sim_of(text, tmp_path, steps=None):
    if steps is not None:
        text += f"[time]\nh = 0.01\nsteps = {steps}\n"
    return Simulation(scene_of(BAR + text, tmp_path), COMM, cache_dir=False, progress=False)


def test_initial_pose_is_rigid_and_the_momentum_is_kept(tmp_path):
    text = """
[initial]
velocity = [1.0, -0.5, 0.25]
angular_velocity = [0.0, 2.0, 1.0]
translate = [0.3, 0.0, -0.2]
rotate = {axis = [1.0, 1.0, 0.0], degrees = 40.0}
"""
    sim = sim_of(text, tmp_path, steps=8)
    assert "initial" in sim.scene.active_terms() and sim.terms == []
    X, x = sim.points, sim.positions()
    vol = vertex_volumes(X, sim.tets)
    c0 = vol @ X / vol.sum()
    R = Rotation((1.0, 1.0, 0.0), 40.0).matrix()
    assert np.allclose(x, (X - c0) @ R.T + c0 + [0.3, 0.0, -0.2], atol=1e-14)
    e = sim.tets[:, [0, 1, 2, 3, 0, 1]], sim.tets[:, [1, 2, 3, 0, 2, 3]]
    assert np.allclose(np.linalg.norm(x[e[0]] - x[e[1]], axis=-1),
                       np.linalg.norm(X[e[0]] - X[e[1]], axis=-1), atol=1e-14)  # fmt: skip
    c = vol @ x / vol.sum()
    v0 = sim.body.velocity()
    assert np.allclose(v0, [1.0, -0.5, 0.25] + np.cross([0.0, 2.0, 1.0], x - c), atol=1e-14)
    p0 = vol @ v0  # linear momentum / rho (row sums of the consistent mass)
    assert np.allclose(p0, vol.sum() * np.array([1.0, -0.5, 0.25]), atol=1e-14)
    sim.run(out_dir=tmp_path / "out")
    assert np.allclose(vol @ sim.body.velocity(), p0, rtol=0, atol=1e-10 * np.abs(p0).max())
    assert np.allclose(sim.centroid(), c + sim.t * np.array([1.0, -0.5, 0.25]), atol=1e-10)
    # it spun: no longer the initial pose, still about its moving centroid
    assert np.abs(sim.positions() - x - sim.t * np.array([1.0, -0.5, 0.25])).max() > 1e-3


def test_body_dropped_on_a_torus_does_not_pass_through(tmp_path):
    """A cube falls at 1 m/s onto the tube of a hoop: it stops above the tube within the
    penalty estimate v sqrt(m / (kappa A)) (A: one element facet of the cube's bottom,
    a pessimistic contact area) and goes back up."""
    kappa = 1e7
    text = f"""
[initial]
velocity = [0.0, 0.0, -1.0]
[[tori]]
major_radius = 0.4
minor_radius = 0.1
axis = [0.0, 0.0, 1.0]
path = {{type = "linear", start = [-0.2, 0.0, -0.3]}}
kappa = {kappa}
"""
    # the cube [0, 0.4] x [-0.15, 0.15]^2 is centred over the tube at x = 0.2; its bottom
    # z = -0.15 is 0.05 above the tube's top
    sim = sim_of(text, tmp_path)
    assert sim.terms == ["tori"]
    vol = vertex_volumes(sim.points, sim.tets)
    m = RHO * vol.sum()
    facet = 0.5 * 0.2 * 0.15  # one boundary triangle of the h = 0.15 grid
    estimate = 1.0 * math.sqrt(m / (kappa * facet))
    worst, vz = 0.0, []
    for _ in range(25):
        sim.step(0.004)
        x = sim.positions()
        gap = torus_ref(x, np.array([-0.2, 0.0, -0.3]), (0, 0, 1), 0.4, 0.1)
        worst = min(worst, float(gap.min()))
        vz.append(float((vol @ sim.body.velocity())[2] / vol.sum()))
    assert worst < 0.0  # it touched
    assert -worst < estimate
    assert vz[-1] > 0.0  # and bounced


def test_plate_lowered_onto_a_block_compresses_it(tmp_path):
    """A plate moving down at 0.5 m/s presses a block onto the ground: its height
    shrinks by the plate's travel (less the contact penetrations), and the penetration
    stays within the penalty estimate sigma / kappa of the stress the plate applies."""
    kappa, E = 1e7, 1e5
    text = f"""
[ground]
height = -0.15
kappa = {kappa}
[[boxes]]
half_extents = [0.5, 0.5, 0.05]
path = {{type = "linear", start = [0.2, 0.0, 0.2], velocity = [0.0, 0.0, -0.5]}}
kappa = {kappa}
"""
    sim = sim_of(text, tmp_path)
    assert sim.terms == ["ground", "boxes"]
    for _ in range(30):
        sim.step(0.004)
    x = sim.positions()
    travel = 0.5 * sim.t  # 0.06 m: the plate's bottom is at z = 0.15 - travel
    bottom = 0.15 - travel
    height = float(x[:, 2].max() - x[:, 2].min())
    strain = (0.3 - height) / 0.3
    assert 0.15 < strain < 0.25  # the travel 0.06 over the height 0.3
    sigma = 3.0 * E * strain  # nu = 0.3 stiffens a laterally free block less than this
    penetration = float(x[:, 2].max()) - bottom
    assert penetration > 0.0 and penetration < sigma / kappa
    assert math.isclose(height, 0.3 - travel, abs_tol=2 * sigma / kappa)


def test_trigger_chain_logic():
    """A, B, C by ``from_set`` on a back-and-forth motion; without it the first trigger
    fires again on the way back."""
    chain = [
        Trigger("x", 1.0, "B", "up", from_set="A"),
        Trigger("x", 2.0, "C", "up", from_set="B"),
    ]
    loose = [Trigger("x", 1.0, "B", "up"), Trigger("x", 2.0, "C", "up")]
    path = [0.0, 0.5, 1.2, 0.8, 1.5, 2.5, 0.5, 1.5, 3.0, 0.0, 2.5]
    for triggers, want in ((chain, ["A", "B", "C"]), (loose, ["A", "B", "C", "B", "C", "B", "C"])):
        active, seen = "A", ["A"]
        for a, b in zip(path, path[1:], strict=False):
            for t in triggers:
                if t.fires(a, b, active):
                    active = t.example_set
                    seen.append(active)
        assert seen == want


def test_trigger_chain_in_a_simulation(tmp_path):
    """Three example sets switched A -> B -> C as the centroid, moving at 1 m/s (an
    initial velocity), crosses x = 0.225 and x = 0.255 in turn."""
    examples = "".join(
        f"""
[[examples]]
generator = "cuboid_bar"
params = {{length = 0.4, width = 0.3, height = 0.3, h = 0.15}}
deform = {{type = "twist", angle = {a}}}
set = "{s}"
"""
        for s, a in (("A", 10.0), ("B", 20.0), ("C", 30.0))
    )
    text = f"""
[shape_space]
m = 4
registration = "none"
{examples}
[initial]
velocity = [1.0, 0.0, 0.0]
[[triggers]]
when = {{centroid_axis = "x", crosses = 0.225, direction = "up", from_set = "A"}}
then = {{example_set = "B"}}
[[triggers]]
when = {{centroid_axis = "x", crosses = 0.255, direction = "up", from_set = "B"}}
then = {{example_set = "C"}}
[[triggers]]
when = {{centroid_axis = "x", crosses = 0.5, direction = "up", from_set = "B"}}
then = {{example_set = "A"}}
"""
    sim = sim_of(text, tmp_path)
    sets = []
    for _ in range(8):
        sim.step(0.01)
        sets.append(sim.interpolator.current_set)
    # centroid x = 0.2 + t: crosses 0.225 in step 3, 0.255 in step 6; never back to A
    assert [s for i, s in enumerate(sets) if i == 0 or sets[i - 1] != s] == ["A", "B", "C"]
    assert sim.switches == [(3, "B"), (6, "C")]


# ------------------------------------------------------------------ scene keys
@pytest.mark.parametrize(
    "text, match",
    [
        ("[initial]\nvelocity = [1, 2]\n", r"\[initial\] velocity: expected an array of 3"),
        ("[initial]\nrotate = {axis = [0, 0, 0], degrees = 5}\n", "axis must be nonzero"),
        ("[initial]\nspin = [0, 0, 1]\n", "unknown key 'spin'"),
        (
            "[[tori]]\nmajor_radius = 1\nminor_radius = 1\npath = {type = 'linear', "
            "start = [0, 0, 0]}\n",
            "minor_radius must be < 1",
        ),
        ("[[tori]]\nmajor_radius = 1\nminor_radius = 0.1\n", "missing required key 'path'"),
        (
            "[[boxes]]\nhalf_extents = [1, 0, 1]\npath = {type = 'linear', start = [0, 0, 9]}\n",
            "half_extents must be > 0",
        ),
        (
            "[[boxes]]\nhalf_extents = [1, 1, 1]\npath = {type = 'keyframes', times = [0, 0], "
            "positions = [[0, 0, 9], [0, 0, 8]]}\n",
            "strictly increasing",
        ),
        (
            "[[springs]]\nregion = {box = [[0, 0, 0], [1, 1, 1]]}\nstiffness = 0\n"
            "path = {type = 'linear', start = [0, 0, 0]}\n",
            "stiffness must be > 0",
        ),
        (
            "[[springs]]\nregion = {box = [[0, 0, 0], [1, 1, 1]]}\nstiffness = 1\nt_start = 1\n"
            "t_end = 0.5\npath = {type = 'linear', start = [0, 0, 0]}\n",
            "t_end must be > 1",
        ),
        ("[[walls]]\nnormal = [1, 0, 0]\nfriction = -0.1\n", "friction must be >= 0"),
        ("[[walls]]\nnormal = [1, 0, 0]\nslip_velocity = 0.01\n", "slip_velocity needs friction"),
        (
            "[[forces]]\nregion = {box = [[0, 0, 0], [1, 1, 1]]}\nforce = [1, 0, 0]\n"
            "kind = 'surface'\n",
            "kind = 'surface' is not one of 'body', 'traction'",
        ),
    ],
)
def test_new_keys_refused_in_one_line(tmp_path, text, match):
    with pytest.raises(SceneError, match=match) as err:
        scene_of(BAR + text, tmp_path)
    assert "\n" not in str(err.value) and str(tmp_path / "scene.toml") in str(err.value)


def test_trigger_from_set_must_be_a_set(tmp_path):
    ex = '[[examples]]\ngenerator = "cuboid_bar"\nset = "A"\n'
    for when, match in (("from_set = 'Z'", "from_set 'Z' is not an example set"),
                        ("from_set = 'A'", "is the set the trigger switches to")):  # fmt: skip
        text = (
            BAR + ex + "[[triggers]]\nwhen = {centroid_axis = 'x', crosses = 1, "
            f"{when}}}\nthen = {{example_set = 'A'}}\n"
        )
        with pytest.raises(SceneError, match=match):
            scene_of(text, tmp_path)


def test_new_keys_parse_round_trip_and_assemble(tmp_path):
    import tomli_w

    text = """
[initial]
velocity = [0.0, 0.0, -1.0]
rotate = {axis = [0, 0, 1], degrees = 10}
[[walls]]
normal = [1.0, 0.0, 0.0]
offset = -0.5
friction = 0.4
slip_velocity = 0.01
[[tori]]
major_radius = 1.0
minor_radius = 0.2
path = {type = "keyframes", times = [0.0, 1.0], positions = [[0, 0, -2], [0, 0, -3]]}
[[boxes]]
half_extents = [1.0, 1.0, 0.1]
rotate = {axis = [1, 0, 0], degrees = 5}
path = {type = "linear", start = [0.2, 0.0, 1.0], velocity = [0.0, 0.0, -0.1]}
[[forces]]
region = {box = [[0.39, -1, -1], [1, 1, 1]]}
force = [0.0, 10.0, 0.0]
kind = "traction"
[[springs]]
region = {box = [[-1, -1, -1], [0.1, 1, 1]]}
stiffness = 10.0
path = {type = "linear", start = [0.0, 0.0, 0.0], velocity = [0.0, 1.0, 0.0]}
t_end = 0.5
"""
    scene = scene_of(BAR + text, tmp_path)
    w = scene.walls[0]
    assert (w.friction, w.slip_velocity) == (0.4, 0.01)
    assert scene.forces[0].kind == "traction" and scene.springs[0].t_end == 0.5
    assert scene.tori[0].axis == (0.0, 0.0, 1.0) and scene.boxes[0].rotate.degrees == 5.0
    (tmp_path / "dump.toml").write_text(tomli_w.dumps(scene.to_dict()))
    from fem_lb.scene import load_scene

    assert load_scene(tmp_path / "dump.toml") == scene
    text_desc = scene.describe()
    assert "tori x1" in text_desc and "springs x1" in text_desc
    sim = Simulation(scene, COMM, cache_dir=False, progress=False)
    assert sim.terms == ["walls", "friction", "tori", "boxes", "forces", "springs"]
    sim.step(0.005)


def test_a_body_placed_inside_a_box_is_refused(tmp_path):
    text = """
[initial]
translate = [0.0, 0.0, 1.0]
[[boxes]]
half_extents = [1.0, 1.0, 0.1]
path = {type = "linear", start = [0.2, 0.0, 1.0]}
"""
    with pytest.raises(ValueError, match=r"starts .* inside \[\[boxes\]\] 0"):
        sim_of(text, tmp_path)
