"""visualization_msgs/MarkerArray read straight from its serialised CDR bytes with numpy.

rclpy takes about 0.4 s to turn a 100 000-cube map into Python objects (one Point each), all of it
holding the interpreter, so the control loop stalls; a raw subscription read here costs milliseconds.
Only what a map needs is kept: per marker its frame, ns, id, type, pose position, scale and points.

Layout (XCDR1, as rmw_fastrtps writes it): a 4-byte encapsulation header, then the fields of
Marker.msg in order, each primitive aligned to its own size counted from the end of that header;
a string is a uint32 length (with its terminating NUL) and the bytes; a sequence a uint32 count and
the elements.
"""
import struct
from dataclasses import dataclass

import numpy as np

CDR_LE = b'\x00\x01'


@dataclass
class MapMarker:
    frame_id: str
    ns: str
    id: int
    type: int
    position: np.ndarray      # (3,) pose.position
    scale: np.ndarray         # (3,)
    points: np.ndarray        # (N, 3)


class _Reader:
    def __init__(self, data):
        if len(data) < 4 or bytes(data[:2]) != CDR_LE:
            raise ValueError('not a little-endian CDR message')
        self.data, self.pos = memoryview(data), 4

    def take(self, size, align=1):
        self.pos += -(self.pos - 4) % align
        if self.pos + size > len(self.data):
            raise ValueError(f'truncated message: {len(self.data)} bytes, needs more than {self.pos + size}')
        out = self.data[self.pos:self.pos + size]
        self.pos += size
        return out

    def u32(self):
        return struct.unpack('<I', self.take(4, 4))[0]

    def i32(self):
        return struct.unpack('<i', self.take(4, 4))[0]

    def count(self, item_size):
        n = self.u32()
        if n * item_size > len(self.data) - self.pos:
            raise ValueError(f'a sequence of {n} items does not fit the message')
        return n

    def f64(self, n):
        return np.frombuffer(self.take(8 * n, 8), '<f8', n)

    def string(self):
        raw = bytes(self.take(self.count(1)))
        return raw[:-1].decode('utf-8', 'replace')

    def skip_sequence(self, item_size, align):
        self.take(item_size * self.count(item_size), align)

    def skip_header(self):
        self.take(8, 4)                       # stamp: int32 sec, uint32 nanosec
        self.string()                         # frame_id


def read_marker_array(data):
    """[MapMarker] of a serialised MarkerArray; ValueError when the bytes are not one."""
    r = _Reader(data)
    markers = []
    for _ in range(r.count(4)):
        r.take(8, 4)                                              # header.stamp
        frame_id, ns = r.string(), r.string()
        marker_id, marker_type = r.i32(), r.i32()
        r.i32()                                                   # action
        pose = r.f64(7)                                           # position, orientation
        scale = r.f64(3).copy()
        r.take(16, 4)                                             # color
        r.take(8, 4)                                              # lifetime
        r.take(1)                                                 # frame_locked
        n = r.count(24)
        points = r.f64(3 * n).reshape(n, 3).copy()
        r.skip_sequence(16, 4)                                    # colors
        r.string()                                                # texture_resource
        r.skip_header()                                           # texture: header, format, data
        r.string()
        r.skip_sequence(1, 1)
        r.skip_sequence(8, 4)                                     # uv_coordinates
        r.string()                                                # text
        r.string()                                                # mesh_resource
        r.string()                                                # mesh_file: filename, data
        r.skip_sequence(1, 1)
        r.take(1)                                                 # mesh_use_embedded_materials
        markers.append(MapMarker(frame_id, ns, marker_id, marker_type, pose[:3].copy(), scale, points))
    return markers
