"""What each `rolling-drake` command does, as library functions returning result objects.

    from rolling_drake.scenarios import LoadScenario
    from rolling_drake import workflows

    report = workflows.plan(LoadScenario("sphere_on_sphere"))      # KinematicPlanReport
    result = workflows.stabilize(report.scenario, report.plan)     # TVLQR about that plan
    result.write("out/")                                           # result.json, plots, ...
    print(result.summary(), result.status)

Every result has `.status`, `.success`, `.summary()` (one line), `.to_json_dict()` (the
result.json fields) and `.write(out_dir, animation=True)` (files, then result.json last and
atomically, into a directory claimed under a lock; see rolling_drake.workflows.output).
"""

from rolling_drake.workflows.output import (
    OutputDirectory,
    OutputDirectoryError,
    default_output_dir,
    safe_name,
)
from rolling_drake.workflows.plan import DynamicPlanReport, KinematicPlanReport, plan
from rolling_drake.workflows.recovery import RecoveryReport, closed_loop_recovery
from rolling_drake.workflows.simulate import (
    DynamicSimulationResult,
    KinematicSimulationResult,
    simulate,
)
from rolling_drake.workflows.stabilize import (
    DEMO_SCENARIO,
    DynamicStabilizationResult,
    KinematicStabilizationResult,
    check_saved_plan,
    demo,
    stabilize,
    stabilize_dynamic_plan,
)

__all__ = [
    "DEMO_SCENARIO",
    "DynamicPlanReport",
    "DynamicSimulationResult",
    "DynamicStabilizationResult",
    "KinematicPlanReport",
    "KinematicSimulationResult",
    "KinematicStabilizationResult",
    "OutputDirectory",
    "OutputDirectoryError",
    "RecoveryReport",
    "check_saved_plan",
    "closed_loop_recovery",
    "default_output_dir",
    "demo",
    "plan",
    "safe_name",
    "simulate",
    "stabilize",
    "stabilize_dynamic_plan",
]
