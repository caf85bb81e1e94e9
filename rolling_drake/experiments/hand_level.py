"""Simulating a planned hand motion on the hand-level hybrid plant (PlanarHybridPlant): the hand
follows its commanded body acceleration exactly (no arm), the object rolls, slides, flies and
lands (rolling_drake.hybrid.planar). The throw-and-catch experiments use it for the plan's
predicted plate wrench (their trials run on the station); the planner's tests for the plan.
"""

from __future__ import annotations

import dataclasses as dc
import time

import numpy as np

from rolling_drake.errors import RollingDrakeError

# Logged samples per second of a hand-level run.
HAND_LEVEL_LOG_RATE = 500.0  # [Hz]


@dc.dataclass
class HybridRun:
    """A hand-level hybrid run.

    Attributes:
        t: (N,) [s]; x: (N, 16) the hybrid states; mode: (N,) the mode names;
        body: (N, 6) the object's (x, z, theta, x', z', theta') in {s} whatever the mode;
        history: the plant's mode history (ModeRecord tuples); ended: the termination message
        ("" if it ran to the end; "error: ..." when the model raised a RollingDrakeError);
        wall_time [s].
    """

    t: np.ndarray
    x: np.ndarray
    mode: np.ndarray
    body: np.ndarray
    history: tuple
    ended: str
    wall_time: float

    def history_dicts(self) -> list[dict]:
        """The mode history as JSON-ready dicts (mode, time, guard)."""
        return [{"mode": r.mode, "time": float(r.time), "guard": r.guard} for r in self.history]


def simulate_hand_plan(
    model,
    nominal,
    x0,
    duration: float,
    *,
    initial_mode: str = "rolling",
    accuracy: float = 1e-8,
    max_step: float = 2e-3,
) -> HybridRun:
    """Runs PlanarHybridPlant(model) from (initial_mode, x0) under HandCommand(nominal).

    Args:
        model: the PlanarHybridModel (the truth).
        nominal: callable(t) -> the planned hand acceleration (3).
        x0: the hybrid 16-state at t = 0.
        duration: simulated time [s].
        initial_mode: the plant's first mode.
        accuracy: the error-controlled RK3's accuracy and the witnesses' isolation accuracy.
        max_step: the integrator's largest step [s].
    """
    from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import VectorLogSink

    from rolling_drake.systems.hand_command import HandCommand
    from rolling_drake.systems.planar_hybrid_plant import PlanarHybridPlant

    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("plant", PlanarHybridPlant(model, initial_mode=initial_mode))
    command = builder.AddNamedSystem("command", HandCommand(nominal))
    builder.Connect(command.get_output_port(), plant.GetInputPort("hand_acceleration"))
    sinks = {}
    for name in ("hybrid_state", "mode"):
        port = plant.GetOutputPort(name)
        sink = builder.AddNamedSystem(
            f"log:{name}", VectorLogSink(port.size(), 1.0 / HAND_LEVEL_LOG_RATE)
        )
        builder.Connect(port, sink.get_input_port())
        sinks[name] = sink
    diagram = builder.Build()
    simulator = Simulator(diagram)
    ApplySimulatorConfig(
        SimulatorConfig(
            integration_scheme="runge_kutta3", accuracy=accuracy, max_step_size=max_step
        ),
        simulator,
    )
    context = simulator.get_mutable_context()
    context.SetAccuracy(accuracy)
    plant_context = plant.GetMyMutableContextFromRoot(context)
    plant.set_state(plant_context, initial_mode, x0)
    start = time.perf_counter()
    ended = ""
    try:
        status = simulator.Initialize()
        if status.reason() != status.ReturnReason.kReachedTerminationCondition:
            status = simulator.AdvanceTo(duration)
        if status.reason() == status.ReturnReason.kReachedTerminationCondition:
            ended = status.FormatMessage()
    except RollingDrakeError as err:
        # The model could not continue (e.g. a reset's contact coordinates out of tolerance):
        # the run ends here, named, with its logs so far.
        ended = f"error: {err}"
    wall = time.perf_counter() - start
    log_x = sinks["hybrid_state"].FindLog(context)
    log_m = sinks["mode"].FindLog(context)
    names = model.transition_map.names
    t = log_x.sample_times().copy()
    x = log_x.data().T.copy()
    modes = np.array([names[int(round(v))] for v in log_m.data()[0]])
    body = np.array([model.object_state(m, xi) for m, xi in zip(modes, x, strict=True)])
    return HybridRun(
        t=t,
        x=x,
        mode=modes,
        body=body,
        history=plant.mode_history(plant_context),
        ended=ended,
        wall_time=wall,
    )
