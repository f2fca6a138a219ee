"""demo-tello-swarm (lcbf_tello): several Tellos from one ground station swap places in the 4 m room (its walls, not its
cubes: maps/arena_room.yaml).

One tello_bridge flies every drone (its `drones` list), each drone a Tello emulator on a test host of its own
(lcbf_tello.testhost: a network namespace and an address each, as Tellos in station mode behind one router;
needs root and iproute2); per drone a safety_filter and a planner in its namespace.  The demo takes off every
drone through its ~/takeoff once its state flows, sends the goals, and judges clearances and separations on
the emulators' true positions, and each drone's odom against its own (odom_error_xy_m).  Otherwise it is
lcbf_ros's demo-swarm.
"""
import os
import sys

import numpy as np

from lcbf_ros import swarm_demo
from lcbf_ros.processes import SUITE

from .testhost import EmulatedTello


class TelloSwarm(swarm_demo.SimSwarm):
    shared = SUITE[:1] + (('lcbf_tello', 'tello_bridge'),)
    per_robot = tuple(node for node in SUITE[1:] if node[1] != 'sim_plant')
    title = 'Tellos swapping over DDS'
    clearance_from = 'emulator true positions'
    track_gap = 0.25                                         # s: the emulators' tracks at 10 Hz

    def __init__(self):
        self.emulators, self.clients, self.takeoffs = {}, {}, {}

    def start(self, config, out_dir, domain_id, names, starts):
        drones = []
        for i, (name, start) in enumerate(zip(names, starts)):
            ground = [float(start[0]), float(start[1]), 0.0]
            track = os.path.join(out_dir, f"track_{name.strip('/')}.txt")
            if os.path.exists(track):
                os.remove(track)
            self.emulators[name] = EmulatedTello(
                (3 * domain_id + i) % 250, os.path.join(out_dir, f"emulator_{name.strip('/')}.log"), '--start',
                *map(str, ground), '--track', track, '--constants', *map(str, config['sim_plant']['model_constants']))
            self.emulators[name].track = track
            self.emulators[name].start()
            drones.append(f"'{self.emulators[name].address} {name} {ground[0]} {ground[1]} 0.0'")
        # The drones take off from the floor below their starts and climb to them (the planner's first leg).
        return {'tello_bridge': ['-p', f"drones:=[{','.join(drones)}]"]}, {name: {} for name in names}

    def airborne(self, node, name, flying):
        """Take off once the drone's state flows."""
        from std_srvs.srv import Trigger
        if name not in self.clients:
            self.clients[name] = node.create_client(Trigger, f'{name}/tello_bridge/takeoff')
        if name not in self.takeoffs and flying and self.clients[name].service_is_ready():
            self.takeoffs[name] = self.clients[name].call_async(Trigger.Request())
        future = self.takeoffs.get(name)
        if future is None or not future.done():
            return False
        if not future.result().success:
            raise RuntimeError(f'{name}: takeoff failed: {future.result().message}')
        return True

    def tracks(self, odom, out_dir):
        out = {}
        for name, emulator in self.emulators.items():
            truth = np.loadtxt(emulator.track, ndmin=2) if os.path.getsize(emulator.track) else np.zeros((0, 4))
            airborne = truth[truth[:, 3] > 0.05]
            out[name] = (airborne[:, 0], airborne[:, 1:])
        return out

    def stop(self):
        for emulator in self.emulators.values():
            emulator.remove()


def main(argv=None):
    return swarm_demo.main(argv, TelloSwarm(), config='tello_hw.yaml', map_name='arena_room.yaml', robots=3,
                           out='out/demo-tello-swarm', timeout=90.0)


if __name__ == '__main__':
    sys.exit(main())
