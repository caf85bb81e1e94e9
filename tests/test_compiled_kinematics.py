"""CompiledFirstOrder: the generated C agrees with the Python kinematics (values, Jacobians, the
DOP853 re-simulation) and reports the Python model's own named errors."""

import math

import numpy as np
import pytest

import rolling_drake.compiled.kinematics as compiled_module
from rolling_drake.compiled import (
    CompiledFirstOrder,
    compiled_first_order,
    find_c_compiler,
)
from rolling_drake.compiled.build import COMPILER_VARIABLE
from rolling_drake.errors import (
    DegenerateContactError,
    NonFiniteError,
    OutOfChartError,
    SingularPointError,
)
from rolling_drake.geometry import Ellipsoid, Plane, Sphere
from rolling_drake.kinematics import RollingPair
from rolling_drake.planning.forward_mode import (
    first_order_jacobian_batch,
    first_order_values_batch,
)
from rolling_drake.planning.resimulation import resimulate

if find_c_compiler() is None:
    pytest.skip("no C compiler (cc/gcc/$CC) on PATH", allow_module_level=True)

PI = math.pi
PAIRS = {
    "spheres": RollingPair(object=Sphere(2.0), hand=Sphere(10.0)),
    "ellipsoids": RollingPair(object=Ellipsoid(1, 1, 1.5), hand=Ellipsoid(3, 3, 5)),
    "sphere_on_plane": RollingPair(object=Sphere(2.0), hand=Plane()),
}


@pytest.fixture(params=sorted(PAIRS))
def pair(request):
    return PAIRS[request.param]


def random_states(pair, count, seed=5):
    rng = np.random.default_rng(seed)
    plane = pair.hand.name == "Plane"
    Q = np.column_stack(
        [
            rng.uniform(0.3, 2.8, count),
            rng.uniform(-PI, PI, count),
            rng.uniform(-3, 3, count) if plane else rng.uniform(0.3, 2.8, count),
            rng.uniform(-3, 3, count) if plane else rng.uniform(-PI, PI, count),
            rng.uniform(-PI, PI, count),
        ]
    )
    return Q, 3.0 * rng.normal(size=(count, 2))


def test_values_and_jacobians_match_forward_mode(pair):
    model = compiled_first_order(pair)
    assert isinstance(model, CompiledFirstOrder)
    Q, W = random_states(pair, 200)
    f_ref, J_ref = first_order_jacobian_batch(pair, Q, W)
    f, J = model.jacobian_batch(Q, W)
    scale = 1.0 + np.abs(J_ref).max()
    np.testing.assert_allclose(f, f_ref, rtol=1e-12, atol=1e-12 * scale)
    np.testing.assert_allclose(J, J_ref, rtol=1e-12, atol=1e-12 * scale)
    np.testing.assert_allclose(
        model.values_batch(Q, W), first_order_values_batch(pair, Q, W), rtol=1e-12, atol=1e-12
    )
    for k in range(0, 200, 37):
        np.testing.assert_allclose(
            model.first_order(Q[k], W[k]), pair.first_order(Q[k], W[k]), rtol=1e-12, atol=1e-13
        )


def test_resimulation_matches_scipy_dop853(pair, monkeypatch):
    model = compiled_first_order(pair)
    rng = np.random.default_rng(11)
    t = np.linspace(0.0, 1.0, 41)
    omega = np.cumsum(rng.normal(size=(41, 2)), axis=0) * 0.4
    q0 = np.array([PI / 2, 0.3, PI / 2 if pair.hand.name != "Plane" else 0.2, 0.1, 0.2])
    q_c, (t_c, dense_c) = resimulate(pair, q0, t, omega, samples=5)
    q_knots, _, calls = model.integrate(q0, t, omega, rtol=1e-10, atol=1e-12)
    assert calls > 12 * 40
    monkeypatch.setenv(compiled_module.ENVIRONMENT_SWITCH, "0")
    q_py, (t_py, dense_py) = resimulate(pair, q0, t, omega, samples=5)
    # The same integrator step for step: agreement to round-off, far below rtol.
    np.testing.assert_allclose(q_c, q_py, rtol=0, atol=1e-12)
    np.testing.assert_allclose(q_knots, q_py, rtol=0, atol=1e-12)
    np.testing.assert_allclose(t_c, t_py, rtol=0, atol=1e-15)
    np.testing.assert_allclose(dense_c, dense_py, rtol=0, atol=1e-12)


def test_failing_states_raise_the_python_models_named_errors():
    spheres = compiled_first_order(PAIRS["spheres"])
    w = np.array([[0.4, -0.2]])
    with pytest.raises(SingularPointError):  # the pole of the sphere's chart
        spheres.values_batch(np.array([[0.0, 0.1, 1.0, 0.0, 0.0]]), w)
    with pytest.raises(SingularPointError, match="knot 1"):
        spheres.jacobian_batch(np.array([[1.0, 0.1, 1.0, 0.0, 0.0], [1.0, 0.1, 0.0, 0.0, 0.0]]),
                               np.repeat(w, 2, axis=0))  # fmt: skip
    with pytest.raises(OutOfChartError):  # checked where the Python model checks the range
        spheres.first_order([3.3, 0.1, 1.0, 0.0, 0.0], [0.4, -0.2])
    spheres.values_batch(np.array([[3.3, 0.1, 1.0, 0.0, 0.0]]), w)  # no range check in batches
    with pytest.raises(NonFiniteError):
        spheres.values_batch(np.array([[1.0, math.nan, 1.0, 0.0, 0.0]]), w)
    socket = compiled_first_order(RollingPair(object=Sphere(1.0), hand=Sphere(1.0, inward=True)))
    with pytest.raises(DegenerateContactError):
        socket.jacobian_batch(np.array([[1.0, 0.1, 1.2, 0.3, 0.4]]), w)


def test_resimulation_leaving_the_chart_raises_out_of_chart():
    pair = PAIRS["spheres"]
    t = np.linspace(0.0, 1.0, 5)
    omega = np.tile([0.0, 4.0], (5, 1))  # u_o grows at 0.83 * 4 rad/s: past its pole u_o = pi
    with pytest.raises((OutOfChartError, SingularPointError)) as compiled_error:
        resimulate(pair, [PI / 2, 0.0, PI / 2, 0.0, 0.0], t, omega)
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv(compiled_module.ENVIRONMENT_SWITCH, "0")
        with pytest.raises((OutOfChartError, SingularPointError)) as python_error:
            resimulate(pair, [PI / 2, 0.0, PI / 2, 0.0, 0.0], t, omega)
    assert type(compiled_error.value) is type(python_error.value)


@pytest.mark.filterwarnings("ignore::rolling_drake.compiled.FastPathWarning")
def test_without_a_compiler_the_python_kinematics_are_used(monkeypatch):
    # The one notice per process is checked in a fresh process: test_compiled_fallback.py.
    monkeypatch.setenv(COMPILER_VARIABLE, "/nonexistent/cc")
    pair = RollingPair(object=Sphere(2.5), hand=Sphere(9.0))  # not compiled before
    assert compiled_first_order(pair) is None
    q, _ = resimulate(pair, [PI / 2, 0.0, PI / 2, 0.0, 0.0], [0.0, 0.5], [[0.3, 0.1], [0.2, 0.0]])
    assert q.shape == (2, 5) and np.all(np.isfinite(q))
    monkeypatch.undo()
    monkeypatch.setenv(compiled_module.ENVIRONMENT_SWITCH, "0")
    assert compiled_first_order(PAIRS["spheres"]) is None
