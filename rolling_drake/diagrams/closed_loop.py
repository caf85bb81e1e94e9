"""The closed-loop diagram: a plant stabilized about a nominal trajectory by TVLQR (Ch. 3.7.4)."""

from __future__ import annotations

import dataclasses as dc
import time

import numpy as np
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import Diagram, DiagramBuilder, System
from pydrake.systems.primitives import TrajectorySource, VectorLogSink

from rolling_drake.control.linearization import plant_ports
from rolling_drake.control.nominal import NominalTrajectory
from rolling_drake.control.tvlqr import MakeTvlqrController, TvlqrOptions

# Logged samples over the nominal's duration (VectorLogSink publish period = duration / this).
LOG_SAMPLES = 200


def MakeClosedLoopDiagram(
    plant: System,
    nominal: NominalTrajectory,
    controller_options: TvlqrOptions | None = None,
    *,
    tvlqr=None,
    controller: Diagram | None = None,
    input_port_name: str | None = None,
    state_port_name: str | None = None,
    log_period: float | None = None,
    meshcat=None,
) -> Diagram:
    """Wires a plant, its nominal trajectory and the TVLQR controller into one Diagram.

    The plant is any (TemplateSystem) plant with one vector command input and a `state`
    output. The controller is its own sub-Diagram `controller` (input `state`, output
    `command`; see MakeTvlqrController), so a hardware interface can replace `plant` while the
    controller stays the same.

    Subsystems: `plant`, `controller`, `nominal_state` (TrajectorySource x_nom), `nominal_command`
    (TrajectorySource u_nom), VectorLogSinks `state_log`, `nominal_state_log`, `command_log`.

    Exported output ports (`<subsystem>.<port>`):
        plant.state: the plant's state x (n) (q for the kinematic plant [rad]).
        nominal_state.state: x_nom(t) (n).
        controller.command: the (saturated) command sent to the plant (m) [rad/s for omega_rel].

    Args:
        plant: the plant; it is added to (owned by) the diagram.
        nominal: x_nom(t), u_nom(t).
        controller_options: TvlqrOptions (default: thesis Table 3.2, |u| <= 30).
        tvlqr: a precomputed ComputeTvlqr result (else computed here).
        controller: a prebuilt controller Diagram (input `state`, output `command`) to use instead.
        input_port_name, state_port_name: the plant's command input / state output, if ambiguous.
        log_period: VectorLogSink publish period [s] (default duration / LOG_SAMPLES).
        meshcat: reserved for a live visualizer; animations are exported from the logs afterwards
            (rolling_drake.visualization), so it is currently unused.

    Returns:
        The Diagram, named "closed_loop" (or "open_loop" if controller_options.feedback is False).
    """
    del meshcat  # see the docstring
    options = controller_options or TvlqrOptions()
    input_port, state_port = plant_ports(plant, input_port_name, state_port_name)
    if state_port is None:
        raise ValueError(
            "MakeClosedLoopDiagram: the plant has no `state` output port; name it with "
            "state_port_name"
        )
    if controller is None:
        controller = MakeTvlqrController(plant, nominal, options, tvlqr=tvlqr)
    period = log_period or (nominal.end_time - nominal.start_time) / LOG_SAMPLES
    n, m = nominal.num_states, nominal.num_inputs

    builder = DiagramBuilder()
    builder.AddNamedSystem("plant", plant)
    builder.AddNamedSystem("controller", controller)
    builder.Connect(state_port, controller.GetInputPort("state"))
    builder.Connect(controller.GetOutputPort("command"), input_port)
    x_nom = builder.AddNamedSystem("nominal_state", TrajectorySource(nominal.state))
    u_nom = builder.AddNamedSystem("nominal_command", TrajectorySource(nominal.command))
    for name, port, size in (
        ("state_log", state_port, n),
        ("nominal_state_log", x_nom.get_output_port(), n),
        ("command_log", controller.GetOutputPort("command"), m),
        ("nominal_command_log", u_nom.get_output_port(), m),
    ):
        log = builder.AddNamedSystem(name, VectorLogSink(size, period))
        builder.Connect(port, log.get_input_port())
    builder.ExportOutput(state_port, "plant.state")
    builder.ExportOutput(x_nom.get_output_port(), "nominal_state.state")
    builder.ExportOutput(controller.GetOutputPort("command"), "controller.command")
    diagram = builder.Build()
    diagram.set_name("closed_loop" if options.feedback else "open_loop")
    return diagram


@dc.dataclass
class ClosedLoopLog:
    """A closed-loop run, sampled by the diagram's VectorLogSinks (plus the final instant).

    Attributes:
        t: sample times (N,) [s].
        state: x (N, n).
        nominal_state: x_nom (N, n).
        command: the command sent (N, m).
        nominal_command: u_nom (N, m).
        error: eps(x, x_nom) (N, n), wrapped in the periodic coordinates.
        wall_time: wall-clock time of the simulation [s].
        termination: empty, or the plant's reason for stopping early (e.g. a dynamic plant's
            `contact_lost ...`): the log then ends there.
    """

    t: np.ndarray
    state: np.ndarray
    nominal_state: np.ndarray
    command: np.ndarray
    nominal_command: np.ndarray
    error: np.ndarray
    wall_time: float
    termination: str = ""

    @property
    def error_norm(self) -> np.ndarray:
        """||eps(q(t))|| (N,) as in Fig 3.9."""
        return np.linalg.norm(self.error, axis=1)

    @property
    def initial_error(self) -> float:
        return float(self.error_norm[0])

    @property
    def final_error(self) -> float:
        return float(self.error_norm[-1])

    @property
    def realtime_factor(self) -> float:
        return float((self.t[-1] - self.t[0]) / self.wall_time) if self.wall_time > 0 else np.inf


def simulate_closed_loop(
    diagram: Diagram,
    q0,
    duration: float,
    *,
    simulator_config: SimulatorConfig | None = None,
) -> ClosedLoopLog:
    """Simulates a MakeClosedLoopDiagram diagram from the plant state q0.

    Args:
        diagram: the closed- (or open-) loop diagram.
        q0: the plant's initial state (e.g. q_nom(t0) + eps(q(0))).
        duration: simulated time [s] (normally the nominal's duration).
        simulator_config: default Dormand-Prince RK5 at accuracy 1e-8 (the TVLQR gains near the
            end of the horizon are stiff; the error control resolves them).

    Returns:
        The logged run; the errors are wrapped with the plant's pair, if it has one.
    """
    plant = diagram.GetSubsystemByName("plant")
    source = diagram.GetSubsystemByName("nominal_state")
    simulator = Simulator(diagram)
    config = simulator_config or SimulatorConfig(integration_scheme="runge_kutta5", accuracy=1e-8)
    ApplySimulatorConfig(config, simulator)
    context = simulator.get_mutable_context()
    # Witness functions (e.g. the dynamic plant's contact events) need the context's accuracy.
    context.SetAccuracy(config.accuracy)
    source_context = source.GetMyContextFromRoot(context)
    plant.GetMyMutableContextFromRoot(context).SetContinuousState(np.asarray(q0, dtype=float))
    t0 = context.get_time()
    start = time.perf_counter()
    status = simulator.Initialize()
    if status.reason() != status.ReturnReason.kReachedTerminationCondition:
        status = simulator.AdvanceTo(t0 + float(duration))
    stopped = status.reason() == status.ReturnReason.kReachedTerminationCondition
    wall_time = time.perf_counter() - start

    def read(name):
        log = diagram.GetSubsystemByName(name).FindLog(context)
        return log.sample_times().copy(), log.data().T.copy()

    t, x = read("state_log")
    _, xn = read("nominal_state_log")
    _, u = read("command_log")
    _, un = read("nominal_command_log")
    end = context.get_time() if stopped else t0 + float(duration)
    if t.size == 0 or t[-1] < end - 1e-9 * max(1.0, end):
        # Add the final instant (the periodic log can stop a round-off short of it).
        t = np.append(t, end)
        x = np.vstack([x, diagram.GetOutputPort("plant.state").Eval(context)])
        xn = np.vstack([xn, source.get_output_port().Eval(source_context)])
        u = np.vstack([u, diagram.GetOutputPort("controller.command").Eval(context)])
        u_source = diagram.GetSubsystemByName("nominal_command")
        un = np.vstack(
            [un, u_source.get_output_port().Eval(u_source.GetMyContextFromRoot(context))]
        )
    pair = getattr(plant, "pair", None)
    if pair is not None and x.shape[1] == 5:
        error = pair.coordinate_error(x, xn)
    else:
        error = x - xn
    return ClosedLoopLog(
        t=t,
        state=x,
        nominal_state=xn,
        command=u,
        nominal_command=un,
        error=error,
        wall_time=wall_time,
        termination=status.FormatMessage() if stopped else "",
    )


__all__ = ["LOG_SAMPLES", "ClosedLoopLog", "MakeClosedLoopDiagram", "simulate_closed_loop"]
