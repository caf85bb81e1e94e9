"""Kinematic planner benchmarks: our numbers beside the thesis's (Ch. 3.8.1, 3.8.2, Tables 3.3,
3.4). Run: python benchmarks/kinematic_planning.py [--count 100] [--seed 20240] [--skip-random]

The random goals are drawn with numpy's default_rng(seed), uniform in
(0, -pi, 0, -pi, -pi) < q_goal < (pi, pi, pi, pi, pi), start (pi/2, 0, pi/2, 0, 0), eta = 0.1.
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

import numpy as np

from rolling_drake.geometry import Ellipsoid, Sphere
from rolling_drake.kinematics import RollingPair
from rolling_drake.planning import PlannerOptions, plan_kinematic_problem

PI = math.pi
SPHERES = RollingPair(object=Sphere(2.0), hand=Sphere(10.0))
ELLIPSOIDS = RollingPair(object=Ellipsoid(1, 1, 1.5), hand=Ellipsoid(3, 3, 5))
WORKED = {
    "3.8.1 sphere on sphere": (
        SPHERES,
        [1.5707963, 0.7853982, 1.5707963, 0.0, 0.0],
        [2.19, -2.3561945, 0.96, 0.7853982, 0.0],
        "4 it, 47 s, err 0.002, cost 5.3",
    ),
    "3.8.2 ellipsoids": (
        ELLIPSOIDS,
        [PI / 2, 0.0, PI / 2, 0.0, 0.0],
        [PI / 2, 0.0, PI / 4, -PI / 2, -PI / 4],
        "4 it, 61 s, err 0.003, cost 12.8",
    ),
}
THESIS_3_3 = {"spheres": "16 (9) s, err 0.045, cost 13 (6), 99 %",
              "ellipsoids": "17 (8) s, err 0.04, cost 12 (5.7), 99 %"}  # fmt: skip
THESIS_3_4 = {
    "tsc_object": "17 (13) s, err 0.059, cost 13.6, 99 %",
    "tsc_hand": "17 (8) s, err 0.04, cost 12, 99 %",
    "linear": "31 (54) s, err 0.24, cost 33, ? %",
    "stationary": "26 (29) s, err 0.21, cost 30, 91 %",
}
START = [PI / 2, 0.0, PI / 2, 0.0, 0.0]


VARIANTS = [("trapezoidal", True), ("trapezoidal", False), ("hermite_simpson", True)]


def _variant(collocation: str, correction: bool) -> str:
    return f"{collocation}{'' if correction else ' (iDC only)'}"


def random_goals(count: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    lo, hi = np.array([0, -PI, 0, -PI, -PI]), np.full(5, PI)
    return rng.uniform(lo, hi, size=(count, 5))


def run_set(pair, goals, options) -> dict:
    times, errors, costs, ok, statuses = [], [], [], 0, {}
    for g in goals:
        r = plan_kinematic_problem(pair, START, g, 1.0, options)
        times.append(r.solve_time_s)
        statuses[r.status] = statuses.get(r.status, 0) + 1
        if r.success:
            ok += 1
            errors.append(r.final_error)
            costs.append(r.cost)
    return {"times": times, "errors": errors, "costs": costs, "ok": ok, "statuses": statuses}


def fmt_set(s, n) -> str:
    sd = statistics.pstdev
    t = s["times"]
    e, c = s["errors"] or [math.nan], s["costs"] or [math.nan]
    return (
        f"{statistics.mean(t):.2f} ({sd(t):.2f}) s, median {statistics.median(t):.2f} s, "
        f"err {statistics.mean(e):.3g}, cost {statistics.mean(c):.3g} ({sd(c):.2g}), "
        f"{100.0 * s['ok'] / n:.0f} %  {s['statuses']}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--count", type=int, default=100, help="random goals per geometry")
    parser.add_argument("--seed", type=int, default=20240)
    parser.add_argument("--skip-random", action="store_true")
    parser.add_argument("--collocation", default="trapezoidal")
    args = parser.parse_args()

    print("Worked examples (Table 3.1 settings; ours | thesis); 'iDC only': without the")
    print("shooting correction, the thesis's algorithm")
    for name, (pair, qs, qg, thesis) in WORKED.items():
        for colloc, correction in VARIANTS:
            start = time.perf_counter()
            options = PlannerOptions(collocation=colloc, shooting_correction=correction)
            r = plan_kinematic_problem(pair, qs, qg, 1.0, options)
            wall = time.perf_counter() - start
            print(
                f"  {name:24s} {_variant(colloc, correction):25s} {r.status:10s} "
                f"{len(r.iterations)} it, {wall:.2f} s, err {r.final_error:.2g}, cost "
                f"{r.cost:.3g}, hand path {r.path_length_hand:.3g} | {thesis}"
            )
    if args.skip_random:
        return
    goals = random_goals(args.count, args.seed)
    print(f"\nTable 3.3: {args.count} random goals, seed {args.seed}, eta 0.1, {args.collocation}")
    for name, pair in (("spheres", SPHERES), ("ellipsoids", ELLIPSOIDS)):
        for correction in (True, False):
            options = PlannerOptions(
                goal_tolerance=0.1, collocation=args.collocation, shooting_correction=correction
            )
            s = run_set(pair, goals, options)
            label = f"{name} {'' if correction else '(iDC only)'}"
            print(f"  {label:21s} {fmt_set(s, len(goals))} | thesis {THESIS_3_3[name]}")
    print(f"\nTable 3.4: initial guesses, ellipsoids, same {args.count} goals")
    for guess in ("tsc_object", "tsc_hand", "linear", "stationary"):
        opts = PlannerOptions(goal_tolerance=0.1, initial_guess=guess, collocation=args.collocation)
        s = run_set(ELLIPSOIDS, goals, opts)
        print(f"  {guess:10s} {fmt_set(s, len(goals))} | thesis {THESIS_3_4[guess]}")


if __name__ == "__main__":
    main()
