"""The thesis's station experiments (Ch. 5.9) as library functions: a design step and trials.

    from rolling_drake import experiments

    result = experiments.run_experiment("damping", trials=5, seed=1)
    result.write("out/")          # result.json, world_angle.png, filmstrip.png, trials.npz
    print(result.summary(), result.status)

`run_single_trial` runs one trial of a designed experiment (the API a batch study calls).
"""

from rolling_drake.experiments.definitions import EXPERIMENTS, ExperimentSpec
from rolling_drake.experiments.run import (
    DEFAULT_SCENARIO,
    DEFAULT_TRIALS,
    ExperimentResult,
    experiment_spec,
    run_experiment,
    run_single_trial,
    trial_draws,
)
from rolling_drake.experiments.trials import FAILURE_REASONS, TrialLog, TrialSetup, run_trial

__all__ = [
    "DEFAULT_SCENARIO",
    "DEFAULT_TRIALS",
    "EXPERIMENTS",
    "FAILURE_REASONS",
    "ExperimentResult",
    "ExperimentSpec",
    "TrialLog",
    "TrialSetup",
    "experiment_spec",
    "run_experiment",
    "run_single_trial",
    "run_trial",
    "trial_draws",
]
