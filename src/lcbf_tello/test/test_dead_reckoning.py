"""The bridge's dead reckoning (pose_source velocity) against a simulated Tello that reports its velocity as the
real one does, in whole dm/s on its forward and right axes."""
import numpy as np
import pytest

from lcbf_tello.dead_reckoning import DeadReckoning
from lcbf_tello.telemetry import VELOCITY_UNIT, body_to_enu


def fly(sticks, yaw_deg, gain=1.0, tau=0.5, model=(1.0, 0.5), packet=0.1):
    """(true positions, reckoned, as reported integrated, velocity errors on the body axes) at each packet of a
    flight of the given sticks (T, 2), one per packet period; the truth per axis v' = (gain u - v) / tau."""
    reckoning = DeadReckoning([0.0, 0.0], *model)
    forward, right = body_to_enu(1.0, 0.0, 0.0, yaw_deg)[:2], body_to_enu(0.0, 1.0, 0.0, yaw_deg)[:2]
    axes = np.array([forward, right])
    p, v, naive = np.zeros(2), np.zeros(2), np.zeros(2)
    truth, reckoned, integrated, errors = [], [], [], []
    for u in sticks:
        for _ in range(100):                                   # the truth, finely
            a = (gain * u - v) / tau
            p, v = p + v * packet / 100 + 0.5 * a * (packet / 100) ** 2, v + a * packet / 100
        reported = axes.T @ (VELOCITY_UNIT * np.round(axes @ v / VELOCITY_UNIT))      # whole dm/s, body axes
        naive = naive + reported * packet
        position, velocity = reckoning.update(np.append(reported, 0.0), yaw_deg, u, packet)
        truth.append(p), reckoned.append(position.copy()), integrated.append(naive)
        errors.append(np.abs(axes @ (velocity - v)).max())
    return np.array(truth), np.array(reckoned), np.array(integrated), np.array(errors)


@pytest.mark.parametrize('yaw', [0.0, 30.0])
def test_a_creep_below_the_report_s_unit_is_reckoned(yaw):
    """4% of stick for 10 s: 0.04 m/s, reported as 0; the report integrated stays put, the reckoning follows."""
    truth, reckoned, integrated, _ = fly(np.tile([0.04, -0.03], (100, 1)), yaw)
    moved = np.linalg.norm(truth[-1])
    assert moved > 0.45
    assert np.linalg.norm(integrated[-1] - truth[-1]) > 0.9 * moved             # what the bridge did before
    assert np.abs(reckoned - truth).max() < 0.01


@pytest.mark.parametrize('model', [(1.5, 1.5), (0.7, 0.2)], ids=['gain 1.5x, tau 3x', 'gain 0.7x, tau 0.4x'])
def test_with_a_wrong_model_the_velocity_stays_in_the_report_s_interval(model):
    """Sticks that change every second, the model far off: each reckoned velocity is within one report unit of
    the truth on each body axis (both in the report's interval), the position within 12 cm over 20 s (the report
    integrated: 6 cm); with the right model, within 1 cm."""
    rng = np.random.default_rng(2)
    sticks = np.repeat(rng.uniform(-0.3, 0.3, (20, 2)), 10, axis=0)
    truth, reckoned, integrated, errors = fly(sticks, 10.0, model=model)
    print(f'model {model}: position error {np.linalg.norm(reckoned - truth, axis=1).max():.3f} m, the report '
          f'integrated {np.linalg.norm(integrated - truth, axis=1).max():.3f} m')
    assert errors.max() <= VELOCITY_UNIT + 1e-9
    assert np.linalg.norm(reckoned - truth, axis=1).max() <= 0.12
    truth, reckoned, integrated, errors = fly(sticks, 10.0)
    assert np.linalg.norm(reckoned - truth, axis=1).max() < 0.01 and errors.max() < 1e-3
    assert np.linalg.norm(integrated - truth, axis=1).max() > 0.05               # the report alone drifts


def test_the_emulator_s_truth_keeps_wall_time_however_often_its_loop_wakes():
    """The emulator steps its plant by the loop's elapsed time in 1 ms steps: 2500 wake-ups 0.4 ms apart fly the
    second that one wake-up 1 s later flies (the remainders carried over; rounded away, the drone flew slower
    than wall time and its odom, reckoned on wall time, ran ahead of it)."""
    from lcbf_tello.emulator import Emulator
    flights = []
    for dts in ([0.0004] * 2500, [1.0]):
        emulator = Emulator('127.0.0.3')
        try:
            emulator.flying, emulator.u = True, np.array([0.5, 0.0, 0.0])
            for dt in dts:
                emulator.step(dt)
            flights.append(emulator.x.copy())
        finally:
            emulator.close()
    assert flights[0][0] > 0.1
    np.testing.assert_allclose(flights[0], flights[1], atol=1e-9)
