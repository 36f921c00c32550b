"""A scene simulated: build, correspondences, core loop, output and demo."""

from fem_lb.simulation.build import (
    EXAMPLE_EXTRA_MODES,
    object_mesh,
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
)
from fem_lb.simulation.demo import (
    DEMO_SCENE,
    STRIP_PANELS,
    demo_scene,
    render_strip,
)
from fem_lb.simulation.output import (
    CSV_COLUMNS,
    RunSummary,
    StepRecord,
)

__all__ = [
    "CSV_COLUMNS",
    "DEMO_SCENE",
    "EXAMPLE_EXTRA_MODES",
    "RunSummary",
    "STRIP_PANELS",
    "Simulation",
    "StepRecord",
    "VOLUME_BAR_GROUPS",
    "bar_correspondences",
    "bar_regions",
    "body_terms",
    "demo_scene",
    "object_mesh",
    "render_strip",
    "twist_angle",
]
