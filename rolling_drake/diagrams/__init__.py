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
from rolling_drake.diagrams.planar_controller import (
    CONTROLLER_INPUTS,
    CONTROLLER_OUTPUT,
    MakePlanarClosedLoop,
    MakePlanarController,
)
from rolling_drake.diagrams.planar_hardware_station import (
    MakePlanarHardwareStation,
    station_lcm,
)
from rolling_drake.diagrams.planar_station import (
    STATION_INPUTS,
    STATION_OUTPUTS,
    MakePlanarStation,
    SetPlanarStationInitialState,
)
from rolling_drake.diagrams.simulation import AdvanceOutcome, AdvanceWithProgress

__all__ = [
    "CONTROLLER_INPUTS",
    "CONTROLLER_OUTPUT",
    "LOG_SAMPLES",
    "STATION_INPUTS",
    "STATION_OUTPUTS",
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
    "MakePlanarClosedLoop",
    "MakePlanarController",
    "MakePlanarHardwareStation",
    "MakePlanarStation",
    "SetPlanarStationInitialState",
    "SimulateDynamicScenario",
    "SimulateKinematicScenario",
    "simulate_closed_loop",
    "station_lcm",
]
