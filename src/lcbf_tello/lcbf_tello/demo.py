"""demo (lcbf_tello): the node suite with tello_bridge flying the Tello emulator across the room.

The emulator runs on a test host of its own (lcbf_tello.testhost: needs root and iproute2); the demo
takes off through ~/takeoff once the bridge's state flows, sends the goal, and judges clearance on
the emulator's true position, not on the bridge's estimate.  Otherwise it is lcbf_ros's demo.
"""
import argparse
import os
import sys

import numpy as np

from lcbf_ros import demo
from lcbf_ros.processes import SUITE

from .testhost import EmulatedTello

RC_TIMEOUT = 0.5            # s: the emulator's hover after its last rc, when the demo takes the link down


class TelloRig(demo.SimRig):
    nodes = tuple(node for node in SUITE if node[1] != 'sim_plant') + (('lcbf_tello', 'tello_bridge'),)
    title = 'tello_bridge and the emulator'
    clearance_from = 'emulator true position'

    def __init__(self, link=None, link_down=None):
        """link: (loss, delay s, jitter s) of a lossy link to the emulator (testhost.EmulatedTello); link_down:
        (at s, for s) after the goal, the link carries nothing (then the emulator hovers after RC_TIMEOUT)."""
        self.emulator, self.link, self.link_down = None, link, link_down
        self.takeoff = self.client = None

    def start(self, config, out_dir, domain_id):
        start = config['sim_plant']['start']
        ground = [float(start[0]), float(start[1]), 0.0]
        self.track = os.path.join(out_dir, 'emulator_track.txt')
        if os.path.exists(self.track):
            os.remove(self.track)
        timeout = [] if self.link_down is None else ['--rc-timeout', str(RC_TIMEOUT)]
        self.emulator = EmulatedTello(domain_id, os.path.join(out_dir, 'emulator.log'), '--start', *map(str, ground),
                                      '--track', self.track, '--constants',
                                      *map(str, config['sim_plant']['model_constants']), *timeout,
                                      link=self.link).start()
        return {'tello_bridge': ['-p', f'tello_host:={self.emulator.address}', '-p', f'origin:={ground}']}

    def airborne(self, node, flight):
        """Take off once the bridge's state flows."""
        from std_srvs.srv import Trigger
        if self.client is None:
            self.client = node.create_client(Trigger, 'tello_bridge/takeoff')
        if self.takeoff is None and flight.x is not None and self.client.service_is_ready():
            self.takeoff = self.client.call_async(Trigger.Request())
        if self.takeoff is None or not self.takeoff.done():
            return False
        if not self.takeoff.result().success:
            raise RuntimeError(f'takeoff failed: {self.takeoff.result().message}')
        return True

    def during(self, t):
        if self.link_down is not None:
            at, seconds = self.link_down
            self.emulator.lossy.down = at <= t < at + seconds

    def clearance(self, world, model, x, radius, out_dir):
        truth = np.loadtxt(self.track, ndmin=2)
        airborne_track = truth[truth[:, 3] > 0.05, 1:]
        clearance = world.distance(airborne_track) - radius if len(airborne_track) else np.array([np.inf])
        return clearance, bool(clearance.min() <= 0)

    def stop(self):
        if self.emulator is not None:
            self.emulator.remove()


def main(argv=None):
    """--link LOSS DELAY JITTER: the emulator behind a lossy link (a fraction lost, seconds each way);
    --link-down AT SECONDS (with --link): that link down for SECONDS, AT s after the goal, the emulator then
    hovering RC_TIMEOUT s after its last rc; the other options are lcbf_ros's demo's."""
    parser = argparse.ArgumentParser(add_help=False)
    parser.add_argument('--link', nargs=3, type=float, metavar=('LOSS', 'DELAY', 'JITTER'))
    parser.add_argument('--link-down', nargs=2, type=float, metavar=('AT', 'SECONDS'))
    args, rest = parser.parse_known_args(argv)
    if args.link_down is not None and args.link is None:
        parser.error('--link-down needs --link')
    return demo.main(rest, TelloRig(args.link, args.link_down), config='tello_hw.yaml', out='out/demo-tello',
                     timeout=90.0)


if __name__ == '__main__':
    sys.exit(main())
