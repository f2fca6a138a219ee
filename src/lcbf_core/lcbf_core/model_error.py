"""A plant that is not the filter's model: its constants drawn off the nominal ones, and gusts.

The filter keeps the nominal model; the simulated plant (lcbf-sim --mismatch/--gust, sim_plant's mismatch
and gust) flies these, so the campaign can measure how the guarantee degrades with model error.
"""
import numpy as np

from . import models

GUST_PERIOD = 1.0       # (s) a gust's direction and size hold this long


def mismatched(model, spread, rng):
    """(plant, factors): `model` with each constant scaled by a factor drawn uniformly from
    [1 - spread, 1 + spread], and {constant: factor}."""
    if not 0.0 <= spread < 1.0:
        raise ValueError(f'mismatch must be in [0, 1), got {spread}')
    factors = {name: float(rng.uniform(1.0 - spread, 1.0 + spread)) for name in models.constant_names(model.name)}
    constants = {name: model.params[name] * factor for name, factor in factors.items()}
    return models.get(model.name, **constants), factors


class Gust:
    """An unmodelled acceleration (m/s^2) along the k position axes, at most `amplitude`: every GUST_PERIOD
    a new direction (uniform on the circle or sphere) and size (uniform in [0, amplitude]), seeded."""

    def __init__(self, k, amplitude, rng):
        if not amplitude >= 0.0:
            raise ValueError(f'gust must be a non-negative acceleration (m/s^2), got {amplitude}')
        self.k, self.amplitude, self.rng = k, float(amplitude), rng
        self.index, self.value = -1, np.zeros(k)

    def at(self, t):
        index = int(t // GUST_PERIOD)
        while self.index < index:              # one draw per period passed, so the sequence is the seed's
            self.index += 1
            direction = self.rng.normal(size=self.k)
            self.value = direction / np.linalg.norm(direction) * self.rng.uniform(0.0, self.amplitude)
        return self.value


def velocity_rows(model):
    """The state indices where an acceleration enters: each position's velocity state, the state after the
    position in every shipped model (p' = v)."""
    return [i + 1 for i in model.position_index]


def disturbance(model, acceleration):
    """The state derivative (n,) of an acceleration (k,) (velocity_rows)."""
    d = np.zeros(model.n)
    d[velocity_rows(model)] = acceleration
    return d


def plant_with_error(model, mismatch, gust, seed):
    """(plant, Gust or None, what summary.json records or None) for a model error, seeded by `seed`."""
    if mismatch == 0 and gust == 0:
        return model, None, None
    rng = np.random.default_rng([seed, 25])
    plant, factors = mismatched(model, mismatch, rng)
    record = {'mismatch': mismatch, 'factors': {name: round(f, 6) for name, f in factors.items()}, 'gust': gust}
    return plant, (Gust(model.k, gust, rng) if gust > 0 else None), record
