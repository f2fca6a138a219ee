"""Several Tellos from one ground station: one tello_bridge process (real djitellopy, its sockets shared) flies
three Tello emulators, each in a network namespace of its own at its own address (station mode behind one
router).  Each drone has its node in its namespace, its rc stream and its watchdogs: one drone's lost link
is reported for that drone only, and the others fly on; on shutdown every drone lands."""
import json
import os
import shutil
import signal
import subprocess
import time

import numpy as np
import pytest
import rclpy
import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Vector3Stamped
from nav_msgs.msg import Odometry
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from std_srvs.srv import Trigger

from lcbf_ros.commands import input_to_msg
from lcbf_ros.processes import executable, stop_nodes
from lcbf_ros.qos import STREAM
from lcbf_tello.testhost import EmulatedTello

pytestmark = pytest.mark.skipif(os.geteuid() != 0 or shutil.which('ip') is None,
                                reason='the Tello test host needs root and iproute2')
NAMES = ('/tello1', '/tello2', '/tello3')


@pytest.mark.timing
def test_one_bridge_flies_three_drones_and_a_lost_link_is_that_drones_alone(tmp_path, domain_id, node_env):
    tellos = [EmulatedTello((3 * domain_id + i) % 250, str(tmp_path / f'emulator{i}.log'), env=node_env).start()
              for i in range(3)]
    config = tmp_path / 'fleet.yaml'
    config.write_text(yaml.safe_dump({'/**/tello_bridge': {'ros__parameters': {
        'command_timeout': 1, 'drones': [f'{t.address} {name} {i} 0.0 0.0' for i, (t, name) in
                                         enumerate(zip(tellos, NAMES))]}}}))
    log = open(tmp_path / 'bridge.log', 'w')
    bridge = subprocess.Popen([executable('lcbf_tello', 'tello_bridge', node_env), '--ros-args', '--params-file',
                               str(config)], env=node_env, cwd=tmp_path, stdout=log, stderr=subprocess.STDOUT,
                              start_new_session=True)
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    try:
        node = rclpy.create_node('fleet_probe', context=ctx)
        executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        odom, diags = {name: [] for name in NAMES}, []
        for name in NAMES:
            node.create_subscription(Odometry, f'{name}/odom', odom[name].append, STREAM)
        node.create_subscription(DiagnosticArray, '/diagnostics', lambda m: diags.extend(
            (time.time(), s.name, s.level, s.message) for s in m.status), 50)
        pubs = {name: node.create_publisher(Vector3Stamped, f'{name}/cmd/safe', STREAM) for name in NAMES}

        def spin(seconds, until=lambda: False, command=True):
            end = time.monotonic() + seconds
            while time.monotonic() < end and not until():
                if command:            # drone i is sent east at 0.1 (i + 1): its own sticks tell its stream apart
                    for i, name in enumerate(NAMES):
                        pubs[name].publish(input_to_msg(np.array([0.1 * (i + 1), 0.0, 0.0]),
                                                        node.get_clock().now().to_msg()))
                executor.spin_once(timeout_sec=0.01)
            return until()
        assert spin(30.0, until=lambda: all(len(o) > 5 for o in odom.values()), command=False), \
            {n: len(o) for n, o in odom.items()}
        # each drone's odom starts at its own take-off point
        np.testing.assert_allclose([odom[n][-1].pose.pose.position.x for n in NAMES], [0.0, 1.0, 2.0], atol=0.05)
        for name in NAMES:
            client = node.create_client(Trigger, f'{name}/tello_bridge/takeoff')
            assert client.wait_for_service(timeout_sec=10.0)
            future = client.call_async(Trigger.Request())
            assert spin(10.0, until=future.done, command=False) and future.result().success, name
        t0 = time.time()
        spin(2.0)
        for i, tello in enumerate(tellos):
            rc = [text for t, text in tello.received() if t > t0 + 0.5 and text.startswith('rc ')]
            assert len(rc) >= 20 and set(rc) == {f'rc 0 {10 * (i + 1)} 0 0'}, (i, set(rc), len(rc))
        tellos[1].kill_emulator()                   # the second drone's link goes
        killed = time.time()
        assert spin(3.0, until=lambda: any(t > killed and s == '/tello2/tello_bridge' and lvl == DiagnosticStatus.ERROR
                                           and 'link lost' in msg for t, s, lvl, msg in diags))
        spin(2.0)
        after = [(s, lvl) for t, s, lvl, msg in diags if t > killed + 1.0]
        assert {s for s, lvl in after if lvl == DiagnosticStatus.ERROR} == {'/tello2/tello_bridge'}, set(after)
        for i in (0, 2):                            # the other two fly on
            assert sum(t > killed + 1.0 and text.startswith('rc ') for t, text in tellos[i].received()) >= 20
        os.killpg(bridge.pid, signal.SIGTERM)
        assert bridge.wait(20) == 0
        for i in (0, 2):
            assert any(text == 'land' for _, text in tellos[i].received()), i
    finally:
        rclpy.try_shutdown(context=ctx)
        stop_nodes({'tello_bridge': bridge})
        log.close()
        for tello in tellos:
            tello.remove()


def test_three_tellos_swap_places_in_the_room(tmp_path, node_env):
    """`ros2 run lcbf_tello demo_swarm`, from outside the workspace: one bridge, three emulators, a filter and a
    planner per drone, in the 4 m room (its walls); every drone arrives, none touches a wall or another (on the
    emulators' truth), and each one's odom (reckoned from its velocity reports and sticks) stays within 0.5 m of
    its truth horizontally (0.04-0.32 m in five runs beside a CPU hog, the worst where the starved bridge's odom
    had gaps of 0.9 s; integrated as reported, a drone crept 3 m out of the room unseen)."""
    # 150 s, not the demo's 90: beside a CPU hog the swap took up to 49 s (a drone stuck behind the others until its
    # stuck_retry; 70 s before the dead reckoning): room for a slower host.
    code = subprocess.run([executable('lcbf_tello', 'demo_swarm', node_env), '--timeout', '150'], env=node_env,
                          cwd=tmp_path, timeout=300).returncode
    summary = json.loads((tmp_path / 'out' / 'demo-tello-swarm' / 'summary.json').read_text())
    print(f"three tellos: times {[r['time_to_goal_s'] for r in summary['robots']]} s, min separation "
          f"{summary['min_separation_m']} m, min clearance {summary['min_clearance_m']} m, odom off the truth by "
          f"{[r['odom_error_xy_m'] for r in summary['robots']]} m")
    assert code == 0 and summary['clearance_from'] == 'emulator true positions'
    assert [r['reached_goal'] for r in summary['robots']] == [True] * 3
    assert summary['robot_collisions'] == 0 and 0 < summary['min_separation_m'] < 2.0    # they met, apart
    assert summary['min_clearance_m'] > 0 and not summary['collided']
    assert all(r['odom_error_xy_m'] < 0.5 for r in summary['robots']), summary['robots']
    assert all(c == 0 for c in summary['node_exit_codes'].values())
