"""Fit the tello_translational constants to a recorded flight (an MCAP from the demo recorder).

    python scripts/fit_tello.py out/demo-tello/recording.mcap

Per ENU axis the model is v' = (gain u - v) / tau, u the stick fraction on /cmd/safe and v the
velocity on /odom.  Between two /odom samples dt apart, with u held, exactly
    v1 = exp(-dt/tau) v0 + gain (1 - exp(-dt/tau)) u,
and (gain, tau) minimise the squared error of that prediction: one pair shared by x and y, one
for z.  Prints model_constants for config/tello_hw.yaml: the four fitted constants, and stick_max, the
stick box the filter may use, which a flight cannot reveal: it is taken as given (--stick-max) and printed
apart as such.  Then the residual: the largest acceleration the fitted model does not explain (each step's
prediction error over its dt), the safety_filter's disturbance_bound that covers it.
"""
import argparse
import sys

import numpy as np
from scipy.optimize import least_squares


def load_recording(path):
    """(t_odom (K,), v (K, 3), t_cmd (J,), u (J, 3)) from an MCAP with /odom and /cmd/safe."""
    from mcap_ros2.reader import read_ros2_messages
    odom, cmd = [], []
    for m in read_ros2_messages(path, topics=['/odom', '/cmd/safe']):
        t = m.log_time_ns * 1e-9
        if m.channel.topic == '/odom':
            v = m.ros_msg.twist.twist.linear           # level attitude: body axes are ENU
            odom.append((t, v.x, v.y, v.z))
        else:
            u = m.ros_msg.vector
            cmd.append((t, u.x, u.y, u.z))
    if len(odom) < 10 or not cmd:
        raise ValueError(f'{path}: needs /odom and /cmd/safe messages (got {len(odom)} and {len(cmd)})')
    odom, cmd = np.array(odom), np.array(cmd)
    return odom[:, 0], odom[:, 1:], cmd[:, 0], cmd[:, 1:]


def held_command(t_odom, t_cmd, u):
    """The command in force at each odom time (the latest before it; zero before the first)."""
    idx = np.searchsorted(t_cmd, t_odom, side='right') - 1
    return np.where(idx[:, None] >= 0, u[np.maximum(idx, 0)], 0.0)


def fit_axis(dt, v0, v1, u):
    """(gain, tau, rms) for one axis (or stacked axes sharing them)."""
    def residual(p):
        gain, tau = p
        a = np.exp(-dt / tau)
        return v1 - (a * v0 + gain * (1 - a) * u)
    result = least_squares(residual, x0=[1.0, 0.5], bounds=([1e-3, 1e-3], [20.0, 20.0]))
    return result.x[0], result.x[1], float(np.sqrt(np.mean(result.fun ** 2)))


def fit(t_odom, v, t_cmd, u):
    """{'gain_xy', 'tau_xy', 'gain_z', 'tau_z', 'rms_xy', 'rms_z'} from velocity and command histories."""
    held = held_command(t_odom, t_cmd, u)[:-1]
    dt = np.diff(t_odom)
    ok = dt > 0
    stacked = fit_axis(np.r_[dt[ok], dt[ok]], np.r_[v[:-1][ok, 0], v[:-1][ok, 1]],
                       np.r_[v[1:][ok, 0], v[1:][ok, 1]], np.r_[held[ok, 0], held[ok, 1]])
    z = fit_axis(dt[ok], v[:-1][ok, 2], v[1:][ok, 2], held[ok, 2])
    # What the fitted model leaves unexplained, as an acceleration: the prediction's error over each step / dt.
    gain, tau = np.array([stacked[0], stacked[0], z[0]]), np.array([stacked[1], stacked[1], z[1]])
    a = np.exp(-dt[ok, None] / tau)
    error = v[1:][ok] - (a * v[:-1][ok] + gain * (1 - a) * held[ok])
    accel = np.linalg.norm(error, axis=1) / dt[ok]
    return {'gain_xy': stacked[0], 'tau_xy': stacked[1], 'rms_xy': stacked[2],
            'gain_z': z[0], 'tau_z': z[1], 'rms_z': z[2],
            'accel_p99': float(np.percentile(accel, 99)), 'accel_max': float(accel.max())}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('recording', help='MCAP file with /odom and /cmd/safe')
    parser.add_argument('--stick-max', type=float, default=1.0,
                        help='the fifth constant, given, not fitted: the stick box the filter may use')
    args = parser.parse_args(argv)
    try:
        r = fit(*load_recording(args.recording))
    except (ValueError, OSError) as e:
        print(f'fit_tello: error: {e}', file=sys.stderr)
        return 2
    print(f"gain_xy {r['gain_xy']:.3f} m/s, tau_xy {r['tau_xy']:.3f} s (rms {r['rms_xy']:.3f} m/s); "
          f"gain_z {r['gain_z']:.3f} m/s, tau_z {r['tau_z']:.3f} s (rms {r['rms_z']:.3f} m/s)")
    print(f"unmodelled acceleration, |prediction error| / dt: p99 {r['accel_p99']:.3f}, max {r['accel_max']:.3f} "
          f"m/s^2 (measurement noise counts in it): safety_filter's disturbance_bound: {r['accel_max']:.3f}")
    print(f"fitted: gain_xy, gain_z, tau_xy, tau_z; given, not fitted: stick_max {args.stick_max} (--stick-max)")
    print(f"model_constants: [{r['gain_xy']:.3f}, {r['gain_z']:.3f}, {r['tau_xy']:.3f}, {r['tau_z']:.3f}, "
          f"{args.stick_max}]")
    return 0


if __name__ == '__main__':
    sys.exit(main())
