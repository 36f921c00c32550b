"""Headless pictures: shaded, lit 3D renders of surfaces, field panels, frame strips and GIFs,
with a scene's obstacles (ground, walls, spheres, tori, boxes) drawn grey and see-through.

pyvista (VTK) renders off-screen with real lighting (a light kit, smooth shading that keeps
sharp edges), the renderer the DOLFINx demos use; matplotlib (Agg, painter's algorithm, no
lighting) is the fallback when pyvista cannot be imported. Every picture is framed by one
orthographic camera fitted to the bounds of all its panels, so panels compare at one scale
and the object never leaves the frame. Files are written atomically (``*.part`` renamed).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = [
    "BACKGROUND",
    "OBSTACLE_COLOR",
    "Obstacle",
    "Panel",
    "backend",
    "box_mesh",
    "plane_quad",
    "render_animation",
    "render_fields",
    "render_frames",
    "render_panels",
    "sphere_mesh",
    "torus_mesh",
]

#: Background colour (RGB 0..255) of every picture.
BACKGROUND = (255, 255, 255)
#: Surface colour of a panel without scalars.
SURFACE_COLOR = "#e8c872"
#: Sequential colormap of displacement magnitudes; diverging one of signed fields.
SEQUENTIAL_CMAP = "viridis"
DIVERGING_CMAP = "coolwarm"
#: Colour and opacity of obstacles (ground, walls, spheres, tori, boxes).
OBSTACLE_COLOR = "#8a8f99"
OBSTACLE_OPACITY = 0.45


@dataclass(frozen=True)
class Obstacle:
    """A rigid obstacle drawn beside a panel's surface (one colour, see-through).

    Attributes:
        points: ``(n, 3)`` vertex coordinates.
        triangles: ``(t, 3)`` triangles.
        color: Colour (any matplotlib / VTK colour name or ``#hex``).
        opacity: 0 (invisible) to 1 (opaque).
    """

    points: np.ndarray
    triangles: np.ndarray
    color: str = OBSTACLE_COLOR
    opacity: float = OBSTACLE_OPACITY


def _grid(n_u: int, n_v: int, closed_u: bool, closed_v: bool) -> np.ndarray:
    """Triangles of an ``n_u x n_v`` vertex grid (row-major), optionally wrapped."""
    tri = []
    for i in range(n_u if closed_u else n_u - 1):
        for j in range(n_v if closed_v else n_v - 1):
            a, b = i * n_v + j, i * n_v + (j + 1) % n_v
            c, d = ((i + 1) % n_u) * n_v + j, ((i + 1) % n_u) * n_v + (j + 1) % n_v
            tri += [(a, c, b), (b, c, d)]
    return np.asarray(tri, dtype=np.int64)


def _frame_of(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """An orthonormal ``(e1, e2, n)`` with ``n`` along ``axis``."""
    n = np.asarray(axis, dtype=np.float64)
    n = n / np.linalg.norm(n)
    helper = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(n, helper)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(n, e1), n


def sphere_mesh(centre: np.ndarray, radius: float, n: int = 24) -> tuple[np.ndarray, np.ndarray]:
    """A UV sphere: ``(points, triangles)``."""
    th = np.linspace(0.0, np.pi, n // 2 + 1)[1:-1]
    ph = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    t, p = np.meshgrid(th, ph, indexing="ij")
    ring = np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], -1).reshape(-1, 3)
    pts = np.vstack([ring, [[0, 0, 1.0], [0, 0, -1.0]]]) * radius + np.asarray(centre)
    tri = [_grid(len(th), n, False, True)]
    top, bottom, last = len(ring), len(ring) + 1, (len(th) - 1) * n
    tri.append(np.array([(top, j, (j + 1) % n) for j in range(n)]))
    tri.append(np.array([(bottom, last + (j + 1) % n, last + j) for j in range(n)]))
    return pts, np.concatenate(tri).astype(np.int64)


def torus_mesh(centre: np.ndarray, axis: np.ndarray, major: float, minor: float,
               n_major: int = 48, n_minor: int = 16) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """A torus about ``axis`` through ``centre``: ``(points, triangles)``."""
    e1, e2, n = _frame_of(axis)
    u = np.linspace(0.0, 2 * np.pi, n_major, endpoint=False)[:, None]
    v = np.linspace(0.0, 2 * np.pi, n_minor, endpoint=False)[None, :]
    radial = (major + minor * np.cos(v))[..., None]
    pts = (radial * (np.cos(u)[..., None] * e1 + np.sin(u)[..., None] * e2)
           + (minor * np.sin(v))[..., None] * n).reshape(-1, 3) + np.asarray(centre)  # fmt: skip
    return pts, _grid(n_major, n_minor, True, True)


def box_mesh(centre: np.ndarray, half_extents: np.ndarray,
             rotation: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """A box (``rotation``: box frame to world, default axis-aligned): ``(points,
    triangles)``."""
    corners = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], float)
    local = corners * np.asarray(half_extents, dtype=np.float64)
    rot = np.eye(3) if rotation is None else np.asarray(rotation, dtype=np.float64)
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    tri = np.array([t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))], dtype=np.int64)
    return local @ rot.T + np.asarray(centre), tri


def plane_quad(normal: np.ndarray, offset: float, lo: np.ndarray,
               hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """The part of the plane ``normal . x = offset`` over the box ``[lo, hi]`` (its centre
    projected onto the plane, a square as wide as the box's diagonal): ``(points,
    triangles)``."""
    e1, e2, n = _frame_of(normal)
    nn = np.asarray(normal, dtype=np.float64)
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    c = 0.5 * (lo + hi)
    c = c + (offset / np.linalg.norm(nn) - c @ n) * n
    corners = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], float)
    box = lo + corners * (hi - lo)
    a, b = np.abs((box - c) @ e1).max(), np.abs((box - c) @ e2).max()
    pts = np.array([c + s * a * e1 + t * b * e2 for s, t in ((-1, -1), (1, -1), (1, 1),
                                                               (-1, 1))])  # fmt: skip
    return pts, np.array([[0, 1, 2], [0, 2, 3]], dtype=np.int64)


@dataclass(frozen=True)
class Panel:
    """One view: a triangle surface, optionally coloured by a vertex field.

    Attributes:
        points: ``(n, 3)`` vertex coordinates.
        triangles: ``(t, 3)`` triangles.
        scalars: Vertex values ``(n,)`` or ``None`` (plain :attr:`color`).
        title: Text above the view.
        color: Surface colour without scalars (any matplotlib / VTK colour name or ``#hex``).
        diverging: Signed field: diverging colormap, hot positive, cold negative, limits
            symmetric about 0; else a sequential colormap from 0 to :attr:`vmax`.
        vmax: Upper colour limit (default: the largest ``|scalars|``).
        obstacles: Obstacles drawn with the surface (inside the frame too).
    """

    points: np.ndarray
    triangles: np.ndarray
    scalars: np.ndarray | None = None
    title: str = ""
    color: str = SURFACE_COLOR
    diverging: bool = True
    vmax: float | None = None
    obstacles: tuple[Obstacle, ...] = ()

    def limits(self) -> tuple[float, float]:
        """Colour limits of :attr:`scalars`."""
        top = self.vmax
        if top is None:
            top = float(np.abs(self.scalars).max()) if self.scalars is not None else 1.0
        top = top or 1.0
        return (-top, top) if self.diverging else (0.0, top)


def backend() -> str:
    """``"pyvista"`` when pyvista imports, else ``"matplotlib"``."""
    try:
        import pyvista  # noqa: F401
        import vtkmodules.vtkRenderingFreeType  # noqa: F401 - registers the text renderer
        from vtkmodules.vtkCommonCore import vtkLogger, vtkObject
        from vtkmodules.vtkRenderingCore import vtkTextRenderer
    except Exception:  # noqa: BLE001 - any import failure means: no VTK here
        return "matplotlib"
    # without a display VTK tries X first and logs a warning before it falls back to
    # OSMesa: keep VTK's own messages off the user's terminal (errors still show)
    vtkLogger.SetStderrVerbosity(vtkLogger.VERBOSITY_ERROR)
    vtkObject.GlobalWarningDisplayOff()
    # plain FreeType text: VTK's detection otherwise lays out every title with matplotlib's
    # mathtext, several times slower (the titles hold no TeX)
    text = vtkTextRenderer.GetInstance()
    if text is not None:
        text.SetDefaultBackend(vtkTextRenderer.FreeType)
    return "pyvista"


def _direction(elev: float, azim: float) -> np.ndarray:
    e, a = np.radians(elev), np.radians(azim)
    return np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])


def _frame(panels: Sequence[Panel], elev: float, azim: float, aspect: float, margin: float):
    """``(focal point, camera direction, up, parallel scale)`` that fits every panel."""
    pts = np.concatenate([p.points for p in panels]
                         + [o.points for p in panels for o in p.obstacles])  # fmt: skip
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    centre = 0.5 * (lo + hi)
    d = _direction(elev, azim)
    up = np.array([0.0, 0.0, 1.0]) - d[2] * d
    up /= np.linalg.norm(up)
    right = np.cross(d, up)
    rel = pts - centre
    half_w = float(np.abs(rel @ right).max())
    half_h = float(np.abs(rel @ up).max())
    scale = max(half_h, half_w / aspect, 1e-9) * margin
    return centre, d, up, scale


def _tmp(path: str | os.PathLike) -> tuple[str, str]:
    path = os.fspath(path)
    root, ext = os.path.splitext(path)
    return path, f"{root}.part{ext or '.png'}"


def _pv_mesh(pv, panel: Panel | Obstacle):
    faces = np.hstack([np.full((len(panel.triangles), 1), 3), panel.triangles]).astype(np.int64)
    mesh = pv.PolyData(np.asarray(panel.points, dtype=np.float64), faces.ravel())
    if getattr(panel, "scalars", None) is not None:
        mesh.point_data["f"] = np.asarray(panel.scalars, dtype=np.float64)
    return mesh


def _pv_add(pl, pv, panel: Panel) -> list:
    """Add the panel's surface and obstacles; return their actors."""
    mesh = _pv_mesh(pv, panel)
    style = dict(smooth_shading=True, split_sharp_edges=True, specular=0.3, specular_power=20,
                 reset_camera=False, render=False)  # fmt: skip
    actors = [pl.add_mesh(_pv_mesh(pv, o), color=o.color, opacity=o.opacity, **style)
              for o in panel.obstacles]  # fmt: skip
    if panel.scalars is None:
        return [*actors, pl.add_mesh(mesh, color=panel.color, **style)]
    cmap = DIVERGING_CMAP if panel.diverging else SEQUENTIAL_CMAP
    return [*actors, pl.add_mesh(mesh, scalars="f", cmap=cmap, clim=panel.limits(),
                                 show_scalar_bar=False, **style)]  # fmt: skip


def _pv_camera(pl, frame) -> None:
    centre, d, up, scale = frame
    pl.camera.focal_point = tuple(centre)
    pl.camera.position = tuple(centre + d * 10.0 * scale)
    pl.camera.up = tuple(up)
    pl.camera.enable_parallel_projection()
    pl.camera.parallel_scale = scale
    pl.camera.clipping_range = (1e-3 * scale, 40.0 * scale)


def render_panels(
    panels: Sequence[Panel],
    path: str | os.PathLike,
    *,
    ncols: int = 3,
    panel_size: tuple[int, int] = (360, 280),
    elev: float = 25.0,
    azim: float = -60.0,
    margin: float = 1.12,
    title: str = "",
) -> str:
    """Render panels into one PNG, a grid of ``ncols`` columns, one camera for all.

    Args:
        panels: The views.
        path: Output PNG.
        ncols: Panels per row.
        panel_size: Pixels ``(width, height)`` of one panel.
        elev: Camera elevation in degrees.
        azim: Camera azimuth in degrees (``-90``: looking along ``+y``).
        margin: Frame size over the tight fit (above 1 keeps a border).
        title: Text at the top of the picture (drawn in the first panel).

    Returns:
        The path written.
    """
    if not panels:
        raise ValueError("render_panels: no panels")
    ncols = max(1, min(ncols, len(panels)))
    nrows = -(-len(panels) // ncols)
    path, tmp = _tmp(path)
    w, hgt = panel_size
    # the title of a panel takes the top of its view: keep the object below it
    frame = _frame(panels, elev, azim, w / hgt, margin * (1.12 if title or panels[0].title
                                                          else 1.0))  # fmt: skip
    if backend() == "pyvista":
        import pyvista as pv

        pl = pv.Plotter(off_screen=True, shape=(nrows, ncols), border=False,
                        window_size=(ncols * w, nrows * hgt))  # fmt: skip
        pl.set_background([c / 255 for c in BACKGROUND])
        for i, panel in enumerate(panels):
            pl.subplot(i // ncols, i % ncols)
            _pv_add(pl, pv, panel)
            text = panel.title if i else " ".join(t for t in (title, panel.title) if t)
            if text:  # VTK's default font has no Greek letters
                text = text.replace("λ", "lambda")
                pl.add_text(text, position="upper_edge", font_size=9, color="black")
            _pv_camera(pl, frame)
        pl.screenshot(tmp)
        pl.close()
    else:
        _mpl_panels(panels, tmp, ncols, nrows, panel_size, elev, azim, title)
    os.replace(tmp, path)
    return path


def _mpl_panels(panels, tmp, ncols, nrows, panel_size, elev, azim, title) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    dpi = 100
    fig = plt.figure(figsize=(ncols * panel_size[0] / dpi, nrows * panel_size[1] / dpi), dpi=dpi)
    pts = np.concatenate([p.points for p in panels]
                         + [o.points for p in panels for o in p.obstacles])  # fmt: skip
    lo, hi = pts.min(0), pts.max(0)
    centre, extent = 0.5 * (lo + hi), np.maximum(hi - lo, 1e-3 * float((hi - lo).max()))
    for i, p in enumerate(panels):
        ax = fig.add_subplot(nrows, ncols, i + 1, projection="3d")
        if p.scalars is None:
            colors = p.color
        else:
            lo_c, hi_c = p.limits()
            cmap = plt.get_cmap(DIVERGING_CMAP if p.diverging else SEQUENTIAL_CMAP)
            face = np.asarray(p.scalars)[p.triangles].mean(axis=1)
            colors = cmap(np.clip((face - lo_c) / (hi_c - lo_c), 0, 1))
        for o in p.obstacles:
            ax.add_collection3d(Poly3DCollection(o.points[o.triangles], facecolors=o.color,
                                                 alpha=o.opacity, edgecolors="none"))  # fmt: skip
        ax.add_collection3d(Poly3DCollection(p.points[p.triangles], facecolors=colors,
                                             edgecolors="none"))  # fmt: skip
        for setter, c, e in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre, extent,
                                strict=True):  # fmt: skip
            setter(c - 0.5 * e, c + 0.5 * e)
        ax.set_box_aspect(tuple(extent), zoom=0.85)
        ax.view_init(elev=elev, azim=azim)
        ax.set_axis_off()
        if p.title:
            ax.set_title(p.title, fontsize=9)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.savefig(tmp, facecolor=[c / 255 for c in BACKGROUND])
    plt.close(fig)


def render_fields(
    points: np.ndarray,
    triangles: np.ndarray,
    fields: Sequence[np.ndarray],
    path: str | os.PathLike,
    *,
    titles: Sequence[str] | None = None,
    ncols: int = 3,
    elev: float = 25.0,
    azim: float = -60.0,
    panel_size: tuple[int, int] = (320, 240),
) -> str:
    """Signed vertex fields on one surface, a panel each (hot positive, cold negative).

    Args:
        points: ``(n, 3)`` vertex coordinates.
        triangles: ``(t, 3)`` triangles.
        fields: Vertex values, one array ``(n,)`` per panel, each scaled symmetrically
            about 0 by its own largest magnitude.
        path: Output PNG.
        titles: Panel titles.
        ncols: Panels per row.
        elev: Camera elevation in degrees.
        azim: Camera azimuth in degrees.
        panel_size: Pixels of one panel.

    Returns:
        The path written.
    """
    titles = list(titles) if titles is not None else [""] * len(fields)
    panels = [Panel(points, triangles, np.asarray(f), t) for f, t in zip(fields, titles,
                                                                          strict=True)]  # fmt: skip
    return render_panels(panels, path, ncols=ncols, elev=elev, azim=azim, panel_size=panel_size)


def _per_frame(obstacles, n: int) -> list[tuple[Obstacle, ...]]:
    if obstacles is None:
        return [()] * n
    if len(obstacles) != n:
        raise ValueError(f"render: {len(obstacles)} obstacle lists for {n} frames")
    return [tuple(o) for o in obstacles]


def _magnitudes(frames: Sequence[np.ndarray], rest: np.ndarray | None) -> list[np.ndarray | None]:
    if rest is None:
        return [None] * len(frames)
    return [np.linalg.norm(x - rest, axis=1) for x in frames]


def render_frames(
    frames: Sequence[np.ndarray],
    triangles: np.ndarray,
    path: str | os.PathLike,
    *,
    times: Sequence[float] | None = None,
    rest: np.ndarray | None = None,
    title: str = "",
    elev: float = 20.0,
    azim: float = -60.0,
    ncols: int | None = None,
    obstacles: Sequence[Sequence[Obstacle]] | None = None,
) -> str:
    """A frame strip: the surface at several times side by side, coloured by ``|x - rest|``.

    Args:
        frames: Vertex positions ``(n, 3)`` per frame.
        triangles: ``(t, 3)`` triangles.
        path: Output PNG.
        times: Time of every frame (panel titles).
        rest: Rest positions (colour by displacement magnitude); ``None``: plain colour.
        title: Text at the top.
        elev: Camera elevation in degrees.
        azim: Camera azimuth in degrees.
        ncols: Panels per row (default: all in one row).
        obstacles: The obstacles of every frame (their place at its time), or ``None``.

    Returns:
        The path written.
    """
    mags = _magnitudes(frames, rest)
    vmax = max((float(m.max()) for m in mags if m is not None), default=1.0) or 1.0
    titles = [f"t = {t:.3g} s" for t in times] if times is not None else [""] * len(frames)
    obst = _per_frame(obstacles, len(frames))
    panels = [Panel(x, triangles, m, t, diverging=False, vmax=vmax, obstacles=o)
              for x, m, t, o in zip(frames, mags, titles, obst, strict=True)]  # fmt: skip
    return render_panels(panels, path, ncols=ncols or len(panels), elev=elev, azim=azim,
                         panel_size=(300, 260), title=title)  # fmt: skip


def render_animation(
    frames: Sequence[np.ndarray],
    triangles: np.ndarray,
    path: str | os.PathLike,
    *,
    rest: np.ndarray | None = None,
    fps: int = 15,
    size: tuple[int, int] = (480, 360),
    elev: float = 20.0,
    azim: float = -60.0,
    obstacles: Sequence[Sequence[Obstacle]] | None = None,
) -> str:
    """An animated GIF of the surface moving through ``frames`` (one camera for all).

    Args:
        frames: Vertex positions ``(n, 3)`` per frame.
        triangles: ``(t, 3)`` triangles.
        path: Output ``.gif``.
        rest: Rest positions (colour by displacement magnitude); ``None``: plain colour.
        fps: Frames per second.
        size: Pixels ``(width, height)``.
        elev: Camera elevation in degrees.
        azim: Camera azimuth in degrees.
        obstacles: The obstacles of every frame (their place at its time), or ``None``.

    Returns:
        The path written.
    """
    if not frames:
        raise ValueError("render_animation: no frames")
    path, tmp = _tmp(path)
    mags = _magnitudes(frames, rest)
    vmax = max((float(m.max()) for m in mags if m is not None), default=1.0) or 1.0
    obst = _per_frame(obstacles, len(frames))
    panels = [Panel(x, triangles, m, diverging=False, vmax=vmax, obstacles=o)
              for x, m, o in zip(frames, mags, obst, strict=True)]  # fmt: skip
    frame = _frame(panels, elev, azim, size[0] / size[1], 1.1)
    if backend() == "pyvista":
        import pyvista as pv

        pl = pv.Plotter(off_screen=True, window_size=size)
        pl.set_background([c / 255 for c in BACKGROUND])
        pl.open_gif(tmp, fps=fps)
        actors: list = []
        for p in panels:
            for a in actors:
                pl.remove_actor(a, render=False)
            actors = _pv_add(pl, pv, p)
            _pv_camera(pl, frame)
            pl.write_frame()
        pl.close()
    else:
        import imageio.v2 as imageio

        images = []
        for i, p in enumerate(panels):
            still = f"{tmp}.{i}.png"
            _mpl_panels([p], still, 1, 1, size, elev, azim, "")
            images.append(imageio.imread(still))
            os.remove(still)
        imageio.mimsave(tmp, images, duration=1.0 / fps)
    os.replace(tmp, path)
    return path
