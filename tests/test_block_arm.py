"""The block on the torque-driven arm (hybrid.block_arm): the coupled solve against both bodies'
equations (the arm's through the MultibodyPlant, the block's KKT and Newton's third law), the
energy balance of the dynamic grasp, the arm-coupled impact (no energy gained; the fixed-hand
impact as the links grow heavy), the coupled map's guards and named errors."""

import dataclasses as dc
import math

import numpy as np
import pytest

from rolling_drake.config.station import PlanarArmParams
from rolling_drake.dynamics.planar_arm import arm_terms, build_planar_arm, set_arm_state
from rolling_drake.hybrid.block import FLIGHT, BlockError, BlockModel, parse_mode
from rolling_drake.hybrid.block_arm import BlockArmModel, plate_wrench, wrench_in_hand_frame

BLOCK = BlockModel()
ARM = build_planar_arm()
MODEL = BlockArmModel(BLOCK, ARM)
HOME = BLOCK.params.home_hand_pose()


def _state(rng, mode, *, tilt=None, slip=0.0):
    """A state on the mode's constraints near home, the hand and the block moving."""
    pose = HOME + rng.uniform(-1, 1, 3) * [0.05, 0.05, 0.2]
    vel = rng.uniform(-1, 1, 3) * [0.3, 0.3, 1.0]
    cm = parse_mode(mode)
    tilt = rng.uniform(0.2, 1.2) if tilt is None else tilt
    x = BLOCK.place(mode, pose, vel, s=rng.uniform(-0.05, 0.05), s_dot=slip, tilt=tilt,
                    tilt_rate=rng.uniform(-1, 1) if cm.feature == "corner" else 0.0)  # fmt: skip
    return x, MODEL.state_from_block(x)


def _plant_terms(z):
    context = ARM.plant.CreateDefaultContext()
    set_arm_state(ARM, context, z[0:3], z[3:6])
    return arm_terms(ARM, context), context


def _energy(z, model=MODEL):
    """Arm (the MultibodyPlant's kinetic + potential) plus block energy [J]."""
    arm = model.arm
    context = arm.plant.CreateDefaultContext()
    set_arm_state(arm, context, z[0:3], z[3:6])
    e_arm = arm.plant.CalcKineticEnergy(context) + arm.plant.CalcPotentialEnergy(context)
    return e_arm + model.block.energy(model.block_state(z))


MODES = (
    "plate.face0.F", "plate.face3.F", "plate.corner0.F", "plate.corner1.F",
    "plate.corner0.L", "plate.corner1.R", "plate.face0.L", "plate.face0.R", FLIGHT,
)  # fmt: skip


@pytest.mark.parametrize("mode", MODES)
def test_coupled_solve_satisfies_the_arm_and_the_block(mode):
    rng = np.random.default_rng(abs(hash(mode)) % 2**32)
    cm = parse_mode(mode)
    slip = {"L": -0.2, "R": 0.2}.get(cm.state, 0.0) if cm.surface else 0.0
    for _ in range(5):
        x, z = _state(rng, mode, slip=slip)
        np.testing.assert_allclose(MODEL.block_state(z), x, atol=1e-12)
        tau = rng.uniform(-1, 1, 3) * [15.0, 8.0, 2.0]
        sol = MODEL.solve(mode, z, tau)
        terms, _ = _plant_terms(z)
        # The arm (the MultibodyPlant's terms): M v' + C v - tau_g = tau + J^T w.
        np.testing.assert_allclose(terms.M @ sol.vdot + terms.bias,
                                   tau + terms.J.T @ sol.plate_wrench, atol=1e-9)  # fmt: skip
        # The hand's acceleration is the arm's: (phi'', x'', y'') = J v' + Jdot v.
        a_T = terms.J @ sol.vdot + terms.Jdot_v
        np.testing.assert_allclose(sol.hand_acceleration, a_T[[1, 2, 0]], atol=1e-9)
        # The block: its mode's KKT with that hand acceleration.
        own = BLOCK.solve(mode, x, sol.hand_acceleration)
        np.testing.assert_allclose(sol.qdd_o, own.qdd_o, atol=1e-9)
        np.testing.assert_allclose(sol.multipliers, own.multipliers, atol=1e-9)
        # Newton's third law: the plate feels minus the contact's force, and its moment about H.
        f_contact = BLOCK.M[:2, :2] @ sol.qdd_o[:2] + [0.0, BLOCK.mass * BLOCK.g]
        r = x[3:5] - x[0:2]
        moment = BLOCK.inertia * sol.qdd_o[2] + r[0] * f_contact[1] - r[1] * f_contact[0]
        np.testing.assert_allclose(sol.plate_wrench, -np.array([moment, *f_contact]), atol=1e-9)
        # The predicted wrench (the controller's) from the block's KKT is the same.
        np.testing.assert_allclose(plate_wrench(BLOCK, mode, x, sol.hand_acceleration),
                                   sol.plate_wrench, atol=1e-9)  # fmt: skip


def test_on_the_ledge_and_in_flight_the_arm_moves_alone():
    rng = np.random.default_rng(1)
    x = BLOCK.place("ledge.face2.F", HOME)
    z = MODEL.state_from_block(x)
    z[3:6] = rng.uniform(-1, 1, 3)
    tau = rng.uniform(-5, 5, 3)
    terms, _ = _plant_terms(z)
    for mode in ("ledge.face2.F", FLIGHT):
        sol = MODEL.solve(mode, z, tau)
        np.testing.assert_allclose(terms.M @ sol.vdot + terms.bias, tau, atol=1e-9)
        np.testing.assert_allclose(sol.plate_wrench, 0.0, atol=1e-15)


def _energy_rate(z, tau, mode):
    """d/dt E along the coupled flow, central differences."""
    zdot = MODEL.derivative(mode, z, tau)
    h = 1e-6
    return (_energy(z + h * zdot) - _energy(z - h * zdot)) / (2 * h)


def test_grasped_block_energy_rate_is_the_joint_power():
    rng = np.random.default_rng(2)
    for mode in ("plate.face0.F", "plate.face3.F", "plate.corner1.F"):
        for _ in range(4):
            _, z = _state(rng, mode)
            tau = rng.uniform(-1, 1, 3) * [15.0, 8.0, 2.0]
            # A fixed contact does no work: d/dt(arm + block energy) = tau . v.
            assert _energy_rate(z, tau, mode) == pytest.approx(tau @ z[3:6], abs=2e-6)


def test_sliding_loses_exactly_the_friction_power():
    rng = np.random.default_rng(3)
    for mode, slip in (("plate.face0.L", -0.3), ("plate.corner0.R", 0.3)):
        cm = parse_mode(mode)
        x, z = _state(rng, mode, slip=slip)
        # Torques that roughly hold the hand, so the block presses on the plate (f_n > 0).
        terms, _ = _plant_terms(z)
        hold = terms.bias - terms.J.T @ plate_wrench(BLOCK, mode, x, np.zeros(3))
        tau = hold + rng.uniform(-1, 1, 3) * 0.5
        sol = MODEL.solve(mode, z, tau)
        assert np.all(sol.multipliers > 0)
        slip_rate = BLOCK.corner_terms("plate", cm.corners[0], x)[1][0]
        f_t = cm.slide_sign * BLOCK.mu("plate") * sum(sol.multipliers)
        friction_power = f_t * slip_rate
        assert friction_power < 0
        rate = _energy_rate(z, tau, mode)
        assert rate == pytest.approx(tau @ z[3:6] + friction_power, abs=2e-6)


def _landing(rng, corner, tilt):
    """Corner `corner` touching the plate (the block tilted by `tilt` from face `corner`), the
    block moving towards the plate, the hand moving."""
    x, _ = _state(rng, f"plate.corner{corner}.F", tilt=tilt)
    x[9:12] += rng.uniform(-1, 1, 3) * [0.3, 0.3, 2.0]
    x[10] -= 0.5
    return x, MODEL.state_from_block(x)


def test_arm_coupled_impacts_never_gain_energy_and_move_the_hand():
    rng = np.random.default_rng(4)
    taken = 0
    for _ in range(60):
        corner = int(rng.integers(0, 4))
        x, z = _landing(rng, corner, rng.uniform(0.1, 1.4))
        for state in "FLR":
            mode = f"plate.corner{corner}.{state}"
            if not MODEL.impact_fits(mode, z):
                continue
            z_plus = MODEL.impact_reset(mode, z)
            assert _energy(z_plus) <= _energy(z) + 1e-12
            # The contact's impulse moves the joints: M dv = J^T (the impulse on the plate).
            sol = MODEL.impact(mode, z)
            terms, _ = _plant_terms(z)
            np.testing.assert_allclose(terms.M @ (z_plus[3:6] - z[3:6]),
                                       terms.J.T @ sol.plate_wrench, atol=1e-9)  # fmt: skip
            assert np.linalg.norm(z_plus[3:6] - z[3:6]) > 1e-6
            if state == "F":  # plastic, no slip: the corner moves with the plate after it
                x_plus = MODEL.block_state(z_plus)
                np.testing.assert_allclose(BLOCK.corner_terms("plate", corner, x_plus)[1], 0.0,
                                           atol=1e-10)  # fmt: skip
            taken += 1
    assert taken >= 40


def test_heavy_links_give_the_fixed_hand_impact():
    rng = np.random.default_rng(5)
    x, _ = _landing(rng, 1, 0.4)
    mode = "plate.corner1.F"
    fixed = BLOCK.impact(mode, x).qdd_o
    errors = []
    for scale in (1e2, 1e4, 1e6):
        params = dc.replace(PlanarArmParams(), link_masses=[2.0 * scale, 1.5 * scale, 0.5 * scale])
        heavy = BlockArmModel(BLOCK, build_planar_arm(params))
        z = heavy.state_from_block(x)
        z_plus = heavy.impact_reset(mode, z)
        errors.append(np.linalg.norm(z_plus[9:12] - fixed))
        assert np.linalg.norm(z_plus[3:6] - z[3:6]) < 10.0 / scale
    assert errors[-1] < 1e-5
    assert errors[1] < 0.02 * errors[0] and errors[2] < 0.02 * errors[1]


def test_the_coupled_map_keeps_the_blocks_guards():
    tm = MODEL.transition_map()
    own = BLOCK.transition_map()
    assert set(tm.modes) == set(own.modes)
    for name, node in own.modes.items():
        assert [(g.name, g.target) for g in tm[name].guards] == [
            (g.name, g.target) for g in node.guards
        ]
    # Resting grasped at home under the torques that hold it: inside every domain.
    x = BLOCK.place("plate.face0.F", HOME)
    z = MODEL.state_from_block(x)
    terms, _ = _plant_terms(z)
    tau = terms.bias - terms.J.T @ plate_wrench(BLOCK, "plate.face0.F", x, np.zeros(3))
    np.testing.assert_allclose(MODEL.hand_acceleration("plate.face0.F", z, tau), 0.0, atol=1e-12)
    assert all(g.witness(z, tau) > 0 for g in tm["plate.face0.F"].guards)
    # Dropping the hand (no torque): the block's normal forces go negative.
    w = MODEL.witnesses("plate.face0.F", z, np.zeros(3))
    assert w["corner_lifts_c0"] < 0 and w["corner_lifts_c1"] < 0


def test_wrench_in_hand_frame_inverts_the_station_conversion():
    from rolling_drake.dynamics.planar_arm import table_wrench_from_body

    w_h = np.array([0.3, -1.2, 2.5])
    for phi in (-1.0, 0.0, 0.7):
        np.testing.assert_allclose(wrench_in_hand_frame(phi, table_wrench_from_body(phi, w_h)),
                                   w_h, atol=1e-14)  # fmt: skip


def test_bad_input_is_named():
    with pytest.raises(BlockError, match="tau"):
        MODEL.solve("plate.face0.F", MODEL.state_from_block(BLOCK.place("plate.face0.F", HOME)),
                    [math.nan, 0.0, 0.0])  # fmt: skip
    with pytest.raises(BlockError, match="z"):
        MODEL.solve("plate.face0.F", np.zeros(11), np.zeros(3))
    with pytest.raises(BlockError, match="arm"):
        BlockArmModel(BLOCK, PlanarArmParams())


def test_scalar_corner_rows_equal_the_block_models_corner_terms():
    from rolling_drake.hybrid.block_arm import corner_rows

    rng = np.random.default_rng(6)
    for _ in range(20):
        x = rng.uniform(-1, 1, 12)
        for surface in ("plate", "ledge"):
            for c in range(4):
                rho, rho_dot, A_o, A_m, b = BLOCK.corner_terms(surface, c, x)
                flat = np.concatenate([rho, rho_dot, A_o.ravel(), A_m.ravel(), b])
                np.testing.assert_allclose(corner_rows(BLOCK, surface, c, x), flat, atol=1e-14)


def test_compiled_arm_terms_give_the_same_solution():
    from rolling_drake.compiled.build import fast_path_available
    from rolling_drake.compiled.station import CompiledArmTerms

    if not fast_path_available():
        pytest.skip("no C compiler")
    fast = BlockArmModel(BLOCK, ARM, arm_terms=CompiledArmTerms(ARM.params).terms)
    rng = np.random.default_rng(7)
    for mode in ("plate.face0.F", "plate.corner1.F", FLIGHT):
        _, z = _state(rng, mode)
        tau = rng.uniform(-5, 5, 3)
        a, b = fast.solve(mode, z, tau), MODEL.solve(mode, z, tau)
        np.testing.assert_allclose(a.vdot, b.vdot, atol=1e-10)
        np.testing.assert_allclose(a.qdd_o, b.qdd_o, atol=1e-10)


def test_a_block_dropped_on_the_arms_plate_lands_through_the_arm():
    from rolling_drake.experiments.block_to_ledge import hybrid_step

    tm = MODEL.transition_map()
    x = BLOCK.place("plate.corner0.F", HOME, tilt=0.3)
    x[4] += 0.02  # 2 cm above the plate, at rest
    z = MODEL.state_from_block(x)
    terms, _ = _plant_terms(z)
    tau = terms.bias  # holds the arm alone at rest: constant, so E - tau.q is invariant
    invariant = lambda z: _energy(z) - tau @ z[0:3]  # noqa: E731
    mode, i0, history = FLIGHT, invariant(z), []
    for _ in range(160):
        before = z
        mode, z, events = hybrid_step(MODEL, tm, mode, z, tau, 1e-3, entered=True)
        history.append((events, before, z))
    landed = [(ev, a, b) for ev, a, b in history if any("plate_touchdown" in g for _, g, _ in ev)]
    assert len(landed) >= 1 and parse_mode(mode).surface == "plate"
    first_step = history.index(landed[0])
    # At the free fall's time to the plate, 2 cm at g sin 24 deg (bisection to ~1e-12 s).
    touchdown = first_step * 1e-3 + landed[0][0][0][0]
    assert touchdown == pytest.approx(math.sqrt(2 * 0.02 / BLOCK.g), abs=1e-7)
    # Free fall until the first touch-down: the arm at rest, the invariant kept.
    for _, _, b in history[:first_step]:
        assert invariant(b) == pytest.approx(i0, abs=1e-9)
        np.testing.assert_allclose(b[3:6], 0.0, atol=1e-12)
    # The impact moves the joints (the hand's velocity jumps) and dissipates.
    _, a, b = landed[0]
    assert np.linalg.norm(b[3:6]) > 1e-3
    assert invariant(b) < i0 - 1e-5
    # Never gained afterwards (fixed contacts conserve it, slips and impacts dissipate).
    values = [invariant(b) for _, _, b in history[first_step:]]
    assert all(v2 <= v1 + 1e-8 for v1, v2 in zip(values[:-1], values[1:], strict=True))
