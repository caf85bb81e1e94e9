"""The kinematic rolling diagram: a prescribed omega_rel drives a KinematicRollingPlant."""

from __future__ import annotations

import dataclasses as dc
import math
import re
from collections.abc import Callable

import numpy as np
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource, VectorLogSink
from pydrake.trajectories import PiecewisePolynomial

from rolling_drake.diagrams.simulation import AdvanceWithProgress
from rolling_drake.errors import ScenarioError
from rolling_drake.scenarios import Scenario

# The kinematic plant's state output (q = (u_o, v_o, u_h, v_h, psi)).
STATE_PORT = "state"

# Logged samples per second of simulated time (at least MIN_SAMPLES, at most MAX_SAMPLES in all):
# enough for smooth plots and 30 fps animations, bounded in memory for very long runs.
SAMPLE_RATE = 100.0  # [Hz]
MIN_SAMPLES = 200
MAX_SAMPLES = 100_000


def MakeOmegaSource(scenario: Scenario) -> LeafSystem:
    """The scenario's prescribed omega_rel as a source system (output port 0, [rad/s]).

    A constant omega_rel gives a ConstantVectorSource; a table gives a TrajectorySource of the
    first-order-hold PiecewisePolynomial through the rows (held at the last row afterwards).

    Raises:
        ScenarioError: the scenario prescribes no omega_rel.
    """
    if scenario.omega_rel is not None:
        return ConstantVectorSource(np.array(scenario.omega_rel, dtype=float))
    if scenario.omega_rel_table is not None:
        table = scenario.omega_rel_table
        samples = np.array(table.values, dtype=float).T  # (n, N): one column per time
        trajectory = PiecewisePolynomial.FirstOrderHold(np.array(table.t, dtype=float), samples)
        return TrajectorySource(trajectory)
    raise ScenarioError(
        f"omega_rel: scenario {scenario.name!r} prescribes no relative angular velocity "
        "(give omega_rel or omega_rel_table to simulate it)"
    )


def sample_period(duration: float) -> float:
    """The logging period of a run of this duration [s] (see SAMPLE_RATE)."""
    count = min(MAX_SAMPLES, max(MIN_SAMPLES, math.ceil(duration * SAMPLE_RATE)))
    return duration / count


def MakeKinematicRollingDiagram(
    scenario: Scenario, *, pair=None, duration: float | None = None
) -> Diagram:
    """Builds the kinematic rolling diagram of a scenario.

    Subsystems: `plant` (KinematicRollingPlant), `omega_rel_source` (see MakeOmegaSource),
    `state_log` and `omega_rel_log` (VectorLogSinks sampling uniformly, at least
    SAMPLE_RATE per second). Exported outputs: `plant.state` (5: u_o, v_o, u_h,
    v_h, psi) and `plant.object_pose` (RigidTransform X_HO).

    Args:
        scenario: the scenario (pair, friction model, omega_rel).
        pair: the scenario's RollingPair if already built (else built from the scenario).
        duration: the run's length, which sets the logging period (default scenario.duration).

    Returns:
        The diagram, named "kinematic_rolling".
    """
    from rolling_drake.systems import KinematicRollingPlant

    pair = scenario.make_pair() if pair is None else pair
    period = sample_period(scenario.duration if duration is None else duration)
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem(
        "plant",
        KinematicRollingPlant(
            pair, friction_model=scenario.pair.friction_model, stop_at_chart_boundary=True
        ),
    )
    source = builder.AddNamedSystem("omega_rel_source", MakeOmegaSource(scenario))
    builder.Connect(source.get_output_port(0), plant.GetInputPort("omega_rel"))
    q_log = builder.AddNamedSystem("state_log", VectorLogSink(5, period))
    builder.Connect(plant.GetOutputPort(STATE_PORT), q_log.get_input_port())
    omega_log = builder.AddNamedSystem("omega_rel_log", VectorLogSink(scenario.omega_size, period))
    builder.Connect(source.get_output_port(0), omega_log.get_input_port())
    builder.ExportOutput(plant.GetOutputPort(STATE_PORT), "plant.state")
    builder.ExportOutput(plant.GetOutputPort("object_pose"), "plant.object_pose")
    diagram = builder.Build()
    diagram.set_name("kinematic_rolling")
    return diagram


@dc.dataclass
class KinematicRun:
    """The result of simulating a kinematic scenario.

    Attributes:
        scenario: the scenario that ran.
        pair: its RollingPair.
        t: sample times (N,) [s], uniform, from 0 to the duration.
        q: contact coordinates (N, 5), as integrated (periodic coordinates not wrapped).
        omega: prescribed omega_rel (N, 2 or 3) [rad/s] in {c_h}.
        qdot: q rates (N, 5) from the first-order kinematics at the samples.
        rolling_constraint_residual: per-sample max |residual| of the rolling constraint (N,).
        wall_time: wall-clock time of the simulation [s].
        events: why the run ended before its duration ({event, time, message}: `chart_boundary`
            when the contact reached a chart's singular point or bound, `interrupted` on
            Ctrl-C); empty when it ran to the end.
    """

    scenario: Scenario
    pair: object
    t: np.ndarray
    q: np.ndarray
    omega: np.ndarray
    qdot: np.ndarray
    rolling_constraint_residual: np.ndarray
    wall_time: float
    events: list[dict] = dc.field(default_factory=list)

    @property
    def stopped_early(self) -> bool:
        return bool(self.events)

    @property
    def q_final(self) -> np.ndarray:
        return self.q[-1]

    def omega3(self) -> np.ndarray:
        """omega_rel padded to (wx, wy, wz), (N, 3) [rad/s]."""
        return np.hstack([self.omega, np.zeros((self.omega.shape[0], 3 - self.omega.shape[1]))])


def SimulateKinematicScenario(
    scenario: Scenario,
    *,
    duration: float | None = None,
    progress: Callable[[str], None] | None = None,
) -> KinematicRun:
    """Simulates a kinematic scenario from q_start with its SimulatorConfig.

    A contact that reaches a chart's singular point or bound, and Ctrl-C, end the run early
    with what was computed up to then and a named entry in `events` (never an exception).

    Args:
        scenario: the scenario; must prescribe omega_rel or omega_rel_table.
        duration: overrides scenario.duration [s].
        progress: receives a line every few seconds on long runs (time, fraction, estimate).

    Returns:
        The sampled run, with the rolling-constraint residual evaluated at every sample.
    """
    duration = scenario.duration if duration is None else float(duration)
    if not (math.isfinite(duration) and duration > 0):
        raise ScenarioError(f"duration: must be positive and finite, got {duration}")
    pair = scenario.make_pair()
    diagram = MakeKinematicRollingDiagram(scenario, pair=pair, duration=duration)
    simulator = Simulator(diagram)
    ApplySimulatorConfig(scenario.simulator, simulator)
    context = simulator.get_mutable_context()
    context.SetAccuracy(scenario.simulator.accuracy)  # the chart witnesses' isolation uses it
    plant = diagram.GetSubsystemByName("plant")
    plant.GetMyMutableContextFromRoot(context).SetContinuousState(
        np.array(scenario.q_start, dtype=float)
    )
    start_time = scenario.simulator.start_time
    simulator.Initialize()
    outcome = AdvanceWithProgress(simulator, start_time + duration, progress)
    events = []
    if outcome.reached_termination:
        message = outcome.status.FormatMessage()
        quoted = re.search(r'message: "(.*)"', message)  # the plant's own words
        message = quoted.group(1) if quoted else message
        name = re.search(r"chart_boundary:\w+", message)
        events.append(
            {
                "event": name.group(0) if name else "termination",
                "time": outcome.status.return_time() - start_time,
                "message": message,
            }
        )
    if outcome.error is not None:
        message = " ".join(str(outcome.error).split())
        events.append({"event": "chart_boundary", "time": None, "message": message})
    if outcome.interrupted:
        events.append({"event": "interrupted", "time": None, "message": "interrupted by the user"})

    q_log = diagram.GetSubsystemByName("state_log").FindLog(context)
    omega_log = diagram.GetSubsystemByName("omega_rel_log").FindLog(context)
    t = q_log.sample_times() - start_time
    q = q_log.data().T.copy().reshape(-1, 5)
    omega = omega_log.data().T.copy().reshape(-1, scenario.omega_size)
    if outcome.error is not None or outcome.interrupted:
        # The context may hold a step that failed part-way: end at the last logged sample, where
        # the state is known to be valid.
        t_end = float(t[-1]) if t.size else 0.0
        for event in events:
            event["time"] = t_end
    else:
        # Ran to the end or to a witness's stop: the context holds that instant's state.
        t_end = events[0]["time"] if events else duration
        final_q = plant.GetOutputPort(STATE_PORT).Eval(plant.GetMyContextFromRoot(context))
        if t.size == 0 or t[-1] < t_end - 1e-9 * max(1.0, t_end):
            # The last periodic sample can fall a round-off short of the end: add the end state.
            t = np.append(t, t_end)
            q = np.vstack([q, final_q])
            omega = np.vstack([omega, scenario.omega_at(t_end)])
    omega3 = np.hstack([omega, np.zeros((omega.shape[0], 3 - omega.shape[1]))])
    qdot = np.array([pair.first_order(qi, wi) for qi, wi in zip(q, omega3, strict=True)])
    qdot = qdot.reshape(-1, 5)
    residual = np.array(
        [
            float(np.max(np.abs(pair.rolling_constraint_residual(qi, qdi))))
            for qi, qdi in zip(q, qdot, strict=True)
        ]
    )
    return KinematicRun(
        scenario=scenario,
        pair=pair,
        t=t,
        q=q,
        omega=omega,
        qdot=qdot,
        rolling_constraint_residual=residual,
        wall_time=outcome.wall_time,
        events=events,
    )
