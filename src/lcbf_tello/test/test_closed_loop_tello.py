"""Closed loop with no hardware: map_server, planner, safety_filter and tello_bridge flying the Tello
emulator across the 4 x 4 x 4 m room of Table I(c) (the demo-tello run)."""
import json
import os
import shutil
import subprocess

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
