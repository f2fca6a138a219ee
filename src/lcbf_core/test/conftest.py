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
