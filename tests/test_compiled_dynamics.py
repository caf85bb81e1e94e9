"""CompiledRollingDynamics: the generated C agrees with the Python model (values, Jacobian)."""

import math

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd

from rolling_drake.compiled import CompiledRollingDynamics, find_c_compiler
from rolling_drake.dynamics import RollingDynamics
from rolling_drake.errors import OutOfChartError
from rolling_drake.geometry import Ellipsoid, Plane, Sphere
from rolling_drake.kinematics import RollingPair

if find_c_compiler() is None:
    pytest.skip("no C compiler (cc/gcc/$CC) on PATH", allow_module_level=True)

PI = math.pi
GEOMETRIES = ("sphere_on_plane", "ellipsoid_on_ellipsoid", "ellipsoid_in_dish")
FRICTION = ("rolling", "pure_rolling")


def make_model(geometry, friction_model):
    if geometry == "sphere_on_plane":
        pair = RollingPair(object=Sphere(2.0), hand=Plane())
        return RollingDynamics(pair, 1.0, [1.6] * 3, friction_model=friction_model)
    if geometry == "ellipsoid_on_ellipsoid":
        pair = RollingPair(object=Ellipsoid(1, 1, 1.5), hand=Ellipsoid(3, 3, 5))
    else:
        dish = Ellipsoid(4, 4, 8, inward=True, rotation_rpy=(0, PI / 2, 0))
        pair = RollingPair(object=Ellipsoid(1, 1, 1.2), hand=dish)
    J = np.diag([0.6, 0.6, 0.4])
    J[0, 1] = J[1, 0] = 0.05  # off-diagonal inertia exercises every Newton-Euler term
    return RollingDynamics(pair, 1.3, J, friction_model=friction_model, gravity=(0.3, -1.0, -9.81))


_CACHE = {}


@pytest.fixture(params=[(g, f) for g in GEOMETRIES for f in FRICTION], ids=lambda p: "-".join(p))
def compiled(request):
    if request.param not in _CACHE:
        _CACHE[request.param] = CompiledRollingDynamics(make_model(*request.param))
    return _CACHE[request.param]


def random_states(model, count, seed=3):
    rng = np.random.default_rng(seed)
    plane = model.pair.hand.name == "Plane"
    states, inputs = [], []
    for _ in range(count):
        omega = rng.normal(size=3)
        if model.friction_model == "pure_rolling":
            omega[2] = 0.0
        q = [
            rng.uniform(0.6, 2.5),
            rng.uniform(-3, 3),
            rng.uniform(-2, 2) if plane else rng.uniform(0.6, 2.5),
            rng.uniform(-2, 2) if plane else rng.uniform(-3, 3),
            rng.uniform(-3, 3),
        ]
        s = model.initial_state(
            rng.normal(scale=0.5, size=3), rng.normal(size=3), q, rng.normal(size=6), omega
        )
        states.append(s)
        inputs.append(rng.normal(size=6))
    return np.array(states), np.array(inputs)


def assert_close(actual, expected, rtol=1e-10):
    scale = max(1.0, float(np.max(np.abs(expected))))
    np.testing.assert_allclose(actual, expected, rtol=rtol, atol=rtol * scale)


def test_observables_match_python_model(compiled):
    # Energy, contact point in space and constraint residuals of sampled states (one C call),
    # including states off the rolling constraints (perturbed q'): residuals then nonzero.
    model = compiled.model
    S, _ = random_states(model, 6, seed=11)
    S[3:, 17:22] += np.random.default_rng(2).normal(scale=0.1, size=(3, 5))
    points, energy, residual = compiled.observables_batch(S)
    for k, s in enumerate(S):
        assert_close(points[k], model.contact_point_space(s))
        assert_close(energy[k], model.energy(s))
        assert_close(residual[k], np.max(np.abs(model.constraint_residuals(s))), rtol=1e-9)
    assert np.all(residual[:3] < 1e-9) and np.all(residual[3:] > 1e-3)


def test_values_match_python_model(compiled):
    model = compiled.model
    S, U = random_states(model, 5)
    for s, u in zip(S, U, strict=True):
        sdot, wrench = compiled.derivative_and_wrench(s, u)
        sdot_py, wrench_py = model.derivative_and_wrench(s, u)
        assert_close(sdot, sdot_py)
        assert_close(wrench, wrench_py)
        assert_close(compiled.state_derivative(list(s), list(u)), sdot_py)
    SD, W = compiled.derivative_and_wrench_batch(S, U)
    assert SD.shape == (5, 22) and W.shape == (5, 6)
    for i in range(5):
        np.testing.assert_array_equal(SD[i], compiled.state_derivative(S[i], U[i]))


def test_packed_evaluation_matches_and_memoizes_on_the_key(compiled):
    model = compiled.model
    S, U = random_states(model, 3, seed=5)
    keys = [s.tobytes() + u.tobytes() for s, u in zip(S, U, strict=True)]
    for key, s, u in zip(keys, S, U, strict=True):
        sdot, wrench = compiled.evaluate_packed(key, False)
        sdot_py, wrench_py = model.derivative_and_wrench(s, u, check_range=False)
        assert_close(sdot, sdot_py)
        assert_close(wrench, wrench_py)
        assert not sdot.flags.writeable and not wrench.flags.writeable
        # A memo hit returns the same values; another key overwrites the buffer (callers copy).
        again = compiled.evaluate_packed(key, False)[0].copy()
        np.testing.assert_array_equal(again, compiled.derivative_and_wrench(s, u, False)[0])
    with pytest.raises(ValueError, match="28 float64|22 \\+ 6"):
        compiled.evaluate_packed(keys[0][:-8], False)


def test_jacobian_matches_autodiff_through_python_model(compiled):
    model = compiled.model
    S, U = random_states(model, 2, seed=11)
    SD, J = compiled.jacobian_batch(S, U)
    assert J.shape == (2, 22, 28)
    for i, (s, u) in enumerate(zip(S, U, strict=True)):
        z = np.concatenate([s, u])
        ad = [AutoDiffXd(z[k], np.eye(28)[k]) for k in range(28)]
        sdot_ad, wrench_ad = model.derivative_and_wrench(ad[:22], ad[22:])
        J_ref = np.array([e.derivatives() for e in sdot_ad])
        sdot, J_s, J_u = compiled.jacobian(s, u)
        assert_close(sdot, [e.value() for e in sdot_ad])
        assert_close(np.hstack([J_s, J_u]), J_ref, rtol=1e-9)
        np.testing.assert_array_equal(J[i], np.hstack([J_s, J_u]))
        # AutoDiffXd inputs to the compiled model: chain rule through the compiled Jacobian.
        sdot_c, wrench_c = compiled.derivative_and_wrench(ad[:22], ad[22:])
        assert_close(np.array([e.derivatives() for e in sdot_c]), J_ref, rtol=1e-9)
        W_ref = np.array([e.derivatives() for e in wrench_ad])
        assert_close(np.array([e.derivatives() for e in wrench_c]), W_ref, rtol=1e-9)


def test_delegates_model_attributes_and_reports_named_errors():
    compiled = _CACHE.get(("ellipsoid_on_ellipsoid", "rolling")) or CompiledRollingDynamics(
        make_model("ellipsoid_on_ellipsoid", "rolling")
    )
    _CACHE[("ellipsoid_on_ellipsoid", "rolling")] = compiled
    model = compiled.model
    assert (compiled.num_states, compiled.num_inputs) == (22, 6)
    assert compiled.friction_model == "rolling" and compiled.pair is model.pair
    assert compiled.mu_s == model.mu_s and compiled.compile_time_s > 0
    S, U = random_states(model, 3)
    s = S[0].copy()
    s[6] = 3.5  # u_o outside the ellipsoid's chart (0, pi)
    with pytest.raises(OutOfChartError):
        compiled.derivative_and_wrench(s, U[0])
    S[2, 6] = 3.5
    with pytest.raises(OutOfChartError, match="knot 2"):
        compiled.jacobian_batch(S, U)
    key = s.tobytes() + U[0].tobytes()
    with pytest.raises(OutOfChartError):
        compiled.evaluate_packed(key, True)
    assert_close(
        compiled.evaluate_packed(key, False)[0], model.derivative_and_wrench(s, U[0], False)[0]
    )
    # The plant's integrator stages may step past a range (its witness guards the margin).
    assert_close(
        compiled.derivative_and_wrench(s, U[0], check_range=False)[0],
        model.derivative_and_wrench(s, U[0], check_range=False)[0],
    )
    with pytest.raises(ValueError, match="22 entries"):
        compiled.derivative_and_wrench(s[:5], U[0])


def test_drops_into_dynamic_rolling_plant():
    from rolling_drake.systems.dynamic_plant import DynamicRollingPlant

    compiled = _CACHE.get(("sphere_on_plane", "rolling")) or CompiledRollingDynamics(
        make_model("sphere_on_plane", "rolling")
    )
    model = compiled.model
    s0 = model.initial_state(
        [0, 0, 0], [0, 0, 0], [PI / 2, 0, 0, 0, 0], [0, 0, 7, 0, 0, 0], [1, 0, -7]
    )
    xdots = []
    for m in (model, compiled):
        plant = DynamicRollingPlant(m)
        context = plant.CreateDefaultContext()
        plant.get_input_port().FixValue(context, np.zeros(6))
        context.SetContinuousState(s0)
        xdots.append(plant.EvalTimeDerivatives(context).CopyToVector())
        assert plant.ToAutoDiffXdMaybe() is not None
    assert_close(xdots[1], xdots[0])


def test_plants_sharing_a_compiled_model_see_their_own_states():
    """The compiled model's memo is keyed on (state, input) values, so plants (and contexts)
    that share it never read each other's results."""
    from rolling_drake.systems.dynamic_plant import DynamicRollingPlant

    compiled = _CACHE.get(("sphere_on_plane", "rolling")) or CompiledRollingDynamics(
        make_model("sphere_on_plane", "rolling")
    )
    model = compiled.model
    S, U = random_states(model, 2, seed=7)
    plants = [DynamicRollingPlant(compiled), DynamicRollingPlant(compiled)]
    contexts = []
    for plant, s, u in zip(plants, S, U, strict=True):
        context = plant.CreateDefaultContext()
        context.SetContinuousState(s)
        plant.get_input_port().FixValue(context, u)
        contexts.append(context)
    for i in (0, 1, 0, 1, 1, 0):
        plant, context = plants[i], contexts[i]
        sdot_py, wrench_py = model.derivative_and_wrench(S[i], U[i], check_range=False)
        assert_close(plant.EvalTimeDerivatives(context).CopyToVector(), sdot_py)
        assert_close(plant.GetOutputPort("contact_wrench").Eval(context), wrench_py)
        context.SetContinuousState(S[i])  # invalidates Drake's caches: the next Eval recomputes


def test_compiled_plant_stops_at_the_friction_cone_like_the_python_plant():
    """The witness on the compiled fast path isolates the same event as on the Python model:
    the plate accelerates down at a_z = -20 t, the cone margin reaches zero at 0.2905 s."""
    from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial

    from rolling_drake.systems.dynamic_plant import DynamicRollingPlant

    compiled = _CACHE.get(("sphere_on_plane", "rolling")) or CompiledRollingDynamics(
        make_model("sphere_on_plane", "rolling")
    )
    model = compiled.model
    s0 = model.initial_state(
        [0, 0, 0], [0, 0, 0], [PI / 2, 0, 0, 0, 0], [0, 0, 7, 0, 0, 0], [1, 0, -7]
    )
    results = []
    for m in (model, compiled):
        builder = DiagramBuilder()
        plant = builder.AddNamedSystem("plant", DynamicRollingPlant(m, input_indices=[5]))
        ramp = builder.AddNamedSystem(
            "ramp",
            TrajectorySource(PiecewisePolynomial.FirstOrderHold([0.0, 1.0], [[0.0, -20.0]])),
        )
        builder.Connect(ramp.get_output_port(), plant.get_input_port())
        simulator = Simulator(builder.Build())
        ApplySimulatorConfig(
            SimulatorConfig(integration_scheme="runge_kutta5", accuracy=1e-8), simulator
        )
        context = simulator.get_mutable_context()
        context.SetAccuracy(1e-8)
        plant.GetMyMutableContextFromRoot(context).SetContinuousState(s0)
        status = simulator.AdvanceTo(1.0)
        assert "friction_cone_exceeded" in status.FormatMessage()
        assert "contact_lost" not in status.FormatMessage()
        results.append(context.get_time())
    assert results[1] == pytest.approx((9.81 - 4.0) / 20.0, abs=1e-4)
    assert results[1] == pytest.approx(results[0], abs=1e-9)


def test_simulated_wrenches_of_a_tabulated_hand_acceleration_match_the_python_model():
    # The compiled run computes the logged states' wrenches in one batch call (the hand
    # acceleration's first-order hold at the sample times, held after the table); the Python
    # run logs the plant's contact_wrench output at every step.
    from rolling_drake.diagrams import SimulateDynamicScenario
    from rolling_drake.scenarios import DumpScenario, LoadScenario

    text = DumpScenario(LoadScenario("ball_on_rotating_plate")).replace(
        "  constant: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]\n",
        "  t: [0.0, 0.1]\n  values: [[0, 0, 0, 0, 0, 0], [0.5, -0.3, 0.2, 1.0, 0.5, -2.0]]\n",
    )
    runs = {
        backend: SimulateDynamicScenario(
            LoadScenario(data=text + f"dynamics_backend: {backend}\n"), duration=0.15
        )
        for backend in ("python", "compiled")
    }
    python, compiled = runs["python"], runs["compiled"]
    assert type(compiled.model).__name__ == "CompiledRollingDynamics"
    np.testing.assert_allclose(compiled.t, python.t, rtol=0, atol=1e-12)  # the same steps
    np.testing.assert_allclose(compiled.contact_wrench, python.contact_wrench, atol=1e-7)
    # The input is felt: the tangential force changes from its orbiting value (4 N, rho_c w^2).
    assert np.ptp(compiled.contact_wrench[:, 5]) > 0.1
