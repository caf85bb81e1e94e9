"""Diagram builders: wiring of systems into runnable Diagrams (no math of their own), and the
functions that run them (SimulateKinematicScenario, SimulateDynamicScenario,
simulate_closed_loop, AdvanceWithProgress)."""

from rolling_drake.diagrams.closed_loop import (
    LOG_SAMPLES,
    ClosedLoopLog,
    MakeClosedLoopDiagram,
    simulate_closed_loop,
)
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
from rolling_drake.diagrams.simulation import AdvanceOutcome, AdvanceWithProgress

__all__ = [
    "LOG_SAMPLES",
    "AdvanceOutcome",
    "AdvanceWithProgress",
    "ClosedLoopLog",
    "DynamicRun",
    "KinematicRun",
    "MakeClosedLoopDiagram",
    "MakeDynamicRollingDiagram",
    "MakeHandAccelerationSource",
    "MakeKinematicRollingDiagram",
    "MakeOmegaSource",
    "SimulateDynamicScenario",
    "SimulateKinematicScenario",
    "simulate_closed_loop",
]
