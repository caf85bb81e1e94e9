"""HandCommand: a planned hand acceleration plus a periodically updated feedback term, as the
input of the acceleration-controlled hand (PlanarHybridPlant's `hand_acceleration`).

Output u(t) = nominal(t) + held, where `held` (3, discrete state) is the last value the policy
returned at its periodic update (a zero-order hold at `period`). The policy reads the inputs
`hybrid_state` (16: the hand, for the encoders) and `object_state` (6: the object's pose and
velocity in {s}, for a camera model) at the update, so the output has no direct feedthrough.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem

from rolling_drake.hybrid.framework import HybridError


class HandCommand(LeafSystem):
    """nominal(t) plus a zero-order-held feedback policy(t, hybrid_state) (module docstring).

    Args:
        nominal: callable(t) -> (alpha_y, a_x, a_z).
        policy: callable(t, x16, body6) -> the feedback term (3), or None (open loop: zero).
        period: the policy's update period [s].
    """

    def __init__(self, nominal: Callable, policy: Callable | None = None, period: float = 1e-3):
        super().__init__()
        if not callable(nominal) or (policy is not None and not callable(policy)):
            raise HybridError("HandCommand: nominal (and policy) must be callables of time")
        if not (isinstance(period, int | float) and period > 0):
            raise HybridError(f"HandCommand: period must be > 0, got {period!r}")
        self._nominal, self._policy = nominal, policy
        self._state_port = self.DeclareVectorInputPort("hybrid_state", 16)
        self._body_port = self.DeclareVectorInputPort("object_state", 6)
        self._held = self.DeclareDiscreteState(3)
        self.DeclareVectorOutputPort(
            "hand_acceleration",
            BasicVector(3),
            self._calc_output,
            prerequisites_of_calc={self.time_ticket(), self.xd_ticket()},
        )
        if policy is not None:
            self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)

    def _update(self, context, discrete_state):
        x = np.asarray(self._state_port.Eval(context))
        body = np.asarray(self._body_port.Eval(context))
        value = np.asarray(self._policy(float(context.get_time()), x, body), dtype=float)
        if value.shape != (3,) or not np.all(np.isfinite(value)):
            raise HybridError(f"HandCommand: the policy returned {value!r}, not 3 finite numbers")
        discrete_state.get_mutable_vector(self._held).SetFromVector(value)
        return EventStatus.Succeeded()

    def _calc_output(self, context, output):
        u = np.asarray(self._nominal(float(context.get_time())), dtype=float)
        output.SetFromVector(u + context.get_discrete_state(self._held).CopyToVector())
