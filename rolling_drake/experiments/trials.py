"""One trial of a station experiment (RD-6): the simulated station with the trial's randomized
truth, the controller of a precomputed design (closed or open loop), a run, and its logs.

Every trial runs open and closed loop with the same random draws (TrialDraw): the truth's
inertia, centre of mass, semi-axes and friction, the object's initial error and the sensors'
noise seed.
"""

import dataclasses as dc
import math
import re
import time

import numpy as np

# Logged samples per second of the trial logs (the truth, the estimate, the controller's mode).
LOG_RATE = 200.0  # [Hz]
# Failure reasons a trial can end with (RD-6's named reasons).
FAILURE_REASONS = (
    "contact_lost",
    "friction_exceeded",
    "off_plate_edge",
    "fell",
    "estimator_lost",
    "torque_saturated",
    "safe_mode",
    "not_damped",
)
# The station's termination events -> the failure they mean.
EVENT_FAILURES = {
    "contact_lost": "contact_lost",
    "friction_cone_exceeded": "friction_exceeded",
    "off_plate_edge": "off_plate_edge",
    "joint_velocity_limit": "torque_saturated",
}


@dc.dataclass
class TrialSetup:
    """What one trial starts from and what disturbs it.

    Attributes:
        s_o, u_h: the object's initial contact (at rest; the arm at home, at rest).
        duration: simulated time [s].
        disturbance: (times (K,), wrenches (K, 3)) of a zero-order-hold disturbance_wrench
            input (torque about y_s at the centre of mass, force along x_s and z_s), or None.
    """

    s_o: float
    u_h: float
    duration: float
    disturbance: tuple | None = None


@dc.dataclass
class TrialLog:
    """A trial's run: truth and estimate at LOG_RATE, and how it ended.

    Attributes:
        t: (N,) [s]; object_state, estimate: (N, 10) planar states in {s} (truth / controller);
        arm_state: (N, 6) the truth's joint angles and velocities;
        contact_wrench: (N, 3) the truth's (tau_y, f_x, f_z); mode: (N, 3) the controller's
        (mode, reason, since); saturation: (N, 3) the hand controller's flags;
        world_angle: (N,) the object's angle about y_s in {s} [rad];
        event: the station's termination event ("" if it ran to the end);
        wall_time: [s].
    """

    t: np.ndarray
    object_state: np.ndarray
    arm_state: np.ndarray
    estimate: np.ndarray
    contact_wrench: np.ndarray
    mode: np.ndarray
    saturation: np.ndarray
    world_angle: np.ndarray
    event: str
    wall_time: float


def run_trial(scenario, design, setup: TrialSetup, draw, *, closed_loop: bool) -> TrialLog:
    """Simulates one trial of the station under a design's controller.

    Args:
        scenario: the station scenario.
        design: a control.planar_design.PlanarControllerDesign.
        setup: the trial's start, duration and disturbance.
        draw: the trial's config.station.TrialDraw (the truth and the sensor seed).
        closed_loop: the design's feedback law, or only its nominal commands.
    """
    from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import TrajectorySource, VectorLogSink
    from pydrake.trajectories import PiecewisePolynomial

    from rolling_drake.diagrams import (
        MakePlanarClosedLoop,
        MakePlanarController,
        MakePlanarStation,
        SetPlanarStationInitialState,
    )
    from rolling_drake.dynamics.station_truth import station_truth

    truth = station_truth(scenario).with_draw(draw)
    station = MakePlanarStation(scenario, truth=truth, sensor_seed=draw.seed)
    controller = MakePlanarController(scenario, design, closed_loop=closed_loop)
    loop = MakePlanarClosedLoop(station, controller)
    builder = DiagramBuilder()
    builder.AddNamedSystem("loop", loop)
    logs = {}
    for name in (
        "truth.object_state",
        "truth.arm_state",
        "truth.contact_wrench",
        "controller.state_estimate",
        "controller.mode",
        "controller.saturation",
    ):
        port = loop.GetOutputPort(name)
        sink = builder.AddNamedSystem(f"log:{name}", VectorLogSink(port.size(), 1.0 / LOG_RATE))
        builder.Connect(port, sink.get_input_port())
        logs[name] = sink
    if setup.disturbance is not None:
        times, wrenches = setup.disturbance
        source = builder.AddNamedSystem(
            "disturbance",
            TrajectorySource(
                PiecewisePolynomial.ZeroOrderHold(np.asarray(times), np.asarray(wrenches).T)
            ),
        )
        builder.Connect(source.get_output_port(), loop.GetInputPort("disturbance_wrench"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    ApplySimulatorConfig(scenario.simulator, simulator)
    context = simulator.get_mutable_context()
    SetPlanarStationInitialState(station, context, scenario, s_o=setup.s_o, u_h=setup.u_h)
    start = time.perf_counter()
    status = simulator.Initialize()
    if status.reason() != status.ReturnReason.kReachedTerminationCondition:
        status = simulator.AdvanceTo(setup.duration)
    wall = time.perf_counter() - start
    event = ""
    if status.reason() == status.ReturnReason.kReachedTerminationCondition:
        message = status.FormatMessage()
        names = re.findall("|".join(EVENT_FAILURES), message)
        event = names[0] if names else "termination"

    def read(name):
        log = logs[name].FindLog(context)
        return log.sample_times().copy(), log.data().T.copy()

    t, x = read("truth.object_state")
    model = truth.object_model()
    angle = np.array([float(model.object_pose_planar(xi)[2]) for xi in x])
    return TrialLog(
        t=t,
        object_state=x,
        arm_state=read("truth.arm_state")[1],
        estimate=read("controller.state_estimate")[1],
        contact_wrench=read("truth.contact_wrench")[1],
        mode=read("controller.mode")[1],
        saturation=read("controller.saturation")[1],
        world_angle=angle,
        event=event,
        wall_time=wall,
    )


def failure_of(log: TrialLog) -> str | None:
    """The named failure of a run that ended early or went to the safe mode, else None."""
    if log.event:
        return EVENT_FAILURES.get(log.event, log.event)
    safe = log.mode[:, 0] == 2.0
    if np.any(safe):
        reason = log.mode[safe][0, 1]
        return {3.0: "estimator_lost"}.get(reason, "safe_mode")
    return None


def amplitude(t: np.ndarray, angle: np.ndarray, at: float, window: float) -> float:
    """The rocking amplitude at time `at`: half the peak-to-peak angle over [at - window, at]
    (nan if the log ends before `at`). A steady offset (the truth's centre-of-mass offset makes
    the object rest at another angle than the model's) is not rocking and is not counted."""
    if t.size == 0 or t[-1] < at - 1e-9:
        return math.nan
    mask = (t >= at - window - 1e-12) & (t <= at + 1e-12)
    return float(0.5 * (np.max(angle[mask]) - np.min(angle[mask])))
