"""Is a registration good enough to simulate? One line if not.

:func:`check_registration` refuses a :class:`~fem_lb.registration.Registration` whose
correspondences do not see a registered mode (its orientation -- the sign, or the rotation
inside a degenerate eigenspace -- is then arbitrary) or, where the two shapes can be
aligned (:func:`~fem_lb.registration.align_shapes`), one whose registered functions do not
correlate with the object's through that alignment. Numpy only, local. Design:
``docs/design/registration.md``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from fem_lb.registration.automatic import AlignmentError, align_shapes, vertex_weights
from fem_lb.registration.correspondences import transfer_correlation
from fem_lb.registration.driver import Registration

__all__ = [
    "MIN_TRANSFER",
    "MIN_VISIBILITY",
    "RegistrationError",
    "alignment_correlation",
    "check_registration",
]

#: Smallest :attr:`Registration.visibility` of a registered mode.
MIN_VISIBILITY = 0.05
#: Smallest correlation of a registered mode with the object's through the alignment.
MIN_TRANSFER = 0.5


class RegistrationError(ValueError):
    """A registration too poor to simulate."""


def alignment_correlation(
    obj_mesh: Any,
    obj_phi: np.ndarray,
    obj_mass: Any,
    ex_mesh: Any,
    ex_phi: np.ndarray,
) -> np.ndarray | None:
    """Per-mode correlation of registered example functions with the object's through the
    shapes' automatic alignment (nearest aligned vertex), or ``None`` where the shapes cannot
    be aligned (:class:`~fem_lb.registration.AlignmentError`).

    Args:
        obj_mesh: The object's mesh (``vertices``; ``corner_triangles`` for a surface).
        obj_phi: ``(n, m)`` object eigenfunctions.
        obj_mass: ``(n, n)`` its vertex mass.
        ex_mesh: The example's mesh.
        ex_phi: ``(n_ex, m)`` registered example functions.
    """

    def weights(mesh: Any) -> np.ndarray:
        tri = None if getattr(mesh, "tets", None) is not None else mesh.corner_triangles
        return vertex_weights(mesh.vertices, tri)

    try:
        al = align_shapes(obj_mesh.vertices, ex_mesh.vertices, weights(obj_mesh), weights(ex_mesh))
    except AlignmentError:
        return None
    vmap = al.vertex_map(obj_mesh.vertices, ex_mesh.vertices)
    return transfer_correlation(obj_phi, obj_mass, ex_phi, vmap)


def check_registration(
    reg: Registration,
    where: str,
    *,
    alignment: np.ndarray | None = None,
    min_visibility: float = MIN_VISIBILITY,
    min_transfer: float = MIN_TRANSFER,
) -> None:
    """Refuse (one line) a registration that would pull the body off a shape it should keep.

    Args:
        reg: The registration.
        where: The example, at the start of the message.
        alignment: :func:`alignment_correlation` of the registered functions, or ``None``.
        min_visibility: Smallest :attr:`Registration.visibility` accepted.
        min_transfer: Smallest alignment correlation accepted.

    Raises:
        RegistrationError: A mode the correspondences do not see, or one that does not
            correlate with the object's through the shapes' alignment.
    """
    vis = reg.visibility
    if vis is not None and vis.size and vis.min() < min_visibility:
        bad = np.flatnonzero(vis < min_visibility)
        raise RegistrationError(
            f"{where}: the correspondences do not see eigenfunction(s) {bad.tolist()} "
            f"(visibility {vis.min():.2f} < {min_visibility}: their orientation would be "
            "arbitrary); add regions that break the shape's symmetries, or remove "
            "'correspondences' for automatic ones"
        )
    if alignment is not None and alignment.size and alignment.min() < min_transfer:
        i = int(np.argmin(alignment))
        raise RegistrationError(
            f"{where}: registered eigenfunction {i} correlates {alignment[i]:.2f} with the "
            f"object's through the shapes' alignment (< {min_transfer}): the correspondences "
            "disagree with the geometry; check them, or remove 'correspondences' for "
            "automatic ones"
        )
