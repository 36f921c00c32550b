"""Rigid obstacles of the gallery: the torus hoop of Figs. 11/16 and the crushing plate of Fig. 12.

The hoop is a torus centred at ``center`` whose axis is ``x`` (a plane flying along ``x``
passes through it); the plate is a box centred at ``center``, thin along ``z``.
"""

from __future__ import annotations

import meshio
import numpy as np

from .primitives import gmsh_model
from .solids import solid_mesh

__all__ = ["plate", "torus_hoop"]


def torus_hoop(
    radius: float = 1.0,
    tube: float = 0.1,
    center_x: float = 0.0,
    center_y: float = 0.0,
    center_z: float = 0.0,
    *,
    h: float = 0.08,
    volume: bool = False,
) -> meshio.Mesh:
    """A torus with axis ``x`` (genus 1), volume ``2 pi^2 radius tube^2``.

    Args:
        radius: Distance from the centre to the tube's centre line.
        tube: Radius of the tube.
        center_x: Centre, ``x``.
        center_y: Centre, ``y``.
        center_z: Centre, ``z``.
        h: Target element size.
        volume: Return the tet mesh of the solid instead of its surface.

    Returns:
        Closed surface or tet mesh.
    """
    if not 0 < tube < radius:
        raise ValueError(f"torus_hoop: need 0 < tube < radius, got {tube}, {radius}")
    params = {"radius": radius, "tube": tube, "center_x": center_x, "center_y": center_y,
              "center_z": center_z, "h": h, "volume": volume}  # fmt: skip

    def build(gmsh) -> list[int]:
        occ = gmsh.model.occ
        tag = occ.addTorus(0, 0, 0, radius, tube)
        occ.rotate([(3, tag)], 0, 0, 0, 0, 1, 0, np.pi / 2)
        occ.translate([(3, tag)], center_x, center_y, center_z)
        return [tag]

    with gmsh_model("torus_hoop", h) as gmsh:
        return solid_mesh(gmsh, build, h=h, volume=volume, generator="torus_hoop",
                          params=params)  # fmt: skip


def plate(
    width: float = 2.0,
    length: float = 1.0,
    thickness: float = 0.1,
    center_x: float = 0.0,
    center_y: float = 0.0,
    center_z: float = 0.0,
    *,
    h: float = 0.1,
    volume: bool = False,
) -> meshio.Mesh:
    """A rectangular plate ``width`` (x) by ``length`` (y) by ``thickness`` (z) (genus 0).

    Args:
        width: Extent along ``x``.
        length: Extent along ``y``.
        thickness: Extent along ``z``.
        center_x: Centre, ``x``.
        center_y: Centre, ``y``.
        center_z: Centre, ``z``.
        h: Target element size.
        volume: Return the tet mesh of the solid instead of its surface.

    Returns:
        Closed surface or tet mesh.
    """
    params = {"width": width, "length": length, "thickness": thickness, "center_x": center_x,
              "center_y": center_y, "center_z": center_z, "h": h, "volume": volume}  # fmt: skip

    def build(gmsh) -> list[int]:
        x0, y0, z0 = center_x - width / 2, center_y - length / 2, center_z - thickness / 2
        return [gmsh.model.occ.addBox(x0, y0, z0, width, length, thickness)]

    with gmsh_model("plate", h) as gmsh:
        return solid_mesh(gmsh, build, h=h, volume=volume, generator="plate", params=params)
