"""The compiled station equations (rolling_drake.compiled.station) against the Python path of
PlanarStationPlant.solve (MultibodyPlant arm terms, the object's Python model)."""

import math

import numpy as np
import pytest

from rolling_drake.compiled import find_c_compiler
from rolling_drake.compiled.station import CompiledStationDynamics
from rolling_drake.dynamics.station_truth import station_truth
from rolling_drake.errors import ArmInputError
from rolling_drake.scenarios import LoadScenario
from rolling_drake.systems.planar_station_plant import PlanarStationPlant

pytestmark = pytest.mark.skipif(find_c_compiler() is None, reason="needs a C compiler")


def _truth(**changes):
    truth = station_truth(LoadScenario("planar_station"))
    for name, value in changes.items():
        setattr(truth, name, value)
    return truth


def _random_inputs(plant, rng):
    home = plant.arm.home_positions
    x = plant.consistent_state(
        rng.uniform(0.3, 2.8),
        rng.uniform(-0.15, 0.15),
        home + rng.uniform(-0.8, 0.8, 3),
        rng.uniform(-4.0, 4.0, 3),
        rng.uniform(-3.0, 3.0),
    )
    torque = rng.uniform(-30.0, 30.0, 3)  # some beyond the 20 N m limits
    disturbance = rng.uniform(-1.0, 1.0, 3) * (rng.uniform() < 0.7)
    return x, torque, disturbance


def _as_vector(solution):
    return np.concatenate(
        [
            solution.xdot,
            solution.contact_wrench,
            solution.torque,
            solution.saturation,
            solution.hand_acceleration,
        ]
    )


@pytest.mark.parametrize(
    "changes",
    [{}, {"com_offset": (0.004, -0.003), "mass": 0.07}, {"rolling_resistance": 0.002}],
)
def test_compiled_equals_python_path(changes):
    truth = _truth(**changes)
    fast = PlanarStationPlant(truth)
    slow = PlanarStationPlant(truth, fast_path=False)
    assert fast.compiled is not None and slow.compiled is None
    rng = np.random.default_rng(3)
    saturated = 0
    for _ in range(100):
        x, torque, disturbance = _random_inputs(slow, rng)
        expected = _as_vector(slow.solve(x, torque, disturbance))
        got = _as_vector(fast.solve(x, torque, disturbance))
        scale = np.maximum(1.0, np.abs(expected))
        assert np.max(np.abs(got - expected) / scale) <= 1e-10
        saturated += int(expected[16:19].sum() > 0)
    assert 0 < saturated < 100  # both clipped and unclipped torques were compared


def test_library_status_and_direct_solve():
    truth = _truth()
    plant = PlanarStationPlant(truth, fast_path=False)
    compiled = CompiledStationDynamics(truth, plant.arm.home_hand_position, plant.arm.torque_limits)
    x = plant.consistent_state(math.pi / 2, 0.0)
    status, out = compiled.solve(x, plant.holding_torque(x))
    assert status == 0
    # The holding torque holds the arm and the object at rest.
    np.testing.assert_allclose(out[:10], 0.0, atol=1e-9)
    bad = x.copy()
    bad[7] = math.nan
    assert compiled.solve(bad, np.zeros(3))[0] == 2
    with pytest.raises(ArmInputError, match="torque"):
        compiled.solve(x, np.zeros(2))


def test_plant_falls_back_to_python_on_a_bad_state_and_checks_inputs():
    truth = _truth()
    fast = PlanarStationPlant(truth)
    slow = PlanarStationPlant(truth, fast_path=False)
    x = fast.consistent_state(math.pi / 2, 0.01)
    x[7] = math.inf
    a, b = fast.solve(x, np.zeros(3)), slow.solve(x, np.zeros(3))
    np.testing.assert_array_equal(np.isnan(a.xdot), np.isnan(b.xdot))
    assert fast.compiled.pose(x)[0] == 2
    # The Python path then gives the pose (non-finite either way).
    assert not np.all(np.isfinite(fast.object_pose_T(x)))
    assert not np.all(np.isfinite(slow.object_pose_T(x)))
    with pytest.raises(ArmInputError, match="torque"):
        fast.solve(fast.consistent_state(math.pi / 2, 0.0), [0.0, math.nan, 0.0])


def test_kinematics_outputs_agree():
    truth = _truth()
    fast = PlanarStationPlant(truth)
    slow = PlanarStationPlant(truth, fast_path=False)
    rng = np.random.default_rng(5)
    for _ in range(10):
        x, _, _ = _random_inputs(slow, rng)
        np.testing.assert_allclose(
            fast.kinematics(x).object_state, slow.kinematics(x).object_state, atol=1e-12
        )
        np.testing.assert_allclose(fast.object_pose_T(x), slow.object_pose_T(x), atol=1e-12)
        status, out = fast.compiled.pose(x)
        assert status == 0
        np.testing.assert_allclose(out[:10], slow.kinematics(x).object_state, atol=1e-12)
        np.testing.assert_allclose(fast.holding_torque(x), slow.holding_torque(x), atol=1e-10)


@pytest.mark.parametrize("fast_path", [True, False])
def test_least_margin_is_the_least_of_the_margins(fast_path):
    plant = PlanarStationPlant(_truth(), fast_path=fast_path)
    rng = np.random.default_rng(9)
    for _ in range(50):
        x, torque, disturbance = _random_inputs(plant, rng)
        x[3:6] = rng.uniform(-7.0, 7.0, 3)  # some past the 6 rad/s limits
        wrench = plant.solve(x, torque, disturbance).contact_wrench
        assert plant.least_margin(x, wrench) == min(m for _, _, m in plant.margins(x, wrench))
