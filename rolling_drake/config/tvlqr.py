"""TvlqrOptions: the TVLQR stabilizer's weights, limits and numerics (the scenario's
`stabilize:` block, thesis Table 3.2).

This module must not use `from __future__ import annotations`: TvlqrOptions is part of the
scenario schema read by yaml_load_typed.
"""

import dataclasses as dc

from rolling_drake.config.checks import (
    check_choice,
    check_flag,
    check_integer,
    check_number,
    check_values,
)

LINEARIZATIONS = ("sampled", "plant")
MIN_LINEARIZATION_SAMPLES = 4


@dc.dataclass
class TvlqrOptions:
    """Weights, limits and numerics of the TVLQR stabilizer (defaults: thesis Table 3.2/3.1).

    Attributes:
        Q: diagonal of the tracking weight Q_LQR (one value broadcasts to every state).
        R: diagonal of the control weight R_LQR (one value broadcasts to every input).
        Qf: diagonal of the terminal weight P1_LQR (one value broadcasts).
        command_limits: |u_i| <= limit_i [rad/s for the kinematic plant] (one value broadcasts);
            None: no saturation.
        wrap_angles: measure the error of the plant's periodic coordinates wrapped to [-pi, pi).
        feedback: False builds the open-loop controller u = u_nom(t) (same ports, K = 0).
        linearization: "sampled" or "plant" (see rolling_drake.control.tvlqr).
        linearization_samples: number of uniform samples of A~, B~ for "sampled".
        riccati_accuracy: accuracy of the Riccati integration (Dormand-Prince RK5).
        use_square_root_method: integrate the Riccati equation in square-root form (S = P P^T),
            which stays positive definite and takes far fewer steps with a large Qf.
    """

    Q: list[float] = dc.field(default_factory=lambda: [100.0])
    R: list[float] = dc.field(default_factory=lambda: [0.1])
    Qf: list[float] = dc.field(default_factory=lambda: [1e5])
    command_limits: list[float] | None = dc.field(default_factory=lambda: [30.0])
    wrap_angles: bool = True
    feedback: bool = True
    linearization: str = "sampled"
    linearization_samples: int = 201
    riccati_accuracy: float = 1e-6
    use_square_root_method: bool = True

    def validate(self, n: int | None = None, m: int | None = None, path: str = "stabilize"):
        """Checks every field, and the weights' lengths against n states and m inputs when
        given; the one validation the loader and ComputeTvlqr / MakeTvlqrController run.

        Raises:
            OptionsError: the first bad field, named (e.g. "stabilize.R[1]: ...").
        """
        for name, size, what, positive in (
            ("Q", n, "state", False),
            ("Qf", n, "state", False),
            ("R", m, "input", True),
            ("command_limits", m, "input", True),
        ):
            values = getattr(self, name)
            if values is None and name == "command_limits":  # no saturation
                continue
            sizes = None if size is None else (1, size)
            what = f"1 value or one per {what} ({size})"
            check_values(f"{path}.{name}", values, sizes, what, positive=positive)
        check_choice(f"{path}.linearization", self.linearization, LINEARIZATIONS)
        check_integer(
            f"{path}.linearization_samples", self.linearization_samples, MIN_LINEARIZATION_SAMPLES
        )
        check_number(f"{path}.riccati_accuracy", self.riccati_accuracy, positive=True)
        for name in ("wrap_angles", "feedback", "use_square_root_method"):
            check_flag(f"{path}.{name}", getattr(self, name))
