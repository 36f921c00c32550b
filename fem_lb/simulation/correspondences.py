"""Correspondence regions of a scene on the object's and an example's mesh."""

from __future__ import annotations

import numpy as np

from fem_lb.scene import MeshSource, Region

__all__ = [
    "VOLUME_BAR_GROUPS",
    "bar_correspondences",
    "bar_regions",
]


#: Parts of the length with angular sectors in the volumetric registration's
#: :func:`bar_correspondences` (the surface registration uses 3). Thirds integrate
#: :math:`\cos(3\pi x/L)` to zero, so they cannot orient the volume modes of axial wave
#: number 3 times a cross-section wave (modes 11, 12 of a 4 x 1 x 1 cuboid); with fifths the
#: worst transferred correlation of 14 cylinder -> cuboid volume modes is 0.94 (h = 0.25),
#: against -0.90 with thirds (tests/test_volumetric.py).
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


def _region_on(region: Region, x: np.ndarray, index_of: np.ndarray | None, what: str) -> np.ndarray:
    """Vertex indices of a scene region on a surface with rest vertices ``x``.

    ``index_of`` maps the file's vertex numbering to the surface's (``-1``: not a vertex).
    """
    if region.box is not None:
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


def _indicator_on(region: Region, rows: np.ndarray, n_file: int, what: str, mesh: str):
    """The :class:`~fem_lb.registration.Indicator` of an indicator-file region on a surface.

    ``rows``: the file's vertex number of each surface vertex; the file must hold ``n_file``
    values (one per vertex of ``mesh``) and be positive somewhere on the surface.
    """
    from fem_lb.registration import Indicator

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


def _file_index(surface) -> np.ndarray | None:
    """File vertex number -> surface vertex (inverse of ``input_index``), ``-1`` if none."""
    if surface.input_index is None:
        return None
    idx = np.asarray(surface.input_index, dtype=np.int64)
    out = np.full(int(idx.max()) + 1, -1, dtype=np.int64)
    out[idx] = np.arange(idx.size)
    return out
