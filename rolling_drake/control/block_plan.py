"""The whole block-to-ledge plan (thesis Ch. 2.4-2.5, RD-8 items 4-5): a mode sequence, its
transition states, a trajectory per mode by direct collocation on that mode's dynamics with its
domain as constraints, and feedback gains per mode.

Primitives (one per planned mode of a sequence; `supported_primitives` says which sequences
this planner can build):
  roll_up    FF -> corner k fixed (a corner lifts). With the block flat, any force in the cone
             at the corner turns the block away from the roll about its centre (for corner 0:
             torque l_o f_r sin(tilt - (arctan(1/mu) - theta_l)) + ..., negative below a tilt
             of 0.64 rad for mu = 0.4), so the tilt can only grow by the plate turning under a
             block that keeps its own spin. Hence two parts: a dynamic grasp (a "grasp"
             segment, `planning.block_grasp.plan_grasp`, face fixed) spinning the plate and
             block up to the lift, then trapezoidal collocation in the rolling mode
             (`control.block_balance.plan_rolling`, Eq 2.3) from that lift (free start: tilt 0,
             tilt rate 0) to balanced on the corner with the plate level, the normal force >=
             ROLL_NORMAL_MIN m g and the arm's bounds (ROLL_* constants) as constraints.
  roll_over  balanced -> the neighbouring face lands (touchdown impact): the same collocation to
             the face flat, turning at `CATCH_RATE` so the plastic landing is a catch (approach
             speed below the model's capture speed).
  slide      FF -> face sliding (L/R) -> FF (the sliding regrasp): collocation in the sliding
             mode (`control.block_slide.plan_regrasp`: both normal forces >= a margin for the
             whole drawn mu range, the slip's sign kept, ending stuck), the plate turning so
             the block does not tip (on face 3 it would with a level plate for mu >= 0.5).
  grasp      FF (dynamic grasp) to the throw's release: `planning.block_grasp.plan_grasp`
             (collocation on the hand's double integrator, the block rigid on it, both normal
             forces and the cone's two edges >= a margin at every knot), ending at the release
             state of `plan_throw(..., contact_location=s, arm_budget=ARM_BUDGET,
                                   release_drop=RELEASE_DROP)` pressing
             RELEASE_PUSH harder than free fall; its inputs held over each knot interval
             (`hand_hold_inputs`). RD-6's arm bounds both (`planning.block_arm_limits`): the
             release's wrist inside the workspace, its joint speeds and torques, and at every knot
             the IK, joint speeds and inverse-dynamics torques with the block's reaction within
             ARM_BUDGET's shares of the limits; throws are tried until the arm can execute
             the grasp to one.
  flight     the ballistic flight of `block_transitions.plan_throw` onto a ledge corner.
  landing    the state-determined ledge modes after the touchdown (no input acts).

Gains: TVLQR in the rolling coordinates (`block_balance.tvlqr_gains`) for the roll primitives;
for the grasp TVLQR on the hand's double integrator (x = (q_m, q_m'),
u = q_m'') along the plan. The projection P_i (`block_balance.project` in rolling, and
`project_grasp` here) acts on every feedback command when the plan is executed.
"""

from __future__ import annotations

import dataclasses as dc
import math
import time

import numpy as np

from rolling_drake.control.block_balance import (
    full_state,
    plan_rolling,
    rolling_hand_acceleration,
    tvlqr_gains,
)
from rolling_drake.control.block_slide import plan_regrasp, slide_state, slide_tvlqr
from rolling_drake.hybrid.block import FLIGHT, BlockError, BlockModel, parse_mode
from rolling_drake.planning.block_arm_limits import (
    ArmBudget,
    arm_motion,
    arm_trajectory_constraints,
)
from rolling_drake.planning.block_grasp import grasp_forces, plan_grasp
from rolling_drake.planning.block_transitions import ballistic, plan_throw, run_modes
from rolling_drake.planning.mode_sequence import (
    GOAL_MODE,
    ModeSequence,
    enumerate_mode_sequences,
    is_thesis_sequence,
    rank_of,
)

SEQUENCES = ("cheapest", "thesis")
CATCH_RATE = 0.8  # [rad/s] the tilt rate at which the rolled-over face lands (a catch)
ROLL_UP_TIME, ROLL_OVER_TIME = 1.0, 0.8  # [s]
# The roll primitives' bounds (the arm near home: the hand's angular rate is the sum of the
# joint rates, each <= 6 rad/s): plate tilt, its rate and acceleration, hand speed and
# acceleration; the hand within ROLL_HAND_BOX of where the roll starts, the wrist within
# ROLL_WRIST_REACH of the shoulder (L1 + L2 = 0.75 m); the normal force >= ROLL_NORMAL_MIN m g.
ROLL_THETA_M, ROLL_THETADOT_M, ROLL_THETADDOT_M = 0.8, 4.0, 60.0  # [rad], [rad/s], [rad/s^2]
ROLL_HAND_SPEED, ROLL_ACCEL = 1.5, 30.0  # [m/s], [m/s^2] per axis
ROLL_HAND_BOX, ROLL_WRIST_REACH = 0.2, 0.72  # [m]
ROLL_NORMAL_MIN = 0.1  # [m g]
SPIN_UP_DURATIONS = (0.8, 1.2, 1.6)  # [s] tried for the dynamic grasp spinning the plate up
SPIN_UP_KNOT_STEP = 0.02  # [s] its knot interval (its inputs are linear, not held)
GRASP_KNOT_STEP = 0.04  # [s] the grasp's knot interval (10 camera periods: held inputs align)
ROLL_FORCE_MIN = 0.01  # [N] the rolling plans' least cone-edge force
ACCEL_LIMIT, THETADDOT_LIMIT = 30.0, 100.0  # [m/s^2], [rad/s^2]: the hand's accelerations
# The throw's nominal releases tried in turn: hand pose, velocity (T), flight time [s]. From
# face 0 (theta_o = theta_m) the block turns by more than pi/2 in flight to land tilted on
# ledge corner 3 (theta_o in (pi/2, pi)); from face 3 (theta_o = theta_m + pi/2 mod 2 pi, after
# the thesis's roll-over) it is already tilted by theta_m, so it needs a slow spin (~1 rad/s):
# the half-turn guesses spin it past the corner. Faces without their own guesses use face 0's.
THROW_GUESSES = {
    0: (
        ((0.65, 0.45, 0.3), (1.0, 1.5, 3.0), 0.7),
        ((0.65, 0.2, -0.4), (0.8, 1.8, 2.5), 0.9),
        ((0.7, 0.35, -0.5), (1.5, 1.0, -4.0), 0.5),
    ),
    3: (
        ((0.7, 0.35, -0.3), (1.5, 1.0, 1.5), 0.5),
        ((0.7, 0.3, -0.3), (1.5, 1.2, 1.0), 0.6),
        ((0.65, 0.25, -0.2), (1.2, 1.5, 0.8), 0.7),
    ),
}
# The share of RD-6's joint limits the grasp and the release may use (`planning.block_arm_limits`).
ARM_BUDGET = ArmBudget()
# The hand's drop away from the block after the release (the experiment's AWAY_ACCEL [m/s^2]
# along the plate's -normal for AWAY_TIME [s]): the release leaves the joints room for it.
RELEASE_DROP = (8.0, 0.06)
RELEASE_PUSH = 4.0  # [m/s^2] the grasp's final input presses this much harder than free fall
GRASP_DURATIONS = (1.6, 1.2)  # [s] tried in turn for the dynamic grasp
GRASP_OPTIMALITY = 1e-3  # SNOPT's optimality tolerance for the grasp (feasibility stays 1e-6)
# [m g] the least force with the held (executed) inputs for a grasp that starts on a moving
# plate (after a catch or a slide): the collocation's own margin binds its linear inputs, and
# the held ones fell to 0.06 m g at the first knots after the thesis's slide (face 3, turning
# at 3.9 rad/s, braked at 24 rad/s^2), where drawn blocks rocked onto a corner.
GRASP_HELD_MARGIN = 0.2
HAND_Q = np.diag([400.0, 400.0, 40.0, 4.0, 4.0, 0.4])
HAND_R = np.diag([1e-2, 1e-2, 1e-3])


def roll_coordinates(x) -> np.ndarray:
    """x_roll (x_o, y_o, theta_o, theta_m and rates) from the block model's 12-state."""
    x = np.asarray(x, dtype=float)
    return x[[3, 4, 5, 2, 9, 10, 11, 8]]


def rolling_hand_input(model: BlockModel, corner: int, w_c: float, x_roll, u_roll) -> np.ndarray:
    """The hand input (x_m'', y_m'', theta_m'') realizing u_roll = (f_l, f_r, theta_m'')."""
    a = rolling_hand_acceleration(model, corner, w_c, x_roll, u_roll, math)
    return np.array([a[0], a[1], u_roll[2]])


@dc.dataclass
class Segment:
    """One primitive of the plan.

    Attributes:
        primitive: roll_up, roll_over, slide, grasp, flight or landing (module doc).
        modes: the contact modes the primitive passes (its planned mode first).
        start_time: when it starts in the plan [s].
        times: knot times from start_time [s] (relative).
        states: the 12-states at the knots (N x 12).
        inputs: the hand inputs at the knots (N x 3); for the flight the release's free-fall
            input (the hand falling with the block, every contact force zero).
        gains: the TVLQR gains at the knots (rolling and slide N x 3 x 8, grasp N x 3 x 6) or
            None.
        roll: for a roll primitive (corner, w_c, the RollingPlan), else None.
        success: the collocation's (or the throw's) solver success and checks.
        info: numbers for the report (defects, margins, solver).
        hold: the inputs are held constant over each knot interval (`hand_hold_inputs`).
    """

    primitive: str
    modes: tuple
    start_time: float
    times: np.ndarray
    states: np.ndarray
    inputs: np.ndarray
    gains: np.ndarray | None = None
    roll: tuple | None = None
    success: bool = True
    info: dict = dc.field(default_factory=dict)
    hold: bool = False

    @property
    def duration(self) -> float:
        return float(self.times[-1]) if len(self.times) else 0.0

    @property
    def end_time(self) -> float:
        return self.start_time + self.duration

    def input_at(self, t: float) -> np.ndarray:
        """The planned hand input at plan time t (linear between knots, held at the ends; for a
        `hold` segment constant over each knot interval)."""
        s = t - self.start_time
        if self.hold:
            k = int(np.clip(np.searchsorted(self.times, s, side="right") - 1, 0,
                            len(self.times) - 1))  # fmt: skip
            return self.inputs[k].copy()
        return np.array([np.interp(s, self.times, self.inputs[:, i]) for i in range(3)])

    def state_at(self, t: float) -> np.ndarray:
        s = t - self.start_time
        return np.array([np.interp(s, self.times, self.states[:, i]) for i in range(12)])

    def gain_at(self, t: float):
        if self.gains is None:
            return None
        k = int(np.clip(np.searchsorted(self.times, t - self.start_time), 0, len(self.times) - 1))
        return self.gains[k]


@dc.dataclass
class BlockPlan:
    """The whole plan: the sequence, its primitives, the transition times and the plan time.

    Attributes:
        sequence: the ModeSequence planned.
        which: "cheapest" or "thesis".
        segments: the primitives in order.
        x_start: the initial 12-state.
        plan_time_s: wall-clock time of the whole plan (sequences, transition states,
            collocations, gains) [s].
        candidates: the sequences tried before this one (modes, cost, why not planned).
        landing_records: the nominal landing's mode records (run_modes).
    """

    sequence: ModeSequence
    which: str
    segments: list
    x_start: np.ndarray
    plan_time_s: float
    candidates: list
    landing_records: list
    rank: int | None = None

    @property
    def success(self) -> bool:
        return all(s.success for s in self.segments)

    @property
    def release_time(self) -> float:
        return next(s.start_time for s in self.segments if s.primitive == "flight")

    def segment_at(self, t: float) -> Segment:
        for s in self.segments:
            if t < s.end_time:
                return s
        return self.segments[-1]

    def transition_times(self) -> dict:
        return {f"{i}:{s.primitive}": s.start_time for i, s in enumerate(self.segments)}

    def to_json_dict(self) -> dict:
        return {
            "which": self.which,
            "modes": list(self.sequence.modes),
            "fig_2_3_names": list(self.sequence.fig23_names()),
            "guards": [e.guard for e in self.sequence.edges],
            "cost": float(self.sequence.cost),
            "rank": self.rank,
            "plan_time_s": float(self.plan_time_s),
            "success": bool(self.success),
            "segments": [
                {
                    "primitive": s.primitive,
                    "modes": list(s.modes),
                    "start_time": float(s.start_time),
                    "duration": s.duration,
                    "success": bool(s.success),
                    **{k: v for k, v in s.info.items() if isinstance(v, int | float | str | bool)},
                }
                for s in self.segments
            ],
            "candidates_skipped": self.candidates,
        }


# ---- which sequences this planner builds ---------------------------------------------------
def supported_primitives(seq: ModeSequence):
    """The primitive list for a sequence this planner builds, or (None, reason). Supported:
    FF on face f -> [corner c F -> FF on the other face of c (a catch)]* -> [face L/R -> FF
    (a sliding regrasp)]* -> flight -> ledge corner k fixed -> ... -> the goal (the landing
    state determined)."""
    modes = [parse_mode(m) for m in seq.modes]
    if modes[0].feature != "face" or modes[0].state != "F" or modes[0].surface != "plate":
        return None, "does not start flat on the plate"
    prims, i = [], 0
    while modes[i].surface == "plate":
        m, nxt = modes[i], modes[i + 1]
        if nxt.surface is None:
            prims += ["grasp", "flight"]
            i += 1
            break
        if nxt.feature == "corner" and nxt.state == "F" and nxt.index in m.corners:
            after = modes[i + 2]
            if not (after.feature == "face" and after.state == "F" and after.surface == "plate"
                    and nxt.index in after.corners and after.index != m.index):  # fmt: skip
                return None, f"the roll about corner {nxt.index} does not end in a catch"
            prims += ["roll_up", "roll_over"]
            i += 2
            continue
        if nxt.feature == "face" and nxt.index == m.index and nxt.state in "LR":
            if modes[i + 2].name != m.name:
                return None, "the slide does not stop in the same face's FF"
            prims.append("slide")
            i += 2
            continue
        return None, f"no primitive for {m.name} -> {nxt.name}"
    if modes[i].surface is not None or modes[i + 1].surface != "ledge":
        return None, "does not fly onto the ledge"
    landing, launch = modes[i + 1], modes[i - 1]
    if landing.feature != "corner" or landing.state != "F":
        return None, "the landing is not on a fixed ledge corner"
    if (landing.index - 1) % 4 != parse_mode(GOAL_MODE).index:
        return None, "the landing corner does not roll onto the goal face"
    if launch.feature != "face":
        return None, "the throw is not from a face"
    return prims + ["landing"], ""


def candidate_sequences(model: BlockModel, which: str, *, limit: int = 200000):
    """Yield (rank, ModeSequence) for `which`: "cheapest": every sequence this planner supports,
    cheapest first (skipped ones are collected in `skipped`, a list passed in by the caller);
    "thesis": the thesis's (`is_thesis_sequence`)."""
    if which not in SEQUENCES:
        raise BlockError(f"sequence: must be one of {SEQUENCES}, got {which!r}")
    if which == "thesis":
        found = rank_of(model, is_thesis_sequence, limit=limit)
        if found is None:
            raise BlockError("sequence: the thesis's sequence was not found")
        yield found
        return
    seen = set()
    for rank, seq in enumerate(enumerate_mode_sequences(model), start=1):
        if rank >= limit:
            return
        if supported_primitives(seq)[0] is None:
            continue
        # Sequences differing only after the first ledge contact are one plan: the landing
        # is state determined (the run takes whichever ledge modes the impact selects).
        first_ledge = next(i for i, m in enumerate(seq.modes) if m.startswith("ledge."))
        prefix = seq.modes[: first_ledge + 1]
        if prefix not in seen:
            seen.add(prefix)
            yield rank, seq


# ---- the dynamic grasp: TVLQR on the hand and the projection ---------------------------------
def hand_hold_inputs(times, hand, inputs) -> np.ndarray:
    """Inputs held over each knot interval that reproduce the collocation's knots exactly:
    u_k = (v_{k+1} - v_k) / h (the trapezoid's mean of u_k and u_{k+1}); with it the hand's
    positions follow q_{k+1} = q_k + h (v_k + v_{k+1}) / 2, the trapezoid's defect, exactly
    (a linear u between the knots would add h^2 (u_{k+1} - u_k) / 12 to each step)."""
    h = np.diff(times)[:, None]
    held = np.array(inputs, dtype=float)
    held[:-1] = (hand[1:, 3:6] - hand[:-1, 3:6]) / h
    return held


def grasp_forces_margin(model: BlockModel, face: int, s: float, hand, u) -> float:
    """The least of n_a, n_b, mu F_n -+ F_t (the FF domain) at a hand state and input [N]."""
    n_a, n_b, F_t, F_n = grasp_forces(model, face, s, hand, u, math)
    mu = model.params.block.mu
    return float(min(n_a, n_b, mu * F_n - F_t, mu * F_n + F_t))


def hand_tvlqr(times, Q=HAND_Q, R=HAND_R, Qf=None) -> np.ndarray:
    """Discrete TVLQR of the hand's double integrator along knot times (N x 3 x 6)."""
    N = len(times)
    S = np.asarray(Qf if Qf is not None else 10 * Q, float)
    K = np.zeros((N, 3, 6))
    for k in range(N - 1, -1, -1):
        h = float(times[min(k + 1, N - 1)] - times[min(k, N - 2)])
        A = np.block([[np.eye(3), h * np.eye(3)], [np.zeros((3, 3)), np.eye(3)]])
        B = np.vstack([0.5 * h * h * np.eye(3), h * np.eye(3)])
        K[k] = np.linalg.solve(R * h + B.T @ S @ B, B.T @ S @ A)
        S = Q * h + A.T @ S @ (A - B @ K[k])
    return K


def project_grasp(model: BlockModel, face: str, x, u_des, u_ref) -> np.ndarray:
    """P_i in a dynamic grasp: saturate the hand's accelerations, then if a contact force would
    leave the domain (a normal force below zero or the force outside the cone) pull the command
    back along the segment to the feasible nominal u_ref."""
    u = np.array(u_des, dtype=float)
    u[:2] = np.clip(u[:2], -ACCEL_LIMIT, ACCEL_LIMIT)
    u[2] = float(np.clip(u[2], -THETADDOT_LIMIT, THETADDOT_LIMIT))
    mode = parse_mode(face)

    def feasible(v):
        try:
            sol = model.solve(mode, x, v)
        except BlockError:
            return False
        return all(w >= 0 for w in model.force_witnesses(mode, sol).values())

    if feasible(u) or not feasible(u_ref):
        return u
    lo, hi = 0.0, 1.0
    for _ in range(20):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if feasible(u_ref + mid * (u - u_ref)) else (lo, mid)
    return u_ref + lo * (u - u_ref)


# ---- rolling primitives ---------------------------------------------------------------------
def _roll_segment(model, primitive, corner, w_c, x_roll_start, x_roll_goal, duration, modes,
                  tilt_margin, free_start=False):  # fmt: skip
    l3 = model.params.arm.link_lengths[2]
    plan = plan_rolling(model, x_roll_start, x_roll_goal, corner=corner, w_c=w_c,
                        duration=duration, knots=int(round(duration / 0.025)) + 1,
                        force_min=ROLL_FORCE_MIN, tilt_margin=tilt_margin, accel_limit=ROLL_ACCEL,
                        thetaddot_limit=ROLL_THETADDOT_M, theta_m_limit=ROLL_THETA_M,
                        thetadot_m_limit=ROLL_THETADOT_M, hand_speed_limit=ROLL_HAND_SPEED,
                        free_start=free_start, hand_box=ROLL_HAND_BOX,
                        wrist_reach=(l3, ROLL_WRIST_REACH),
                        normal_min=ROLL_NORMAL_MIN * model.mass * model.g)  # fmt: skip
    states = np.array([full_state(model, corner, w_c, xr) for xr in plan.states])
    inputs = np.array([rolling_hand_input(model, corner, w_c, xr, ur)
                       for xr, ur in zip(plan.states, plan.inputs, strict=True)])  # fmt: skip
    gains = tvlqr_gains(model, plan)
    ok = plan.success and plan.defect < 1e-5
    s_c = math.sin(math.atan2(1.0, model.params.block.mu))
    info = {"defect": plan.defect, "solver": plan.solver,
            "min_normal_force": float(np.min(plan.inputs[:, :2].sum(1)) * s_c),
            "min_edge_force": float(np.min(plan.inputs[:, :2])),
            "max_abs_theta_m": float(np.max(np.abs(plan.states[:, 3]))),
            "max_abs_thetadot_m": float(np.max(np.abs(plan.states[:, 7]))),
            "max_abs_thetaddot_m": float(np.max(np.abs(plan.inputs[:, 2])))}  # fmt: skip
    return Segment(primitive, modes, 0.0, plan.times, states, inputs, gains, (corner, w_c, plan),
                   ok, info)  # fmt: skip


def _spin_up_segment(model, face, x, x_lift, u_lift):
    """The dynamic grasp (face fixed) from x to the roll-up's lift x_lift, ending at its first
    input u_lift: the plate tilted and turning with the block, so the block keeps turning about
    the corner when the plate decelerates (module doc). Of SPIN_UP_DURATIONS, the one keeping a
    force margin >= 0 (knots before the lift) with the least peak hand acceleration (the arm's
    torques)."""
    k = parse_mode(face).index
    s = float(model.corner_terms("plate", k, x)[0][0])
    best = None
    for duration in SPIN_UP_DURATIONS:
        gp = plan_grasp(model, x, x_lift, u_lift, face=k, duration=duration,
                        knots=int(round(duration / SPIN_UP_KNOT_STEP)) + 1)  # fmt: skip
        margin = min(grasp_forces_margin(model, k, s, h, u)
                     for h, u in zip(gp.hand[:-1], gp.inputs[:-1], strict=True))  # fmt: skip
        peak = float(np.max(np.abs(gp.inputs[:, :2])))
        key = (gp.success and margin >= 0, -peak)
        if best is None or key > best[2]:
            best = (gp, margin, key)
    gp, margin, _ = best
    states = np.array([model.place(face, h[:3], h[3:], s=s) for h in gp.hand])
    # The collocation's inputs, linear between knots (not held): they end on the lift's input,
    # which the held ones would average away over the last knot interval (a jump of ~20
    # rad/s^2 into the roll-up); the hand is then ~h^2 du / 12 off the knots per interval.
    return Segment("grasp", (face,), 0.0, gp.times, states, gp.inputs, hand_tvlqr(gp.times),
                   success=gp.success,
                   info={"force_margin": margin, "spin_up": True,
                         "max_abs_thetadot_m": float(np.max(np.abs(gp.hand[:, 5]))),
                         "max_abs_thetaddot": float(np.max(np.abs(gp.inputs[:, 2]))),
                         "max_abs_hand_accel": float(np.max(np.abs(gp.inputs[:, :2])))},
                   hold=False)  # fmt: skip


def _balance_roll_state(model, corner, corner_T, theta_m=0.0):
    """x_roll balanced on `corner` at the T point corner_T, the plate level, at rest."""
    r = -model.corner_offsets[corner]
    ell, theta_l = float(np.hypot(*r)), float(math.atan2(r[1], r[0]))
    return np.array([corner_T[0], corner_T[1] + ell, math.pi / 2 - theta_l, theta_m, 0, 0, 0, 0])


def _flat_roll_state(model, corner, corner_T, tilt, rate):
    """x_roll on `corner` at corner_T with the tilt (0: face `corner` flat, pi/2: face
    `corner - 1` flat) turning at `rate`, the plate level and at rest (the corner fixed)."""
    r = -model.corner_offsets[corner]
    ell, theta_l = float(np.hypot(*r)), float(math.atan2(r[1], r[0]))
    theta_o = tilt - corner * math.pi / 2
    psi = theta_o + theta_l
    p = np.asarray(corner_T) + ell * np.array([math.cos(psi), math.sin(psi)])
    v = rate * ell * np.array([-math.sin(psi), math.cos(psi)])
    return np.array([p[0], p[1], theta_o, 0.0, v[0], v[1], rate, 0.0])


def plan_block_to_ledge(model: BlockModel | None = None, which: str = "cheapest", *,
                        progress=None, max_attempts: int = 3) -> BlockPlan:  # fmt: skip
    """Plan the whole task (module doc) for `which` sequence: "cheapest": the supported
    sequences in cost order until one plans successfully (at most `max_attempts`, the failed
    ones listed in `candidates`); "thesis": the thesis's."""
    start = time.perf_counter()
    model = model or BlockModel()
    say = progress or (lambda line: None)
    tried, plan = [], None
    for rank, seq in candidate_sequences(model, which):
        say(f"plan: sequence #{rank} ({' -> '.join(seq.fig23_names())})")
        plan = plan_sequence(model, seq, which, rank, progress=say)
        if plan.success or len(tried) + 1 >= max_attempts:
            plan.candidates = tried
            plan.plan_time_s = time.perf_counter() - start
            return plan
        failed = [sg.primitive for sg in plan.segments if not sg.success]
        tried.append({"rank": rank, "modes": list(seq.modes), "cost": float(seq.cost),
                      "failed": failed})  # fmt: skip
    if plan is None:
        raise BlockError(f"sequence: no {which} sequence with supported primitives")
    # None planned: the last one tried, incomplete (its failed primitive says why).
    plan.candidates = tried[:-1]
    plan.plan_time_s = time.perf_counter() - start
    return plan


def plan_sequence(model: BlockModel, seq: ModeSequence, which: str = "cheapest",
                  rank: int | None = None, *, progress=None) -> BlockPlan:  # fmt: skip
    """Plan one sequence's primitives (module doc)."""
    start = time.perf_counter()
    say = progress or (lambda line: None)
    prims, reason = supported_primitives(seq)
    if prims is None:
        raise BlockError(f"sequence: {' -> '.join(seq.modes)} not supported: {reason}")
    w = model.params.block.width
    x = model.place(seq.modes[0], model.params.home_hand_pose(), s=-w / 2)
    x_start = x.copy()
    segments, t, i = [], 0.0, 0
    modes = list(seq.modes)
    face = modes[0]
    while i < len(prims):
        p = prims[i]
        if p == "roll_up":
            corner = parse_mode(modes[1]).index
            after = modes[2]
            w_c = float(model.corner_terms("plate", corner, x)[0][0])
            corner_T = x[3:5] + _rot(x[5]) @ model.corner_offsets[corner]
            tilt0 = 0.0 if parse_mode(face).index == corner else math.pi / 2
            xr0 = roll_coordinates(x)
            xb = _balance_roll_state(model, corner, corner_T)
            # With the plate level a cone force at the corner turns the block the other way
            # until it is tilted arctan(1/mu) - theta_l (module doc): the lift starts from a
            # spun-up grasp (free start: tilt 0, tilt rate 0, the plate tilted and turning).
            up = _roll_segment(model, "roll_up", corner, w_c, xr0, xb, ROLL_UP_TIME,
                               (modes[1],), 0.02, free_start=True)  # fmt: skip
            spin = _spin_up_segment(model, face, x, up.states[0], up.inputs[0])
            spin.start_time = t
            t += spin.duration
            segments.append(spin)
            say(f"plan: spin-up grasp {'ok' if spin.success else 'FAILED'}")
            tilt1 = math.pi / 2 - tilt0
            rate = CATCH_RATE if tilt1 > tilt0 else -CATCH_RATE
            xc = _flat_roll_state(model, corner, corner_T, tilt1, rate)
            over = _roll_segment(model, "roll_over", corner, w_c, xb, xc, ROLL_OVER_TIME,
                                 (modes[1], after), 0.0)  # fmt: skip
            for seg in (up, over):
                seg.start_time = t
                t += seg.duration
                segments.append(seg)
                say(f"plan: {seg.primitive} {'ok' if seg.success else 'FAILED'}")
            x = model.impact_reset(parse_mode(after), over.states[-1])
            face = after
            modes = modes[2:]
            i += 2
        elif p == "slide":
            # The sliding regrasp (`control.block_slide`): collocation in the sliding mode,
            # ending stuck (FF) `SLIDE_DISTANCE` on; TVLQR in its coordinates.
            sp = plan_regrasp(model, x, modes[1])
            st = parse_mode(modes[1]).state
            states = np.array([slide_state(model, sp.face, st, z) for z in sp.states])
            seg = Segment("slide", (modes[1], face), t, sp.times, states, sp.inputs,
                          slide_tvlqr(model, sp), success=sp.success and sp.defect < 1e-6,
                          info={"defect": sp.defect, "force_margin": sp.force_margin,
                                "mu_low": sp.mu_range[0], "mu_high": sp.mu_range[1],
                                "solver": sp.solver})  # fmt: skip
            segments.append(seg)
            t += seg.duration
            say(f"plan: slide {'ok' if seg.success else 'FAILED'} ({seg.duration:.3f} s)")
            if not seg.success:
                break
            x = slide_state(model, sp.face, "F", sp.states[-1])
            modes = modes[2:]
            i += 1
        elif p == "grasp":
            landing = modes[2]
            k = parse_mode(face).index
            # Where the block sits, to 1 nm: the throw's SLSQP is local and its path sensitive
            # to the last bits of the start, so the plan is made reproducible.
            s = round(float(model.corner_terms("plate", k, x)[0][0]), 9)
            # The throws from THROW_GUESSES in turn (SLSQP is local), each with the grasp to
            # its release, until the arm can execute one (`_grasp_to_release`).
            throw, found = None, None
            for pose, vel, T in THROW_GUESSES.get(k, THROW_GUESSES[0]):
                x0 = model.place(face, pose, vel, s=s)
                throw = plan_throw(model, face, landing, x0, flight_time=T,
                                   roll_direction=_roll_direction(modes),
                                   contact_location=s, arm_budget=ARM_BUDGET,
                                   release_drop=RELEASE_DROP)  # fmt: skip
                if not throw.success:
                    continue
                found = (throw, *_grasp_to_release(model, k, s, x, throw, say))
                if found[-1]:
                    break
            if found is None:
                say("plan: throw FAILED")
                segments.append(Segment("flight", (FLIGHT,), t, np.zeros(1), x[None],
                                        np.zeros((1, 3)), success=False,
                                        info={"why": "no throw found"}))  # fmt: skip
                break
            throw, gp, held, margin, arm, ok = found
            x_rel, u_rel = throw.release.x, throw.release.u
            states = np.array([model.place(face, h[:3], h[3:], s=s) for h in gp.hand])
            grasp = Segment("grasp", (face,), t, gp.times, states, held,
                            hand_tvlqr(gp.times), success=ok,
                            info={"force_margin": margin,
                                  "max_abs_thetaddot": float(np.max(np.abs(held[:, 2]))),
                                  "arm_torque_use": arm.torque_use,
                                  "arm_velocity_use": arm.velocity_use,
                                  "ledge_clearance": arm.min_clearance,
                                  **{f"arm_max_torque_{j}": v for j, v in
                                     enumerate(arm.summary()["arm_max_torque"])},
                                  **{f"arm_max_speed_{j}": v for j, v in
                                     enumerate(arm.summary()["arm_max_speed"])},
                                  "max_abs_hand_accel": float(np.max(np.abs(held[:, :2])))},
                            hold=True)  # fmt: skip
            t += grasp.duration
            segments.append(grasp)
            say(f"plan: grasp {'ok' if grasp.success else 'FAILED'} ({grasp.duration:.3f} s)")
            T = throw.flight_time
            ft = np.linspace(0, T, 21)
            fl = np.array([ballistic(model, x_rel, tt) for tt in ft])
            flight = Segment("flight", (FLIGHT,), t, ft, fl, np.tile(u_rel, (21, 1)),
                             success=throw.success,
                             info={"flight_time": T, "hand_distance": throw.hand_distance,
                                   "clears_ledge": throw.clears_ledge})  # fmt: skip
            segments.append(flight)
            t += T
            say(f"plan: throw ok ({T:.3f} s flight)")
            x = throw.landing.x_plus
            i += 2
        elif p == "landing":
            records = run_modes(model, modes[2] if len(modes) > 2 else GOAL_MODE, x, t_final=3.0)
            ok = records[-1].mode == GOAL_MODE
            rt = np.array([r.time for r in records])
            land = Segment("landing", tuple(r.mode for r in records), t, rt,
                           np.array([r.state for r in records]), np.zeros((len(records), 3)),
                           success=ok, info={"final_mode": records[-1].mode})  # fmt: skip
            segments.append(land)
            i += 1
    return BlockPlan(seq, which, segments, x_start, time.perf_counter() - start, [],
                     list(segments[-1].modes), rank)  # fmt: skip


def _grasp_to_release(model, k, s, x, throw, say):
    """(GraspPlan, held inputs, force margin, ArmMotion, ok): the dynamic grasp on face k (the
    block at s) from x to the throw's release. The grasp ends pressing the plate into the
    block (RELEASE_PUSH along the normal), so every force keeps a margin up to the release;
    there the hand's input jumps to the free fall u_rel less a drop (the experiment's
    AWAY_ACCEL): the forces go negative at once and the block leaves at the planned release
    state. The first of GRASP_DURATIONS whose held inputs keep the face fixed and RD-6's arm
    (IK, joint speeds, torques with the block's reaction) inside ARM_BUDGET at every knot,
    clear of the ledge, is taken (else the last tried, ok False)."""
    x_rel, u_rel = throw.release.x, throw.release.u
    th = x_rel[2]
    u_push = u_rel + RELEASE_PUSH * np.array([-math.sin(th), math.cos(th), 0.0])
    limits = arm_trajectory_constraints(model, ARM_BUDGET, face=k, s=s)
    # From a moving plate the held inputs keep GRASP_HELD_MARGIN too (from rest: unchanged).
    moving = bool(np.any(np.abs(x[6:9]) > 1e-9))
    held_margin = GRASP_HELD_MARGIN * model.mass * model.g if moving else None
    for duration in GRASP_DURATIONS:
        gp = plan_grasp(model, x, x_rel, u_push, face=k, duration=duration,
                        knots=int(round(duration / GRASP_KNOT_STEP)) + 1,
                        trajectory_constraints=limits, held_force_margin=held_margin,
                        optimality_tolerance=GRASP_OPTIMALITY)  # fmt: skip
        held = hand_hold_inputs(gp.times, gp.hand, gp.inputs)
        margin = min(min(grasp_forces_margin(model, k, s, h, u)
                         for h, u in zip(gp.hand[:-1], held[:-1], strict=True)),
                     gp.min_force_margin)  # fmt: skip
        arm = arm_motion(model, gp.hand, held, face=k, s=s)
        ok = gp.success and margin >= 0.0 and arm.within(ARM_BUDGET)
        say(f"plan: grasp {duration:.2f} s {'ok' if ok else 'FAILED'} (torque use "
            f"{arm.torque_use:.2f}, speed use {arm.velocity_use:.2f})")  # fmt: skip
        if ok:
            break
    return gp, held, margin, arm, ok


def _roll_direction(modes) -> float:
    """+1 if the block rolls onto face k - 1 after landing on ledge corner k, else -1 (from the
    ledge mode after the landing, as `block_transitions.plan_sequence` reads it)."""
    i = list(modes).index(FLIGHT)
    if i + 2 >= len(modes):
        return 1.0
    landing = parse_mode(modes[i + 1])
    others = set(parse_mode(modes[i + 2]).corners) - {landing.index}
    return -1.0 if (landing.index + 1) % 4 in others else 1.0


def _rot(t):
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, -s], [s, c]])


__all__ = [
    "RELEASE_DROP",
    "SEQUENCES",
    "BlockPlan",
    "Segment",
    "candidate_sequences",
    "grasp_forces_margin",
    "hand_hold_inputs",
    "hand_tvlqr",
    "plan_block_to_ledge",
    "plan_sequence",
    "project_grasp",
    "roll_coordinates",
    "rolling_hand_input",
    "supported_primitives",
]
