"""The scene format's vocabulary: sections, whitelists and enumerations, and its error.

Names owned by a lower package are taken from it (materials and the SNES prefix from
:mod:`fem_lb.body`, registration methods from :mod:`fem_lb.registration`); the rest are
the scene's own. See ``docs/design/scene.md`` for the format.
"""

from collections.abc import Callable
from typing import Any

import fem_lb
from fem_lb.body import SNES_PREFIX
from fem_lb.meshes import GALLERY_GENERATORS, bars
from fem_lb.registration import METHODS

__all__ = [
    "ARRAY_SECTIONS",
    "AXES",
    "BODY_SOLVER_KEYS",
    "CORRESPONDENCE_REGION_KINDS",
    "DEFAULT_CHECKPOINT_EVERY",
    "DEFORMS",
    "DEFORM_AXES",
    "EXAMPLE_KEYS",
    "EXAMPLE_MESH_SUFFIXES",
    "EXAMPLE_MODES",
    "FORCE_KINDS",
    "FULL_NEWTON",
    "GENERATORS",
    "INTERPOLATIONS",
    "LOCAL_REGION_KEYS",
    "MESH_ORDERS",
    "NO_REGISTRATION",
    "OBJECT_KEYS",
    "OBJECT_MESH_SUFFIXES",
    "OFF",
    "PETSC_KEY_PATTERN",
    "PATH_TYPES",
    "PARTS_CORRESPONDENCES",
    "PART_REGION_KINDS",
    "REGION_KINDS",
    "REGISTRATIONS",
    "RESERVED_GENERATOR_PARAMS",
    "RESERVED_SOLVER_PREFIXES",
    "REST_KEYS",
    "SECTIONS",
    "SOURCE_KEYS",
    "SceneError",
    "TRANSFERS",
    "TRIGGER_DIRECTIONS",
    "TRIGGER_THEN_KEYS",
    "TRIGGER_WHEN_KEYS",
    "Vec3",
]

#: Whitelisted mesh generators (name in the scene file -> function). Never extended from
#: a scene file.
GENERATORS: dict[str, Callable[..., Any]] = {
    "cuboid_bar": bars.cuboid_bar,
    "cylinder_bar": bars.cylinder_bar,
    **GALLERY_GENERATORS,  # stand-ins of the paper's gallery (fem_lb.meshes, docs/gallery)
}
#: Generator keywords chosen by the loader, not by the scene (object: tet volume,
#: examples: surface).
RESERVED_GENERATOR_PARAMS = ("volume",)
#: Whitelisted analytic deformations: type -> allowed keys (besides ``type``).
DEFORMS: dict[str, tuple[str, ...]] = {
    "twist": ("angle", "axis"),
    "bend": ("angle", "axis"),
    "twist_bend": ("twist", "bend", "axis"),
    "scale": ("factor",),
    "s_shape": ("angle", "axis"),
    "wave": ("angle", "axis"),
}
#: Allowed (and default first) axes of the deformations that take one.
DEFORM_AXES: dict[str, tuple[str, ...]] = {
    "twist": ("x",),
    "bend": ("y", "z"),
    "twist_bend": ("y", "z"),
    "s_shape": ("y", "z"),
    "wave": ("y", "z"),
}
#: ``[shape_space] transfer`` values: surface -> volume distribution of the control.
TRANSFERS = ("kernel", "volumetric")
#: ``[shape_space] interpolation`` values: weighted-energy target (Eq. 6) or linear blend.
INTERPOLATIONS = ("energy", "linear")
#: ``[shape_space] registration`` value that uses the examples' eigenfunctions unregistered.
NO_REGISTRATION = "none"
#: ``[shape_space] registration`` values: none, or one of the registration methods.
REGISTRATIONS = (NO_REGISTRATION, *METHODS)
#: ``[[examples]] mode`` values.
EXAMPLE_MODES = ("absolute", "relative")
#: ``[[forces]] kind`` values: per rest volume, or per rest area on boundary facets.
FORCE_KINDS = ("body", "traction")
#: ``[[triggers]] when.direction`` values.
TRIGGER_DIRECTIONS = ("up", "down", "either")
#: Coordinate axes (``[[triggers]] when.centroid_axis``).
AXES = ("x", "y", "z")
#: Default ``[output] checkpoint_every`` (steps between checkpoints).
DEFAULT_CHECKPOINT_EVERY = 50
#: Mesh file formats accepted for the object (a tet mesh, or a surface it tetrahedralizes)
#: and for examples / rests.
EXAMPLE_MESH_SUFFIXES = (".msh", ".vtu", ".vtk", ".obj", ".off", ".stl", ".ply")
OBJECT_MESH_SUFFIXES = EXAMPLE_MESH_SUFFIXES
#: ``[solver]`` value that switches a body feature off: ``refresh_ratio = "none"`` asks for
#: full Newton, ``velocity_tol = "none"`` for PETSc's tests alone, ``time_error_ratio =
#: "none"`` for the velocity bound alone.
OFF = "none"
FULL_NEWTON = OFF
#: The body's ``[solver]`` keys: name -> (lower bound, exclusive upper bound or ``None``) of
#: the float they take besides :data:`OFF`; the bounds are open when both are given.
BODY_SOLVER_KEYS: dict[str, tuple[float, float | None]] = {
    "refresh_ratio": (0.0, 1.0),
    "velocity_tol": (0.0, None),
    "time_error_ratio": (0.0, None),
}
#: Any other ``[solver]`` key: a PETSc option name without the leading ``-``.
PETSC_KEY_PATTERN = r"^[A-Za-z][A-Za-z0-9_]*$"
#: ``[solver]`` keys must not start with these: options are written without the body's
#: prefix (:data:`fem_lb.body.SNES_PREFIX`), and fem-lb's own prefixes are not the step's.
RESERVED_SOLVER_PREFIXES = (SNES_PREFIX, fem_lb.OPTIONS_PREFIX)
#: The top-level tables, in the order they are read.
SECTIONS = (
    "object",
    "material",
    "shape_space",
    "examples",
    "regions",
    "time",
    "solver",
    "initial",
    "gravity",
    "ground",
    "walls",
    "spheres",
    "tori",
    "boxes",
    "forces",
    "springs",
    "dirichlet",
    "triggers",
    "output",
)
#: Sections that are arrays of tables (``[[name]]``).
ARRAY_SECTIONS = (
    "examples",
    "regions",
    "walls",
    "spheres",
    "tori",
    "boxes",
    "forces",
    "springs",
    "dirichlet",
    "triggers",
)
#: Keys of a mesh source (``[object]``, ``[[examples]]``, ``rest``): ``mesh`` or ``generator``
#: (with ``params``).
SOURCE_KEYS = ("mesh", "generator", "params")
#: Keys of ``[object]``, of ``[[examples]]`` and of an example's ``rest``.
OBJECT_KEYS = (*SOURCE_KEYS, "surface_h", "tet_h", "tet_quality", "mesher")
EXAMPLE_KEYS = (*SOURCE_KEYS, "deform", "pose", "mode", "rest", "correspondences", "set")
REST_KEYS = (*SOURCE_KEYS, "deform")
#: The forms of a region (exactly one is given); local regions and correspondences also
#: take a named part (a generator's part labels), correspondences an indicator too.
REGION_KINDS = ("box", "vertices")
PART_REGION_KINDS = (*REGION_KINDS, "part")
CORRESPONDENCE_REGION_KINDS = (*PART_REGION_KINDS, "indicator")
#: ``correspondences = "parts"``: every part name both meshes have is paired.
PARTS_CORRESPONDENCES = "parts"
#: Keys of ``[[regions]]``.
LOCAL_REGION_KEYS = (
    "name",
    *PART_REGION_KINDS,
    "examples",
    "local_eigenfunctions",
    "example_region",
)
#: Keys of ``[[triggers]]`` ``when`` and ``then``.
TRIGGER_WHEN_KEYS = ("centroid_axis", "crosses", "direction", "from_set")
TRIGGER_THEN_KEYS = ("example_set",)
#: ``path`` types of ``[[spheres]]``, ``[[tori]]``, ``[[boxes]]`` and ``[[springs]]``.
PATH_TYPES = ("linear", "keyframes")
#: Element orders a generator's ``order`` parameter takes (the object's: 1).
MESH_ORDERS = (1, 2, 3)
#: A 3-vector as the model stores it.
Vec3 = tuple[float, float, float]


class SceneError(ValueError):
    """A scene that cannot be used; one line naming the file, the table and the key."""
