"""The horizontal position from the Tello's velocity (pose_source velocity), through its coarse reports.

The Tello reports its velocity in whole dm/s: the truth lies within half a unit of the report, so a drone
flying at 0.04 m/s reports 0 and, integrated as reported, never moves while it creeps on (a drone holding
its goal at a few percent of stick left the room that way).  Here the model (tello_translational: v' = (gain
u - v) / tau, per axis) predicts the velocity from the sticks sent, and the prediction is clipped to the
report's interval on the drone's forward and right axes, where the truth is: exact while the model is
right, and within one unit of the truth however wrong it is (the report alone: half a unit, but blind below
it).  A model 50% off in gain and 3x in tau drifts about as the report integrated does (6-11 cm against 6 cm
over 20 s of changing sticks, test_dead_reckoning.py): fit the constants (scripts/fit_tello.py).
"""
import math

import numpy as np

from .telemetry import VELOCITY_UNIT, body_to_enu

VELOCITY_SIGMA = 0.05       # m/s: error of one velocity sample, integrated into the position's variance


class DeadReckoning:
    """Position (2,) and velocity (2,) east and north (m, m/s), and the position's variance (m^2)."""

    def __init__(self, origin_xy, gain_xy, tau_xy):
        self.position = np.array(origin_xy, float)
        self.velocity = np.zeros(2)
        self.variance = 0.0
        self.gain, self.tau = float(gain_xy), float(tau_xy)

    def update(self, reported_enu, yaw_deg, stick_enu, dt):
        """One state packet: its velocity (ENU, m/s; its first two), the yaw it came with, the sticks (ENU
        fractions, (2,)) flown since the last and the time since it (s)."""
        target = self.gain * np.asarray(stick_enu, float)
        predicted = target + (self.velocity - target) * math.exp(-dt / self.tau)
        forward, right = body_to_enu(1.0, 0.0, 0.0, yaw_deg)[:2], body_to_enu(0.0, 1.0, 0.0, yaw_deg)[:2]
        axes = np.array([forward, right])                       # ENU -> forward/right (orthonormal rows)
        reported = axes @ np.asarray(reported_enu, float)[:2]
        within = np.clip(axes @ predicted, reported - VELOCITY_UNIT / 2, reported + VELOCITY_UNIT / 2)
        velocity = axes.T @ within
        self.position = self.position + 0.5 * (self.velocity + velocity) * dt
        self.velocity = velocity
        self.variance += (VELOCITY_SIGMA * dt) ** 2
        return self.position, self.velocity
