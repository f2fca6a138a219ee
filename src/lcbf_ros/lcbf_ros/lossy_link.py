"""Two hosts on one machine joined by a lossy, delaying link: network namespaces and a link in user space.

A test tool (the tests of the two-host suite and of the Tello's link use it): this kernel has no netem
qdisc, so the link is a thread of our own.  Each host gets a TUN device (SUBNET.1 and SUBNET.2 /24; in a
new namespace it is tun0, with multicast routed through it for DDS discovery), and the thread moves every
IP packet from one device to the other after a Gaussian delay, dropping a fraction.  Packets can overtake
each other, as on Wi-Fi with retries.  `down` drops everything until set back.  A host given as None is
this namespace itself (its device `lcbf<n>`, no multicast route).  Needs root (CAP_NET_ADMIN,
CAP_SYS_ADMIN) and iproute2; `available()` says whether this machine has them.

    with LossyLink(delay=0.03, jitter=0.01, loss=0.1) as link:
        subprocess.Popen(link.enter('vehicle') + ['ros2', 'run', ...])
"""
import ctypes
import fcntl
import heapq
import os
import random
import select
import shutil
import struct
import subprocess
import threading
import time

TUNSETIFF = 0x400454CA
IFF_TUN, IFF_NO_PI = 0x0001, 0x1000
CLONE_NEWNET = 0x40000000
SIDES = ('ground', 'vehicle')


def available():
    """Whether namespaces and TUN can be made here (root, iproute2, /dev/net/tun)."""
    return os.geteuid() == 0 and shutil.which('ip') is not None and os.path.exists('/dev/net/tun')


def _setns(fd):
    """Move the calling thread into the network namespace of the open file fd."""
    if ctypes.CDLL(None, use_errno=True).setns(fd, CLONE_NEWNET) != 0:
        raise OSError(ctypes.get_errno(), 'setns')


class LossyLink:
    def __init__(self, delay=0.03, jitter=0.01, loss=0.1, seed=0, hosts=None, subnet='10.77.0'):
        """hosts: {side: namespace name, or None for this one}, two of them (default: ground and vehicle,
        new namespaces of this process's)."""
        self.delay, self.jitter, self.loss = float(delay), float(jitter), float(loss)
        self.names = hosts or {side: f'lcbf_{side}_{os.getpid()}' for side in SIDES}
        self.subnet = subnet
        self.rng = random.Random(seed)
        self.down = False
        self.sent = self.dropped = 0
        self._fds, self._stop, self._thread = {}, threading.Event(), None

    def address(self, side):
        return f'{self.subnet}.{list(self.names).index(side) + 1}'

    def enter(self, side):
        """The command prefix that runs a program on that side's host."""
        return [] if self.names[side] is None else ['ip', 'netns', 'exec', self.names[side]]

    def __enter__(self):
        self._stop.clear()                             # it may have been closed before (a restart)
        here = os.open('/proc/thread-self/ns/net', os.O_RDONLY)
        try:
            for side, name in self.names.items():
                device = self.device(side)
                if name is None:
                    self._fds[side] = self._tun(device)
                else:
                    subprocess.run(['ip', 'netns', 'add', name], check=True)
                    there = os.open(f'/var/run/netns/{name}', os.O_RDONLY)
                    _setns(there)                      # a TUN device is made in its maker's namespace
                    try:
                        self._fds[side] = self._tun(device)
                    finally:
                        _setns(here)
                        os.close(there)
                commands = [['ip', 'addr', 'add', f'{self.address(side)}/24', 'dev', device],
                            ['ip', 'link', 'set', device, 'up', 'multicast', 'on']]
                if name is not None:
                    commands += [['ip', 'link', 'set', 'lo', 'up'],
                                 ['ip', 'route', 'add', '224.0.0.0/4', 'dev', device]]
                for command in commands:
                    subprocess.run(self.enter(side) + command, check=True)
        except BaseException:
            self.__exit__()
            raise
        finally:
            os.close(here)
        self._thread = threading.Thread(target=self._carry, daemon=True)
        self._thread.start()
        return self

    def device(self, side):
        return 'tun0' if self.names[side] is not None else f"lcbf{self.subnet.split('.')[-1]}"

    @staticmethod
    def _tun(name):
        fd = os.open('/dev/net/tun', os.O_RDWR)
        fcntl.ioctl(fd, TUNSETIFF, struct.pack('16sH', name.encode(), IFF_TUN | IFF_NO_PI))
        return fd

    def __exit__(self, *exc):
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        for fd in self._fds.values():
            os.close(fd)                           # this namespace's device goes with its last fd
        self._fds = {}
        for name in self.names.values():
            if name is not None:
                subprocess.run(['ip', 'netns', 'del', name], check=False, capture_output=True)

    def _carry(self):
        one, two = self._fds.values()                # the two hosts' devices, whatever the sides are called
        other = {one: two, two: one}
        queue, order = [], 0                      # (due time, order, fd to write, packet)
        while not self._stop.is_set():
            timeout = 0.05 if not queue else max(0.0, queue[0][0] - time.monotonic())
            readable, _, _ = select.select([one, two], [], [], timeout)
            now = time.monotonic()
            for fd in readable:
                packet = os.read(fd, 65535)
                self.sent += 1
                if self.down or self.rng.random() < self.loss:
                    self.dropped += 1
                    continue
                due = now + max(0.0, self.rng.gauss(self.delay, self.jitter))
                heapq.heappush(queue, (due, order, other[fd], packet))
                order += 1
            while queue and queue[0][0] <= time.monotonic():
                _, _, fd, packet = heapq.heappop(queue)
                try:
                    os.write(fd, packet)
                except OSError:
                    pass                           # the device went down with its namespace
