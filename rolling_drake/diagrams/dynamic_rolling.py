"""The dynamic rolling diagram: a hand-acceleration source drives a DynamicRollingPlant."""

from __future__ import annotations

import dataclasses as dc
import math
import re
import time
from collections.abc import Callable

import numpy as np
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorStatus
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource, VectorLogSink
from pydrake.trajectories import PiecewisePolynomial

from rolling_drake.diagrams.kinematic_rolling import MAX_SAMPLES, SAMPLE_RATE, sample_period
from rolling_drake.diagrams.simulation import AdvanceWithProgress
from rolling_drake.errors import ScenarioError
from rolling_drake.scenarios import Scenario

# The named reasons DynamicRollingPlant's witnesses and initial check stop with.
EVENT_PATTERN = re.compile(
    r"contact_lost|friction_cone_exceeded|spin_friction_exceeded|chart_boundary:\w+"
)
# The energy drift's denominator is max(|E(0)|, TINY_ENERGY) [J].
TINY_ENERGY = 1e-12


def MakeHandAccelerationSource(scenario: Scenario) -> LeafSystem:
    """The scenario's hand body acceleration (6, [rad/s^2, m/s^2] in {h}) as a source system.

    Zero or a constant gives a ConstantVectorSource; a table gives a TrajectorySource of the
    first-order-hold PiecewisePolynomial through its rows (held at the last row afterwards).
    """
    spec = scenario.hand_acceleration
    if spec is not None and spec.t is not None:
        samples = np.array(spec.values, dtype=float).T  # (6, N): one column per time
        return TrajectorySource(
            PiecewisePolynomial.FirstOrderHold(np.array(spec.t, dtype=float), samples)
        )
    return ConstantVectorSource(scenario.hand_acceleration_at(0.0))


def _sample_period(duration: float) -> float:
    return sample_period(duration)


def logs_every_step(duration: float) -> bool:
    """Whether SimulateDynamicScenario logs every accepted step (exact states) rather than
    periodic samples: only while that stays within MAX_SAMPLES samples."""
    return duration * SAMPLE_RATE <= MAX_SAMPLES


def max_logged_step(duration: float) -> float:
    """The longest integrator step [s] SimulateDynamicScenario takes in a run of `duration` s:
    its logs record every accepted step, so this keeps at least SAMPLE_RATE samples per second
    and MIN_SAMPLES in all (as the periodic logs)."""
    return _sample_period(duration)


def MakeDynamicRollingDiagram(
    scenario: Scenario,
    *,
    model=None,
    duration: float | None = None,
    log_every_step: bool = False,
    log_wrench: bool = True,
) -> Diagram:
    """Builds the dynamic rolling diagram of a dynamic scenario.

    Subsystems: `plant` (DynamicRollingPlant of the scenario's dynamics),
    `hand_acceleration_source` (see MakeHandAccelerationSource), `state_log` (22) and
    `contact_wrench_log` (6; unless log_wrench is False), VectorLogSinks sampling uniformly (at
    least SAMPLE_RATE per second), or with log_every_step at every accepted integrator step.
    Exported outputs: `plant.state` (22, CONVENTIONS.md order), `plant.contact_wrench`
    (tau_x, tau_y, tau_z, f_x, f_y, f_z of the hand on the object in {c_h} [N m, N]),
    `plant.object_pose` (RigidTransform X_SO) and `plant.hand_pose` (RigidTransform X_SH).

    Args:
        scenario: a dynamic scenario (with object_inertia).
        model: the scenario's dynamics if already built (else scenario.make_dynamics()).
        duration: the run's length, which sets the logging period (default scenario.duration).
        log_every_step: log every accepted step instead (exact integrator states; a periodic
            log makes the integrator stop at each sample, a third more steps on
            ball_on_rotating_plate); cap the step at max_logged_step(duration) for as many
            samples as the periodic logs.
        log_wrench: add `contact_wrench_log` (SimulateDynamicScenario leaves it out for a
            compiled model and computes the logged states' wrenches in one batch call: logging
            costs a Python callback per step).

    Returns:
        The diagram, named "dynamic_rolling".
    """
    from rolling_drake.systems import DynamicRollingPlant

    model = scenario.make_dynamics() if model is None else model
    # VectorLogSink's period 0 is per-step logging.
    period = (
        0.0
        if log_every_step
        else _sample_period(scenario.duration if duration is None else duration)
    )
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("plant", DynamicRollingPlant(model))
    source = builder.AddNamedSystem(
        "hand_acceleration_source", MakeHandAccelerationSource(scenario)
    )
    builder.Connect(source.get_output_port(0), plant.GetInputPort("hand_acceleration"))
    state_log = builder.AddNamedSystem("state_log", VectorLogSink(model.num_states, period))
    builder.Connect(plant.GetOutputPort("state"), state_log.get_input_port())
    if log_wrench:
        wrench_log = builder.AddNamedSystem("contact_wrench_log", VectorLogSink(6, period))
        builder.Connect(plant.GetOutputPort("contact_wrench"), wrench_log.get_input_port())
    for name in ("state", "contact_wrench", "object_pose", "hand_pose"):
        builder.ExportOutput(plant.GetOutputPort(name), f"plant.{name}")
    diagram = builder.Build()
    diagram.set_name("dynamic_rolling")
    return diagram


@dc.dataclass
class DynamicRun:
    """The result of simulating a dynamic scenario.

    Attributes:
        scenario: the scenario that ran.
        model: its dynamics (RollingDynamics or a compatible backend).
        t: sample times (N,) [s] from 0 to the end (the stop time if an event ended the run).
        s: states (N, 22) (periodic coordinates not wrapped).
        state_names: the column names of s.
        contact_wrench: (N, 6) wrench of the hand on the object in {c_h} [N m, N].
        contact_point_space: (N, 3) the contact point in the space frame [m].
        energy: (N,) kinetic + gravitational energy of the object [J].
        energy_drift: max |E(t) - E(0)| / max(|E(0)|, tiny); a conservation check only when
            the hand is at rest (a moving hand does work on the object).
        constraint_residual: (N,) per-sample max |Eq 5.32/5.33 residual|.
        events: why the run stopped early (empty if it reached the end): dicts with `event`
            (e.g. contact_lost, friction_cone_exceeded, chart_boundary:u_o), `time` [s] and
            `message` (the SimulatorStatus message).
        status: SimulatorStatus.FormatMessage() of the run.
        wall_time: wall-clock time of the simulation [s].
    """

    scenario: Scenario
    model: object
    t: np.ndarray
    s: np.ndarray
    state_names: tuple[str, ...]
    contact_wrench: np.ndarray
    contact_point_space: np.ndarray
    energy: np.ndarray
    energy_drift: float
    constraint_residual: np.ndarray
    events: list[dict]
    status: str
    wall_time: float

    @property
    def final_state(self) -> np.ndarray:
        return self.s[-1]

    @property
    def max_constraint_residual(self) -> float:
        return float(np.max(self.constraint_residual))

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall-clock second."""
        return float(self.t[-1] / self.wall_time) if self.wall_time > 0 else math.inf

    @property
    def stopped_early(self) -> bool:
        return bool(self.events)


def _hand_accelerations(scenario: Scenario, times: np.ndarray) -> np.ndarray:
    """(N, 6) the hand acceleration source's output at the simulator times (as
    MakeHandAccelerationSource: a constant, or the table's first-order hold, held at its ends)."""
    spec = scenario.hand_acceleration
    if spec is not None and spec.t is not None:
        table_t, values = np.asarray(spec.t, dtype=float), np.asarray(spec.values, dtype=float)
        return np.column_stack([np.interp(times, table_t, values[:, i]) for i in range(6)])
    return np.tile(scenario.hand_acceleration_at(0.0), (len(times), 1))


def _events(status: SimulatorStatus) -> list[dict]:
    if status.reason() != SimulatorStatus.ReturnReason.kReachedTerminationCondition:
        return []
    message = status.FormatMessage()
    names = list(dict.fromkeys(EVENT_PATTERN.findall(message))) or ["termination"]
    return [
        {"event": name, "time": float(status.return_time()), "message": message} for name in names
    ]


def SimulateDynamicScenario(
    scenario: Scenario,
    duration: float | None = None,
    progress: Callable[[str], None] | None = None,
) -> DynamicRun:
    """Simulates a dynamic scenario from its consistent initial state with its SimulatorConfig.

    The plant's witness functions stop the run at loss of contact, at the friction limits and
    at a chart boundary; the run then ends there and `events` says why (never a traceback).
    Every accepted integrator step is logged (exact states, not interpolated), with the step
    capped at max_logged_step(duration) (also in fixed-step mode) for at least SAMPLE_RATE
    samples per second. The sampled energy, contact point and constraint residuals come from
    one C call with a compiled model (observables_batch), else state by state.

    Args:
        scenario: a dynamic scenario.
        duration: overrides scenario.duration [s].

    Returns:
        The sampled run.
    """
    duration = scenario.duration if duration is None else float(duration)
    if not (math.isfinite(duration) and duration > 0):
        raise ScenarioError(f"duration: must be positive and finite, got {duration}")
    model = scenario.make_dynamics()
    s0 = scenario.initial_state(model)
    batch = getattr(model, "derivative_and_wrench_batch", None)  # a compiled model
    every_step = logs_every_step(duration)
    diagram = MakeDynamicRollingDiagram(
        scenario,
        model=model,
        duration=duration,
        log_every_step=every_step,
        log_wrench=batch is None,
    )
    simulator = Simulator(diagram)
    ApplySimulatorConfig(scenario.simulator, simulator)
    integrator = simulator.get_mutable_integrator()
    # The step cap also keeps long, periodically logged runs as accurate as logged ones (without
    # it RK5's steps grow past what its error estimate sees near a chart's pole).
    cap = max_logged_step(duration) if every_step else 1.0 / SAMPLE_RATE
    integrator.set_maximum_step_size(min(integrator.get_maximum_step_size(), cap))
    context = simulator.get_mutable_context()
    context.SetAccuracy(scenario.simulator.accuracy)  # witness localization uses it
    plant = diagram.GetSubsystemByName("plant")
    plant_context = plant.GetMyMutableContextFromRoot(context)
    plant_context.SetContinuousState(s0)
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
    events = _events(status)
    for event in events:
        event["time"] -= start_time
    if interrupted:
        events.append(
            {
                "event": "interrupted",
                "time": context.get_time() - start_time,
                "message": "interrupted by the user",
            }
        )

    state_log = diagram.GetSubsystemByName("state_log").FindLog(context)
    t = state_log.sample_times() - start_time
    s = state_log.data().T.copy()
    if batch is None:
        wrench = diagram.GetSubsystemByName("contact_wrench_log").FindLog(context).data().T.copy()
    t_end = context.get_time() - start_time
    if interrupted and t.size:
        # A step cut short by Ctrl-C leaves no valid state in the context: end at the last log.
        t_end = float(t[-1])
        events[-1]["time"] = t_end
    if t.size == 0 or t[-1] < t_end - 1e-9 * max(1.0, t_end):
        # The last logged sample falls short of the end (or the stop time): add the end state.
        t = np.append(t, t_end)
        s = np.vstack(
            [
                s.reshape(-1, model.num_states),
                plant_context.get_continuous_state_vector().CopyToVector(),
            ]
        )
        if batch is None:
            wrench = np.vstack(
                [wrench.reshape(-1, 6), plant.GetOutputPort("contact_wrench").Eval(plant_context)]
            )
    if batch is not None:  # as the plant's contact_wrench output (check_range=False)
        wrench = batch(s, _hand_accelerations(scenario, t + start_time), check_range=False)[1]
    observe = getattr(model, "observables_batch", None)  # a compiled model: one C call
    if observe is not None:
        points, energy, residual = observe(s)
    else:
        points = np.array([model.contact_point_space(si) for si in s])
        energy = np.array([model.energy(si) for si in s])
        residual = np.array([float(np.max(np.abs(model.constraint_residuals(si)))) for si in s])
    drift = float(np.max(np.abs(energy - energy[0])) / max(abs(energy[0]), TINY_ENERGY))
    return DynamicRun(
        scenario=scenario,
        model=model,
        t=t,
        s=s,
        state_names=tuple(model.state_names),
        contact_wrench=wrench,
        contact_point_space=points,
        energy=energy,
        energy_drift=drift,
        constraint_residual=residual,
        events=events,
        status=status.FormatMessage(),
        wall_time=wall_time,
    )
