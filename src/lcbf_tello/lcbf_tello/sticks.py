"""The one place where the model's command becomes Tello rc sticks.

tello_translational's input u = [ux, uy, uz] is a stick fraction along east, north, up (ENU).
The Tello's `rc a b c d` takes integers in -100..100: a = left/right (+ right), b = forward/back
(+ forward), c = up/down (+ up), d = yaw rate (+ clockwise).  With yaw psi (clockwise, degrees,
0 = the take-off heading = map +x):
    forward =  cos(psi') ux + sin(psi') uy,   right = sin(psi') ux - cos(psi') uy,   psi' = -psi
so at yaw 0: b = 100 ux, a = -100 uy, c = 100 uz.  We never command yaw.
"""
import math

import numpy as np


def rc_from_command(u, yaw_deg=0.0):
    """(a, b, c, d) integers in -100..100 for ENU stick fractions u (3,); NaN or Inf gives hover (0, 0, 0, 0)."""
    u = np.asarray(u, float)
    if u.shape != (3,) or not np.all(np.isfinite(u)):
        return 0, 0, 0, 0
    heading = -math.radians(yaw_deg)
    c, s = math.cos(heading), math.sin(heading)
    forward = c * u[0] + s * u[1]
    right = s * u[0] - c * u[1]
    sticks = np.clip(np.rint(100 * np.array([right, forward, u[2]])), -100, 100).astype(int)
    return int(sticks[0]), int(sticks[1]), int(sticks[2]), 0


def command_from_rc(a, b, c, yaw_deg=0.0):
    """ENU stick fractions (3,) from rc a (right), b (forward), c (up): the inverse, for the emulator."""
    heading = -math.radians(yaw_deg)
    cos, sin = math.cos(heading), math.sin(heading)
    right, forward = a / 100.0, b / 100.0
    return np.array([cos * forward + sin * right, sin * forward - cos * right, c / 100.0])
