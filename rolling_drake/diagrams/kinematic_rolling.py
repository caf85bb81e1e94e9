"""The kinematic rolling diagram: a prescribed omega_rel drives a KinematicRollingPlant."""

from __future__ import annotations

import dataclasses as dc
import math
import time

import numpy as np
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource, VectorLogSink
from pydrake.trajectories import PiecewisePolynomial

from rolling_drake.errors import ScenarioError
from rolling_drake.scenarios import Scenario

# Logged samples per second of simulated time (at least MIN_SAMPLES in all): enough for smooth
# plots and 30 fps animations.
SAMPLE_RATE = 100.0  # [Hz]
MIN_SAMPLES = 200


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


def _sample_period(duration: float) -> float:
    count = max(MIN_SAMPLES, math.ceil(duration * SAMPLE_RATE))
    return duration / count


def MakeKinematicRollingDiagram(
    scenario: Scenario, *, pair=None, duration: float | None = None
) -> Diagram:
    """Builds the kinematic rolling diagram of a scenario.

    Subsystems: `plant` (KinematicRollingPlant), `omega_rel_source` (see MakeOmegaSource),
    `contact_coordinates_log` and `omega_rel_log` (VectorLogSinks sampling uniformly, at least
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
    period = _sample_period(scenario.duration if duration is None else duration)
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem(
        "plant", KinematicRollingPlant(pair, friction_model=scenario.pair.friction_model)
    )
    source = builder.AddNamedSystem("omega_rel_source", MakeOmegaSource(scenario))
    builder.Connect(source.get_output_port(0), plant.GetInputPort("omega_rel"))
    q_log = builder.AddNamedSystem("contact_coordinates_log", VectorLogSink(5, period))
    builder.Connect(plant.GetOutputPort("state"), q_log.get_input_port())
    omega_log = builder.AddNamedSystem("omega_rel_log", VectorLogSink(scenario.omega_size, period))
    builder.Connect(source.get_output_port(0), omega_log.get_input_port())
    builder.ExportOutput(plant.GetOutputPort("state"), "plant.state")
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
    """

    scenario: Scenario
    pair: object
    t: np.ndarray
    q: np.ndarray
    omega: np.ndarray
    qdot: np.ndarray
    rolling_constraint_residual: np.ndarray
    wall_time: float

    @property
    def q_final(self) -> np.ndarray:
        return self.q[-1]

    def omega3(self) -> np.ndarray:
        """omega_rel padded to (wx, wy, wz), (N, 3) [rad/s]."""
        return np.hstack([self.omega, np.zeros((self.omega.shape[0], 3 - self.omega.shape[1]))])


def SimulateKinematicScenario(scenario: Scenario, *, duration: float | None = None) -> KinematicRun:
    """Simulates a kinematic scenario from q_start with its SimulatorConfig.

    Args:
        scenario: the scenario; must prescribe omega_rel or omega_rel_table.
        duration: overrides scenario.duration [s].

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
    plant = diagram.GetSubsystemByName("plant")
    plant.GetMyMutableContextFromRoot(context).SetContinuousState(
        np.array(scenario.q_start, dtype=float)
    )
    start = time.perf_counter()
    simulator.Initialize()
    simulator.AdvanceTo(scenario.simulator.start_time + duration)
    wall_time = time.perf_counter() - start

    q_log = diagram.GetSubsystemByName("contact_coordinates_log").FindLog(context)
    omega_log = diagram.GetSubsystemByName("omega_rel_log").FindLog(context)
    t = q_log.sample_times() - scenario.simulator.start_time
    q = q_log.data().T.copy()
    omega = omega_log.data().T.copy()
    final_q = plant.GetOutputPort("state").Eval(plant.GetMyContextFromRoot(context))
    if t.size == 0 or t[-1] < duration - 1e-9 * max(1.0, duration):
        # The last periodic sample can fall a round-off short of the end: add the end state.
        t = np.append(t, duration)
        q = np.vstack([q, final_q])
        omega = np.vstack([omega, scenario.omega_at(duration)])
    run = KinematicRun(
        scenario=scenario,
        pair=pair,
        t=t,
        q=q,
        omega=omega,
        qdot=np.zeros_like(q),
        rolling_constraint_residual=np.zeros(t.size),
        wall_time=wall_time,
    )
    omega3 = run.omega3()
    for i in range(t.size):
        run.qdot[i] = pair.first_order(q[i], omega3[i])
        residual = pair.rolling_constraint_residual(q[i], run.qdot[i])
        run.rolling_constraint_residual[i] = float(np.max(np.abs(residual)))
    return run
