"""The arm-coupled impact on the station (PlanarHybridStationPlant.impact, PlanarHybridModel.impact
with hand_mobility): no energy of arm + object gained, the arm's velocity jump equal to M^-1 J^T
of the impulse (checked against the MultibodyPlant's contact-point Jacobian), the plastic no-slip
impact leaving zero relative contact velocity, the sliding impact on the cone's edge, and an
infinitely heavy arm giving the fixed-hand impact."""

import dataclasses as dc
import math

import numpy as np
import pytest
from pydrake.multibody.tree import JacobianWrtVariable

from rolling_drake.dynamics.station_truth import station_truth
from rolling_drake.errors import OptionsError
from rolling_drake.hybrid import HybridError
from rolling_drake.hybrid.planar import FLIGHT
from rolling_drake.scenarios import LoadScenario
from rolling_drake.systems.planar_hybrid_station_plant import (
    PlanarHybridStationPlant,
    hand_mobility,
)


@pytest.fixture(scope="module")
def truth():
    return station_truth(LoadScenario("planar_station"))


def _jay(v):
    return np.array([v[1], -v[0]])


def _rot(t):
    return np.array([[math.cos(t), math.sin(t)], [-math.sin(t), math.cos(t)]])


def _approaching(plant, rng, *, q=None, v=None, s_o=None, u_h=None):
    """A state with the object touching the plate and approaching it (relative to the hand)."""
    q = plant.arm.home_positions + rng.uniform(-0.3, 0.3, 3) if q is None else q
    v = rng.uniform(-1.0, 1.0, 3) if v is None else v
    s_o = rng.uniform(-math.pi, math.pi) if s_o is None else s_o
    u_h = rng.uniform(-0.1, 0.1) if u_h is None else u_h
    x = plant.contact_state(s_o, u_h, q=q, v=v)
    xm = plant.model_state(x)
    model = plant.model
    r, _, _ = model.relative_motion(xm)
    contact = model.plate_contact(xm)
    u_rel, omega_rel = rng.normal(size=2), rng.normal() * 10.0
    vn = u_rel[1] + omega_rel * _jay(contact.point - r)[1]
    if vn >= 0.0:
        u_rel[1] -= vn + rng.uniform(0.05, 1.0)
    twist = xm[3:6]
    x[9:11] = _rot(xm[0]) @ (u_rel + twist[1:] + twist[0] * _jay(r))
    x[11] = omega_rel + twist[0]
    return x


def _contact_point_jacobian(plant, x, point_h):
    """The MultibodyPlant's translational Jacobian (x_T, y_T rows) of the plate's point at
    point_h = (x_h, z_h) in {h} (x_h = x_H, z_h = y_H), and R_TH."""
    arm = plant.arm
    context = arm.plant.CreateDefaultContext()
    arm.plant.SetPositionsAndVelocities(context, x[:6])
    p_H = np.array([point_h[0], point_h[1], 0.0])
    Jv = arm.plant.CalcJacobianTranslationalVelocity(
        context, JacobianWrtVariable.kV, arm.hand_frame, p_H, arm.world_frame, arm.world_frame
    )
    R_TH = arm.hand_frame.CalcPoseInWorld(context).rotation().matrix()
    return Jv[:2, :], R_TH[:2, :2]


def test_no_energy_gained_and_the_arm_jumps_by_m_inverse_j_transpose_p(truth):
    rng = np.random.default_rng(7)
    count = {"stuck": 0, "slid": 0}
    for i in range(60):
        e = (0.0, 0.5, 1.0)[i % 3]
        mu = rng.uniform(0.05, 1.5)
        plant = PlanarHybridStationPlant(
            dc.replace(truth, mu_s=mu),
            mu_k=mu * rng.uniform(0.5, 1.0),
            restitution=e,
            capture_speed=0.0,
            fast_path=False,
        )
        x = _approaching(plant, rng)
        after, result, dv = plant.impact(x)
        # Total (arm + object) kinetic energy never gained (the positions are unchanged but
        # for the touch-down margin, so compare the total energy).
        before_e, after_e = plant.energy(FLIGHT, x), plant.energy(FLIGHT, after)
        assert after_e <= before_e + 1e-12 * abs(before_e) + 1e-13
        assert result.impulse[1] >= 0.0
        assert result.v_after[1] >= -1e-12
        # The arm's velocity jump: M^-1 J_c^T F, F = -R_TH P_h the impulse on the plate at the
        # contact point (the MultibodyPlant's Jacobian of that point, independent of the
        # planar conversions).
        contact = plant.model.plate_contact(plant.model_state(x))
        Jc, R_TH = _contact_point_jacobian(plant, x, contact.point)
        normal = contact.normal
        P_h = np.column_stack([_jay(normal), normal]) @ result.impulse
        F_T = -(R_TH @ P_h)
        context = plant.arm.plant.CreateDefaultContext()
        plant.arm.plant.SetPositionsAndVelocities(context, x[:6])
        M = plant.arm.plant.CalcMassMatrix(context)
        np.testing.assert_allclose(dv, np.linalg.solve(M, Jc.T @ F_T), atol=1e-12, rtol=1e-9)
        np.testing.assert_allclose(after[3:6] - x[3:6], dv, atol=1e-15)
        # The hand's twist the model predicts is the arm's (its kinematics at the new v).
        np.testing.assert_allclose(plant.model_state(after)[3:6], result.x[3:6], atol=1e-10)
        # The relative contact velocity after, read from the new state (the hand from the
        # arm's kinematics), is the impact law's.
        v_after = plant.model.relative_contact_velocity(plant.model_state(after))
        basis = np.column_stack([_jay(normal), normal])
        np.testing.assert_allclose(basis.T @ v_after, result.v_after, atol=1e-9)
        if e == 0.0 and result.stuck:
            np.testing.assert_allclose(v_after, 0.0, atol=1e-10)
        if not result.stuck and e == 0.0:  # a sliding plastic impact: on the mu_k cone's edge
            assert abs(result.impulse[0]) == pytest.approx(plant.model.mu_k * result.impulse[1])
        count["stuck" if result.stuck else "slid"] += 1
    assert count["stuck"] > 5 and count["slid"] > 5


def test_plastic_sticking_impact_zeroes_the_relative_contact_velocity(truth):
    rng = np.random.default_rng(11)
    plant = PlanarHybridStationPlant(
        dc.replace(truth, mu_s=50.0), mu_k=50.0, capture_speed=0.0, fast_path=False
    )
    for _ in range(10):
        x = _approaching(plant, rng)
        after, result, _ = plant.impact(x)
        assert result.stuck
        v_after = plant.model.relative_contact_velocity(plant.model_state(after))
        np.testing.assert_allclose(v_after, 0.0, atol=1e-10)
        # Arm + object lose energy at a plastic impact with a nonzero approach.
        assert plant.energy(FLIGHT, after) < plant.energy(FLIGHT, x)


def test_infinitely_heavy_arm_gives_the_fixed_hand_impact(truth):
    rng = np.random.default_rng(5)
    states = []
    errors = []
    for scale in (1e2, 1e4, 1e6):
        arm = dc.replace(truth.arm, link_masses=tuple(m * scale for m in truth.arm.link_masses))
        plant = PlanarHybridStationPlant(
            dc.replace(truth, arm=arm, mu_s=0.6), mu_k=0.5, capture_speed=0.0, fast_path=False
        )
        if not states:
            states = [_approaching(plant, rng) for _ in range(6)]
        worst = 0.0
        for x in states:
            after, _, dv = plant.impact(x)
            fixed = plant.model.impact(plant.model_state(x))  # the hand's velocity does not jump
            scale_v = np.abs(fixed.x[9:12]).max()
            worst = max(worst, np.abs(after[9:12] - fixed.x[9:12]).max() / scale_v)
        errors.append(worst)
    # The arm's inverse effective mass scales as 1 / scale: so does the difference.
    assert errors[2] < 1e-5
    assert errors[0] / errors[1] == pytest.approx(100.0, rel=0.05)
    assert errors[1] / errors[2] == pytest.approx(100.0, rel=0.05)


def test_hand_mobility_is_the_arm_seen_at_the_hand(truth):
    plant = PlanarHybridStationPlant(truth, fast_path=False)
    x = plant.contact_state(1.0, 0.02, q=plant.arm.home_positions + [0.2, -0.1, 0.3])
    terms = plant.station.kinematics(plant.station_state(x)).terms
    mobility, Q = hand_mobility(terms)
    np.testing.assert_allclose(mobility, mobility.T, atol=1e-12)
    assert np.linalg.eigvalsh(mobility).min() > 0.0  # away from singularities
    # A generalized impulse's hand twist jump: J M^-1 J^T Q w in T, Q^T back to {h}.
    w = np.array([0.01, 0.3, -0.5])
    dv = np.linalg.solve(terms.M, terms.J.T @ (Q @ w))
    np.testing.assert_allclose(Q.T @ (terms.J @ dv), mobility @ w, atol=1e-12)


def test_bad_arguments_are_named(truth):
    with pytest.raises(OptionsError, match="truth.com_offset"):
        PlanarHybridStationPlant(dc.replace(truth, com_offset=(math.nan, 0.0)), fast_path=False)
    with pytest.raises(HybridError, match="restitution"):
        PlanarHybridStationPlant(truth, restitution=1.5, fast_path=False)
    with pytest.raises(HybridError, match="initial_mode"):
        PlanarHybridStationPlant(truth, initial_mode="impact", fast_path=False)
    plant = PlanarHybridStationPlant(truth, fast_path=False)
    with pytest.raises(HybridError, match="hand_mobility"):
        plant.model.impact(plant.model_state(plant.contact_state(1.0, 0.0)), np.eye(2))
