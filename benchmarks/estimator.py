"""ContactEstimator benchmark: RMS estimate errors of s_o and ds_o against simulated truth, beside
RD-6's targets, and the per-tick time of the estimator's 1 kHz update.

Truth: the planar_station object rocking on a rocking plate for 2.5 s from s_o = pi/2 + 0.3
(tests/estimator_streams.py); streams: 2^18-count encoders with filtered-difference velocities,
the 250 Hz camera with the station's default noise (0.2 mm, 0.003 rad), 4 ms latency and 1 %
drops. Errors are RMS after a 0.2 s settling time, over `--seeds` noise seeds (mean and worst).
Tick times: one update (EvalUniquePeriodicDiscreteUpdate + SetDiscreteState) on this machine.

Run: PYTHONPATH=. python benchmarks/estimator.py [--seeds N]
"""

import argparse
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from estimator_streams import (  # noqa: E402
    CURVE,
    rms_errors,
    rocking_truth,
    run_estimator,
    sensor_streams,
)

from rolling_drake.dynamics.planar_curve import PlanarRollingModel  # noqa: E402
from rolling_drake.estimation import planar_contact_coordinates  # noqa: E402
from rolling_drake.scenarios import LoadScenario  # noqa: E402
from rolling_drake.systems import ContactEstimator  # noqa: E402
from rolling_drake.systems.contact_estimator import (  # noqa: E402
    hand_state_from_joints,
    object_pose_s_from_table,
    station_rolling_model,
)

TARGET_S, TARGET_DS = 2e-3, 0.05


def differenced_camera(station, truth, streams, settle=0.2):
    """RMS errors of s_o from each new frame (at its capture time) and of ds_o from
    differencing consecutive frames: what the filter replaces."""
    model = station_rolling_model(station, CURVE)
    links = station.arm.link_lengths
    home_pose, _ = hand_state_from_joints(links, (0.0, 0.0), station.arm.home_positions, (0, 0, 0))
    home = (home_pose[1], home_pose[2])
    new = np.flatnonzero(np.diff(streams.capture, prepend=0.0) > 0)
    t_c, s_m = [], []
    for k in new:
        kc = int(round(streams.capture[k] * 1000.0))
        hand, _ = hand_state_from_joints(links, home, streams.q[kc], (0, 0, 0))
        pose_s = object_pose_s_from_table(streams.pose[k], home)
        (s, _), _ = planar_contact_coordinates(model, pose_s, hand)
        t_c.append(streams.capture[k])
        s_m.append(s)
    t_c, s_m = np.array(t_c), np.array(s_m)
    idx = np.round(t_c * 1000.0).astype(int)
    keep = t_c >= settle
    e_s = s_m[keep] - truth.x[idx[keep], 3]
    rate = np.diff(s_m) / np.diff(t_c)
    mid = np.round(0.5 * (t_c[1:] + t_c[:-1]) * 1000.0).astype(int)
    e_ds = rate[t_c[1:] >= settle] - truth.x[mid[t_c[1:] >= settle], 8]
    return math.sqrt(np.mean(e_s**2)), math.sqrt(np.mean(e_ds**2))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5, help="noise seeds (default 5)")
    args = parser.parse_args()
    station = LoadScenario("planar_station").station
    truth = rocking_truth(station)
    fast = rocking_truth(station, plate_amplitude=0.1)
    nominal = station_rolling_model(station, CURVE)
    heavier_model = PlanarRollingModel(
        CURVE, nominal.mass, 1.05 * nominal.inertia, nominal.gravity, nominal.mu_s
    )
    cases = {
        "filter (default)": (truth, {}),
        "filter, fast roll": (fast, {}),
        "filter, no latency compensation": (truth, {"compensate_latency": False}),
        "filter, model inertia +5 %": (truth, {"model": heavier_model}),
    }
    rows, ticks = [], []
    for label, (tr, options) in cases.items():
        errors = []
        for seed in range(args.seeds):
            streams = sensor_streams(station, tr, seed=seed)
            model = options.get("model", CURVE)
            kwargs = {k: v for k, v in options.items() if k != "model"}
            states, _, tick = run_estimator(ContactEstimator(station, model, **kwargs), tr, streams)
            errors.append(rms_errors(tr, states))
            if label == "filter (default)":
                new = np.diff(streams.capture, prepend=0.0) > 0
                ticks.append((tick, new))
        errors = np.array(errors)
        rows.append((label, errors.mean(axis=0), errors.max(axis=0)))
    diffs = np.array(
        [
            differenced_camera(station, truth, sensor_streams(station, truth, seed=s))
            for s in range(args.seeds)
        ]
    )
    rows.append(("camera alone (frame s_o, differenced)", diffs.mean(axis=0), diffs.max(axis=0)))

    print(f"ContactEstimator RMS errors after 0.2 s, {args.seeds} seeds (mean / worst)")
    print(f"{'case':40s} {'s_o [rad]':>21s} {'ds_o [rad/s]':>21s}")
    print(f"{'RD-6 target (default noise)':40s} {TARGET_S:>21.1e} {TARGET_DS:>21.3f}")
    for label, mean, worst in rows:
        print(
            f"{label:40s} {mean[0]:>10.2e} / {worst[0]:<8.2e} {mean[1]:>10.4f} / {worst[1]:<8.4f}"
        )
    print("\nTick time [us] (target: well under 300; the controller loop runs at 1 kHz);")
    print("wall clock, and CPU time (this thread only: leaves out preemption on a shared machine)")
    print(f"{'ticks':28s} {'median':>8s} {'p99':>8s} {'cpu med':>8s} {'cpu p99':>8s} {'count':>7s}")
    groups = (
        ("all", np.concatenate([t for t, _ in ticks])),
        ("with a new camera frame", np.concatenate([t[n] for t, n in ticks])),
        ("prediction only", np.concatenate([t[~n] for t, n in ticks])),
    )
    for label, values in groups:
        wall, cpu = values[:, 0] * 1e6, values[:, 1] * 1e6
        print(
            f"{label:28s} {np.median(wall):8.1f} {np.percentile(wall, 99):8.1f} "
            f"{np.median(cpu):8.1f} {np.percentile(cpu, 99):8.1f} {len(values):7d}"
        )


if __name__ == "__main__":
    main()
