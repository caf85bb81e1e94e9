"""HybridOptions: the scenario's `hybrid:` block (RD-7): whether a simulation continues through
contact transitions (sliding, flight, impacts) instead of stopping at them, and the laws it uses.

This module must not use `from __future__ import annotations`: HybridOptions is part of the
scenario schema read by yaml_load_typed.
"""

import dataclasses as dc

from rolling_drake.config.checks import check_flag, check_number, check_values
from rolling_drake.errors import OptionsError

DEFAULT_CAPTURE_SPEED = 0.05  # [m/s]


@dc.dataclass
class HybridOptions:
    """Contact-mode switching of a simulation (docs/hybrid.md).

    Attributes:
        enabled: continue through transitions (rolling, sliding, flight, impact); False keeps
            the named early stops at the friction cone and at lost contact.
        mu_k: the kinetic (sliding) friction coefficient [-]; None: the scenario's mu_s.
        restitution: Poisson's coefficient of restitution in [0, 1] (0: plastic impacts).
        capture_speed: the Zeno rule: an impact whose normal separation speed would be at most
            this is taken as plastic and the object enters contact [m/s].
        plate_size: [length along x_h, width along y_h] of a plane hand's finite plate,
            centred on {h}'s origin [m] (its edges bound rolling and sliding and are touched
            in flight); None: an unbounded plane. 3D scenarios only (the station's plate is
            `station.arm`'s).
    """

    enabled: bool = False
    mu_k: float | None = None
    restitution: float = 0.0
    capture_speed: float = DEFAULT_CAPTURE_SPEED
    plate_size: list[float] | None = None

    def validate(self) -> None:
        check_flag("hybrid.enabled", self.enabled)
        if self.mu_k is not None:
            check_number("hybrid.mu_k", self.mu_k, positive=False)
        check_number("hybrid.restitution", self.restitution, positive=False)
        if self.restitution > 1.0:
            raise OptionsError("hybrid.restitution", f"must be in [0, 1], got {self.restitution!r}")
        check_number("hybrid.capture_speed", self.capture_speed, positive=False)
        if self.plate_size is not None:
            check_values("hybrid.plate_size", self.plate_size, (2,), "2 values", positive=True)
