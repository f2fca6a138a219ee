import pathlib

import numpy as np
import pytest

from lcbf_core import CubeWorld, clf, models


@pytest.fixture(scope='session')
def uav():
    model = models.get('uav10')
    return model, clf.lqr(model)


@pytest.fixture(scope='session')
def planar():
    model = models.get('planar_two_rotor')
    return model, clf.lqr(model)


@pytest.fixture(scope='session')
def random_world():
    """Factory: n cubes of edge `size`, centres uniform in [-extent, extent]^k."""
    def make(seed, n=60, extent=12.0, size=2.0, k=3):
        rng = np.random.default_rng(seed)
        return CubeWorld(rng.uniform(-extent, extent, (n, k)), np.full(n, size))
    return make


@pytest.fixture
def refused_uav_config(tmp_path):
    """config/uav3d_sim.yaml (Table I's b 1.5 with Q = R = I, refuted: test_certify.py) with uncertified_b:
    refuse, as a file."""
    config = pathlib.Path(__file__).resolve().parents[3] / 'config'
    text = (config / 'uav3d_sim.yaml').read_text().replace('maps/', f'{config}/maps/')
    assert 'uncertified_b: warn' in text
    path = tmp_path / 'uav3d_refused.yaml'
    path.write_text(text.replace('uncertified_b: warn', 'uncertified_b: refuse'))
    return path
