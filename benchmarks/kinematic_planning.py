"""Kinematic planner benchmarks: our numbers beside the thesis's (Ch. 3.8.1, 3.8.2, Tables 3.3,
3.4). Run: python benchmarks/kinematic_planning.py [--count 100] [--seed 20240] [--skip-random]
[--workers N]

Tables 3.3 and 3.4 run as the built-in batch studies table_3_3 and table_3_4 (rolling_drake.batch,
on a process pool of --workers, stored under --output-dir): the random goals are drawn by the
library's sampler (batch.table_3_3_goals: numpy's default_rng(seed), uniform in
(0, -pi, 0, -pi, -pi) < q_goal < (pi, pi, pi, pi, pi)), start (pi/2, 0, pi/2, 0, 0), eta = 0.1.
"""

from __future__ import annotations

import argparse
import math
import statistics
import tempfile
import time

import yaml

from rolling_drake import batch
from rolling_drake.batch.jobs import TABLE_3_3_START, table_3_3_goals
from rolling_drake.batch.study import BUILTIN_STUDY_DIR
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
START = list(TABLE_3_3_START)
# The Table 3.3 draw (benchmarks/evaluation_limits.py uses it too).
random_goals = table_3_3_goals


VARIANTS = [("trapezoidal", True), ("trapezoidal", False), ("hermite_simpson", True)]


def _variant(collocation: str, correction: bool) -> str:
    return f"{collocation}{'' if correction else ' (iDC only)'}"


def study(name: str, count: int, seed: int, collocation: str, corrections=(True,)):
    """A built-in study with count goals, the seed, the collocation and the corrections."""
    data = yaml.safe_load((BUILTIN_STUDY_DIR / f"{name}.yaml").read_text())
    data["seed"] = seed
    data["axes"]["random_goals"]["count"] = count
    data["axes"]["planner.collocation"] = [collocation]
    data["axes"]["planner.shooting_correction"] = list(corrections)
    return batch.LoadStudy(data=yaml.safe_dump(data, sort_keys=False))


def run_sets(s, workers: int | None, root: str) -> dict:
    """Runs a study; its records as sets keyed by (pair or guess, correction)."""
    result = batch.run_study(s, workers=workers, output_dir=f"{root}/{s.name}")
    sets: dict = {}
    for r in result.records:
        a = r["axes"]
        what = a.get("planner.initial_guess") or a["pair"]["object"]["shape"]
        key = (what, a["planner.shooting_correction"])
        d = sets.setdefault(key, {"times": [], "errors": [], "costs": [], "ok": 0, "n": 0,
                                  "statuses": {}})  # fmt: skip
        m = r["metrics"]
        d["n"] += 1
        d["times"].append(m.get("solve_time_s") or math.nan)
        d["statuses"][r["status"]] = d["statuses"].get(r["status"], 0) + 1
        if r["success"]:
            d["ok"] += 1
            d["errors"].append(m["final_error"])
            d["costs"].append(m["cost"])
    return sets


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
    parser.add_argument("--workers", type=int, help="process-pool workers (default: the cores)")
    parser.add_argument("--output-dir", help="where the studies are stored (default: a temp dir)")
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
    root = args.output_dir or tempfile.mkdtemp(prefix="rolling_drake_kinematic_planning_")
    n, seed, colloc = args.count, args.seed, args.collocation
    print(f"\nTable 3.3: {n} random goals, seed {seed}, eta 0.1, {colloc} (studies in {root})")
    sets = run_sets(study("table_3_3", n, seed, colloc, (True, False)), args.workers, root)
    for name, shape in (("spheres", "sphere"), ("ellipsoids", "ellipsoid")):
        for correction in (True, False):
            label = f"{name} {'' if correction else '(iDC only)'}"
            s = sets[(shape, correction)]
            print(f"  {label:21s} {fmt_set(s, s['n'])} | thesis {THESIS_3_3[name]}")
    print(f"\nTable 3.4: initial guesses, ellipsoids, same {n} goals")
    sets = run_sets(study("table_3_4", n, seed, colloc), args.workers, root)
    for guess in ("tsc_object", "tsc_hand", "linear", "stationary"):
        s = sets[(guess, True)]
        print(f"  {guess:10s} {fmt_set(s, s['n'])} | thesis {THESIS_3_4[guess]}")


if __name__ == "__main__":
    main()
