"""Tello state packets (SDK 2.0/3.0 text, 10 Hz on UDP 8890), parsed to SI units and ENU.

    mid:-1;x:-100;y:-100;z:-100;mpry:-1,-1,-1;pitch:0;roll:0;yaw:-3;vgx:0;vgy:0;vgz:1;templ:58;
    temph:60;tof:71;h:50;bat:82;baro:-57.14;time:14;agx:17.00;agy:-4.00;agz:-956.00;

Angles in degrees; vgx/vgy/vgz in dm/s along the drone's forward/right/down axes; h, tof and the
mission-pad x/y/z in cm; baro in m; bat in %; templ/temph in deg C; time in s of motor time.
The mission-pad fields are present on SDK 3.0 (Robomaster TT, Tello EDU); mid < 0 means no pad.
No ROS import: the bridge node, the emulator and the tests share this module.
"""
import math
from dataclasses import dataclass

import numpy as np

INT_FIELDS = ('mid', 'x', 'y', 'z', 'pitch', 'roll', 'yaw', 'vgx', 'vgy', 'vgz', 'templ', 'temph', 'tof', 'h',
              'bat', 'time')
FLOAT_FIELDS = ('baro', 'agx', 'agy', 'agz')
REQUIRED = ('pitch', 'roll', 'yaw', 'vgx', 'vgy', 'vgz', 'h', 'bat')
VELOCITY_UNIT = 0.1        # m/s per dm/s


@dataclass(frozen=True)
class Telemetry:
    """One state packet. velocity_enu (3,) in m/s; height_m and tof_m in m; pad_position_m (3,) in the
    pad's frame, or None without a pad."""

    roll_deg: float
    pitch_deg: float
    yaw_deg: float
    velocity_enu: np.ndarray
    height_m: float
    tof_m: float
    battery_pct: int
    temperature_c: float
    baro_m: float
    motor_time_s: int
    pad_id: int
    pad_position_m: np.ndarray


def parse_fields(packet):
    """{'field': value} of a state string, numbers converted; ValueError on a malformed packet."""
    if isinstance(packet, bytes):
        packet = packet.decode('ascii')
    fields = {}
    for item in packet.strip().strip(';').split(';'):
        if not item:
            continue
        key, sep, value = item.partition(':')
        if not sep:
            raise ValueError(f'malformed state field {item!r}')
        key = key.strip()
        if key in INT_FIELDS:
            fields[key] = int(value)
        elif key in FLOAT_FIELDS:
            fields[key] = float(value)
        elif key == 'mpry':
            fields[key] = tuple(int(v) for v in value.split(','))
        else:
            fields[key] = value
    return fields


def body_to_enu(forward, right, down, yaw_deg):
    """A vector on the drone's forward/right/down axes in ENU, for the Tello's yaw (clockwise, deg).

    Yaw 0 is the heading at take-off, which the bridge takes as map +x (east)."""
    heading = -math.radians(yaw_deg)          # ENU yaw is counter-clockwise
    c, s = math.cos(heading), math.sin(heading)
    return np.array([c * forward + s * right, s * forward - c * right, -down])


def from_fields(fields):
    """Telemetry from parsed fields (ours or djitellopy's get_current_state()); ValueError if incomplete."""
    missing = [k for k in REQUIRED if k not in fields]
    if missing:
        raise ValueError(f'state packet lacks {missing}')
    yaw = float(fields['yaw'])
    velocity = body_to_enu(fields['vgx'] * VELOCITY_UNIT, fields['vgy'] * VELOCITY_UNIT,
                           fields['vgz'] * VELOCITY_UNIT, yaw)
    pad = int(fields.get('mid', -1))
    pad_position = None
    if pad >= 0:
        pad_position = np.array([fields['x'], fields['y'], fields['z']], float) / 100.0
    return Telemetry(
        roll_deg=float(fields['roll']), pitch_deg=float(fields['pitch']), yaw_deg=yaw, velocity_enu=velocity,
        height_m=fields['h'] / 100.0, tof_m=fields.get('tof', 0) / 100.0, battery_pct=int(fields['bat']),
        temperature_c=(fields.get('templ', 0) + fields.get('temph', 0)) / 2.0, baro_m=float(fields.get('baro', 0.0)),
        motor_time_s=int(fields.get('time', 0)), pad_id=pad, pad_position_m=pad_position)


def parse(packet):
    """Telemetry of one raw state packet (str or bytes)."""
    return from_fields(parse_fields(packet))


def format_state(roll, pitch, yaw, vgx, vgy, vgz, h, bat, tof=10, templ=60, temph=63, baro=0.0, time_s=0,
                 pad=None):
    """A state string in the Tello's own format (the emulator sends these). pad: (id, x, y, z) in cm."""
    mid, px, py, pz = pad if pad is not None else (-1, -100, -100, -100)
    return (f'mid:{mid};x:{px};y:{py};z:{pz};mpry:0,0,0;pitch:{pitch};roll:{roll};yaw:{yaw};vgx:{vgx};'
            f'vgy:{vgy};vgz:{vgz};templ:{templ};temph:{temph};tof:{tof};h:{h};bat:{bat};baro:{baro:.2f};'
            f'time:{time_s};agx:0.00;agy:0.00;agz:-1000.00;\r\n')
