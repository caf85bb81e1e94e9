"""Table 5.3 of the thesis with our column, and how dynamic planning time grows with N.

Run: python benchmarks/dynamic_planning.py [--segments 50 100 200 400] [--skip-scaling]

1. The ball-on-plate reorientation (built-in `ball_on_plate_reorient`, Ch. 5.7.1, Table 5.2):
   our plan (iDC, SNOPT, compiled dynamics) and its TVLQR stabilization (Ch. 5.8.1) beside the
   thesis's geometric planner [64] and optimized plan (fmincon, 24 minutes).
2. One collocation solve at N = 50, 100, 200, 400 segments from the stationary guess: the time
   per solver evaluation (constraints and exact Jacobians of all blocks) should grow about
   linearly with N since the problem is sparse; the number of SQP iterations depends on N and on
   the (cold) start.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from rolling_drake.compiled import CompiledRollingDynamics
from rolling_drake.control.dynamic_tvlqr import default_dynamic_tvlqr_options
from rolling_drake.planning.dynamic_planner import plan_dynamic, planning_model
from rolling_drake.scenarios import LoadScenario
from rolling_drake.workflows import stabilize_dynamic_plan

THESIS = {  # Table 5.3: geometric [64], optimized (Sec 5.7)
    "path length on hand [m]": ("0.60", "0.24"),
    "bounding box on hand [m^2]": ("0.039", "0.0037"),
    "final state error (open loop)": ("0.0", "0.07"),
    "final state error (closed loop, 5.8.1)": ("-", "0.002"),
    "planning time": ("negligible", "24 min"),
    "iDC iterations (segments)": ("-", "3 (50, 100, 200)"),
}


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--segments", type=int, nargs="+", default=[50, 100, 200, 400])
    parser.add_argument("--skip-scaling", action="store_true")
    args = parser.parse_args(argv)
    scenario = LoadScenario("ball_on_plate_reorient")
    full = scenario.make_dynamics()
    start = time.perf_counter()
    compiled = CompiledRollingDynamics(full)  # cached after the first build
    compile_time = time.perf_counter() - start
    plan = plan_dynamic(scenario, progress=print)
    view = planning_model(compiled, scenario.dynamic_planner)
    stab, _ = stabilize_dynamic_plan(
        view, plan, default_dynamic_tvlqr_options(scenario.dynamic_planner)
    )
    ours = {
        "path length on hand [m]": f"{plan.path_length_hand:.3f}",
        "bounding box on hand [m^2]": f"{plan.bounding_box_hand:.2g}",
        "final state error (open loop)": f"{plan.final_error:.3f}",
        "final state error (closed loop, 5.8.1)": f"{stab['final_error_closed_loop']:.2g}",
        "planning time": f"{plan.solve_time_s:.1f} s",
        "iDC iterations (segments)": f"{len(plan.iterations)} "
        f"({', '.join(str(it['segments']) for it in plan.iterations)})",
    }
    print(f"\nTable 5.3, ball-on-plate reorientation (status {plan.status}; model compiled in "
          f"{compile_time:.1f} s; TVLQR gains {stab['tvlqr_time_s']:.1f} s)")  # fmt: skip
    print(f"{'':<40}{'geometric [64]':>16}{'thesis (5.7)':>20}{'rolling_drake':>20}")
    for key, (geometric, thesis) in THESIS.items():
        print(f"{key:<40}{geometric:>16}{thesis:>20}{ours[key]:>20}")
    print("(final errors: Euclidean over the 16 states, wrapped angles; open loop against the "
          "goal, closed loop the deviation from the plan at t_f as in Fig 5.9)")  # fmt: skip
    if args.skip_scaling:
        return
    print("\nOne collocation solve per N from the stationary guess, SNOPT:")
    print(
        f"{'segments':>9}{'solve [s]':>11}{'evaluations':>13}{'ms / evaluation':>17}"
        f"{'ms / eval / segment':>21}{'solver status':>26}"
    )
    options = scenario.dynamic_planner
    for N in args.segments:
        scenario.dynamic_planner = type(options)(**{**options.__dict__, "segments": N,
                                                     "max_iterations": 1})  # fmt: skip
        t0 = time.perf_counter()
        result = plan_dynamic(scenario)
        elapsed = time.perf_counter() - t0
        record = result.iterations[0]
        evaluations = max(record["solver_evaluations"], 1)
        per = 1e3 * record["solve_time_s"] / evaluations
        print(
            f"{N:>9}{elapsed:>11.2f}{evaluations:>13}{per:>17.2f}{per / N:>21.4f}"
            f"{record['solver_status']:>26}"
        )


if __name__ == "__main__":
    np.set_printoptions(precision=4)
    main()
