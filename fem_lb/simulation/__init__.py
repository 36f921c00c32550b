"""A scene simulated: build, examples, correspondences, core loop, output and demo."""

from fem_lb.simulation.build import (
    ShapeSpaceSetup,
    build_body,
    build_shape_space,
    check_scene,
    object_numbering,
)
from fem_lb.simulation.checks import (
    ObjectNumbering,
    check_obstacles,
    check_pose_order,
    check_tet_mesh,
    check_time,
    pose_order_spread,
    region_vertices,
)
from fem_lb.simulation.core import (
    Simulation,
    body_terms,
    twist_angle,
)
from fem_lb.simulation.correspondences import (
    VOLUME_BAR_GROUPS,
    bar_correspondences,
    bar_regions,
    surface_correspondences,
    volume_correspondences,
)
from fem_lb.simulation.demo import (
    DEMO_SCENE,
    STRIP_PANELS,
    demo_scene,
    render_strip,
)
from fem_lb.simulation.examples import (
    EXAMPLE_EXTRA_MODES,
    ExampleFactory,
    ExampleGeometry,
    object_mesh,
)
from fem_lb.simulation.mesh_sources import (
    ObjectMesh,
    read_object,
    tet_cache_dir,
)
from fem_lb.simulation.output import (
    CSV_COLUMNS,
    RunSummary,
    StepRecord,
)
from fem_lb.simulation.surface_output import (
    SURFACE_PATTERN,
    SurfaceFrames,
    tet_point_map,
)

__all__ = [
    "CSV_COLUMNS",
    "DEMO_SCENE",
    "EXAMPLE_EXTRA_MODES",
    "ExampleFactory",
    "ExampleGeometry",
    "ObjectNumbering",
    "ObjectMesh",
    "RunSummary",
    "STRIP_PANELS",
    "SURFACE_PATTERN",
    "ShapeSpaceSetup",
    "Simulation",
    "StepRecord",
    "SurfaceFrames",
    "VOLUME_BAR_GROUPS",
    "bar_correspondences",
    "bar_regions",
    "body_terms",
    "build_body",
    "build_shape_space",
    "check_obstacles",
    "check_pose_order",
    "check_scene",
    "check_tet_mesh",
    "check_time",
    "demo_scene",
    "object_mesh",
    "object_numbering",
    "pose_order_spread",
    "region_vertices",
    "read_object",
    "render_strip",
    "surface_correspondences",
    "tet_cache_dir",
    "tet_point_map",
    "twist_angle",
    "volume_correspondences",
]
