"""Elastic bars of the paper's experiments: a cuboid bar and a capped cylinder ("cylindroid").

Both bars have their axis along ``x`` from ``0`` to ``length`` with the cross-section centred
on the axis. ``volume=False`` returns the closed, outward oriented boundary surface
(``triangle``/``triangle6``/``triangle10``); ``volume=True`` returns a linear tetrahedral mesh
of the solid (``tetra``, all tets positively oriented).

For the same shape parameters and ``h`` the surface mesh is exactly the boundary of the tet
mesh, with the same numbering: the surface vertices are the first points of the tet mesh,
``tet.points[:nv_surface] == surface.points[:nv_surface]`` (gmsh creates the volume nodes after
the surface nodes and both are numbered by gmsh node tag). :func:`boundary_surface` recovers
the surface from a tet mesh.
"""

from __future__ import annotations

from typing import Any

import meshio
import numpy as np

from fem_lb.geometry.simplices import tet_volumes

from .primitives import (
    _FLIP,
    _check_h,
    _check_order,
    _extract,
    _surface_mesh,
    gmsh_model,
    make_mesh,
)

__all__ = ["boundary_faces", "boundary_surface", "cuboid_bar", "cylinder_bar"]


def _volume_or_surface(
    gmsh: Any, vol: int, order: int, volume: bool, generator: str, params: dict[str, Any]
) -> meshio.Mesh:
    gmsh.model.occ.synchronize()
    surfs = [t for _, t in gmsh.model.getBoundary([(3, vol)], oriented=False)]
    if not volume:
        return _surface_mesh(gmsh, order, surfs, generator=generator, params=params)
    if order != 1:
        raise ValueError("volume meshes are only available with order=1")
    gmsh.model.mesh.generate(3)
    points, cells, _, cell_type = _extract(gmsh, 3, 1, [vol])
    neg = tet_volumes(points, cells) < 0
    cells[neg] = cells[neg][:, _FLIP["tetra"]]
    return make_mesh(points, cells, cell_type, order=1, generator=generator, params=params)


def cuboid_bar(
    length: float = 4.0,
    width: float = 1.0,
    height: float = 1.0,
    *,
    h: float = 0.25,
    order: int = 1,
    volume: bool = False,
) -> meshio.Mesh:
    """Cuboid ``[0, length] x [-width/2, width/2] x [-height/2, height/2]``.

    Args:
        length: Extent along the axis ``x``.
        width: Extent along ``y``.
        height: Extent along ``z``.
        h: Target element size.
        order: Geometry order of the surface (1, 2, 3); must be 1 with ``volume=True``.
        volume: Return the tetrahedral mesh of the solid instead of its surface.

    Returns:
        Outward oriented closed surface (Euler characteristic 2) or tet mesh.
    """
    _check_h(h)
    _check_order(order)
    params = {"length": length, "width": width, "height": height, "h": h, "volume": volume}
    with gmsh_model("cuboid_bar", h) as gmsh:
        vol = gmsh.model.occ.addBox(0.0, -width / 2, -height / 2, length, width, height)
        return _volume_or_surface(gmsh, vol, order, volume, "cuboid_bar", params)


def cylinder_bar(
    length: float = 4.0,
    radius: float = 0.5,
    *,
    h: float = 0.25,
    order: int = 1,
    volume: bool = False,
) -> meshio.Mesh:
    """Closed capped cylinder ``0 <= x <= length, y^2 + z^2 <= radius^2``.

    Args:
        length: Extent along the axis ``x``.
        radius: Cylinder radius.
        h: Target element size.
        order: Geometry order of the surface (1, 2, 3); high-order nodes of the side lie on
            the cylinder; must be 1 with ``volume=True``.
        volume: Return the tetrahedral mesh of the solid instead of its surface.

    Returns:
        Outward oriented closed surface (Euler characteristic 2) or tet mesh.
    """
    _check_h(h)
    _check_order(order)
    params = {"length": length, "radius": radius, "h": h, "volume": volume}
    with gmsh_model("cylinder_bar", h) as gmsh:
        vol = gmsh.model.occ.addCylinder(0.0, 0.0, 0.0, length, 0.0, 0.0, radius)
        return _volume_or_surface(gmsh, vol, order, volume, "cylinder_bar", params)


def boundary_faces(tets: np.ndarray) -> np.ndarray:
    """Outward oriented boundary triangles of a positively oriented tetrahedral mesh.

    Args:
        tets: ``(nt, 4)`` connectivity with positive signed volumes.

    Returns:
        ``(nf, 3)`` triangles (faces that belong to exactly one tet), normals pointing out.
    """
    faces = np.concatenate([tets[:, [0, 2, 1]], tets[:, [0, 1, 3]], tets[:, [1, 2, 3]],
                            tets[:, [0, 3, 2]]])  # fmt: skip
    key = np.sort(faces, axis=1)
    _, inv, count = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    if count.max() > 2:
        raise RuntimeError("non-manifold tetrahedral mesh")
    return faces[count[inv.reshape(-1)] == 1]


def boundary_surface(mesh: meshio.Mesh) -> tuple[meshio.Mesh, np.ndarray]:
    """Boundary triangle mesh of a tet mesh, renumbered compactly.

    Args:
        mesh: ``tetra`` mesh (e.g. from ``cuboid_bar(volume=True)``).

    Returns:
        ``(surface, vertex_map)`` where ``surface`` is an order-1 triangle mesh and
        ``surface.points[i] == mesh.points[vertex_map[i]]``. For the bars of this module
        ``vertex_map == arange(n)``.
    """
    faces = boundary_faces(mesh.cells[0].data)
    vmap, local = np.unique(faces, return_inverse=True)
    surf = make_mesh(
        mesh.points[vmap],
        local.reshape(-1, 3),
        "triangle",
        order=1,
        generator=f"boundary_surface({getattr(mesh, 'generator', '?')})",
        params=dict(getattr(mesh, "params", {})),
    )
    return surf, vmap
