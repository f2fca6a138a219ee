"""marker_cdr reads MarkerArray bytes as rclpy's own serialiser writes them: every field populated, odd
string lengths that shift the alignment, and malformed bytes refused."""
import numpy as np
import pytest
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point
from rclpy.serialization import serialize_message
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray, UVCoordinate

from lcbf_core import CubeWorld
from lcbf_ros.conversions import map_markers, markers_to_world, world_from_markers, world_to_markers
from lcbf_ros.marker_cdr import read_marker_array


def random_marker_array(rng, n_markers):
    msg = MarkerArray()
    for i in range(n_markers):
        m = Marker(ns='n' * int(rng.integers(0, 7)), id=int(rng.integers(-5, 5)), type=int(rng.integers(0, 12)),
                   action=int(rng.integers(0, 3)), frame_locked=bool(rng.integers(0, 2)),
                   text='t' * int(rng.integers(0, 5)), mesh_resource='m' * int(rng.integers(0, 3)),
                   texture_resource='r' * int(rng.integers(0, 3)), mesh_use_embedded_materials=True)
        m.header.frame_id = 'f' * int(rng.integers(0, 6))
        m.header.stamp.sec, m.header.stamp.nanosec = int(rng.integers(0, 2**31)), int(rng.integers(0, 10**9))
        m.pose.position.x, m.pose.position.y, m.pose.position.z = map(float, rng.normal(size=3) * 100)
        m.pose.orientation.w = float(rng.normal())
        m.scale.x, m.scale.y, m.scale.z = map(float, rng.uniform(-1, 3, 3))
        m.points = [Point(x=float(a), y=float(b), z=float(c)) for a, b, c in rng.normal(size=(rng.integers(0, 9), 3))]
        m.colors = [ColorRGBA(r=0.5, a=1.0)] * int(rng.integers(0, 3))
        m.uv_coordinates = [UVCoordinate(u=0.1, v=0.2)] * int(rng.integers(0, 3))
        m.texture.format = 'png' * int(rng.integers(0, 2))
        m.texture.data = bytes(rng.integers(0, 256, rng.integers(0, 7)).astype(np.uint8))
        m.mesh_file.filename = 'x' * int(rng.integers(0, 4))
        m.mesh_file.data = bytes(int(rng.integers(0, 5)))
        msg.markers.append(m)
    return msg


def test_reads_what_rclpy_writes():
    rng = np.random.default_rng(0)
    for trial in range(200):
        msg = random_marker_array(rng, int(rng.integers(0, 5)))
        got, want = read_marker_array(serialize_message(msg)), map_markers(msg)
        assert len(got) == len(want)
        for a, b in zip(got, want):
            assert (a.frame_id, a.ns, a.id, a.type) == (b.frame_id, b.ns, b.id, b.type)
            np.testing.assert_array_equal(a.position, b.position)
            np.testing.assert_array_equal(a.scale, b.scale)
            np.testing.assert_array_equal(a.points, b.points)


def test_a_map_round_trips_through_bytes():
    rng = np.random.default_rng(1)
    world = CubeWorld(rng.uniform(0, 30, (500, 3)), rng.choice([1.0, 2.0], 500), bounds=(np.zeros(3), np.full(3, 30.0)))
    msg = world_to_markers(world, Time())
    back, ref = world_from_markers(3, read_marker_array(serialize_message(msg))), markers_to_world(3, msg)
    np.testing.assert_array_equal(back.centers, ref.centers)
    np.testing.assert_array_equal(back.sizes, ref.sizes)
    np.testing.assert_array_equal(back.bounds, ref.bounds)
    assert len(back) == 500


@pytest.mark.parametrize('cut', [0, 3, 4, 10, 57, -1])
def test_truncated_or_foreign_bytes_are_refused(cut):
    data = serialize_message(random_marker_array(np.random.default_rng(2), 3))
    with pytest.raises(ValueError):
        read_marker_array(data[:cut] if cut >= 0 else b'\x01\x00' + data[2:])


def test_a_huge_count_is_refused_before_it_is_allocated():
    data = bytearray(serialize_message(MarkerArray(markers=[Marker()])))
    data[4:8] = (2**31).to_bytes(4, 'little')
    with pytest.raises(ValueError, match='does not fit'):
        read_marker_array(bytes(data))
