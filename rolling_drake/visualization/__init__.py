"""Pictures of rolling: matplotlib figures (Agg, no display) and Meshcat HTML animations."""

from rolling_drake.visualization.meshcat_animation import (
    ExportDynamicMeshcatAnimation,
    ExportMeshcatAnimation,
    MeshcatUnavailableError,
    StartMeshcat,
)
from rolling_drake.visualization.plan_figure import SavePlanFigure
from rolling_drake.visualization.plots import (
    PlotBodiesAndPaths,
    PlotContactCoordinates,
    SaveDynamicPlanFigure,
    SaveDynamicTrajectoryFigure,
    SaveStabilizationFigure,
    SaveTrajectoryFigure,
)
from rolling_drake.visualization.surface_mesh import SampleSurfaceMesh, SurfaceSampleRanges

__all__ = [
    "ExportDynamicMeshcatAnimation",
    "ExportMeshcatAnimation",
    "MeshcatUnavailableError",
    "PlotBodiesAndPaths",
    "PlotContactCoordinates",
    "SampleSurfaceMesh",
    "SaveDynamicPlanFigure",
    "SaveDynamicTrajectoryFigure",
    "SavePlanFigure",
    "SaveStabilizationFigure",
    "SaveTrajectoryFigure",
    "StartMeshcat",
    "SurfaceSampleRanges",
]
