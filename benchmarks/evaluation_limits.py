"""Thesis Table 3.5: planning quality against the solver's work limit (10 random ellipsoid goals).

Run: python benchmarks/evaluation_limits.py [--count 10] [--seed 20240]

The thesis caps fmincon's function evaluations at 5k ... 200k with N = 20. fmincon there
differentiates by finite differences, (N + 1)(m + n) = 147 evaluations per step, so a limit of
E evaluations is about E / 147 solver iterations. IPOPT has no evaluation limit; the closest
is its iteration limit, `max_iter` = round(E / 147) (34 ... 1361), used here with exact
derivatives, in every solve of the iDC (N = 20, 40, ...; Table 3.1's 4 iterations, eta = 0.1,
no retries, so the limit is the only thing that varies); q_error(T) is the fine re-simulated goal
error (over all goals, and over the `ok` ones that met eta); "hit limit" counts the plans in
which a solve stopped at the limit. Goals: benchmarks/kinematic_planning.py's draw
(default_rng(seed)), start (pi/2, 0, pi/2, 0, 0), ellipsoid (1, 1, 1.5) on (3, 3, 5), T = 1 s.
"""

from __future__ import annotations

import argparse
import statistics
import time

from kinematic_planning import ELLIPSOIDS, START, random_goals

from rolling_drake.planning import PlannerOptions, plan_kinematic_problem

THESIS_3_5 = {  # max evaluations: (t [s], cost, q_error(T)) as mean (std)
    5_000: "10 (4) s, cost 13.4 (7.5), err 0.032 (0.024)",
    15_000: "22 (10) s, cost 11.3 (5.8), err 0.028 (0.013)",
    25_000: "36 (12) s, cost 10.9 (5.3), err 0.036 (0.026)",
    50_000: "60 (25) s, cost 10.2 (5.1), err 0.030 (0.020)",
    100_000: "95 (50) s, cost 10.1 (5.0), err 0.029 (0.019)",
    200_000: "114 (81) s, cost 10.1 (5.0), err 0.026 (0.022)",
}
EVALUATIONS_PER_STEP = 147  # (N + 1)(m + n) with N = 20, m = 5, n = 2


def mean_std(values) -> str:
    if not values:
        return "n/a"
    return f"{statistics.mean(values):.3g} ({statistics.pstdev(values):.2g})"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--count", type=int, default=10)
    parser.add_argument("--seed", type=int, default=20240)
    args = parser.parse_args()
    goals = random_goals(args.count, args.seed)
    print(f"Table 3.5: {args.count} ellipsoid goals, seed {args.seed}, iDC from N = 20, eta 0.1")
    print(f"{'max evals':>9s} {'max_iter':>8s} | {'t [s]':>12s} {'cost':>12s} {'q_err(T)':>14s} "
          f"{'hit limit':>9s} {'ok':>3s} {'q_err(T) ok':>14s} | thesis (fmincon)")  # fmt: skip
    for evaluations, thesis in THESIS_3_5.items():
        max_iter = round(evaluations / EVALUATIONS_PER_STEP)
        options = PlannerOptions(
            segments=20,
            retry=[],
            goal_tolerance=0.1,
            solver_options={"max_iter": max_iter},
        )
        times, costs, errors, limited, converged = [], [], [], 0, []
        for goal in goals:
            start = time.perf_counter()
            result = plan_kinematic_problem(ELLIPSOIDS, START, goal, 1.0, options)
            times.append(time.perf_counter() - start)
            if result.iterations:
                costs.append(result.cost)
                errors.append(result.final_error)
                if result.success:
                    converged.append(result.final_error)
                limited += any("Iteration" in it["solver_status"] for it in result.iterations)
        print(
            f"{evaluations:9d} {max_iter:8d} | {mean_std(times):>12s} {mean_std(costs):>12s} "
            f"{mean_std(errors):>14s} {limited:6d}/{len(goals)} {len(converged):3d} "
            f"{mean_std(converged):>14s} | {thesis}",
            flush=True,
        )


if __name__ == "__main__":
    main()
