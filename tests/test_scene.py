"""Scene files (fem_lb.scene): the example scenes, every validation rule, round trip."""

import dataclasses
import json
import math
import re
import tomllib
from pathlib import Path

import fem_lb  # noqa: F401  (first: dolfinx_solver before mpi4py; conftest does it too)

# isort: split
import numpy as np
import pytest
from mpi4py import MPI

from fem_lb import scene as sc
from fem_lb.scene import SceneError, load_scene

ROOT = Path(__file__).resolve().parents[1]
SCENES = ROOT / "scenes"

BAR = """
[object]
generator = "cuboid_bar"
params = { length = 4.0, width = 1.0, height = 1.0, h = 0.25 }
"""


@pytest.fixture
def tmp(tmp_path: Path) -> Path:
    """A directory of this rank's own (ranks of an MPI run share ``tmp_path``)."""
    d = tmp_path / f"rank{MPI.COMM_WORLD.rank}"
    d.mkdir(parents=True, exist_ok=True)
    return d


def write(d: Path, text: str, name: str = "scene.toml") -> Path:
    path = d / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def bad(d: Path, text: str, match: str) -> SceneError:
    """Assert that loading ``text`` raises a SceneError matching ``match``; return it."""
    with pytest.raises(SceneError, match=match) as info:
        load_scene(write(d, text))
    assert "\n" not in str(info.value)
    return info.value


# ------------------------------------------------------------------------------------
# the example scenes
# ------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "name", ["bar_gravity", "bar_twist", "bar_ground", "bar_damped", "block_slide"]
)
def test_example_scenes_load(name):
    s = load_scene(SCENES / f"{name}.toml")
    assert s.name == name
    assert s.object.source.generator == "cuboid_bar"
    assert s.gravity is not None and s.gravity.g == (0.0, 0.0, -9.81)
    assert s.output.dir == Path("out") / name
    text = s.describe()
    assert name in text and "gravity" in text.split("inactive")[0]


def test_bar_gravity_has_no_examples():
    s = load_scene(SCENES / "bar_gravity.toml")
    assert s.examples == () and "examples" not in s.active_terms()
    assert s.ground is None and len(s.dirichlet) == 1
    assert s.dirichlet[0].region.contains(
        np.array([[0.0, 0.3, -0.5], [0.5, 0.0, 0.0]])
    ).tolist() == [
        True,
        False,
    ]


def test_bar_twist_example():
    s = load_scene(SCENES / "bar_twist.toml")
    assert s.shape_space.m == 14 and s.shape_space.alpha > 0
    (ex,) = s.examples
    assert ex.source.deform == sc.Deform("twist", angle=90.0, axis="x")
    assert ex.mode == "absolute" and ex.set == "default" and s.initial_set == "default"
    assert ex.source.kwargs()["length"] == 4.0 and "volume" not in ex.source.kwargs()
    assert "examples" in s.active_terms() and "dirichlet" in s.active_terms()


def test_bar_ground_obstacles():
    s = load_scene(SCENES / "bar_ground.toml")
    assert s.ground is not None and s.ground.height == -1.5 and s.ground.friction == 0.3
    (sphere,) = s.spheres
    np.testing.assert_allclose(sphere.path.position(1.0), sphere.path.start)
    assert s.solver["snes_max_it"] == 60 and s.dirichlet == ()
    assert {"ground", "spheres"} <= set(s.active_terms())


def test_generators_are_not_called(tmp, monkeypatch):
    def cuboid_bar(length=4.0, width=1.0, height=1.0, *, h=0.25, order=1, volume=False):
        raise AssertionError("called at parse time")

    monkeypatch.setitem(sc.GENERATORS, "cuboid_bar", cuboid_bar)
    load_scene(SCENES / "bar_twist.toml")


# ------------------------------------------------------------------------------------
# the error cases, one message each
# ------------------------------------------------------------------------------------
def test_unknown_key_lists_valid_keys(tmp):
    e = bad(tmp, BAR + "[ground]\nhieght = 0.0\n", r"\[ground\] unknown key 'hieght'")
    assert str(e).endswith("valid keys: friction, height, kappa, slip_velocity")
    assert str(e).startswith(str(tmp / "scene.toml") + ":")


def test_unknown_nested_key_and_section(tmp):
    bad(
        tmp,
        BAR + "[[spheres]]\nradius = 1.0\npath = {type='linear', start=[0,0,0], speed=1}\n",
        r"\[spheres\[0\]\.path\] unknown key 'speed'; valid keys: start, type, velocity",
    )
    bad(tmp, BAR + "[grund]\n", r"unknown section \[grund\]; valid sections: boxes, dirichlet, ")


def test_wrong_type(tmp):
    bad(tmp, BAR + '[material]\nE = "soft"\n', r"\[material\] E: expected a float, got a string")


def test_bool_for_int(tmp):
    bad(tmp, BAR + "[time]\nsteps = true\n", r"\[time\] steps: expected an integer, got a boolean")
    bad(tmp, BAR + "[shape_space]\nm = 4.0\n", r"m: expected an integer, got a float")


def test_int_accepted_for_float(tmp):
    s = load_scene(write(tmp, BAR + "[material]\nE = 100000\n[time]\nh = 1\nduration = 3\n"))
    assert isinstance(s.material.E, float) and s.material.E == 1e5
    assert isinstance(s.time.h, float) and s.time.n_steps == 3


def test_missing_mesh_file_names_resolved_path(tmp):
    write(tmp, '[object]\nmesh = "../meshes/nope.msh"\n', "sub/scene.toml")
    expected = (tmp / "meshes" / "nope.msh").resolve()
    with pytest.raises(SceneError, match=rf"file not found: {re.escape(str(expected))}"):
        load_scene(tmp / "sub" / "scene.toml")


def test_negative_h(tmp):
    bad(tmp, BAR + "[time]\nh = -0.01\n", r"\[time\] h must be > 0, got -0\.01")


def test_nu_half(tmp):
    bad(tmp, BAR + "[material]\nnu = 0.5\n", r"\[material\] nu must be < 0\.5, got 0\.5")


def test_both_duration_and_steps(tmp):
    bad(
        tmp,
        BAR + "[time]\nduration = 1.0\nsteps = 10\n",
        r"\[time\] give either 'duration' or 'steps', not both",
    )


def test_unknown_generator(tmp):
    bad(
        tmp,
        '[object]\ngenerator = "sphere"\n',
        r"\[object\] unknown generator 'sphere'; valid generators: .*cuboid_bar, cylinder_bar, ",
    )


def test_generator_param_not_in_signature(tmp):
    bad(
        tmp,
        '[object]\ngenerator = "cuboid_bar"\nparams = { radius = 0.5 }\n',
        r"\[object\.params\] unknown key 'radius'; valid keys: h, height, length, order, width$",
    )
    # the loader chooses volume=True/False itself
    bad(tmp, '[object]\ngenerator = "cylinder_bar"\nparams = { volume = true }\n', "'volume'")
    bad(tmp, BAR.replace("h = 0.25", "h = 0.25, order = 2"), r"order must be 1 for the object")


def test_trigger_unknown_set(tmp):
    bad(
        tmp,
        BAR
        + '[[examples]]\ngenerator = "cuboid_bar"\nset = "bird"\n'
        + '[[triggers]]\nwhen = {centroid_axis = "z", crosses = 1.0}\n'
        + 'then = {example_set = "fish"}\n',
        r"\[triggers\[0\]\.then\] example_set 'fish' is not an example set; sets: bird",
    )


def test_keyframes_not_increasing(tmp):
    bad(
        tmp,
        BAR
        + "[[spheres]]\nradius = 0.3\n"
        + "path = {type = 'keyframes', times = [0.0, 1.0, 1.0], "
        + "positions = [[0,0,0], [1,0,0], [2,0,0]]}\n",
        r"\[spheres\[0\]\.path\] times must be strictly increasing",
    )
    bad(
        tmp,
        BAR
        + "[[spheres]]\nradius = 0.3\n"
        + "path = {type = 'keyframes', times = [0.0, 1.0], positions = [[0,0,0]]}\n",
        r"positions: 1 entries for 2 times",
    )


def test_toml_syntax_error_has_line(tmp):
    e = bad(
        tmp, BAR + "[time]\nh = = 0.1\n", r"scene\.toml:6: TOML syntax error: .*line 6, column 5"
    )
    assert str(e).startswith(str(tmp / "scene.toml"))


def test_missing_required(tmp):
    bad(tmp, "[time]\nh = 0.01\n", r"missing required section \[object\]")
    bad(tmp, "[object]\n", r"\[object\] needs exactly one of 'mesh' or 'generator'")
    bad(tmp, BAR + "[[walls]]\noffset = 1.0\n", r"\[walls\[0\]\] missing required key 'normal'")
    bad(tmp, BAR + "[[walls]]\nnormal = [0, 0, 0]\n", r"normal must be nonzero")
    bad(tmp, BAR + "[[forces]]\nforce = [0, 0, 1]\n", r"\[forces\[0\]\] missing required key")
    bad(tmp, BAR + "[ground]\nkappa = 0.0\n", r"\[ground\] kappa must be > 0")
    bad(tmp, BAR + "[examples]\n", r"expected an array of tables \(\[\[examples\]\]\)")


def test_example_rules(tmp):
    ex = BAR + '[[examples]]\ngenerator = "cuboid_bar"\n'
    bad(tmp, ex + "mode = 'relative'\n", r"mode = 'relative' needs a 'rest' table")
    bad(tmp, ex + "rest = {generator = 'cuboid_bar'}\n", r"'rest' is only used with")
    bad(tmp, ex + "deform = {type = 'shear'}\n", r"unknown deform type 'shear'; valid types: bend")
    bad(tmp, ex + "deform = {type = 'twist', angle = 1, factor = 2}\n", r"valid keys: angle, ")
    bad(tmp, ex + "deform = {type = 'bend', angle = 1, axis = 'x'}\n", r"axis = 'x' is not one")
    bad(tmp, ex + "mode = 'sideways'\n", r"mode = 'sideways' is not one of 'absolute'")
    s = load_scene(
        write(
            tmp,
            ex
            + "mode = 'relative'\nrest = {generator = 'cylinder_bar', params = {radius = 0.4}}\n"
            + "deform = {type = 'scale', factor = 2}\n",
        )
    )
    assert s.examples[0].rest.generator == "cylinder_bar"
    assert s.examples[0].source.deform.factor == (2.0, 2.0, 2.0)


def test_shape_space_rules(tmp):
    bad(
        tmp,
        BAR + "[shape_space]\ntransfer = 'volumetric'\nkernel_radius = 0.1\n",
        r"kernel_radius only applies to transfer = 'kernel'",
    )
    bad(tmp, BAR + "[shape_space]\nregistration = 'icp'\n", r"registration = 'icp' is not one")
    bad(tmp, BAR + "[shape_space]\ninitial_set = 'x'\n", r"initial_set 'x' is not an example set")


# ------------------------------------------------------------------------------------
# semantics
# ------------------------------------------------------------------------------------
def test_no_ground_is_none_and_defaults(tmp):
    s = load_scene(write(tmp, BAR))
    assert s.ground is None and s.gravity is None
    assert s.walls == s.spheres == s.forces == s.dirichlet == s.triggers == s.examples == ()
    assert s.tori == s.boxes == s.springs == () and s.initial is None
    assert s.active_terms() == ("elasticity", "inertia")
    assert s.material == sc.Material() and s.time == sc.Time() and s.time.n_steps == 200
    assert s.output.dir == Path("out/scene") and s.initial_set is None
    assert "inactive: gravity, ground" in s.describe()


def test_paths_relative_to_scene_file(tmp):
    (tmp / "meshes").mkdir()
    (tmp / "meshes" / "bar.msh").write_text("not read at parse time\n")
    (tmp / "meshes" / "ex.obj").write_text("")
    (tmp / "sel").mkdir()
    (tmp / "sel" / "end.txt").write_text("# clamped\n0 1 2\n5\n")
    path = write(
        tmp,
        '[object]\nmesh = "../meshes/bar.msh"\n'
        '[[examples]]\nmesh = "../meshes/ex.obj"\n'
        'correspondences = [{object = {vertices = "../sel/end.txt"}, '
        "example = {box = [[0,0,0],[1,1,1]]}}]\n"
        '[[dirichlet]]\nregion = {vertices = "../sel/end.txt"}\n',
        "scenes/scene.toml",
    )
    s = load_scene(path)
    assert s.object.source.path == (tmp / "meshes" / "bar.msh").resolve()
    assert s.examples[0].source.path == (tmp / "meshes" / "ex.obj").resolve()
    region = s.dirichlet[0].region
    assert region.vertices == (tmp / "sel" / "end.txt").resolve()
    assert region.indices().tolist() == [0, 1, 2, 5]
    assert s.examples[0].correspondences[0].object == region
    (tmp / "sel" / "bad.txt").write_text("1 -2\n")
    bad(tmp, BAR + '[[dirichlet]]\nregion = {vertices = "sel/bad.txt"}\n', r"must be >= 0")
    bad(tmp, '[object]\nmesh = "sel/end.txt"\n', r"unsupported mesh format '\.txt'")
    (tmp / "sel" / "empty.txt").write_text("# nothing\n")
    bad(tmp, BAR + '[[dirichlet]]\nregion = {vertices = "sel/empty.txt"}\n', r"no vertex indices")


def test_regions_and_triggers(tmp):
    text = (
        BAR
        + '[[examples]]\ngenerator = "cuboid_bar"\nset = "bird"\n'
        + '[[examples]]\ngenerator = "cylinder_bar"\nset = "fish"\n'
        + '[[regions]]\nname = "left"\nbox = [[0,-1,-1],[2,1,1]]\nexamples = [1]\n'
        + '[[regions]]\nname = "right"\nbox = [[2,-1,-1],[4,1,1]]\nexamples = "bird"\n'
        + "local_eigenfunctions = true\n"
        + '[[triggers]]\nwhen = {centroid_axis = "z", crosses = 2.0, direction = "up"}\n'
        + 'then = {example_set = "fish"}\n'
    )
    s = load_scene(write(tmp, text))
    assert s.example_sets == {"bird": (0,), "fish": (1,)} and s.initial_set == "bird"
    assert [r.indices for r in s.regions] == [(1,), (0,)]
    assert s.regions[1].local_eigenfunctions and s.regions[1].examples == "bird"
    assert s.triggers[0] == sc.Trigger("z", 2.0, "fish", "up")
    bad(tmp, text.replace("examples = [1]", "examples = [2]"), r"index 2 out of range 0\.\.1")
    bad(tmp, text.replace('"right"', '"left"'), r"region name 'left' is used twice")


def test_forces_and_time(tmp):
    force = BAR + "[[forces]]\nregion = {box = [[3,-1,-1],[4,1,1]]}\nforce = [0, 0, 500]\n"
    s = load_scene(write(tmp, force + "t_start = 0.1\nt_end = 0.3\n[time]\nsteps = 7\n"))
    assert s.forces[0].force == (0.0, 0.0, 500.0) and s.forces[0].t_end == 0.3
    assert s.time.n_steps == 7 and s.time.duration is None and math.isclose(s.time.t_end, 0.035)
    assert load_scene(write(tmp, force)).forces[0].t_end == math.inf
    bad(tmp, force + "t_start = 0.3\nt_end = 0.3\n", r"t_end must be > 0\.3, got 0\.3")
    bad(tmp, force + "t_start = -1.0\n", r"t_start must be >= 0")


def test_solver_options(tmp):
    s = load_scene(write(tmp, BAR + "[solver]\nsnes_rtol = 1e-10\nksp_type = 'gmres'\n"))
    assert dict(s.solver) == {"snes_rtol": 1e-10, "ksp_type": "gmres"}
    bad(tmp, BAR + "[solver]\nsnes = {rtol = 1}\n", r"\[solver\] snes: expected a string, ")
    bad(tmp, BAR + '[solver]\n"-snes_rtol" = 1\n', r"is not a PETSc option name")


def test_solver_refresh_ratio(tmp):
    s = load_scene(write(tmp, BAR + "[solver]\nrefresh_ratio = 0.3\nsnes_rtol = 1e-6\n"))
    assert s.refresh_ratio == 0.3 and dict(s.solver) == {"snes_rtol": 1e-6}
    assert "solver: refresh_ratio=0.3, snes_rtol=1e-06" in s.describe()
    s = load_scene(write(tmp, BAR + "[solver]\nrefresh_ratio = 'none'\n"))
    assert s.refresh_ratio == sc.FULL_NEWTON and dict(s.solver) == {}
    assert load_scene(write(tmp, BAR)).refresh_ratio is None  # the body's default
    for value in ("1.0", "0", "-0.5"):
        bad(
            tmp,
            BAR + f"[solver]\nrefresh_ratio = {value}\n",
            r"refresh_ratio must be a float in \(0, 1\)",
        )
    bad(tmp, BAR + "[solver]\nrefresh_ratio = 'full'\n", r"expected a float in \(0, 1\) or 'none'")
    bad(tmp, BAR + "[solver]\nrefresh_ratio = true\n", r"or 'none', got a boolean")
    bad(tmp, BAR + "[solver]\nfem_lb_snes_snes_rtol = 1\n", r"without the prefix 'fem_lb_snes_'")


def test_solver_velocity_tol(tmp):
    s = load_scene(write(tmp, BAR + "[solver]\nvelocity_tol = 1e-4\nrefresh_ratio = 0.3\n"))
    assert s.velocity_tol == 1e-4 and s.refresh_ratio == 0.3 and dict(s.solver) == {}
    assert "solver: refresh_ratio=0.3, velocity_tol=0.0001" in s.describe()
    assert s.to_dict()["solver"] == {"refresh_ratio": 0.3, "velocity_tol": 1e-4}
    assert load_scene(write(tmp, BAR + "[solver]\nvelocity_tol = 'none'\n")).velocity_tol == "none"
    assert load_scene(write(tmp, BAR + "[solver]\nvelocity_tol = 0\n")).velocity_tol == 0.0
    assert load_scene(write(tmp, BAR)).velocity_tol is None  # the body's default
    for value in ("-1e-5", "nan", "inf"):
        bad(tmp, BAR + f"[solver]\nvelocity_tol = {value}\n", r"velocity_tol must be a float >= 0")
    bad(
        tmp,
        BAR + "[solver]\nvelocity_tol = 'off'\n",
        r"velocity_tol: expected a float >= 0 or 'none'",
    )


def test_solver_time_error_ratio(tmp):
    s = load_scene(write(tmp, BAR + "[solver]\ntime_error_ratio = 0.1\n"))
    assert s.time_error_ratio == 0.1 and dict(s.solver) == {}
    assert "solver: time_error_ratio=0.1" in s.describe()
    assert s.to_dict()["solver"] == {"time_error_ratio": 0.1}
    off = load_scene(write(tmp, BAR + "[solver]\ntime_error_ratio = 'none'\n"))
    assert off.time_error_ratio == "none"
    assert load_scene(write(tmp, BAR)).time_error_ratio is None  # the body's default
    bad(tmp, BAR + "[solver]\ntime_error_ratio = -0.1\n", r"time_error_ratio must be a float >= 0")


def test_damping_friction_and_moving_dirichlet(tmp):
    text = BAR + "[material]\nmass_damping = 0.5\nstiffness_damping = 2e-3\n"
    s = load_scene(write(tmp, text))
    assert (s.material.mass_damping, s.material.stiffness_damping) == (0.5, 2e-3)
    assert s.material.damped and s.active_terms() == ("elasticity", "inertia", "damping")
    assert "damping a_m=0.5/s a_k=0.002 s" in s.describe()
    assert not sc.Material().damped
    bad(tmp, BAR + "[material]\ndamping = 0.1\n", r"damping: use mass_damping \(a_m, 1/s\)")
    bad(tmp, BAR + "[material]\nmass_damping = -1\n", r"mass_damping must be >= 0")
    s = load_scene(write(tmp, BAR + "[ground]\nfriction = 0.4\nslip_velocity = 0.01\n"))
    assert s.ground == sc.Ground(friction=0.4, slip_velocity=0.01)
    from fem_lb.body import DEFAULT_SLIP_VELOCITY

    assert sc.Ground().slip_velocity == DEFAULT_SLIP_VELOCITY
    bad(tmp, BAR + "[ground]\nslip_velocity = 0.01\n", r"slip_velocity needs friction > 0")
    bad(tmp, BAR + "[ground]\nfriction = 0.4\nslip_velocity = 0\n", r"slip_velocity must be > 0")
    clamp = "[[dirichlet]]\nregion = {box = [[0,-1,-1],[0,1,1]]}\n"
    s = load_scene(write(tmp, BAR + clamp + "value = [0, 0, 0.1]\nvelocity = [1, 0, 0]\n"))
    (d,) = s.dirichlet
    assert d.value == (0.0, 0.0, 0.1) and d.velocity == (1.0, 0.0, 0.0)
    np.testing.assert_allclose(d.displacement(0.5), [0.5, 0.0, 0.1])
    assert load_scene(write(tmp, BAR + clamp)).dirichlet[0].velocity == (0.0, 0.0, 0.0)
    bad(tmp, BAR + clamp + "velocity = [1, 0]\n", r"velocity: expected an array of 3 floats")


def test_immutable():
    s = load_scene(SCENES / "bar_ground.toml")
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.ground.height = 0.0  # type: ignore[misc]
    with pytest.raises(TypeError):
        s.solver["snes_rtol"] = 1.0  # type: ignore[index]
    assert hash(s) == hash(load_scene(SCENES / "bar_ground.toml"))


def test_round_trip(tmp):
    tomli_w = pytest.importorskip("tomli_w")
    text = (
        BAR
        + "surface_h = 0.2\n"
        + '[[examples]]\ngenerator = "cuboid_bar"\nparams = {h = 0.3}\n'
        + "deform = {type = 'bend', angle = -45, axis = 'z'}\nset = 'a'\n"
        + "[[spheres]]\nradius = 0.3\npath = {type = 'keyframes', times = [0, 1], "
        + "positions = [[0,0,0], [1,0,0]]}\n"
        + "[[walls]]\nnormal = [1, 0, 0]\noffset = -1\n"
        + "[[forces]]\nregion = {box = [[3,-1,-1],[4,1,1]]}\nforce = [0, 0, 5]\n"
        + "[[triggers]]\nwhen = {centroid_axis = 'x', crosses = 1}\nthen = {example_set = 'a'}\n"
        + "[time]\nsteps = 3\n[solver]\nsnes_linesearch_type = 'bt'\nrefresh_ratio = 0.3\n"
        + "[output]\ndir = 'results'\n"
        + "[material]\nmass_damping = 0.5\nstiffness_damping = 1e-3\n"
        + "[ground]\nfriction = 0.4\nslip_velocity = 0.01\n"
        + "[[dirichlet]]\nregion = {box = [[0,-1,-1],[0,1,1]]}\nvelocity = [0.1, 0, 0]\n"
    )
    scenes = ("bar_gravity", "bar_twist", "bar_ground", "bar_damped", "block_slide")
    names = ["scene.toml", *(f"{n}.toml" for n in scenes)]
    for name in names:
        s = load_scene(write(tmp, text) if name == "scene.toml" else SCENES / name)
        path = write(tmp, tomli_w.dumps(s.to_dict()), f"copy/{name}")
        assert load_scene(path) == s


def test_deform_geometry():
    L = 4.0
    p = np.array([[0.0, 0.5, 0.0], [L, 0.5, 0.0], [L / 2, 0.0, 0.5]])
    q = sc.Deform("twist", angle=90.0, axis="x").apply(p, L)
    np.testing.assert_allclose(
        q, [[0, 0.5, 0], [L, 0, 0.5], [L / 2, -0.5 * 2**-0.5, 0.5 * 2**-0.5]], atol=1e-12
    )
    # bend by 90 deg about y: the axis becomes a quarter circle of length L towards -z
    axis = np.column_stack([np.linspace(0, L, 201), np.zeros(201), np.zeros(201)])
    b = sc.Deform("bend", angle=90.0, axis="y").apply(axis, L)
    R = L / (np.pi / 2)
    np.testing.assert_allclose(b[-1], [R, 0, -R], atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(np.diff(b, axis=0), axis=1).sum(), L, rtol=1e-4)
    top = sc.Deform("bend", angle=90.0, axis="z").apply(np.array([[L, -0.5, 0.0]]), L)
    np.testing.assert_allclose(top, [[R + 0.5, R, 0.0]], atol=1e-12)
    s = sc.Deform("scale", factor=(2.0, 1.0, 0.5)).apply(p, L)
    np.testing.assert_allclose(s, p * [2.0, 1.0, 0.5])


def test_keyframe_path():
    path = sc.KeyframePath((0.0, 1.0, 3.0), ((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (1.0, 2.0, 0.0)))
    np.testing.assert_allclose(path.position(0.5), [0.5, 0, 0])
    np.testing.assert_allclose(path.position(2.0), [1, 1, 0])
    np.testing.assert_allclose(path.position(-1.0), [0, 0, 0])
    np.testing.assert_allclose(path.position(9.0), [1, 2, 0])


def test_names_match_the_library(tmp):
    from fem_lb.forms.elasticity import MODELS
    from fem_lb.registration import METHODS

    materials = sc.rules_of(sc.Material, "model").options  # the live registry's names
    assert set(materials) <= set(MODELS)  # MODELS also has aliases
    assert set(sc.REGISTRATIONS) == {"none", *METHODS}
    from fem_lb.body import DEFAULT_SLIP_VELOCITY, SNES_PREFIX

    assert sc.Ground().slip_velocity == DEFAULT_SLIP_VELOCITY
    # the body's SNES prefix is the one refused (and named) in [solver] keys
    bad(
        tmp,
        BAR + f"[solver]\n{SNES_PREFIX}ksp_type = 'cg'\n",
        rf"\[solver\] '{SNES_PREFIX}ksp_type': write options without the prefix '{SNES_PREFIX}'",
    )


def test_masked_regions_and_example_region(tmp):
    """``local_eigenfunctions = false`` (the default: masked on the global basis) and the
    counterpart region on the examples' meshes; round trip."""
    text = (
        BAR
        + '[[examples]]\ngenerator = "cuboid_bar"\nparams = {h = 0.3}\n'
        + '[[regions]]\nname = "left"\nbox = [[0,-1,-1],[2,1,1]]\nexamples = [0]\n'
        + "example_region = {box = [[0,-1,-1],[2.1,1,1]]}\n"
    )
    s = load_scene(write(tmp, text))
    r = s.regions[0]
    assert not r.local_eigenfunctions
    assert r.example_region == sc.Region(box=((0.0, -1.0, -1.0), (2.1, 1.0, 1.0)))
    assert r.to_dict()["example_region"] == {"box": [[0.0, -1.0, -1.0], [2.1, 1.0, 1.0]]}
    bad(tmp, text.replace("example_region = {box", "example_region = {bx"), r"valid keys")
    # an indicator is a correspondence form only
    bad(tmp, text.replace("{box = [[0,-1,-1],[2.1,1,1]]}", '{indicator = "a.npy"}'),
        r"example_region.*valid keys")  # fmt: skip


def test_indicator_correspondences(tmp):
    """``{indicator = file}`` regions in correspondences: .npy or text values; each bad file
    is refused with one line naming it."""
    n = 12
    np.save(tmp / "obj.npy", np.linspace(0.0, 1.0, n))
    (tmp / "ex.txt").write_text("# soft region\n" + ", ".join(["0.5"] * n) + "\n")
    corr = '{object = {indicator = "obj.npy"}, example = {indicator = "ex.txt"}}'
    text = (
        BAR + '[[examples]]\ngenerator = "cuboid_bar"\nparams = {h = 0.3}\n'
        f"correspondences = [{corr}, {{object = {{box = [[0,0,0],[1,1,1]]}}, "
        'example = {vertices = "v.txt"}}]\n'
    )  # fmt: skip
    (tmp / "v.txt").write_text("1 2 3\n")
    s = load_scene(write(tmp, text))
    c = s.examples[0].correspondences[0]
    assert c.object.indicator == (tmp / "obj.npy").resolve()
    assert np.allclose(c.object.values(), np.linspace(0.0, 1.0, n))
    assert np.allclose(c.example.values(), 0.5) and c.example.describe() == "indicator ex.txt"
    assert c.to_dict()["object"] == {"indicator": c.object.indicator.as_posix()}
    for name, values, match in [
        ("nan.npy", np.array([1.0, np.nan, 0.0]), r"nan.npy: indicator: value at vertex 1 is nan"),
        (
            "neg.npy",
            np.array([1.0, 0.0, -2.0]),
            r"neg.npy: indicator: negative value -2 at vertex 2",
        ),
        ("zero.npy", np.zeros(4), r"zero.npy: indicator: zero everywhere"),
        ("2d.npy", np.ones((2, 2)), r"2d.npy: indicator values must be a 1-D array"),
    ]:
        np.save(tmp / name, values)
        bad(tmp, text.replace("obj.npy", name),
            rf"correspondences\[0\].object.*indicator: .*{match}")  # fmt: skip
    (tmp / "words.txt").write_text("1.0 abc\n")
    bad(tmp, text.replace("ex.txt", "words.txt"), r"cannot read indicator values .*words.txt")
    bad(tmp, text.replace("obj.npy", "missing.npy"), r"file not found")
    both = text.replace(
        '{indicator = "obj.npy"}', '{indicator = "obj.npy", box = [[0,0,0],[1,1,1]]}'
    )
    kinds = "'box' or 'vertices' or 'part' or 'indicator'"
    bad(tmp, both, rf"exactly one of {kinds} \(box and indicator given")
    # only correspondences take indicators
    bad(tmp, BAR + '[[dirichlet]]\nregion = {indicator = "obj.npy"}\n', r"valid keys")


# ------------------------------------------------------------------------------------
# the JSON Schema (checked by a small validator: jsonschema is not a dependency)
# ------------------------------------------------------------------------------------
_TYPES = {
    "object": lambda v: isinstance(v, dict),
    "array": lambda v: isinstance(v, list),
    "string": lambda v: isinstance(v, str),
    "boolean": lambda v: isinstance(v, bool),
    "integer": lambda v: isinstance(v, int) and not isinstance(v, bool),
    "number": lambda v: isinstance(v, int | float) and not isinstance(v, bool),
}
_ANNOTATIONS = {"$schema", "title", "description", "default", "definitions"}


def schema_errors(value, schema, root=None, where="$"):
    """The JSON Schema keywords that the scene schema uses, checked (a subset of draft
    2020-12: enough to validate scenes without the jsonschema package); an unknown keyword
    is an error of the check itself."""
    root = schema if root is None else root
    errors = []

    def sub(v, s, w=where):
        return schema_errors(v, s, root, w)

    for kw, arg in schema.items():
        if kw in _ANNOTATIONS or kw in ("then", "else"):
            continue
        if kw == "$ref":
            target = root
            for part in arg.removeprefix("#/").split("/"):
                target = target[part]
            errors += sub(value, target)
        elif kw == "type":
            kinds = arg if isinstance(arg, list) else [arg]
            if not any(_TYPES[k](value) for k in kinds):
                errors.append(f"{where}: not {arg}")
        elif kw == "enum":
            if not any(value == c and type(value) is type(c) for c in arg):
                errors.append(f"{where}: {value!r} not in {arg}")
        elif kw == "const":
            if value != arg or isinstance(value, bool) != isinstance(arg, bool):
                errors.append(f"{where}: {value!r} != {arg!r}")
        elif kw in ("minimum", "exclusiveMinimum", "exclusiveMaximum", "maximum"):
            if _TYPES["number"](value):
                ok = {
                    "minimum": value >= arg,
                    "exclusiveMinimum": value > arg,
                    "exclusiveMaximum": value < arg,
                    "maximum": value <= arg,
                }[kw]
                if not ok or math.isnan(value):
                    errors.append(f"{where}: {value} violates {kw} {arg}")
        elif kw in ("minItems", "maxItems", "uniqueItems", "items"):
            if isinstance(value, list):
                if kw == "minItems" and len(value) < arg or kw == "maxItems" and len(value) > arg:
                    errors.append(f"{where}: {len(value)} items ({kw} {arg})")
                elif kw == "uniqueItems" and arg and len({repr(v) for v in value}) < len(value):
                    errors.append(f"{where}: repeated items")
                elif kw == "items":
                    for i, v in enumerate(value):
                        errors += sub(v, arg, f"{where}[{i}]")
        elif kw in ("minLength", "pattern"):
            if isinstance(value, str):
                if kw == "minLength" and len(value) < arg:
                    errors.append(f"{where}: shorter than {arg}")
                if kw == "pattern" and not re.search(arg, value):
                    errors.append(f"{where}: {value!r} does not match {arg}")
        elif kw in (
            "properties",
            "patternProperties",
            "additionalProperties",
            "required",
            "propertyNames",
            "dependencies",
        ):
            if isinstance(value, dict):
                if kw == "properties":
                    for k, s in arg.items():
                        if k in value:
                            errors += sub(value[k], s, f"{where}.{k}")
                elif kw == "patternProperties":
                    for k in value:
                        for pattern, s in arg.items():
                            if re.search(pattern, k):
                                errors += sub(value[k], s, f"{where}.{k}")
                elif kw == "additionalProperties":
                    patterns = schema.get("patternProperties", {})
                    for k in value:
                        if k not in schema.get("properties", {}) and not any(
                            re.search(p, k) for p in patterns
                        ):
                            errors += (
                                [f"{where}: unknown key {k!r}"]
                                if arg is False
                                else sub(value[k], arg, f"{where}.{k}")
                            )
                elif kw == "required":
                    errors += [f"{where}: missing {k!r}" for k in arg if k not in value]
                elif kw == "propertyNames":
                    for k in value:
                        errors += sub(k, arg, f"{where}.{k}")
                else:
                    for k, s in arg.items():
                        if k in value:
                            errors += sub(value, s)
        elif kw in ("oneOf", "anyOf", "allOf"):
            passed = [not sub(value, s) for s in arg]
            n = sum(passed)
            if {"oneOf": n != 1, "anyOf": n == 0, "allOf": n != len(arg)}[kw]:
                errors.append(f"{where}: {kw} matched {n} of {len(arg)}")
        elif kw == "not":
            if not sub(value, arg):
                errors.append(f"{where}: matches a 'not' schema")
        elif kw == "if":
            branch = schema.get("then" if not sub(value, arg) else "else")
            if branch is not None:
                errors += sub(value, branch)
        else:
            raise KeyError(f"schema keyword {kw!r} not known to this check")
    return errors


SCHEMA = sc.json_schema()


def test_schema_checker_refuses_unknown_keywords():
    with pytest.raises(KeyError, match="not known"):
        schema_errors({}, {"contains": {}})
    assert schema_errors({"a": 1}, {"type": "object", "additionalProperties": False})
    assert not schema_errors([1.0, 2, 3], {"$ref": "#/definitions/vec3"}, SCHEMA)


@pytest.mark.parametrize("path", sorted(SCENES.glob("*.toml")), ids=lambda p: p.stem)
def test_shipped_scenes_match_the_schema(path):
    doc = tomllib.loads(path.read_text())
    assert schema_errors(doc, SCHEMA) == []
    load_scene(path)  # and the parser agrees


def test_schema_file_is_current():
    """``docs/scene.schema.json`` is what ``python -m fem_lb.scene`` writes."""
    assert (ROOT / "docs" / "scene.schema.json").read_text() == json.dumps(SCHEMA, indent=2) + "\n"
    assert SCHEMA["$schema"] == sc.JSON_SCHEMA_DIALECT and json.loads(json.dumps(SCHEMA)) == SCHEMA


def test_schema_enumerations_are_the_library_s():
    from fem_lb.body import MATERIALS
    from fem_lb.registration import METHODS

    props, defs = SCHEMA["properties"], SCHEMA["definitions"]
    assert tuple(props) == sc.SECTIONS and SCHEMA["required"] == ["object"]
    assert {k for k, v in props.items() if v.get("type") == "array"} == set(sc.ARRAY_SECTIONS)
    assert props["material"]["properties"]["model"]["enum"] == list(MATERIALS)
    registration = props["shape_space"]["properties"]["registration"]
    assert registration["enum"] == ["none", *METHODS] == list(sc.REGISTRATIONS)
    assert props["shape_space"]["properties"]["transfer"]["enum"] == list(sc.TRANSFERS)
    assert props["object"]["properties"]["generator"]["enum"] == sorted(sc.GENERATORS)
    example = props["examples"]["items"]
    assert example["properties"]["generator"]["enum"] == sorted(sc.GENERATORS)
    assert example["properties"]["mode"]["enum"] == list(sc.EXAMPLE_MODES)
    assert defs["deform"]["properties"]["type"]["enum"] == list(sc.DEFORMS)
    for variant in defs["deform"]["oneOf"]:
        kind = variant["properties"]["type"]["const"]
        assert set(variant["properties"]) == {"type", *sc.DEFORMS[kind]}
        if "axis" in variant["properties"]:
            assert variant["properties"]["axis"]["enum"] == list(sc.DEFORM_AXES[kind])
    when = props["triggers"]["items"]["properties"]["when"]["properties"]
    assert when["direction"]["enum"] == list(sc.TRIGGER_DIRECTIONS)
    assert when["centroid_axis"]["enum"] == list(sc.AXES)
    # defaults and ranges come from the model
    nu = props["material"]["properties"]["nu"]
    assert (nu["default"], nu["minimum"], nu["exclusiveMaximum"]) == (0.3, 0.0, 0.5)
    assert props["time"]["properties"]["h"]["default"] == sc.Time().h
    assert props["ground"]["properties"]["slip_velocity"]["default"] == sc.Ground().slip_velocity
    assert props["walls"]["items"]["required"] == ["normal"]


@pytest.mark.parametrize(
    "text",
    [
        "[ground]\nhieght = 0.0\n",
        '[material]\nE = "soft"\nnu = 0.5\n',
        "[time]\nsteps = true\n",
        "[time]\nduration = 1.0\nsteps = 10\n",
        "[shape_space]\nregistration = 'icp'\n",
        "[shape_space]\ntransfer = 'volumetric'\nkernel_radius = 0.1\n",
        '[[examples]]\ngenerator = "cuboid_bar"\nmode = "relative"\n',
        '[[examples]]\ngenerator = "cuboid_bar"\ndeform = {type = "bend", angle = 1, axis = "x"}\n',
        '[[examples]]\ngenerator = "cuboid_bar"\nparams = {radius = 0.5}\n',
        "[[walls]]\nnormal = [0, 0, 0]\n",
        "[[spheres]]\nradius = 1.0\npath = {type='linear', start=[0,0,0], speed=1}\n",
        "[solver]\nfem_lb_snes_snes_rtol = 1\n",
        "[ground]\nslip_velocity = 0.01\n",
        "[grund]\n",
        "[initial]\nspin = [0, 0, 1]\n",
        "[initial]\nrotate = {axis = [0, 0, 1]}\n",
        "[[walls]]\nnormal = [1, 0, 0]\nslip_velocity = 0.01\n",
        "[[tori]]\nmajor_radius = 1.0\nminor_radius = 0.1\n",
        "[[boxes]]\nhalf_extents = [1, 0, 1]\npath = {type = 'linear', start = [0, 0, 9]}\n",
        "[[forces]]\nregion = {box = [[0, 0, 0], [1, 1, 1]]}\nforce = [1, 0, 0]\nkind = 'area'\n",
        "[[springs]]\nregion = {box = [[0, 0, 0], [1, 1, 1]]}\nstiffness = 1.0\n",
    ],
)
def test_schema_refuses_what_the_parser_refuses(tmp, text):
    with pytest.raises(SceneError):
        load_scene(write(tmp, BAR + text))
    assert schema_errors(tomllib.loads(BAR + text), SCHEMA)


def test_schema_exactly_one_source():
    both = BAR.replace("[object]", '[object]\nmesh = "bar.msh"')
    for text in (both, "[object]\n", '[object]\nmesh = "bar.msh"\nsurface_h = 0.1\n'):
        assert schema_errors(tomllib.loads(text), SCHEMA)
    assert not schema_errors(tomllib.loads('[object]\nmesh = "bar.MSH"\n'), SCHEMA)


def test_a_material_registered_at_run_time_is_a_scene_material(tmp):
    """One registry: a density added to ``fem_lb.forms.elasticity.MODELS`` after import is
    accepted in ``[material] model`` (and refused again once removed)."""
    from fem_lb.forms import elasticity

    text = BAR + "[material]\nmodel = 'half_stvk'\n"
    bad(tmp, text, r"model = 'half_stvk' is not one of 'stable_neo_hookean'")
    elasticity.MODELS["half_stvk"] = lambda F, mu, lmbda: 0.5 * elasticity.psi_stvk(F, mu, lmbda)
    try:
        assert load_scene(write(tmp, text)).material.model == "half_stvk"
    finally:
        del elasticity.MODELS["half_stvk"]
    bad(tmp, text, r"is not one of")


@pytest.mark.parametrize(
    "line, match",
    [
        # code: a Python solver type or a Python class to import
        ("snes_type = 'python'", r"snes_type = 'python' is not one of 'newtonls'"),
        ("snes_python_type = '/tmp/x.py:S'", r"not allowed in a scene \(no Python solver"),
        ("pc_type = 'python'", r"pc_type = 'python' is not one of"),
        # files and viewers
        ("snes_monitor = 'ascii:/tmp/any'", r"not allowed in a scene \(no monitors\)"),
        ("snes_view = true", r"not allowed in a scene \(no viewers\)"),
        ("options_file = 'opts.txt'", r"not allowed in a scene \(no option files\)"),
        ("ksp_monitor = true", r"-fem_lb_snes_ksp_monitor"),
        # typos and wrong kinds
        ("snes_max_itz = 3", r"'snes_max_itz' is not a PETSc option .*did you mean 'snes_max_it'"),
        ("snes_max_it = 2.5", r"snes_max_it: expected an integer, got 2.5"),
        ("snes_max_it = true", r"snes_max_it: expected an integer"),
        ("snes_rtol = 'tiny'", r"snes_rtol: expected a finite number, got 'tiny'"),
        ("snes_rtol = inf", r"snes_rtol: expected a finite number"),
        ("snes_ksp_ew = 1", r"snes_ksp_ew: expected a boolean"),
        ("mat_mumps_icntl_14 = 'big'", r"mat_mumps_icntl_14: expected an integer"),
    ],
)
def test_solver_table_is_an_allow_list(tmp, line, match):
    """A scene names data, never code, files or viewers: [solver] takes listed PETSc options
    with numbers, booleans or enumerated values only, and says which key was meant."""
    err = bad(tmp, BAR + f"[solver]\n{line}\n", r"\[solver\] .*" + match)
    assert str(tmp / "scene.toml") in str(err)


def test_solver_allow_list_accepts_what_the_project_uses(tmp):
    text = BAR + (
        "[solver]\nsnes_type = 'newtonls'\nsnes_rtol = 1e-8\nsnes_max_it = 20\n"
        "snes_linesearch_type = 'basic'\nksp_type = 'preonly'\npc_type = 'cholesky'\n"
        "pc_factor_mat_solver_type = 'mumps'\nmat_mumps_icntl_24 = 1\n"
        "mat_mumps_cntl_3 = 1e-12\nsnes_ksp_ew = true\nrefresh_ratio = 0.5\n"
    )
    s = load_scene(write(tmp, text))
    assert dict(s.solver)["mat_mumps_icntl_24"] == 1 and s.refresh_ratio == 0.5
    for key, kind in sc.SOLVER_OPTIONS.items():  # every listed key takes its kind
        value = (
            {"real": 1.0, "int": 1, "bool": True}.get(kind) if isinstance(kind, str) else kind[0]
        )
        sc.check_solver_option(key, value)
