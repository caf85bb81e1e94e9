"""JointEncoders: the arm's joint encoders (RD-6 item 5), a discrete system.

Every 1 / rate seconds (and once at initialization) the joint angles are quantized to
counts_per_revolution counts, q_m = round(q / step) step with step = 2 pi / counts, and the
velocity estimate is the quantized angles' difference over the elapsed time passed through a
first-order low-pass filter with cutoff f_c [Hz] (exact discretization of
v' = 2 pi f_c (raw - v): v <- v + (1 - exp(-2 pi f_c dt)) (raw - v)). The initialization
sample starts the estimate at zero (an encoder measures no velocity). No randomness: the
quantization is the encoders' only error.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import LeafSystem

from rolling_drake.config.station import EncoderParams

# Discrete state: q_measured (3), v_estimated (3), status_time (1).
_Q, _V, _TIME, _SIZE = slice(0, 3), slice(3, 6), 6, 7


class JointEncoders(LeafSystem):
    """Quantized joint angles and filtered-difference velocities at a fixed rate.

    Args:
        params: rate [Hz], counts_per_revolution, velocity_cutoff [Hz]
            (config.station.EncoderParams).

    Input ports:
        arm_state: the true (q [rad], v [rad/s]) (6); only q is read.
    Output ports (from the discrete state):
        position_measured: the quantized joint angles (3) [rad].
        velocity_estimated: the filtered differences (3) [rad/s].
        status_time: the time of the latest sample (1) [s].
    """

    def __init__(self, params: EncoderParams):
        super().__init__()
        params.validate("encoders")
        self.params = params
        self.period = 1.0 / params.rate
        self.step = 2.0 * math.pi / params.counts_per_revolution
        self._omega_c = 2.0 * math.pi * params.velocity_cutoff
        self._arm_state = self.DeclareVectorInputPort("arm_state", 6)
        self._xd = self.DeclareDiscreteState(_SIZE)
        ticket = {self.xd_ticket()}
        for name, size, index in (
            ("position_measured", 3, _Q),
            ("velocity_estimated", 3, _V),
            ("status_time", 1, slice(_TIME, _TIME + 1)),
        ):
            self.DeclareVectorOutputPort(
                name, size, self._output(index), prerequisites_of_calc=ticket
            )
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._sample)

    def quantize(self, q) -> np.ndarray:
        """The angles q [rad] rounded to whole counts."""
        return np.round(np.asarray(q, dtype=float) / self.step) * self.step

    def _output(self, index):
        def calc(context, output):
            output.SetFromVector(context.get_discrete_state(self._xd).value()[index])

        return calc

    def SetSample(self, context, arm_state, t: float = 0.0) -> None:
        """Sets the held sample (quantized angles, zero velocity estimate, time t) in this
        system's context: what the other systems read at initialization, whose events all see
        the state from before any of them updates."""
        x = np.zeros(_SIZE)
        x[_Q] = self.quantize(np.asarray(arm_state, dtype=float)[:3])
        x[_TIME] = t
        context.get_mutable_discrete_state(self._xd).SetFromVector(x)

    def _initialize(self, context, discrete_state):
        x = np.zeros(_SIZE)
        x[_Q] = self.quantize(self._arm_state.Eval(context)[:3])
        x[_TIME] = context.get_time()
        discrete_state.get_mutable_vector(self._xd).SetFromVector(x)

    def _sample(self, context, discrete_state):
        # Scalar arithmetic (the same IEEE operations as quantize and the vector filter: round
        # halves to even like np.round), without numpy's per-call cost at this size.
        t = context.get_time()
        x = context.get_discrete_state(self._xd).value().tolist()
        step = self.step
        angles = self._arm_state.Eval(context)[:3].tolist()
        if all(map(math.isfinite, angles)):
            # (a zero count keeps the angle's sign, as np.round's -0.0 does)
            q = [(n * step if (n := round(a / step)) else math.copysign(0.0, a)) for a in angles]
        else:  # round() has no NaN or infinity
            q = self.quantize(angles).tolist()
        v = x[3:6]
        dt = t - x[_TIME]
        if dt > 0.0:  # the first periodic sample may coincide with the initialization's
            gain = -math.expm1(-self._omega_c * dt)
            v = [vi + gain * ((qi - pi) / dt - vi) for qi, pi, vi in zip(q, x[0:3], v, strict=True)]
        discrete_state.get_mutable_vector(self._xd).SetFromVector([*q, *v, t])
