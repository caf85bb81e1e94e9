"""The throw-and-catch experiments of thesis Ch. 5.9.5 (RD-7 items 3-4), on the hybrid station
(MakePlanarStation with hybrid contact: PlanarHybridStationPlant, the arm and the object coupled
exactly through rolling, sliding, flight and impacts; its camera and encoders).

The torque commander. StationHandCommand (systems.hand_command) gives RD-6's
HandAccelerationController (task-space inverse dynamics at 1 kHz, with its PD tracking of the
integrated commands: the arm's own tracking of the planned hand motion) the hand's acceleration
and the wrench the object is predicted to put on the plate: open loop (PlannedCommand) the
planned hand acceleration and the hand-level model's wrench along the plan (rolling: its contact
wrench; flight: none; after the planned touch-down the object's weight at the catch point);
closed loop (CatchController) the same until the re-plan, then the re-planned return (started
from the arm's reference) with no wrench, then the post-catch LQR with the rolling model's
wrench at the estimate. The planner (planning.throw) plans on the hand-level model
(experiments.hand_level), checking the arm's limits through the inverse dynamics.

throw_catch: the planned throw (planning.throw.plan_throw: the thesis's example, from rest lying
    at u_h = -0.1 m to the same x, z turned by pi) and a catch on the flat hand at home.
throw_catch_balance: the same throw, caught where the plastic impact leaves just the energy to
    roll up to upright (planning.catch.balance_catch, the return re-planned), then balanced.

Open loop (the thesis's setting): the planned motion only, the catch at the planned point, zero
gains after it. Closed loop: the same throw; from the station camera's frames of the flight
(250 Hz, noise, latency, drops: the scenario's station.camera) a least-squares fit of the
parabola and the constant spin predicts the flight, the catch is re-planned on it (the hand's
height and x so that the object lands lying flat with the contact at the planned u_h; for the
balance, the root of the balance condition on the fitted flight nearest the plan's height that
rolls to the design's upright) and the hand's return re-planned from the arm's reference;
after the catch RD-6's controllers run on an estimate of (s_o, s_o') from the camera frames
(the contact coordinates of the frame's pose on the encoders' hand, an alpha-beta filter on the
relative angle): the damping LQR (throw_catch) about rest at the catch, or (throw_catch_balance)
the balancing LQR about upright, taking over within TAKEOVER_ANGLE of upright moving toward
it, or TAKEOVER_DELAY after the impact at the latest; before the takeover the hand's
acceleration along the plate shapes the roll's energy (planning.catch.energy_shaping_acceleration:
the estimate's energy in the hand's frame driven to the energy that reaches upright at
UPRIGHT_RATE, so the roll does come within TAKEOVER_ANGLE). The LQR's command (and the shaping's) is
scaled into CONE_SHARE of the friction cone at the estimate (unscaled, its first response to the
catch left the cone: a slide ~60 ms after the catch), and throw_catch levels the hand on the
camera's world-angle error (an unmodelled centre-of-mass offset tilts the object's rest).

Success. throw_catch: SETTLE_TIME after the catch the object is in rolling contact, and over the
following MEAN_WINDOW its mean world angle is within ANGLE_TOLERANCE of the start's turned by
pi and its mean contact point (in {s}) within POINT_TOLERANCE of the catch point (the planned
one open loop, the re-planned one closed loop). throw_catch_balance: within UPRIGHT_TOLERANCE of
upright for BALANCE_TIME from BALANCE_SETTLE after the takeover (the LQR's settling: at the
takeover the object may be TAKEOVER_ANGLE away; open loop, the time the same rule gives).
Failures: missed_catch (no touch-down on the plate's top, or not lying/at the catch point after
it without sliding), bounced (back in flight after the catch), slid_off (the plate's edge, or a
sliding phase and the contact off the catch point), fell_from_balance, joint_velocity_limit (the
station's terminal mode); simulation_error when the hybrid model could not go on (its message
in the outcome).

The truth per trial is the scenario's randomized object (the trial draw's semi-axes, inertia and
friction and initial s_o offset; the centre-of-mass offset is not applied: the hybrid station
needs the centre of mass at the ellipse's centre) and the draw's camera seed; a scenario without
hybrid.enabled runs with planar_station_hybrid's hybrid options (station_scenario).
"""

from __future__ import annotations

import dataclasses as dc
import math
import time

import numpy as np

from rolling_drake.errors import RollingDrakeError
from rolling_drake.experiments.hand_level import simulate_hand_plan
from rolling_drake.hybrid.planar import EDGE, FLIGHT, IMPACT, ROLLING, SLIDE_DIRECTION
from rolling_drake.systems.planar_station_plant import JOINT_VELOCITY_LIMIT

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
# The re-planned catch's height may differ from the plan's by at most this [m]: throw_catch's
# flat catch (on the station the arm's tracking adds ~0.2 rad/s of spin at the release, and the
# flat landing comes 7-10.5 cm higher: seed 0's trial 0 fitted 10.5 cm, and the fallback, a
# flat landing at the plan's height, touched down 0.33 rad off lying), the balance catch's (the
# condition's root nearest the plan's height among those rolling up to the design's upright:
# the release's spin varies by ~0.2 rad/s from trial to trial and moves that root by -2 to +7 cm
# (seed 0); its other roots roll to the other end of the major axis or barely leave lying).
MAX_CATCH_SHIFT = 0.12
MAX_BALANCE_SHIFT = 0.1
# The balance's window starts this long after the takeover (the LQR's settling) [s].
BALANCE_SETTLE = 1.0
# After the catch the LQR's command is scaled so that the rolling model's friction at the
# estimate uses at most this share of the mu_s cone (its unscaled first response to the catch's
# error leaves the cone, and the object slides ~60 ms after the catch).
CONE_SHARE = 0.6
# The balance's energy shaping between the catch and the takeover (CatchController.
# _energy_shaping, planning.catch.energy_shaping_acceleration): from ENERGY_START after the
# catch [s], the hand's acceleration along the plate drives the estimated energy in the hand's
# frame at up to ENERGY_RATE [1/s] to the energy that reaches upright at UPRIGHT_RATE [rad/s]
# (a margin: an unmodelled centre-of-mass offset of 0.5 mm moves the energy needed by ~3 %, and
# a roll short of it stops outside TAKEOVER_ANGLE), fading below ENERGY_SPEED_FLOOR [m/s] of the
# centre of mass's speed along the plate, at most ENERGY_LIMIT [m/s^2].
ENERGY_START = 0.06
ENERGY_RATE = 8.0
ENERGY_SPEED_FLOOR = 0.02
ENERGY_LIMIT = 2.0
UPRIGHT_RATE = 1.0
# throw_catch's hand levelling after the catch (CatchController._level): from LEVEL_START after
# the catch [s], the hand's angle target moves at LEVEL_RATE [1/s] times minus the camera's
# world-angle error.
LEVEL_START = 0.3
LEVEL_RATE = 2.0
# The alpha-beta filter's gains on the relative angle (per camera frame).
FILTER_ALPHA, FILTER_BETA = 0.5, 0.15
FAILURES = (
    "missed_catch",
    "bounced",
    "slid_off",
    "fell_from_balance",
    "joint_velocity_limit",
    "simulation_error",
)
# The feed-forward's hand-level run goes this long past the release [s].
PREDICTION_MARGIN = 0.01
# The arm's tracking of the planned hand motion: HandAccelerationController's PD frequency [rad/s].
# RD-6's default 30 rad/s releases the throw with ~0.2 rad/s more spin than planned: throw_catch's
# flat catch re-plans on it; the balance catch's re-plan cannot (its shift limit), and 60 rad/s
# halves the spin error; but at 60 rad/s the arm's recovery from the impact's velocity jump makes
# throw_catch's object slide and hop after 2 of 10 catches (seed 0), so each has its own.
TRACKING_FREQUENCY = {THROW_CATCH: 30.0, THROW_CATCH_BALANCE: 60.0}
# Logged samples per second of a trial.
TRIAL_LOG_RATE = 500.0  # [Hz]


@dc.dataclass
class ThrowCatchDesign:
    """A throw-and-catch design: the plan, the post-catch gain and what the trials need.

    Attributes:
        name: the experiment. plan: the ThrowPlan (the balance catch's for the balance).
        gain: the post-catch LQR gain (3x10, zero on u_h and du_h). s_rest: the curve parameter
            the controller regulates to after the catch (lying, or upright). end_time: the
            trials' duration [s]. info: for result.json. prediction: (times (N,), wrenches
            (N, 3)): the wrench the object applies to the plate in {h} (torque about H) along
            the plan as the hand-level model predicts it (the nominal object on the planned
            hand motion; zero in flight), the torque commander's feed-forward.
    """

    name: str
    plan: object
    gain: np.ndarray
    s_rest: float
    end_time: float
    info: dict
    prediction: tuple = ()


def station_scenario(scenario):
    """The scenario the trials' station runs: with hybrid contact (a scenario without
    `hybrid.enabled` takes the built-in planar_station_hybrid's hybrid options)."""
    options = scenario.hybrid
    if options is not None and options.enabled:
        return scenario
    from rolling_drake.scenarios import LoadScenario

    return dc.replace(scenario, hybrid=LoadScenario("planar_station_hybrid").hybrid)


def trial_truth(scenario, draw=None):
    """The trial's truth: RD-6's draw (semi-axes, inertia, friction, centre-of-mass offset)."""
    from rolling_drake.dynamics.station_truth import station_truth

    return station_truth(scenario).with_draw(draw)


def _hybrid_model(scenario, draw=None):
    from rolling_drake.hybrid.planar import PlanarHybridModel

    options = station_scenario(scenario).hybrid
    return PlanarHybridModel(
        trial_truth(scenario, draw).object_model(),
        plate_width=scenario.station.arm.plate_width,
        mu_k=options.mu_k,
        restitution=options.restitution,
        capture_speed=options.capture_speed,
    )


def predicted_plate_wrench(model, plan, s_rest: float) -> tuple[np.ndarray, np.ndarray]:
    """(times, wrenches (N, 3)): the wrench the object applies to the plate in {h}, torque
    about H, as the hand-level model predicts it along the plan: rolling (and sliding) from the
    start to the release, the nominal object on the planned hand (the model's contact wrench
    moved to H); zero in flight; from the planned touch-down the object at rest at s_rest on
    the catch point of the hand at the catch pose (its weight: the rocking's share of an arm's
    torque is small and not predicted)."""
    from rolling_drake.dynamics.planar_arm import plate_wrench_from_contact_wrench

    run = simulate_hand_plan(
        model, plan.hand_acceleration, plan.start, plan.t_throw + PREDICTION_MARGIN, accuracy=1e-6
    )
    times, wrenches = [], []
    for t, mode, x in zip(run.t, run.mode, run.x, strict=True):
        w = np.zeros(3)
        if mode in (ROLLING, *SLIDE_DIRECTION):
            contact = model.contact_wrench(mode, x, plan.hand_acceleration(float(t)))
            w = plate_wrench_from_contact_wrench(contact, float(x[13]))
        times.append(float(t))
        wrenches.append(w)
    u_catch = float(plan.catch_point[0] - plan.catch_pose[1])
    rest = model.rolling.consistent_state(plan.catch_pose, s_rest, u_catch)
    times.append(float(plan.t_land))
    wrenches.append(np.asarray(model.rolling.wrench_on_hand(rest, np.zeros(3)), dtype=float))
    return np.array(times), np.array(wrenches)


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
    end_time = float(plan.t_land + duration + 0.2)
    prediction = predicted_plate_wrench(model, plan, float(s_rest))
    info["design_time_s"] = time.perf_counter() - start
    info["plant"] = (
        "PlanarHybridStationPlant (the arm and the object coupled exactly) under the planned "
        "hand accelerations through RD-6's HandAccelerationController"
    )
    return ThrowCatchDesign(
        name=name,
        plan=plan,
        gain=np.asarray(gain, dtype=float),
        s_rest=float(s_rest),
        end_time=end_time,
        info=info,
        prediction=prediction,
    )


# ---- the commands -----------------------------------------------------------------------------
class PlannedCommand:
    """The open loop's command (and the closed loop's until its re-plan): the planned hand
    acceleration and the wrench the hand-level model predicts the object applies to the plate
    along the plan (design.prediction: the plan's contact wrench in rolling and sliding, none in
    flight), a callable(t, hand, frame, reference) -> (u, wrench) for StationHandCommand."""

    def __init__(self, design_):
        self.plan = design_.plan
        self.times, self.wrenches = design_.prediction

    def planned_wrench(self, t) -> np.ndarray:
        """The predicted wrench on the plate at t (the plan's, zero-order held) (3)."""
        k = int(np.searchsorted(self.times, t, side="right")) - 1
        return self.wrenches[min(max(k, 0), len(self.times) - 1)]

    def __call__(self, t, hand, frame, reference=None):
        return self.plan.hand_acceleration(t), self.planned_wrench(t)


class CatchController(PlannedCommand):
    """The closed loop's policy (module docstring): the station camera's frames, the flight fit,
    the re-planned catch, the contact estimate and the post-catch LQR. Called at 1 kHz by
    StationHandCommand with the encoders' hand (pose in {s}, body twist in {h}) and the newest
    camera frame; returns the hand's acceleration and the predicted wrench on the plate (the
    plan's before the re-plan, none in flight, the rolling model's at the estimate after the
    catch)."""

    def __init__(self, name, design_, model):
        super().__init__(design_)
        from rolling_drake.planning import throw

        self.throw = throw
        self.name, self.design, self.model = name, design_, model
        self.frames = []  # (capture time, x, z, theta)
        self.t_replan = self.plan.t_throw + REPLAN_SHARE * (self.plan.t_land - self.plan.t_throw)
        self.replanned = None  # (t0, coeffs, t_arrive, catch_pose, t_catch, catch_point)
        self.filter = None  # (time, phi, phi')
        self.contact = (
            self.design.s_rest,
            float(self.plan.catch_point[0] - self.plan.catch_pose[1]),
        )
        self.takeover = None
        self.events = {}
        self.level, self.level_time = 0.0, None

    def add_frame(self, frame) -> None:
        """Keeps a camera frame (capture time, x, z, theta in {s}) if it is a new one, its angle
        unwrapped to the previous frame's branch (the camera reports theta in (-pi, pi])."""
        if frame is None or (self.frames and frame[0] <= self.frames[-1][0]):
            return
        t_c, x, z, theta = (float(v) for v in frame)
        if self.frames:
            previous = self.frames[-1][3]
            theta = previous + (theta - previous + math.pi) % (2 * math.pi) - math.pi
        self.frames.append((t_c, x, z, theta))

    def __call__(self, t, hand, frame, reference=None):
        self.add_frame(frame)
        if t < self.t_replan:
            return super().__call__(t, hand, frame)
        if self.replanned is None:
            # The return starts from what the arm tracks (its reference), else the encoders.
            self._replan(t, hand if reference is None else reference)
        t0, coeffs, t_arrive, _, t_catch, _ = self.replanned
        if t < t_catch:
            u = np.zeros(3)
            if t < t_arrive:
                u = self.throw.quintic_body_acceleration(coeffs, t - t0)
            return u, np.zeros(3)
        return self._after_catch(t, hand)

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

    def _replan(self, t, hand):
        throw, plan, model = self.throw, self.plan, self.model
        body0 = self._fit_flight(t)
        catch_pose, t_catch = plan.catch_pose.copy(), plan.t_land
        if body0 is not None:
            catch_pose, t_catch = self._catch_on(body0)
        pose = hand[0:3]
        twist = hand[3:6]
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
                catches = catch.balance_catches(
                    model.rolling,
                    body0,
                    g,
                    plate_z_floor=plan.catch_pose[2] - MAX_BALANCE_SHIFT,
                    mu_s=model.mu_s,
                    t_min=earliest,
                )
            except catch.BalanceCatchError:
                return plan.catch_pose.copy(), plan.t_land
            # The catch that rolls up to the design's upright nearest the plan's height.
            shift = [abs(bc.catch_pose[2] - plan.catch_pose[2]) for bc in catches]
            fits = [
                k
                for k, bc in enumerate(catches)
                if abs(bc.condition.s_upright - self.design.s_rest) < 1e-9
                and shift[k] <= MAX_BALANCE_SHIFT
            ]
            if not fits:
                return plan.catch_pose.copy(), plan.t_land
            bc = catches[min(fits, key=lambda k: shift[k])]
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

    def _estimate(self, t, hand6):
        """The rolling 10-state estimate: the hand from the encoders; (s_o, u_h) from the
        newest frame on the hand as it was at the frame's capture (the encoders' hand moved back
        by its velocity over the frame's age), carried to now by the filtered rate; s_o' from the
        filtered relative angle."""
        from rolling_drake.estimation.planar import planar_contact_coordinates

        hand = hand6[0:3]
        frame = self.frames[-1]
        age = max(t - frame[0], 0.0)
        hand_at_frame = hand - age * self.throw.world_velocity_from_body(hand, hand6[3:6])
        phi_meas = frame[3] - hand_at_frame[0]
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
        pose = np.array([frame[1], frame[2], hand_at_frame[0] + phi])
        try:
            (s, u_h), _ = planar_contact_coordinates(
                self.model.curve, pose, hand_at_frame, gap_tolerance=0.02
            )
        except RollingDrakeError:
            # A frame far from contact (the impact's instant): the last contact estimate (at
            # first the rest at the catch point).
            s, u_h = self.contact
        s = s + 2 * math.pi * round((self.design.s_rest - s) / (2 * math.pi))
        self.contact = (s, u_h)
        terms = self.model.curve.terms(s, math)
        ds = rate / terms.turn
        s, u_h = s + ds * (t - t0), u_h + terms.speed * ds * (t - t0)
        return np.array([*hand, s, u_h, *hand6[3:6], ds, terms.speed * ds]), phi_now, rate

    def _after_catch(self, t, hand):
        est, phi, rate = self._estimate(t, hand)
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
                from rolling_drake.planning.catch import roll_energy_error

                self.takeover = float(t)
                self.events["takeover"] = float(t)
                self.events["takeover_energy_error_J"] = roll_energy_error(
                    self.model.rolling, est, upright, UPRIGHT_RATE
                )
            else:
                u = self._in_cone(est, self._energy_shaping(t, t_catch, est))
                return u, self._wrench(est, u)
        if self.name == THROW_CATCH:
            x_nom[0] += self._level(t, t_catch)
        u = self._in_cone(est, -self.design.gain @ (est - x_nom))
        return u, self._wrench(est, u)

    def _energy_shaping(self, t, t_catch, est) -> np.ndarray:
        """The balance's command between the catch and the takeover: from ENERGY_START after
        the catch, the hand's acceleration along the plate that drives the estimate's energy in
        the hand's frame to the energy that reaches upright at UPRIGHT_RATE
        (planning.catch.energy_shaping_acceleration); zero before (the rate filter settles
        after the impact)."""
        from rolling_drake.planning import catch

        if t < t_catch + ENERGY_START:
            return np.zeros(3)
        upright = self.design.s_rest
        if "energy_start" not in self.events:
            self.events["energy_start"] = {
                "time": float(t),
                "error_J": catch.roll_energy_error(self.model.rolling, est, upright, UPRIGHT_RATE),
            }
        a_x = catch.energy_shaping_acceleration(
            self.model.rolling,
            est,
            upright,
            rate=ENERGY_RATE,
            speed_floor=ENERGY_SPEED_FLOOR,
            limit=ENERGY_LIMIT,
            upright_rate=UPRIGHT_RATE,
        )
        return np.array([0.0, a_x, 0.0])

    def _level(self, t, t_catch) -> float:
        """throw_catch's hand-angle offset: the integral of minus the camera's world-angle error
        (the newest frame's angle from the plan's landing, modulo 2 pi) from LEVEL_START after
        the catch, at LEVEL_RATE. A centre-of-mass offset the model does not know tilts the
        object's rest on the level hand; the hand tilts until the object's world angle is the
        goal's."""
        previous, self.level_time = self.level_time, float(t)
        if previous is None or t < t_catch + LEVEL_START:
            return self.level
        error = self.frames[-1][3] - float(self.plan.landing[2])
        error = (error + math.pi) % (2 * math.pi) - math.pi
        self.level -= LEVEL_RATE * error * (t - previous)
        return self.level

    def _in_cone(self, est, u) -> np.ndarray:
        """u scaled by the largest factor in [0, 1] at which the rolling model's contact force at
        the estimate stays within CONE_SHARE of the mu_s cone (the contact wrench is affine in
        u); u itself if even u = 0 leaves it (nothing to gain by scaling)."""
        rolling = self.model.rolling
        _, fx0, fz0 = (float(v) for v in rolling.contact_wrench(est, np.zeros(3)))
        _, fx1, fz1 = (float(v) for v in rolling.contact_wrench(est, u))
        bound = CONE_SHARE * rolling.mu_s
        scale = 1.0
        for sign in (1.0, -1.0):
            # sign f_x - bound f_z <= 0 along u(l) = l u: a + b l <= 0.
            a = sign * fx0 - bound * fz0
            b = sign * (fx1 - fx0) - bound * (fz1 - fz0)
            if a > 0.0:
                return u
            if a + b > 0.0:
                scale = min(scale, -a / b)
        return scale * np.asarray(u, dtype=float)

    def _wrench(self, est, u) -> np.ndarray:
        """The rolling model's wrench of the object on the plate at the estimate (3)."""
        return np.asarray(self.model.rolling.wrench_on_hand(est, u), dtype=float)


# ---- trials -----------------------------------------------------------------------------------
@dc.dataclass
class ThrowTrialLog:
    """A throw trial on the station: the truth and what the judge and the report need.

    Attributes:
        t, object_pose (N, 3), world_angle (N,), contact_point (N,) (x in {s} of the contact
        on the plate, nan off contact), mode (N,) names, history (mode records as dicts),
        arm_state (N, 6): the arm's true joint state,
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
    """One trial on the hybrid station (MakePlanarStation of station_scenario(scenario), the
    trial's truth and sensor seed): StationHandCommand (PlannedCommand open loop,
    CatchController closed loop) into RD-6's HandAccelerationController, whose torque drives the
    arm; the command reads the station's encoders and camera."""
    from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import Multiplexer, VectorLogSink

    from rolling_drake.diagrams import MakePlanarStation, SetPlanarStationInitialState
    from rolling_drake.dynamics.planar_arm import build_planar_arm
    from rolling_drake.systems import HandAccelerationController
    from rolling_drake.systems.hand_acceleration_controller import HandControllerParams
    from rolling_drake.systems.hand_command import StationHandCommand

    hybrid_scenario = station_scenario(scenario)
    truth = trial_truth(scenario, draw)
    station_params = scenario.station
    builder = DiagramBuilder()
    station = builder.AddNamedSystem(
        "station", MakePlanarStation(hybrid_scenario, truth=truth, sensor_seed=draw.seed)
    )
    if closed_loop:
        command = CatchController(design_.name, design_, _hybrid_model(scenario))
    else:
        command = PlannedCommand(design_)
    arm = build_planar_arm(station_params.arm)
    commander = builder.AddNamedSystem(
        "command",
        StationHandCommand(
            command,
            station_params.arm.link_lengths,
            arm.home_hand_position,
            1.0 / station_params.controller_rate,
        ),
    )
    hand = builder.AddNamedSystem(
        "hand_controller",
        HandAccelerationController(
            arm, HandControllerParams(tracking_frequency=TRACKING_FREQUENCY[design_.name])
        ),
    )
    arm_state = builder.AddNamedSystem("arm_state", Multiplexer([3, 3]))
    for name in (
        "arm.position_measured",
        "arm.velocity_estimated",
        "camera.object_pose",
        "camera.capture_time",
    ):
        builder.Connect(station.GetOutputPort(name), commander.GetInputPort(name))
    builder.Connect(station.GetOutputPort("arm.position_measured"), arm_state.get_input_port(0))
    builder.Connect(station.GetOutputPort("arm.velocity_estimated"), arm_state.get_input_port(1))
    builder.Connect(arm_state.get_output_port(0), hand.GetInputPort("arm_state"))
    builder.Connect(
        commander.GetOutputPort("hand_acceleration"), hand.GetInputPort("hand_acceleration")
    )
    builder.Connect(
        commander.GetOutputPort("predicted_wrench"), hand.GetInputPort("contact_wrench")
    )
    builder.Connect(hand.GetOutputPort("torque"), station.GetInputPort("arm.torque"))
    builder.Connect(hand.GetOutputPort("hand_reference"), commander.GetInputPort("hand_reference"))
    sinks = {}
    for name in ("truth.arm_state", "truth.object_state", "truth.object_body_state", "truth.mode"):
        port = station.GetOutputPort(name)
        sink = builder.AddNamedSystem(
            f"log:{name}", VectorLogSink(port.size(), 1.0 / TRIAL_LOG_RATE)
        )
        builder.Connect(port, sink.get_input_port())
        sinks[name] = sink
    diagram = builder.Build()
    simulator = Simulator(diagram)
    ApplySimulatorConfig(hybrid_scenario.simulator, simulator)
    context = simulator.get_mutable_context()
    SetPlanarStationInitialState(station, context, hybrid_scenario, s_o=setup.s_o, u_h=setup.u_h)
    start = time.perf_counter()
    ended = ""
    try:
        status = simulator.Initialize()
        if status.reason() != status.ReturnReason.kReachedTerminationCondition:
            status = simulator.AdvanceTo(setup.duration)
        if status.reason() == status.ReturnReason.kReachedTerminationCondition:
            ended = status.FormatMessage()
    except RollingDrakeError as err:
        # The hybrid model could not go on (e.g. a reset's contact coordinates out of
        # tolerance): the trial ends here, named, with its logs so far.
        ended = f"error: {err}"
    wall = time.perf_counter() - start
    plant = station.GetSubsystemByName("plant")
    station_context = station.GetMyContextFromRoot(context)
    history = station.GetOutputPort("truth.mode_history").Eval(station_context)

    def read(name):
        log = sinks[name].FindLog(context)
        return log.sample_times().copy(), log.data().T.copy()

    t, body = read("truth.object_body_state")
    x10 = read("truth.object_state")[1]
    modes = np.array([plant.mode_names[int(round(v))] for v in read("truth.mode")[1][:, 0]])
    contact = np.full(len(t), np.nan)
    in_contact = np.isin(modes, [ROLLING, *SLIDE_DIRECTION])
    contact[in_contact] = x10[in_contact, 1] + np.cos(x10[in_contact, 0]) * x10[in_contact, 4]
    catch = design_.plan.catch_point
    takeover = math.nan
    events = {}
    if closed_loop:
        if command.replanned is not None:
            catch = command.replanned[5]
        takeover = command.takeover if command.takeover is not None else math.nan
        events = command.events
    return ThrowTrialLog(
        t=t,
        object_pose=body[:, 0:3],
        object_state=body,
        world_angle=body[:, 2],
        contact_point=contact,
        mode=modes,
        history=[{"mode": r.mode, "time": float(r.time), "guard": r.guard} for r in history],
        arm_state=read("truth.arm_state")[1],
        catch_point=np.asarray(catch, dtype=float),
        takeover=float(takeover),
        events=events,
        event=_ended(ended),
        wall_time=wall,
    )


def _ended(message: str) -> str:
    """The run's end: "error: ..." (the model raised), a terminal mode's name, or ""."""
    if message.startswith("error") or not message:
        return message
    for name in (EDGE, JOINT_VELOCITY_LIMIT):
        if name in message:
            return name
    return message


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
    if log.event == JOINT_VELOCITY_LIMIT:
        return False, JOINT_VELOCITY_LIMIT, metrics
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
    """trials.npz, world_angle.png, filmstrip.png (Fig 5.14/5.15 analogue) and the Meshcat
    animation.html (the first closed-loop trial: arm, plate and the ellipse through its flight)
    of a throw experiment's result."""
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
    if not result.logs["closed_loop"]:
        return {"animation": {"written": False, "reason": "no trial ran"}}
    from rolling_drake.visualization.station_animation import ExportStationAnimation
    from rolling_drake.workflows.common import ExportAnimation

    log = result.logs["closed_loop"][0]
    status = ExportAnimation(
        writer,
        animation,
        lambda p: ExportStationAnimation(
            p, result.scenario, log.t, log.arm_state, object_poses=log.object_pose
        ),
    )
    return {"animation": status}
