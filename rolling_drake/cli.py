"""The `rolling-drake` command: parse the arguments, call one workflow, print its summary.

Everything a command does is a function in rolling_drake.workflows (see there); this module
only maps arguments to that call and the result's status to the exit code: 0 done; 1 ran but
did not succeed (a plan that did not converge, a stabilization that did not stabilize, Ctrl-C;
the status is in result.json); 2 bad input (one line on stderr, before any work where the input
is wrong on its face); 3 an internal error (one line; ROLLING_DRAKE_DEBUG=1 shows the traceback).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
from collections.abc import Sequence
from pathlib import Path

EXIT_NOT_SUCCESSFUL = 1
EXIT_BAD_INPUT = 2
EXIT_INTERNAL_ERROR = 3
DEMO_OUTPUT_DIR = Path("rolling_drake_out") / "demo"


class _ArgumentParser(argparse.ArgumentParser):
    def error(self, message: str):  # one line on stderr, exit code 2 (argparse's own code)
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _progress(line: str) -> None:
    print(line, flush=True)


def _load(args):
    from rolling_drake.scenarios import LoadScenario

    return LoadScenario(args.scenario)


def _write(args, result, out) -> int:
    written = result.write(out, animation=not args.no_animation)
    if out.cleaned:
        print(
            f"rolling-drake: removed {len(out.cleaned)} file(s) of an earlier run from {out.path}",
            file=sys.stderr,
        )
    print(result.summary())
    print(f"wrote {', '.join(written['artifacts'])} to {out.path}")
    for name, error in written.get("artifacts_failed", {}).items():
        print(f"rolling-drake: could not write {name}: {error}", file=sys.stderr)
    return 0 if result.success else EXIT_NOT_SUCCESSFUL


@contextlib.contextmanager
def _claim(args, default: Path, protect=()):
    """The output directory, checked and locked for the whole run (an earlier run's files are
    removed when the result is written)."""
    from rolling_drake.workflows import OutputDirectory

    out_path = Path(args.output_dir) if args.output_dir else default
    with OutputDirectory(out_path, protect=protect) as out:
        yield out


def _cmd_demo(args) -> int:
    from rolling_drake import workflows

    with _claim(args, DEMO_OUTPUT_DIR) as out:
        return _write(args, workflows.demo(progress=_progress), out)


def _cmd_simulate(args) -> int:
    from rolling_drake import workflows

    scenario = _load(args)
    with _claim(args, workflows.default_output_dir("simulate", scenario.name)) as out:
        result = workflows.simulate(scenario, duration=args.duration, progress=_progress)
        return _write(args, result, out)


def _cmd_plan(args) -> int:
    from rolling_drake import workflows

    scenario = _load(args)
    with _claim(args, workflows.default_output_dir("plan", scenario.name)) as out:
        return _write(args, workflows.plan(scenario, progress=_progress), out)


def _cmd_stabilize(args) -> int:
    from rolling_drake import workflows

    scenario = _load(args)
    if args.plan is not None:
        workflows.check_saved_plan(scenario, args.plan)
    protect = [args.plan] if args.plan is not None else []
    default = workflows.default_output_dir("stabilize", scenario.name)
    with _claim(args, default, protect=protect) as out:
        result = workflows.stabilize(
            scenario, args.plan, perturbation=args.perturbation, progress=_progress
        )
        return _write(args, result, out)


def _cmd_experiment(args) -> int:
    from rolling_drake import experiments, workflows
    from rolling_drake.errors import ScenarioError
    from rolling_drake.experiments.definitions import HYBRID_EXPERIMENTS
    from rolling_drake.scenarios import LoadScenario

    runner = HYBRID_EXPERIMENTS.get(args.name)
    if runner is None:
        experiments.experiment_spec(args.name)  # an unknown name is bad input before any work
    if args.sequence is not None and runner is None:
        raise ScenarioError(f"--sequence: only for {', '.join(HYBRID_EXPERIMENTS)}")
    if args.lcm_url is not None and not args.hardware:
        from rolling_drake.errors import OptionsError

        raise OptionsError("--lcm-url", "only with --hardware")
    if args.hardware and args.name not in ("damping", "flip_up"):
        from rolling_drake.errors import OptionsError

        raise OptionsError("--hardware", f"runs damping and flip_up, not {args.name}")
    scenario = LoadScenario(args.scenario)
    default = workflows.default_output_dir("experiment", args.name)
    if args.hardware:
        from rolling_drake.experiments.hardware import LOG_NAME, run_hardware_experiment

        with _claim(args, default) as out:
            out.clean()  # the earlier run's files (its LCM log too) before this run's log
            result = run_hardware_experiment(
                args.name,
                scenario,
                trials=args.trials,
                seed=args.seed,
                lcm_url=args.lcm_url,
                log=out.path / LOG_NAME,
                progress=_progress,
            )
            return _write(args, result, out)
    with _claim(args, default) as out:
        if runner is not None:
            result = runner(scenario, trials=args.trials, seed=args.seed,
                            sequence=args.sequence or "cheapest", progress=_progress)  # fmt: skip
        else:
            result = experiments.run_experiment(
                args.name, scenario, trials=args.trials, seed=args.seed, progress=_progress
            )
        return _write(args, result, out)


def _cmd_batch(args) -> int:
    from rolling_drake import batch

    if args.list:
        for name in batch.BuiltinStudyNames():
            print(name)
        return 0
    if args.study is None:
        raise batch.StudyError("STUDY: give a study file or a built-in study (see --list)")
    for flag, value in (("--workers", args.workers), ("--dask-local", args.dask_local)):
        if value is not None and value < 1:
            raise batch.StudyError(f"{flag}: at least 1 worker, got {value}")
    result = batch.run_study(
        batch.LoadStudy(args.study),
        workers=args.workers,
        dask_local=args.dask_local,
        scheduler=args.scheduler,
        output_dir=args.output_dir,
        resume=args.resume,
        progress=batch.StudyProgress(),
    )
    print(result.summary())
    print(f"wrote index.jsonl, jobs/, summary.json, summary.md to {result.output_dir}")
    return 0 if result.success else EXIT_NOT_SUCCESSFUL


def _cmd_hardware_sim(args) -> int:
    import functools

    from rolling_drake.experiments.hardware import hardware_trial_setup
    from rolling_drake.scenarios import LoadScenario
    from rolling_drake.workflows.hardware_sim import hardware_sim

    # SIGTERM ends the run cleanly (the workflow's own handler, inside its loop); outside the
    # loop (before it starts, while the summary is printed) it must not kill the process.
    signal.signal(signal.SIGTERM, lambda *_: None)
    scenario = LoadScenario(args.scenario)
    result = hardware_sim(
        scenario,
        lcm_url=args.lcm_url,
        duration=args.duration,
        realtime_rate=args.realtime_rate,
        lockstep=args.lockstep,
        log=args.log,
        trial_setup=functools.partial(hardware_trial_setup, scenario),
        progress=_progress,
    )
    print(result.summary())
    return 0 if result.success else EXIT_NOT_SUCCESSFUL


def _cmd_lcm_proxy(args) -> int:
    from rolling_drake.scenarios import LoadScenario
    from rolling_drake.workflows.lcm_proxy import ProxyFaults, lcm_proxy

    start, length = args.camera_blackout if args.camera_blackout else (0.0, 0.0)
    faults = ProxyFaults(
        drop=args.drop,
        corrupt=args.corrupt,
        duplicate=args.duplicate,
        reorder=args.reorder,
        delay=args.delay,
        camera_blackout_start=start,
        camera_blackout_length=length,
        seed=args.seed,
    )
    result = lcm_proxy(
        LoadScenario(args.scenario),
        args.from_url,
        args.to_url,
        faults,
        duration=args.duration,
        progress=_progress,
    )
    print(result.summary())
    return 0


def _cmd_replay(args) -> int:
    from rolling_drake import workflows
    from rolling_drake.experiments import experiment_spec
    from rolling_drake.workflows.replay import load_replay_log, replay, select_trials

    log = load_replay_log(args.log)  # a log that cannot be replayed is bad input before any work
    select_trials(log, args.trial)
    default = workflows.default_output_dir("replay", Path(args.log).stem)

    def design(name, scenario):  # the run's design, as `experiment NAME` makes it
        return experiment_spec(name).design(scenario, _progress)

    with _claim(args, default, protect=[args.log]) as out:
        result = replay(log, design=design, trial=args.trial, progress=_progress)
        return _write(args, result, out)


def _cmd_kinematics(args) -> int:
    from rolling_drake.workflows.inspect import kinematics

    print(kinematics(_load(args)).summary())
    return 0


def _cmd_scenarios(args) -> int:
    from rolling_drake.workflows.inspect import list_scenarios

    print(list_scenarios().summary())
    return 0


def _make_parser() -> argparse.ArgumentParser:
    parser = _ArgumentParser(
        prog="rolling-drake",
        description="Exact rolling contact between smooth rigid bodies, on Drake.",
        epilog="SCENARIO is a YAML file holding one scenario or a built-in name "
        "(see `rolling-drake scenarios`). Exit codes: 0 done, 1 ran but did not succeed "
        "(see result.json's status), 2 bad input, 3 internal error.",
    )
    commands = parser.add_subparsers(
        dest="command", metavar="COMMAND", parser_class=_ArgumentParser
    )
    commands.required = True

    def output_dir(p, default: str):
        p.add_argument(
            "--output-dir",
            metavar="DIR",
            help=f"where to write results (default {default}); an existing directory must be "
            "empty or hold an earlier rolling-drake run, whose files are removed first",
        )

    def no_animation(p):
        p.add_argument(
            "--no-animation", action="store_true", help="do not write the Meshcat animation.html"
        )

    demo = commands.add_parser(
        "demo",
        help="plan the Sec 3.8.2 ellipsoid task, stabilize it from the Fig 3.9 perturbation, "
        "write the report",
        description="Plans the Sec 3.8.2 task (an ellipsoid (1, 1, 1.5) on an ellipsoid (3, 3, "
        "5), built-in scenario ellipsoid_on_ellipsoid), stabilizes the plan by TVLQR (Table "
        "3.2) from the Fig 3.9 perturbation and writes the report with the thesis's numbers "
        "beside ours: the plan in plan/, result.json, stabilization.png, trajectory.npz, "
        "animation.html, scenario.yaml.",
    )
    output_dir(demo, f"./{DEMO_OUTPUT_DIR}/")
    no_animation(demo)
    demo.set_defaults(run=_cmd_demo)

    simulate = commands.add_parser(
        "simulate",
        help="simulate a kinematic or a dynamic scenario (one with object_inertia)",
        description="Simulates SCENARIO. Kinematic scenarios integrate the prescribed omega_rel; "
        "dynamic ones (with object_inertia) integrate the rolling dynamics under gravity and "
        "the hand's acceleration. A run that reaches a chart boundary, loses contact or leaves "
        "the friction cone stops there with a named event in result.json. Long runs print "
        "progress; Ctrl-C stops and keeps what was computed.",
    )
    simulate.add_argument("scenario", metavar="SCENARIO")
    simulate.add_argument(
        "--duration", type=float, metavar="S", help="override the scenario's duration [s]"
    )
    output_dir(simulate, "./rolling_drake_out/simulate-SCENARIO/")
    no_animation(simulate)
    simulate.set_defaults(run=_cmd_simulate)

    plan = commands.add_parser(
        "plan",
        help="plan the scenario's task (kinematic: q_start to q_goal; dynamic: initial to goal)",
        description="Plans SCENARIO: kinematic scenarios with the iDC planner (Ch. 3.6, the "
        "scenario's `planner` options), dynamic ones with `goal` with the dynamic planner (Ch. "
        "5.7, `dynamic_planner`). Writes result.json (status, final error, iterations), "
        "trajectory.npz, plan.png, scenario.yaml and animation.html; exits 1 when the plan "
        "did not converge (the status says why). Ctrl-C keeps the best finished iteration.",
    )
    plan.add_argument("scenario", metavar="SCENARIO")
    output_dir(plan, "./rolling_drake_out/plan-SCENARIO/")
    no_animation(plan)
    plan.set_defaults(run=_cmd_plan)

    stabilize = commands.add_parser(
        "stabilize",
        help="Gramian and TVLQR about a nominal; open and closed loop from a perturbed start",
        description="Stabilizes a nominal by TVLQR. Kinematic scenarios (Ch. 3.7.4): the "
        "saved plan --plan (checked against SCENARIO), else a fresh plan (written to "
        "DIR/plan/) when the scenario has a `planner` block or no omega_rel, else the "
        "scenario's omega_rel from q_start. Dynamic scenarios (Ch. 5.8): a fresh plan to the "
        "scenario's goal. Reports the Gramian metrics and the open- and closed-loop final "
        "errors from q_nom(0) + perturbation (Fig 3.9); the status is stabilized, "
        "rank_deficient, not_stabilized, plan_failed or interrupted.",
    )
    stabilize.add_argument("scenario", metavar="SCENARIO")
    stabilize.add_argument(
        "--perturbation",
        type=float,
        nargs="+",
        metavar="E",
        help="the initial error, one value per state (default: the scenario's perturbation, "
        "else Fig 3.9's 0.1 0.05 -0.05 -0.1 0)",
    )
    stabilize.add_argument(
        "--plan", metavar="PLAN_DIR", help="a `plan` output directory to use as the nominal"
    )
    output_dir(stabilize, "./rolling_drake_out/stabilize-SCENARIO/")
    no_animation(stabilize)
    stabilize.set_defaults(run=_cmd_stabilize)

    experiment = commands.add_parser(
        "experiment",
        help="run a station experiment (damping, flip_up, throw_catch, throw_catch_balance): "
        "trials open and closed loop",
        description="Runs a planar-station experiment of the thesis (Ch. 5.9): designs it once "
        "(plans and gains), then runs every trial open and closed loop with the same random "
        "draws (camera noise and drops, the object's initial error, model mismatch), and writes "
        "result.json (success rates, per-trial outcomes with named failure reasons, metrics, "
        "the draws), world_angle.png (Fig 5.12), filmstrip.png (Fig 5.13), trials.npz and "
        "scenario.yaml. Exit 0 when the experiment's target rates are met, 1 when it ran but "
        "fell short, 2 on bad input.",
    )
    experiment.add_argument(
        "name",
        metavar="NAME",
        help="damping | flip_up | throw_catch | throw_catch_balance | block_to_ledge",
    )
    experiment.add_argument(
        "--sequence",
        choices=("cheapest", "thesis"),
        help="block_to_ledge: the cheapest feasible mode sequence (default) or the thesis's",
    )
    experiment.add_argument(
        "--trials", type=int, default=10, metavar="N", help="number of trials (default 10)"
    )
    experiment.add_argument(
        "--seed", type=int, metavar="S", help="seed of the draws (default the scenario's)"
    )
    experiment.add_argument(
        "--scenario",
        default="planar_station",
        metavar="SCENARIO",
        help="the station scenario (default the built-in planar_station)",
    )
    experiment.add_argument(
        "--hardware",
        action="store_true",
        help="run the trials through LCM against the hardware simulator (`rolling-drake "
        "hardware-sim`) or a rig (docs/hardware.md): closed loop, paced to the wall clock, "
        "judged from the simulator's TRUTH channel when present, else the camera; also writes "
        "hardware.lcmlog",
    )
    experiment.add_argument(
        "--lcm-url",
        metavar="URL",
        help="with --hardware: the LCM URL (default the scenario's station.lcm.url, else "
        "udpm://239.255.76.67:7667?ttl=0)",
    )
    output_dir(experiment, "./rolling_drake_out/experiment-NAME/")
    no_animation(experiment)
    experiment.set_defaults(run=_cmd_experiment)

    study = commands.add_parser(
        "batch",
        help="run a batch study (many jobs or trials) on a process pool or a Dask cluster",
        description="Runs a study file (see docs/batch.md): its jobs (plan, stabilize, simulate "
        "or experiment trials over the axes' values) on a local process pool (default), a local "
        "Dask cluster (--dask-local N) or a Dask scheduler (--scheduler), each stored as it "
        "finishes in DIR/index.jsonl and DIR/jobs/<id>/, then DIR/summary.json, summary.md and "
        "plots/. Exit 0 when every job finished, 1 when some failed (or Ctrl-C), 2 on bad input.",
    )
    study.add_argument("study", metavar="STUDY", nargs="?", help="a study file or built-in name")
    study.add_argument("--list", action="store_true", help="list the built-in studies")
    study.add_argument(
        "--workers", type=int, metavar="N", help="process-pool workers (default: the cores)"
    )
    where = study.add_mutually_exclusive_group()
    where.add_argument(
        "--dask-local", type=int, metavar="N", help="a Dask LocalCluster of N workers on 127.0.0.1"
    )
    where.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="an existing Dask scheduler")
    output_dir(study, "./rolling_drake_out/batch-NAME/")
    study.add_argument(
        "--resume",
        action="store_true",
        help="continue the run in DIR: skip finished jobs, run failed ones once more",
    )
    study.set_defaults(run=_cmd_batch)

    hardware_sim = commands.add_parser(
        "hardware-sim",
        help="run the simulated station behind its LCM channels (a stand-in for the real arm "
        "and camera), paced to the wall clock",
        description="Runs the planar station's hardware simulator: the simulated arm, object, "
        "camera and encoders behind the LCM channels of the scenario's station.lcm block "
        "(docs/hardware.md): subscribes to arm commands and experiment control, publishes arm "
        "status at 1 kHz and mocap frames at 250 Hz, with the real driver's safety (commands "
        "stopping for 10 ms: hold; out-of-limit, stale, out-of-sequence or early commands "
        "rejected). Runs until --duration, SIGINT or SIGTERM (exit 0), or until the plant "
        "stops by a named event (exit 1). Writes no files.",
    )
    hardware_sim.add_argument(
        "scenario",
        metavar="SCENARIO",
        nargs="?",
        default="planar_station",
        help="the station scenario (default the built-in planar_station)",
    )
    hardware_sim.add_argument(
        "--lcm-url",
        metavar="URL",
        help="the LCM URL (default the scenario's station.lcm.url, else "
        "udpm://239.255.76.67:7667?ttl=0)",
    )
    hardware_sim.add_argument(
        "--duration", type=float, metavar="S", help="simulated seconds to run (default: forever)"
    )
    hardware_sim.add_argument(
        "--realtime-rate",
        type=float,
        default=1.0,
        metavar="R",
        help="pace the simulated world at R times the wall clock (default 1; below 1 a slow "
        "host keeps up: the driver's limits are in simulated time, and a controller run with "
        "`experiment --hardware` follows the driver's clock)",
    )
    hardware_sim.add_argument(
        "--lockstep",
        action="store_true",
        help="simulation only: never run more than 2 ms ahead of the latest arm command "
        "(waiting up to 1 s of wall time for it), for hosts too slow to run the simulator and "
        "a 1 kHz controller in real time side by side (CI)",
    )
    hardware_sim.add_argument(
        "--log",
        metavar="FILE",
        help="write every message on the bus to this LCM log (lcm-logplayer reads it; the "
        "scenario is its first event, channel ROLLING_DRAKE_SCENARIO); needs the lcm package",
    )
    hardware_sim.set_defaults(run=_cmd_hardware_sim)

    proxy = commands.add_parser(
        "lcm-proxy",
        help="forward the station's LCM channels between two buses, injecting faults",
        description="Forwards arm status and mocap frames from the driver's bus (--from) to "
        "the controller's (--to), and arm commands and experiment control back, dropping, "
        "corrupting, delaying, duplicating and reordering messages and blacking out the "
        "camera as asked (seeded). Runs until --duration, SIGINT or SIGTERM; prints the "
        "counts of each fault.",
    )
    proxy.add_argument("--from", dest="from_url", required=True, metavar="URL")
    proxy.add_argument("--to", dest="to_url", required=True, metavar="URL")
    proxy.add_argument(
        "--scenario", default="planar_station", metavar="SCENARIO", help="its channel names"
    )
    for name, text in (
        ("drop", "probability of dropping a message"),
        ("corrupt", "probability of flipping one of its bytes"),
        ("duplicate", "probability of sending it twice"),
        ("reorder", "probability of sending it after the next one"),
    ):
        proxy.add_argument(f"--{name}", type=float, default=0.0, metavar="P", help=text)
    proxy.add_argument(
        "--delay", type=float, default=0.0, metavar="S", help="added transit time [s]"
    )
    proxy.add_argument(
        "--camera-blackout",
        type=float,
        nargs=2,
        metavar=("START", "LENGTH"),
        help="lose every mocap frame from START for LENGTH seconds (from the proxy's start)",
    )
    proxy.add_argument("--seed", type=int, default=0, metavar="N", help="the faults' seed")
    proxy.add_argument(
        "--duration", type=float, metavar="S", help="seconds to run (default: until stopped)"
    )
    proxy.set_defaults(run=_cmd_lcm_proxy)

    replay = commands.add_parser(
        "replay",
        help="re-run the station's estimator (or controller) on an LCM log and plot it",
        description="Reads an LCM log written by `rolling-drake hardware-sim --log` or a "
        "hardware run (its ROLLING_DRAKE_SCENARIO event gives the scenario), decodes the arm "
        "statuses and mocap frames with the receivers' checks (corrupt, invalid and "
        "out-of-sequence events are counted and skipped), splits it into trials at its "
        "START_TRIAL events, re-runs per trial the experiment's controller (or, without one, "
        "the station's contact estimator with zero input) on them at their logged driver "
        "times and writes result.json (per trial: message counts, time span, estimate-minus-"
        "camera residuals, estimate-minus-truth errors, replayed-minus-logged commands), "
        "world_angle*.png, residual*.png, truth_error*.png, commands*.png, filmstrip*.png, "
        "replay*.npz, scenario.yaml and animation.html. Exit 0 "
        "when replayed, 1 on Ctrl-C (what was replayed is written), 2 when the log cannot be "
        "replayed (missing, not an LCM log, truncated, no scenario, no statuses or frames, not "
        "a station scenario, no such --trial).",
    )
    replay.add_argument("log", metavar="LOG", help="the LCM log file")
    replay.add_argument(
        "--trial", type=int, metavar="N", help="replay only trial N (default: every trial)"
    )
    output_dir(replay, "./rolling_drake_out/replay-LOGNAME/")
    no_animation(replay)
    replay.set_defaults(run=_cmd_replay)

    kinematics = commands.add_parser(
        "kinematics",
        help="print q' and q'' at the scenario's q_start as JSON",
        description="Prints, as JSON on stdout, q' = K1(q) omega_rel and q'' (alpha_rel = 0, "
        "rolling constraint a_rel = a_roll) at SCENARIO's q_start for its omega_rel at t = 0 "
        "(a dynamic scenario: its initial omega_rel), with the rolling-constraint residual. "
        "Writes no files.",
    )
    kinematics.add_argument("scenario", metavar="SCENARIO")
    kinematics.set_defaults(run=_cmd_kinematics)

    scenarios = commands.add_parser(
        "scenarios", help="list the built-in scenarios (kind, whether they carry a goal)"
    )
    scenarios.set_defaults(run=_cmd_scenarios)
    return parser


def _one_line(e: BaseException) -> str:
    return " ".join(str(e).split()) or type(e).__name__


def main(argv: Sequence[str] | None = None) -> int:
    """Runs the command line; returns the exit code (0 ok, 1 not successful, 2 bad input,
    3 internal error).

    Args:
        argv: the arguments without the program name (default sys.argv[1:]).
    """
    from rolling_drake.errors import RollingDrakeError

    try:
        args = _make_parser().parse_args(argv)
    except SystemExit as e:  # --help and argparse errors
        return e.code if isinstance(e.code, int) else EXIT_BAD_INPUT
    try:
        return args.run(args)
    except KeyboardInterrupt:
        print("rolling-drake: interrupted", file=sys.stderr)
        return EXIT_NOT_SUCCESSFUL
    except (RollingDrakeError, OSError) as e:
        print(f"rolling-drake: error: {_one_line(e)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except (Exception, SystemExit) as e:
        if os.environ.get("ROLLING_DRAKE_DEBUG"):
            raise
        print(
            f"rolling-drake: internal error: {type(e).__name__}: {_one_line(e)} (please report "
            "it; ROLLING_DRAKE_DEBUG=1 shows the traceback)",
            file=sys.stderr,
        )
        return EXIT_INTERNAL_ERROR


if __name__ == "__main__":
    sys.exit(main())
