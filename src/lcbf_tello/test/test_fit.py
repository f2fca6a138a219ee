"""scripts/fit_tello.py recovers the model constants from a recorded flight."""
import importlib.util
import os

import numpy as np
from builtin_interfaces.msg import Time

from lcbf_core import models
from lcbf_core.model_error import disturbance
from lcbf_core.sim import rk4_step
from lcbf_ros.commands import input_to_msg
from lcbf_ros.conversions import state_to_odom

ROOT = os.path.join(os.path.dirname(__file__), '..', '..', '..')
spec = importlib.util.spec_from_file_location('fit_tello', os.path.join(ROOT, 'scripts', 'fit_tello.py'))
fit_tello = importlib.util.module_from_spec(spec)
spec.loader.exec_module(fit_tello)


def fly(constants, seconds=60.0, seed=0, gust=(0.0, 0.0, 0.0)):
    """10 Hz /odom and 20 Hz stick commands (random, held 0.5 s) of the model with these constants, pushed by
    a constant unmodelled acceleration `gust` (m/s^2)."""
    model = models.from_constants('tello_translational', constants)
    rng = np.random.default_rng(seed)
    x, u = model.equilibrium([2, 2, 1]), np.zeros(3)
    odom, cmd = [], []
    for i in range(int(seconds * 1000)):
        t = i * 1e-3
        if i % 500 == 0:
            u = rng.uniform(-0.8, 0.8, 3)
        if i % 50 == 0:
            cmd.append((t, u.copy()))
        if i % 100 == 0:
            odom.append((t, x.copy()))
        x = rk4_step(model, x, u, 1e-3, disturbance(model, np.array(gust)))
    return model, odom, cmd


def test_fit_recovers_the_constants():
    model, odom, cmd = fly([1.3, 0.7, 0.45, 0.25])
    t_odom = np.array([t for t, _ in odom])
    v = np.array([x[[1, 3, 5]] for _, x in odom])
    r = fit_tello.fit(t_odom, v, np.array([t for t, _ in cmd]), np.array([u for _, u in cmd]))
    assert abs(r['gain_xy'] - 1.3) < 0.02 and abs(r['tau_xy'] - 0.45) < 0.01
    assert abs(r['gain_z'] - 0.7) < 0.02 and abs(r['tau_z'] - 0.25) < 0.01
    assert r['accel_max'] < 0.05                   # the model itself: nothing unexplained


def test_the_fit_residual_is_the_unmodelled_acceleration():
    """A constant 0.5 m/s^2 push along x that the model does not have: the residual that sets
    disturbance_bound is about its size (a part the fitted gain and tau absorb, the fit's error added)."""
    model, odom, cmd = fly([1.3, 0.7, 0.45, 0.25], gust=(0.5, 0.0, 0.0))
    t_odom = np.array([t for t, _ in odom])
    v = np.array([x[[1, 3, 5]] for _, x in odom])
    r = fit_tello.fit(t_odom, v, np.array([t for t, _ in cmd]), np.array([u for _, u in cmd]))
    assert 0.25 < r['accel_p99'] <= r['accel_max'] < 1.0


def test_fit_from_an_mcap_recording(tmp_path, capsys):
    from mcap.writer import Writer
    from rclpy.serialization import serialize_message

    from lcbf_ros.recorder import message_definition
    model, odom, cmd = fly([0.9, 0.6, 0.6, 0.35], seconds=40.0, seed=1)
    path = tmp_path / 'flight.mcap'
    with open(path, 'wb') as fh:
        writer = Writer(fh)
        writer.start(profile='ros2')
        channels = {}
        for topic, type_name in (('/odom', 'nav_msgs/msg/Odometry'), ('/cmd/safe', 'geometry_msgs/msg/Vector3Stamped')):
            schema = writer.register_schema(type_name, 'ros2msg', message_definition(type_name).encode())
            channels[topic] = writer.register_channel(topic, 'cdr', schema)
        messages = [(t, '/odom', state_to_odom(model, x, Time())) for t, x in odom] + \
                   [(t, '/cmd/safe', input_to_msg(u, Time())) for t, u in cmd]
        for t, topic, msg in sorted(messages, key=lambda m: (m[0], m[1] == '/odom')):
            ns = int(1e9 + t * 1e9)
            writer.add_message(channels[topic], log_time=ns, publish_time=ns, data=serialize_message(msg))
        writer.finish()
    r = fit_tello.fit(*fit_tello.load_recording(str(path)))
    assert abs(r['gain_xy'] - 0.9) < 0.03 and abs(r['tau_xy'] - 0.6) < 0.02
    assert abs(r['gain_z'] - 0.6) < 0.03 and abs(r['tau_z'] - 0.35) < 0.02
    assert fit_tello.main([str(path), '--stick-max', '0.7']) == 0
    printed = capsys.readouterr().out
    assert 'given, not fitted: stick_max 0.7' in printed       # the fifth constant is not presented as fitted
    assert printed.strip().endswith(', 0.7]')
