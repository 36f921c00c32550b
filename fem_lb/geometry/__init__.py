"""Meshes as arrays (surfaces, tetrahedra) and their vertex masses (numpy layer).

The bridge to DOLFINx, :mod:`fem_lb.geometry.dolfinx_mesh`, is imported from its module:
this package does not re-export it (its other modules import no DOLFINx, PETSc or MPI).
"""

from fem_lb.geometry.diagnose import (
    CleanSurface,
    SurfaceReport,
    diagnose_surface,
    winding_numbers,
)
from fem_lb.geometry.files import (
    expand_path,
    read_mesh,
    read_vtk_polydata,
)
from fem_lb.geometry.mass import (
    MASS_KINDS,
    check_positions,
    region_vertices,
    tet_mass,
    vertex_mass,
)
from fem_lb.geometry.simplices import (
    tet_volumes,
    triangle_areas,
)
from fem_lb.geometry.surface import (
    IGNORED_TYPES,
    TRIANGLE_TYPES,
    VOLUME_TYPES,
    MeshError,
    SurfaceMesh,
    boundary_of_tetrahedra,
    check_finite,
    connected_components,
    from_arrays,
    from_meshio,
    mesh_parts,
    read_surface,
    unique_edges,
    validate,
)
from fem_lb.geometry.tetrahedralize import (
    MESHERS,
    QUALITIES,
    TetReport,
    TetResult,
    cached_tetrahedralize,
    default_cache_dir,
    min_dihedral_angles,
    tetrahedralize,
)
from fem_lb.geometry.tets import (
    TetMesh,
    tet_components,
    validate_tetrahedra,
)

__all__ = [
    "IGNORED_TYPES",
    "MASS_KINDS",
    "MESHERS",
    "QUALITIES",
    "CleanSurface",
    "MeshError",
    "SurfaceReport",
    "TetReport",
    "TetResult",
    "SurfaceMesh",
    "TRIANGLE_TYPES",
    "TetMesh",
    "VOLUME_TYPES",
    "boundary_of_tetrahedra",
    "cached_tetrahedralize",
    "check_finite",
    "check_positions",
    "connected_components",
    "default_cache_dir",
    "diagnose_surface",
    "expand_path",
    "from_arrays",
    "from_meshio",
    "mesh_parts",
    "min_dihedral_angles",
    "read_mesh",
    "read_surface",
    "read_vtk_polydata",
    "region_vertices",
    "tet_components",
    "tet_mass",
    "tet_volumes",
    "tetrahedralize",
    "triangle_areas",
    "unique_edges",
    "validate",
    "validate_tetrahedra",
    "vertex_mass",
    "winding_numbers",
]
