"""Mode sequencing and transition states for the block-to-ledge task (RD-8 item 3)."""

import math

import numpy as np
import pytest

from rolling_drake.errors import OptionsError
from rolling_drake.hybrid.block import BlockError, BlockModel, parse_mode
from rolling_drake.planning.block_transitions import (
    find_transition_state,
    plan_sequence,
    plan_throw,
    plan_transition_states,
    run_modes,
)
from rolling_drake.planning.mode_sequence import (
    GOAL_MODE,
    START_MODE,
    SequenceWeights,
    cheapest_mode_sequences,
    is_thesis_sequence,
    mode_graph,
    rank_of,
)

MODEL = BlockModel()
GRAPH = mode_graph(MODEL)
WEIGHTS = SequenceWeights()


def _spin(a, b):
    d = (b - a) % 4.0
    return min(d, 4.0 - d)


def _brute_force_cheapest(max_modes):
    """Every path (DFS) from the start to the goal with at most max_modes modes: min cost."""
    best = math.inf

    def dfs(modes, cost, launch):
        nonlocal best
        if cost >= best:
            return
        node = modes[-1]
        if node == GOAL_MODE:
            best = cost
            return
        if len(modes) == max_modes:
            return
        for e in GRAPH[node]:
            c = cost + e.cost(WEIGHTS)
            new_launch = launch
            if e.target == "flight":
                new_launch = parse_mode(node).orientation()
            elif node == "flight":
                c += WEIGHTS.spin * _spin(launch, parse_mode(e.target).orientation())
            dfs(modes + [e.target], c, new_launch)

    dfs([START_MODE], 0.0, None)
    return best


def test_graph_edges_carry_kind_transition_and_constraint_changes():
    ff = {e.target: e for e in GRAPH["plate.face0.F"]}
    assert ff["plate.corner0.F"].constraints_gained == -2  # FF (9) -> FN (11)
    assert ff["plate.corner0.F"].kind == "controlled"
    assert ff["plate.face0.L"].kind == "partially_controlled"
    assert ff["flight"].constraints_gained == -6
    fn = {e.target: e for e in GRAPH["plate.corner0.F"]}
    assert fn["plate.face3.F"].transition == "impact" and fn["plate.face3.F"].new_contacts == 1
    flight = {e.target: e for e in GRAPH["flight"]}
    assert flight["ledge.corner3.F"].transition == "impact"
    assert flight["ledge.face2.F"].new_contacts == 2  # a flat landing: two corners at once
    assert all(e.kind == "state_determined" for e in GRAPH["flight"])
    assert all(not e.target.endswith("off_edge") for edges in GRAPH.values() for e in edges)


def test_k_cheapest_sequences_are_ordered_valid_and_optimal():
    seqs = cheapest_mode_sequences(MODEL, k=8, max_modes=8)
    assert len(seqs) == 8
    costs = [s.cost for s in seqs]
    assert costs == sorted(costs)
    for s in seqs:
        assert s.modes[0] == START_MODE and s.modes[-1] == GOAL_MODE and len(s.modes) <= 8
        assert all(e.source == a and e.target == b
                   for e, a, b in zip(s.edges, s.modes[:-1], s.modes[1:], strict=True))  # fmt: skip
        assert s.cost == pytest.approx(
            sum(e.cost(WEIGHTS) for e in s.edges) + WEIGHTS.spin * s.spin_quarter_turns
        )
    # The search's cheapest equals an exhaustive enumeration's (its sequences have <= 6 modes).
    assert len(seqs[0].modes) <= 6
    assert seqs[0].cost == pytest.approx(_brute_force_cheapest(6))


@pytest.fixture(scope="module")
def thesis():
    return rank_of(MODEL, is_thesis_sequence, limit=200000)


def test_thesis_sequence_is_found_and_ranked(thesis):
    assert thesis is not None
    rank, seq = thesis
    cheapest = cheapest_mode_sequences(MODEL, k=1)[0]
    print(f"thesis sequence: rank {rank}, cost {seq.cost} (cheapest {cheapest.cost}): {seq.modes}")
    assert seq.modes[:6] == ("plate.face0.F", "plate.corner0.F", "plate.face3.F",
                             seq.modes[3], "plate.face3.F", "flight")  # fmt: skip
    assert seq.cost > cheapest.cost  # its regrasp is not needed by the discrete goal
    assert rank > 8


def test_weights_and_arguments_are_validated():
    with pytest.raises(OptionsError, match=r"weights\.impact"):
        cheapest_mode_sequences(MODEL, weights=SequenceWeights(impact=-1.0))
    with pytest.raises(OptionsError, match="k"):
        cheapest_mode_sequences(MODEL, k=0)
    with pytest.raises(BlockError, match="goal"):
        cheapest_mode_sequences(MODEL, goal="ledge.face9.F")


def test_transition_states_of_the_thesis_plate_modes_lie_on_their_guards(thesis):
    x0 = MODEL.place("FF", MODEL.params.home_hand_pose(), s=-MODEL.params.block.width / 2)
    states = plan_transition_states(MODEL, thesis[1].edges[:4], x0)
    for ts in states:
        assert ts.success, ts
        source = parse_mode(ts.edge.source)
        # Independently: on the guard the witness is zero and the source's constraints hold.
        assert MODEL.witnesses(source, ts.x, ts.u)[ts.edge.guard] == pytest.approx(0.0, abs=1e-6)
        np.testing.assert_allclose(MODEL.constraint_residual(source, ts.x), 0.0, atol=1e-6)
        if ts.edge.transition == "impact":
            assert MODEL.relative_kinetic_energy("plate", ts.x_plus) <= (
                MODEL.relative_kinetic_energy("plate", ts.x) + 1e-12
            )
    # The catch onto face 3 approaches at most at the capture speed and stops the block.
    catch = states[1]
    assert catch.edge.target == "plate.face3.F"
    assert MODEL.approach_speed(parse_mode("plate.face3.F"), catch.x) <= 0.05 + 1e-9
    np.testing.assert_allclose(MODEL.corner_terms("plate", 3, catch.x_plus)[1], 0.0, atol=1e-9)


def test_throw_lands_on_the_ledge_and_comes_to_rest_turned_by_pi():
    x0 = MODEL.place("plate.face3.F", (0.7, 0.5, 0.2), (1.6, 1.0, 2.0))
    throw = plan_throw(MODEL, "plate.face3.F", "ledge.corner3.F", x0)
    assert throw.success and throw.clears_ledge
    x_rel = throw.release.x
    L = MODEL.params.arm.link_lengths
    assert math.hypot(x_rel[0], x_rel[1]) <= sum(L) - 0.05 + 1e-9
    assert abs(x_rel[2]) <= 1.0 + 1e-9
    # The release: the hand accelerates with the block in free fall (every contact force 0).
    sol = MODEL.solve("plate.face3.F", x_rel, throw.release.u)
    np.testing.assert_allclose(sol.multipliers, 0.0, atol=1e-6)
    np.testing.assert_allclose(sol.qdd_o, [0.0, -MODEL.g, 0.0], atol=1e-5)
    # Then the state-determined landing, simulated through its guards and resets.
    records = run_modes(MODEL, "ledge.corner3.F", throw.landing.x_plus, t_final=3.0)
    assert records[-1].mode == GOAL_MODE
    x = records[-1].state
    assert np.max(np.abs(x[9:12])) <= 1e-4
    assert abs(math.remainder(x[5] - math.pi, 2 * math.pi)) <= 0.1
    ledge = MODEL.params.ledge
    R = np.array([[math.cos(x[5]), -math.sin(x[5])], [math.sin(x[5]), math.cos(x[5])]])
    corners = x[3:5] + (R @ MODEL.corner_offsets.T).T
    assert np.all((corners[:, 0] >= ledge.x_min) & (corners[:, 0] <= ledge.x_max))
    assert np.all(corners[:, 1] >= ledge.top - 1e-6)
    # Each guard fired where its domain ends: the slip is zero where it stopped, the landing
    # corner's gap is zero at a touchdown, and the cone's edge force is zero where it left it.
    for prev, rec in zip(records, records[1:], strict=False):
        mode = parse_mode(rec.mode)
        if rec.guard == "slip_stopped":
            slip = MODEL.corner_terms("ledge", mode.corners[0], rec.state)[1][0]
            assert abs(slip) <= 1e-8
        elif rec.guard.startswith("touchdown_c"):
            corner = int(rec.guard.split("/")[0][-1])
            assert abs(MODEL.gap("ledge", corner, rec.state)) <= 1e-9
        elif rec.guard.startswith("cone_"):
            w = MODEL.witnesses(prev.mode, rec.state, np.zeros(3))[rec.guard]
            assert abs(w) <= 1e-8
    fired = {r.guard.split("/")[0].rstrip("0123456789") for r in records[1:]}
    assert {"slip_stopped", "touchdown_c", "cone_left_edge"} <= fired
    # Energy never rises along the landing (a fixed surface, plastic impacts, Coulomb slip).
    energies = [MODEL.energy(r.state) for r in records]
    assert all(b <= a + 1e-9 for a, b in zip(energies, energies[1:], strict=False))


@pytest.mark.slow
def test_cheapest_and_thesis_sequences_are_feasible_end_to_end(thesis):
    x0 = MODEL.place("FF", MODEL.params.home_hand_pose(), s=-MODEL.params.block.width / 2)
    cheapest = cheapest_mode_sequences(MODEL, k=1)[0]
    for seq in (cheapest, thesis[1]):
        plan = plan_sequence(MODEL, seq, x0)
        assert plan.feasible, plan.reason
        assert all(ts.success for ts in plan.transitions) and plan.throw.success
        # The landing starts in the sequence's landing mode and rests in the goal, turned by pi.
        i = seq.modes.index("flight")
        assert plan.landing_modes[0] == seq.modes[i + 1]
        assert plan.landing_modes[-1] == GOAL_MODE
        x = plan.landing[-1].state
        assert abs(math.remainder(x[5] - math.pi, 2 * math.pi)) <= 0.1
    # The thesis's throw is from a fixed face: a dynamic grasp joins the regrasp to the release.
    assert plan.grasp is not None and plan.grasp.success
    assert plan.grasp.min_force_margin >= 0.1 * MODEL.mass * MODEL.g - 1e-7


def test_bad_transition_arguments_are_named():
    with pytest.raises(BlockError, match="edge"):
        find_transition_state(MODEL, "not an edge", np.zeros(12))
    with pytest.raises(BlockError, match="x0"):
        find_transition_state(MODEL, GRAPH["flight"][0], np.zeros(3))
    with pytest.raises(BlockError, match="launch"):
        plan_throw(MODEL, "flight", "ledge.corner3.F", np.zeros(12))


def test_arm_limited_throw_releases_inside_the_arms_limits_and_lands_turned_by_pi():
    from rolling_drake.planning.block_arm_limits import ArmBudget, release_arm_margins
    from tests.test_block_arm_limits import plant_joint_motion

    budget = ArmBudget()
    x0 = MODEL.place("plate.face0.F", (0.65, 0.45, 0.3), (1.0, 1.5, 3.0), s=-0.03)
    throw = plan_throw(MODEL, "plate.face0.F", "ledge.corner3.F", x0, flight_time=0.7,
                       contact_location=-0.03, arm_budget=budget)  # fmt: skip
    assert throw.success and throw.clears_ledge
    x_rel, u_rel = throw.release.x, throw.release.u
    assert np.all(release_arm_margins(MODEL, x_rel, u_rel, budget) >= 0.0)
    # Through the MultibodyPlant: the wrist in the workspace (IK exists, the elbow bent), the
    # joint speeds and the release's torques (the block in free fall: no force) in budget.
    q, v, tau = plant_joint_motion(MODEL, x_rel, u_rel, None)
    assert q[1] <= -budget.elbow_margin + 1e-6
    assert np.all(np.abs(v) <= budget.velocity_use * 6.0 + 1e-6)
    assert np.all(np.abs(tau) <= budget.torque_use * 20.0 + 1e-6)
    # The block spins with the plate (theta_o' = theta_m') and lands turned by pi, at rest.
    assert x_rel[11] == pytest.approx(x_rel[8]) and abs(x_rel[8]) >= 1.0
    records = run_modes(MODEL, "ledge.corner3.F", throw.landing.x_plus, t_final=3.0)
    assert records[-1].mode == GOAL_MODE
    x = records[-1].state
    assert abs(math.remainder(x[5] - math.pi, 2 * math.pi)) <= 0.1
    assert np.max(np.abs(x[9:12])) <= 1e-4


@pytest.mark.slow  # the whole plan: ~10-30 s on the shared host
def test_block_plan_is_executable_by_the_arm():
    from rolling_drake.control.block_plan import ARM_BUDGET, plan_block_to_ledge
    from rolling_drake.experiments.block_to_ledge import planning_model
    from rolling_drake.planning.block_arm_limits import ledge_clearance
    from tests.test_block_arm_limits import ARM, plant_joint_motion

    # The experiment's planner: mu lowered by the randomization's 0.1.
    model = planning_model(BlockModel(), 0.1)
    plan = plan_block_to_ledge(model, "cheapest")
    assert plan.success
    grasp = next(sg for sg in plan.segments if sg.primitive == "grasp")
    face = parse_mode(grasp.modes[0]).index
    worst_v = worst_t = 0.0
    clearance = np.inf
    # Every knot with the input executed there (held over the knot interval), through the
    # MultibodyPlant's inverse dynamics with the block's reaction.
    for x, u in zip(grasp.states, grasp.inputs, strict=True):
        q, v, tau = plant_joint_motion(model, x, u, face)
        worst_v = max(worst_v, float(np.max(np.abs(v) / ARM.velocity_limits)))
        worst_t = max(worst_t, float(np.max(np.abs(tau) / ARM.torque_limits)))
        clearance = min(clearance, float(np.min(ledge_clearance(model, q))))
    assert worst_v <= ARM_BUDGET.velocity_use + 1e-6
    assert worst_t <= ARM_BUDGET.torque_use + 1e-6
    assert clearance > 0.0
    # Released into the planned flight, the block lands turned by pi and rests on the ledge.
    landing = plan.segments[-1]
    assert landing.modes[-1] == GOAL_MODE
    x = landing.states[-1]
    assert abs(math.remainder(x[5] - math.pi, 2 * math.pi)) <= 0.1
    ledge = model.params.ledge
    R = np.array([[math.cos(x[5]), -math.sin(x[5])], [math.sin(x[5]), math.cos(x[5])]])
    corners = x[3:5] + (R @ model.corner_offsets.T).T
    assert np.all((corners[:, 0] >= ledge.x_min) & (corners[:, 0] <= ledge.x_max))


@pytest.mark.slow  # ~15 s of CPU (the throw and the 41-knot arm-limited grasp)
def test_face3_throw_after_the_slide_needs_a_slow_spin_and_the_arm_can_grasp_to_it():
    # The thesis sequence's release: after the roll-over and the sliding regrasp the block sits
    # on face 3 (theta_o = theta_m + pi/2 mod 2 pi) at s = -0.08 m, the plate at
    # theta_m = 0.33 rad turning at 3.9 rad/s (the planner's state, rounded). Landing on ledge
    # corner 3 means theta_o in (pi/2, pi): the block is already tilted by theta_m, so the
    # flight turns it by well under pi/2 (face 0's throws turn it by more than pi/2).
    from rolling_drake.control.block_plan import (
        ARM_BUDGET,
        GRASP_HELD_MARGIN,
        RELEASE_DROP,
        RELEASE_PUSH,
        THROW_GUESSES,
        grasp_forces_margin,
        hand_hold_inputs,
    )
    from rolling_drake.experiments.block_to_ledge import planning_model
    from rolling_drake.planning.block_arm_limits import (
        arm_trajectory_constraints,
        ledge_clearance,
        release_arm_margins,
    )
    from rolling_drake.planning.block_grasp import plan_grasp
    from tests.test_block_arm_limits import ARM, plant_joint_motion

    model, s, face = planning_model(BlockModel(), 0.1), -0.08, "plate.face3.F"
    x_slid = model.place(face, (0.583, 0.4609, 0.3288), (0.1019, -0.2179, 3.9119), s=s)
    pose, vel, T = THROW_GUESSES[3][0]
    throw = plan_throw(model, face, "ledge.corner3.F", model.place(face, pose, vel, s=s),
                       flight_time=T, contact_location=s, arm_budget=ARM_BUDGET,
                       release_drop=RELEASE_DROP)  # fmt: skip
    assert throw.success and throw.clears_ledge
    x_rel, u_rel = throw.release.x, throw.release.u
    assert np.all(release_arm_margins(model, x_rel, u_rel, ARM_BUDGET, RELEASE_DROP) >= 0.0)
    turn = throw.flight_time * x_rel[11]
    assert 0.0 < turn < math.pi / 2
    assert abs(math.remainder(x_rel[5] - (x_rel[2] + math.pi / 2), 2 * math.pi)) <= 1e-9
    records = run_modes(model, "ledge.corner3.F", throw.landing.x_plus, t_final=3.0)
    assert records[-1].mode == GOAL_MODE
    x = records[-1].state
    assert abs(math.remainder(x[5] - math.pi, 2 * math.pi)) <= 0.1
    assert np.max(np.abs(x[9:12])) <= 1e-4
    # The grasp from the turning plate to that release (the plate's rate reversed from 3.9 to
    # ~1 rad/s) keeps face 3 fixed with the held inputs' margin, and RD-6's arm within the
    # budget at every knot (the plant).
    th, held_margin = x_rel[2], GRASP_HELD_MARGIN * model.mass * model.g
    u_end = u_rel + RELEASE_PUSH * np.array([-math.sin(th), math.cos(th), 0.0])
    plan = plan_grasp(model, x_slid, x_rel, u_end, face=3, duration=1.6, knots=41,
                      trajectory_constraints=arm_trajectory_constraints(model, ARM_BUDGET,
                                                                         face=3, s=s),
                      held_force_margin=held_margin, optimality_tolerance=1e-3)  # fmt: skip
    assert plan.success
    held = hand_hold_inputs(plan.times, plan.hand, plan.inputs)
    worst_v = worst_t = 0.0
    for hand, u in zip(plan.hand[:-1], held[:-1], strict=True):
        assert grasp_forces_margin(model, 3, s, hand, u) >= held_margin - 1e-4
        xk = model.place(face, hand[:3], hand[3:], s=s)
        q, v, tau = plant_joint_motion(model, xk, u, 3)
        worst_v = max(worst_v, float(np.max(np.abs(v) / ARM.velocity_limits)))
        worst_t = max(worst_t, float(np.max(np.abs(tau) / ARM.torque_limits)))
        assert np.min(ledge_clearance(model, q)) > 0.0
    assert worst_v <= ARM_BUDGET.velocity_use + 1e-6
    assert worst_t <= ARM_BUDGET.torque_use + 1e-6
