"""Nominal trajectories xi_nom(t) = (q_nom(t), Omega_nom(t)) (Ch. 3.7.1) as Drake trajectories."""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import DiagramBuilder, System
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import PiecewisePolynomial, Trajectory

from rolling_drake.control.linearization import plant_ports


@dc.dataclass
class NominalTrajectory:
    """A nominal state trajectory and the input that produces it.

    Attributes:
        state: x_nom(t) (for the kinematic plant q_nom(t), 5 rows), a Drake Trajectory.
        command: u_nom(t) (for the kinematic plant Omega_nom(t) [rad/s] in {c_h}), a Trajectory.
    """

    state: Trajectory
    command: Trajectory

    @property
    def start_time(self) -> float:
        return max(self.state.start_time(), self.command.start_time())

    @property
    def end_time(self) -> float:
        return min(self.state.end_time(), self.command.end_time())

    @property
    def num_states(self) -> int:
        return self.state.rows()

    @property
    def num_inputs(self) -> int:
        return self.command.rows()


def ConstantCommandTrajectory(command, start_time: float, end_time: float) -> PiecewisePolynomial:
    """A constant command u(t) = command on [start_time, end_time] as a PiecewisePolynomial."""
    u = np.asarray(command, dtype=float).reshape(-1, 1)
    return PiecewisePolynomial.ZeroOrderHold([start_time, end_time], np.hstack([u, u]))


def simulate_nominal(
    plant: System,
    x0,
    command,
    duration: float,
    *,
    start_time: float = 0.0,
    num_samples: int = 201,
    simulator_config: SimulatorConfig | None = None,
) -> NominalTrajectory:
    """A nominal trajectory made by simulating an open-loop command through `plant`.

    The plant is simulated with Drake (Dormand-Prince RK5 at accuracy 1e-10 unless
    `simulator_config` says otherwise) and sampled uniformly; the state trajectory is the cubic
    Hermite interpolant through the samples with the plant's exact time derivatives, so it
    satisfies x_nom' = f(x_nom, u_nom) at every sample.

    Args:
        plant: a plant with one vector input port and continuous state (e.g. KinematicRollingPlant).
        x0: the initial state.
        command: u_nom(t) as a Drake Trajectory, or a constant vector.
        duration: T [s].
        start_time: t0 [s].
        num_samples: number of uniform samples of the state (>= 2).
        simulator_config: integrator settings for the nominal run.

    Returns:
        The NominalTrajectory on [start_time, start_time + duration].
    """
    t0, t1 = float(start_time), float(start_time) + float(duration)
    if not isinstance(command, Trajectory):
        command = ConstantCommandTrajectory(command, t0, t1)
    # Simulate a clone: the caller's plant stays free to be added to another diagram.
    plant = plant.Clone()
    input_port, _ = plant_ports(plant)
    builder = DiagramBuilder()
    builder.AddNamedSystem("plant", plant)
    source = builder.AddNamedSystem("command", TrajectorySource(command))
    builder.Connect(source.get_output_port(), input_port)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    config = simulator_config or SimulatorConfig(integration_scheme="runge_kutta5", accuracy=1e-10)
    ApplySimulatorConfig(config, simulator)
    context = simulator.get_mutable_context()
    context.SetTime(t0)
    plant_context = plant.GetMyMutableContextFromRoot(context)
    plant_context.SetContinuousState(np.asarray(x0, dtype=float))
    times = np.linspace(t0, t1, max(int(num_samples), 2))
    X = np.zeros((plant_context.num_continuous_states(), times.size))
    Xdot = np.zeros_like(X)
    simulator.Initialize()
    for i, t in enumerate(times):
        if t > context.get_time():
            simulator.AdvanceTo(t)
        X[:, i] = plant_context.get_continuous_state_vector().CopyToVector()
        Xdot[:, i] = plant.EvalTimeDerivatives(plant_context).CopyToVector()
    state = PiecewisePolynomial.CubicHermite(times, X, Xdot)
    return NominalTrajectory(state=state, command=command)
