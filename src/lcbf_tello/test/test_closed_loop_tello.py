"""Closed loop with no hardware: map_server, planner, safety_filter and tello_bridge flying the Tello
emulator across the 4 x 4 x 4 m room of Table I(c) (the demo-tello run)."""
import json
import os
import shutil

import pytest

from lcbf_ros import demo

ROOT = os.path.join(os.path.dirname(__file__), '..', '..', '..')
pytestmark = pytest.mark.skipif(os.geteuid() != 0 or shutil.which('ip') is None
                                or not os.path.exists(os.path.join(ROOT, 'install', 'lcbf_tello')),
                                reason='needs root, iproute2 and `make build`')


def test_room_crossing_without_collision(tmp_path, domain_id):
    out = tmp_path / 'demo-tello'
    code = demo.main(['--tello', '--config', os.path.join(ROOT, 'config', 'tello_hw.yaml'), '--out', str(out),
                      '--install', os.path.join(ROOT, 'install'), '--timeout', '90', '--domain-id', str(domain_id)])
    summary = json.loads((out / 'summary.json').read_text())
    print(f"tello closed loop: {summary['time_to_goal_s']} s, true min clearance {summary['min_clearance_m']} m, "
          f"h_min {summary['h_min']}")
    assert code == 0
    assert summary['reached_goal'] and not summary['collided']
    assert summary['min_clearance_m'] > 0 and summary['clearance_from'] == 'emulator true position'
    assert all(c == 0 for c in summary['node_exit_codes'].values())
    assert summary['recorded_messages']['/tello/battery'] > 0
