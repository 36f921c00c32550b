"""Closed solids from OpenCASCADE volumes: fused, meshed as a surface or a tet mesh, parts named.

The generators of the gallery stand-ins (:mod:`.stools`, :mod:`.cross`, :mod:`.creatures`,
:mod:`.vehicles`, :mod:`.letters`, :mod:`.obstacles`) build OCC volumes and hand them to
:func:`solid_mesh`. Like the bars (:mod:`.bars`) a generator returns the closed, outward
oriented ``triangle`` surface (``volume=False``) or the positively oriented ``tetra`` mesh of
the solid (``volume=True``, gmsh's own 3D mesher); for the same parameters the surface is
the boundary of the tet mesh with the same numbering (its points come first).

OCC booleans of ellipsoids (B-spline surfaces) are slow, so the fused solid is kept as a BREP
file per process and shape (not per mesh size): the surface and the tet mesh of one shape, and
meshes at other sizes, are meshed from the same imported geometry.

Part labels: ``mesh.point_data["part"]`` holds an integer label per point,
``mesh.field_data[name] = [label, 0]`` names it (meshio's convention) and
:func:`part_vertices` returns ``name -> vertex indices``.
"""

from __future__ import annotations

import atexit
import hashlib
import os
import shutil
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import meshio
import numpy as np

from fem_lb.geometry.simplices import tet_volumes

from .primitives import _FLIP, _check_h, _extract, _orient_patches, make_mesh

__all__ = [
    "Ellipsoid",
    "ellipsoid_labels",
    "part_vertices",
    "rotation",
    "solid_mesh",
]

#: ``points (N, 3) -> labels (N,)``: the part of every point, an index into the part names.
Labeller = Callable[[np.ndarray], np.ndarray]
#: ``gmsh -> OCC volume tags`` of a solid's pieces.
Builder = Callable[[Any], Sequence[int]]
#: ``points (N, 3) -> points (N, 3)``: an orientation-preserving map applied after meshing.
Warp = Callable[[np.ndarray], np.ndarray]


def rotation(axis: Sequence[float], angle_deg: float) -> np.ndarray:
    """Rotation matrix about ``axis`` (any length) by ``angle_deg`` degrees (right hand).

    Args:
        axis: Rotation axis.
        angle_deg: Angle in degrees.

    Returns:
        ``(3, 3)`` rotation matrix.
    """
    a = np.asarray(axis, dtype=np.float64)
    a = a / np.linalg.norm(a)
    t = np.radians(angle_deg)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(t) * k + (1 - np.cos(t)) * (k @ k)


@dataclass(frozen=True)
class Ellipsoid:
    """An ellipsoid part: centre, semi-axes and a rotation about a pivot.

    Attributes:
        name: Part name.
        center: Centre before the rotation.
        radii: Semi-axes along x, y, z before the rotation.
        axis: Rotation axis of the pose.
        angle: Pose angle in degrees (0: no rotation).
        pivot: Point the pose rotates about (default: the centre).
    """

    name: str
    center: tuple[float, float, float]
    radii: tuple[float, float, float]
    axis: tuple[float, float, float] = (0.0, 1.0, 0.0)
    angle: float = 0.0
    pivot: tuple[float, float, float] | None = None

    def matrix(self) -> np.ndarray:
        """The pose rotation."""
        return rotation(self.axis, self.angle)

    def posed_center(self) -> np.ndarray:
        """The centre after the pose."""
        p = np.asarray(self.center if self.pivot is None else self.pivot, dtype=np.float64)
        return p + self.matrix() @ (np.asarray(self.center) - p)

    def add(self, gmsh: Any) -> int:
        """Add the posed ellipsoid to the current OCC model; returns its volume tag."""
        occ = gmsh.model.occ
        c = np.asarray(self.center, dtype=np.float64)
        tag = occ.addSphere(*c, 1.0)
        occ.dilate([(3, tag)], *c, *self.radii)
        if self.angle:
            p = c if self.pivot is None else np.asarray(self.pivot)
            occ.rotate([(3, tag)], *p, *self.axis, np.radians(self.angle))
        return tag

    def level(self, points: np.ndarray) -> np.ndarray:
        """``|R^T (x - c) / radii|``: 1 on the posed ellipsoid, below 1 inside."""
        local = (points - self.posed_center()) @ self.matrix()
        return np.linalg.norm(local / np.asarray(self.radii), axis=1)


def ellipsoid_labels(parts: Sequence[Ellipsoid], names: Sequence[str]) -> Labeller:
    """Label every point by the ellipsoid it lies deepest in (smallest level).

    Args:
        parts: The ellipsoids.
        names: The part names in label order; every ellipsoid's name is one of them.
    """
    index = [list(names).index(e.name) for e in parts]

    def label(points: np.ndarray) -> np.ndarray:
        lev = np.stack([e.level(points) for e in parts], axis=1)
        return np.asarray(index)[np.argmin(lev, axis=1)]

    return label


def part_vertices(mesh: meshio.Mesh) -> dict[str, np.ndarray]:
    """``name -> point indices`` of a generated mesh's parts (empty without parts).

    Args:
        mesh: A mesh from a generator of this package.
    """
    labels = mesh.point_data.get("part")
    if labels is None:
        return {}
    return {
        name: np.flatnonzero(labels == int(v[0]))
        for name, v in mesh.field_data.items()
        if np.asarray(v).size == 2 and int(np.asarray(v)[1]) == 0
    }


_CACHE: dict[str, str] = {}
_CACHE_DIR: list[str] = []


def _cache_dir() -> str:
    if not _CACHE_DIR:
        _CACHE_DIR.append(tempfile.mkdtemp(prefix="fem_lb_solids_"))
        atexit.register(shutil.rmtree, _CACHE_DIR[0], True)
    return _CACHE_DIR[0]


def _fused(gmsh: Any, build: Builder, key: str) -> list[int]:
    """Volumes of the fused solid, imported from its cached BREP (built on a miss)."""
    occ = gmsh.model.occ
    path = _CACHE.get(key)
    if path is None or not os.path.exists(path):
        tags = list(build(gmsh))
        if len(tags) > 1:
            occ.fuse([(3, tags[0])], [(3, t) for t in tags[1:]])
        occ.synchronize()
        digest = hashlib.sha1(key.encode()).hexdigest()[:16]
        path = os.path.join(_cache_dir(), f"{digest}.brep")
        gmsh.write(path)
        _CACHE[key] = path
        occ.remove(gmsh.model.getEntities(3), recursive=True)
        occ.synchronize()
    occ.importShapes(path)
    occ.synchronize()
    return [t for _, t in gmsh.model.getEntities(3)]


def solid_mesh(
    gmsh: Any,
    build: Builder,
    *,
    h: float,
    volume: bool,
    generator: str,
    params: dict[str, Any],
    names: Sequence[str] = (),
    label: Labeller | None = None,
    warp: Warp | None = None,
) -> meshio.Mesh:
    """Fuse OCC volumes, mesh them and return the surface or the tet mesh with parts.

    Args:
        gmsh: The gmsh module (inside :func:`~.primitives.gmsh_model`, empty model).
        build: Adds the solid's pieces to the OCC model, returns their volume tags; called
            once per process for a shape (``generator`` and ``params`` but ``h`` and
            ``volume``).
        h: Target element size (checked).
        volume: Tet mesh of the solid instead of its boundary surface.
        generator: Name stored as ``mesh.generator``.
        params: Parameters stored as ``mesh.params``.
        names: Part names (label ``i`` is ``names[i]``).
        label: Part label of every point, evaluated before ``warp``.
        warp: Orientation-preserving map of the points applied after meshing (a pose).

    Returns:
        The mesh, with ``point_data["part"]`` and ``field_data`` when ``label`` is given.
    """
    _check_h(h)
    shape = {k: v for k, v in params.items() if k not in ("h", "volume")}
    vols = _fused(gmsh, build, f"{generator}{sorted(shape.items())}")
    surfs = [t for _, t in gmsh.model.getBoundary([(3, v) for v in vols], oriented=False)]
    if volume:
        gmsh.model.mesh.generate(3)
        points, cells, _, cell_type = _extract(gmsh, 3, 1, vols)
        neg = tet_volumes(points, cells) < 0
        cells[neg] = cells[neg][:, _FLIP["tetra"]]
    else:
        gmsh.model.mesh.generate(2)
        points, cells, patch, cell_type = _extract(gmsh, 2, 1, surfs)
        cells = _orient_patches(points, cells, patch, cell_type)
    labels = None if label is None else np.asarray(label(points), dtype=np.int64)
    if warp is not None:
        points = np.asarray(warp(points), dtype=np.float64)
    mesh = make_mesh(points, cells, cell_type, order=1, generator=generator, params=params)
    if labels is not None:
        mesh.point_data["part"] = labels
        mesh.field_data = {n: np.array([i, 0]) for i, n in enumerate(names)}
    return mesh
