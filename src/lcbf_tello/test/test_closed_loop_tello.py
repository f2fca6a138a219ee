"""Closed loop with no hardware: map_server, planner, safety_filter and tello_bridge flying the Tello
emulator across the 4 x 4 x 4 m room of Table I(c) (the demo-tello run); then with the emulator behind a
lossy link, as the Tello's Wi-Fi, that goes down for a second."""
import json
import os
import re
import shutil
import subprocess

import numpy as np
import pytest

from lcbf_ros.processes import executable

pytestmark = pytest.mark.skipif(os.geteuid() != 0 or shutil.which('ip') is None,
                                reason='the Tello test host needs root and iproute2')


def test_room_crossing_without_collision(tmp_path, node_env):
    # `ros2 run lcbf_tello demo` with no arguments, from outside the workspace: the installed tello_hw.yaml
    code = subprocess.run([executable('lcbf_tello', 'demo', node_env)], env=node_env, cwd=tmp_path,
                          timeout=300).returncode
    summary = json.loads((tmp_path / 'out' / 'demo-tello' / 'summary.json').read_text())
    print(f"tello closed loop: {summary['time_to_goal_s']} s, true min clearance {summary['min_clearance_m']} m, "
          f"h_min {summary['h_min']}")
    assert code == 0
    assert summary['reached_goal'] and not summary['collided']
    assert summary['min_clearance_m'] > 0 and summary['clearance_from'] == 'emulator true position'
    assert all(c == 0 for c in summary['node_exit_codes'].values())
    assert summary['recorded_messages']['/tello/battery'] > 0


def telemetry_age_ms(bridge_log):
    """The bridge's last logged estimate of the telemetry's age (ms)."""
    return int(re.findall(r'telemetry age (\d+) ms', bridge_log)[-1])


def test_over_a_lossy_link_down_for_a_second_the_drone_hovers_and_the_flight_resumes(tmp_path, node_env):
    """10% loss and 30 +/- 10 ms each way between the bridge and the emulator (lcbf_ros.lossy_link), and nothing
    at all for 1 s, 3 s into the flight (one flight for both: each took half a minute).  Over the lossy link the
    rc stream reaches the drone at about 90% of its 20 Hz, the drone never lands by itself (its 15 s watchdog),
    and the telemetry age the bridge stamps odom with is the link's one-way delay (half the commands' round trip)
    and half its poll period.  In the second without it the emulator's own rc timeout (0.5 s, an assumption: the
    SDK documents none) hovers the drone, the bridge reports the lost link once, and once the link is back the
    flight resumes and arrives with no collision."""
    code = subprocess.run([executable('lcbf_tello', 'demo', node_env), '--link', '0.1', '0.03', '0.01',
                           '--link-down', '3', '1'], env=node_env, cwd=tmp_path, timeout=300).returncode
    out = tmp_path / 'out' / 'demo-tello'
    summary = json.loads((out / 'summary.json').read_text())
    emulator_log, bridge_log = (out / 'emulator.log').read_text(), (out / 'tello_bridge.log').read_text()
    lines = [line.split(' ', 1) for line in emulator_log.splitlines() if ' rc ' in f' {line} ']
    gaps = np.diff([float(t) for t, text in lines if text.startswith('rc ')])
    flying = gaps[gaps < 0.9]        # the stream; not the pauses before take-off, after landing and the lost second
    print(f"rc at the drone {1 / flying.mean():.1f} Hz, largest gap {flying.max() * 1e3:.0f} ms")
    assert 14.0 <= 1 / flying.mean() <= 21.0                                   # 17 Hz under load
    assert 'landed by itself' not in bridge_log
    age = telemetry_age_ms(bridge_log)
    print(f'telemetry age {age} ms')
    assert 25 <= age <= 80                          # 30 ms each way, +/- 10, and 10 ms of the poll
    track = np.loadtxt(out / 'emulator_track.txt', ndmin=2)
    hover = float(next(line.split()[0] for line in emulator_log.splitlines() if 'rc timeout: hover' in line))
    before = track[(track[:, 0] > hover - 0.5) & (track[:, 0] <= hover)]
    after = track[(track[:, 0] > hover + 0.2) & (track[:, 0] <= hover + 0.6)]
    # The track is written at 10 Hz after each state, so under load a 0.2 s window held one row (a fresh clone).
    assert len(before) >= 2 and len(after) >= 2, (before, after)
    speed = [np.linalg.norm(np.diff(part[[0, -1], 1:], axis=0)) / np.ptp(part[:, 0]) for part in (before, after)]
    print(f"tello link down 1 s: {summary['time_to_goal_s']} s to the goal; the drone at {speed[0]:.2f} m/s before "
          f"the emulator's hover, {speed[1]:.2f} m/s 0.2-0.6 s after; "
          f"{bridge_log.count('link lost')} 'link lost' report(s)")
    assert code == 0 and summary['reached_goal'] and not summary['collided']
    # In flight: up to the last rc.  After it, the bridge's shutdown sends rc 0 0 0 0 and land over the same
    # 10% loss, and the emulator may time out once more before the land arrives (seen once in a fresh clone).
    in_flight = emulator_log[:list(re.finditer(r'^\S+ rc -?\d', emulator_log, re.M))[-1].start()]
    assert in_flight.count('rc timeout: hover') == 1
    assert speed[1] < 0.7 * speed[0] + 0.02          # v decays as exp(-t / 0.5 s): 0.46x on average; held: 1x
    # After take-off: on a slow start the bridge may also report the link before the emulator's first state.
    takeoff = float(next(line.split()[0] for line in emulator_log.splitlines() if line.endswith(' takeoff')))
    lost = [float(t) for t in re.findall(r'\[(\d+\.\d+)\] \[tello_bridge\]: link lost', bridge_log)]
    assert sum(t > takeoff for t in lost) == 1, lost
