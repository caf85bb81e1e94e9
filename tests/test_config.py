"""rolling_drake.config: the option dataclasses are data (no planning/control import), each
validates itself in one place, and the loader, the planners and the TVLQR run that one check."""

import math
import subprocess
import sys

import pytest

from rolling_drake.config import (
    DynamicPlannerOptions,
    OptionsError,
    PlannerOptions,
    TvlqrOptions,
)


def loaded_layers(module: str) -> set[str]:
    probe = (
        f"import sys, {module}; "
        "print(' '.join(sorted({m.split('.')[1] for m in sys.modules "
        "if m.startswith('rolling_drake.')})))"
    )
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    return set(out.stdout.split())


def test_config_and_scenarios_import_no_algorithm_layer():
    heavy = {"planning", "control", "diagrams", "systems"}
    assert loaded_layers("rolling_drake.config") == {"config", "errors"}
    assert not loaded_layers("rolling_drake.scenarios") & heavy


def test_options_stay_importable_where_they_were():
    from rolling_drake import control, planning
    from rolling_drake.control.tvlqr import LINEARIZATIONS
    from rolling_drake.control.tvlqr import TvlqrOptions as T
    from rolling_drake.planning.dynamic_planner import CONTROL_SETS
    from rolling_drake.planning.dynamic_planner import DynamicPlannerOptions as D
    from rolling_drake.planning.options import PlannerOptions as P

    assert planning.PlannerOptions is P is PlannerOptions
    assert control.TvlqrOptions is T is TvlqrOptions and D is DynamicPlannerOptions
    assert LINEARIZATIONS == ("sampled", "plant") and CONTROL_SETS["rotational"] == (0, 1, 2)


def test_defaults_are_valid():
    PlannerOptions().validate()
    DynamicPlannerOptions().validate(22, 6)
    TvlqrOptions().validate(5, 2)


@pytest.mark.parametrize(
    "options, args, field, text",
    [
        (PlannerOptions(segments=0), (), "planner.segments", "must be a positive integer, got 0"),
        (PlannerOptions(segments=True), (), "planner.segments", "must be a positive integer"),
        (PlannerOptions(goal_tolerance=math.nan), (), "planner.goal_tolerance", "positive"),
        (PlannerOptions(solver_options={"tol": [1]}), (), "planner.solver_options.tol", "number"),
        (PlannerOptions(R=[0.1, 0.0]), (), "planner.R", "control weights must be positive"),
        (DynamicPlannerOptions(model="tiny"), (), "dynamic_planner.model", "'tiny' is not one"),
        (DynamicPlannerOptions(Q=[1.0] * 5), (22, 6), "dynamic_planner.Q", "one weight per state"),
        (
            DynamicPlannerOptions(control_limit=[1.0, 2.0]),
            (22, 6),
            "dynamic_planner.control_limit",
            "1 value or one per control (6), got 2",
        ),
        (
            DynamicPlannerOptions(controls="subset", control_indices=[1, 1]),
            (),
            "dynamic_planner.control_indices",
            "distinct indices in 0..5",
        ),
        (TvlqrOptions(R=[0.1, -1.0]), (5, 2), "stabilize.R[1]", "must be positive and finite"),
        (TvlqrOptions(Q=[1.0] * 3), (5, 2), "stabilize.Q", "one per state (5), got 3"),
        (TvlqrOptions(linearization="exact"), (), "stabilize.linearization", "is not one of"),
        (TvlqrOptions(linearization_samples=3), (), "stabilize.linearization_samples", ">= 4"),
        (TvlqrOptions(riccati_accuracy=0.0), (), "stabilize.riccati_accuracy", "positive"),
    ],
)
def test_each_bad_field_is_one_named_error(options, args, field, text):
    with pytest.raises(OptionsError) as info:
        options.validate(*args)
    assert info.value.field == field
    assert str(info.value).startswith(f"{field}: ") and text in str(info.value)
    assert isinstance(info.value, ValueError)


def test_the_kinematic_planner_runs_the_same_validation():
    from rolling_drake.geometry import Sphere
    from rolling_drake.kinematics import RollingPair
    from rolling_drake.planning import plan_kinematic_problem

    pair = RollingPair(object=Sphere(1.0), hand=Sphere(3.0))
    q = [math.pi / 2, 0.0, math.pi / 2, 0.0, 0.0]
    result = plan_kinematic_problem(pair, q, q, 1.0, PlannerOptions(max_iterations=-2))
    assert result.status == "invalid_problem"
    assert result.message == "planner.max_iterations: must be a positive integer, got -2"


def test_the_tvlqr_runs_the_same_validation_before_any_riccati_step():
    from rolling_drake.control import ComputeTvlqr, MakeTvlqrController, simulate_nominal
    from rolling_drake.geometry import Sphere
    from rolling_drake.kinematics import RollingPair
    from rolling_drake.systems import KinematicRollingPlant

    plant = KinematicRollingPlant(RollingPair(object=Sphere(1.0), hand=Sphere(3.0)))
    q0 = [math.pi / 2, 0.0, math.pi / 2, 0.0, 0.0]
    nominal = simulate_nominal(plant, q0, [4 * math.pi / 3, 0.0], 0.1)
    with pytest.raises(OptionsError, match=r"^stabilize\.Qf: needs 1 value or one per state"):
        ComputeTvlqr(plant, nominal, TvlqrOptions(Qf=[1.0, 2.0]))
    with pytest.raises(OptionsError, match=r"^stabilize\.command_limits\[0\]: must be positive"):
        MakeTvlqrController(plant, nominal, TvlqrOptions(feedback=False, command_limits=[0.0]))
    open_loop = MakeTvlqrController(plant, nominal, TvlqrOptions(feedback=False))
    assert open_loop.get_name() == "controller"
