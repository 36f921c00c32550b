"""Shape pairs for the automatic registration tests (gmsh OCC): creatures, stools, poses.

``creature(h)``: fused ellipsoids (body, head, tail, four legs); ``stool(h, legs=...)``: a
round seat on cylindrical or box legs; ``repose(x)``: the creature's head nodded and its
front legs swung (a smooth, nearly isometric deformation), then rotated, scaled and moved.
"""

from __future__ import annotations

import numpy as np

from fem_lb.geometry import SurfaceMesh, from_meshio
from fem_lb.meshes import bars, gmsh_model

__all__ = ["creature", "repose", "rigid", "stool", "unpose"]

#: (centre, radii) of the creature's ellipsoids
CREATURE_PARTS = {
    "body": ((0.0, 0.0, 0.0), (1.2, 0.5, 0.45)),
    "head": ((1.3, 0.0, 0.4), (0.38, 0.3, 0.3)),
    "tail": ((-1.35, 0.0, 0.2), (0.45, 0.12, 0.12)),
    "leg_front_left": ((0.75, 0.28, -0.55), (0.14, 0.14, 0.45)),
    "leg_front_right": ((0.75, -0.28, -0.55), (0.14, 0.14, 0.45)),
    "leg_back_left": ((-0.75, 0.28, -0.55), (0.16, 0.16, 0.45)),
    "leg_back_right": ((-0.75, -0.28, -0.55), (0.16, 0.16, 0.45)),
}


def _fused_surface(gmsh, tags: list[int], name: str, h: float) -> SurfaceMesh:
    occ = gmsh.model.occ
    out, _ = occ.fuse([(3, tags[0])], [(3, t) for t in tags[1:]])
    vols = [t for d, t in out if d == 3]
    if len(vols) != 1:
        raise RuntimeError(f"{name}: the fuse gave {len(vols)} volumes")
    mesh = bars._volume_or_surface(gmsh, vols[0], 1, False, name, {"h": h})
    return from_meshio(mesh, name=f"{name} h={h}")


def creature(h: float = 0.12) -> SurfaceMesh:
    """The creature of fused ellipsoids, meshed at ``h`` (long axis x, up z)."""
    with gmsh_model("creature", h) as gmsh:
        occ = gmsh.model.occ
        tags = []
        for c, r in CREATURE_PARTS.values():
            t = occ.addSphere(*c, 1.0)
            occ.dilate([(3, t)], *c, *r)
            tags.append(t)
        return _fused_surface(gmsh, tags, "creature", h)


def stool(h: float = 0.08, legs: str = "round") -> SurfaceMesh:
    """A stool: seat disc (radius 0.6, thickness 0.12 at height 1) on four legs.

    ``legs = "round"``: straight cylinders of radius 0.07 at radius 0.42; ``"box"``: square
    legs of side 0.16, splayed outwards to radius 0.52 at the floor.
    """
    with gmsh_model("stool", h) as gmsh:
        occ = gmsh.model.occ
        tags = [occ.addCylinder(0.0, 0.0, 0.94, 0.0, 0.0, 0.12, 0.6)]
        for k in range(4):
            a = np.pi / 4 + k * np.pi / 2
            ca, sa = np.cos(a), np.sin(a)
            if legs == "round":
                tags.append(occ.addCylinder(0.42 * ca, 0.42 * sa, 0.0, 0.0, 0.0, 0.96, 0.07))
            else:
                t = occ.addBox(-0.08, -0.08, 0.0, 0.16, 0.16, 0.96)
                occ.rotate([(3, t)], 0.0, 0.0, 0.0, -sa, ca, 0.0, -0.1)  # splay outwards
                occ.translate([(3, t)], 0.40 * ca, 0.40 * sa, 0.0)
                tags.append(t)
        return _fused_surface(gmsh, tags, f"stool ({legs} legs)", h)


def rotation(axis: tuple[float, float, float], degrees: float) -> np.ndarray:
    """Rotation matrix (acting on row vectors from the right: ``x @ R``)."""
    a = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    t = np.radians(degrees)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return (np.eye(3) + np.sin(t) * K + (1 - np.cos(t)) * K @ K).T


#: the similarity of :func:`rigid`: rotation, scale, shift
RIGID = (rotation((0.3, 1.0, 0.5), 70.0), 1.7, np.array([2.0, -1.0, 0.5]))


def rigid(x: np.ndarray) -> np.ndarray:
    """``x`` rotated by 70 degrees about (0.3, 1, 0.5), scaled by 1.7 and moved."""
    R, s, t = RIGID
    return s * x @ R + t


def unpose(x: np.ndarray) -> np.ndarray:
    """The inverse of :func:`rigid`."""
    R, s, t = RIGID
    return ((x - t) / s) @ R.T


def _blend(u: np.ndarray, lo: float, hi: float) -> np.ndarray:
    s = np.clip((u - lo) / (hi - lo), 0.0, 1.0)
    return s * s * (3 - 2 * s)


def repose(x: np.ndarray) -> np.ndarray:
    """The creature re-posed: head nodded down 25 degrees about the neck, front legs swung
    forwards 15 degrees about the hip (smoothly blended), then :func:`rigid`."""
    y = np.array(x, dtype=float)
    w = _blend(y[:, 0], 0.8, 1.1)[:, None]  # head
    pivot = np.array([0.95, 0.0, 0.25])
    y = y + w * ((y - pivot) @ rotation((0, 1, 0), 25.0) + pivot - y)
    w = (_blend(-y[:, 2], 0.15, 0.45) * _blend(y[:, 0], 0.3, 0.5))[:, None]  # front legs
    pivot = np.array([0.75, 0.0, -0.3])
    y = y + w * ((y - pivot) @ rotation((0, 1, 0), -15.0) + pivot - y)
    return rigid(y)
