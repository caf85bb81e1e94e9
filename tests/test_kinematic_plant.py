"""KinematicRollingPlant: ports, scalar conversion, Eq 3.13 linearization, simulation."""

import math

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd, InitializeAutoDiff
from pydrake.symbolic import Expression, MakeVectorVariable
from pydrake.systems.analysis import Simulator

from rolling_drake.geometry import Ellipsoid, Sphere
from rolling_drake.kinematics import RollingPair
from rolling_drake.systems import KinematicRollingPlant

PI = math.pi
Q0 = [PI / 2, 0.0, PI / 2, 0.0, 0.0]


def _equator_plant():
    return KinematicRollingPlant(RollingPair(object=Sphere(1.0), hand=Sphere(3.0)))


def test_ports_and_sizes():
    plant = _equator_plant()
    assert plant.GetInputPort("omega_rel").size() == 2
    assert plant.GetOutputPort("state").size() == 5
    assert not plant.HasOutputPort("contact_coordinates")  # one name for the state everywhere
    rolling = KinematicRollingPlant(plant.pair, friction_model="rolling")
    assert rolling.GetInputPort("omega_rel").size() == 3
    with pytest.raises(ValueError, match="friction_model"):
        KinematicRollingPlant(plant.pair, friction_model="sticky")


def test_out_of_chart_raises_by_default_and_is_nan_for_optimizers():
    from rolling_drake.errors import RollingDrakeError

    pole = [1e-14, 0.3, PI / 2, 0.0, 0.0]  # the object sphere's pole: a singular chart point
    for mode in ("raise", "nan"):
        plant = KinematicRollingPlant(_equator_plant().pair, out_of_chart=mode)
        for system in (plant, plant.ToAutoDiffXd()):  # the option survives scalar conversion
            context = system.CreateDefaultContext()
            context.SetContinuousState(pole)
            system.get_input_port(0).FixValue(context, [1.0, 0.5])
            if mode == "raise":
                with pytest.raises(RollingDrakeError, match="singular"):
                    system.EvalTimeDerivatives(context)
            else:
                qdot = system.EvalTimeDerivatives(context).CopyToVector()
                values = [getattr(x, "value", lambda x=x: x)() for x in qdot]
                assert np.all(np.isnan(np.asarray(values, dtype=float)))
    with pytest.raises(ValueError, match="out_of_chart"):
        KinematicRollingPlant(_equator_plant().pair, out_of_chart="clip")


def test_scalar_conversion():
    plant = _equator_plant()
    assert plant.ToAutoDiffXdMaybe() is not None
    assert plant.ToSymbolicMaybe() is not None


def test_eq_3_13_linearization_by_autodiff():
    """A~ = d(F(q) Omega)/dq and B~ = F(q) on the Fig 3.3 equator roll (Eq 3.13), rank 4."""
    plant = _equator_plant().ToAutoDiffXd()
    context = plant.CreateDefaultContext()
    xu = InitializeAutoDiff(np.concatenate([Q0, [4 * PI / 3, 0.0]]))
    context.SetContinuousState(xu[:5])
    plant.get_input_port(0).FixValue(context, xu[5:])
    xdot = plant.EvalTimeDerivatives(context).CopyToVector()
    J = np.array([e.derivatives() for e in xdot])
    A, B = J[:, :5], J[:, 5:]
    A_thesis = np.zeros((5, 5))
    A_thesis[0, 4], A_thesis[4, 0], A_thesis[4, 2] = PI, -PI, PI / 3
    B_thesis = np.array([[0, 0.75], [0.75, 0], [0, 0.25], [-0.25, 0], [0, 0]])
    np.testing.assert_allclose(A, A_thesis, atol=1e-12)
    np.testing.assert_allclose(B, B_thesis, atol=1e-12)
    kalman = np.hstack([np.linalg.matrix_power(A, k) @ B for k in range(5)])
    assert np.linalg.matrix_rank(kalman, tol=1e-9) == 4


def test_symbolic_derivatives_match_float():
    pair = RollingPair(object=Ellipsoid(1, 1, 1.5), hand=Ellipsoid(3, 3, 5))
    plant = KinematicRollingPlant(pair)
    sym = plant.ToSymbolic()
    context = sym.CreateDefaultContext()
    x = MakeVectorVariable(5, "q")
    context.SetContinuousState(x)
    sym.get_input_port(0).FixValue(context, [Expression(0.7), Expression(-0.2)])
    xdot = sym.EvalTimeDerivatives(context).CopyToVector()
    q = [1.1, 0.2, 1.3, 0.4, -0.7]
    env = dict(zip(x, q, strict=True))
    np.testing.assert_allclose(
        [e.Evaluate(env) for e in xdot], pair.first_order(q, (0.7, -0.2)), rtol=1e-13
    )


def test_simulated_equator_roll_matches_closed_form():
    plant = _equator_plant()
    simulator = Simulator(plant)
    context = simulator.get_mutable_context()
    context.SetContinuousState(Q0)
    plant.get_input_port(0).FixValue(context, [4 * PI / 3, 0.0])
    simulator.get_mutable_integrator().set_target_accuracy(1e-10)
    simulator.AdvanceTo(1.0)
    q = context.get_continuous_state_vector().CopyToVector()
    np.testing.assert_allclose(q, [PI / 2, PI, PI / 2, -PI / 3, 0.0], atol=1e-8)
    X_HO = plant.GetOutputPort("object_pose").Eval(context)
    # The unit ball's centre stays at distance 3 + 1 from the big sphere's centre.
    assert np.linalg.norm(X_HO.translation()) == pytest.approx(4.0, abs=1e-9)


def test_autodiff_pose_output():
    plant = _equator_plant().ToAutoDiffXd()
    context = plant.CreateDefaultContext()
    context.SetContinuousState(InitializeAutoDiff(np.array(Q0)))
    plant.get_input_port(0).FixValue(context, [AutoDiffXd(1.0), AutoDiffXd(0.0)])
    X = plant.GetOutputPort("object_pose").Eval(context)
    assert X.translation()[0].value() == pytest.approx(4.0)


def test_help_shows_the_constructor_arguments_and_the_ports():
    import pydoc

    from rolling_drake.systems import KinematicRollingPlant_

    text = pydoc.render_doc(KinematicRollingPlant, renderer=pydoc.plaintext)
    assert (
        "(pair: 'RollingPair', friction_model='pure_rolling', out_of_chart='raise', "
        "stop_at_chart_boundary=False)" in text
    )
    assert "system_init" not in text
    for words in ("Args:", "pair: the RollingPair", "Input ports:", "omega_rel:",
                  "Output ports:", "state: q (5)", "object_pose:"):  # fmt: skip
        assert words in text
    assert "state: q (5)" in pydoc.render_doc(KinematicRollingPlant_, renderer=pydoc.plaintext)
