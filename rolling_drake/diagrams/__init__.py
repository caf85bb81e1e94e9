"""Diagram builders: wiring of systems into runnable Diagrams (no math of their own)."""

from rolling_drake.diagrams.kinematic_rolling import (
    KinematicRun,
    MakeKinematicRollingDiagram,
    MakeOmegaSource,
    SimulateKinematicScenario,
)

__all__ = [
    "KinematicRun",
    "MakeKinematicRollingDiagram",
    "MakeOmegaSource",
    "SimulateKinematicScenario",
]
