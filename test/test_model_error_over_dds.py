"""A plant that is not the model, over DDS: sim_plant flies the uav10 with its constants 20% off (seeded: 2.7 m/s^2
more lift at hover than the model has), safety_filter learns the push (disturbance_observer, with disturbance_bound
0.5 m/s^2 for what it has not learnt) as an installed node, and no nominal comes (the filter filters hover), so the
robot rises at a cube above it.  The filter stops it
short, and its learnt acceleration on /diagnostics is the plant's own, worked out from the seeded constants and
the command it sent.  (Without the observer, measured by hand once, the robot flew through the cube.)"""
import ast
import time

import rclpy
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Vector3Stamped
from nav_msgs.msg import Odometry
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from std_msgs.msg import Bool

from lcbf_core import models
from lcbf_core.model_error import plant_with_error
from lcbf_ros.qos import LATCHED, STREAM

ROOT = __import__('pathlib').Path(__file__).resolve().parents[1]
NODES = (('lcbf_ros', 'map_server'), ('lcbf_ros', 'sim_plant'), ('lcbf_ros', 'safety_filter'))
SEED, MISMATCH = 4, 0.2
CUBE_BOTTOM = 4.0
FLIGHT = 10.0      # s after the first odom


def test_the_filter_learns_the_plants_push_over_dds_and_stops_short_of_the_cube(launch, domain_id, tmp_path):
    map_path = tmp_path / 'map.yaml'
    map_path.write_text(yaml.safe_dump({'bounds': {'min': [0, 0, 0], 'max': [10, 10, 10]},
                                        'obstacles': [{'center': [2.0, 2.0, CUBE_BOTTOM + 1.0], 'size': 2.0}]}))
    config = yaml.safe_load((ROOT / 'config' / 'uav3d_sim.yaml').read_text())
    config['/**/map_server']['ros__parameters']['map_file'] = str(map_path)
    config['/**/sim_plant']['ros__parameters'].update(start=[2.0, 2.0, 2.0], mismatch=MISMATCH,
                                                      model_error_seed=SEED)
    # What the observer has not learnt yet (its lag, the push's change with the thrust) and a command applied late
    # over DDS on a loaded machine: a margin of 0.5 m/s^2 (without it, a fresh clone's test run once touched the
    # cube by 1 cm).
    config['/**/safety_filter']['ros__parameters'].update(disturbance_observer=0.1, disturbance_bound=0.5)
    path = tmp_path / 'config.yaml'
    path.write_text(yaml.safe_dump(config))
    procs = launch(path, nodes=NODES)
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    try:
        node = rclpy.create_node('model_error_probe', context=ctx)
        executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        heights, collided, learnt, thrust = [], [], [], []
        node.create_subscription(Odometry, '/odom', lambda m: heights.append(m.pose.pose.position.z), STREAM)
        node.create_subscription(Bool, '/sim/collision', lambda m: collided.append(m.data), LATCHED)
        node.create_subscription(Vector3Stamped, '/cmd/safe', lambda m: thrust.append(m.vector.z), STREAM)

        def on_diagnostics(msg):
            for status in msg.status:
                values = {kv.key: kv.value for kv in status.values}
                if status.name == 'safety_filter' and 'disturbance_mps2' in values:
                    learnt.append(ast.literal_eval(values['disturbance_mps2']))
        node.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, 50)
        deadline = time.monotonic() + 60.0
        while not heights and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        assert heights, 'no odom from sim_plant'
        end = time.monotonic() + FLIGHT
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        assert thrust and learnt, f'{len(thrust)} commands and {len(learnt)} diagnostics with disturbance_mps2'
        model = models.uav10()
        plant = plant_with_error(model, MISMATCH, 0.0, SEED)[0]
        # The vertical row of the plant less the model's under the last command: (kT' - kT) u_z - (g' - g).
        kT, gravity = (plant.params[c] - model.params[c] for c in ('kT', 'gravity'))
        push = kT * thrust[-1] - gravity
        print(f'highest {max(heights):.3f} m, learnt {learnt[-1]} m/s^2, the plant\'s vertical push {push:.3f}, '
              f'{len(learnt)} reports')
        assert push > 1.5                               # the seed's draw: the plant has lift the model lacks
        assert not any(collided)
        assert 3.0 < max(heights) < CUBE_BOTTOM                   # it rose at the cube and stopped below it
        assert abs(learnt[-1][2] - push) <= 0.1 * push and max(map(abs, learnt[-1][:2])) < 0.2
        assert all(p.poll() is None for p in procs.values())
    finally:
        rclpy.try_shutdown(context=ctx)
