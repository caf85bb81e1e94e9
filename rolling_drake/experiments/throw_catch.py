"""The throw-and-catch experiments of thesis Ch. 5.9.5 (RD-7 items 3-4), on the hand-level hybrid
plant (experiments.hand_level: the hand follows its commanded acceleration exactly; the arm's
limits are checked by the planner, not simulated).

throw_catch: the planned throw (planning.throw.plan_throw: the thesis's example, from rest lying
    at u_h = -0.1 m to the same x, z turned by pi) and a catch on the flat hand at home.
throw_catch_balance: the same throw, caught where the plastic impact leaves just the energy to
    roll up to upright (planning.catch.balance_catch, the return re-planned), then balanced.

Open loop (the thesis's setting): the planned motion only, the catch at the planned point, zero
gains after it. Closed loop: the same throw; from the camera's frames of the flight (250 Hz,
noise, latency, drops: the scenario's station.camera) a least-squares fit of the parabola and
the constant spin predicts the flight, the catch is re-planned on it (the hand's height and x so
that the object lands lying flat with the contact at the planned u_h; for the balance, the
balance condition on the fitted flight) and the hand's return re-planned from its state then;
after the catch RD-6's controllers run on an estimate of (s_o, s_o') from the camera frames
(the contact coordinates of the frame's pose on the encoders' hand, an alpha-beta filter on the
relative angle): the damping LQR (throw_catch) about rest at the catch, or (throw_catch_balance)
the balancing LQR about upright, taking over within TAKEOVER_ANGLE of upright moving toward
it, or TAKEOVER_DELAY after the impact at the latest (zero gains before).

Success. throw_catch: SETTLE_TIME after the catch the object is in rolling contact, and over the
following MEAN_WINDOW its mean world angle is within ANGLE_TOLERANCE of the start's turned by
pi and its mean contact point (in {s}) within POINT_TOLERANCE of the catch point (the planned
one open loop, the re-planned one closed loop). throw_catch_balance: within UPRIGHT_TOLERANCE of
upright for BALANCE_TIME from BALANCE_SETTLE after the takeover (the LQR's settling: at the
takeover the object may be TAKEOVER_ANGLE away; open loop, the time the same rule gives).
Failures: missed_catch (no touch-down on the plate's top, or not lying/at the catch point after
it without sliding), bounced (back in flight after the catch), slid_off (the plate's edge, or a
sliding phase and the contact off the catch point), fell_from_balance; simulation_error when the
hybrid model could not go on (its message in the outcome).

The truth per trial is the scenario's randomized object (the trial draw's semi-axes, inertia and
friction and initial s_o offset; the centre-of-mass offset is not applied: the hybrid model
needs the centre of mass at the ellipse's centre).
"""

from __future__ import annotations

import dataclasses as dc
import math
import time

import numpy as np

from rolling_drake.errors import RollingDrakeError
from rolling_drake.experiments.hand_level import simulate_hand_plan
from rolling_drake.hybrid.planar import EDGE, FLIGHT, IMPACT, ROLLING, SLIDE_DIRECTION

THROW_CATCH = "throw_catch"
THROW_CATCH_BALANCE = "throw_catch_balance"
SETTLE_TIME = 2.0  # [s]
MEAN_WINDOW = 1.0  # [s]
ANGLE_TOLERANCE = 0.02  # [rad]
POINT_TOLERANCE = 0.01  # [m]
UPRIGHT_TOLERANCE = 0.05  # [rad]
BALANCE_TIME = 5.0  # [s]
TAKEOVER_ANGLE = 0.3  # [rad]
TAKEOVER_DELAY = 1.0  # [s]
# The closed loop fits the flight's frames from FIT_START after the release up to the re-plan,
# at REPLAN_SHARE of the planned flight.
FIT_START = 0.02  # [s]
REPLAN_SHARE = 0.35
# The re-planned catch's height may differ from the plan's by at most this [m].
MAX_CATCH_SHIFT = 0.06
# The balance's window starts this long after the takeover (the LQR's settling) [s].
BALANCE_SETTLE = 1.0
# The alpha-beta filter's gains on the relative angle (per camera frame).
FILTER_ALPHA, FILTER_BETA = 0.5, 0.15
FAILURES = ("missed_catch", "bounced", "slid_off", "fell_from_balance", "simulation_error")


@dc.dataclass
class ThrowCatchDesign:
    """A throw-and-catch design: the plan, the post-catch gain and what the trials need.

    Attributes:
        name: the experiment. plan: the ThrowPlan (the balance catch's for the balance).
        gain: the post-catch LQR gain (3x10, zero on u_h and du_h). s_rest: the curve parameter
            the controller regulates to after the catch (lying, or upright). end_time: the
            trials' duration [s]. info: for result.json.
    """

    name: str
    plan: object
    gain: np.ndarray
    s_rest: float
    end_time: float
    info: dict


def _hybrid_model(scenario, draw=None):
    from rolling_drake.dynamics.station_truth import station_truth
    from rolling_drake.hybrid.planar import PlanarHybridModel

    truth = dc.replace(station_truth(scenario).with_draw(draw), com_offset=(0.0, 0.0))
    options = scenario.hybrid
    kwargs = {}
    if options is not None:
        kwargs = {
            "mu_k": options.mu_k,
            "restitution": options.restitution,
            "capture_speed": options.capture_speed,
        }
    return PlanarHybridModel(
        truth.object_model(), plate_width=scenario.station.arm.plate_width, **kwargs
    )


def design(name: str, scenario, progress=None) -> ThrowCatchDesign:
    """Plans the throw (and for the balance the catch) and the post-catch LQR."""
    from rolling_drake.control.planar_designs import (
        FLIP_UP_Q,
        FLIP_UP_R,
        design_damping,
        equilibrium_lqr,
    )
    from rolling_drake.dynamics.planar_arm import build_planar_arm
    from rolling_drake.planning import catch, throw

    start = time.perf_counter()
    model = _hybrid_model(scenario)
    arm = build_planar_arm(scenario.station.arm)
    plan = throw.plan_throw(model, arm)
    if progress is not None:
        progress(
            f"{name}: throw planned in {plan.info['plan_time_s']:.2f} s "
            f"({plan.info['evaluations']} evaluations)"
        )
    info = {"throw": plan.to_dict()}
    if name == THROW_CATCH:
        gain = design_damping(scenario).gain_final
        s_rest = float(model.curve.parameter_from_angle(plan.landing[2] - plan.catch_pose[0]))
    else:
        bc = catch.balance_catch(
            model.rolling,
            plan.release[6:12],
            model.gravity,
            plate_z_floor=-0.05,
            mu_s=plan.info["budget"]["friction_use"] * model.mu_s,
        )
        plan = throw.replan_catch(model, arm, plan, bc.catch_pose, bc.t_catch)
        s_rest = bc.condition.s_upright
        x_up = model.rolling.consistent_state(plan.catch_pose, s_rest, 0.0)
        gain = equilibrium_lqr(model.rolling, x_up, np.zeros(3), FLIP_UP_Q, FLIP_UP_R)["K"]
        info["balance_catch"] = {
            "t_catch": plan.t_land,
            "catch_pose": [float(v) for v in plan.catch_pose],
            "u_h": bc.u_h,
            **dc.asdict(bc.condition),
        }
    duration = (
        SETTLE_TIME + MEAN_WINDOW
        if name == THROW_CATCH
        else TAKEOVER_DELAY + BALANCE_SETTLE + BALANCE_TIME
    )
    info["design_time_s"] = time.perf_counter() - start
    info["plant"] = "hand-level PlanarHybridPlant (the hand follows its commanded acceleration)"
    return ThrowCatchDesign(
        name=name,
        plan=plan,
        gain=np.asarray(gain, dtype=float),
        s_rest=float(s_rest),
        end_time=float(plan.t_land + duration + 0.2),
        info=info,
    )


# ---- the closed loop --------------------------------------------------------------------------
class CatchController:
    """The closed loop's policy (module docstring): camera frames, the flight fit, the re-planned
    catch, the contact estimate and the post-catch LQR. Called at 1 kHz by HandCommand with the
    truth's hybrid state, from which it reads only the hand (the encoders) and, through the
    camera model, the object's pose."""

    def __init__(self, name, design_, model, scenario, seed: int):
        from rolling_drake.planning import throw

        self.throw = throw
        self.name, self.design, self.model = name, design_, model
        self.plan = design_.plan
        self.camera = scenario.station.camera
        self.seed = int(seed)
        self.period = 1.0 / self.camera.rate
        self.frames = []  # (capture time, x, z, theta)
        self.next_frame = 0
        self.t_replan = self.plan.t_throw + REPLAN_SHARE * (self.plan.t_land - self.plan.t_throw)
        self.replanned = None  # (t0, coeffs, t_arrive, catch_pose, t_catch, catch_point)
        self.filter = None  # (time, phi, phi')
        self.takeover = None
        self.events = {}

    # The camera: frame k captured at k / rate, available `latency` later.
    def _capture(self, t, body):
        while self.next_frame * self.period <= t - self.camera.latency + 1e-12:
            k = self.next_frame
            self.next_frame += 1
            rng = np.random.default_rng([self.seed, k])
            noise = rng.normal(size=3) * [
                self.camera.position_noise,
                self.camera.position_noise,
                self.camera.angle_noise,
            ]
            if rng.uniform() < self.camera.drop_rate:
                continue
            # The pose at capture: the state now less the latency (the body's velocity).
            back = t - k * self.period
            pose = body[0:3] - back * body[3:6]
            self.frames.append((k * self.period, *(pose + noise)))

    def __call__(self, t, x, body):
        self._capture(t, body)
        nominal = self.plan.hand_acceleration(t)
        if t < self.t_replan:
            return np.zeros(3)
        if self.replanned is None:
            self._replan(t, x)
        t0, coeffs, t_arrive, catch_pose, t_catch, _ = self.replanned
        if t < t_catch:
            u = np.zeros(3)
            if t < t_arrive:
                u = self.throw.quintic_body_acceleration(coeffs, t - t0)
            return u - nominal
        return self._after_catch(t, x) - nominal

    def _fit_flight(self, t):
        frames = np.array([f for f in self.frames if f[0] >= self.plan.t_throw + FIT_START])
        if len(frames) < 8:
            return None
        tau = frames[:, 0] - self.plan.t_throw
        g = self.model.gravity
        A = np.column_stack([np.ones_like(tau), tau])
        fit = []
        for col, acc in ((1, g[0]), (2, g[1]), (3, 0.0)):
            coef, *_ = np.linalg.lstsq(A, frames[:, col] - 0.5 * acc * tau * tau, rcond=None)
            fit.append(coef)
        # The free body at the release from the fit: (x, z, theta, x', z', theta').
        return np.array([fit[0][0], fit[1][0], fit[2][0], fit[0][1], fit[1][1], fit[2][1]])

    def _replan(self, t, x):
        throw, plan, model = self.throw, self.plan, self.model
        body0 = self._fit_flight(t)
        catch_pose, t_catch = plan.catch_pose.copy(), plan.t_land
        if body0 is not None:
            catch_pose, t_catch = self._catch_on(body0)
        pose = x[0:3]
        twist = x[3:6]
        vel = throw.world_velocity_from_body(pose, twist)
        acc = throw.world_acceleration_from_body(pose, twist, plan.hand_acceleration(t))
        duration = max(t_catch - plan.info["budget"]["settle"] - t, 0.05)
        coeffs = throw.quintic_hand_motion(pose, vel, acc, catch_pose, duration)
        landing = throw.ballistic_flight(body0, model.gravity, t_catch - plan.t_throw)
        point = throw.catch_point(model.curve, landing, catch_pose) if body0 is not None else None
        if point is None:
            point = plan.catch_point
        self.replanned = (t, coeffs, t + duration, catch_pose, t_catch, point)
        self.events["replan"] = {
            "time": float(t),
            "frames": len(self.frames),
            "catch_pose": [float(v) for v in catch_pose],
            "t_catch": float(t_catch),
            "fitted_release": [float(v) for v in body0] if body0 is not None else None,
        }

    def _catch_on(self, body0):
        """(catch pose, catch time) on the fitted flight."""
        throw, plan, model = self.throw, self.plan, self.model
        curve, g = model.curve, model.gravity
        if self.name == THROW_CATCH_BALANCE:
            from rolling_drake.planning import catch

            budget = plan.info["budget"]
            earliest = self.t_replan + budget["min_return"] + budget["settle"] - plan.t_throw
            try:
                bc = catch.balance_catch(
                    model.rolling,
                    body0,
                    g,
                    plate_z_floor=plan.catch_pose[2] - MAX_CATCH_SHIFT,
                    mu_s=model.mu_s,
                    t_min=earliest,
                )
            except catch.BalanceCatchError:
                return plan.catch_pose.copy(), plan.t_land
            if abs(bc.catch_pose[2] - plan.catch_pose[2]) > MAX_CATCH_SHIFT:
                return plan.catch_pose.copy(), plan.t_land
            return bc.catch_pose, plan.t_throw + bc.t_catch
        # Lying flat at the touch-down: the time the fitted angle is the planned landing's.
        omega = body0[5]
        t_fly = (plan.landing[2] - body0[2]) / omega if abs(omega) > 1e-6 else math.nan
        planned_fly = plan.t_land - plan.t_throw
        if not math.isfinite(t_fly) or abs(t_fly - planned_fly) > 0.1:
            t_fly = planned_fly
        landing = throw.ballistic_flight(body0, g, t_fly)
        z = landing[1] - throw.lowest_depth(curve, landing[2])
        if abs(z - plan.catch_pose[2]) > MAX_CATCH_SHIFT:
            z = plan.catch_pose[2]
            t_fly = throw.flat_landing(curve, body0, g, z, 0.02)
            landing = throw.ballistic_flight(body0, g, t_fly)
        # The contact at the planned u_h on the plate.
        s = curve.parameter_from_angle(landing[2])
        u_planned = plan.catch_point[0] - plan.catch_pose[1]
        x_hand = landing[0] - curve.terms(s, math).offset_x - u_planned
        return np.array([0.0, x_hand, z]), plan.t_throw + t_fly

    def _estimate(self, t, x):
        """The rolling 10-state estimate: the hand from the encoders, (s_o, u_h) from the
        newest frame on it, s_o' from the filtered relative angle."""
        from rolling_drake.estimation.planar import planar_contact_coordinates

        hand = x[0:3]
        frame = self.frames[-1]
        phi_meas = frame[3] - hand[0]
        if self.filter is None:
            # Started at rest: the rate through the plastic impact is not measured yet.
            self.filter = (frame[0], phi_meas, 0.0)
        elif self.filter[0] != frame[0]:
            t0, phi, rate = self.filter
            dt = frame[0] - t0
            predicted = phi + rate * dt
            r = phi_meas - predicted
            self.filter = (frame[0], predicted + FILTER_ALPHA * r, rate + FILTER_BETA * r / dt)
        t0, phi, rate = self.filter
        phi_now = phi + rate * (t - t0)
        pose = np.array([frame[1], frame[2], hand[0] + phi_now])
        try:
            (s, u_h), _ = planar_contact_coordinates(
                self.model.curve, pose, hand, gap_tolerance=0.02
            )
        except RollingDrakeError:  # a frame far from contact (the impact's instant): rest
            s = self.design.s_rest
            u_h = 0.0
        s = s + 2 * math.pi * round((self.design.s_rest - s) / (2 * math.pi))
        terms = self.model.curve.terms(s, math)
        ds = rate / terms.turn
        return np.array([*hand, s, u_h, *x[3:6], ds, terms.speed * ds]), phi_now, rate

    def _after_catch(self, t, x):
        est, phi, rate = self._estimate(t, x)
        catch_pose = self.replanned[3]
        x_nom = np.zeros(10)
        x_nom[0:3] = catch_pose
        x_nom[3] = self.design.s_rest
        t_catch = self.replanned[4]
        if self.name == THROW_CATCH_BALANCE and self.takeover is None:
            upright = (
                self.design.s_rest
            )  # the upright's relative angle equals s* (phi(k pi) = k pi)
            error = phi - upright
            if (
                abs(error) < TAKEOVER_ANGLE and error * rate < 0.0
            ) or t >= t_catch + TAKEOVER_DELAY:
                self.takeover = float(t)
                self.events["takeover"] = float(t)
            else:
                return np.zeros(3)
        return -self.design.gain @ (est - x_nom)


# ---- trials -----------------------------------------------------------------------------------
@dc.dataclass
class ThrowTrialLog:
    """A throw trial: the hand-level run and what the judge and the report need.

    Attributes:
        t, object_pose (N, 3), world_angle (N,), contact_point (N,) (x in {s} of the contact
        on the plate, nan off contact), mode (N,) names, history (mode records as dicts),
        arm_state (N, 6): the arm's joints carrying the hand (inverse kinematics, zero rates),
        catch_point (x, z) and takeover time (nan: none), controller events, wall_time.
    """

    t: np.ndarray
    object_pose: np.ndarray
    object_state: np.ndarray
    world_angle: np.ndarray
    contact_point: np.ndarray
    mode: np.ndarray
    history: list
    arm_state: np.ndarray
    catch_point: np.ndarray
    takeover: float
    events: dict
    event: str
    wall_time: float


def run_throw_trial(scenario, design_: ThrowCatchDesign, setup, draw, *, closed_loop: bool):
    """One trial on the hand-level hybrid plant (the trial's randomized truth)."""
    from rolling_drake.dynamics.planar_arm import (
        build_planar_arm,
        joint_positions_from_hand_pose,
        table_pose_from_s,
    )
    from rolling_drake.errors import ArmInputError

    model = _hybrid_model(scenario, draw)
    nominal_model = _hybrid_model(scenario)
    plan = design_.plan
    x0 = model.from_rolling_state(
        model.rolling.consistent_state((0.0, 0.0, 0.0), setup.s_o, setup.u_h)
    )
    controller = None
    if closed_loop:
        controller = CatchController(design_.name, design_, nominal_model, scenario, draw.seed)
    run = simulate_hand_plan(model, plan.hand_acceleration, x0, setup.duration, policy=controller)
    contact = np.full(len(run.t), np.nan)
    in_contact = np.isin(run.mode, [ROLLING, *SLIDE_DIRECTION])
    for k in np.nonzero(in_contact)[0]:
        beta, xh = run.x[k, 0], run.x[k, 1]
        contact[k] = xh + math.cos(beta) * run.x[k, 13]
    arm = build_planar_arm(scenario.station.arm)
    arm_state = np.zeros((len(run.t), 6))
    for k, xk in enumerate(run.x):
        try:
            arm_state[k, :3] = joint_positions_from_hand_pose(
                arm, table_pose_from_s(xk[0:3], arm.home_hand_position)
            )
        except ArmInputError:
            arm_state[k, :3] = np.nan
    catch = plan.catch_point
    takeover = math.nan
    events = {}
    if controller is not None:
        if controller.replanned is not None:
            catch = controller.replanned[5]
        takeover = controller.takeover if controller.takeover is not None else math.nan
        events = controller.events
    return ThrowTrialLog(
        t=run.t,
        object_pose=run.body[:, 0:3],
        object_state=run.body,
        world_angle=run.body[:, 2],
        contact_point=contact,
        mode=run.mode,
        history=run.history_dicts(),
        arm_state=arm_state,
        catch_point=np.asarray(catch, dtype=float),
        takeover=float(takeover),
        events=events,
        event=run.ended if run.ended.startswith("error") else ("edge" if EDGE in run.mode else ""),
        wall_time=run.wall_time,
    )


def trial_setup(scenario, design_: ThrowCatchDesign, draw):
    """The trial's start: at rest lying at the plan's start with the draw's s_o offset."""
    from rolling_drake.experiments.trials import TrialSetup

    start = design_.plan.start
    return TrialSetup(
        s_o=float(start[12] + draw.s_o_offset), u_h=float(start[13]), duration=design_.end_time
    )


def _catch_record(log):
    """(index of the first touch-down in the history, its record) or (None, None)."""
    for i, r in enumerate(log.history):
        if r["mode"] == IMPACT and r["guard"] == "touchdown":
            return i, r
    return None, None


def _after_catch_failure(log, i_catch):
    """missed_catch / bounced / slid_off from the modes after the first touch-down, or None."""
    after = log.history[i_catch + 1 :]
    if not after or after[0]["mode"] == EDGE:
        return "missed_catch"
    modes = [r["mode"] for r in after]
    if FLIGHT in modes:
        return "bounced"
    if EDGE in modes:
        return "slid_off"
    return None


def judge(name: str, scenario, design_: ThrowCatchDesign, log: ThrowTrialLog):
    """(success, failure or None, metrics) of a throw trial (module docstring)."""
    i_catch, record = _catch_record(log)
    metrics = {
        "mode_history": log.history,
        "catch_point": [float(v) for v in log.catch_point],
        "controller_events": log.events,
    }
    if log.event.startswith("error"):
        metrics["simulation_error"] = log.event
        return False, "simulation_error", metrics
    if record is None:
        return False, "missed_catch", metrics
    t_c = float(record["time"])
    metrics["catch_time"] = t_c
    metrics["planned_catch_time"] = float(design_.plan.t_land)
    failure = _after_catch_failure(log, i_catch)
    slid = any(r["mode"] in SLIDE_DIRECTION for r in log.history[i_catch + 1 :])
    metrics["slid"] = bool(slid)
    if name == THROW_CATCH:
        theta_goal = float(design_.plan.landing[2])
        window = (log.t >= t_c + SETTLE_TIME) & (log.t <= t_c + SETTLE_TIME + MEAN_WINDOW)
        if failure is None and (not np.any(window) or log.mode[window][0] != ROLLING):
            failure = "missed_catch" if not slid else "slid_off"
        if np.any(window):
            error = log.world_angle[window] - theta_goal
            error = (error + math.pi) % (2 * math.pi) - math.pi  # a turn by -pi is one by pi
            metrics["mean_angle_error"] = float(np.mean(error))
            metrics["mean_point_error"] = float(
                np.nanmean(log.contact_point[window]) - log.catch_point[0]
            )
            if failure is None and abs(metrics["mean_point_error"]) > POINT_TOLERANCE:
                failure = "slid_off" if slid else "missed_catch"
            if failure is None and abs(metrics["mean_angle_error"]) > ANGLE_TOLERANCE:
                failure = "missed_catch"
        return failure is None, failure, metrics
    # The balance: from the takeover (closed loop) or the same rule on the truth (open loop).
    upright = design_.s_rest  # world angle upright on the flat hand: phi(s*) = s*
    t_b = log.takeover
    if not math.isfinite(t_b):
        t_b = _takeover_time(log, t_c, upright)
    metrics["takeover_time"] = float(t_b)
    start = t_b + BALANCE_SETTLE
    window = (log.t >= start) & (log.t <= start + BALANCE_TIME)
    ran = log.t.size and log.t[-1] >= start + BALANCE_TIME - 0.01
    error = np.abs(log.world_angle[window] - upright) if np.any(window) else np.array([np.inf])
    metrics["max_upright_error"] = float(np.max(error))
    if failure is None and (not ran or metrics["max_upright_error"] > UPRIGHT_TOLERANCE):
        failure = "fell_from_balance"
    return failure is None, failure, metrics


def _takeover_time(log, t_c, upright) -> float:
    """The takeover rule on the truth: within TAKEOVER_ANGLE of upright moving toward it, or
    TAKEOVER_DELAY after the catch."""
    rate = np.gradient(log.world_angle, log.t) if log.t.size > 1 else np.zeros(log.t.size)
    for k in np.nonzero(log.t > t_c)[0]:
        e = log.world_angle[k] - upright
        if (abs(e) < TAKEOVER_ANGLE and e * rate[k] < 0.0) or log.t[k] >= t_c + TAKEOVER_DELAY:
            return float(log.t[k])
    return float(t_c + TAKEOVER_DELAY)


# ---- the report -------------------------------------------------------------------------------
def write_artifacts(result, writer, animation: bool) -> dict:
    """trials.npz, world_angle.png and filmstrip.png (Fig 5.14/5.15 analogue) of a throw
    experiment's result; the Meshcat animation is not written (module docstring of run)."""
    from rolling_drake.scenarios import DumpScenario
    from rolling_drake.visualization.station_plots import SaveExperimentAngleFigure
    from rolling_drake.visualization.throw_plots import SaveThrowFilmstrip

    writer.add("scenario.yaml", lambda p: DumpScenario(result.scenario, p))
    arrays = {}
    for loop, logs in result.logs.items():
        for i, log in enumerate(logs):
            arrays[f"{loop}_{i}_t"] = log.t
            arrays[f"{loop}_{i}_world_angle"] = log.world_angle
            arrays[f"{loop}_{i}_object_pose"] = log.object_pose
            arrays[f"{loop}_{i}_arm_state"] = log.arm_state
    if arrays:
        writer.add("trials.npz", lambda p: np.savez(p, **arrays))
    reference = float(result.design.plan.start[8])
    if result.logs["closed_loop"]:
        writer.add(
            "world_angle.png",
            lambda p: SaveExperimentAngleFigure(
                p,
                {k: [(g.t, g.world_angle - reference) for g in v] for k, v in result.logs.items()},
                title=f"{result.experiment}: object angle from the start "
                f"(mean +- 2 std over {len(result.logs['closed_loop'])} trials)",
            ),
        )
        log = result.logs["closed_loop"][0]
        plan = result.design.plan
        times = [
            0.0,
            plan.t_throw,
            0.5 * (plan.t_throw + plan.t_land),
            plan.t_land,
            plan.t_land + 1.0,
        ]
        writer.add(
            "filmstrip.png",
            lambda p: SaveThrowFilmstrip(
                p, result.scenario, log.t, log.arm_state, log.object_pose, times
            ),
        )
    reason = (
        "disabled (no_animation)"
        if not animation
        else ("not built: the station animation reads the rolling 10-state, a flight has none")
    )
    return {"animation": {"written": False, "reason": reason}}
