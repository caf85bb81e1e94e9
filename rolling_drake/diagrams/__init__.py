"""Diagram builders: wiring of systems into runnable Diagrams (no math of their own), and the
functions that run them (SimulateKinematicScenario, SimulateDynamicScenario,
simulate_closed_loop, AdvanceWithProgress)."""

from rolling_drake.lazy_exports import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(
    __name__,
    {
        "closed_loop": (
            "LOG_SAMPLES",
            "ClosedLoopLog",
            "MakeClosedLoopDiagram",
            "simulate_closed_loop",
        ),
        "dynamic_rolling": (
            "DynamicRun",
            "MakeDynamicRollingDiagram",
            "MakeHandAccelerationSource",
            "SimulateDynamicScenario",
        ),
        "hybrid_rolling": (
            "HybridRun",
            "MakeHybridModel",
            "MakeHybridRollingDiagram",
            "SimulateHybridScenario",
        ),
        "kinematic_rolling": (
            "KinematicRun",
            "MakeKinematicRollingDiagram",
            "MakeOmegaSource",
            "SimulateKinematicScenario",
        ),
        "planar_controller": (
            "CONTROLLER_INPUTS",
            "CONTROLLER_OUTPUT",
            "MakePlanarClosedLoop",
            "MakePlanarController",
        ),
        "planar_hardware_station": (
            "MakePlanarHardwareStation",
            "station_lcm",
        ),
        "planar_station": (
            "HYBRID_STATION_OUTPUTS",
            "STATION_INPUTS",
            "STATION_OUTPUTS",
            "MakePlanarStation",
            "SetPlanarStationInitialState",
        ),
        "simulation": (
            "AdvanceOutcome",
            "AdvanceWithProgress",
        ),
    },
)
