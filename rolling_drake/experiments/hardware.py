"""RD-6's experiments against the LCM hardware (RD-9): the hardware simulator's trial starts
and the controller side's trial loop (`rolling-drake experiment NAME --hardware`).

    from rolling_drake.experiments.hardware import run_hardware_experiment
    result = run_hardware_experiment("damping", trials=1, lcm_url="udpm://239.255.76.67:7667?ttl=0")
    result.write("out/")

Per trial the controller side publishes START_TRIAL (experiment, trial number, seed), waits
for the driver's clock to restart (the hardware simulator rebuilds the station at the trial's
start, RD-6's TrialSetup with the trial's draws), passes the start gate (StreamWatchdog and
wait_for_streams), runs the unchanged RD-6 controller (MakePlanarController) through
MakePlanarStation(scenario, hardware=True) with MakePlanarClosedLoop, paced to the wall clock
and never ahead of the driver's clock while its statuses flow, for the experiment's duration,
then publishes STOP. Each trial is judged by RD-6's judge from the TRUTH channel when the
simulator publishes it, else from the camera's frames.
"""

from __future__ import annotations


def hardware_trial_setup(scenario, experiment: str, trial: int, seed: int) -> tuple:
    """The start of trial `trial` of `experiment` with `seed`, as RD-6's run_experiment makes
    it: (TrialSetup, TrialDraw), the draw trial_draws(scenario, seed, trial + 1)[trial] (a
    trial's draw depends only on the seed and its index).

    The setups read the design only for the trial's duration (flip_up: the plan's end), which
    the simulator does not need (the controller's side ends the trial with STOP): no plan is
    computed here, and the setup's duration is nan.

    Raises:
        ScenarioError: an unknown experiment, a negative trial or seed.
    """
    import dataclasses as dc
    import math

    from rolling_drake.errors import ScenarioError
    from rolling_drake.experiments.run import experiment_spec, trial_draws

    spec = experiment_spec(experiment)
    for name, value in (("trial", trial), ("seed", seed)):
        if not isinstance(value, int) or value < 0:
            raise ScenarioError(f"{name}: must be a non-negative integer, got {value!r}")
    draw = trial_draws(scenario, seed, trial + 1)[trial]
    setup = spec.setup(scenario, _UnplannedDesign(), draw)
    return dc.replace(setup, duration=math.nan), draw


class _UnplannedDesign:
    """Stands in for a design in a trial setup that needs only the trial's start: its end time
    is unknown (nan)."""

    end_time = float("nan")
    name = "unplanned"
