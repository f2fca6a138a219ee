"""Fixtures shared by every package's tests."""
import itertools
import os
import pathlib
import tempfile

import pytest
import yaml

from lcbf_ros.processes import SUITE, sourced_environment, start_nodes, stop_nodes

ROOT = pathlib.Path(__file__).resolve().parent
INSTALL = ROOT / 'install'
# The certificates of b the tests' nodes and lcbf-sim read: the shipped ones and this run's, never the user's.
os.environ['LCBF_CERTIFICATES'] = os.path.join(tempfile.mkdtemp(prefix='lcbf-certificates-'), 'certificates.json')
_domains = itertools.count(int(os.environ.get('LCBF_TEST_DOMAIN_BASE', '60')) + os.getpid() % 40)


@pytest.fixture
def domain_id():
    """A ROS_DOMAIN_ID of its own for each test, so tests do not see each other: 1-101, the ids whose DDS ports
    lie below Linux's ephemeral range (32768-60999; ROS 2's advice).  Above it, a port some other socket was given
    can be a participant's: a test at domain 140 once had its processes never discover each other."""
    return 1 + next(_domains) % 101


@pytest.fixture(scope='session')
def installed_env():
    """The environment of a user's shell after `source install/setup.bash` (make test builds first): the
    installed packages only, no source tree on PYTHONPATH."""
    return sourced_environment(INSTALL)


@pytest.fixture
def node_env(installed_env, domain_id):
    return dict(installed_env, ROS_DOMAIN_ID=str(domain_id), PYTHONUNBUFFERED='1')


@pytest.fixture
def launch(node_env, tmp_path):
    """launch(config, nodes=SUITE, ros_args=(), extra_args=None) -> {name: Popen}: installed nodes started
    as `ros2 run` would, from a directory outside the workspace (tmp_path, where their logs go too).
    Whatever is still running at the end of the test is stopped."""
    started = []

    def start(config, nodes=SUITE, ros_args=(), extra_args=None, log_dir=None):
        log_dir = log_dir or tmp_path
        os.makedirs(log_dir, exist_ok=True)
        procs = start_nodes(nodes, str(config), str(log_dir), node_env, ros_args, extra_args, cwd=str(tmp_path))
        started.append(procs)
        return procs

    yield start
    for procs in started:
        stop_nodes(procs)


SMALL_MAP = {'bounds': {'min': [0, 0, 0], 'max': [10, 10, 10]},
             'obstacles': [{'center': [5, 5, 5], 'size': 2.0}, {'center': [3, 7, 4], 'size': 2.0},
                           {'center': [7, 3, 6], 'size': 2.0}, {'center': [5, 5, 8.5], 'size': 2.0}]}


@pytest.fixture
def small_config(tmp_path):
    """config/uav3d_sim.yaml on a small 10 m map (absolute path), start (1.5, 1.5, 1.5)."""
    map_path = tmp_path / 'map.yaml'
    map_path.write_text(yaml.safe_dump(SMALL_MAP))
    config = yaml.safe_load((ROOT / 'config' / 'uav3d_sim.yaml').read_text())
    config['/**/map_server']['ros__parameters']['map_file'] = str(map_path)
    config['/**/sim_plant']['ros__parameters']['start'] = [1.5, 1.5, 1.5]
    config['/**/lcbf_sim']['ros__parameters']['goal'] = [8.5, 8.5, 8.5]
    path = tmp_path / 'config.yaml'
    path.write_text(yaml.safe_dump(config))
    return path
