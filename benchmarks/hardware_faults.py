"""RD-6's damping experiment through LCM with injected faults (RD-9): for each fault, one trial
of `rolling-drake experiment damping --hardware` against `rolling-drake hardware-sim` through
`rolling-drake lcm-proxy` (driver bus -> proxy -> controller bus), and a table: success or the
named failure (a safe stop), when the controller went to its safe state and how old the arm
status was then, what the driver rejected, and whether the run's LCM log is intact (readable to
its end, the scenario first, every written event present).

The proxy forwards only the station's four channels, so the trials are judged by the camera,
as on a real rig. The simulator's kill is SIGKILL at --kill-after seconds of the controller's
run (wall); the camera blackout starts --blackout-after seconds after the proxy.

Run: python benchmarks/hardware_faults.py [--lockstep] [--relaxed] [--only NAME ...]
(--relaxed: status 250 ms, camera 250 ms, command timeout 50 ms instead of 5, 20, 10 ms, as CI;
--lockstep: the simulator waits for the commands, for hosts too slow for two 1 kHz processes.)
"""

import argparse
import dataclasses as dc
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from rolling_drake.scenarios import DumpScenario, LoadScenario

FAULTS = {
    "none": [],
    "drop 10 %": ["--drop", "0.1"],
    "delay 5 ms": ["--delay", "0.005"],
    "duplicate 10 %": ["--duplicate", "0.1"],
    "reorder 10 %": ["--reorder", "0.1"],
    "corrupt 10 %": ["--corrupt", "0.1"],
    "camera blackout 100 ms": ["--camera-blackout", "BLACKOUT", "0.1"],
    "simulator killed": [],
}


def _scenario(path: Path, relaxed: bool) -> Path:
    s = LoadScenario("planar_station")
    if relaxed:
        station = dc.replace(
            s.station,
            status_stale_limit=0.25,
            camera_stale_limit=0.25,
            lcm=dc.replace(s.station.lcm, command_timeout=0.05),
        )
        s = dc.replace(s, station=station)
    DumpScenario(s, path)
    return path


def _cli(*args):
    return [sys.executable, "-m", "rolling_drake.cli", *args]


def _log_intact(path: Path, result: dict) -> str:
    try:
        import lcm
    except ImportError:
        return "no lcm package"
    try:
        events = list(lcm.EventLog(str(path), "r"))
    except (OSError, ValueError) as e:
        return f"unreadable: {e}"
    hardware = result.get("hardware", {})
    if not events or events[0].channel != "ROLLING_DRAKE_SCENARIO":
        return "no scenario first"
    if len(events) != hardware.get("lcm_log_events") or hardware.get("lcm_log_errors"):
        return f"{len(events)} of {hardware.get('lcm_log_events')} events"
    return f"yes ({len(events)} events)"


def run_fault(name, flags, scenario, work: Path, args, port: int) -> dict:
    driver_url = f"udpm://239.255.76.67:{port}?ttl=0"
    controller_url = f"udpm://239.255.76.67:{port + 1}?ttl=0"
    out_dir = work / name.replace(" ", "_").replace("%", "pct")
    sim_args = ["hardware-sim", str(scenario), "--lcm-url", driver_url]
    sim = subprocess.Popen(
        _cli(*sim_args, *(["--lockstep"] if args.lockstep else [])),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    flags = [str(args.blackout_after) if f == "BLACKOUT" else f for f in flags]
    proxy = subprocess.Popen(
        _cli("lcm-proxy", "--from", driver_url, "--to", controller_url, "--seed", "1", *flags),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    start = time.monotonic()
    experiment = subprocess.Popen(
        _cli(
            "experiment",
            "damping",
            "--hardware",
            "--lcm-url",
            controller_url,
            "--scenario",
            str(scenario),
            "--trials",
            "1",
            "--output-dir",
            str(out_dir),
            "--no-animation",
        ),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    killed = False
    try:
        while experiment.poll() is None:
            if (
                name == "simulator killed"
                and not killed
                and time.monotonic() - start > args.kill_after
            ):
                sim.send_signal(signal.SIGKILL)
                killed = True
            if time.monotonic() - start > args.timeout:
                experiment.send_signal(signal.SIGINT)
                break
            time.sleep(0.05)
        e_out, e_err = experiment.communicate(timeout=60)
    finally:
        for process in (proxy, sim):
            if process.poll() is None:
                process.send_signal(signal.SIGTERM)
        p_out, _ = proxy.communicate(timeout=30)
        sim.communicate(timeout=30)
    row = {"fault": name, "exit": experiment.returncode, "proxy": p_out.strip().splitlines()[-1:]}
    result_path = out_dir / "result.json"
    if not result_path.exists():
        row["outcome"] = f"no result: {e_err.strip().splitlines()[-1:]}"
        row["log"] = (
            _log_intact(out_dir / "hardware.lcmlog", {})
            if (out_dir / "hardware.lcmlog").exists()
            else "none"
        )
        return row
    result = json.loads(result_path.read_text())
    outcomes = result["closed_loop"]["outcomes"]
    if not outcomes:
        row["outcome"] = result["status"]
    else:
        o = outcomes[0]
        safety = o["safety"]
        trip = safety["safe_mode_trips"][0] if safety["safe_mode_trips"] else None
        row.update(
            outcome="success" if o["success"] else o["failure_reason"],
            judged_by=o["judged_by"],
            safe_at_s=trip["time_s"] if trip else None,
            status_age_at_safe_s=trip["status_age_s"] if trip else None,
            rejected=safety["commands_rejected"],
            driver_states=[f"{d['state']}:{d['reason']}" for d in safety["driver_states"]],
            amplitude_at_2s=o.get("amplitude_at_2s"),
            amplitude_at_4_5s=o.get("amplitude_at_4.5s"),
        )
    row["log"] = _log_intact(out_dir / "hardware.lcmlog", result)
    row["limits"] = result["hardware"]["limits"]
    return row


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--lockstep", action="store_true")
    parser.add_argument("--relaxed", action="store_true")
    parser.add_argument("--only", nargs="+", choices=sorted(FAULTS), metavar="FAULT")
    parser.add_argument("--kill-after", type=float, default=12.0, help="[s] wall")
    parser.add_argument("--blackout-after", type=float, default=10.0, help="[s] wall")
    parser.add_argument("--timeout", type=float, default=240.0, help="[s] per fault")
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix="hardware_faults_"))
    scenario = _scenario(work / "scenario.yaml", args.relaxed)
    port = 21000 + os.getpid() % 5000 * 2
    rows = []
    for i, (name, flags) in enumerate(FAULTS.items()):
        if args.only and name not in args.only:
            continue
        row = run_fault(name, flags, scenario, work, args, port + 2 * i)
        rows.append(row)
        print(json.dumps(row), flush=True)
    print("\n| fault | outcome | safe at [s] | status age then [ms] | rejected | log intact |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        age = r.get("status_age_at_safe_s")
        age = "-" if age is None else f"{1e3 * age:.0f}"
        safe = "-" if r.get("safe_at_s") is None else f"{r['safe_at_s']:.3f}"
        print(
            f"| {r['fault']} | {r.get('outcome')} | {safe} | {age} | "
            f"{r.get('rejected', '-')} | {r['log']} |"
        )
    print(f"(outputs in {work}; limits {rows[0].get('limits') if rows else '-'})")


if __name__ == "__main__":
    main()
