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
