"""PointCloud2 <-> numpy against clouds packed field by field with struct, as a driver lays them out."""
import struct

import numpy as np
import pytest
from sensor_msgs.msg import PointCloud2, PointField
from std_msgs.msg import Header

from lcbf_ros.pointcloud import CloudError, cloud_to_points, points_to_cloud


def packed(points, big=False, row_pad=0, width=None):
    """A cloud with fields intensity (float32), x, y, z, ring (uint16) and 2 pad bytes: point_step 20,
    x at offset 4; rows of `width` points padded by row_pad bytes; packed one value at a time."""
    e = '>' if big else '<'
    width = width or len(points)
    rows = [points[i:i + width] for i in range(0, len(points), width)]
    data = b''
    for row in rows:
        for i, (x, y, z) in enumerate(row):
            data += struct.pack(e + 'f', 7.0) + struct.pack(e + 'fff', x, y, z) + struct.pack(e + 'H', i) + b'\0\0'
        data += b'\xff' * row_pad
    msg = PointCloud2()
    msg.height, msg.width = len(rows), width
    msg.fields = [PointField(name='intensity', offset=0, datatype=PointField.FLOAT32, count=1),
                  PointField(name='x', offset=4, datatype=PointField.FLOAT32, count=1),
                  PointField(name='y', offset=8, datatype=PointField.FLOAT32, count=1),
                  PointField(name='z', offset=12, datatype=PointField.FLOAT32, count=1),
                  PointField(name='ring', offset=16, datatype=PointField.UINT16, count=1)]
    msg.is_bigendian, msg.point_step, msg.row_step = big, 20, 20 * width + row_pad
    msg.data = data
    return msg


@pytest.mark.parametrize('big, row_pad, width', [(False, 0, None), (True, 0, None), (False, 6, 5)])
def test_a_cloud_packed_field_by_field_reads_back(big, row_pad, width):
    rng = np.random.default_rng(0)
    points = rng.uniform(-10, 10, (20, 3)).astype(np.float32)
    out = cloud_to_points(packed(points.tolist(), big, row_pad, width))
    np.testing.assert_array_equal(out, points.astype(float))


def test_nan_points_are_skipped():
    points = [[1.0, 2.0, 3.0], [float('nan'), 0.0, 0.0], [4.0, float('inf'), 6.0], [7.0, 8.0, 9.0]]
    np.testing.assert_array_equal(cloud_to_points(packed(points)), [[1, 2, 3], [7, 8, 9]])


def test_our_clouds_read_back_and_match_a_struct_reading():
    points = np.random.default_rng(1).uniform(-5, 5, (50, 3))
    msg = points_to_cloud(points, Header().stamp, 'base_link')
    raw = bytes(msg.data)
    by_struct = [struct.unpack_from('<fff', raw, i * msg.point_step) for i in range(msg.width)]
    np.testing.assert_allclose(cloud_to_points(msg), by_struct)
    np.testing.assert_allclose(cloud_to_points(msg), points, atol=1e-5)


@pytest.mark.parametrize('spoil, reason', [
    (lambda m: setattr(m, 'fields', m.fields[:2]), "no 'y' field"),
    (lambda m: setattr(m.fields[2], 'datatype', PointField.FLOAT64), 'expected FLOAT32'),
    (lambda m: setattr(m, 'data', bytes(m.data)[:-1]), 'data has'),
    (lambda m: setattr(m, 'point_step', 8), 'does not fit point_step'),
    (lambda m: setattr(m, 'row_step', 10), 'row_step'),
])
def test_malformed_clouds_are_refused_with_the_reason(spoil, reason):
    msg = packed([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])
    spoil(msg)
    with pytest.raises(CloudError, match=reason):
        cloud_to_points(msg)
