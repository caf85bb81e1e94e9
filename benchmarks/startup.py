"""CLI start-up: `rolling-drake kinematics sphere_equator_roll` (microseconds of work) against a
bare `import pydrake.systems.framework`, medians of repeated runs (RD-10 target: <= 2.5x)."""

import argparse
import statistics
import subprocess
import sys
import time


def _median_wall(argv, runs: int) -> float:
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        subprocess.run(argv, check=True, stdout=subprocess.DEVNULL)
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=7)
    args = parser.parse_args(argv)
    bare = _median_wall([sys.executable, "-c", "import pydrake.systems.framework"], args.runs)
    cli = _median_wall(
        [sys.executable, "-m", "rolling_drake.cli", "kinematics", "sphere_equator_roll"], args.runs
    )
    ratio = cli / bare
    print(f"{'command':<52}{'median wall [s]':>16}")
    print(f"{'python -c import pydrake.systems.framework':<52}{bare:>16.3f}")
    print(f"{'rolling-drake kinematics sphere_equator_roll':<52}{cli:>16.3f}")
    verdict = "met" if ratio <= 2.5 else "not met"
    print(f"ratio {ratio:.2f} (target <= 2.5: {verdict}; before RD-10: 4.5)")


if __name__ == "__main__":
    main()
