"""The block-to-ledge experiment (thesis Ch. 2.5-2.6, RD-8 item 5) with RD-6's experiment
contract: the plan once (`control.block_plan`), then every trial open and closed loop with the
same random draws, judged and reported in result.json.

The truth: the trial's block (`truth_model`: inertia, size and friction drawn) on RD-6's planar
3R arm, torque coupled exactly (`hybrid.block_arm.BlockArmModel`: joints and block in one KKT
solve per evaluation in the block's contact mode, plate impacts through the arm's inverse
effective mass, so the hand's velocity jumps too), run through its modes by `hybrid_step`
(RK4 over each 1 ms servo tick with every guard witness checked, crossings located by
bisection, resets and impact modes from the coupled TransitionMap). The joint torques come from
`ArmServo`: RD-6's HandAccelerationController (inverse dynamics of the commanded hand
acceleration with the block's predicted wrench, `predicted_wrench`, fed forward; a PD on its
integrated command; torques clipped at the limits) at 1 kHz on the exact joint state. The arm
is the scenario's (RD-6's randomization draws no arm parameters), so the mismatch is the
block's. A joint past its speed limit ends the run (`joint_velocity_limit`). The camera: the
scenario's station camera (pose noise, latency, drops) at its rate.

Block controller (at the camera's rate, zero-order hold; the plan's feedforward at each servo
tick's midpoint): per primitive, open loop the plan's inputs (no feedback on the block or hand);
closed loop TVLQR with the projection P_i on every command (rolling: `block_balance.project` in
the rolling coordinates, the state from the camera's tilt and the hand; grasp:
`block_plan.project_grasp`, the hand's TVLQR). After the plan's release the hand moves away from
the block (`AWAY_ACCEL` along the plate's -normal for `AWAY_TIME`) and brakes to rest.
The mode estimator (`estimated_mode`: `BlockModel.estimate_mode` on the camera's block pose,
its velocity fitted to the last frames, and the hand state) runs beside it; its agreement with
the truth's mode is reported.

Success: the block at rest (|q_o'| <= REST_SPEED) on the ledge, turned by pi within
ANGLE_TOLERANCE, every corner on the ledge's top and extent. The arm's limits are physics
(clipped torques, the speed limit ends the run) and reported (`arm_max_joint_torque` applied,
`arm_max_joint_speed`, `arm_saturated_fraction` of ticks, `arm_first_saturation_time`,
`arm_failure`); a miss after saturated torques is `torque_saturated` (the block's own reason
in `block_failure`).
"""

from __future__ import annotations

import dataclasses as dc
import math
import time

import numpy as np

from rolling_drake.control import block_slide
from rolling_drake.control.block_balance import project
from rolling_drake.control.block_plan import (
    RELEASE_DROP,
    SEQUENCES,
    BlockPlan,
    plan_block_to_ledge,
    project_grasp,
    roll_coordinates,
    rolling_hand_input,
)
from rolling_drake.dynamics.planar_arm import build_planar_arm
from rolling_drake.errors import ScenarioError
from rolling_drake.hybrid.block import BlockError, BlockModel, parse_mode, station_hand_input
from rolling_drake.hybrid.block_arm import (
    BlockArmModel,
    as_mode,
    corner_rows,
    plate_wrench,
    wrench_in_hand_frame,
)
from rolling_drake.hybrid.block_params import BlockParams, BlockTaskParams
from rolling_drake.systems.hand_acceleration_controller import HandAccelerationController
from rolling_drake.workflows.common import Progress, WorkflowResult

EXPERIMENT = "block_to_ledge"
DEFAULT_SCENARIO = "planar_station"
DEFAULT_TRIALS = 20
RELEASE_LEAD = 0.0  # [s] the hand moves away this long before the plan's release
SETTLE_TIME = 1.5  # [s] simulated after the plan's nominal landing
REST_SPEED = 1e-3  # [m/s, rad/s]
ANGLE_TOLERANCE = 0.1  # [rad]
AWAY_ACCEL, AWAY_TIME = RELEASE_DROP  # [m/s^2] along the plate's -normal, [s]: the plan's
BRAKE_TIME = 0.08  # [s] the hand's braking time constant after the release
INITIAL_OFFSET = 0.001  # [m] the block's initial offset along the plate, +- (drawn)
FAILURE_REASONS = ("not_on_ledge", "not_turned", "not_at_rest", "off_edge", "fell_off_plate",
                   "torque_saturated", "joint_velocity_limit")  # fmt: skip
THESIS = {
    "section": "2.6",
    "closed_loop": "hand-tuned fifth-order polynomials per primitive, gains by hand; the "
    "thesis reports the sequence working on hardware without a success rate",
    "balance_region_of_attraction": "relatively small",
}


@dc.dataclass
class BlockDraw:
    """One trial's draws: the truth's block against the planner's, and its initial offset.

    Attributes:
        inertia_scale: the truth's inertia is (1 + inertia_scale) times the model's.
        size_delta: added to (width, height) [m].
        mu_delta: added to the plate's and the ledge's friction coefficient.
        offset: the block's initial offset along the plate [m].
        seed: the trial's seed for the camera's noise and drops.
    """

    inertia_scale: float = 0.0
    size_delta: list = dc.field(default_factory=lambda: [0.0, 0.0])
    mu_delta: float = 0.0
    offset: float = 0.0
    seed: int = 0

    @staticmethod
    def sample(randomization, rng: np.random.Generator) -> BlockDraw:
        """Uniform in +- the scenario's ranges: inertia (5 %), axes as the size (0.5 mm),
        mu_s as mu (0.1); the offset in +- INITIAL_OFFSET."""
        return BlockDraw(
            inertia_scale=float(rng.uniform(-randomization.inertia, randomization.inertia)),
            size_delta=[float(v) for v in rng.uniform(-randomization.axes, randomization.axes, 2)],
            mu_delta=float(rng.uniform(-randomization.mu_s, randomization.mu_s)),
            offset=float(rng.uniform(-INITIAL_OFFSET, INITIAL_OFFSET)),
            seed=int(rng.integers(0, 2**31 - 1)),
        )


def truth_model(model: BlockModel, draw: BlockDraw) -> BlockModel:
    """The trial's truth: the planner's task with the block drawn."""
    b = model.params.block
    w, h = b.width + draw.size_delta[0], b.height + draw.size_delta[1]
    inertia = b.rotational_inertia * (1.0 + draw.inertia_scale)
    block = BlockParams(w, h, b.mass, inertia, b.mu + draw.mu_delta, b.mu_ledge + draw.mu_delta)
    return BlockModel(dc.replace(model.params, block=block))


def planning_model(model: BlockModel, mu_margin: float) -> BlockModel:
    """The planner's model: the friction coefficients lowered by mu_margin (the randomization's
    range), so every planned force stays inside the cone of any drawn block (the fixed modes'
    dynamics do not depend on mu; only their domains do)."""
    b = model.params.block
    if not mu_margin < min(b.mu, b.mu_ledge):
        raise ScenarioError(f"randomization.mu_s: {mu_margin} must be below the block's mu")
    block = dc.replace(b, mu=b.mu - mu_margin, mu_ledge=b.mu_ledge - mu_margin)
    return BlockModel(dc.replace(model.params, block=block))


def block_draws(scenario, seed: int, count: int) -> list:
    """Trial i's draw from SeedSequence(seed).spawn(count)[i] (as RD-6's `trial_draws`)."""
    children = np.random.SeedSequence(seed).spawn(count)
    r = scenario.station.randomization
    return [BlockDraw.sample(r, np.random.default_rng(c)) for c in children]


# ---- the truth: the hybrid model through its modes -------------------------------------------
def _rk4(model, mode, x, u, h):
    f = lambda y: model.derivative(mode, y, u)  # noqa: E731
    k1 = f(x)
    k2 = f(x + 0.5 * h * k1)
    k3 = f(x + 0.5 * h * k2)
    k4 = f(x + h * k3)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


ENTRY_TOLERANCE = 1e-7  # a witness this far below zero at a mode's entry fires at once


def _negative(model, cm, x, u, tol=-ENTRY_TOLERANCE, before=None):
    """The force witnesses below tol (with `before`: every witness that crossed from >= 0 to
    below -1e-10 since then; one already negative, e.g. the plate's line far beside the
    flying block, is no crossing)."""
    if before is None:
        # At a mode's entry only a force condition already violated fires (a state condition,
        # e.g. a corner below the ledge's line beside the box, fires when it is crossed).
        forces = model.force_witnesses(cm, model.solve(cm, x, u)) if cm.surface else {}
        return {n: v for n, v in forces.items() if v < tol}
    w = model.witnesses(cm, x, u)
    return {n: v for n, v in w.items() if v < -1e-10 <= before.get(n, 0.0)}


def hybrid_step(model, tm, mode: str, x, u, h: float, *, entered: bool = True):
    """One RK4 step of `mode` with input u; a guard crossed inside the step is located by
    bisection, taken (its reset, an impact mode's choice) and the rest of the step integrated
    in the new mode. `model` and `tm`: a BlockModel and its map (x the 12-state, u the hand's
    acceleration) or a BlockArmModel and its map (x its joint-and-block state, u the joint
    torques). `entered`: the mode was just entered or its input jumped (a force condition
    already violated then fires at once). Returns (mode, x, [(time in the step, guard, new
    mode)])."""
    events, left = [], h
    for _ in range(10):
        node = tm[mode]
        if node.terminal or left <= 0:
            break
        cm = as_mode(mode)
        fired = _negative(model, cm, x, u) if entered or events else {}
        if not fired:
            w0 = model.witnesses(cm, x, u)
            x1 = _rk4(model, cm, x, u, left)
            fired = _negative(model, cm, x1, u, before=w0)
            if not fired:
                return mode, x1, events
            lo, hi = 0.0, left
            for _ in range(30):
                mid = 0.5 * (lo + hi)
                if _negative(model, cm, _rk4(model, cm, x, u, mid), u, before=w0):
                    hi = mid
                else:
                    lo = mid
            x = _rk4(model, cm, x, u, hi)
            left -= hi
            fired = _negative(model, cm, x, u, before=w0) or fired
        # The most violated condition whose guard has a consistent target (a face whose
        # normal forces and cone edges all fail leaves through a corner lifting: flight).
        guard = None
        for name in sorted(fired, key=fired.get):
            guard = next((g for g in node.guards if g.name == name and g.enabled(x, u)), None)
            if guard is not None:
                break
        if guard is None:
            return mode, x, events  # no consistent target: stays (the next step re-checks)
        x = guard.reset(x, u)
        target = tm[guard.target]
        if target.instantaneous:
            g2 = target.select_guard(x, u)
            x = g2.reset(x, u)
            mode = g2.target
            name = f"{name}/{g2.name}"
        else:
            mode = guard.target
        if mode == cm.name:
            # Released back into the same mode (a touchdown whose impact fits no contact, e.g.
            # the plate's line beside the block): the rest of the step is integrated as is.
            return mode, _rk4(model, cm, x, u, left), events
        events.append((h - left, name, mode))
    return mode, x, events


# ---- sensors and the arm -----------------------------------------------------------------
class Camera:
    """The station camera: block poses at `rate` with Gaussian noise, delivered `latency` late,
    frames dropped with `drop_rate`."""

    def __init__(self, params, rng: np.random.Generator):
        self.p, self.rng, self.frames, self.next_capture = params, rng, [], 0.0

    def capture(self, t: float, x) -> None:
        while self.next_capture <= t + 1e-12:
            if self.rng.uniform() >= self.p.drop_rate:
                noise = self.rng.normal(0, [self.p.position_noise] * 2 + [self.p.angle_noise])
                self.frames.append((self.next_capture, np.array(x[3:6]) + noise))
            self.next_capture += 1.0 / self.p.rate

    def latest(self, t: float, n: int = 2) -> list:
        """The last n frames delivered by time t (capture time, pose)."""
        out = [f for f in self.frames[-(n + 4) :] if f[0] + self.p.latency <= t + 1e-12]
        return out[-n:]


class ArmServo:
    """The station's joint-level controller: RD-6's `HandAccelerationController` (unchanged:
    task-space inverse dynamics of the commanded hand acceleration with the predicted block
    wrench fed forward, a PD on its own integrated command, damped least squares, torques
    clipped at the limits) stepped at its period by its own periodic update.

    Args:
        controller: the HandAccelerationController (its own arm model: no mismatch in the arm).
    """

    def __init__(self, controller: HandAccelerationController):
        self.system = controller
        self.context = controller.CreateDefaultContext()
        self.period = controller.params.period
        self._ports = [controller.GetInputPort(name) for name in
                       ("arm_state", "hand_acceleration", "contact_wrench")]  # fmt: skip
        self._torque = controller.GetOutputPort("torque")
        self._saturation = controller.GetOutputPort("saturation")

    def update(self, t: float, z, x, u, wrench_T):
        """One tick at time t: the measured joints (z's q, v; the encoders taken exact), the
        command u = (x_m'', y_m'', theta_m'') in T at the block model's state x, the predicted
        plate wrench (tau_z, f_x, f_y) in T. Returns (torque [N m], saturated joints)."""
        system, context = self.system, self.context
        arm_state, command, wrench = self._ports
        context.SetTime(t)
        arm_state.FixValue(context, np.asarray(z[0:6], dtype=float))
        command.FixValue(context, station_hand_input(x, u))
        wrench.FixValue(context, wrench_in_hand_frame(x[2], wrench_T))
        context.SetDiscreteState(system.EvalUniquePeriodicDiscreteUpdate(context))
        return self._torque.Eval(context), self._saturation.Eval(context)


_CONTROLLERS: dict = {}


def arm_controller(arm_params) -> HandAccelerationController:
    """The arm (`build_planar_arm`) and its HandAccelerationController for `arm_params`, built
    once per parameter set (the compiled arm terms are built once too)."""
    key = repr(arm_params)
    if key not in _CONTROLLERS:
        _CONTROLLERS[key] = HandAccelerationController(build_planar_arm(arm_params))
    return _CONTROLLERS[key]


def predicted_wrench(model: BlockModel, plan: BlockPlan, t: float, x, u) -> np.ndarray:
    """The block's wrench on the plate (T) the controller predicts: the planned mode's KKT at
    the command u, the block where the plan has it (a grasp: on the measured hand at the
    planned contact location); zero from the release on."""
    if t >= plan.release_time - RELEASE_LEAD:
        return np.zeros(3)
    seg = plan.segment_at(t)
    mode = seg.modes[0]
    if as_mode(mode).surface != "plate":
        return np.zeros(3)
    state = _grasp_state(model, seg, x) if seg.primitive == "grasp" else seg.state_at(t)
    try:
        return plate_wrench(model, mode, state, u)
    except BlockError:
        return np.zeros(3)


# ---- the controller ------------------------------------------------------------------------
def _tilt_estimate(model, corner, camera, t, x_hand, reference=None):
    """(tilt, tilt rate) about `corner` from a line fitted (least squares) to the block angle
    of the camera's last ESTIMATOR_FRAMES frames less the plan's (`reference(t)`, if given:
    the block's angle turns at up to ~60 rad/s^2 at the roll-up's lift, its difference from
    the plan hardly), extrapolated over the latency (the hand's angle from the encoders).
    Differencing two frames would give the rate a noise of sqrt(2) 3 mrad / 4 ms ~ 1 rad/s,
    which the rolling feedback turns into hand accelerations of ~2 m/s^2, breaking the
    contact near the lift (the block nearly in free fall); over 6 frames it is ~0.2 rad/s."""
    frames = camera.latest(t, ESTIMATOR_FRAMES)
    if not frames:
        return None
    ref = reference or (lambda s: 0.0)
    times = np.array([f[0] for f in frames])
    angles = np.array([f[1][2] - ref(f[0]) for f in frames])
    rate = 0.0
    if len(frames) >= 2 and times[-1] > times[0]:
        rate, theta_last = np.polyfit(times - times[-1], angles, 1)
    else:
        theta_last = angles[-1]
    theta_o = theta_last + rate * (t - times[-1]) + ref(t)
    if reference is not None:
        h = 1e-4
        rate += (ref(t + h) - ref(t - h)) / (2 * h)
    return theta_o - x_hand[2] + corner * math.pi / 2, rate - x_hand[8]


def feedforward(plan: BlockPlan, t: float, x_hand) -> np.ndarray:
    """The plan's input at t; after the release the hand moves away and brakes (module doc)."""
    if t >= plan.release_time - RELEASE_LEAD:
        tr = t - plan.release_time + RELEASE_LEAD
        if tr < AWAY_TIME:
            th = x_hand[2]
            flight = next(s for s in plan.segments if s.primitive == "flight")
            away = np.array([AWAY_ACCEL * math.sin(th), -AWAY_ACCEL * math.cos(th), 0.0])
            return away + flight.inputs[0]
        return -np.asarray(x_hand[6:9]) / BRAKE_TIME
    return plan.segment_at(t).input_at(t)


def command(model: BlockModel, plan: BlockPlan, t: float, x_hand, camera, closed_loop: bool):
    """The hand input at time t (module doc). x_hand: the 12-state of which only the hand's
    entries are read (the encoders); the block's enters only through the camera."""
    seg = plan.segment_at(t)
    u_ff = feedforward(plan, t, x_hand)
    if not closed_loop or t >= plan.release_time - RELEASE_LEAD:
        return u_ff
    ref = seg.state_at(t)
    if seg.primitive == "grasp":
        e = np.concatenate([x_hand[0:3] - ref[0:3], x_hand[6:9] - ref[6:9]])
        u = u_ff - seg.gain_at(t) @ e
        return project_grasp(model, seg.modes[0], _grasp_state(model, seg, x_hand), u, u_ff)
    if seg.primitive == "slide":
        # TVLQR in the slide's coordinates (the slip from the camera's fitted pose), then P_i.
        face = parse_mode(seg.modes[0])
        frames = camera.latest(t, ESTIMATOR_FRAMES)
        z = block_slide.slide_estimate(model, face.index, x_hand, frames, t)
        if z is None:
            return u_ff
        z_ref = block_slide.slide_coordinates(model, face.index, ref)
        u = block_slide.slide_command(z_ref, u_ff, seg.gain_at(t), z)
        x_est = block_slide.slide_state(model, face.index, face.state, z)
        return project_grasp(model, face.name, x_est, u, u_ff)
    if seg.primitive in ("roll_up", "roll_over"):
        corner, w_c, rp = seg.roll
        est = _tilt_estimate(model, corner, camera, t, x_hand,
                             lambda s: float(plan.segment_at(s).state_at(s)[5]))  # fmt: skip
        if est is None:
            return u_ff
        tilt, rate = est
        xr_ref = roll_coordinates(ref)
        xr = _roll_state_from_tilt(model, corner, w_c, x_hand, tilt, rate)
        u_roll_ff = rp.input_at(t - seg.start_time)
        u_roll = u_roll_ff - seg.gain_at(t) @ (xr - xr_ref)
        u_roll = project(model, corner, w_c, xr, u_roll, u_roll_ff, accel_limit=30.0,
                         thetaddot_limit=100.0)  # fmt: skip
        # The plan's hand input plus the feedback's increment at the estimated state (the
        # feedforward itself not re-derived from the camera's noisy tilt rate).
        return u_ff + (rolling_hand_input(model, corner, w_c, xr, u_roll)
                       - rolling_hand_input(model, corner, w_c, xr, u_roll_ff))  # fmt: skip
    return u_ff


def _grasp_state(model, seg, x_hand):
    face = seg.modes[0]
    s = corner_rows(model, "plate", as_mode(face).index, seg.states[0])[0]  # rho_t
    return model.place(face, x_hand[0:3], x_hand[6:9], s=s)


def _roll_state_from_tilt(model, corner, w_c, x_hand, tilt, rate):
    """x_roll with the corner at w_c on the hand's plate and the block at `tilt`, `rate`."""
    x = model.place(f"plate.corner{corner}.F", x_hand[0:3], x_hand[6:9], s=w_c,
                    tilt=tilt, tilt_rate=rate)  # fmt: skip
    return roll_coordinates(x)


ESTIMATOR_FRAMES = 6  # the camera frames the mode estimator fits its block velocity to


def estimated_mode(model: BlockModel, camera, t: float, x_hand) -> str:
    """The mode estimator: `BlockModel.estimate_mode` on the block pose of the camera's last
    frame and a velocity fitted (least squares) to its last ESTIMATOR_FRAMES frames, with the
    hand's state from the encoders ("" before enough frames)."""
    frames = camera.latest(t, ESTIMATOR_FRAMES)
    if len(frames) < 3:
        return ""
    times = np.array([f[0] for f in frames])
    poses = np.array([f[1] for f in frames])
    slope = np.polyfit(times - times[-1], poses, 1)
    x = np.array(x_hand, dtype=float)
    x[3:6] = slope[1] + slope[0] * (t - times[-1])
    x[9:12] = slope[0]
    return model.estimate_mode(x)


# ---- a trial -------------------------------------------------------------------------------
@dc.dataclass
class BlockTrialLog:
    """A trial's record: times, the block model's 12-states (the hand from the arm's joints),
    hand commands, the truth's and the estimator's modes, the arm's joint states (N x 6) and
    applied torques (N x 3)."""

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    modes: list
    estimated: list
    transitions: list
    wall_time: float
    arm: dict
    joints: np.ndarray | None = None
    torques: np.ndarray | None = None


def run_block_trial(model: BlockModel, plan: BlockPlan, draw: BlockDraw, camera_params, *,
                    closed_loop: bool, arm_params=None,
                    controller_model: BlockModel | None = None) -> BlockTrialLog:  # fmt: skip
    """One trial (module doc) from the plan's start with the block offset by draw.offset: the
    truth is `BlockArmModel(truth_model(model, draw), arm)` driven by the arm's joint torques
    from `ArmServo` (arm_params: the arm, default the model's), the block controller's
    projection uses controller_model (default model)."""
    ctrl = controller_model or model
    start = time.perf_counter()
    controller = arm_controller(model.params.arm if arm_params is None else arm_params)
    fast = controller.compiled_terms.terms if controller.compiled_terms is not None else None
    truth = BlockArmModel(truth_model(model, draw), controller.arm, arm_terms=fast)
    tm = truth.transition_map()
    x0 = plan.x_start
    s0 = float(model.corner_terms("plate", 0, x0)[0][0]) + draw.offset
    mode = plan.sequence.modes[0]
    z = truth.state_from_block(truth.block.place(mode, x0[0:3], x0[6:9], s=s0))
    camera = Camera(camera_params, np.random.default_rng(draw.seed))
    servo = ArmServo(controller)
    period = 1.0 / camera_params.rate
    n_sub = max(1, int(round(period / servo.period)))
    h = period / n_sub
    t_end = plan.segments[-1].start_time + SETTLE_TIME
    ts, xs, us, modes, est, transitions, joints, torques = [], [], [], [], [], [], [], []
    t = 0.0
    u, tau = np.zeros(3), np.zeros(3)
    max_torque, max_speed = np.zeros(3), np.zeros(3)
    saturated_ticks, ticks, first_saturation, failure = 0, 0, None, ""
    while t < t_end and not failure:
        x = truth.block_state(z)
        camera.capture(t, x)
        u = command(ctrl, plan, t, x, camera, closed_loop)
        est.append(estimated_mode(ctrl, camera, t, x))
        ts.append(t)
        xs.append(x)
        us.append(u.copy())
        modes.append(mode)
        joints.append(z[0:6].copy())
        torques.append(tau.copy())
        # The block controller's feedback is held over its period; the plan's feedforward
        # (linear between its knots) is taken at each servo tick's midpoint.
        delta = u - feedforward(plan, t, x)
        for j in range(n_sub):
            tj = t + j * h
            xj = truth.block_state(z)
            u_j = feedforward(plan, tj + 0.5 * h, xj) + delta
            tau, saturated = servo.update(tj, z, xj, u_j, predicted_wrench(ctrl, plan, tj, xj, u_j))
            ticks += 1
            if saturated.any():
                saturated_ticks += 1
                first_saturation = tj if first_saturation is None else first_saturation
            max_torque = np.maximum(max_torque, np.abs(tau))
            # The torque jumps every tick: a force condition already violated fires at once.
            mode, z, events = hybrid_step(truth, tm, mode, z, tau, h, entered=True)
            transitions += [(tj + dt, g, m) for dt, g, m in events]
            max_speed = np.maximum(max_speed, np.abs(z[3:6]))
            if np.any(np.abs(z[3:6]) > truth.velocity_limits):
                failure = "joint_velocity_limit"
            if tm[mode].terminal or failure:
                break
        t += period
        if tm[mode].terminal:
            break
        cm = parse_mode(mode)
        if cm.surface == "ledge" and cm.feature == "face" and cm.state == "F":
            if np.max(np.abs(z[9:12])) <= REST_SPEED:
                break
    ts.append(t)
    xs.append(truth.block_state(z))
    us.append(u.copy())
    modes.append(mode)
    est.append(est[-1] if est else "")
    joints.append(z[0:6].copy())
    torques.append(np.asarray(tau, dtype=float).copy())
    if not failure and saturated_ticks:
        failure = "torque_saturated"
    arm_info = {
        "max_joint_torque": max_torque.tolist(),
        "max_joint_speed": max_speed.tolist(),
        "saturated_fraction": saturated_ticks / max(ticks, 1),
        "first_saturation_time": first_saturation,
        "failure": failure,
    }
    return BlockTrialLog(np.array(ts), np.array(xs), np.array(us), modes, est, transitions,
                         time.perf_counter() - start, arm_info, np.array(joints),
                         np.array(torques))  # fmt: skip


def judge(model: BlockModel, log: BlockTrialLog, draw: BlockDraw | None = None):
    """(success, failure reason or None, metrics) of a trial's final state (module doc)."""
    truth = truth_model(model, draw) if draw is not None else model
    x, mode = log.x[-1], log.modes[-1]
    ledge = truth.params.ledge
    R = np.array([[math.cos(x[5]), -math.sin(x[5])], [math.sin(x[5]), math.cos(x[5])]])
    corners = x[3:5] + (R @ truth.corner_offsets.T).T
    on_ledge = bool(np.all((corners[:, 0] >= ledge.x_min) & (corners[:, 0] <= ledge.x_max)) and
                    np.all(corners[:, 1] >= ledge.top - 1e-4))  # fmt: skip
    turn = abs(math.remainder(x[5] - math.pi, 2 * math.pi))
    speed = float(np.max(np.abs(x[9:12])))
    agree = [e == m for e, m in zip(log.estimated, log.modes, strict=True) if e]
    metrics = {
        "final_x_o": float(x[3]),
        "final_y_o": float(x[4]),
        "final_theta_o": float(x[5]),
        "turn_error": float(turn),
        "final_speed": speed,
        "final_mode": mode,
        "mode_sequence": _runs(log.modes),
        "transition_times": [[float(tt), g, m] for tt, g, m in log.transitions],
        "mode_estimate_agreement": float(np.mean(agree)) if agree else math.nan,
        **{f"arm_{k}": v for k, v in log.arm.items()},
    }
    failure = None
    if mode.endswith("off_edge"):
        failure = "off_edge" if mode.startswith("ledge") else "fell_off_plate"
    elif not mode.startswith("ledge."):
        failure = "not_on_ledge"
    elif not on_ledge:
        failure = "not_on_ledge"
    elif turn > ANGLE_TOLERANCE:
        failure = "not_turned"
    elif speed > REST_SPEED:
        failure = "not_at_rest"
    # The arm's limits: a joint at its speed limit ends the run; a miss after the torques
    # saturated is the saturation's (the block's own outcome is kept as block_failure).
    arm_failure = log.arm.get("failure", "")
    if arm_failure == "joint_velocity_limit" or (failure and arm_failure == "torque_saturated"):
        metrics["block_failure"] = failure
        failure = arm_failure
    return failure is None, failure, metrics


def _runs(modes) -> list:
    out = []
    for m in modes:
        if not out or out[-1] != m:
            out.append(m)
    return out


# ---- the experiment --------------------------------------------------------------------------
@dc.dataclass
class BlockExperimentResult(WorkflowResult):
    """The plan, every trial open and closed loop, and the report (RD-6's contract)."""

    scenario: object
    sequence: str
    seed: int
    trials: int
    plan: BlockPlan
    model: BlockModel
    draws: list
    outcomes: dict = dc.field(default_factory=lambda: {"closed_loop": [], "open_loop": []})
    logs: dict = dc.field(default_factory=lambda: {"closed_loop": [], "open_loop": []})
    interrupted: bool = False
    wall_time_s: dict = dc.field(default_factory=dict)
    target_closed_loop: float = 0.95
    command: str = "experiment"

    def rate(self, loop: str) -> float:
        done = self.outcomes[loop]
        return sum(o["success"] for o in done) / len(done) if done else float("nan")

    @property
    def target_met(self) -> bool:
        return bool(self.plan.success and self.rate("closed_loop") >= self.target_closed_loop)

    @property
    def status(self) -> str:
        if self.interrupted:
            return "interrupted"
        return "target_met" if self.target_met else "target_missed"

    @property
    def success(self) -> bool:
        return self.status == "target_met"

    def spread(self, loop: str) -> dict:
        ok = [o for o in self.outcomes[loop] if o["success"]]
        if not ok:
            return {}
        xs = np.array([o["final_x_o"] for o in ok])
        th = np.array([o["turn_error"] for o in ok])
        return {"final_x_o_mean": float(xs.mean()), "final_x_o_std": float(xs.std()),
                "final_x_o_range": [float(xs.min()), float(xs.max())],
                "turn_error_max": float(th.max())}  # fmt: skip

    def to_json_dict(self) -> dict:
        loops = {}
        for loop, outcomes in self.outcomes.items():
            loops[loop] = {
                "successes": int(sum(o["success"] for o in outcomes)),
                "success_rate": self.rate(loop),
                "spread_of_successes": self.spread(loop),
                "outcomes": [{"trial": i, **o} for i, o in enumerate(outcomes)],
            }
        r = self.scenario.station.randomization
        return {
            "command": self.command,
            "experiment": EXPERIMENT,
            "scenario": self.scenario.name,
            "status": self.status,
            "trials": int(self.trials),
            "trials_run": len(self.outcomes["closed_loop"]),
            "seed": int(self.seed),
            **loops,
            "targets": {"closed_loop_at_least": self.target_closed_loop, "plan_time_s_at_most": 60},
            "target_met": self.target_met,
            "randomization": {
                "ranges": {
                    "inertia": r.inertia,
                    "size": r.axes,
                    "mu": r.mu_s,
                    "offset": INITIAL_OFFSET,
                },  # fmt: skip
                "draws": [dc.asdict(d) for d in self.draws[: len(self.outcomes["closed_loop"])]],
            },
            "mode_sequence": list(self.plan.sequence.modes),
            "design": self.plan.to_json_dict(),
            "truth": "the block's hybrid model on the torque-driven 3R arm, coupled exactly "
            "(hybrid.block_arm: one KKT solve per evaluation, plate impacts through the arm's "
            "inverse effective mass; RK4 at the 1 kHz servo tick, guards located by "
            "bisection); torques from RD-6's HandAccelerationController, clipped at the "
            "limits; a joint at its speed limit ends the run",
            "wall_time_s": dict(self.wall_time_s),
            "thesis": THESIS,
        }

    def _write_files(self, writer, animation: bool) -> dict:
        from rolling_drake.visualization.block_strip import SaveBlockStrip

        arrays = {}
        for loop, logs in self.logs.items():
            for i, log in enumerate(logs):
                arrays[f"{loop}_{i}_t"] = log.t
                arrays[f"{loop}_{i}_x"] = log.x
                arrays[f"{loop}_{i}_u"] = log.u
                if log.joints is not None:
                    arrays[f"{loop}_{i}_joints"] = log.joints
                    arrays[f"{loop}_{i}_torques"] = log.torques
        if arrays:
            writer.add("trials.npz", lambda p: np.savez(p, **arrays))
        writer.add("primitives.png", lambda p: SaveBlockStrip(p, self.model, self.plan))
        if not self.logs["closed_loop"]:
            return {"animation": {"written": False, "reason": "no trial ran"}}
        from rolling_drake.visualization.block_animation import ExportBlockAnimation
        from rolling_drake.workflows.common import ExportAnimation

        # The first closed-loop trial, with its drawn block (size) and the log's joint angles
        # if it has them (else the IK of its hand poses).
        log, truth = self.logs["closed_loop"][0], truth_model(self.model, self.draws[0])
        writer.add("trial_strip.png",
                   lambda p: SaveBlockStrip(p, truth, self.plan, log=log))  # fmt: skip
        status = ExportAnimation(
            writer,
            animation,
            lambda p: ExportBlockAnimation(
                p, self.scenario, truth, log.t, log.x, log.modes, q=log.joints,
                title=f"{EXPERIMENT} ({self.sequence}), closed-loop trial 0",
            ),
        )  # fmt: skip
        return {"animation": status}

    def summary(self) -> str:
        c, o = self.rate("closed_loop"), self.rate("open_loop")
        n = len(self.outcomes["closed_loop"])
        fails = sorted({x["failure_reason"] for x in self.outcomes["closed_loop"]
                        if x["failure_reason"]})  # fmt: skip
        tail = f"; closed-loop failures: {', '.join(fails)}" if fails else ""
        names = " -> ".join(self.plan.sequence.fig23_names())
        return (f"experiment {EXPERIMENT} ({self.sequence}: {names}): "
                f"{self.status}: plan {self.plan.plan_time_s:.1f} s "
                f"({'ok' if self.plan.success else 'incomplete'}), closed loop {100 * c:.0f} % "
                f"(target >= {100 * self.target_closed_loop:.0f} %), open loop {100 * o:.0f} % "
                f"over {n} trial(s), {self.wall_time_s.get('total', 0.0):.1f} s{tail}")  # fmt: skip


def run_block_to_ledge(scenario=None, *, trials: int = DEFAULT_TRIALS, seed: int | None = None,
                       sequence: str = "cheapest", progress: Progress = None,
                       model: BlockModel | None = None) -> BlockExperimentResult:  # fmt: skip
    """Plan once (`plan_block_to_ledge(model, sequence)`), then run every trial closed and
    open loop with the same draws.

    Raises:
        ScenarioError: a scenario without a station, trials < 1, seed < 0, an unknown sequence.
    """
    from rolling_drake.scenarios import LoadScenario

    scenario = LoadScenario(DEFAULT_SCENARIO) if scenario is None else scenario
    if not scenario.is_station:
        raise ScenarioError(f"station: scenario {scenario.name!r} has no station block")
    if not isinstance(trials, int) or trials < 1:
        raise ScenarioError(f"--trials: must be a positive integer, got {trials!r}")
    if sequence not in SEQUENCES:
        raise ScenarioError(f"--sequence: must be one of {', '.join(SEQUENCES)}, got {sequence!r}")
    seed = scenario.station.random_seed if seed is None else int(seed)
    if seed < 0:
        raise ScenarioError(f"--seed: must be >= 0, got {seed}")
    say = progress or (lambda line: None)
    model = model or BlockModel(BlockTaskParams(arm=scenario.station.arm))
    planner = planning_model(model, scenario.station.randomization.mu_s)
    start = time.perf_counter()
    say(f"experiment {EXPERIMENT}: planning ({sequence})")
    try:
        plan = plan_block_to_ledge(planner, sequence, progress=say)
    except BlockError as e:
        raise ScenarioError(f"--sequence {sequence}: {e}") from None
    result = BlockExperimentResult(scenario, sequence, seed, trials, plan, model,
                                   block_draws(scenario, seed, trials))  # fmt: skip
    result.wall_time_s["plan"] = plan.plan_time_s
    if not plan.success:
        say("experiment: the plan is incomplete; no trials run")
        result.wall_time_s["total"] = time.perf_counter() - start
        return result
    cam, arm = scenario.station.camera, scenario.station.arm
    try:
        for i, draw in enumerate(result.draws):
            for loop, closed in (("closed_loop", True), ("open_loop", False)):
                log = run_block_trial(model, plan, draw, cam, closed_loop=closed, arm_params=arm,
                                      controller_model=planner)  # fmt: skip
                ok, failure, metrics = judge(model, log, draw)
                result.outcomes[loop].append({"success": bool(ok), "failure_reason": failure,
                                              **metrics, "simulated_s": float(log.t[-1]),
                                              "wall_time_s": log.wall_time})  # fmt: skip
                result.logs[loop].append(log)
            c, o = result.outcomes["closed_loop"][-1], result.outcomes["open_loop"][-1]
            say(f"trial {i + 1}/{trials}: closed loop "
                f"{'ok' if c['success'] else c['failure_reason']}, open loop "
                f"{'ok' if o['success'] else o['failure_reason']}")  # fmt: skip
    except KeyboardInterrupt:
        result.interrupted = True
        n = len(result.outcomes["open_loop"])
        result.outcomes["closed_loop"] = result.outcomes["closed_loop"][:n]
        result.logs["closed_loop"] = result.logs["closed_loop"][:n]
    result.wall_time_s["total"] = time.perf_counter() - start
    return result


__all__ = [
    "EXPERIMENT",
    "FAILURE_REASONS",
    "BlockDraw",
    "BlockExperimentResult",
    "BlockTrialLog",
    "ArmServo",
    "arm_controller",
    "block_draws",
    "command",
    "estimated_mode",
    "feedforward",
    "hybrid_step",
    "judge",
    "planning_model",
    "predicted_wrench",
    "run_block_to_ledge",
    "run_block_trial",
    "truth_model",
]
