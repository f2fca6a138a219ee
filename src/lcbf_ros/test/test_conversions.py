"""The Odometry, command and map mappings: exact round trips and the REP-103 axes."""
import math

import numpy as np
import pytest
from builtin_interfaces.msg import Time

from lcbf_core import CubeWorld, models
from lcbf_core.moving import MovingCubes
from lcbf_core.swarm import Bodies
from lcbf_ros.commands import input_to_msg, msg_to_input
from lcbf_ros.conversions import (
    body_signed_off,
    body_to_markers,
    markers_to_bodies,
    markers_to_moving,
    markers_to_world,
    moving_to_markers,
    odom_to_state,
    position_sigma,
    quaternion_from_rpy,
    rotation,
    rpy_from_quaternion,
    state_to_odom,
    world_to_markers,
)


@pytest.mark.parametrize('name', models.names())
def test_state_round_trip(name):
    model = models.get(name)
    rng = np.random.default_rng(0)
    for _ in range(200):
        x = rng.normal(size=model.n)
        x[list(model.position_index)] *= 10
        angles = [i for i, n in enumerate(model.state_names) if n.startswith('th')]
        x[angles] = rng.uniform(-1.5, 1.5, len(angles))     # tilts below 90 degrees: rpy is unique
        back = odom_to_state(model, state_to_odom(model, x, Time()))
        np.testing.assert_allclose(back, x, atol=1e-9)


def test_uav_axes_follow_rep_103():
    model = models.get('uav10')
    x = model.equilibrium([1.0, 2.0, 3.0])
    x[2] = 0.1            # thx: tilts the thrust toward +x
    x[6] = 0.2            # thy: tilts it toward +y
    x[1] = 0.5            # vx
    msg = state_to_odom(model, x, Time())
    assert (msg.pose.pose.position.x, msg.pose.pose.position.y, msg.pose.pose.position.z) == (1.0, 2.0, 3.0)
    roll, pitch, yaw = rpy_from_quaternion(msg.pose.pose.orientation)
    thrust = rotation(roll, pitch, yaw) @ np.array([0, 0, 1.0])
    assert thrust[0] > 0 and thrust[1] > 0
    assert pitch == pytest.approx(0.1) and roll == pytest.approx(-0.2)
    assert msg.header.frame_id == 'map' and msg.child_frame_id == 'base_link'


def test_planar_lives_in_the_x_z_plane():
    model = models.get('planar_two_rotor')
    msg = state_to_odom(model, np.array([1.0, 0.0, 4.0, 0.0, 0.3, 0.0]), Time())
    assert (msg.pose.pose.position.x, msg.pose.pose.position.z) == (1.0, 4.0)
    assert rpy_from_quaternion(msg.pose.pose.orientation)[1] == pytest.approx(0.3)


def test_quaternion_round_trip():
    rng = np.random.default_rng(1)
    for roll, pitch, yaw in rng.uniform(-1.4, 1.4, (100, 3)):
        back = rpy_from_quaternion(quaternion_from_rpy(roll, pitch, yaw))
        np.testing.assert_allclose(back, [roll, pitch, yaw], atol=1e-12)


def test_inputs_round_trip():
    for name in ('uav10', 'planar_two_rotor'):
        model = models.get(name)
        u = np.arange(1.0, model.m + 1)
        np.testing.assert_array_equal(msg_to_input(model, input_to_msg(u, Time())), u)
    assert math.isnan(msg_to_input(models.get('uav10'), input_to_msg([math.nan, 0, 0], Time()))[0])


@pytest.mark.parametrize('k', [2, 3])
def test_map_round_trip(k):
    rng = np.random.default_rng(k)
    centers = rng.uniform(0, 20, (30, k))
    sizes = rng.choice([0.38, 1.0, 2.0], 30)
    world = CubeWorld(centers, sizes, bounds=(np.zeros(k), np.full(k, 20.0)))
    back = markers_to_world(k, world_to_markers(world, Time()))
    assert sorted(back.keys()) == sorted(world.keys())
    np.testing.assert_allclose(back.bounds[0], world.bounds[0])
    np.testing.assert_allclose(back.bounds[1], world.bounds[1])


def test_odometry_orientation_is_normalised_or_refused():
    model = models.get('uav10')
    x = model.equilibrium([1.0, 2.0, 3.0])
    x[2], x[6] = 0.05, -0.03
    msg = state_to_odom(model, x, Time())
    q = msg.pose.pose.orientation
    q.w, q.x, q.y, q.z = 3 * q.w, 3 * q.x, 3 * q.y, 3 * q.z         # not unit: the same rotation
    np.testing.assert_allclose(odom_to_state(model, msg), x, atol=1e-12)
    for w, v in ((0.0, 0.0), (math.nan, 0.0), (math.inf, 1.0)):
        q.w, q.x, q.y, q.z = w, v, v, v
        assert np.all(np.isnan(odom_to_state(model, msg)))


@pytest.mark.parametrize('k', [2, 3])
def test_moving_cubes_round_trip_and_malformed_ones_are_refused(k):
    rng = np.random.default_rng(4)
    cubes = MovingCubes(rng.uniform(0, 10, (4, k)), rng.uniform(0.5, 2, 4), rng.uniform(-1, 1, (4, k)))
    msg = moving_to_markers(k, cubes, Time(sec=12, nanosec=500_000_000))
    back = markers_to_moving(k, msg)
    np.testing.assert_allclose(back.centers, cubes.centers)
    np.testing.assert_allclose(back.velocities, cubes.velocities, atol=1e-12)
    np.testing.assert_allclose(back.sizes, cubes.sizes)
    assert back.stamp == 12.5
    assert markers_to_moving(k, moving_to_markers(k, MovingCubes(np.zeros((0, k)), [], np.zeros((0, k))),
                                                  Time())) is None
    lost = moving_to_markers(k, cubes, Time())
    del lost.markers[-1]                                   # the last cube's arrow
    with pytest.raises(ValueError, match='lack their cube or arrow'):
        markers_to_moving(k, lost)
    bad = moving_to_markers(k, cubes, Time())
    bad.markers[1].pose.position.x = math.nan
    with pytest.raises(ValueError, match='finite'):
        markers_to_moving(k, bad)


@pytest.mark.parametrize('k', [2, 3])
def test_a_body_round_trips_signs_off_and_a_malformed_one_is_refused(k):
    """bodies_topic (docs/swarm.md): the body as sent comes back; a sign-off names the robot; a cube without its
    arrow, or a NaN that reaches Bodies, is refused."""
    position, velocity = np.arange(1.0, k + 1), np.linspace(-1.0, 1.0, k)
    msg = body_to_markers(k, '/uav2', position, velocity, 0.4, Time(sec=3, nanosec=250_000_000))
    assert {m.ns for m in msg.markers} == {'/uav2'}
    (name, p, v, size, stamp), = markers_to_bodies(k, msg)[0]
    assert (name, size, stamp) == ('/uav2', 0.4, 3.25)
    np.testing.assert_allclose(p, position)
    np.testing.assert_allclose(v, velocity, atol=1e-12)
    assert markers_to_bodies(k, body_signed_off('/uav2')) == ([], ['/uav2'])
    del msg.markers[1]
    with pytest.raises(ValueError, match='lack their cube or their arrow'):
        markers_to_bodies(k, msg)
    bad = body_to_markers(k, '/uav2', position, velocity, 0.4, Time())
    bad.markers[0].pose.position.x = math.nan
    with pytest.raises(ValueError, match='finite'):
        Bodies().update(*markers_to_bodies(k, bad)[0][0])


def test_the_position_sigma_is_the_largest_of_the_odom_s_position_variances():
    """body_sigmas' input: the largest position std. dev. of the pose covariance; unknown (negative) or NaN
    entries count as 0, as does a covariance left at zero (sim_plant's)."""
    from nav_msgs.msg import Odometry
    msg = Odometry()
    assert position_sigma(msg) == 0.0
    cov = [0.0] * 36
    cov[0], cov[7], cov[14], cov[21] = 0.01, 0.04, 1e-4, 1e6          # x, y, z, and roll (not a position)
    msg.pose.covariance = cov
    assert position_sigma(msg) == pytest.approx(0.2)
    cov[7], cov[0] = math.nan, -1.0
    msg.pose.covariance = cov
    assert position_sigma(msg) == pytest.approx(0.01)
