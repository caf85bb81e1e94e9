"""Running a station experiment: the design once, then every trial open and closed loop with the
same random draws, and the report (RD-6's experiment contract, shared by RD-7 and RD-8).

result.json: `experiment`, `trials`, `seed`, `closed_loop` and `open_loop` (each `successes`,
`success_rate`, `outcomes`: per trial `trial`, `success`, `failure_reason`, the experiment's
metrics, `wall_time_s`), `targets`, `target_met`, `randomization` (the ranges and each trial's
draws), `design` (what the design reports), `wall_time_s`, `thesis` and `artifacts`. The status
is `target_met`, `target_missed` or `interrupted` (Ctrl-C between or during trials keeps the
finished ones).
"""

import dataclasses as dc
import time

import numpy as np

from rolling_drake.errors import ScenarioError
from rolling_drake.experiments.definitions import EXPERIMENTS
from rolling_drake.experiments.trials import run_trial
from rolling_drake.workflows.common import ExportAnimation, Progress, WorkflowResult

DEFAULT_SCENARIO = "planar_station"
DEFAULT_TRIALS = 10
# Filmstrip frames are this far apart [s] (Fig 5.13).
FILMSTRIP_PERIOD = 0.5


def trial_draws(scenario, seed: int, count: int):
    """The trials' random draws: trial i's from SeedSequence(seed).spawn(count)[i], so a
    trial's draw depends only on the seed and its index."""
    from rolling_drake.config.station import TrialDraw

    children = np.random.SeedSequence(seed).spawn(count)
    randomization = scenario.station.randomization
    return [TrialDraw.sample(randomization, np.random.default_rng(c)) for c in children]


def experiment_spec(name: str):
    """The ExperimentSpec of `name`, or a ScenarioError listing the known ones."""
    if name not in EXPERIMENTS:
        raise ScenarioError(
            f"experiment: unknown experiment {name!r} (one of {', '.join(sorted(EXPERIMENTS))})"
        )
    return EXPERIMENTS[name]


def run_single_trial(name: str, scenario, design, draw, *, closed_loop: bool) -> tuple:
    """One trial: (outcome dict, TrialLog). The single-trial API a batch study calls."""
    spec = experiment_spec(name)
    setup = spec.setup(scenario, design, draw)
    trial = run_trial if spec.trial is None else spec.trial
    log = trial(scenario, design, setup, draw, closed_loop=closed_loop)
    success, failure, metrics = spec.judge(scenario, design, log)
    outcome = {
        "success": bool(success),
        "failure_reason": failure,
        **metrics,
        "simulated_s": float(log.t[-1]) if log.t.size else 0.0,
        "wall_time_s": log.wall_time,
    }
    return outcome, log


@dc.dataclass
class ExperimentResult(WorkflowResult):
    """An experiment's trials, open and closed loop, and their report (see the module)."""

    experiment: str
    scenario: object
    seed: int
    trials: int
    design: object
    draws: list
    outcomes: dict = dc.field(default_factory=lambda: {"closed_loop": [], "open_loop": []})
    logs: dict = dc.field(default_factory=lambda: {"closed_loop": [], "open_loop": []})
    interrupted: bool = False
    wall_time_s: dict = dc.field(default_factory=dict)
    command: str = "experiment"

    @property
    def spec(self):
        return experiment_spec(self.experiment)

    def rate(self, loop: str) -> float:
        done = self.outcomes[loop]
        return sum(o["success"] for o in done) / len(done) if done else float("nan")

    @property
    def target_met(self) -> bool:
        closed, opened = self.rate("closed_loop"), self.rate("open_loop")
        return bool(closed >= self.spec.target_closed_loop and opened <= self.spec.max_open_loop)

    @property
    def status(self) -> str:
        if self.interrupted:
            return "interrupted"
        return "target_met" if self.target_met else "target_missed"

    @property
    def success(self) -> bool:
        return self.status == "target_met"

    def to_json_dict(self) -> dict:
        loops = {}
        for loop, outcomes in self.outcomes.items():
            loops[loop] = {
                "successes": int(sum(o["success"] for o in outcomes)),
                "success_rate": self.rate(loop),
                "outcomes": [{"trial": i, **o} for i, o in enumerate(outcomes)],
            }
        r = self.scenario.station.randomization
        return {
            "command": self.command,
            "experiment": self.experiment,
            "scenario": self.scenario.name,
            "status": self.status,
            "trials": int(self.trials),
            "trials_run": len(self.outcomes["closed_loop"]),
            "seed": int(self.seed),
            **loops,
            "targets": {
                "closed_loop_at_least": self.spec.target_closed_loop,
                "open_loop_at_most": self.spec.max_open_loop,
            },
            "target_met": self.target_met,
            "randomization": {
                "ranges": dc.asdict(r),
                "draws": [dc.asdict(d) for d in self.draws[: len(self.outcomes["closed_loop"])]],
            },
            "design": {"name": self.design.name, "end_time": self.design.end_time}
            | dict(self.design.info),
            "wall_time_s": dict(self.wall_time_s),
            "thesis": self.spec.thesis,
        }

    def _write_files(self, writer, animation: bool) -> dict:
        if self.spec.write_artifacts is not None:
            return self.spec.write_artifacts(self, writer, animation)
        from rolling_drake.scenarios import DumpScenario
        from rolling_drake.visualization.station_plots import (
            SaveExperimentAngleFigure,
            SaveStationFilmstrip,
        )

        reference = self.spec.reference_angle(self.scenario)
        writer.add("scenario.yaml", lambda p: DumpScenario(self.scenario, p))
        arrays = {}
        for loop, logs in self.logs.items():
            for i, log in enumerate(logs):
                arrays[f"{loop}_{i}_t"] = log.t
                arrays[f"{loop}_{i}_world_angle"] = log.world_angle
                arrays[f"{loop}_{i}_object_state"] = log.object_state
                arrays[f"{loop}_{i}_arm_state"] = log.arm_state
        if arrays:
            writer.add("trials.npz", lambda p: np.savez(p, **arrays))
        if self.logs["closed_loop"]:
            writer.add(
                "world_angle.png",
                lambda p: SaveExperimentAngleFigure(
                    p,
                    {
                        k: [(g.t, g.world_angle - reference) for g in v]
                        for k, v in self.logs.items()
                    },
                    title=f"{self.experiment}: object angle from "
                    f"{'rest' if self.experiment == 'damping' else 'upright'} "
                    f"(mean +- 2 std over {len(self.logs['closed_loop'])} trials)",
                ),
            )
            log = self.logs["closed_loop"][0]
            writer.add(
                "filmstrip.png",
                lambda p: SaveStationFilmstrip(
                    p, self.scenario, log.t, log.arm_state, log.object_state, FILMSTRIP_PERIOD
                ),
            )
        if not self.logs["closed_loop"]:
            return {"animation": {"written": False, "reason": "no trial ran"}}
        from rolling_drake.visualization.station_animation import ExportStationAnimation

        log = self.logs["closed_loop"][0]
        status = ExportAnimation(
            writer,
            animation,
            lambda p: ExportStationAnimation(
                p, self.scenario, log.t, log.arm_state, log.object_state
            ),
        )
        return {"animation": status}

    def summary(self) -> str:
        c, o = self.rate("closed_loop"), self.rate("open_loop")
        n = len(self.outcomes["closed_loop"])
        failures = sorted(
            {x["failure_reason"] for x in self.outcomes["closed_loop"] if x["failure_reason"]}
        )
        tail = f"; closed-loop failures: {', '.join(failures)}" if failures else ""
        open_loop = (
            f"open loop {100 * o:.0f} % (target <= {100 * self.spec.max_open_loop:.0f} %)"
            if self.outcomes["open_loop"]
            else "open loop not run"
        )
        return (
            f"experiment {self.experiment}: {self.status}: closed loop {100 * c:.0f} % "
            f"(target >= {100 * self.spec.target_closed_loop:.0f} %), {open_loop} over {n} "
            f"trial(s), {self.wall_time_s.get('total', 0.0):.1f} s{tail}"
        )


def run_experiment(
    name: str,
    scenario=None,
    *,
    trials: int = DEFAULT_TRIALS,
    seed: int | None = None,
    progress: Progress = None,
) -> ExperimentResult:
    """Designs the experiment once and runs every trial open and closed loop.

    Args:
        name: `damping` or `flip_up` (rolling_drake.experiments.EXPERIMENTS).
        scenario: a station scenario (default the built-in `planar_station`).
        trials: the number of trials (>= 1).
        seed: the draws' seed (default the scenario's station.random_seed).
        progress: receives a line per trial.

    Raises:
        ScenarioError: an unknown experiment, a scenario without a station, trials < 1.
    """
    from rolling_drake.scenarios import LoadScenario

    spec = experiment_spec(name)
    scenario = LoadScenario(DEFAULT_SCENARIO) if scenario is None else scenario
    if not scenario.is_station:
        raise ScenarioError(f"station: scenario {scenario.name!r} has no station block")
    if not isinstance(trials, int) or trials < 1:
        raise ScenarioError(f"--trials: must be a positive integer, got {trials!r}")
    seed = scenario.station.random_seed if seed is None else int(seed)
    if seed < 0:
        raise ScenarioError(f"--seed: must be >= 0, got {seed}")
    say = progress or (lambda line: None)
    start = time.perf_counter()
    say(f"experiment {name}: designing")
    design = spec.design(scenario, progress)
    design_time = time.perf_counter() - start
    result = ExperimentResult(
        name, scenario, seed, trials, design, trial_draws(scenario, seed, trials)
    )
    result.wall_time_s["design"] = design_time
    try:
        for i, draw in enumerate(result.draws):
            for loop, closed in (("closed_loop", True), ("open_loop", False)):
                outcome, log = run_single_trial(name, scenario, design, draw, closed_loop=closed)
                result.outcomes[loop].append(outcome)
                result.logs[loop].append(log)
            c, o = result.outcomes["closed_loop"][-1], result.outcomes["open_loop"][-1]
            say(
                f"trial {i + 1}/{trials}: closed loop "
                f"{'ok' if c['success'] else c['failure_reason']}, open loop "
                f"{'ok' if o['success'] else o['failure_reason']}"
            )
    except KeyboardInterrupt:
        result.interrupted = True
        n = len(result.outcomes["open_loop"])
        result.outcomes["closed_loop"] = result.outcomes["closed_loop"][:n]
        result.logs["closed_loop"] = result.logs["closed_loop"][:n]
    result.wall_time_s["total"] = time.perf_counter() - start
    return result
