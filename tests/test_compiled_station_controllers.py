"""The controllers' fast paths (rolling_drake.compiled.station: CompiledArmTerms,
CompiledPlanarModel) against their Python paths, and the systems using them."""

import math

import numpy as np
import pytest
from estimator_streams import CURVE, rocking_truth, run_estimator, sensor_streams
from pydrake.symbolic import Expression, Variable

from rolling_drake.compiled import find_c_compiler
from rolling_drake.compiled.station import CompiledArmTerms, CompiledPlanarModel
from rolling_drake.config.station import PlanarArmParams
from rolling_drake.dynamics.planar_arm import arm_terms, build_planar_arm
from rolling_drake.dynamics.planar_curve import EllipseCurve, PlanarRollingModel
from rolling_drake.scenarios import LoadScenario
from rolling_drake.systems import ContactEstimator, HandAccelerationController

pytestmark = pytest.mark.skipif(find_c_compiler() is None, reason="needs a C compiler")

FIELDS = ("M", "bias", "J", "Jdot_v", "pose", "velocity")


@pytest.mark.parametrize(
    "params", [PlanarArmParams(), PlanarArmParams(link_lengths=[0.5, 0.3, 0.2])]
)
def test_compiled_arm_terms_equal_the_multibody_plant(params):
    arm = build_planar_arm(params)
    compiled = CompiledArmTerms(params)
    context = arm.plant.CreateDefaultContext()
    rng = np.random.default_rng(11)
    for _ in range(50):
        q, v = rng.uniform(-math.pi, math.pi, 3), rng.uniform(-6.0, 6.0, 3)
        arm.plant.SetPositionsAndVelocities(context, np.concatenate([q, v]))
        expected, got = arm_terms(arm, context), compiled.terms(q, v)
        for name in FIELDS:
            a, b = getattr(expected, name), getattr(got, name)
            assert np.max(np.abs(a - b)) <= 1e-10 * max(1.0, np.max(np.abs(a))), name
    assert compiled.terms([math.nan, 0.0, 0.0], np.zeros(3)) is None


@pytest.mark.parametrize(
    "options",
    [{}, {"com_offset": (0.003, -0.002)}, {"rolling_resistance": 0.002}],
)
def test_compiled_planar_model_equals_the_python_model(options):
    model = PlanarRollingModel(
        EllipseCurve(0.0252, 0.0377), 0.0553, 3.0e-5, gravity=(0.0, 0.0, -3.99), **options
    )
    compiled = CompiledPlanarModel(model)
    rng = np.random.default_rng(2)
    for _ in range(100):
        x = np.concatenate(
            [rng.uniform(-0.5, 0.5, 3), [rng.uniform(-3, 3), rng.uniform(-0.1, 0.1)]]
        )
        x = np.concatenate([x, rng.uniform(-3.0, 3.0, 5)])
        u = rng.uniform(-5.0, 5.0, 3)
        (d0, w0), (d1, w1) = model.derivative_and_wrench(x, u), compiled.derivative_and_wrench(x, u)
        h0, h1 = model.wrench_on_hand(x, u), compiled.wrench_on_hand(x, u)
        for a, b in ((d0, d1), (w0, w1), (h0, h1)):
            assert np.max(np.abs(a - b) / np.maximum(1.0, np.abs(a))) <= 1e-10
    # Other scalar types go to the Python model; other attributes are the model's.
    s = [Expression(Variable(f"x{i}")) for i in range(10)]
    assert compiled.state_derivative(s, [0.0, 0.0, 0.0]).dtype == object
    assert compiled.curve is model.curve


def test_hand_controller_fast_path_equals_the_plant_path():
    arm = build_planar_arm()
    fast, slow = HandAccelerationController(arm), HandAccelerationController(arm, fast_path=False)
    assert fast.compiled_terms is not None and slow.compiled_terms is None
    rng = np.random.default_rng(4)
    contexts = [fast.CreateDefaultContext(), slow.CreateDefaultContext()]
    for k in range(5):
        state = np.concatenate([arm.home_positions + rng.uniform(-0.5, 0.5, 3), rng.normal(size=3)])
        command, wrench = rng.normal(size=3), rng.normal(size=3) * 0.3
        updates = []
        for system, context in zip((fast, slow), contexts, strict=True):
            context.SetTime(1e-3 * k)
            system.GetInputPort("arm_state").FixValue(context, state)
            system.GetInputPort("hand_acceleration").FixValue(context, command)
            system.GetInputPort("contact_wrench").FixValue(context, wrench)
            update = system.EvalUniquePeriodicDiscreteUpdate(context)
            context.SetDiscreteState(update)
            updates.append(update.get_vector().CopyToVector())
        np.testing.assert_allclose(updates[0], updates[1], rtol=1e-10, atol=1e-10)
        assert np.any(updates[0][7:10] != 0.0)  # torques were computed


def test_estimator_fast_path_equals_the_python_model():
    station = LoadScenario("planar_station").station
    truth = rocking_truth(station, duration=0.3)
    streams = sensor_streams(station, truth, seed=3)
    fast = ContactEstimator(station, CURVE)
    slow = ContactEstimator(station, CURVE, fast_path=False)
    assert isinstance(fast.dynamics, CompiledPlanarModel) and slow.dynamics is slow.model
    a = run_estimator(fast, truth, streams)[0]
    b = run_estimator(slow, truth, streams)[0]
    np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-10)
