"""Throughput of the rolling kinematics: single-state calls and vectorized batches.

Run: python benchmarks/kinematics.py [--batch N]

Targets (RD-1): single-state first_order <= 20 us per call; vectorized >= 1e6 states/s.
The thesis's MATLAB code evaluates symbolic-derived functions at roughly real-time simulation
rates and needs minutes of symbolic derivation per geometry pair; we also time building a pair
(symbolic differentiation + code generation) from scratch.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from rolling_drake.geometry import Ellipsoid, Sphere
from rolling_drake.kinematics import RollingPair


def _time_per_call(fn, min_time=0.3) -> float:
    n, elapsed = 1, 0.0
    while elapsed < min_time:
        n *= 4
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        elapsed = time.perf_counter() - t0
    return elapsed / n


def _time_batch(fn, repeats=5) -> float:
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def _measure(pair, rng, N):
    """(first_order s/call, second_order s/call, batch first states/s, batch second states/s)."""
    q = [1.2, 0.3, 1.4, -0.5, 0.4]
    w, alpha = [0.7, -1.1, 0.2], [0.3, 0.1, -0.2]
    t1 = _time_per_call(lambda: pair.first_order(q, w))
    t2 = _time_per_call(lambda: pair.second_order(q, w, alpha))
    Q = np.column_stack(
        [
            rng.uniform(0.5, 2.6, N),
            rng.uniform(-3, 3, N),
            rng.uniform(0.5, 2.6, N),
            rng.uniform(-3, 3, N),
            rng.uniform(-3, 3, N),
        ]
    )
    W, A = rng.normal(size=(N, 3)), rng.normal(size=(N, 3))
    b1 = _time_batch(lambda: pair.first_order_batch(Q, W))
    b2 = _time_batch(lambda: pair.second_order_batch(Q, W, A))
    return t1, t2, N / b1, N / b2


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=100_000, help="states per vectorized call")
    args = parser.parse_args(argv)
    rng = np.random.default_rng(0)
    builders = {
        "sphere/sphere": lambda: RollingPair(object=Sphere(1.0), hand=Sphere(3.0)),
        "ellipsoid/ellipsoid": lambda: RollingPair(
            object=Ellipsoid(1, 1, 1.5), hand=Ellipsoid(3, 3, 5)
        ),
    }
    print(
        f"{'pair':<22}{'build [s]':>10}{'1st µs/call':>13}{'2nd µs/call':>13}"
        f"{'1st batch st/s':>16}{'2nd batch st/s':>16}"
    )
    for name, build in builders.items():
        t0 = time.perf_counter()
        pair = build()
        build_time = time.perf_counter() - t0
        t1, t2, b1, b2 = _measure(pair, rng, args.batch)
        print(
            f"{name:<22}{build_time:>10.3f}{t1 * 1e6:>13.1f}{t2 * 1e6:>13.1f}{b1:>16.3g}{b2:>16.3g}"
        )
    print("\ntargets: first_order single <= 20 µs/call; vectorized >= 1e6 states/s")


if __name__ == "__main__":
    main()
