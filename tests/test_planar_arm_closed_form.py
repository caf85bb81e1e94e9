"""The closed-form 3R arm dynamics (planar_arm.closed_form_arm_terms) against the
MultibodyPlant built from the SDFormat model (arm_terms)."""

import math

import numpy as np
import pytest
from pydrake.symbolic import Variable

from rolling_drake.config.station import PlanarArmParams
from rolling_drake.dynamics.planar_arm import (
    arm_terms,
    build_planar_arm,
    closed_form_arm_terms,
    hand_pose,
)

FIELDS = ("M", "bias", "J", "Jdot_v", "pose", "velocity")


def _compare(arm, q, v):
    context = arm.plant.CreateDefaultContext()
    arm.plant.SetPositionsAndVelocities(context, np.concatenate([q, v]))
    reference = arm_terms(arm, context)
    closed = closed_form_arm_terms(arm.params, q.tolist(), v.tolist())
    for name in FIELDS:
        expected, got = getattr(reference, name), getattr(closed, name)
        assert got.dtype == float
        scale = max(1.0, float(np.max(np.abs(expected))))
        assert np.max(np.abs(got - expected)) <= 1e-10 * scale, name
    return reference, closed


@pytest.mark.parametrize(
    "params",
    [
        PlanarArmParams(),
        PlanarArmParams(
            link_lengths=[0.5, 0.3, 0.2], link_masses=[3.0, 1.0, 0.7], table_incline_deg=40.0
        ),
    ],
)
def test_closed_form_equals_multibody_plant(params):
    arm = build_planar_arm(params)
    rng = np.random.default_rng(7)
    for _ in range(20):
        _compare(arm, rng.uniform(-math.pi, math.pi, 3), rng.uniform(-6.0, 6.0, 3))


def test_pose_is_wrapped_like_hand_pose():
    arm = build_planar_arm()
    q = np.array([2.5, 1.0, 2.0])  # theta_3 - pi/2 = 3.93 rad: past pi
    reference, closed = _compare(arm, q, np.zeros(3))
    context = arm.plant.CreateDefaultContext()
    arm.plant.SetPositions(context, q)
    assert closed.pose[0] == pytest.approx(hand_pose(arm, context)[0], abs=1e-12)
    assert -math.pi < closed.pose[0] <= math.pi


def test_gravity_at_rest_and_mass_matrix_symmetric_positive_definite():
    arm = build_planar_arm()
    terms = closed_form_arm_terms(arm.params, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    # Straight along +x_T at rest: bias = -tau_g, the torque holding each outboard part.
    g = 9.81 * math.sin(math.radians(24.0))
    L, m = (0.40, 0.35, 0.15), (2.0, 1.5, 0.5)
    c = (L[0] / 2, L[0] + L[1] / 2, L[0] + L[1] + L[2] / 2)
    starts = (0.0, L[0], L[0] + L[1])
    expected = [g * sum(m[k] * (c[k] - starts[j]) for k in range(j, 3)) for j in range(3)]
    np.testing.assert_allclose(terms.bias, expected, rtol=1e-12)
    np.testing.assert_allclose(terms.M, terms.M.T, atol=1e-15)
    assert np.all(np.linalg.eigvalsh(terms.M) > 0.0)


def test_symbolic_terms_evaluate_to_the_float_ones():
    from pydrake import math as drake_math

    params = PlanarArmParams()
    q = [Variable(f"q{i}") for i in range(3)]
    v = [Variable(f"v{i}") for i in range(3)]
    symbolic = closed_form_arm_terms(params, q, v, drake_math)
    values = dict(zip([*q, *v], (0.3, -0.7, 1.1, 1.0, -2.0, 0.5), strict=True))
    numeric = closed_form_arm_terms(params, [0.3, -0.7, 1.1], [1.0, -2.0, 0.5])
    for name in ("M", "bias", "J", "Jdot_v", "velocity"):
        entries = getattr(symbolic, name).flat
        got = np.array([e.Evaluate(values) if hasattr(e, "Evaluate") else e for e in entries])
        np.testing.assert_allclose(got, getattr(numeric, name).ravel(), rtol=1e-13, atol=1e-15)
