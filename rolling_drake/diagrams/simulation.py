"""Advancing a Simulator to a final time with progress reports, a clean Ctrl-C and named stops."""

from __future__ import annotations

import dataclasses as dc
import time
from collections.abc import Callable

from pydrake.systems.analysis import Simulator, SimulatorStatus
from pydrake.systems.framework import EventStatus

from rolling_drake.errors import RollingDrakeError

# Progress is reported at most this often [s of wall time], and only for runs longer than it.
PROGRESS_INTERVAL = 2.0


@dc.dataclass
class AdvanceOutcome:
    """How an advance ended.

    Attributes:
        status: the last SimulatorStatus (None if the advance raised).
        interrupted: Ctrl-C ended it; the context holds the last completed step.
        error: the RollingDrakeError a system raised (e.g. the state left a chart), or None.
        wall_time: wall-clock time [s].
    """

    status: SimulatorStatus | None
    interrupted: bool
    error: RollingDrakeError | None
    wall_time: float

    @property
    def reached_termination(self) -> bool:
        """A system's termination event (a witness) ended the run."""
        return (
            self.status is not None
            and self.status.reason() == SimulatorStatus.ReturnReason.kReachedTerminationCondition
        )


def AdvanceWithProgress(
    simulator: Simulator,
    t_final: float,
    progress: Callable[[str], None] | None = None,
    *,
    label: str = "simulate",
) -> AdvanceOutcome:
    """Advances an initialized simulator to t_final in one AdvanceTo, with a monitor that
    reports progress after the step that follows every PROGRESS_INTERVAL seconds of wall time
    (the simulated time, the fraction done and an estimate of the time left): the steps are
    those of a plain AdvanceTo. A KeyboardInterrupt (Python runs every step, in the monitor, so
    Ctrl-C is seen at once) or a RollingDrakeError raised inside ends the advance without
    propagating: the outcome says which, and the context keeps the last completed step.
    """
    context = simulator.get_context()
    t0 = context.get_time()
    span = max(t_final - t0, 0.0)
    start = time.perf_counter()
    last = [start]
    previous_monitor = simulator.get_monitor()

    def monitor(root_context):
        if previous_monitor is not None:
            status = previous_monitor(root_context)
            if status is not None and status.did_fail():
                return status
        now = time.perf_counter()
        if progress is not None and now - last[0] >= PROGRESS_INTERVAL:
            done = (root_context.get_time() - t0) / span if span > 0 else 1.0
            eta = (now - start) * (1.0 - done) / max(done, 1e-12)
            progress(
                f"{label}: t = {root_context.get_time() - t0:.6g} of {span:.6g} s "
                f"({100 * done:.0f} %), about {eta:.0f} s left (Ctrl-C stops and keeps what "
                "was computed)"
            )
            last[0] = now
        return EventStatus.Succeeded()

    simulator.set_monitor(monitor)
    status, interrupted, error = None, False, None
    try:
        status = simulator.AdvanceTo(t_final)
    except KeyboardInterrupt:
        interrupted = True
    except RollingDrakeError as e:
        error = e
    finally:
        if previous_monitor is None:
            simulator.clear_monitor()
        else:
            simulator.set_monitor(previous_monitor)
    return AdvanceOutcome(status, interrupted, error, time.perf_counter() - start)
