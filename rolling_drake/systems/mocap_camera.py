"""MocapCamera: the station's motion-capture camera (RD-6 item 5), a discrete system.

Frame k is captured at t_k = k / rate (simulation time) from the true object pose
(x_T, y_T, theta_T) in the table frame T and delivered at t_k + latency, unless it is lost.
Every random draw of frame k comes from np.random.default_rng([seed, k]) in a fixed order
(`mocap_frame_draws`), so a run is reproducible from the seed alone and independent of the
integrator's steps:

- dropped: with probability drop_rate (independently per frame);
- occlusion: a burst starts at frame k with probability 1 - exp(-occlusion_rate / rate) (a
  Poisson process of occlusion_rate bursts per second) and hides the frames k, ...,
  k + n - 1, n = round(occlusion_length * rate) (overlapping bursts merge);
- noise: Gaussian, standard deviations (position_noise, position_noise, angle_noise); the
  delivered angle is wrapped to [-pi, pi) (what a camera reports).

Discrete state (three groups, each written by one event so simultaneous capture and delivery
do not overwrite each other): the queue of frames in flight (slots of (x, y, theta,
capture_time, valid), frame k in slot k mod the queue length), the delivered frame
(x, y, theta, capture_time) and the end of the current occlusion (a frame index).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from rolling_drake.config.station import CameraParams
from rolling_drake.errors import OptionsError

_SLOT = 5  # x, y, theta, capture_time, valid
# Before the first delivered frame the capture time is -inf and `fresh` is 0.
NO_FRAME_TIME = -math.inf
FRESH_PERIODS = 2.0


class FrameDraws(NamedTuple):
    """The random draws of one frame: dropped (bool), burst_start (bool), noise (3) [m, m,
    rad] (already scaled by the standard deviations)."""

    dropped: bool
    burst_start: bool
    noise: np.ndarray


def mocap_frame_draws(params: CameraParams, seed: int, frame_index: int) -> FrameDraws:
    """The draws of frame `frame_index` (np.random.default_rng([seed, frame_index]): one
    uniform for the drop, one for the burst start, then three standard normals)."""
    rng = np.random.default_rng([seed, frame_index])
    drop, burst = rng.random(2)
    noise = rng.standard_normal(3) * (
        params.position_noise,
        params.position_noise,
        params.angle_noise,
    )
    burst_probability = -math.expm1(-params.occlusion_rate / params.rate)
    return FrameDraws(bool(drop < params.drop_rate), bool(burst < burst_probability), noise)


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


class MocapCamera(LeafSystem):
    """A motion-capture camera with noise, latency, dropped frames and occlusion bursts
    (see the module docstring).

    Args:
        params: rate [Hz], position_noise [m], angle_noise [rad], latency [s], drop_rate,
            occlusion_rate [1/s], occlusion_length [s] (config.station.CameraParams).
        seed: the seed of every draw (a non-negative integer).

    Input ports:
        true_pose: the object's true pose (x_T, y_T [m], theta_T [rad]) in T (3).
    Output ports:
        object_pose: the latest delivered frame (x_T, y_T [m], theta_T [rad] in [-pi, pi))
            (3; zeros before the first).
        capture_time: the simulation time that frame was captured [s] (1; -inf before the
            first).
        fresh: 1.0 when that frame is at most two camera periods old (t - capture_time <=
            2 / rate), else 0.0 (1).
    """

    def __init__(self, params: CameraParams, seed: int):
        super().__init__()
        params.validate("camera")
        if not isinstance(seed, int | np.integer) or seed < 0:
            raise OptionsError("camera.seed", f"must be a non-negative integer, got {seed!r}")
        self.params, self.seed = params, int(seed)
        self.period = 1.0 / params.rate
        self.latency = float(params.latency)
        self.burst_frames = round(params.occlusion_length * params.rate)
        # Frames in flight at once: those captured within the latency, plus the new one.
        self.queue_length = math.floor(self.latency / self.period + 1e-9) + 1
        self._true_pose = self.DeclareVectorInputPort("true_pose", 3)
        self._queue = self.DeclareDiscreteState(np.zeros(_SLOT * self.queue_length))
        self._delivered = self.DeclareDiscreteState(
            BasicVector(np.array([0.0, 0.0, 0.0, NO_FRAME_TIME]))
        )
        self._occluded_until = self.DeclareDiscreteState(1)
        ticket = {self.discrete_state_ticket(self._delivered)}
        self.DeclareVectorOutputPort(
            "object_pose", 3, self._calc_pose, prerequisites_of_calc=ticket
        )
        self.DeclareVectorOutputPort(
            "capture_time", 1, self._calc_capture_time, prerequisites_of_calc=ticket
        )
        self.DeclareVectorOutputPort(
            "fresh", 1, self._calc_fresh, prerequisites_of_calc=ticket | {self.time_ticket()}
        )
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._capture)
        if self.latency > 0.0:
            self.DeclarePeriodicDiscreteUpdateEvent(self.period, self.latency, self._deliver)

    def _frame_index(self, t: float) -> int:
        return round(t * self.params.rate)

    def _capture(self, context, discrete_state):
        k = self._frame_index(context.get_time())
        draws = mocap_frame_draws(self.params, self.seed, k)
        occluded_until = context.get_discrete_state(self._occluded_until).GetAtIndex(0)
        if draws.burst_start and self.burst_frames > 0:
            occluded_until = max(occluded_until, float(k + self.burst_frames))
            discrete_state.get_mutable_vector(self._occluded_until).SetAtIndex(0, occluded_until)
        valid = not draws.dropped and k >= occluded_until
        x, y, theta = (self._true_pose.Eval(context) + draws.noise).tolist()
        frame = [x, y, _wrap(theta), k * self.period, 1.0 if valid else 0.0]
        if self.latency == 0.0:  # delivered at once
            if valid:
                discrete_state.get_mutable_vector(self._delivered).SetFromVector(frame[:4])
            return
        queue = discrete_state.get_mutable_vector(self._queue)
        slot = (k % self.queue_length) * _SLOT
        for i, value in enumerate(frame):
            queue.SetAtIndex(slot + i, value)

    def _deliver(self, context, discrete_state):
        # Frame k arrives at t_k + latency; it was queued at t_k (read from the context: a
        # capture at this same instant writes another slot).
        k = self._frame_index(context.get_time() - self.latency)
        if k < 0:
            return
        queue = context.get_discrete_state(self._queue).value()
        slot = (k % self.queue_length) * _SLOT
        frame = queue[slot : slot + _SLOT]
        if frame[4] == 1.0 and self._frame_index(frame[3]) == k:
            discrete_state.get_mutable_vector(self._delivered).SetFromVector(frame[:4])

    def _delivered_frame(self, context):
        return context.get_discrete_state(self._delivered).value()

    def _calc_pose(self, context, output):
        output.SetFromVector(self._delivered_frame(context)[:3])

    def _calc_capture_time(self, context, output):
        output.SetAtIndex(0, self._delivered_frame(context)[3])

    def _calc_fresh(self, context, output):
        age = context.get_time() - self._delivered_frame(context)[3]
        output.SetAtIndex(0, 1.0 if age <= FRESH_PERIODS * self.period * (1 + 1e-9) else 0.0)
