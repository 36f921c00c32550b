""":func:`bar_correspondences` pairs regions of two bar generators by rest position,
:func:`bar_indicators` gives smooth weights in the same coordinates;
:func:`surface_correspondences` and :func:`volume_correspondences` turn a scene example's
``correspondences`` (or, for two bars, :func:`bar_indicators`; for any other pair
:func:`fem_lb.registration.automatic_correspondences`) into the region pairs of
:func:`fem_lb.registration.register`. Local computations (no communication).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from fem_lb.geometry import SurfaceMesh
from fem_lb.parallel import default_comm, info
from fem_lb.registration import AlignmentError, Indicator, automatic_correspondences
from fem_lb.scene import Example as SceneExample
from fem_lb.scene import MeshSource, Region, Scene

__all__ = [
    "VOLUME_BAR_GROUPS",
    "bar_correspondences",
    "bar_indicators",
    "bar_regions",
    "parts_on_surface",
    "surface_correspondences",
    "volume_correspondences",
]

#: One correspondence: a region (vertex indices or an indicator) on the object, one on the
#: example.
RegionPair = tuple[np.ndarray | Indicator, np.ndarray | Indicator]

#: Parts of the length with angular sectors for :func:`bar_correspondences` on volume
#: vertices (on a surface 3 do; docs/design/simulation.md says why thirds cannot orient
#: some volume modes). :func:`bar_indicators` use 5 hats along the length everywhere.
VOLUME_BAR_GROUPS = 5


# ---------------------------------------------------------------------------------------
# correspondences
# ---------------------------------------------------------------------------------------
def _section_scale(source: MeshSource) -> tuple[float, float, float]:
    """``(length, half width, half height)`` of a bar generator's rest shape."""
    kw = source.kwargs()
    if source.generator == "cylinder_bar":
        return float(kw["length"]), float(kw["radius"]), float(kw["radius"])
    return float(kw["length"]), 0.5 * float(kw["width"]), 0.5 * float(kw["height"])


def bar_correspondences(
    x_object: np.ndarray,
    object_source: MeshSource,
    x_example: np.ndarray,
    example_source: MeshSource,
    *,
    slabs: int = 12,
    groups: int = 3,
    sectors: int = 8,
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Region pairs of two bar generators (any lengths and cross-sections) by rest position.

    In normalised rest coordinates (``x / length``, ``y, z`` divided by the half extents of
    the cross-section) both bars are the same: the pairs are ``slabs`` slabs along the axis
    and, in ``groups`` parts of the length, ``sectors`` angular sectors of the outer part of
    the cross-section (they break the section's symmetries). Pairs with an empty side are
    dropped.

    Args:
        x_object: ``(n, 3)`` undeformed object surface vertices.
        object_source: The object's generator.
        x_example: ``(n_ex, 3)`` undeformed example surface vertices.
        example_source: The example's generator.
    """

    def regions(x, source):
        return bar_regions(x, *_section_scale(source), slabs=slabs, groups=groups, sectors=sectors)

    pairs = zip(regions(x_object, object_source), regions(x_example, example_source), strict=True)
    return [(a, b) for a, b in pairs if a.size and b.size]


def bar_regions(
    x: np.ndarray,
    length: float,
    half_width: float,
    half_height: float,
    *,
    slabs: int = 12,
    groups: int = 3,
    sectors: int = 8,
) -> list[np.ndarray]:
    """Vertex regions of a bar along x from 0 to ``length``, in normalised rest coordinates.

    ``slabs`` slabs along the axis, then, in ``groups`` parts of the length, ``sectors``
    angular sectors of the outer part of the cross-section (normalised radius above 0.4;
    they break the section's symmetries). The same list for every bar, so the k-th regions
    of two bars correspond; a region may be empty on a coarse mesh.

    Args:
        x: ``(n, 3)`` rest positions.
        length: Length of the bar (along x).
        half_width: Half extent of the cross-section in y.
        half_height: Half extent of the cross-section in z.
    """
    s = x[:, 0] / length
    y, z = x[:, 1] / half_width, x[:, 2] / half_height
    edges = np.linspace(0.0, 1.0, slabs + 1)
    edges[-1] += 1e-9
    edges[0] -= 1e-9
    out = [np.flatnonzero((s >= a) & (s < b)) for a, b in zip(edges[:-1], edges[1:], strict=True)]
    theta = np.arctan2(z, y)
    rim = np.maximum(np.abs(y), np.abs(z)) > 0.4
    gx = np.linspace(0.0, 1.0, groups + 1)
    gx[-1] += 1e-9
    gx[0] -= 1e-9
    for a, b in zip(gx[:-1], gx[1:], strict=True):
        sel = (s >= a) & (s < b) & rim
        for k in range(sectors):
            lo = -np.pi + 2 * np.pi * k / sectors
            out.append(np.flatnonzero(sel & (theta >= lo) & (theta < lo + 2 * np.pi / sectors)))
    return out


def bar_indicators(
    x: np.ndarray,
    length: float,
    half_width: float,
    half_height: float,
    *,
    slabs: int = 9,
    groups: int = 5,
    sectors: int = 8,
) -> list[np.ndarray]:
    """Smooth region weights of a bar along x from 0 to ``length``: the smooth counterpart
    of :func:`bar_regions`, in the same normalised rest coordinates.

    ``slabs`` hat functions of the normalised length (centres evenly from 0 to 1, each
    falling to 0 at its neighbours' centres), then, for ``groups`` such hats along the
    length (five: half the bar, a local region, still meets three), ``sectors`` angular
    windows (``cos^2``, twice a sector wide) times a ramp of the normalised radius
    (``max(|y|, |z|)``, 0 below 0.2, 1 above 0.8). Each is a smooth function of the rest
    position, so two meshes of one bar sample the same functions: their P1 interpolants
    differ by the discretisation only, where a vertex set (a slab thinner than an element)
    snaps to each mesh differently.

    Args:
        x: ``(n, 3)`` rest positions.
        length: Length of the bar (along x).
        half_width: Half extent of the cross-section in y.
        half_height: Half extent of the cross-section in z.
        slabs: Hats along the length (at least 2).
        groups: Hats along the length that carry the sectors (at least 2).
        sectors: Angular windows per group.

    Returns:
        Non-negative per-vertex weights, the same list for every bar (a weight may be zero
        everywhere on a coarse mesh).
    """
    s = x[:, 0] / length
    y, z = x[:, 1] / half_width, x[:, 2] / half_height

    def hats(k: int) -> list[np.ndarray]:
        w = 1.0 / (k - 1)
        return [np.maximum(0.0, 1.0 - np.abs(s - c) / w) for c in np.linspace(0.0, 1.0, k)]

    out = hats(slabs)
    theta = np.arctan2(z, y)
    rim = np.clip((np.maximum(np.abs(y), np.abs(z)) - 0.2) / 0.6, 0.0, 1.0)
    for along in hats(groups):
        for k in range(sectors):
            d = np.angle(np.exp(1j * (theta - (-np.pi + 2.0 * np.pi * (k + 0.5) / sectors))))
            window = np.cos(np.clip(0.25 * sectors * d, -0.5 * np.pi, 0.5 * np.pi)) ** 2
            out.append(along * window * rim)
    return out


def _bar_indicator_pairs(
    x_object: np.ndarray,
    object_source: MeshSource,
    x_example: np.ndarray,
    example_source: MeshSource,
) -> list[RegionPair]:
    """:func:`bar_indicators` of two bar generators paired as
    :class:`~fem_lb.registration.Indicator` regions (pairs zero on a side dropped)."""
    a = bar_indicators(x_object, *_section_scale(object_source))
    b = bar_indicators(x_example, *_section_scale(example_source))
    return [
        (Indicator(u, name=f"bar weight {k}"), Indicator(v, name=f"bar weight {k}"))
        for k, (u, v) in enumerate(zip(a, b, strict=True))
        if u.max() > 0.0 and v.max() > 0.0
    ]


def parts_on_surface(
    surface: SurfaceMesh, parts: Mapping[str, np.ndarray] | None
) -> dict[str, np.ndarray]:
    """Named parts on a surface's vertices: its own (:attr:`SurfaceMesh.parts`), else the
    tet mesh's ``parts`` (name -> tet-mesh vertices) through ``volume_vertices``.

    Args:
        surface: The surface (a tet boundary carries ``volume_vertices``).
        parts: Part name -> tet-mesh vertex indices, or ``None``.
    """
    if surface.parts or not parts or surface.volume_vertices is None:
        return dict(surface.parts)
    vv = np.asarray(surface.volume_vertices, dtype=np.int64)
    out = {k: np.flatnonzero(np.isin(vv, v)) for k, v in parts.items()}
    return {k: v for k, v in out.items() if v.size}


def _part_names(parts: Mapping[str, np.ndarray]) -> str:
    return ", ".join(sorted(parts)) if parts else "none"


def _region_on(
    region: Region,
    x: np.ndarray,
    index_of: np.ndarray | None,
    what: str,
    parts: Mapping[str, np.ndarray] | None = None,
    mesh: str = "the mesh",
) -> np.ndarray:
    """Vertex indices of a scene region on a surface with rest vertices ``x``.

    ``index_of`` maps the file's vertex numbering to the surface's (``-1``: not a vertex);
    ``parts``: the mesh's named parts (name -> rows), ``mesh`` names it in messages.
    """
    if region.part is not None:
        parts = parts or {}
        if region.part not in parts:
            raise ValueError(
                f"{what}: no part {region.part!r} on {mesh} (its parts: {_part_names(parts)})"
            )
        idx = np.asarray(parts[region.part], dtype=np.int64)
    elif region.box is not None:
        idx = np.flatnonzero(region.contains(x))
    else:
        raw = region.indices()
        if index_of is None:
            idx = raw[raw < x.shape[0]]
            bad = raw[raw >= x.shape[0]]
        else:
            ok = raw < index_of.size
            idx = index_of[raw[ok]]
            bad = np.concatenate([raw[~ok], raw[ok][idx < 0]])
            idx = idx[idx >= 0]
        if bad.size:
            raise ValueError(
                f"{what}: vertex {int(bad[0])} of {region.vertices} is not on the mesh"
            )
    if idx.size == 0:
        raise ValueError(f"{what}: region {region.describe()} contains no vertex")
    return np.unique(idx)


def _indicator_on(region: Region, rows: np.ndarray, n_file: int, what: str, mesh: str) -> Indicator:
    """The :class:`~fem_lb.registration.Indicator` of an indicator-file region on a surface.

    ``rows``: the file's vertex number of each surface vertex; the file must hold ``n_file``
    values (one per vertex of ``mesh``) and be positive somewhere on the surface.
    """
    vals = region.values()
    name = region.indicator.name
    if vals.size != n_file:
        raise ValueError(
            f"{what} indicator {name}: {vals.size} values, but {mesh} has {n_file} vertices "
            "(one value per vertex)"
        )
    on_surface = vals[np.asarray(rows, dtype=np.int64)]
    if not np.any(on_surface > 0):
        raise ValueError(f"{what} indicator {name}: zero at every surface vertex")
    return Indicator(on_surface, name=name)


def _file_index(surface: SurfaceMesh) -> np.ndarray | None:
    """File vertex number -> surface vertex (inverse of ``input_index``), ``-1`` if none."""
    if surface.input_index is None:
        return None
    idx = np.asarray(surface.input_index, dtype=np.int64)
    out = np.full(int(idx.max()) + 1, -1, dtype=np.int64)
    out[idx] = np.arange(idx.size)
    return out


# ---------------------------------------------------------------------------------------
# a scene example's region pairs
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Side:
    """One mesh of the scene's correspondences: where its regions select vertices.

    Attributes:
        x: ``(n, 3)`` rest vertices (boxes select among them; bar slabs and sectors too).
        index_of: File vertex number -> row (``-1``: not a vertex); ``None``: the identity.
        rows: File vertex number of every row (indicator files are restricted to them).
        n_file: Number of values an indicator file must hold.
        mesh: What the files number, in messages (``"the object's tet mesh"``).
        files: Whether vertex/indicator files can be used on this mesh.
        triangles: Surface triangles (area weights of the automatic alignment), ``None``
            for volume vertices.
        parts: Named parts: name -> rows.
    """

    x: np.ndarray
    index_of: np.ndarray | None
    rows: np.ndarray | None
    n_file: int
    mesh: str
    files: bool = True
    triangles: np.ndarray | None = None
    parts: Mapping[str, np.ndarray] = field(default_factory=dict)


def surface_correspondences(
    scene: Scene,
    ex: SceneExample,
    surface: SurfaceMesh,
    index_of: np.ndarray | None,
    n_points: int,
    base: SurfaceMesh,
    rest_src: MeshSource,
    where: str,
    object_parts: Mapping[str, np.ndarray] | None = None,
) -> list[RegionPair]:
    """Region pairs of a scene example on the eigen-surfaces (surface registration).

    Object regions on the eigen-surface's rest vertices; vertex (and indicator) files number
    the tet mesh's vertices (as ``[[dirichlet]]``) when the eigen-surface is its boundary.
    Example regions on the example's undeformed mesh ``base``.

    Args:
        scene: The scene.
        ex: The scene example.
        surface: The object's eigen-surface.
        index_of: Tet-mesh vertex -> eigen-surface vertex (``-1``: interior), ``None`` when
            the eigen-surface is a separate mesh (no vertex or indicator files then).
        n_points: Vertices of the object's tet mesh.
        base: The example's undeformed surface.
        rest_src: The source of ``base``.
        where: Where the example is, in messages.
        object_parts: Named parts of the eigen-surface (name -> vertices), ``None``: none.

    Raises:
        ValueError: A region that selects nothing, a file that does not fit its mesh, a
            part that one mesh does not have, an example that needs correspondences and
            has none.
    """
    obj_side = _Side(
        surface.vertices,
        index_of,
        surface.volume_vertices if index_of is not None else None,
        n_points,
        "the object's tet mesh",
        files=index_of is not None,
        triangles=surface.corner_triangles,
        parts=dict(object_parts or {}),
    )
    if base.input_index is None:
        rows, n_file = np.arange(base.n_vertices), base.n_vertices
    else:
        rows = np.asarray(base.input_index, dtype=np.int64)
        n_file = int(np.max(base.input_index)) + 1
    ex_side = _Side(
        base.vertices,
        _file_index(base),
        rows,
        n_file,
        "the example's mesh",
        triangles=base.corner_triangles,
        parts=base.parts,
    )
    return _region_pairs(scene, ex, obj_side, ex_side, rest_src, where)


def volume_correspondences(
    scene: Scene,
    ex: SceneExample,
    points: np.ndarray,
    base_pts: np.ndarray,
    used: np.ndarray | None,
    n_file: int,
    rest_src: MeshSource,
    where: str,
    object_parts: Mapping[str, np.ndarray] | None = None,
    example_parts: Mapping[str, np.ndarray] | None = None,
) -> list[RegionPair]:
    """Region pairs of a scene example on the tet meshes (volumetric registration).

    Regions select volume vertices (interior ones included): the object's on its rest tet
    mesh ``points`` (files number its vertices, as ``[[dirichlet]]``), the example's on its
    undeformed tet mesh ``base_pts`` (files number the mesh file's ``n_file`` points;
    ``used``: the file number of every point kept, ``None`` if all were). Bar generators
    without ``correspondences``: :func:`bar_indicators` of the volume vertices. ``object_parts`` and
    ``example_parts``: named parts (name -> volume vertices of each mesh).

    Raises:
        ValueError: As :func:`surface_correspondences`.
    """
    n = len(points)
    obj_side = _Side(
        points, None, np.arange(n), n, "the object's tet mesh", parts=dict(object_parts or {})
    )
    index_of = None
    rows = np.arange(len(base_pts))
    if used is not None:
        index_of = np.full(n_file, -1, dtype=np.int64)
        index_of[used] = rows
        rows = np.asarray(used, dtype=np.int64)
    ex_side = _Side(
        base_pts, index_of, rows, n_file, "the example's tet mesh", parts=dict(example_parts or {})
    )
    return _region_pairs(scene, ex, obj_side, ex_side, rest_src, where)


def _region_pairs(
    scene: Scene,
    ex: SceneExample,
    obj_side: _Side,
    ex_side: _Side,
    rest_src: MeshSource,
    where: str,
) -> list[RegionPair]:
    """The scene's ``correspondences`` of ``ex`` on two meshes; for two bar generators the
    smooth :func:`bar_indicators` of their rest vertices; else the automatic regions
    (:func:`fem_lb.registration.automatic_correspondences`)."""
    obj_src = scene.object.source
    if ex.correspondences:
        out = []
        for j, c in enumerate(ex.correspondences):
            w = f"{where}.correspondences[{j}]"
            if (c.object.vertices or c.object.indicator) is not None and not obj_side.files:
                raise ValueError(
                    f"{w}: object vertex/indicator files need the tet boundary as "
                    "eigen-surface (no surface_h); use a box"
                )
            pair = []
            for region, side, what in (
                (c.object, obj_side, "object"),
                (c.example, ex_side, "example"),
            ):
                if region.indicator is not None:
                    pair.append(
                        _indicator_on(region, side.rows, side.n_file, f"{w}: {what}", side.mesh)
                    )
                else:
                    w_region = f"{where} {what} region {j}"
                    pair.append(_region_on(region, side.x, side.index_of, w_region, side.parts,
                                           side.mesh))  # fmt: skip
            out.append(tuple(pair))
        return out
    if ex.by_parts:
        return _part_pairs(obj_side, ex_side, where)
    if _is_bar(obj_src) and _is_bar(rest_src):
        return _bar_indicator_pairs(obj_side.x, obj_src, ex_side.x, rest_src)
    pairs, _ = automatic_correspondences(
        obj_side.x, ex_side.x, obj_side.triangles, ex_side.triangles, name=where
    )
    return pairs


def _part_pairs(obj_side: _Side, ex_side: _Side, where: str) -> list[RegionPair]:
    """``correspondences = "parts"``: the parts of the same name paired as a whole, with the
    automatic regions inside them (:func:`fem_lb.registration.automatic_correspondences`:
    the parts decide a symmetric tie of the alignment; the parts alone where the shapes
    cannot be aligned). Names on one mesh only are logged in one line.

    Raises:
        ValueError: A mesh without parts, or no part name in common; a symmetry of the
            shapes that the parts do not break (one line each).
    """
    po, pe = obj_side.parts, ex_side.parts
    w = f"{where}: correspondences = 'parts'"
    for parts, mesh in ((po, obj_side.mesh), (pe, ex_side.mesh)):
        if not parts:
            raise ValueError(f"{w}: {mesh} has no named parts (a generator's part labels)")
    shared = sorted(set(po) & set(pe))
    if not shared:
        raise ValueError(
            f"{w}: no part name in common (the object's: {_part_names(po)}; the example's: "
            f"{_part_names(pe)})"
        )
    only_o, only_e = sorted(set(po) - set(pe)), sorted(set(pe) - set(po))
    if only_o or only_e:
        info(
            default_comm(None),
            "%s: parts without a namesake, not paired: object %s; example %s",
            w,
            ", ".join(only_o) or "none",
            ", ".join(only_e) or "none",
        )
    parts_o, parts_e = {k: po[k] for k in shared}, {k: pe[k] for k in shared}
    try:
        pairs, _ = automatic_correspondences(
            obj_side.x,
            ex_side.x,
            obj_side.triangles,
            ex_side.triangles,
            name=where,
            parts_obj=parts_o,
            parts_ex=parts_e,
        )
    except AlignmentError as exc:
        if exc.reason != "poor":  # a symmetry the parts do not break: ask for correspondences
            raise
        info(default_comm(None), "%s: the parts alone (%s)", w, str(exc).split(": ", 1)[-1])
        pairs = [(np.asarray(parts_o[k]), np.asarray(parts_e[k])) for k in shared]
    return pairs


def _is_bar(source: MeshSource) -> bool:
    return source.generator in ("cuboid_bar", "cylinder_bar")
