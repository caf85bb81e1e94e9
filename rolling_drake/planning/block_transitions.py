"""Transition-state planning for the block (thesis Ch. 2.4.3, RD-8 item 3): states and inputs
on the guards of a mode sequence, found by optimization, and a hybrid executor that follows the
state-determined modes (a landing) through their guards and resets.

`find_transition_state(model, edge, x0, u0)` solves (SLSQP)
    min |(x, u) - (x0, u0)|^2_scaled   s.t.  phi_i(x) = 0, A_i(x) x' = 0   (the source mode)
                                             G(x, u) = 0                    (the edge's guard)
                                             the source's other domain conditions >= 0
                                             the target's domain >= 0 after the reset
(a release into flight needs every contact force zero; an impact needs the landing corner to
approach at >= `approach_speed` and the plastic impulse to fit the target's cone).

`plan_throw(model, launch, landing)` finds the release state in `launch` (an FF mode: the hand
accelerating with the block in free fall, every contact force zero) and the flight time T so
the ballistic flight lands `landing`'s corner on the ledge (a transition state on the ledge
touchdown guard), with the hand in the arm's reach and under speed limits.

`plan_sequence(model, sequence, x_start)` chains them for a sequence with one throw (the plate
transitions, the throw, the simulated landing); `cheapest_feasible_sequence` plans sequences in
cost order until one is feasible.

`run_modes(model, mode, x, u_fn, t_final)` integrates a mode's dynamics (scipy solve_ivp) with
one event per guard witness and applies the guards' conditions and resets (impact modes chosen
at once), until a terminal mode, a mode at rest, or t_final.
"""

from __future__ import annotations

import dataclasses as dc
import math
from collections.abc import Callable

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import minimize

from rolling_drake.hybrid.block import FLIGHT, BlockError, BlockModel, parse_mode
from rolling_drake.planning.block_arm_limits import ArmBudget, release_arm_margins
from rolling_drake.planning.block_grasp import GraspPlan, plan_grasp
from rolling_drake.planning.mode_sequence import (
    GOAL_MODE,
    MapEdge,
    ModeSequence,
    enumerate_mode_sequences,
)

SCALE = np.array([0.05, 0.05, 0.5, 0.05, 0.05, 0.5, 0.5, 0.5, 5.0, 0.5, 0.5, 5.0, 5.0, 5.0, 50.0])


@dc.dataclass(frozen=True)
class TransitionState:
    """A state-control pair on an edge's guard.

    Attributes:
        edge: the transition.
        x, u: the state and input on the guard (before the reset).
        x_plus: the state after the reset (x for a smooth transition).
        witness: the guard's witness at (x, u) (0 on the guard).
        residual: max |phi_i|, |A_i q'| of the source mode at x.
        margin: the smallest of the source's other domain conditions (>= 0 inside).
        target_fits: the target's domain holds after the reset.
    """

    edge: MapEdge
    x: np.ndarray
    u: np.ndarray
    x_plus: np.ndarray
    witness: float
    residual: float
    margin: float
    target_fits: bool

    @property
    def success(self) -> bool:
        return (
            abs(self.witness) <= 1e-6
            and self.residual <= 1e-6
            and self.margin >= -1e-6
            and self.target_fits
        )


def _constraints_for(model: BlockModel, edge: MapEdge, approach_speed: float, force_margin=0.0):
    source, target = parse_mode(edge.source), parse_mode(edge.target)

    def split(z):
        return z[:12], z[12:]

    eq = [lambda z: model.constraint_residual(source, split(z)[0])]
    if target.surface is None and source.surface is not None:
        # A release: every contact force vanishes (the hand moves as the block falls freely).
        eq.append(
            lambda z: np.array(
                list(model.force_witnesses(source, model.solve(source, *split(z))).values())
            )
        )
    else:
        eq.append(lambda z: np.array([model.witnesses(source, *split(z))[edge.guard]]))

    def others(z):
        # The source's other domain conditions: states >= 0, forces >= force_margin (robust).
        x, u = split(z)
        states = model.state_witnesses(source, x)
        vals = [v for n, v in states.items() if n != edge.guard]
        if source.surface is not None and target.surface is not None:
            forces = model.force_witnesses(source, model.solve(source, x, u))
            vals += [v - force_margin for n, v in forces.items() if n != edge.guard]
        return np.array(vals)

    ineq = [others]
    if edge.transition == "impact":
        new = int(edge.guard[-1])
        surface = target.surface

        capture = model.params.capture_speed
        if target.feature == "face" and target.state == "F" and capture > 0:
            # A catch: the landing corner approaches at most at the capture speed.
            def catch_ok(z):
                x = split(z)[0]
                v = -model.corner_terms(surface, new, x)[1][1]
                return np.array(
                    [v - 0.2 * capture, capture - v, model.edge_margin(surface, new, x)]
                )

            ineq.append(catch_ok)
            return eq, ineq

        def impact_ok(z):
            x = split(z)[0]
            sol = model.impact(target, x)
            vals = list(model.force_witnesses(target, sol).values())
            rho_dot = model.corner_terms(surface, new, x)[1]
            vals.append(-rho_dot[1] - approach_speed)
            vals.append(model.edge_margin(surface, new, x))
            if target.state != "F":
                x_plus = model.impact_reset(target, x)
                slip = model.corner_terms(surface, target.corners[0], x_plus)[1][0]
                vals.append(-target.slide_sign * slip)
            return np.array(vals)

        ineq.append(impact_ok)
    elif target.surface is not None:
        ineq.append(
            lambda z: np.array(
                list(model.force_witnesses(target, model.solve(target, *split(z))).values())
            )
        )
    return eq, ineq


def _evaluate(model, edge, x, u) -> TransitionState:
    source, target = parse_mode(edge.source), parse_mode(edge.target)
    w = model.witnesses(source, x, u)
    release = target.surface is None and source.surface is not None
    if release:
        forces = model.force_witnesses(source, model.solve(source, x, u))
        witness = max(abs(v) for v in forces.values())
        margin_names = list(model.state_witnesses(source, x))
    else:
        witness = w[edge.guard]
        margin_names = [n for n in w if n != edge.guard]
    margin = min((w[n] for n in margin_names), default=0.0)
    residual = float(np.max(np.abs(model.constraint_residual(source, x)), initial=0.0))
    if edge.transition == "impact":
        x_plus = model.impact_reset(target, x)
        fits = model.impact_fits(target, x, tol=1e-7)
    else:
        x_plus = x.copy()
        fits = True if target.surface is None else model.fits(target, x, u, tol=1e-7)
    return TransitionState(edge, x, u, x_plus, float(witness), residual, float(margin), fits)


def find_transition_state(
    model: BlockModel,
    edge: MapEdge,
    x0,
    u0=(0.0, 0.0, 0.0),
    *,
    approach_speed: float = 0.05,
    force_margin: float | None = None,
    max_iterations: int = 300,
) -> TransitionState:
    """A state-control pair on `edge`'s guard near (x0, u0) (module doc): the source's other
    force conditions keep at least `force_margin` (default 0.1 m g [N]) so the transition is
    not taken at a vanishing contact force. The result's `success` says whether every condition
    holds to 1e-6 (m, m/s, N)."""
    x0, u0 = model.check_state(x0, "x0"), model.check_input(u0, "u0")
    if not isinstance(edge, MapEdge):
        raise BlockError(f"edge: expected a MapEdge, got {edge!r}")
    if force_margin is None:
        force_margin = 0.1 * model.mass * model.g
    eq, ineq = _constraints_for(model, edge, approach_speed, force_margin)
    z0 = np.concatenate([x0, u0])
    cons = [{"type": "eq", "fun": f} for f in eq] + [{"type": "ineq", "fun": f} for f in ineq]
    result = minimize(
        lambda z: float(np.sum(((z - z0) / SCALE) ** 2)),
        z0,
        jac=lambda z: 2 * (z - z0) / SCALE**2,
        constraints=cons,
        method="SLSQP",
        options={"maxiter": max_iterations, "ftol": 1e-12},
    )
    return _evaluate(model, edge, result.x[:12], result.x[12:])


def ballistic(model: BlockModel, x, t: float) -> np.ndarray:
    """The block's free flight for t seconds from x. The hand's motion after a release is not
    planned here: it is taken as stopped at its release pose (a plate that has moved out of
    the block's way; it no longer acts on the block)."""
    x = np.array(x, dtype=float)
    out = x.copy()
    out[6:9] = 0.0
    g = np.array([0.0, -model.g, 0.0])
    out[3:6] = x[3:6] + t * x[9:12] + 0.5 * g * t * t
    out[9:12] = x[9:12] + g * t
    return out


@dc.dataclass(frozen=True)
class ThrowPlan:
    """A throw: the release state-input in the launch mode, the flight time and the landing
    state on the ledge touchdown guard, with the checks of `plan_throw`."""

    release: TransitionState
    flight_time: float
    landing: TransitionState
    hand_distance: float
    clears_ledge: bool
    limit_margin: float  # the smallest margin of the hand's limits at the release (>= 0)

    @property
    def success(self) -> bool:
        return (
            self.release.success
            and self.landing.success
            and self.clears_ledge
            and self.limit_margin >= 0.0
        )


def release_guard(mode) -> str:
    """The guard through which a plate mode releases the block into flight."""
    mode = parse_mode(mode) if isinstance(mode, str) else mode
    if mode.feature == "face":
        return f"corner_lifts_c{mode.index}"
    return "cone_left_edge" if mode.state == "F" else "contact_lost"


def plan_throw(
    model: BlockModel,
    launch: str,
    landing: str,
    x0,
    *,
    roll_direction: float = 1.0,
    flight_time: float = 0.4,
    hand_speed_limit: float = 2.5,
    hand_rate_limit: float = 6.0,
    reach_margin: float = 0.05,
    ledge_margin: float = 0.03,
    approach_speed: float = 0.05,
    min_roll_rate: float = 0.5,
    plate_angle_limit: float = 1.0,
    contact_location: float | None = None,
    arm_budget: ArmBudget | None = None,
    release_drop: tuple | None = None,
) -> ThrowPlan:
    """Release from the plate mode `launch` (e.g. "plate.face3.F") and land `landing`'s corner
    k (e.g. "ledge.corner3.F") on the ledge (module doc), starting from the nominal release
    state x0. The landing impact must fit the landing mode (sticking in the cone, or sliding
    its way) with the block turning at >= min_roll_rate [rad/s] in `roll_direction` (+1:
    counter-clockwise, onto face k - 1; -1: clockwise, onto face k), with room on the ledge for
    that face; cost: the launch and landing velocities. The hand: within the arm's reach less
    `reach_margin` [m], speed <= hand_speed_limit [m/s], |theta_m'| <= hand_rate_limit [rad/s],
    |theta_m| <= plate_angle_limit [rad]. `contact_location` [m], if given, fixes where the
    launch mode's first corner sits on the plate at the release. With `arm_budget`, RD-6's arm
    bounds the release instead of the hand point's reach: the wrist inside the workspace (the
    elbow bent by at least the budget's elbow_margin), the joint speeds J^-1 (theta_m', x_m',
    y_m') and the inverse-dynamics torques of the release's input (the block's force zero)
    within the budget's shares of the limits (`block_arm_limits.release_arm_margins`; with
    release_drop = (a, T) also after the hand's drop away from the block)."""
    launch_mode, landing_mode = parse_mode(launch), parse_mode(landing)
    if launch_mode.surface != "plate":
        raise BlockError(f"launch: must be a plate mode, got {launch!r}")
    if landing_mode.feature != "corner" or landing_mode.surface != "ledge":
        raise BlockError(f"landing: must be a ledge corner mode, got {landing!r}")
    if roll_direction not in (1.0, -1.0):
        raise BlockError(f"roll_direction: must be +1 or -1, got {roll_direction!r}")
    x0 = model.check_state(x0, "x0")
    corner = landing_mode.index
    block = model.params.block
    face = corner - 1 if roll_direction > 0 else corner
    face_length = block.width if face % 2 == 0 else block.height
    L = model.params.arm.link_lengths
    reach = L[0] + L[1] + L[2] - reach_margin
    release_edge = MapEdge(launch, FLIGHT, release_guard(launch_mode), "controlled", "smooth",
                           -launch_mode.constraints, 0)  # fmt: skip
    landing_edge = MapEdge(FLIGHT, landing, f"ledge_touchdown_c{corner}", "state_determined",
                           "impact", landing_mode.constraints, 1)  # fmt: skip
    release_eq, release_ineq = _constraints_for(model, release_edge, approach_speed)
    _, landing_impact = _constraints_for(model, landing_edge, approach_speed)

    def land(z):
        return ballistic(model, z[:12], z[15])

    def landing_ineq(z):
        x = land(z)
        sol = model.impact(landing_mode, x)
        # The impact fits the landing mode (approach, impulse, slip); the other corners are
        # above the ledge; the block turns the planned way after it.
        vals = [*landing_impact[-1](np.concatenate([x, np.zeros(3)]))]
        vals.append(roll_direction * sol.qdd_o[2] - min_roll_rate)
        # On the ledge, with room for the face it rolls onto (left of the corner if it turns
        # counter-clockwise, right if clockwise).
        t = model.corner_terms("ledge", corner, x)[0][0]
        left, right = (face_length, 0.0) if roll_direction > 0 else (0.0, face_length)
        vals.append(model.ledge_length - t - right - ledge_margin)
        vals.append(t - left - ledge_margin)
        vals += [model.gap("ledge", c, x) for c in range(4) if c != corner]
        return np.array(vals)

    if arm_budget is not None:
        arm_budget.validate()

    def limits(z):
        x = z[:12]
        hand = np.array([
            hand_speed_limit - math.hypot(x[6], x[7]),
            hand_rate_limit - abs(x[8]),
            plate_angle_limit - abs(x[2]),
            z[15] - 0.05,
        ])  # fmt: skip
        if arm_budget is None:
            return np.concatenate([[reach - math.hypot(x[0], x[1])], hand])
        margins = release_arm_margins(model, x, z[12:15], arm_budget, release_drop)
        return np.concatenate([margins, hand])

    cons = [{"type": "eq", "fun": (lambda z, f=f: f(z[:15]))} for f in release_eq]
    if contact_location is not None:
        # The block released from where it sits on the plate (the grasp does not move it).
        first = launch_mode.corners[0]
        cons.append({"type": "eq", "fun": lambda z: np.array(
            [model.corner_terms("plate", first, z[:12])[0][0] - contact_location])})  # fmt: skip
    cons.append({"type": "eq", "fun": lambda z: np.array([model.gap("ledge", corner, land(z))])})
    cons += [{"type": "ineq", "fun": (lambda z, f=f: f(z[:15]))} for f in release_ineq]
    # The solver meets inequalities to ~1e-5: ask for 1e-4 more so the limits themselves hold.
    cons += [
        {"type": "ineq", "fun": landing_ineq},
        {"type": "ineq", "fun": lambda z: limits(z) - 1e-4},
    ]
    u_free = np.array([0.0, -model.g, 0.0])  # a first guess: the hand falls with the block
    scale = np.concatenate([SCALE, [0.1]])
    plan = None
    # SLSQP is local: start from the given flight time, then from longer ones.
    for t0 in (flight_time, 1.5 * flight_time, 2.0 * flight_time):
        z0 = np.concatenate([x0, u_free, [t0]])

        def cost(z, z0=z0):
            # A gentle throw: small launch and landing velocities, close to the nominal.
            v_land = land(z)[9:12]
            return float(np.sum((z[9:12] ** 2 + v_land**2) / np.array([1.0, 1.0, 100.0])) +
                         1e-2 * np.sum(((z - z0) / scale) ** 2))  # fmt: skip

        result = minimize(cost, z0, constraints=cons, method="SLSQP",
                          options={"maxiter": 500, "ftol": 1e-12})  # fmt: skip
        z = result.x
        release = _evaluate(model, release_edge, z[:12], z[12:15])
        landing_state = _evaluate(model, landing_edge, land(z), np.zeros(3))
        clear = clears_ledge(model, z[:12], float(z[15]))
        distance, margin = float(math.hypot(z[0], z[1])), float(np.min(limits(z)))
        plan = ThrowPlan(release, float(z[15]), landing_state, distance, clear, margin)
        if plan.success:
            break
    return plan


def clears_ledge(model: BlockModel, x_release, flight_time: float, samples: int = 200) -> bool:
    """Whether no corner enters the ledge box during the flight before the landing (sampled)."""
    ledge = model.params.ledge
    for t in np.linspace(0.0, flight_time, samples, endpoint=False)[1:]:
        x = ballistic(model, x_release, t)
        R = np.array([[math.cos(x[5]), -math.sin(x[5])], [math.sin(x[5]), math.cos(x[5])]])
        for r in model.corner_offsets:
            p = x[3:5] + R @ r
            if ledge.x_min < p[0] < ledge.x_max and ledge.bottom < p[1] < ledge.top - 1e-6:
                return False
    return True


@dc.dataclass(frozen=True)
class ModeRecord:
    """One segment of a hybrid run: the mode and when it was entered, by which guard."""

    mode: str
    time: float
    guard: str
    state: np.ndarray


def run_modes(
    model: BlockModel,
    mode: str,
    x,
    u_fn: Callable | None = None,
    *,
    t_final: float = 2.0,
    rest_speed: float = 1e-4,
    max_transitions: int = 50,
) -> list[ModeRecord]:
    """Integrate from `mode` at x through guards and resets (module doc) with the hand input
    u_fn(t, x) (zero by default). Ends at t_final, a terminal mode, or a fixed contact mode on
    the ledge with the block at rest (|q_o'| <= rest_speed)."""
    tm = model.transition_map()
    u_fn = u_fn or (lambda t, x: np.zeros(3))
    x = model.check_state(x)
    records = [ModeRecord(mode, 0.0, "start", x.copy())]
    t = 0.0
    for _ in range(max_transitions):
        node = tm[mode]
        cm = parse_mode(mode)
        if node.terminal:
            return records
        if cm.surface == "ledge" and cm.state == "F" and np.max(np.abs(x[9:12])) <= rest_speed:
            return records
        if cm.surface == "ledge" and cm.feature == "face" and cm.state == "F":
            # At rest on a fixed face of a fixed surface (the impact stopped it): stays.
            return records
        names = list(dict.fromkeys(g.name for g in node.guards))

        def make_event(name, cm=cm):
            def event(time, y):
                return model.witnesses(cm, y, u_fn(time, y))[name]

            event.terminal, event.direction = True, -1
            return event

        events = [make_event(n) for n in names]
        sol = solve_ivp(
            lambda t, y, cm=cm: model.derivative(cm, y, u_fn(t, y)),
            (t, t_final),
            x,
            events=events,
            rtol=1e-10,
            atol=1e-12,
            max_step=0.01,
        )
        x, t = sol.y[:, -1].copy(), float(sol.t[-1])
        if sol.status != 1:
            return records
        fired = next(n for n, te in zip(names, sol.t_events, strict=True) if len(te))
        u = u_fn(t, x)
        guard = next(g for g in node.guards if g.name == fired and g.enabled(x, u))
        x = guard.reset(x, u)
        target = tm[guard.target]
        if target.instantaneous:
            guard2 = target.select_guard(x, u)
            x = guard2.reset(x, u)
            mode = guard2.target
            fired = f"{fired}/{guard2.name}"
        else:
            mode = guard.target
        if records[-1].time == t and records[-1].mode == mode:
            raise BlockError(f"run_modes: stuck at t = {t} in mode {mode} (repeated event)")
        records.append(ModeRecord(mode, t, fired, x.copy()))
    return records


def nominal_state(model: BlockModel, edge: MapEdge, x_prev) -> np.ndarray:
    """A nominal for `edge`'s transition state from the previous one: for a touchdown out of a
    corner mode, the block tilted onto the landing corner's face (rolling towards it at
    1 rad/s); for a slip stopping, the block 2 cm further along the surface; otherwise the
    previous state."""
    source = parse_mode(edge.source)
    if source.feature == "corner" and edge.guard.startswith("touchdown_c"):
        new = int(edge.guard[-1])
        s = float(model.corner_terms(source.surface, source.index, x_prev)[0][0])
        towards_previous_face = new == (source.index - 1) % 4
        tilt = math.pi / 2 - 0.05 if towards_previous_face else 0.05
        rate = 1.0 if towards_previous_face else -1.0
        return model.place(source, x_prev[0:3], x_prev[6:9], s=s, tilt=tilt, tilt_rate=rate)
    if source.state in ("L", "R") and edge.guard == "slip_stopped":
        # A regrasp: the block has slid 2 cm the mode's way along the plate.
        s = float(model.corner_terms(source.surface, source.corners[0], x_prev)[0][0])
        return model.place(source, x_prev[0:3], x_prev[6:9], s=s - 0.02 * source.slide_sign)
    return np.array(x_prev, dtype=float)


def plan_transition_states(model: BlockModel, edges, x_start) -> list[TransitionState]:
    """Transition states along a chain of edges, each found from the nominal made from the
    previous one's state after its reset (`nominal_state`)."""
    out, x_prev, u_prev = [], model.check_state(x_start, "x_start"), np.zeros(3)
    for edge in edges:
        ts = find_transition_state(model, edge, nominal_state(model, edge, x_prev), u_prev)
        out.append(ts)
        x_prev, u_prev = ts.x_plus, ts.u
    return out


@dc.dataclass(frozen=True)
class SequencePlan:
    """The transition states of a mode sequence with one throw: the plate transitions before
    the launch, the throw (release and landing states) and the simulated landing.

    Attributes:
        grasp: for a launch from a fixed face, the dynamic-grasp plan from the last plate
            transition (or the start) to the release (`plan_grasp`).
        landing: the simulated landing's ModeRecords (its modes may differ from the
            sequence's predicted ledge modes: `landing_modes`).
        feasible: every transition state was found and the simulated landing comes to rest in
            the goal.
        reason: why not ("" if feasible).
    """

    sequence: ModeSequence
    transitions: tuple
    throw: ThrowPlan | None
    landing: tuple
    feasible: bool
    reason: str
    grasp: GraspPlan | None = None

    @property
    def landing_modes(self) -> tuple:
        return tuple(r.mode for r in self.landing)


def _relative_tilt(model: BlockModel, mode, x) -> float:
    mode = parse_mode(mode) if isinstance(mode, str) else mode
    theta_s = model.surface_state(mode.surface, x)[1]
    return float(math.remainder(x[5] - theta_s + mode.index * math.pi / 2, 2 * math.pi))


def plan_sequence(
    model: BlockModel,
    sequence: ModeSequence,
    x_start,
    *,
    throw_pose=(0.7, 0.5, 0.2),
    throw_velocity=(1.6, 1.0, 2.0),
) -> SequencePlan:
    """Transition states along `sequence` (one free flight from the plate to a ledge corner):
    the plate edges by `plan_transition_states`, the throw by `plan_throw` from a nominal
    release with the hand at `throw_pose` moving at `throw_velocity` (the block as after the
    last plate transition), from a fixed face the dynamic grasp joining them (`plan_grasp`),
    then the landing simulated by `run_modes`."""
    modes = sequence.modes
    if modes.count(FLIGHT) != 1:
        return SequencePlan(sequence, (), None, (), False, "needs exactly one free flight")
    i = modes.index(FLIGHT)
    if i == 0 or i + 1 >= len(modes) or not modes[i + 1].startswith("ledge.corner"):
        return SequencePlan(sequence, (), None, (), False,
                            "the flight must go from the plate to a ledge corner (a flat "
                            "landing on two corners at once is not planned)")  # fmt: skip
    transitions = plan_transition_states(model, sequence.edges[: i - 1], x_start)
    for ts in transitions:
        if not ts.success:
            why = f"no transition state for {ts.edge.source} -> {ts.edge.target}"
            return SequencePlan(sequence, tuple(transitions), None, (), False, why)
    x_prev = transitions[-1].x_plus if transitions else model.check_state(x_start, "x_start")
    launch, landing = parse_mode(modes[i - 1]), parse_mode(modes[i + 1])
    s_prev = float(model.corner_terms("plate", launch.corners[0], x_prev)[0][0])
    tilt = _relative_tilt(model, launch, x_prev) if launch.feature == "corner" else 0.0
    tilt = min(max(tilt, 0.05), math.pi / 2 - 0.05) if launch.feature == "corner" else 0.0
    x0 = model.place(launch, throw_pose, throw_velocity, s=s_prev, tilt=tilt)
    direction = 1.0
    if i + 2 < len(modes):
        others = set(parse_mode(modes[i + 2]).corners) - {landing.index}
        direction = -1.0 if (landing.index + 1) % 4 in others else 1.0
    grasped = launch.feature == "face" and launch.state == "F"
    throw = plan_throw(model, launch.name, landing.name, x0, roll_direction=direction,
                       contact_location=s_prev if grasped else None)  # fmt: skip
    if not throw.success:
        return SequencePlan(sequence, tuple(transitions), throw, (), False, "no throw found")
    grasp = None
    if grasped:
        grasp = plan_grasp(model, x_prev, throw.release.x, throw.release.u, face=launch.index)
        if not grasp.success:
            return SequencePlan(sequence, tuple(transitions), throw, (), False,
                                "no dynamic grasp to the release", grasp)  # fmt: skip
    records = tuple(run_modes(model, landing.name, throw.landing.x_plus, t_final=3.0))
    visited = tuple(r.mode for r in records)
    # The landing is state determined: it may slide or rock through other ledge modes than
    # the sequence predicted; it is feasible if it comes to rest in the goal.
    ok = visited[-1] == GOAL_MODE and np.max(np.abs(records[-1].state[9:12])) <= 1e-4
    reason = "" if ok else f"the landing went {' -> '.join(visited)}"
    return SequencePlan(sequence, tuple(transitions), throw, records, ok, reason, grasp)


def cheapest_feasible_sequence(model: BlockModel, x_start, *, attempts: int = 10, **kwargs):
    """Plan the sequences in cost order (`enumerate_mode_sequences` kwargs) until one is
    feasible; returns (the feasible SequencePlan or None, every plan tried)."""
    tried = []
    for seq in enumerate_mode_sequences(model, **kwargs):
        plan = plan_sequence(model, seq, x_start)
        tried.append(plan)
        if plan.feasible:
            return plan, tried
        if len(tried) >= attempts:
            break
    return None, tried


__all__ = [
    "ModeRecord",
    "SequencePlan",
    "cheapest_feasible_sequence",
    "plan_sequence",
    "release_guard",
    "ThrowPlan",
    "TransitionState",
    "ballistic",
    "clears_ledge",
    "find_transition_state",
    "nominal_state",
    "plan_throw",
    "plan_transition_states",
    "run_modes",
]
