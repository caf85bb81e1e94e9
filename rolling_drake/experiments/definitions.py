"""The station experiments of the thesis (Ch. 5.9.3-5.9.4), each a design, a trial setup and a
success rule (RD-6 item 7).

damping (5.9.3): the LQR about rest. Each trial starts rocking at ROCK_AMPLITUDE in the
    object's world angle (released at rest there), gets a poke (POKE_FORCE horizontal at the
    object's top for POKE_LENGTH) at POKE_TIME, and runs DAMPING_DURATION. The amplitude at time
    t is half the peak-to-peak world angle over the preceding AMPLITUDE_WINDOW: the truth's
    centre-of-mass offset (up to 0.5 mm) makes the object rest up to ~0.06 rad from the model's
    rest angle, a steady offset that is not rocking (reported as `rest_offset`). Success: below
    DAMPED_AMPLITUDE (10 % of the initial) at 2 s and at 4.5 s. Open loop: the hand holds still.
flip_up (5.9.4): from rest with s_o = pi/2 at u_h = -(circumference)/4 to balanced on the end of
    the major axis (s_o = pi): the planned motion, TVLQR along it and the balancing LQR after it.
    Success: within UPRIGHT_TOLERANCE of upright for BALANCE_TIME after the plan ends, contact
    never lost, friction never exceeded, the contact never past the plate's edge. Open loop:
    the planned commands only.
"""

import dataclasses as dc
import functools
import math
from collections.abc import Callable

import numpy as np

from rolling_drake.experiments import throw_catch
from rolling_drake.experiments.trials import TrialSetup, amplitude, failure_of

ROCK_AMPLITUDE = 0.3  # [rad]
POKE_TIME, POKE_LENGTH, POKE_FORCE = 2.5, 0.010, 0.5  # [s], [s], [N]
DAMPING_DURATION = 5.0  # [s]
AMPLITUDE_WINDOW = 0.5  # [s]
DAMPED_AMPLITUDE = 0.03  # [rad]
DAMPING_CHECKS = (2.0, 4.5)  # [s]
UPRIGHT_TOLERANCE = 0.05  # [rad]
BALANCE_TIME = 5.0  # [s]
REST_S_O = math.pi / 2
UPRIGHT_S_O = math.pi


@dc.dataclass
class ExperimentSpec:
    """An experiment: its design, its trials and how they are judged.

    Attributes:
        name: the CLI name.
        design: callable(scenario, progress) -> PlanarControllerDesign.
        setup: callable(scenario, design, draw) -> TrialSetup.
        judge: callable(scenario, design, log) -> (success, failure_reason or None, metrics).
        target_closed_loop: the closed-loop success rate the experiment must reach.
        max_open_loop: the open-loop success rate it must not exceed.
        reference_angle: callable(scenario) -> the world angle the plots are relative to.
        thesis: the thesis's hardware numbers, for the report.
        trial: callable(scenario, design, setup, draw, closed_loop=) -> a log, replacing the
            station's trials.run_trial (None: the station).
        write_artifacts: callable(result, writer, animation) -> the result.json `animation`
            entry, replacing the station's figures (None: the station's).
    """

    name: str
    design: Callable
    setup: Callable
    judge: Callable
    target_closed_loop: float
    max_open_loop: float
    reference_angle: Callable
    thesis: dict
    trial: Callable | None = None
    write_artifacts: Callable | None = None


def _model(scenario):
    from rolling_drake.scenarios.builders import make_planar_model

    return make_planar_model(scenario)


def rest_angle(scenario) -> float:
    """The object's world angle lying at rest (s_o = pi/2, the hand at home) [rad]."""
    return float(_model(scenario).curve.relative_angle(REST_S_O))


def upright_angle(scenario) -> float:
    """The object's world angle balanced on its major axis (s_o = pi) [rad]."""
    return float(_model(scenario).curve.relative_angle(UPRIGHT_S_O))


def _damping_design(scenario, progress=None):
    from rolling_drake.control.planar_designs import design_damping

    return design_damping(scenario)


def _damping_setup(scenario, design, draw) -> TrialSetup:
    curve = _model(scenario).curve
    s_o = curve.parameter_from_angle(curve.relative_angle(REST_S_O) + ROCK_AMPLITUDE)
    s_o += draw.s_o_offset
    # Rolled there from the plate's centre: equal arc lengths on the object and the plate.
    u_h = float(curve.arc_length(s_o) - curve.arc_length(REST_S_O))
    # A horizontal push at the object's top, a (the minor semi-axis) above its centre at rest:
    # torque about the centre tau_y = r_z f_x.
    a = float(scenario.pair.object.a)
    poke = [a * POKE_FORCE, POKE_FORCE, 0.0]
    times = [0.0, POKE_TIME, POKE_TIME + POKE_LENGTH, DAMPING_DURATION + 1.0]
    wrenches = [[0.0] * 3, poke, [0.0] * 3, [0.0] * 3]
    return TrialSetup(s_o=s_o, u_h=u_h, duration=DAMPING_DURATION, disturbance=(times, wrenches))


def _damping_judge(scenario, design, log):
    rest = rest_angle(scenario)
    amplitudes = {
        f"amplitude_at_{t:g}s": amplitude(log.t, log.world_angle, t, AMPLITUDE_WINDOW)
        for t in DAMPING_CHECKS
    }
    done = log.t.size > 0
    end = log.t >= log.t[-1] - AMPLITUDE_WINDOW if done else np.zeros(0, dtype=bool)
    metrics = {
        **amplitudes,
        "initial_amplitude": float(abs(log.world_angle[0] - rest)) if done else math.nan,
        "rest_offset": float(np.mean(log.world_angle[end]) - rest) if done else math.nan,
        "max_hand_offset": float(np.max(np.hypot(log.object_state[:, 1], log.object_state[:, 2])))
        if done
        else math.nan,
    }
    failure = failure_of(log)
    if failure is None and not all(a < DAMPED_AMPLITUDE for a in amplitudes.values()):
        failure = "not_damped"
    return failure is None, failure, metrics


def _flip_up_design(scenario, progress=None):
    from rolling_drake.control.planar_designs import design_flip_up

    return design_flip_up(scenario, progress=progress)


def _circumference(curve) -> float:
    return float(curve.arc_length(2 * math.pi))


def _flip_up_setup(scenario, design, draw) -> TrialSetup:
    curve = _model(scenario).curve
    return TrialSetup(
        s_o=REST_S_O + draw.s_o_offset,
        u_h=-_circumference(curve) / 4,
        duration=design.end_time + BALANCE_TIME,
    )


def _flip_up_judge(scenario, design, log):
    upright = upright_angle(scenario)
    after = log.t >= design.end_time - 1e-9
    error = np.abs(log.world_angle - upright)
    metrics = {
        "max_error_after_plan": float(np.max(error[after])) if np.any(after) else math.nan,
        "final_error": float(error[-1]) if error.size else math.nan,
    }
    failure = failure_of(log)
    ran = log.t.size and log.t[-1] >= design.end_time + BALANCE_TIME - 1.0 / 100
    if failure is None and (not ran or metrics["max_error_after_plan"] > UPRIGHT_TOLERANCE):
        failure = "fell"
    return failure is None, failure, metrics


EXPERIMENTS = {
    "damping": ExperimentSpec(
        name="damping",
        design=_damping_design,
        setup=_damping_setup,
        judge=_damping_judge,
        target_closed_loop=1.0,
        max_open_loop=0.0,
        reference_angle=rest_angle,
        thesis={"section": "5.9.3", "closed_loop": "damped within ~2 s (Fig 5.12)"},
    ),
    "flip_up": ExperimentSpec(
        name="flip_up",
        design=_flip_up_design,
        setup=_flip_up_setup,
        judge=_flip_up_judge,
        target_closed_loop=0.99,
        max_open_loop=0.10,
        reference_angle=upright_angle,
        thesis={
            "section": "5.9.4",
            "closed_loop": "12 of 12 on hardware",
            "open_loop": "always overshot and rolled off",
        },
    ),
}


# RD-7: the throw-and-catch experiments (thesis 5.9.5), on the hybrid station.
for _name, _target, _thesis in (
    (
        throw_catch.THROW_CATCH,
        0.99,
        {
            "section": "5.9.5",
            "open_loop": "10 of 10 throws on hardware with the feedback gains set to zero",
            "plan": "converged in seconds",
        },
    ),
    (
        throw_catch.THROW_CATCH_BALANCE,
        0.90,
        {"section": "5.9.5", "closed_loop": "one throw, catch and balance shown (Fig 5.15)"},
    ),
):
    EXPERIMENTS[_name] = ExperimentSpec(
        name=_name,
        design=functools.partial(throw_catch.design, _name),
        setup=throw_catch.trial_setup,
        judge=functools.partial(throw_catch.judge, _name),
        target_closed_loop=_target,
        max_open_loop=1.0,
        reference_angle=lambda scenario: REST_S_O,
        thesis=_thesis,
        trial=throw_catch.run_throw_trial,
        write_artifacts=throw_catch.write_artifacts,
    )


def _block_to_ledge(scenario=None, **kwargs):
    from rolling_drake.experiments.block_to_ledge import run_block_to_ledge

    return run_block_to_ledge(scenario, **kwargs)


# Experiments with their own runner (not the station's design / setup / judge trials): name ->
# runner(scenario, trials=, seed=, sequence=, progress=) returning a WorkflowResult.
HYBRID_EXPERIMENTS = {"block_to_ledge": _block_to_ledge}
