"""gmsh / numpy shape generators returning :class:`meshio.Mesh` (see :mod:`.primitives`)."""

from .bars import boundary_faces, boundary_surface, cuboid_bar, cylinder_bar
from .hard import (
    aspect_ratios,
    delaunay_angle_sums,
    needle_sphere,
    non_delaunay_rectangle,
    sliver_rectangle,
)
from .primitives import (
    BENCH_SPHERE_SIZES,
    CELL_TYPES,
    check_elements,
    element_jacobian_ratio,
    elevate_order,
    gmsh_model,
    hemisphere,
    icosphere,
    make_mesh,
    num_vertices,
    rectangle,
    reference_nodes,
    sphere,
    torus,
    two_spheres,
)

__all__ = [
    "BENCH_SPHERE_SIZES",
    "CELL_TYPES",
    "aspect_ratios",
    "boundary_faces",
    "boundary_surface",
    "check_elements",
    "cuboid_bar",
    "cylinder_bar",
    "delaunay_angle_sums",
    "elevate_order",
    "element_jacobian_ratio",
    "gmsh_model",
    "hemisphere",
    "icosphere",
    "make_mesh",
    "needle_sphere",
    "non_delaunay_rectangle",
    "num_vertices",
    "rectangle",
    "reference_nodes",
    "sliver_rectangle",
    "sphere",
    "torus",
    "two_spheres",
]
