"""How well TVLQR recovers a nominal from a set of initial perturbations (Fig 3.9, many times)."""

from __future__ import annotations

import dataclasses as dc

import numpy as np

from rolling_drake.errors import RollingDrakeError


@dc.dataclass
class RecoveryReport:
    """Gramian metrics of the nominal and the closed-loop final errors |q(T) - q_nom(T)|.

    Attributes:
        gramian: Gramian.metrics() of the nominal (rank, min eigenvalue, trace of the inverse...).
        initial_errors: (P,) |eps_i| of the perturbations.
        final_errors: (P,) closed-loop final errors, one per perturbation; inf where the run
            failed (e.g. the state left the chart).
        failures: {index: message} of the failed runs.
    """

    gramian: dict
    initial_errors: np.ndarray
    final_errors: np.ndarray
    failures: dict[int, str] = dc.field(default_factory=dict)


def closed_loop_recovery(plant_factory, nominal, perturbations, options=None) -> RecoveryReport:
    """Runs the TVLQR closed loop (gains computed once) from x_nom(0) + eps for every eps.

    Args:
        plant_factory: a callable returning a fresh plant (each closed-loop diagram owns one).
        nominal: the nominal trajectory.
        perturbations: (P, n) initial perturbations eps_i.
        options: TvlqrOptions (default: Table 3.2).
    """
    from rolling_drake.control import ComputeTvlqr, TvlqrOptions, piecewise_controllability_gramian
    from rolling_drake.diagrams import MakeClosedLoopDiagram, simulate_closed_loop

    options = options or TvlqrOptions()
    eps = np.atleast_2d(np.asarray(perturbations, dtype=float))
    plant = plant_factory()
    gramian = piecewise_controllability_gramian(plant, nominal).metrics()
    tvlqr = ComputeTvlqr(plant, nominal, options)
    x0 = nominal.state.value(nominal.start_time).ravel()
    duration = nominal.end_time - nominal.start_time
    finals, failures = [], {}
    for i, e in enumerate(eps):
        diagram = MakeClosedLoopDiagram(plant_factory(), nominal, options, tvlqr=tvlqr)
        try:
            finals.append(simulate_closed_loop(diagram, x0 + e, duration).final_error)
        except (RollingDrakeError, RuntimeError) as err:
            finals.append(np.inf)
            failures[i] = str(err).splitlines()[-1]
    return RecoveryReport(
        gramian=gramian,
        initial_errors=np.linalg.norm(eps, axis=1),
        final_errors=np.array(finals),
        failures=failures,
    )
