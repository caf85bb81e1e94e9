"""The catch-to-balance condition (planning/catch.py): the plastic impact's angular momentum about
the contact and the roll-up's energy, against the hybrid model's impact and a PlanarHybridPlant
simulation in which the caught ellipse just reaches upright."""

import math

import numpy as np
import pytest

from rolling_drake.experiments.hand_level import simulate_hand_plan
from rolling_drake.hybrid.planar import FLIGHT, IMPACT, ROLLING, PlanarHybridModel
from rolling_drake.planning import catch, throw
from rolling_drake.scenarios import LoadScenario
from rolling_drake.scenarios.builders import make_planar_model

# A flight like the planned throw's: spinning at -4 rad/s, rising at 1.37 m/s.
BODY0 = np.array([-0.1207, 0.1571, 1.5404, 0.0268, 1.3662, -4.0378])


@pytest.fixture(scope="module")
def model():
    scenario = LoadScenario("planar_station")
    return PlanarHybridModel(
        make_planar_model(scenario), plate_width=scenario.station.arm.plate_width
    )


def _run_catch(model, t_c, u_h):
    """The flight from 20 ms before t_c onto the flat hand at rest where it meets the body at
    t_c with the contact at u_h; 1.2 s of the hybrid plant."""
    body = throw.ballistic_flight(BODY0, model.gravity, t_c)
    s = model.curve.parameter_from_angle(body[2])
    t = model.curve.terms(s, math)
    pose = [0.0, body[0] - t.offset_x - u_h, body[1] - t.offset_z]
    start = throw.ballistic_flight(BODY0, model.gravity, t_c - 0.02)
    x0 = model.from_free_body([*pose, 0.0, 0.0, 0.0], start)
    return simulate_hand_plan(model, lambda t: np.zeros(3), x0, 1.2, initial_mode=FLIGHT)


def test_the_condition_is_the_models_plastic_impact(model):
    """KE+ and w+ of the derivation equal the hybrid model's impact at the touch-down."""
    g = -model.gravity[1]
    for t_c in (0.62, 0.68, 0.72):
        body = throw.ballistic_flight(BODY0, model.gravity, t_c)
        cond = catch.balance_residual(model.rolling, body, g)
        s = model.curve.parameter_from_angle(body[2])
        plate_z = body[1] - model.curve.terms(s, math).offset_z
        x = model.from_free_body([0.0, 0.0, plate_z, 0.0, 0.0, 0.0], body)
        hit = model.impact(x)
        assert hit.stuck
        assert model.relative_kinetic_energy(hit.x) == pytest.approx(cond.kinetic_after, rel=1e-9)
        assert hit.x[11] == pytest.approx(cond.omega_after, rel=1e-9)
        # Potential needed: m g (c - a c / |gamma'(s_i)|) >= 0.
        assert 0.0 <= cond.needed <= model.mass * g * (model.curve.c - model.curve.a) + 1e-15


def test_the_caught_ellipse_just_reaches_upright(model):
    bc = catch.balance_catch(
        model.rolling, BODY0, model.gravity, plate_z_floor=-0.05, mu_s=0.7 * model.mu_s
    )
    assert abs(bc.condition.residual) < 1e-12
    assert bc.condition.friction_ratio <= 0.7 * model.mu_s
    target = bc.condition.s_upright
    run = _run_catch(model, bc.t_catch, bc.u_h)
    assert [r.mode for r in run.history[:3]] == [FLIGHT, IMPACT, ROLLING]
    s = run.x[run.mode == ROLLING, 12]
    gap = np.min(np.abs(s - target))
    # It creeps up to the unstable equilibrium (numerical drift then tips it back).
    assert gap < 2e-3
    u_h = run.x[run.mode == ROLLING, 13]
    assert np.min(np.abs(u_h)) < 2e-3  # upright at the plate's centre, as chosen
    # A 2 ms earlier catch has more energy and rolls over the top; a later one falls back.
    more = catch.balance_residual(
        model.rolling, throw.ballistic_flight(BODY0, model.gravity, bc.t_catch - 0.002), 3.99
    )
    assert more.kinetic_after > more.needed
    over = _run_catch(model, bc.t_catch - 0.002, bc.u_h)
    s_over = over.x[over.mode == ROLLING, 12]
    assert np.min(s_over) < target - 0.3
    back = _run_catch(model, bc.t_catch + 0.002, bc.u_h)
    s_back = back.x[back.mode == ROLLING, 12]
    assert np.min(np.abs(s_back - target)) > 0.05


def test_no_catch_is_a_named_error(model):
    # Falling straight down without spin onto a flat plate: the residual is never zero on the
    # descent's last part before the floor... it stays negative (nothing to roll up with).
    body0 = np.array([0.0, 0.1, math.pi / 2, 0.0, 0.0, 0.0])
    with pytest.raises(catch.BalanceCatchError, match="no catch"):
        catch.balance_catch(model.rolling, body0, model.gravity, plate_z_floor=0.0, mu_s=0.8)


def test_every_catch_on_the_flight_meets_the_condition(model):
    """balance_catches lists each root in time order; balance_catch is the latest."""
    catches = catch.balance_catches(
        model.rolling, BODY0, model.gravity, plate_z_floor=-0.05, mu_s=model.mu_s
    )
    assert len(catches) >= 2
    times = [bc.t_catch for bc in catches]
    assert times == sorted(times)
    for bc in catches:
        assert abs(bc.condition.residual) < 1e-12
        assert bc.body[4] < 0.0
    latest = catch.balance_catch(
        model.rolling, BODY0, model.gravity, plate_z_floor=-0.05, mu_s=model.mu_s
    )
    assert latest.t_catch == catches[-1].t_catch


# ---- energy shaping between the catch and the takeover ----------------------------------------
S_IMPACT = -1.21  # a catch's contact like the balance catch's (s_i ~ -1.2, rolling to -pi)
UPRIGHT = -math.pi


def _just_rate(rolling):
    """ds_o at S_IMPACT on the level hand at rest that just reaches upright."""
    from scipy.optimize import brentq

    def error(ds):
        x = rolling.consistent_state([0.0, 0.0, 0.0], S_IMPACT, 0.06, ds_o=ds)
        return catch.roll_energy_error(rolling, x, UPRIGHT)

    return brentq(error, -30.0, -0.1, xtol=1e-12)


def test_the_hand_frame_energy_changes_by_the_inertial_forces_work(model):
    """dE_h/dt along the rolling model = -m a . r' (finite differences), for a moving hand:
    rolling does no work, and the hand's translation acts as a cart on a pendulum."""
    rolling = model.rolling
    x = rolling.consistent_state(
        [0.0, -0.15, 0.08], -1.6, 0.06, hand_twist=[0.0, 0.1, -0.05], ds_o=-5.0
    )
    r_dot = catch.relative_com_velocity(rolling, x)
    assert abs(r_dot[0]) > 0.05  # the centre of mass moves along the plate
    h = 1e-6
    for u in ([0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, -0.7, 0.4]):
        f = np.asarray(rolling.state_derivative(x, u), dtype=float)
        e_plus = catch.roll_energy_error(rolling, x + h * f, UPRIGHT)
        e_minus = catch.roll_energy_error(rolling, x - h * f, UPRIGHT)
        rate = (e_plus - e_minus) / (2 * h)
        assert rate == pytest.approx(-rolling.mass * np.dot(u[1:], r_dot), abs=1e-9)
    # At rest upright on a level hand the error is zero; the margin is the upright rate's KE.
    up = rolling.consistent_state([0.0, 0.0, 0.0], UPRIGHT, 0.0)
    assert catch.roll_energy_error(rolling, up, UPRIGHT) == pytest.approx(0.0, abs=1e-15)
    i_c = rolling.inertia + rolling.mass * rolling.curve.c**2
    margin = -catch.roll_energy_error(rolling, up, UPRIGHT, upright_rate=1.0)
    assert margin == pytest.approx(0.5 * i_c, rel=1e-9)


def _roll(rolling, x0, shaping: bool, duration=1.0):
    from scipy.integrate import solve_ivp

    def u(x):
        a = 0.0
        if shaping:
            a = catch.energy_shaping_acceleration(
                rolling, x, UPRIGHT, rate=8.0, speed_floor=0.02, limit=2.0
            )
        return np.array([0.0, a, 0.0])

    sol = solve_ivp(
        lambda t, x: np.asarray(rolling.state_derivative(x, u(x)), dtype=float),
        (0.0, duration),
        x0,
        rtol=1e-8,
        atol=1e-11,
        max_step=0.005,
    )
    errors = np.array([catch.roll_energy_error(rolling, x, UPRIGHT) for x in sol.y.T])
    ratio = max(rolling.friction_ratio(x, u(x)) for x in sol.y.T)
    return sol, errors, ratio


def test_energy_shaping_drives_the_roll_to_upright_in_the_plant(model):
    """A catch leaving 5 % too little (or too much) energy: unshaped the ellipse stops 0.16 rad
    short of upright (outside a tight window); the energy shaping on the true state drives the
    energy error down by > 95 % and the roll comes within 0.03 rad of upright, the friction it
    needs within the cone."""
    rolling = model.rolling
    ds = _just_rate(rolling)
    short = rolling.consistent_state([0.0, 0.0, 0.0], S_IMPACT, 0.06, ds_o=ds * math.sqrt(0.95))
    sol, errors, _ = _roll(rolling, short, shaping=False)
    assert errors[0] < -1e-4
    assert np.ptp(errors) < 1e-8  # lossless: the error stays
    assert np.min(np.abs(sol.y[3] - UPRIGHT)) > 0.15
    for scale in (0.95, 1.05):
        x0 = rolling.consistent_state([0.0, 0.0, 0.0], S_IMPACT, 0.06, ds_o=ds * math.sqrt(scale))
        sol, errors, ratio = _roll(rolling, x0, shaping=True)
        assert abs(errors[-1]) < 0.05 * abs(errors[0])
        assert np.min(np.abs(sol.y[3] - UPRIGHT)) < 0.03
        assert ratio < 0.5
        assert abs(sol.y[1, -1]) < 0.03  # the hand moved less than 3 cm


def test_energy_shaping_bad_gains_are_named(model):
    x = model.rolling.consistent_state([0.0, 0.0, 0.0], S_IMPACT, 0.06, ds_o=-10.0)
    with pytest.raises(catch.BalanceCatchError, match="rate, speed_floor and limit"):
        catch.energy_shaping_acceleration(
            model.rolling, x, UPRIGHT, rate=0.0, speed_floor=0.02, limit=2.0
        )
