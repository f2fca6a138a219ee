"""Installed nodes as processes, found the way `ros2 run` finds them: the demo, the tests, the
benchmarks and lcbf_tello's test host start and stop nodes with these.

A node is (package, executable).  Its executable is <prefix>/lib/<package>/<executable>, the prefix
the one on AMENT_PREFIX_PATH whose ament index lists the package.
"""
import fcntl
import glob
import os
import signal
import subprocess
import sys
import time

from .spin import STOP_DEADLINE, TEARDOWN_DEADLINE

SUITE = (('lcbf_ros', 'map_server'), ('lcbf_ros', 'sim_plant'), ('lcbf_ros', 'safety_filter'),
         ('lcbf_ros', 'planner'))


def sourced_environment(install='install', base=None):
    """The environment of a shell that sourced <install>/setup.bash, as a user does, on top of `base`
    (default os.environ) without its PYTHONPATH, so that only the installed packages import.

    This interpreter's prefix stays on AMENT_PREFIX_PATH: on these machines the ROS wheels' share files
    live there (on a Jazzy install, sourcing /opt/ros/jazzy/setup.bash puts that prefix there).
    """
    setup = os.path.join(os.path.abspath(install), 'setup.bash')
    if not os.path.exists(setup):
        raise FileNotFoundError(f'{setup} not found: run `make build` first')
    env = dict(os.environ if base is None else base)
    env.pop('PYTHONPATH', None)
    prefixes = [p for p in env.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    env['AMENT_PREFIX_PATH'] = os.pathsep.join(prefixes + ([] if sys.prefix in prefixes else [sys.prefix]))
    out = subprocess.run(['bash', '-c', f'. "{setup}" && env -0'], env=env, capture_output=True, check=True)
    return dict(item.split('=', 1) for item in out.stdout.decode().split('\0') if '=' in item)


def package_prefix(package, env=None):
    """The install prefix of `package` on env's (default os.environ) AMENT_PREFIX_PATH."""
    env = os.environ if env is None else env
    for prefix in env.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if prefix and os.path.exists(os.path.join(prefix, 'share', 'ament_index', 'resource_index', 'packages',
                                                  package)):
            return prefix
    raise FileNotFoundError(f'package {package!r} is not on AMENT_PREFIX_PATH: build the workspace and '
                            f'source install/setup.bash')


def executable(package, name, env=None):
    """What `ros2 run package name` runs."""
    path = os.path.join(package_prefix(package, env), 'lib', package, name)
    if not os.access(path, os.X_OK):
        raise FileNotFoundError(f'{path}: no executable {name!r} in package {package!r}')
    return path


def share_directory(package, env=None):
    return os.path.join(package_prefix(package, env), 'share', package)


def start_nodes(nodes, config, log_dir, env, ros_args=(), extra_args=None, cwd=None, prefix=()):
    """{name: Popen} of each (package, executable) node with `--ros-args --params-file config`, in a
    process group of its own, logging to log_dir/<name>.log.

    ros_args: more --ros-args for every node (a namespace, say); extra_args: {name: [more --ros-args]};
    prefix: a command that runs the node (`ip netns exec <host>`, say).
    """
    procs = {}
    for package, name in nodes:
        args = [*prefix, executable(package, name, env), '--ros-args', '--params-file', config, *ros_args,
                *(extra_args or {}).get(name, [])]
        with open(os.path.join(log_dir, f'{name}.log'), 'w') as log:
            procs[name] = subprocess.Popen(args, env=env, stdout=log, stderr=subprocess.STDOUT, cwd=cwd,
                                           start_new_session=True)
    return procs


def _mapped_files():
    """Every file some process has mapped (/proc/*/maps)."""
    mapped = set()
    for maps in glob.glob('/proc/[0-9]*/maps'):
        try:
            with open(maps) as fh:
                mapped.update(line.split(None, 5)[5].strip() for line in fh if line.count(' ') >= 5 and '/' in line)
        except (OSError, IndexError):
            continue                                     # gone, or not ours to read
    return mapped


def stale_shared_memory(shm='/dev/shm'):
    """Fast DDS shared-memory files whose owner is gone.  Each segment and port its owner listens on has a
    lock file (`_el`) that the live owner holds locked, so one we can lock has no owner.  A port that
    others wrote to outlives its owner without a lock file: it is stale when no process maps it.  A port's
    mutex goes with it."""
    stale, mapped = [], None
    for path in sorted(glob.glob(os.path.join(shm, 'fastrtps_*'))):
        if path.endswith('_el'):
            continue
        lock = path + '_el'
        if os.path.exists(lock):
            try:
                with open(lock, 'ab') as fh:
                    fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                continue                                 # held: in use
            stale += [path, lock]
        else:
            mapped = _mapped_files() if mapped is None else mapped
            if path in mapped:
                continue
            stale.append(path)
        if os.path.basename(path).startswith('fastrtps_port'):
            stale.append(os.path.join(shm, f'sem.{os.path.basename(path)}_mutex'))
    return [path for path in stale if os.path.exists(path)]


def remove_stale_shared_memory():
    """Remove what stale_shared_memory() finds: a killed node cannot clean up after itself."""
    for path in stale_shared_memory():
        try:
            os.remove(path)
        except OSError:
            pass


def shm_files(shm='/dev/shm'):
    """The names of the files in shm now: what left_behind() checks a run against."""
    return set(os.listdir(shm))


def _locked_files():
    """(device, inode) of every file a live process holds a lock on (/proc/locks; a blocked waiter's
    line has an extra '->')."""
    held = set()
    with open('/proc/locks') as fh:
        for line in fh:
            fields = [f for f in line.split() if f != '->']
            if len(fields) > 5 and fields[5].count(':') == 2:
                major, minor, inode = fields[5].split(':')
                held.add((os.makedev(int(major, 16), int(minor, 16)), int(inode)))
    return held


def left_behind(before, shm='/dev/shm'):
    """The files in shm that were not in `before` (a shm_files() set) and that no live process owns.

    Files that appeared meanwhile may belong to a process still running (the test's own DDS participant,
    another program's): Fast DDS guards each segment and port (and the port's `sem.<port>_mutex`) with a
    lock file `<name>_el` that its owner holds locked while it lives, so a new file whose guard a live
    process holds is not left behind.  Every other new file is, whatever made it."""
    held = _locked_files()

    def owned(name):
        guard = os.path.join(shm, name.removeprefix('sem.').removesuffix('_mutex').removesuffix('_el') + '_el')
        try:
            st = os.stat(guard)
        except OSError:
            return False
        return (st.st_dev, st.st_ino) in held

    return sorted(name for name in shm_files(shm) - before if not owned(name))


def stop_nodes(procs, timeout=STOP_DEADLINE + TEARDOWN_DEADLINE + 2.0):
    """SIGINT each process group, then SIGKILL what is left; returns the exit codes.  If any process ended
    by a signal (killed here or before), the shared memory it left behind is removed.  The default timeout
    outlasts a node's own deadlines (spin.py), so a node stuck past them exits 1 with its stacks printed
    rather than being killed here in silence."""
    for p in procs.values():
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGINT)
    deadline = time.monotonic() + timeout
    for p in procs.values():
        try:
            p.wait(max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    if any(p.returncode < 0 for p in procs.values()):
        remove_stale_shared_memory()
    return {name: p.returncode for name, p in procs.items()}
