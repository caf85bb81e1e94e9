"""The hybrid rolling diagram: a hand-acceleration source drives a SpatialHybridPlant, which goes
on through rolling, sliding, flight and impacts (a dynamic scenario with `hybrid.enabled`)."""

from __future__ import annotations

import dataclasses as dc
import math
import time

import numpy as np
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorStatus
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import VectorLogSink

from rolling_drake.diagrams.dynamic_rolling import MakeHandAccelerationSource, max_logged_step
from rolling_drake.diagrams.simulation import AdvanceWithProgress
from rolling_drake.errors import ScenarioError
from rolling_drake.hybrid.framework import HybridError
from rolling_drake.hybrid.spatial import CONTACT_MODES, SpatialHybridModel, shapes_from_spec
from rolling_drake.systems.spatial_hybrid_plant import SpatialHybridPlant


@dc.dataclass
class HybridRun:
    """A dynamic scenario simulated through contact transitions (scenario `hybrid.enabled`).

    Attributes:
        scenario: the scenario that ran.
        model: its SpatialHybridModel (rolling_drake.hybrid.spatial).
        t: sample times (N,) [s]: every accepted integrator step.
        x: hybrid states (N, 38) (SPATIAL_STATE_NAMES); in the contact modes the free body's
            part is computed from the contact part (so it always describes the object).
        modes: the mode at each sample (N names).
        contact_wrench: (N, 6) the hand's wrench on the object in {c_h} (zero in flight).
        contact_point_space: (N, 3) the contact point in {s} (in flight the object's point
            nearest the hand).
        energy: (N,) the object's kinetic + gravitational energy [J].
        mode_history: the ModeRecords (mode, entry time, guard, entry state).
        events: why the run ended early (a terminal mode or Ctrl-C), as DynamicRun.events.
        status: SimulatorStatus.FormatMessage() of the run.
        wall_time: wall-clock time of the simulation [s].
    """

    scenario: object
    model: object
    t: np.ndarray
    x: np.ndarray
    modes: list
    contact_wrench: np.ndarray
    contact_point_space: np.ndarray
    energy: np.ndarray
    mode_history: tuple
    events: list
    status: str
    wall_time: float

    @property
    def stopped_early(self) -> bool:
        return bool(self.events)

    @property
    def real_time_factor(self) -> float:
        return float(self.t[-1] / self.wall_time) if self.wall_time > 0 else math.inf


def MakeHybridModel(scenario):
    """The SpatialHybridModel of a dynamic scenario with `hybrid` (its dynamics, pair shapes,
    mu_k, restitution and capture_speed).

    Raises:
        ScenarioError: a pair the hybrid modes do not support (names pair.object / pair.hand),
            or a rejected hybrid option (names hybrid.*).
    """
    options = scenario.hybrid
    if scenario.pair.friction_model != "rolling":
        raise ScenarioError(
            "pair.friction_model: hybrid.enabled needs 'rolling' (free spin: the sliding mode's "
            f"spin torque is zero), got {scenario.pair.friction_model!r}"
        )
    try:
        body, hand = shapes_from_spec(
            scenario.pair.object, scenario.pair.hand, plate_size=options.plate_size
        )
        return SpatialHybridModel(
            scenario.make_dynamics(),
            body,
            hand,
            mu_k=options.mu_k,
            restitution=float(options.restitution),
            capture_speed=float(options.capture_speed),
        )
    except HybridError as e:
        raise ScenarioError(str(e).replace("hybrid: ", "", 1)) from e


def MakeHybridRollingDiagram(scenario, model: SpatialHybridModel) -> Diagram:
    """Builds the hybrid rolling diagram of a dynamic scenario.

    Subsystems: `plant` (SpatialHybridPlant of `model`, starting rolling),
    `hand_acceleration_source` (MakeHandAccelerationSource), and VectorLogSinks logging every
    accepted step: `hybrid_state_log` (38), `mode_log` (1: the mode's index),
    `contact_wrench_log` (6). Exported outputs: `plant.hybrid_state`, `plant.mode`,
    `plant.contact_wrench`, `plant.object_pose` (RigidTransform X_SO), `plant.mode_history`.

    Returns:
        The diagram, named "hybrid_rolling".
    """
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("plant", SpatialHybridPlant(model, initial_mode="rolling"))
    source = builder.AddNamedSystem(
        "hand_acceleration_source", MakeHandAccelerationSource(scenario)
    )
    builder.Connect(source.get_output_port(0), plant.GetInputPort("hand_acceleration"))
    for name, size in (("hybrid_state", model.num_states), ("mode", 1), ("contact_wrench", 6)):
        log = builder.AddNamedSystem(f"{name}_log", VectorLogSink(size, 0.0))
        builder.Connect(plant.GetOutputPort(name), log.get_input_port())
    for name in ("hybrid_state", "mode", "contact_wrench", "object_pose", "mode_history"):
        builder.ExportOutput(plant.GetOutputPort(name), f"plant.{name}")
    diagram = builder.Build()
    diagram.set_name("hybrid_rolling")
    return diagram


def SimulateHybridScenario(scenario, duration: float | None = None, progress=None) -> HybridRun:
    """Simulates a dynamic scenario through rolling, sliding, flight and impacts
    (SpatialHybridPlant), from its consistent (rolling) initial state, logging every accepted
    step (capped at the dynamic runs' step) and the mode history. A terminal mode (the plate's
    edge, a chart boundary) ends the run with a named event.

    Returns:
        The HybridRun.
    """
    duration = scenario.duration if duration is None else float(duration)
    if not (math.isfinite(duration) and duration > 0):
        raise ScenarioError(f"duration: must be positive and finite, got {duration}")
    model = MakeHybridModel(scenario)
    x0 = model.from_rolling_state(scenario.initial_state(model.dynamics))
    diagram = MakeHybridRollingDiagram(scenario, model)
    plant = diagram.GetSubsystemByName("plant")
    simulator = Simulator(diagram)
    ApplySimulatorConfig(scenario.simulator, simulator)
    integrator = simulator.get_mutable_integrator()
    integrator.set_maximum_step_size(
        min(integrator.get_maximum_step_size(), max_logged_step(duration))
    )
    context = simulator.get_mutable_context()
    context.SetAccuracy(scenario.simulator.accuracy)  # the witnesses' isolation uses it
    plant_context = plant.GetMyMutableContextFromRoot(context)
    plant.set_state(plant_context, "rolling", x0)
    start_time = scenario.simulator.start_time
    start = time.perf_counter()
    status = simulator.Initialize()
    interrupted = False
    if status.reason() != SimulatorStatus.ReturnReason.kReachedTerminationCondition:
        outcome = AdvanceWithProgress(simulator, start_time + duration, progress)
        if outcome.error is not None:
            raise outcome.error
        status = outcome.status or status
        interrupted = outcome.interrupted
    wall_time = time.perf_counter() - start
    history = plant.mode_history(plant_context)
    events = []
    if status.reason() == SimulatorStatus.ReturnReason.kReachedTerminationCondition:
        last = history[-1]
        events.append(
            {
                "event": last.mode,
                "time": float(last.time) - start_time,
                "message": status.FormatMessage(),
            }
        )
    if interrupted:
        events.append(
            {
                "event": "interrupted",
                "time": context.get_time() - start_time,
                "message": "interrupted by the user",
            }
        )
    data = {
        name: diagram.GetSubsystemByName(f"{name}_log").FindLog(context)
        for name in ("hybrid_state", "mode", "contact_wrench")
    }
    t = data["hybrid_state"].sample_times() - start_time
    x = data["hybrid_state"].data().T.copy()
    mode_index = data["mode"].data()[0].astype(int)
    wrench = data["contact_wrench"].data().T.copy()
    t_end = context.get_time() - start_time
    if interrupted and t.size:
        # A step cut short by Ctrl-C leaves no valid state in the context: end at the last log.
        t_end = float(t[-1])
        events[-1]["time"] = t_end
    if t.size == 0 or t[-1] < t_end - 1e-9 * max(1.0, t_end):
        t = np.append(t, t_end)
        x = np.vstack([x.reshape(-1, model.num_states), plant.state(plant_context)])
        mode_index = np.append(mode_index, model.transition_map.index(plant.mode(plant_context)))
        last_wrench = plant.GetOutputPort("contact_wrench").Eval(plant_context)
        wrench = np.vstack([wrench.reshape(-1, 6), last_wrench])
    modes = [model.transition_map.names[i] for i in mode_index]
    points, energy = [], []
    for k, (mode, xi) in enumerate(zip(modes, x, strict=True)):
        if mode in CONTACT_MODES:
            # The free body from the integrated contact part; the contact point on the hand.
            x[k] = xi = model.free_body_from_contact(xi)
            R_sh, p_sh = model.hand_pose(xi)
            points.append(p_sh + R_sh @ model.pair.hand.position(xi[8], xi[9]))
        else:
            points.append(model.hand_contact(xi).point)
        energy.append(model.energy(mode, xi))
    return HybridRun(
        scenario=scenario,
        model=model,
        t=t,
        x=x,
        modes=modes,
        contact_wrench=wrench,
        contact_point_space=np.array(points),
        energy=np.array(energy),
        mode_history=history,
        events=events,
        status=status.FormatMessage(),
        wall_time=wall_time,
    )
