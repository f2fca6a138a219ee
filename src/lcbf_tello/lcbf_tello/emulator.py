"""tello_emulator: a Tello that speaks the SDK text protocol over UDP, to fly against without hardware.

Commands on UDP 8889 of --bind: `command`, `takeoff`, `land`, `emergency`, `keepalive`, `rc a b c d`
(no reply), `streamon`/`streamoff` and `battery?` (the one read the bridge makes; other reads answer
`error`); `ok`/`error` or the value in reply, from port 8889.  After `command`
it sends state packets at 10 Hz in the real format to the sender's port 8890.  It flies the
tello_translational model from the rc sticks, lands by itself after 15 s without a command (as the
real one does), drains its battery while flying, and auto-lands below 10%.  With --rc-timeout S it
centres the sticks (hovers) when no rc has come for S s while flying, and logs it; off by default: the
SDK documents no such timeout, so a real Tello may keep its last sticks until the 15 s landing.

--pad ID reports a mission pad under the take-off point.  Options for faults: --loss (drop that fraction
of replies and state packets), --reply-delay, --drop-replies CMD (never answer CMD), --battery (start
level).  --log writes every datagram received, one line each: `<unix time> <text>`; --track the true position at 10 Hz.
"""
import argparse
import socket
import sys
import threading
import time

import numpy as np

from lcbf_core import models
from lcbf_core.sim import rk4_step

from .sticks import command_from_rc
from .telemetry import format_state


class Emulator:
    def __init__(self, bind, start=(0.0, 0.0, 0.0), loss=0.0, reply_delay=0.0, drop_replies=(), battery=90.0,
                 drain_per_min=2.0, log=None, seed=0, constants=(), track=None, pad=None, rc_timeout=0.0):
        self.model = models.from_constants('tello_translational', constants)
        self.x = self.model.equilibrium(np.array(start, float))
        self.ground_z = float(start[2])
        self.u = np.zeros(3)
        self.flying = False
        self.unstepped = 0.0             # s of flight not yet integrated (less than a step)
        self.battery = float(battery)
        self.drain = drain_per_min / 60.0
        self.motor_time = 0.0
        self.loss, self.reply_delay, self.drop_replies = loss, reply_delay, set(drop_replies)
        self.rng = np.random.default_rng(seed)
        self.client = None
        self.last_command = time.monotonic()
        self.rc_timeout, self.last_rc = float(rc_timeout), None      # the last rc since take-off, or None
        self.lock = threading.Lock()
        self.log = open(log, 'a', buffering=1) if log else None
        self.track = open(track, 'a', buffering=1) if track else None
        self.pad = pad                   # mission-pad id under the take-off point, or None
        self.start = np.array(start, float)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((bind, 8889))
        self.running = True

    def lost(self):
        return self.loss > 0 and self.rng.random() < self.loss

    def reply(self, text, address):
        if self.lost():
            return
        if self.reply_delay > 0:
            threading.Timer(self.reply_delay, self.sock.sendto, (text.encode(), address)).start()
        else:
            self.sock.sendto(text.encode(), address)

    def handle(self, text, address):
        words = text.split()
        if not words:
            return
        name = words[0]
        with self.lock:
            self.last_command = time.monotonic()
            if name == 'rc':
                try:
                    a, b, c, _ = (int(w) for w in words[1:5])
                except ValueError:
                    return
                self.u = command_from_rc(max(-100, min(100, a)), max(-100, min(100, b)), max(-100, min(100, c)))
                self.last_rc = self.last_command
                return
            if name in self.drop_replies:
                return
            if name == 'command':
                self.client = (address[0], 8890)
                answer = 'ok'
            elif name == 'takeoff':
                answer = 'ok' if self.battery >= 10 else 'error'
                if answer == 'ok' and not self.flying:
                    self.flying, self.last_rc = True, None
                    self.x[4] = self.ground_z + 0.8      # the real one climbs to about 80 cm
            elif name in ('land', 'emergency'):
                self.land()
                answer = 'ok'
            elif name in ('keepalive', 'streamon', 'streamoff'):
                answer = 'ok'
            elif name == 'battery?':
                answer = str(int(self.battery))
            else:
                answer = 'error'
        self.reply(answer, address)

    def land(self):
        self.flying = False
        self.u = np.zeros(3)
        self.x[[1, 3, 5]] = 0.0
        self.x[4] = self.ground_z

    def step(self, dt):
        with self.lock:
            if not self.flying:
                self.unstepped = 0.0
                return
            # Whole 1 ms steps, the rest carried over: a loop woken every 0.4 ms (a datagram) must not lose it.
            self.unstepped += dt
            steps = int(self.unstepped / 0.001)
            self.unstepped -= steps * 0.001
            for _ in range(steps):
                self.x = rk4_step(self.model, self.x, self.u, 0.001)
            self.x[4] = max(self.x[4], self.ground_z)
            self.battery = max(0.0, self.battery - self.drain * dt)
            self.motor_time += dt
            if self.rc_timeout > 0 and self.last_rc is not None and time.monotonic() - self.last_rc > self.rc_timeout:
                self.u, self.last_rc = np.zeros(3), None            # the sticks centred: hover
                if self.log:
                    self.log.write(f'{time.time():.6f} # rc timeout: hover\n')
            if time.monotonic() - self.last_command > 15.0 or self.battery < 10.0:
                self.land()

    def state_packet(self):
        with self.lock:
            v = self.x[[1, 3, 5]]
            height = self.x[4] - self.ground_z
            pad = None
            if self.pad is not None:     # position relative to the pad (at the take-off point), in cm
                rel = np.rint(100 * (self.x[[0, 2, 4]] - self.start)).astype(int)
                pad = (self.pad, *rel)
            # ENU velocity to forward/right/down at yaw 0, in dm/s
            return format_state(0, 0, 0, int(round(10 * v[0])), int(round(-10 * v[1])), int(round(-10 * v[2])),
                                int(round(100 * height)), int(self.battery), tof=int(100 * height) + 10,
                                time_s=int(self.motor_time), pad=pad)

    def serve(self):
        self.sock.settimeout(0.01)
        next_state = time.monotonic()
        last = time.monotonic()
        while self.running:
            try:
                data, address = self.sock.recvfrom(1024)
                text = data.decode('utf-8', 'replace').strip()
                if self.log:
                    self.log.write(f'{time.time():.6f} {text}\n')
                self.handle(text, address)
            except socket.timeout:
                pass
            now = time.monotonic()
            self.step(now - last)
            last = now
            if self.client and now >= next_state:
                next_state = now + 0.1
                if self.track:
                    self.track.write(f'{time.time():.6f} ' + ' '.join(f'{v:.4f}' for v in self.x[[0, 2, 4]]) + '\n')
                if not self.lost():
                    self.sock.sendto(self.state_packet().encode(), self.client)

    def close(self):
        self.running = False
        self.sock.close()
        for fh in (self.log, self.track):
            if fh:
                fh.close()


def main(argv=None):
    p = argparse.ArgumentParser(prog='tello_emulator', description=__doc__.splitlines()[0])
    p.add_argument('--bind', default='0.0.0.0', help='address to serve on (port 8889)')
    p.add_argument('--start', nargs=3, type=float, default=[0.0, 0.0, 0.0], metavar=('X', 'Y', 'Z'),
                   help='take-off point in the map (m); yaw 0 faces +x')
    p.add_argument('--loss', type=float, default=0.0, help='fraction of replies and state packets dropped')
    p.add_argument('--reply-delay', type=float, default=0.0, help='seconds before each reply')
    p.add_argument('--drop-replies', nargs='*', default=[], metavar='CMD', help='commands never answered')
    p.add_argument('--battery', type=float, default=90.0, help='battery at start (%%)')
    p.add_argument('--drain', type=float, default=2.0, help='battery drain while flying (%%/min)')
    p.add_argument('--constants', nargs='*', type=float, default=[], help='tello_translational constants')
    p.add_argument('--log', help='file receiving every datagram')
    p.add_argument('--track', help='file receiving the true position (t x y z) at 10 Hz')
    p.add_argument('--pad', type=int, help='report mission pad PAD under the take-off point (SDK 3.0 fields)')
    p.add_argument('--rc-timeout', type=float, default=0.0,
                   help='hover when no rc came for this long while flying (s; 0: keep the last sticks)')
    args = p.parse_args(argv)
    emulator = Emulator(args.bind, args.start, args.loss, args.reply_delay, args.drop_replies, args.battery,
                        args.drain, args.log, constants=args.constants, track=args.track, pad=args.pad,
                        rc_timeout=args.rc_timeout)
    print(f'tello_emulator: serving on {args.bind}:8889', flush=True)
    try:
        emulator.serve()
    except KeyboardInterrupt:
        pass
    finally:
        emulator.close()
    return 0


if __name__ == '__main__':
    sys.exit(main())
