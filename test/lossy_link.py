"""Two hosts on one machine joined by a lossy, delaying link: network namespaces and a link in user space.

This kernel has no netem qdisc, so the link is a process of our own: each namespace gets a TUN device
(tun0, 10.77.0.1/24 and 10.77.0.2/24, multicast routed through it, for DDS discovery), and a thread
moves every IP packet from one device to the other after a Gaussian delay, dropping a fraction.  Packets
can overtake each other, as on Wi-Fi with retries.  `down` drops everything until set back.  Needs root
(CAP_NET_ADMIN, CAP_SYS_ADMIN) and iproute2; `available()` says whether this machine has them.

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
    def __init__(self, delay=0.03, jitter=0.01, loss=0.1, seed=0, prefix='lcbf'):
        self.delay, self.jitter, self.loss = float(delay), float(jitter), float(loss)
        self.names = {side: f'{prefix}_{side}_{os.getpid()}' for side in SIDES}
        self.rng = random.Random(seed)
        self.down = False
        self.sent = self.dropped = 0
        self._fds, self._stop, self._thread = {}, threading.Event(), None

    def enter(self, side):
        """The command prefix that runs a program on that side's host."""
        return ['ip', 'netns', 'exec', self.names[side]]

    def __enter__(self):
        here = os.open('/proc/thread-self/ns/net', os.O_RDONLY)
        try:
            for i, side in enumerate(SIDES):
                name = self.names[side]
                subprocess.run(['ip', 'netns', 'add', name], check=True)
                there = os.open(f'/var/run/netns/{name}', os.O_RDONLY)
                _setns(there)                          # a TUN device is made in its maker's namespace
                try:
                    fd = os.open('/dev/net/tun', os.O_RDWR)
                    fcntl.ioctl(fd, TUNSETIFF, struct.pack('16sH', b'tun0', IFF_TUN | IFF_NO_PI))
                finally:
                    _setns(here)
                    os.close(there)
                self._fds[side] = fd
                self._configure(i, side)
        finally:
            os.close(here)
        self._thread = threading.Thread(target=self._carry, daemon=True)
        self._thread.start()
        return self

    def _configure(self, i, side):
        for command in (['ip', 'link', 'set', 'lo', 'up'],
                        ['ip', 'addr', 'add', f'10.77.0.{i + 1}/24', 'dev', 'tun0'],
                        ['ip', 'link', 'set', 'tun0', 'up', 'multicast', 'on'],
                        ['ip', 'route', 'add', '224.0.0.0/4', 'dev', 'tun0']):
            subprocess.run(self.enter(side) + command, check=True)

    def __exit__(self, *exc):
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        for fd in self._fds.values():
            os.close(fd)
        for name in self.names.values():
            subprocess.run(['ip', 'netns', 'del', name], check=False)

    def _carry(self):
        ground, vehicle = self._fds['ground'], self._fds['vehicle']
        other = {ground: vehicle, vehicle: ground}
        queue, order = [], 0                      # (due time, order, fd to write, packet)
        while not self._stop.is_set():
            timeout = 0.05 if not queue else max(0.0, queue[0][0] - time.monotonic())
            readable, _, _ = select.select([ground, vehicle], [], [], timeout)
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
