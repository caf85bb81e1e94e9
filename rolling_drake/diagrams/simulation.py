"""Advancing a Simulator to a final time with progress reports, a clean Ctrl-C and named stops."""

from __future__ import annotations

import dataclasses as dc
import time
from collections.abc import Callable

from pydrake.systems.analysis import Simulator, SimulatorStatus

from rolling_drake.errors import RollingDrakeError

# Progress is reported at most this often [s of wall time], and only for runs longer than it.
PROGRESS_INTERVAL = 2.0
# Simulated time is advanced in this many pieces at least, each taking about CHUNK_WALL_TIME
# seconds of wall time once the rate is known (the first covers at most FIRST_CHUNK simulated
# seconds), so progress and Ctrl-C are seen on any run length.
MIN_CHUNKS = 50
CHUNK_WALL_TIME = 0.25  # [s]
FIRST_CHUNK = 1.0  # [s]


@dc.dataclass
class AdvanceOutcome:
    """How an advance ended.

    Attributes:
        status: the last SimulatorStatus (None if the first chunk raised).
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
    """Advances an initialized simulator to t_final in chunks.

    Every PROGRESS_INTERVAL seconds of wall time, progress (if given) receives a line with the
    simulated time, the fraction done and an estimate of the time left. A KeyboardInterrupt or a
    RollingDrakeError raised inside a chunk ends the advance (never propagates): the outcome
    says which, and the context keeps the state of the last completed step.
    """
    context = simulator.get_context()
    t0 = context.get_time()
    span = max(t_final - t0, 0.0)
    largest = span / MIN_CHUNKS if span > 0 else 0.0
    chunk = min(largest, FIRST_CHUNK)
    start = last_report = time.perf_counter()
    status, interrupted, error = None, False, None
    try:
        while context.get_time() < t_final:
            target = min(t_final, context.get_time() + chunk)
            if t_final - target <= 1e-12 * max(1.0, abs(t_final)):
                target = t_final
            chunk_start = time.perf_counter()
            status = simulator.AdvanceTo(target)
            if status.reason() == SimulatorStatus.ReturnReason.kReachedTerminationCondition:
                break
            now = time.perf_counter()
            scale = CHUNK_WALL_TIME / max(now - chunk_start, 1e-6)
            chunk = min(largest, chunk * min(max(scale, 0.5), 2.0))
            if progress is not None and now - last_report >= PROGRESS_INTERVAL:
                done = (context.get_time() - t0) / span if span > 0 else 1.0
                eta = (now - start) * (1.0 - done) / max(done, 1e-12)
                progress(
                    f"{label}: t = {context.get_time() - t0:.6g} of {span:.6g} s "
                    f"({100 * done:.0f} %), about {eta:.0f} s left (Ctrl-C stops and keeps "
                    "what was computed)"
                )
                last_report = now
    except KeyboardInterrupt:
        interrupted = True
    except RollingDrakeError as e:
        error = e
    return AdvanceOutcome(status, interrupted, error, time.perf_counter() - start)
