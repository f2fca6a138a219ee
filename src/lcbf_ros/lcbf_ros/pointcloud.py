"""sensor_msgs/PointCloud2 <-> numpy points, without sensor_msgs_py (not on the registry).

A cloud is read through a numpy structured dtype over its bytes: the x, y, z fields (FLOAT32, at any
offsets), any point_step and row_step, either byte order.  Points with a NaN or Inf coordinate are
dropped, as drivers mark rays without a return that way.  A cloud that cannot be read (a field missing or
not FLOAT32, a step too short, data cut short) raises CloudError with the reason.
"""
import numpy as np
from sensor_msgs.msg import PointCloud2, PointField


class CloudError(ValueError):
    pass


def cloud_to_points(msg):
    """(N, 3) float64 finite points of the cloud, in its header's frame."""
    fields = {f.name: f for f in msg.fields}
    for name in ('x', 'y', 'z'):
        f = fields.get(name)
        if f is None:
            raise CloudError(f'no {name!r} field (fields: {sorted(fields)})')
        if f.datatype != PointField.FLOAT32 or f.count != 1:
            raise CloudError(f'field {name!r} is datatype {f.datatype} x {f.count}, expected FLOAT32 (7) x 1')
        if f.offset + 4 > msg.point_step:
            raise CloudError(f'field {name!r} at offset {f.offset} does not fit point_step {msg.point_step}')
    width, height = int(msg.width), int(msg.height)
    if width * msg.point_step > msg.row_step:
        raise CloudError(f'row_step {msg.row_step} is shorter than width {width} x point_step {msg.point_step}')
    data = np.frombuffer(bytes(msg.data), np.uint8)
    if len(data) < height * msg.row_step:
        raise CloudError(f'data has {len(data)} bytes, expected height {height} x row_step {msg.row_step}')
    order = '>' if msg.is_bigendian else '<'
    dtype = np.dtype({'names': ['x', 'y', 'z'], 'formats': [order + 'f4'] * 3,
                      'offsets': [fields[n].offset for n in 'xyz'], 'itemsize': msg.point_step})
    rows = data[:height * msg.row_step].reshape(height, msg.row_step)[:, :width * msg.point_step]
    cloud = np.ascontiguousarray(rows).view(dtype).reshape(-1)
    points = np.stack([cloud['x'], cloud['y'], cloud['z']], axis=1).astype(float)
    return points[np.all(np.isfinite(points), axis=1)]


def points_to_cloud(points, stamp, frame_id):
    """A dense, unordered little-endian cloud of (N, 3) points: x, y, z FLOAT32, point_step 12."""
    points = np.asarray(points, np.float32).reshape(-1, 3)
    msg = PointCloud2()
    msg.header.stamp, msg.header.frame_id = stamp, frame_id
    msg.height, msg.width = 1, len(points)
    msg.fields = [PointField(name=n, offset=4 * i, datatype=PointField.FLOAT32, count=1) for i, n in enumerate('xyz')]
    msg.is_bigendian, msg.point_step, msg.row_step, msg.is_dense = False, 12, 12 * len(points), True
    msg.data = points.astype('<f4').tobytes()
    return msg
