"""A Tello emulator on a test host of its own: a network namespace joined to this one by a veth pair, or
by a lossy link (lcbf_ros.lossy_link: loss, delay and jitter each way, as the Tello's Wi-Fi).

djitellopy binds UDP 8889 and 8890 on every address of its namespace, so the emulated Tello (which
must answer from port 8889) lives in another namespace, at 10.213.<n>.2, reached from 10.213.<n>.1
(10.78.<n>.2 and .1 over the lossy link).  Needs root and iproute2 (CI runs as root).  The bridge under
test runs unmodified djitellopy.
"""
import os
import subprocess
import time

from lcbf_ros.lossy_link import LossyLink
from lcbf_ros.processes import executable


def _ip(*args, check=True):
    return subprocess.run(['ip', *args], check=check, capture_output=True, text=True)


class EmulatedTello:
    def __init__(self, index, log_path, *emulator_args, env=None, link=None):
        """env: where the installed tello_emulator is found (default: this process's environment);
        link: (loss, delay s, jitter s) of a lossy link instead of the veth pair."""
        self.index = int(index) % 250
        self.ns = f'lcbf-tello-{self.index}'
        self.host_if, self.tello_if = f'lcbf-h{self.index}', f'lcbf-t{self.index}'
        self.lossy = None if link is None else LossyLink(link[1], link[2], link[0], seed=self.index,
                                                         hosts={'host': None, 'tello': self.ns},
                                                         subnet=f'10.78.{self.index}')
        subnet = f'10.213.{self.index}' if link is None else f'10.78.{self.index}'
        self.host_address, self.address = f'{subnet}.1', f'{subnet}.2'
        self.log_path = log_path
        self.args = list(emulator_args)
        self.env = dict(os.environ if env is None else env, ROS_DOMAIN_ID='0')
        self.proc = None

    def start(self):
        self.remove()
        if self.lossy is not None:
            self.lossy.__enter__()
            self.run_emulator()
            return self
        _ip('netns', 'add', self.ns)
        _ip('link', 'add', self.host_if, 'type', 'veth', 'peer', 'name', self.tello_if)
        _ip('link', 'set', self.tello_if, 'netns', self.ns)
        _ip('addr', 'add', f'{self.host_address}/30', 'dev', self.host_if)
        _ip('link', 'set', self.host_if, 'up')
        _ip('netns', 'exec', self.ns, 'ip', 'addr', 'add', f'{self.address}/30', 'dev', self.tello_if)
        _ip('netns', 'exec', self.ns, 'ip', 'link', 'set', self.tello_if, 'up')
        _ip('netns', 'exec', self.ns, 'ip', 'link', 'set', 'lo', 'up')
        self.run_emulator()
        return self

    def run_emulator(self):
        exe = executable('lcbf_tello', 'tello_emulator', self.env)
        self.proc = subprocess.Popen(['ip', 'netns', 'exec', self.ns, exe, '--bind', self.address,
                                      '--log', self.log_path, *self.args], env=self.env,
                                     stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
        time.sleep(0.5)
        if self.proc.poll() is not None:
            raise RuntimeError(f'tello_emulator did not start: {self.proc.stderr.read().decode()}')

    def kill_emulator(self):
        if self.proc is not None and self.proc.poll() is None:
            os.killpg(self.proc.pid, 9)
            self.proc.wait()

    def remove(self):
        self.kill_emulator()
        if self.lossy is not None:
            self.lossy.__exit__()
        _ip('netns', 'del', self.ns, check=False)
        _ip('link', 'del', self.host_if, check=False)

    def received(self):
        """[(unix time, text)] of every datagram the emulator received."""
        if not os.path.exists(self.log_path):
            return []
        with open(self.log_path) as fh:
            return [(float(line.split(' ', 1)[0]), line.split(' ', 1)[1].strip()) for line in fh if ' ' in line]

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.remove()
