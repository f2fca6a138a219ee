"""The state the filter acts on: a measurement `stamp` old, predicted to now with the model and the inputs
the filter sent (delay compensation), optionally blended with the model's prediction of it (a fixed-gain
observer against white measurement noise), and how far off that estimate may be, from the innovations
(measurement - prediction); optionally, an estimate of the unmodelled acceleration from the velocity
innovations (a disturbance observer), which the prediction and the filter's model then include.
docs/safety.md gives the argument.
"""
import itertools
from collections import deque

import numpy as np

from .checks import non_negative
from .model_error import velocity_rows
from .sim import rk4_step

SENT_INPUTS = 100        # inputs kept (1 s at 10 ms): an older state is stale for the nodes anyway
ESTIMATE_GAP = 0.1       # (s) measurements further apart than this restart the observer from the measurement
INNOVATION_MEMORY = 0.01 # weight of a new innovation in the running mean of their squares (~100 samples)
DISTURBANCE_LIMIT = 20.0 # (m/s^2 per axis) the most the disturbance observer believes: one absurd measurement
                         # would otherwise make d^ inf, then nan, and every step after it invalid


class StateEstimator:
    """compensate_delay: predict from the stamp to now; measurement_weight w in (0, 1]: the estimate at a
    new stamp is prediction + w (measurement - prediction), so w = 1 takes the measurement as it is;
    track_error: keep the running mean of the squared innovations for error_variance(); disturbance_time tau
    (s, 0: off): learn the unmodelled acceleration d, entering the velocity states, with that time constant
    (disturbance: None when off, else the (n,) term the model's x' = f(x) + g(x) u lacks)."""

    def __init__(self, model, compensate_delay=True, measurement_weight=1.0, track_error=False, disturbance_time=0.0):
        if not 0.0 < measurement_weight <= 1.0:
            raise ValueError(f'measurement_weight must be in (0, 1], got {measurement_weight!r}')
        self.model = model
        self.compensate_delay = bool(compensate_delay)
        self.weight = float(measurement_weight)
        self.track_error = bool(track_error)
        self.disturbance_time = non_negative('disturbance_time', disturbance_time)
        self._velocity_rows = velocity_rows(model)
        self.reset()

    def reset(self):
        self._sent = deque(maxlen=SENT_INPUTS)       # (t, u): u was held from t on
        self._estimate = None                         # (stamp, x) of the last measurement's estimate
        self._innovation_sq = np.zeros(self.model.n)
        self._measured = None                         # (stamp, x) of the last measurement, as it came
        self.disturbance = np.zeros(self.model.n) if self.disturbance_time > 0 else None

    def error_variance(self):
        """Per state component, the variance of the estimate's error under white measurement noise of the
        innovations' size: with the model exact, innovation variance = 2 R / (2 - w) and error variance
        = w R / (2 - w) for noise variance R, so error = w / 2 x innovation (docs/safety.md)."""
        return 0.5 * self.weight * self._innovation_sq

    def record(self, t, u):
        """The filter returned u at t."""
        if self._sent and t < self._sent[-1][0]:
            self.reset()                              # time went back (a reset clock): the record is void
        self._sent.append((t, np.array(u, float)))

    def state(self, x, stamp, t, learn=True):
        """The state to act on at t, from measurement x taken at `stamp` <= t (learn: False when the stamp is only
        a guess, so the disturbance observer does not take a repeated measurement for a new one)."""
        if self.disturbance is not None and learn:
            self._learn_disturbance(x, stamp)
        if self.weight < 1.0 or self.track_error:
            x = self._blend(x, stamp)
        if self.compensate_delay and stamp < t:
            x = self.predict(x, stamp, t)
        return x

    def _blend(self, x, stamp):
        if self._estimate is not None:
            last_stamp, last = self._estimate
            if stamp == last_stamp:
                return last                           # the same measurement again: blended already
            if last_stamp < stamp <= last_stamp + ESTIMATE_GAP:
                predicted = self.predict(last, last_stamp, stamp)
                innovation = x - predicted
                self._innovation_sq += INNOVATION_MEMORY * (innovation ** 2 - self._innovation_sq)
                x = predicted + self.weight * innovation
        self._estimate = (stamp, x)
        return x

    def _learn_disturbance(self, x, stamp):
        """From one measurement to the next, dt apart, the velocity the prediction (with the estimate d^) missed is
        (d - d^) dt to first order: d^ moves by dt / tau of the way to d, a first-order lag with time constant tau
        that holds a constant d exactly; measurements further apart than ESTIMATE_GAP restart the pair, and d^
        stays within DISTURBANCE_LIMIT."""
        if self._measured is not None:
            last_stamp, last = self._measured
            if stamp == last_stamp:
                return                                # the same measurement again: learnt from already
            dt = stamp - last_stamp
            if 0.0 < dt <= ESTIMATE_GAP:
                rows = self._velocity_rows
                missed = x[rows] - self.predict(last, last_stamp, stamp)[rows]
                if np.isfinite(missed).all():
                    learnt = self.disturbance[rows] + min(1.0, dt / self.disturbance_time) * missed / dt
                    self.disturbance[rows] = np.clip(learnt, -DISTURBANCE_LIMIT, DISTURBANCE_LIMIT)
        self._measured = (stamp, np.array(x, float))

    def predict(self, x, t0, t1):
        """The model's state at t1 from x at t0 < t1 under the inputs recorded in between (RK4, one step
        per input held; before the first recorded input, the equilibrium input)."""
        sent = self._sent
        i = len(sent) - 1
        while i >= 0 and sent[i][0] > t0:          # back from the newest: the input held at t0
            i -= 1
        u, start = (sent[i][1] if i >= 0 else self.model.u_eq), t0
        for t_sent, u_sent in itertools.islice(sent, i + 1, None):
            if t_sent >= t1:
                break
            x = rk4_step(self.model, x, u, t_sent - start, self.disturbance)
            u, start = u_sent, t_sent
        return rk4_step(self.model, x, u, t1 - start, self.disturbance) if t1 > start else x
