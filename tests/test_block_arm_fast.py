"""The coupled block-arm model's fast paths (hybrid.block_arm, RD-8's speed-up) against the
general reference: the coupled solve against the dense KKT system of the module doc built on
`BlockModel.constraint_terms` (the block model's numpy rows), the scalar state witnesses and the
plate wrench against `BlockModel`'s, and two short runs (a servoed grasp motion; a drop with an
impact, a slide and a landing) against their values before the speed-up."""

import math

import numpy as np
import pytest

from rolling_drake.dynamics.planar_arm import build_planar_arm, closed_form_arm_terms
from rolling_drake.experiments.block_to_ledge import ArmServo, arm_controller, hybrid_step
from rolling_drake.hybrid.block import FLIGHT, BlockModel, parse_mode, surface_modes
from rolling_drake.hybrid.block_arm import BlockArmModel, plate_wrench, state_witnesses

BLOCK = BlockModel()
ARM = build_planar_arm()
MODEL = BlockArmModel(BLOCK, ARM)
HOME = BLOCK.params.home_hand_pose()
MODES = [m.name for m in surface_modes("plate") + surface_modes("ledge")] + [FLIGHT]


def _state(rng, mode):
    """A state on the mode's constraints near home, the hand and the block moving."""
    cm = parse_mode(mode)
    x = BLOCK.place(mode, HOME + rng.uniform(-1, 1, 3) * [0.05, 0.05, 0.2],
                    rng.uniform(-1, 1, 3) * [0.3, 0.3, 1.0], s=rng.uniform(-0.05, 0.05),
                    s_dot=rng.uniform(-0.3, 0.3), tilt=rng.uniform(0.2, 1.2),
                    tilt_rate=rng.uniform(-1, 1) if cm.feature == "corner" else 0.0)  # fmt: skip
    return x, MODEL.state_from_block(x)


def _reference(mode, z, tau):
    """The module doc's dense system on the block model's rows and the closed-form arm terms:
    (q_o'', v', lambda, u, plate wrench (tau_z, f_x, f_y))."""
    cm = parse_mode(mode)
    terms = closed_form_arm_terms(ARM.params, z[0:3].tolist(), z[3:6].tolist())
    x = np.concatenate([terms.pose[[1, 2, 0]], z[6:9], terms.velocity[[1, 2, 0]], z[9:12]])
    k = len(cm.rows)
    C, Cm, b, W = BLOCK.constraint_terms(cm, x)
    Wm = np.zeros((3, k))
    for i, (corner, axis) in enumerate(cm.rows):
        A_m = BLOCK.corner_terms(cm.surface, corner, x)[3]
        sliding = np.array([cm.slide_sign * BLOCK.mu(cm.surface), 1.0])
        Wm[:, i] = A_m[0 if axis == "t" else 1] if cm.state == "F" else A_m.T @ sliding
    Jm, jdv = terms.J[[1, 2, 0]], terms.Jdot_v[[1, 2, 0]]
    tau = np.clip(tau, -MODEL.torque_limits, MODEL.torque_limits)
    K = np.block([[BLOCK.M, np.zeros((3, 3)), -W], [np.zeros((3, 3)), terms.M, -Jm.T @ Wm],
                  [C, Cm @ Jm, np.zeros((k, k))]])  # fmt: skip
    rhs = np.concatenate([[0.0, -BLOCK.mass * BLOCK.g, 0.0], tau - terms.bias, -(b + Cm @ jdv)])
    y = np.linalg.solve(K, rhs)
    return y[0:3], y[3:6], y[6:], Jm @ y[3:6] + jdv, (Wm @ y[6:])[[2, 0, 1]]


@pytest.mark.parametrize("mode", MODES)
def test_the_fast_coupled_solve_is_the_dense_reference(mode):
    rng = np.random.default_rng(sum(map(ord, mode)))
    for _ in range(3):
        _, z = _state(rng, mode)
        for tau in rng.uniform(-1, 1, (2, 3)) * [15.0, 8.0, 2.0]:  # two torques, one matrix
            sol = MODEL.solve(mode, z, tau)
            got = (sol.qdd_o, sol.vdot, sol.multipliers, sol.hand_acceleration, sol.plate_wrench)
            for a, b in zip(got, _reference(mode, z, tau), strict=True):
                np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
            zdot = np.concatenate([z[3:6], got[1], z[9:12], got[0]])
            np.testing.assert_allclose(MODEL.derivative(mode, z, tau), zdot)


@pytest.mark.parametrize("mode", MODES)
def test_scalar_state_witnesses_are_the_block_models(mode):
    rng = np.random.default_rng(sum(map(ord, mode)) + 1)
    cm = parse_mode(mode)
    for _ in range(5):
        spread = [0.1, 0.1, 1, 0.1, 0.1, 3, 1, 1, 2, 1, 1, 3]
        x = rng.uniform(-1, 1, 12) * spread + [*HOME, 0.0, 0.55, 0.0, *[0.0] * 6]
        fast, slow = state_witnesses(BLOCK, cm, x), BLOCK.state_witnesses(cm, x)
        assert list(fast) == list(slow)  # the same conditions in the same order
        np.testing.assert_allclose(list(fast.values()), list(slow.values()), rtol=0, atol=1e-14)


def test_the_fast_plate_wrench_is_the_block_kkts():
    rng = np.random.default_rng(11)
    for mode in MODES:
        cm = parse_mode(mode)
        x, _ = _state(rng, mode)
        u = rng.uniform(-3, 3, 3)
        got = plate_wrench(BLOCK, mode, x, u)
        if cm.surface != "plate":
            np.testing.assert_array_equal(got, 0.0)
            continue
        # Newton's third law on the block's own KKT (BlockModel.solve): the plate feels minus
        # the contact force and its moment about H.
        own = BLOCK.solve(mode, x, u)
        f = BLOCK.M[:2, :2] @ own.qdd_o[:2] + [0.0, BLOCK.mass * BLOCK.g]
        r = x[3:5] - x[0:2]
        moment = BLOCK.inertia * own.qdd_o[2] + r[0] * f[1] - r[1] * f[0]
        np.testing.assert_allclose(got, -np.array([moment, *f]), rtol=1e-12, atol=1e-12)


# The runs' values before the speed-up: this module's `_grasp_run` and `_drop_run` run at commit
# cf8a2e3 (the coupled matrix assembled in numpy and solved by numpy.linalg.solve at every
# evaluation, no factorization reused) and printed with repr; the speed-up's values differ in the
# last bits only.
GRASP_Z = [
    0.9410471050141072,
    -0.7993170139707809,
    1.4683515657727015,
    -0.564743004568344,
    1.2967257140677781,
    -0.5526334189893525,
    0.5755870114711388,
    0.5375824061605935,
    0.039285330021132187,
    0.11680577234468219,
    0.11942248458698394,
    0.17934929051008022,
]
DROP_Z = [
    1.0476058085477702,
    -1.0538935368142357,
    1.5850989974004537,
    0.02076897491521668,
    -0.19937341624406468,
    -0.0947861352110005,
    0.5785823755694879,
    0.5095266736231361,
    0.00801494234723656,
    0.037584518203806976,
    -0.06621417368191712,
    -0.27339057653984844,
]
DROP_EVENTS = [
    (0.10012415021006019, "plate_touchdown_c0/impact_plate.corner0.F", "plate.corner0.F"),
    (0.11828006703406573, "cone_right_edge", "plate.corner0.R"),
    (0.13486202671565117, "touchdown_c1/impact_plate.face0.F", "plate.face0.F"),
]


def _grasp_run():
    """0.3 s of the grasped block (face 0) under RD-6's servo following a hand acceleration
    A w^2 cos(w t), the plate wrench fed forward."""
    controller = arm_controller(BLOCK.params.arm)
    truth = BlockArmModel(BLOCK, controller.arm)
    tm, mode = truth.transition_map(), "plate.face0.F"
    z = truth.state_from_block(BLOCK.place(mode, HOME, s=-0.03))
    servo = ArmServo(controller)
    A, w, h = np.array([0.02, 0.02, 0.03]), 2 * math.pi, servo.period
    for k in range(300):
        t = k * h
        x = truth.block_state(z)
        u = A * w * w * math.cos(w * (t + 0.5 * h))
        tau, _ = servo.update(t, z, x, u, plate_wrench(BLOCK, mode, x, u))
        mode, z, _ = hybrid_step(truth, tm, mode, z, tau, h, entered=True)
    return mode, z


def _drop_run():
    """0.16 s of the block dropped 2 cm onto the plate of the arm held by its gravity torques:
    a corner lands (through the arm), slides, the face lands."""
    truth = BlockArmModel(BLOCK, arm_controller(BLOCK.params.arm).arm)
    tm = truth.transition_map()
    x = BLOCK.place("plate.corner0.F", HOME, tilt=0.3)
    x[4] += 0.02
    z = truth.state_from_block(x)
    tau = truth.arm_terms(z).bias.copy()
    mode, events = FLIGHT, []
    for k in range(160):
        mode, z, ev = hybrid_step(truth, tm, mode, z, tau, 1e-3, entered=True)
        events += [(k * 1e-3 + dt, g, m) for dt, g, m in ev]
    return mode, z, events


def test_the_runs_keep_their_values_from_before_the_speed_up():
    mode, z = _grasp_run()
    assert mode == "plate.face0.F"
    np.testing.assert_allclose(z, GRASP_Z, rtol=0, atol=1e-12)
    mode, z, events = _drop_run()
    assert mode == "plate.face0.F"
    np.testing.assert_allclose(z, DROP_Z, rtol=0, atol=1e-12)
    assert [e[1:] for e in events] == [e[1:] for e in DROP_EVENTS]
    np.testing.assert_allclose([e[0] for e in events], [e[0] for e in DROP_EVENTS], atol=1e-12)
