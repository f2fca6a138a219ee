import pathlib

import pytest
import yaml

ROOT = pathlib.Path(__file__).resolve().parents[3]
SMALL_MAP = {'bounds': {'min': [0, 0, 0], 'max': [10, 10, 10]},
             'obstacles': [{'center': [5, 5, 5], 'size': 2.0}, {'center': [3, 7, 4], 'size': 2.0},
                           {'center': [7, 3, 6], 'size': 2.0}, {'center': [5, 5, 8.5], 'size': 2.0}]}


@pytest.fixture
def small_config(tmp_path):
    """config/uav3d_sim.yaml on a small 10 m map (absolute path), start (1.5, 1.5, 1.5)."""
    map_path = tmp_path / 'map.yaml'
    map_path.write_text(yaml.safe_dump(SMALL_MAP))
    config = yaml.safe_load((ROOT / 'config' / 'uav3d_sim.yaml').read_text())
    config['map_server']['ros__parameters']['map_file'] = str(map_path)
    config['sim_plant']['ros__parameters']['start'] = [1.5, 1.5, 1.5]
    config['lcbf_sim']['ros__parameters']['goal'] = [8.5, 8.5, 8.5]
    path = tmp_path / 'config.yaml'
    path.write_text(yaml.safe_dump(config))
    return path
