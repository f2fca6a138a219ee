"""Telemetry parsing on real state strings, and the ENU <-> rc stick mapping."""
import numpy as np
import pytest

from lcbf_tello import telemetry
from lcbf_tello.sticks import command_from_rc, rc_from_command

# Captured from real drones (SDK 3.0 with mission-pad fields; SDK 2.0 without).
SDK3 = ('mid:-1;x:-100;y:-100;z:-100;mpry:-1,-1,-1;pitch:0;roll:0;yaw:-3;vgx:0;vgy:0;vgz:1;templ:58;temph:60;'
        'tof:71;h:50;bat:82;baro:-57.14;time:14;agx:17.00;agy:-4.00;agz:-956.00;\r\n')
SDK2 = ('pitch:0;roll:0;yaw:29;vgx:0;vgy:0;vgz:0;templ:76;temph:78;tof:72;h:-10;bat:67;baro:235.23;time:38;'
        'agx:-22.00;agy:-15.00;agz:-1059.00;\r\n')


def test_sdk3_packet():
    t = telemetry.parse(SDK3)
    assert (t.roll_deg, t.pitch_deg, t.yaw_deg) == (0, 0, -3)
    assert t.height_m == pytest.approx(0.5) and t.tof_m == pytest.approx(0.71)
    assert t.battery_pct == 82 and t.temperature_c == pytest.approx(59.0) and t.baro_m == pytest.approx(-57.14)
    assert t.motor_time_s == 14
    assert t.pad_id == -1 and t.pad_position_m is None
    np.testing.assert_allclose(t.velocity_enu, [0, 0, -0.1], atol=1e-3)   # vgz +1 dm/s is down


def test_sdk2_packet_and_bytes():
    t = telemetry.parse(SDK2.encode('ascii'))
    assert t.yaw_deg == 29 and t.battery_pct == 67 and t.height_m == pytest.approx(-0.1)
    assert t.pad_id == -1


def test_mission_pad_and_velocity_axes():
    packet = telemetry.format_state(0, 0, 0, 10, 5, -3, 120, 50, pad=(3, 40, -20, 110))
    t = telemetry.parse(packet)
    assert t.pad_id == 3
    np.testing.assert_allclose(t.pad_position_m, [0.4, -0.2, 1.1])
    np.testing.assert_allclose(t.velocity_enu, [1.0, -0.5, 0.3])   # forward, right, down -> E, N, U at yaw 0
    t90 = telemetry.parse(telemetry.format_state(0, 0, 90, 10, 0, 0, 0, 50))  # facing south (clockwise 90)
    np.testing.assert_allclose(t90.velocity_enu, [0.0, -1.0, 0.0], atol=1e-12)


def test_djitellopy_dict_is_accepted():
    fields = {'pitch': 0, 'roll': 0, 'yaw': 29, 'vgx': 0, 'vgy': 0, 'vgz': 0, 'templ': 76, 'temph': 78,
              'tof': 72, 'h': -10, 'bat': 67, 'baro': 235.23, 'time': 38, 'agx': -22.0, 'agy': -15.0, 'agz': -1059.0}
    a, b = telemetry.from_fields(fields), telemetry.parse(SDK2)
    for name in a.__dataclass_fields__:
        np.testing.assert_equal(getattr(a, name), getattr(b, name))


@pytest.mark.parametrize('bad', ['pitch:0;roll', 'pitch:x;roll:0;yaw:0;vgx:0;vgy:0;vgz:0;h:0;bat:1;',
                                 'roll:0;yaw:0;vgx:0;vgy:0;vgz:0;h:0;bat:1;'])
def test_malformed_packets_raise(bad):
    with pytest.raises(ValueError):
        telemetry.parse(bad)


def test_sticks_at_yaw_0():
    assert rc_from_command([0.5, 0, 0]) == (0, 50, 0, 0)       # east = forward
    assert rc_from_command([0, 0.5, 0]) == (-50, 0, 0, 0)      # north = left
    assert rc_from_command([0, 0, -0.3]) == (0, 0, -30, 0)
    assert rc_from_command([3, -3, 3]) == (100, 100, 100, 0)   # clipped
    assert rc_from_command([np.nan, 0, 0]) == (0, 0, 0, 0)     # never a NaN stick


def test_sticks_round_trip_at_any_yaw():
    rng = np.random.default_rng(0)
    for _ in range(200):
        u = rng.uniform(-1, 1, 3)
        u[:2] /= max(1.0, np.linalg.norm(u[:2]))       # inside the stick range at every yaw
        yaw = rng.uniform(-180, 180)
        a, b, c, _ = rc_from_command(u, yaw)
        np.testing.assert_allclose(command_from_rc(a, b, c, yaw), u, atol=0.015)
        # the rc command and the telemetry agree on the axes
        v = telemetry.body_to_enu(b / 100, a / 100, -c / 100, yaw)
        np.testing.assert_allclose(v, command_from_rc(a, b, c, yaw), atol=1e-12)
