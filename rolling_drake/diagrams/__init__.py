"""Diagram builders: wiring of systems into runnable Diagrams (no math of their own)."""

from rolling_drake.diagrams.closed_loop import *  # noqa: F403 - MakeClosedLoopDiagram, ...
from rolling_drake.diagrams.dynamic_rolling import (
    DynamicRun,
    MakeDynamicRollingDiagram,
    MakeHandAccelerationSource,
    SimulateDynamicScenario,
)
from rolling_drake.diagrams.kinematic_rolling import (
    KinematicRun,
    MakeKinematicRollingDiagram,
    MakeOmegaSource,
    SimulateKinematicScenario,
)

__all__ = [
    "DynamicRun",
    "KinematicRun",
    "MakeDynamicRollingDiagram",
    "MakeHandAccelerationSource",
    "MakeKinematicRollingDiagram",
    "MakeOmegaSource",
    "SimulateDynamicScenario",
    "SimulateKinematicScenario",
]
