"""The gallery's pictures: the bar's figures, the stand-ins, the registered eigenfunctions
of Figs. 2 and 16, and a frame strip and an animation of any scene under ``scenes/``.

Usage: ``write_gallery(out_dir, comm)`` renders every picture of :data:`PICTURES`, and
``scene_pictures(out_dir, names, comm)`` the strips and GIFs of scenes (rank 0 renders;
simulations are collective). ``bench/gallery.py`` is the script; the pictures go to
``docs/gallery/``. What each picture shows: docs/gallery/README.md.
"""

from __future__ import annotations

import math
import os
import tomllib
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
from mpi4py import MPI

from fem_lb import meshes as M
from fem_lb.geometry import from_meshio
from fem_lb.interpolation import TargetSolver
from fem_lb.parallel import on_root
from fem_lb.render import (
    Obstacle,
    Panel,
    box_mesh,
    plane_quad,
    render_animation,
    render_fields,
    render_frames,
    render_panels,
    sphere_mesh,
    torus_mesh,
)
from fem_lb.scene import Scene, parse_scene
from fem_lb.shape_space import ShapeBasis
from fem_lb.simulation import Simulation
from fem_lb.simulation.demo import DEMO_SCENE
from fem_lb.spectra import eigenpairs

__all__ = [
    "EXAMPLE_COLOR",
    "PICTURES",
    "SCENES_DIR",
    "TARGET_COLOR",
    "fig04_interpolation",
    "fig06_bars",
    "fig02_registered_eigenfunctions",
    "fig13_eigenfunctions",
    "fig14_eigen_counts",
    "fig15_truncation",
    "fig16_registered_eigenfunctions",
    "s_shape_pose",
    "scene_data",
    "scene_obstacles",
    "scene_pictures",
    "stand_ins",
    "write_gallery",
]

#: Colours of Fig. 4: the examples yellow, the interpolated shapes cyan.
EXAMPLE_COLOR = "#f2d024"
TARGET_COLOR = "#3ec7d6"
BAR = {"length": 4.0, "width": 1.0, "height": 1.0}
#: The shipped scene files.
SCENES_DIR = Path(__file__).resolve().parents[2] / "scenes"
#: ``--quick``: every generator's ``h`` times this (and no separate eigen-surface).
QUICK_COARSEN = 1.5
#: Colour of the ground (the other obstacles: :data:`fem_lb.render.OBSTACLE_COLOR`).
GROUND_COLOR = "#b9b4a8"


def _bar_basis(comm: MPI.Intracomm, m: int, h: float = 0.25) -> ShapeBasis:
    surface = from_meshio(M.cuboid_bar(**BAR, h=h), name="cuboid bar")
    return ShapeBasis(surface, eigenpairs(surface, m, comm=comm, complete_clusters=True), m)


def fig13_eigenfunctions(out: Path, comm: MPI.Intracomm) -> list[str]:
    """Fig. 13: the first 30 LB eigenfunctions of the demo bar, hot positive, cold negative."""
    basis = _bar_basis(comm, 30, h=0.3)
    if comm.rank:
        return []
    s = basis.surface
    path = render_fields(s.vertices, s.corner_triangles, list(basis.eigenvectors.T),
                         out / "fig13_bar_eigenfunctions.png", ncols=6, panel_size=(250, 150),
                         titles=[f"f{i + 1}: lambda = {v:.3g}" for i, v in
                                 enumerate(basis.eigenvalues)])  # fmt: skip
    return [path]


def s_shape_pose(points: np.ndarray, length: float, angle_deg: float) -> np.ndarray:
    """The S-shaped bar of Fig. 6 (right): the axis turns by ``angle`` towards ``-z`` over the
    first half and back over the second, cross-sections normal to it (as the scene deformer
    ``s_shape`` about ``y`` of the any-shape work)."""
    theta = math.radians(angle_deg)
    s = np.linspace(0.0, length, 4097)
    phi = 2.0 * theta * np.minimum(s, length - s) / length
    ds = np.diff(s)
    cx = np.concatenate([[0.0], np.cumsum(0.5 * ds * (np.cos(phi[1:]) + np.cos(phi[:-1])))])
    cn = np.concatenate([[0.0], np.cumsum(0.5 * ds * (np.sin(phi[1:]) + np.sin(phi[:-1])))])
    x = np.clip(points[:, 0], 0.0, length)
    ph, px, pn = (np.interp(x, s, v) for v in (phi, cx, cn))
    off = -points[:, 2]  # the coordinate along n = -z
    out = np.array(points, dtype=np.float64, copy=True)
    out[:, 0] = px - off * np.sin(ph)
    out[:, 2] = -(pn + off * np.cos(ph))
    return out


def _demo_sim(comm: MPI.Intracomm, examples: bool, steps: int) -> Simulation:
    data = tomllib.loads(DEMO_SCENE)
    data["time"] = {"h": 0.005, "steps": steps}
    data["output"] = {"png": False, "vtx": False, "csv": False}
    if not examples:
        data.pop("examples")
        data.pop("shape_space")
    return Simulation(parse_scene(data, Path("fig06.toml")), comm, cache_dir=False,
                      progress=False)  # fmt: skip


def _run(sim: Simulation, steps: int, keep: int) -> list[tuple[float, np.ndarray]]:
    frames = [(sim.t, sim.positions().copy())]
    at = set(np.round(np.linspace(0, steps, keep)).astype(int).tolist())
    for k in range(1, steps + 1):
        sim.step()
        if k in at:
            frames.append((sim.t, sim.positions().copy()))
    return frames


def fig06_bars(out: Path, comm: MPI.Intracomm, steps: int = 300) -> list[str]:
    """Fig. 6: the clamped bar under gravity with no example, a twisted and an S-shaped one:
    the final poses side by side, and a strip and a GIF of each run."""
    runs = {}
    for name in ("no_example", "twisted", "s_shaped"):
        sim = _demo_sim(comm, name != "no_example", steps)
        if name == "s_shaped":  # the S pose on the object's own eigen-surface, one set
            b = sim.basis
            pose = s_shape_pose(b.x_rest, BAR["length"], 60.0)
            sim.interpolator.add_set("s_shape", [b.coefficients(pose)])
            sim.interpolator.use_set("s_shape")
        runs[name] = (sim, _run(sim, steps, 40))
    if comm.rank:
        return []
    files, panels = [], []
    for name, (sim, frames) in runs.items():
        surf = sim.body.surface
        tri, vv = surf.corner_triangles, surf.volume_vertices
        rest = sim.points[vv]
        strip = [frames[i] for i in np.linspace(0, len(frames) - 1, 6).round().astype(int)]
        files.append(render_frames([x[vv] for _, x in strip], tri,
                                   out / f"fig06_bar_{name}_frames.png",
                                   times=[t for t, _ in strip], rest=rest,
                                   title=f"Fig. 6, {name.replace('_', ' ')}"))  # fmt: skip
        files.append(render_animation([x[vv] for _, x in frames], tri,
                                      out / f"fig06_bar_{name}.gif", rest=rest))  # fmt: skip
        panels.append(Panel(frames[-1][1][vv], tri, title=name.replace("_", " ")))
    files.append(render_panels(panels, out / "fig06_bars.png", ncols=3, elev=15.0, azim=-70.0))
    return files


def fig04_interpolation(out: Path, comm: MPI.Intracomm) -> list[str]:
    """Fig. 4: linear against weighted-energy interpolation (Eq. 6) between two severely
    deformed bars (twisted by +150 and -150 degrees, both bent by 60) at w1 = 0.25, 0.5,
    0.75 (top: linear, bottom: energy)."""
    basis = _bar_basis(comm, 30)
    if comm.rank:
        return []
    x0, tri = basis.x_rest, basis.surface.corner_triangles
    from fem_lb.scene import Deform

    poses = [Deform("twist_bend", angle=a, axis="y", bend=b).apply(x0, BAR["length"])
             for a, b in ((150.0, 60.0), (-150.0, 60.0))]  # fmt: skip
    e = np.stack([basis.coefficients(p) for p in poses])
    solver = TargetSolver(x0, tri, basis.eigenvalues, basis.eigenvectors,
                          basis.rest_coefficients, e, tol=1e-8, max_iter=200,
                          jacobian_dtype=np.float64)  # fmt: skip
    rows: dict[str, list[np.ndarray]] = {"linear": [], "energy": []}
    for w1 in (0.25, 0.5, 0.75):
        w = np.array([w1, 1.0 - w1])
        lin = w @ e.reshape(2, -1)
        rows["linear"].append(basis.reconstruct_example(lin.reshape(-1, 3)))
        starts = np.stack([basis.rest_coefficients, *e, lin.reshape(-1, 3)])
        t = solver.solve(w, starts).t  # the lowest-energy of the starts is kept
        rows["energy"].append(basis.reconstruct_example(t))
    panels = []
    for kind, shapes in rows.items():
        panels.append(Panel(poses[0], tri, title=f"{kind}: example 1", color=EXAMPLE_COLOR))
        for w1, x in zip((0.25, 0.5, 0.75), shapes, strict=True):
            panels.append(Panel(x, tri, title=f"{kind}: w1 = {w1}", color=TARGET_COLOR))
        panels.append(Panel(poses[1], tri, title=f"{kind}: example 2", color=EXAMPLE_COLOR))
    return [render_panels(panels, out / "fig04_linear_vs_energy.png", ncols=5, elev=20.0,
                          azim=-60.0, panel_size=(260, 220))]  # fmt: skip


def fig15_truncation(out: Path, comm: MPI.Intracomm, ms: Sequence[int] = (2, 3, 14, 30)):
    """Figs. 14/15: the twisted and bent bar example reconstructed (Eq. 9) from its first
    2, 3, 14 and 30 coefficients on the object's eigenfunctions."""
    from fem_lb.scene import Deform

    basis = _bar_basis(comm, max(ms))
    if comm.rank:
        return []
    pose = Deform("twist_bend", angle=90.0, axis="y", bend=90.0).apply(basis.x_rest, 4.0)
    tri = basis.surface.corner_triangles
    panels = [Panel(pose, tri, title="example", color=EXAMPLE_COLOR)]
    for m in ms:
        b = basis.truncate(m)
        x = b.reconstruct_example(b.coefficients(pose))
        err = np.linalg.norm(x - pose, axis=1)
        top = float(np.linalg.norm(pose - basis.x_rest, axis=1).max())
        panels.append(Panel(x, tri, err, title=f"m = {m} (colour: error)", diverging=False,
                            vmax=top))  # fmt: skip
    return [render_panels(panels, out / "fig15_bar_truncation.png", ncols=len(panels),
                          elev=20.0, azim=-60.0, panel_size=(260, 240))]  # fmt: skip


def fig14_eigen_counts(out: Path, comm: MPI.Intracomm, ms: Sequence[int] = (2, 3, 14, 30)):
    """Fig. 14: the clamped bar settled under the twisted and bent example with 2, 3, 14, 30
    eigenfunctions; top row the Fig. 14 bench's tuned settings, bottom row the scene
    defaults (alpha = 1, rotation invariant)."""
    from fem_lb.bench.fig14 import example_pose, run_case

    rows = {"tuned": {}, "default": {"alpha": 1.0, "rotation_invariant": True}}
    panels: list[Panel] = []
    for label, kw in rows.items():
        for i, m in enumerate(ms):
            case = run_case(m, comm, cache_dir=False, **kw)
            sim = case["sim"]
            tri = sim.surface.corner_triangles
            if i == 0:
                panels.append(Panel(example_pose(sim)[1], tri, title=f"{label}: example",
                                    color=EXAMPLE_COLOR))  # fmt: skip
            panels.append(Panel(case["surface"], tri, title=f"{label}: m = {m}"))
    if comm.rank:
        return []
    return [render_panels(panels, out / "fig14_bar_eigen_counts.png", ncols=len(ms) + 1,
                          elev=20.0, azim=-60.0, panel_size=(260, 240))]  # fmt: skip


def _coarsen(source: dict, factor: float) -> None:
    if "generator" in source:
        params = source.setdefault("params", {})
        params["h"] = factor * float(params.get("h", 0.08))
    source.pop("surface_h", None)
    if isinstance(source.get("rest"), dict):
        _coarsen(source["rest"], factor)


def scene_data(name: str, quick: bool = False) -> tuple[dict, Path]:
    """The scene ``scenes/<name>.toml`` as a table without file output (``quick``: every
    generator's mesh size times :data:`QUICK_COARSEN`), and its path."""
    path = SCENES_DIR / f"{name}.toml"
    if not path.is_file():
        known = ", ".join(sorted(p.stem for p in SCENES_DIR.glob("*.toml")))
        raise ValueError(f"gallery: no scene {name!r} in {SCENES_DIR} (one of {known})")
    data = tomllib.loads(path.read_text())
    if quick:
        _coarsen(data["object"], QUICK_COARSEN)
        for ex in data.get("examples", []):
            _coarsen(ex, QUICK_COARSEN)
    data["output"] = {"vtx": False, "png": False, "csv": False}
    return data, path


def scene_obstacles(scene: Scene, t: float, lo: np.ndarray, hi: np.ndarray,
                    margin: float = 0.15) -> tuple[Obstacle, ...]:  # fmt: skip
    """The scene's obstacles at time ``t`` as meshes: the ground and the walls as rectangles
    over the box ``[lo, hi]`` (the body's extent over the run) widened by ``margin`` of its
    size, the spheres, tori and boxes (plates) where their paths put them.

    Args:
        scene: The scene.
        t: Time (s).
        lo: Lower corner of the body's extent.
        hi: Upper corner.
        margin: Widening of the ground and walls (fraction of the extent's largest side).

    Returns:
        The obstacles, ground first.
    """
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    pad = margin * float((hi - lo).max())
    lo, hi = lo - pad, hi + pad
    out = []
    if scene.ground is not None:
        out.append(Obstacle(*plane_quad((0.0, 0.0, 1.0), scene.ground.height, lo, hi),
                            color=GROUND_COLOR, opacity=0.6))  # fmt: skip
    for w in scene.walls:
        out.append(Obstacle(*plane_quad(w.normal, w.offset, lo, hi)))
    for sph in scene.spheres:
        out.append(Obstacle(*sphere_mesh(sph.path.position(t), sph.radius)))
    for tor in scene.tori:
        out.append(Obstacle(*torus_mesh(tor.path.position(t), tor.axis, tor.major_radius,
                                        tor.minor_radius)))  # fmt: skip
    for box in scene.boxes:
        rot = None if box.rotate is None else box.rotate.matrix()
        out.append(Obstacle(*box_mesh(box.path.position(t), box.half_extents, rot)))
    return tuple(out)


def _obstacle_frames(scene: Scene, frames: Sequence[tuple[float, np.ndarray]],
                     vv: np.ndarray) -> list[tuple[Obstacle, ...]]:  # fmt: skip
    """:func:`scene_obstacles` of every frame, over the body's extent of all of them."""
    pts = np.concatenate([x[vv] for _, x in frames])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    return [scene_obstacles(scene, t, lo, hi) for t, _ in frames]


def scene_pictures(out: str | os.PathLike, names: Sequence[str],
                   comm: MPI.Intracomm | None = None, *, quick: bool = False,
                   gif_frames: int = 30, steps: int | None = None) -> list[str]:  # fmt: skip
    """A frame strip ``<name>_frames.png`` (6 frames) and an animation ``<name>.gif`` of
    every scene ``names`` (files of ``scenes/``) run over its duration, with its obstacles
    (:func:`scene_obstacles`). Collective.

    Args:
        out: Output directory (created).
        names: Scene file stems.
        comm: Communicator (default ``COMM_WORLD``).
        quick: Coarser meshes (see :func:`scene_data`).
        gif_frames: Frames of each animation (the start included).
        steps: Steps to run (default: the scene's duration).

    Returns:
        The files written (on rank 0; empty elsewhere).
    """
    comm = comm or MPI.COMM_WORLD
    out = Path(out)
    on_root(comm, lambda: out.mkdir(parents=True, exist_ok=True))
    files = []
    for name in names:
        data, path = scene_data(name, quick)
        sim = Simulation(parse_scene(data, path), comm, cache_dir=False, progress=False)
        n = sim.scene.time.n_steps if steps is None else steps
        frames = _run(sim, n, gif_frames)
        if comm.rank:
            continue
        surf = sim.body.surface
        tri, vv = surf.corner_triangles, surf.volume_vertices
        rest = sim.points[vv]
        idx = np.linspace(0, len(frames) - 1, 6).round().astype(int)
        strip = [frames[i] for i in idx]
        obstacles = _obstacle_frames(sim.scene, frames, vv)
        files.append(render_frames([x[vv] for _, x in strip], tri, out / f"{name}_frames.png",
                                   times=[t for t, _ in strip], rest=rest,
                                   title=name.replace("_", " "),
                                   obstacles=[obstacles[i] for i in idx]))  # fmt: skip
        files.append(render_animation([x[vv] for _, x in frames], tri, out / f"{name}.gif",
                                      rest=rest, size=(360, 270),
                                      obstacles=obstacles))  # fmt: skip
    return files


def _registered_rows(sim: Simulation, n: int) -> list[tuple[str, np.ndarray, np.ndarray,
                                                            np.ndarray]]:  # fmt: skip
    """``(title, points, triangles, (n_vertices, n) functions)`` of the object and of every
    example (the examples' eigenfunctions registered to the object's)."""
    rows = [(sim.scene.object.source.generator or "object", sim.basis.surface.vertices,
             sim.basis.surface.corner_triangles, sim.basis.eigenvectors[:, :n])]  # fmt: skip
    for spec, ex in zip(sim.scene.examples, sim.examples, strict=True):
        b = ex.basis
        rows.append((str(spec.source.generator), b.surface.vertices,
                     b.surface.corner_triangles, b.eigenvectors[:, :n]))  # fmt: skip
    return rows


def _registered_picture(sim: Simulation, path: Path, n: int) -> str:
    panels = []
    for title, pts, tri, f in _registered_rows(sim, n):
        for i in range(n):
            panels.append(Panel(pts, tri, f[:, i], title=f"{title}: f{i + 1}"))
    return render_panels(panels, path, ncols=n, elev=20.0, azim=-60.0, panel_size=(220, 190))


def _examples_only(data: dict) -> dict:
    data["time"] = {"h": 0.005, "steps": 1}
    for key in ("forces", "dirichlet", "triggers", "gravity", "ground", "walls", "regions"):
        data.pop(key, None)
    return data


def fig02_registered_eigenfunctions(out: Path, comm: MPI.Intracomm, n: int = 6) -> list[str]:
    """Fig. 2: the gorilla's first ``n`` eigenfunctions and those of a posed armadillo
    registered to them (box correspondences of head, torso, arms and legs, as the scenes
    fig01_gorilla and fig15_armadillo give them), hot positive, cold negative."""
    data, path = scene_data("fig01_gorilla")
    arm, _ = scene_data("fig15_armadillo")
    ex = data["examples"][0]
    ex["generator"] = "armadillo"
    ex["correspondences"] = [
        {"object": a["object"], "example": b["example"]}
        for a, b in zip(ex["correspondences"], arm["examples"][0]["correspondences"],
                        strict=True)
    ]  # fmt: skip
    data["shape_space"]["m"] = n
    sim = Simulation(parse_scene(_examples_only(data), path), comm, cache_dir=False,
                     progress=False)  # fmt: skip
    if comm.rank:
        return []
    return [_registered_picture(sim, out / "fig02_registered_eigenfunctions.png", n)]


def fig16_registered_eigenfunctions(out: Path, comm: MPI.Intracomm, n: int = 3) -> list[str]:
    """Fig. 16: the plane's first ``n`` eigenfunctions and the bird's and the fish's
    registered to them (the box correspondences of scenes/fig11_plane; they see the fish's
    modes up to the third only, the count the scene uses)."""
    data, path = scene_data("fig11_plane")
    data["shape_space"]["m"] = n
    sim = Simulation(parse_scene(_examples_only(data), path), comm, cache_dir=False,
                     progress=False)  # fmt: skip
    if comm.rank:
        return []
    return [_registered_picture(sim, out / "fig16_registered_eigenfunctions.png", n)]


#: The stand-ins of the gallery's other figures: (title, generator, keywords).
STAND_INS: tuple[tuple[str, str, dict], ...] = (
    ("Fig. 7 object", "round_stool", {}),
    ("Fig. 7 example", "square_stool", {"leg_bend": 35.0}),
    ("Fig. 5", "cross", {}),
    ("Fig. 8", "gummy_bear", {"arms_up": 70.0}),
    ("Fig. 9", "teddy", {"head_down": 30.0}),
    ("Figs. 1, 15", "gorilla", {}),
    ("Figs. 1, 2", "armadillo", {}),
    ("Fig. 10", "sports_car", {}),
    ("Fig. 11 object", "toy_plane", {}),
    ("Fig. 11 example", "bird", {"flap": 35.0}),
    ("Figs. 11, 16", "fish", {"bend": 50.0}),
    ("Figs. 11, 16", "torus_hoop", {}),
)


def stand_ins(out: Path, comm: MPI.Intracomm) -> list[str]:
    """The procedural stand-ins, each in its own frame (one picture)."""
    if comm.rank:
        return []
    files = []
    for title, name, kw in STAND_INS:
        mesh = M.GALLERY_GENERATORS[name](**kw)
        files.append(render_panels([Panel(mesh.points, mesh.cells[0].data, title=title)],
                                   out / f"_part_{name}.png", panel_size=(260, 240)))  # fmt: skip
    letters = []
    for k, name in enumerate(("letter_e", "letter_g", "digit_2", "digit_0", "digit_1",
                              "digit_4")):  # fmt: skip
        mesh = M.GALLERY_GENERATORS[name]()
        letters.append(Panel(mesh.points + np.array([1.1 * k, 0, 0]), mesh.cells[0].data))
    files.append(render_panels(letters, out / "fig12_letters.png", ncols=6, elev=15.0,
                               azim=-80.0, panel_size=(170, 200)))  # fmt: skip
    return _mosaic(files[:-1], out / "stand_ins.png", 4) + files[-1:]


def _mosaic(paths: Sequence[str], path: Path, ncols: int) -> list[str]:
    import imageio.v2 as imageio

    imgs = [imageio.imread(p)[..., :3] for p in paths]
    h, w = imgs[0].shape[:2]
    nrows = -(-len(imgs) // ncols)
    canvas = np.full((nrows * h, ncols * w, 3), 255, dtype=np.uint8)
    for i, im in enumerate(imgs):
        r, c = divmod(i, ncols)
        canvas[r * h : (r + 1) * h, c * w : (c + 1) * w] = im
    tmp = path.with_suffix(".part.png")
    imageio.imwrite(tmp, canvas)
    os.replace(tmp, path)
    for p in paths:
        os.remove(p)
    return [str(path)]


#: name -> picture writer ``(out_dir, comm) -> files``.
PICTURES: dict[str, Callable[[Path, MPI.Intracomm], list[str]]] = {
    "fig13": fig13_eigenfunctions,
    "fig15": fig15_truncation,
    "fig04": fig04_interpolation,
    "fig06": fig06_bars,
    "fig14": fig14_eigen_counts,
    "stand_ins": stand_ins,
    "fig02": fig02_registered_eigenfunctions,
    "fig16": fig16_registered_eigenfunctions,
}


def write_gallery(out: str | os.PathLike, comm: MPI.Intracomm | None = None,
                  only: Sequence[str] | None = None) -> list[str]:  # fmt: skip
    """Render the pictures of :data:`PICTURES` (or ``only`` those) into ``out``. Collective.

    Args:
        out: Output directory (created).
        comm: Communicator (default ``COMM_WORLD``).
        only: Names of :data:`PICTURES` to render.

    Returns:
        The files written (on rank 0; empty elsewhere).
    """
    comm = comm or MPI.COMM_WORLD
    out = Path(out)
    on_root(comm, lambda: out.mkdir(parents=True, exist_ok=True))
    files = []
    for name in only or PICTURES:
        if name not in PICTURES:
            raise ValueError(f"gallery: unknown picture {name!r} (one of {', '.join(PICTURES)})")
        files += PICTURES[name](out, comm)
    return files
