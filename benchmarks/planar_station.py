"""The planar station (RD-6): one 1 kHz controller tick, the closed loop's real-time factor,
trial times (and what 100 flip-up trials take), the experiments' success rates and the
estimator's error in closed loop, beside RD-6's targets and the thesis's hardware numbers.

Run: python benchmarks/planar_station.py [--trials 5] [--ticks 2000]
"""

import argparse
import dataclasses as dc
import statistics
import time

import numpy as np

from rolling_drake import experiments
from rolling_drake.config.station import TrialDraw
from rolling_drake.control.planar_designs import design_damping
from rolling_drake.diagrams import CONTROLLER_INPUTS, MakePlanarController, MakePlanarStation
from rolling_drake.diagrams.planar_station import SetPlanarStationInitialState
from rolling_drake.scenarios import LoadScenario


def controller_ticks(scenario, design, count: int) -> np.ndarray:
    """Wall times [s] of the controller diagram's 1 kHz update (estimator, rolling controller,
    task-space inverse dynamics) with the station's outputs at rest held at its inputs."""
    station = MakePlanarStation(scenario)
    s_context = station.CreateDefaultContext()
    SetPlanarStationInitialState(station, s_context, scenario)
    station.GetInputPort("arm.torque").FixValue(s_context, np.zeros(3))
    controller = MakePlanarController(scenario, design)
    context = controller.CreateDefaultContext()
    for name in CONTROLLER_INPUTS:
        value = station.GetOutputPort(name).Eval(s_context)
        controller.GetInputPort(name).FixValue(context, value)
    times = np.zeros(count)
    for k in range(count):
        context.SetTime((k + 1) * 1e-3)
        controller.GetInputPort("camera.capture_time").FixValue(context, [(k + 1) * 1e-3 - 4e-3])
        start = time.perf_counter()
        update = controller.EvalUniquePeriodicDiscreteUpdate(context)
        context.SetDiscreteState(update)
        times[k] = time.perf_counter() - start
    return times


def estimator_rms(log, exclude=(2.5, 2.7)) -> tuple[float, float]:
    """RMS of a closed-loop run's s_o and ds_o estimate errors after 0.2 s, leaving out the
    poke's window (an unmodelled impulse the filter only sees afterwards)."""
    keep = (log.t > 0.2) & ~((log.t >= exclude[0]) & (log.t < exclude[1]))
    e = log.estimate[keep] - log.object_state[keep]
    return float(np.sqrt(np.mean(e[:, 3] ** 2))), float(np.sqrt(np.mean(e[:, 8] ** 2)))


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=5)
    parser.add_argument("--ticks", type=int, default=2000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    scenario = LoadScenario("planar_station")
    design = design_damping(scenario)
    ticks = controller_ticks(scenario, design, args.ticks)[100:]  # after warm-up
    median, p99 = np.median(ticks) * 1e6, np.percentile(ticks, 99) * 1e6

    short = dc.replace(
        experiments.EXPERIMENTS["damping"].setup(scenario, design, TrialDraw()),
        duration=2.0,
        disturbance=None,
    )
    start = time.perf_counter()
    experiments.run_trial(scenario, design, short, TrialDraw(), closed_loop=True)
    realtime = short.duration / (time.perf_counter() - start)

    rows = {}
    for name in ("damping", "flip_up"):
        result = experiments.run_experiment(name, scenario, trials=args.trials, seed=args.seed)
        trial_times = [
            o["wall_time_s"] for loop in result.outcomes.values() for o in loop
        ]  # one closed- and one open-loop run per trial
        rows[name] = (result, 2 * statistics.mean(trial_times))
    flip, flip_trial = rows["flip_up"]
    damping = rows["damping"][0]
    nominal_seed = damping.draws[0].seed
    _, nominal = experiments.run_single_trial(
        "damping", scenario, design, TrialDraw(seed=nominal_seed), closed_loop=True
    )
    s_rms, ds_rms = estimator_rms(nominal)
    mismatch = [estimator_rms(log) for log in damping.logs["closed_loop"]]
    s_mis, ds_mis = (max(m[i] for m in mismatch) for i in range(2))

    print(f"\nPlanar station (RD-6), {args.trials} trial(s) per experiment, seed {args.seed}")
    print(f"{'quantity':<46}{'ours':>26}{'target / thesis':>34}")
    table = [
        (
            "controller tick (median / 99th pct)",
            f"{median:.0f} / {p99:.0f} us",
            "<= 500 / 900 us (thesis: C on QNX)",
        ),
        ("closed-loop station, real-time factor", f"{realtime:.2f}x", ">= 1.5x (for RD-9)"),
        (
            "100 flip-up trials, one process",
            f"{100 * flip_trial / 60:.1f} min",
            "<= 10 min",
        ),
        (
            "flip-up design (plan + TVLQR + LQR)",
            f"{flip.wall_time_s['design']:.1f} s",
            "thesis: chart switch, not timed",
        ),
    ]
    for name, (result, _) in rows.items():
        spec = experiments.EXPERIMENTS[name]
        table.append(
            (
                f"{name}: closed / open loop success",
                f"{100 * result.rate('closed_loop'):.0f} / {100 * result.rate('open_loop'):.0f} %",
                f">= {100 * spec.target_closed_loop:.0f} / <= {100 * spec.max_open_loop:.0f} %"
                + (" (hw 12/12, open overshot)" if name == "flip_up" else ""),
            )
        )
    table += [
        (
            "estimator RMS, default noise: s_o / ds_o",
            f"{s_rms:.2g} rad / {ds_rms:.2g} rad/s",
            "2e-3 rad / 0.05 rad/s",
        ),
        (
            "  the same with the trials' model mismatch",
            f"{s_mis:.2g} rad / {ds_mis:.2g} rad/s",
            "(worst trial; a bias from axes/CoM)",
        ),
    ]
    for name, ours, target in table:
        print(f"{name:<46}{ours:>26}{target:>34}")
    print(
        "(wall times on this 2-core machine, which other work may share; a trial is one "
        "closed- and one open-loop run; estimator errors in closed-loop damping runs after "
        "0.2 s, without the 0.2 s after the poke, which the filter does not model)"
    )


if __name__ == "__main__":
    main()
