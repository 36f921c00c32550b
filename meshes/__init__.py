"""gmsh / numpy shape generators returning :class:`meshio.Mesh` (see :mod:`.primitives`)."""

from .bars import boundary_faces, boundary_surface, cuboid_bar, cylinder_bar
from .creatures import BEAR_PARTS, CREATURE_PARTS, armadillo, gorilla, gummy_bear, teddy
from .cross import CROSS_PARTS, cross, cross_volume
from .hard import (
    aspect_ratios,
    delaunay_angle_sums,
    needle_sphere,
    non_delaunay_rectangle,
    sliver_rectangle,
)
from .letters import (
    GLYPHS,
    LETTER_GENUS,
    LETTER_PARTS,
    digit_0,
    digit_1,
    digit_2,
    digit_4,
    letter,
    letter_e,
    letter_g,
)
from .obstacles import plate, torus_hoop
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
from .solids import Ellipsoid, part_vertices
from .stools import STOOL_PARTS, round_stool, square_stool
from .vehicles import (
    BIRD_PARTS,
    CAR_PARTS,
    FISH_PARTS,
    PLANE_PARTS,
    bird,
    car_body,
    fish,
    sports_car,
    toy_plane,
)

#: The gallery's generators (name -> function); each takes ``h`` and ``volume``.
GALLERY_GENERATORS = {
    f.__name__: f
    for f in (round_stool, square_stool, cross, gummy_bear, teddy, gorilla, armadillo,
              sports_car, car_body, toy_plane, bird, fish, letter_e, letter_g, digit_2,
              digit_0, digit_1, digit_4, torus_hoop, plate)
}  # fmt: skip

__all__ = [
    "armadillo",
    "aspect_ratios",
    "BEAR_PARTS",
    "BENCH_SPHERE_SIZES",
    "bird",
    "BIRD_PARTS",
    "boundary_faces",
    "boundary_surface",
    "car_body",
    "CAR_PARTS",
    "CELL_TYPES",
    "check_elements",
    "CREATURE_PARTS",
    "cross",
    "CROSS_PARTS",
    "cross_volume",
    "cuboid_bar",
    "cylinder_bar",
    "delaunay_angle_sums",
    "digit_0",
    "digit_1",
    "digit_2",
    "digit_4",
    "element_jacobian_ratio",
    "elevate_order",
    "Ellipsoid",
    "fish",
    "FISH_PARTS",
    "GALLERY_GENERATORS",
    "GLYPHS",
    "gmsh_model",
    "gorilla",
    "gummy_bear",
    "hemisphere",
    "icosphere",
    "letter",
    "letter_e",
    "letter_g",
    "LETTER_GENUS",
    "LETTER_PARTS",
    "make_mesh",
    "needle_sphere",
    "non_delaunay_rectangle",
    "num_vertices",
    "part_vertices",
    "PLANE_PARTS",
    "plate",
    "rectangle",
    "reference_nodes",
    "round_stool",
    "sliver_rectangle",
    "sphere",
    "sports_car",
    "square_stool",
    "STOOL_PARTS",
    "teddy",
    "torus",
    "torus_hoop",
    "toy_plane",
    "two_spheres",
]
