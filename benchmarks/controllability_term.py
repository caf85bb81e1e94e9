"""The planner's optional controllability term (RD-4 item 5, beyond the thesis): plans of a
near-degenerate task with and without it, and how TVLQR recovers each from perturbations.

Run: python benchmarks/controllability_term.py [--weights 0 1e-4 3e-4 1e-3] [--directions 10]

Tasks (T = 1 s, start (pi/2, 0, pi/2, 0, 0)):
  * equator: unit sphere on a radius-3 sphere, goal = where the Fig 3.3 equator roll ends. The
    Eq 3.5 optimum is that roll itself, whose linearization has rank 4 (Eq 3.13): TVLQR cannot
    remove errors along the missing direction (Fig 3.9(a): 0.158 -> 0.08).
  * 3.8.2: the thesis's ellipsoid task (full rank, lambda_min ~ 0.02 without the term).
For each weight c of c tr(W^-1): the plan (status, time, Eq 3.5 cost), the Gramian of the
re-simulated nominal (rank, lambda_min, tr W^-1) and the TVLQR closed-loop final error
(Table 3.2 weights, |Omega| <= 30) from the Fig 3.9 perturbation (|eps| = 0.158) and from
`--directions` random directions (seed 7) at |eps| = 0.158 and 0.04: median and max (inf: the
run left the chart, listed below the row).
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from rolling_drake.control import TvlqrOptions, simulate_nominal
from rolling_drake.geometry import Ellipsoid, Sphere
from rolling_drake.kinematics import RollingPair
from rolling_drake.planning import PlannerOptions, plan_kinematic_problem
from rolling_drake.systems import KinematicRollingPlant
from rolling_drake.workflows import closed_loop_recovery

PI = math.pi
START = [PI / 2, 0.0, PI / 2, 0.0, 0.0]
TASKS = {
    "equator": (
        RollingPair(object=Sphere(1.0), hand=Sphere(3.0)),
        [PI / 2, PI, PI / 2, -PI / 3, 0],
    ),
    "3.8.2": (
        RollingPair(object=Ellipsoid(1, 1, 1.5), hand=Ellipsoid(3, 3, 5)),
        [PI / 2, 0.0, PI / 4, -PI / 2, -PI / 4],
    ),
}
FIG_3_9 = np.array([0.1, 0.05, -0.05, -0.1, 0.0])
TABLE_3_2 = TvlqrOptions(Q=[100.0] * 5, R=[0.1] * 2, Qf=[1e5] * 5, command_limits=[30.0] * 2)


def perturbations(directions: int) -> np.ndarray:
    rng = np.random.default_rng(7)
    d = rng.normal(size=(directions, 5))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    size = np.linalg.norm(FIG_3_9)
    return np.vstack([FIG_3_9, size * d, 0.25 * size * d])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--weights", type=float, nargs="+", default=[0.0, 1e-4, 3e-4, 1e-3])
    parser.add_argument("--directions", type=int, default=10)
    parser.add_argument("--tasks", nargs="+", default=list(TASKS), choices=list(TASKS))
    args = parser.parse_args()
    eps = perturbations(args.directions)
    k = args.directions
    print(
        f"{'task':8s} {'c':>7s} {'status':10s} {'plan s':>6s} {'cost':>6s} {'rank':>4s} "
        f"{'l_min':>8s} {'tr W^-1':>8s} {'Fig3.9':>8s} {'med .158':>8s} {'max .158':>8s} "
        f"{'med .04':>8s} {'max .04':>8s}"
    )
    for name in args.tasks:
        pair, goal = TASKS[name]
        for c in args.weights:
            tick = time.perf_counter()
            plan = plan_kinematic_problem(
                pair, START, goal, 1.0, PlannerOptions(controllability_weight=c)
            )
            wall = time.perf_counter() - tick
            if not len(plan.t):
                print(f"{name:8s} {c:7.0e} {plan.status:10s} {wall:6.2f}  {plan.message}")
                continue
            nominal = simulate_nominal(
                KinematicRollingPlant(pair), np.array(START), plan.omega_trajectory, 1.0
            )
            report = closed_loop_recovery(
                lambda pair=pair: KinematicRollingPlant(pair), nominal, eps, TABLE_3_2
            )
            g, f = report.gramian, report.final_errors
            big, small = f[1 : 1 + k], f[1 + k :]
            print(
                f"{name:8s} {c:7.0e} {plan.status:10s} {wall:6.2f} {plan.cost:6.2f} "
                f"{g['gramian_rank']:4d} {g['gramian_min_eigenvalue']:8.1e} "
                f"{g['gramian_trace_inverse']:8.2g} {f[0]:8.1e} {np.median(big):8.1e} "
                f"{big.max():8.1e} {np.median(small):8.1e} {small.max():8.1e}",
                flush=True,
            )
            for i, message in report.failures.items():
                print(f"    run {i} (|eps| = {report.initial_errors[i]:.3g}) failed: {message}")
    print(
        "Thesis (Fig 3.9, Table 3.2): equator roll 0.158 -> ~0.08 (rank 4); 3.8.2 plan -> 0.0004."
    )


if __name__ == "__main__":
    main()
