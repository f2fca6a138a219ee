"""The one place where model vectors meet ROS messages (REP-103 ENU, REP-105 map -> base_link).

State <-> nav_msgs/Odometry through the model's RigidBody (models.py says, per model, which state is
which pose; yaw is no state: yaw_of() reads it for commands in base_link).
twist.linear is the velocity in base_link (the Odometry convention): R' v.  The mapping is exact
both ways for tilts below 90 degrees.

Inputs <-> messages: lcbf_ros.commands.

Maps <-> visualization_msgs/MarkerArray: one CUBE_LIST marker per cube size (ns 'obstacles')
and one CUBE (ns 'bounds') for the map's bounds.  Planar maps live in the x-z plane.
Moving cubes <-> MarkerArray (map/moving): a DELETEALL, then per cube a CUBE (ns 'moving', id i) at its
centre at the header stamp and an ARROW (ns 'moving_velocity', id i) from the centre to centre + velocity
(the velocity in m/s, as a 1 s displacement).  A robot's body on bodies_topic: the same pair, ns the robot's
name, ids 0 and 1 (docs/swarm.md).
"""
import math

import numpy as np
from geometry_msgs.msg import Point, PoseStamped, Quaternion
from nav_msgs.msg import Odometry, Path
from visualization_msgs.msg import Marker, MarkerArray

from lcbf_core import CubeWorld
from lcbf_core.models import RigidBody
from lcbf_core.moving import MovingCubes
from lcbf_core.swarm import Bodies

from .marker_cdr import MapMarker, read_marker_array
from .qos import BODIES, STREAM

ENU_AXES = {2: (0, 2), 3: (0, 1, 2)}      # model position axis -> ENU axis


def quaternion_from_rpy(roll, pitch, yaw=0.0):
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return Quaternion(w=cr * cp * cy + sr * sp * sy, x=sr * cp * cy - cr * sp * sy,
                      y=cr * sp * cy + sr * cp * sy, z=cr * cp * sy - sr * sp * cy)


def rpy_from_quaternion(q):
    roll = math.atan2(2 * (q.w * q.x + q.y * q.z), 1 - 2 * (q.x * q.x + q.y * q.y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (q.w * q.y - q.z * q.x))))
    yaw = math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))
    return roll, pitch, yaw


def rotation(roll, pitch, yaw=0.0):
    """Body-to-world rotation matrix R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch),
                              math.cos(yaw), math.sin(yaw))
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def state_to_odom(model, x, stamp, frame_id='map', child_frame_id='base_link'):
    p, v, roll, pitch, w = model.body(np.asarray(x, float))
    msg = Odometry()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    msg.pose.pose.position.x, msg.pose.pose.position.y, msg.pose.pose.position.z = map(float, p)
    msg.pose.pose.orientation = quaternion_from_rpy(roll, pitch)
    v_body = rotation(roll, pitch).T @ v
    msg.twist.twist.linear.x, msg.twist.twist.linear.y, msg.twist.twist.linear.z = map(float, v_body)
    msg.twist.twist.angular.x, msg.twist.twist.angular.y, msg.twist.twist.angular.z = map(float, w)
    return msg


def unit_quaternion(q):
    """q normalised; None when it has no direction (zero, NaN or Inf)."""
    norm = math.sqrt(q.w * q.w + q.x * q.x + q.y * q.y + q.z * q.z)
    if not (math.isfinite(norm) and norm > 1e-9):
        return None
    return Quaternion(w=q.w / norm, x=q.x / norm, y=q.y / norm, z=q.z / norm)


def odom_to_state(model, msg):
    """The model's state (n,) from an Odometry message.  NaN passes through for the filter to reject,
    and an orientation with no direction (a zero quaternion, say) makes the whole state NaN."""
    pose, twist = msg.pose.pose, msg.twist.twist
    q = unit_quaternion(pose.orientation)
    if q is None:
        return np.full(model.n, np.nan)
    roll, pitch, _ = rpy_from_quaternion(q)
    p = np.array([pose.position.x, pose.position.y, pose.position.z])
    v = rotation(roll, pitch) @ np.array([twist.linear.x, twist.linear.y, twist.linear.z])
    w = np.array([twist.angular.x, twist.angular.y, twist.angular.z])
    return model.state(RigidBody(p, v, roll, pitch, w))


def position_sigma(msg):
    """The largest standard deviation (m) of an Odometry's position, from its pose covariance (x, y, z on the
    diagonal); 0 where it is unknown (negative, as REP 103 lets one say) or not finite."""
    var = max((c for c in (msg.pose.covariance[i] for i in (0, 7, 14)) if math.isfinite(c)), default=0.0)
    return math.sqrt(var) if var > 0 else 0.0


def yaw_of(msg):
    """The yaw (rad, ENU) of an Odometry message's orientation (0 for one with no direction)."""
    q = unit_quaternion(msg.pose.pose.orientation)
    return 0.0 if q is None else rpy_from_quaternion(q)[2]


def to_enu(k, positions):
    """(N, 3) ENU points of (N, k) model positions."""
    positions = np.atleast_2d(positions)
    out = np.zeros((len(positions), 3))
    out[:, list(ENU_AXES[k])] = positions
    return out


def from_enu(k, points):
    return np.atleast_2d(points)[:, list(ENU_AXES[k])]


def world_to_markers(world, stamp):
    """MarkerArray: one CUBE_LIST per cube size, and the bounds as a translucent CUBE."""
    msg = MarkerArray()
    for i, size in enumerate(np.unique(world.sizes)):
        m = Marker()
        m.header.stamp, m.header.frame_id = stamp, world.frame_id
        m.ns, m.id, m.type, m.action = 'obstacles', i, Marker.CUBE_LIST, Marker.ADD
        m.pose.orientation.w = 1.0
        m.scale.x = m.scale.y = m.scale.z = float(size)
        m.color.r, m.color.g, m.color.b, m.color.a = 0.2, 0.4, 0.9, 0.8
        m.points = [Point(x=float(a), y=float(b), z=float(c))
                    for a, b, c in to_enu(world.k, world.centers[world.sizes == size])]
        msg.markers.append(m)
    if world.bounds is not None:
        lo, hi = (to_enu(world.k, b)[0] for b in world.bounds)
        m = Marker()
        m.header.stamp, m.header.frame_id = stamp, world.frame_id
        m.ns, m.id, m.type, m.action = 'bounds', 0, Marker.CUBE, Marker.ADD
        centre, extent = (lo + hi) / 2, np.maximum(hi - lo, 1e-3)
        m.pose.position.x, m.pose.position.y, m.pose.position.z = map(float, centre)
        m.pose.orientation.w = 1.0
        m.scale.x, m.scale.y, m.scale.z = map(float, extent)
        m.color.a = 0.05
        msg.markers.append(m)
    return msg


def map_markers(msg):
    """[MapMarker] of a MarkerArray message (marker_cdr.read_marker_array reads the same from its bytes)."""
    return [MapMarker(m.header.frame_id, m.ns, m.id, m.type,
                      np.array([m.pose.position.x, m.pose.position.y, m.pose.position.z]),
                      np.array([m.scale.x, m.scale.y, m.scale.z]),
                      np.array([[p.x, p.y, p.z] for p in m.points], float).reshape(-1, 3)) for m in msg.markers]


def world_from_markers(k, markers, frame_id='map'):
    """CubeWorld from [MapMarker]: ValueError naming the problem when they hold no usable map (another
    frame, non-finite or non-positive sizes, bad bounds).  Markers of other types are ignored."""
    centers, sizes, bounds = [np.zeros((0, k))], [np.zeros(0)], None
    for m in markers:
        if m.frame_id not in ('', frame_id):
            raise ValueError(f'marker {m.ns}/{m.id} is in frame {m.frame_id!r}, not {frame_id!r}')
        if m.ns == 'obstacles' and m.type == Marker.CUBE_LIST:
            centers.append(from_enu(k, m.points) if len(m.points) else np.zeros((0, k)))
            sizes.append(np.full(len(m.points), m.scale[0]))
        elif m.ns == 'bounds' and m.type == Marker.CUBE:
            c, e = m.position, m.scale / 2
            if not (np.all(np.isfinite(c)) and np.all(np.isfinite(e)) and np.all(e > 0)):
                raise ValueError(f'bounds marker with centre {c.tolist()} and half-extents {e.tolist()}')
            bounds = (from_enu(k, c - e)[0], from_enu(k, c + e)[0])
    return CubeWorld(np.concatenate(centers), np.concatenate(sizes), bounds=bounds, frame_id=frame_id)


def markers_to_world(k, msg, frame_id='map'):
    """CubeWorld from a map MarkerArray message (see world_from_markers)."""
    return world_from_markers(k, map_markers(msg), frame_id)


def receive_map(log, k, data, use):
    """use(world) for a usable serialised map message (a raw subscription: read with numpy, not rclpy);
    otherwise log.error (a diagnostics.Throttle: each kind at most once a second) and the node keeps its
    last good map.  use may raise ValueError too (a planner needs bounds, say)."""
    try:
        use(world_from_markers(k, read_marker_array(data)))
    except ValueError as e:
        log.error(f'map/obstacles refused, keeping the last good map: {e}')


def _cube_and_arrow(stamp, frame_id, ns, ids, centre, size, velocity, colour):
    """A CUBE of edge `size` at `centre` and an ARROW from it to centre + velocity (ENU), ns[0]/ids[0] and
    ns[1]/ids[1]."""
    cube, arrow = Marker(), Marker()
    for m, name, i, kind in ((cube, ns[0], ids[0], Marker.CUBE), (arrow, ns[1], ids[1], Marker.ARROW)):
        m.header.stamp, m.header.frame_id = stamp, frame_id
        m.ns, m.id, m.type, m.action = name, i, kind, Marker.ADD
        m.pose.orientation.w = 1.0
        m.color.r, m.color.g, m.color.b, m.color.a = colour
    cube.pose.position.x, cube.pose.position.y, cube.pose.position.z = map(float, centre)
    cube.scale.x = cube.scale.y = cube.scale.z = float(size)
    arrow.points = [Point(x=float(a), y=float(b), z=float(d)) for a, b, d in (centre, centre + velocity)]
    arrow.scale.x, arrow.scale.y, arrow.scale.z = 0.05, 0.1, 0.1
    return [cube, arrow]


def moving_to_markers(k, cubes, stamp, frame_id='map'):
    """The map/moving MarkerArray of MovingCubes `cubes` (positions at `stamp`)."""
    msg = MarkerArray(markers=[Marker(action=Marker.DELETEALL)])
    for i, (c, size, v) in enumerate(zip(to_enu(k, cubes.centers), cubes.sizes, to_enu(k, cubes.velocities))):
        msg.markers += _cube_and_arrow(stamp, frame_id, ('moving', 'moving_velocity'), (i, i), c, size, v,
                                       (1.0, 0.55, 0.0, 0.8))
    return msg


def body_to_markers(k, name, position, velocity, size, stamp, frame_id='map'):
    """A robot's body on bodies_topic (docs/swarm.md): a CUBE (ns `name`, id 0) of edge `size` at `position`
    (model coordinates) at `stamp`, and an ARROW (ns `name`, id 1) from it to position + velocity."""
    return MarkerArray(markers=_cube_and_arrow(stamp, frame_id, (name, name), (0, 1), to_enu(k, position)[0], size,
                                               to_enu(k, velocity)[0], (0.6, 0.2, 0.8, 0.8)))


def body_signed_off(name):
    """The message of a robot that leaves the airspace: DELETE of its ns (the others forget its body)."""
    return MarkerArray(markers=[Marker(ns=name, id=i, action=Marker.DELETE) for i in (0, 1)])


def markers_to_bodies(k, msg, frame_id='map'):
    """([(name, position (k,), velocity (k,), edge, stamp (s)), ...], [names signed off]) of a bodies_topic
    MarkerArray; ValueError naming the problem (another frame, a cube without its arrow)."""
    cubes, arrows, gone = {}, {}, []
    for m in msg.markers:
        if m.action == Marker.DELETE:
            gone.append(m.ns)
            continue
        if m.action != Marker.ADD:
            continue
        if m.header.frame_id not in ('', frame_id):
            raise ValueError(f'body {m.ns!r} is in frame {m.header.frame_id!r}, not {frame_id!r}')
        if m.type == Marker.CUBE:
            cubes[m.ns] = ([m.pose.position.x, m.pose.position.y, m.pose.position.z], m.scale.x,
                           m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec)
        elif m.type == Marker.ARROW and len(m.points) == 2:
            arrows[m.ns] = np.array([[p.x, p.y, p.z] for p in m.points])
    if set(cubes) != set(arrows):
        raise ValueError(f'bodies {sorted(set(cubes) ^ set(arrows))} lack their cube or their arrow of 2 points')
    return [(name, from_enu(k, position)[0], from_enu(k, arrows[name][1] - arrows[name][0])[0], size, stamp)
            for name, (position, size, stamp) in cubes.items()], sorted(set(gone))


def markers_to_moving(k, msg, frame_id='map'):
    """MovingCubes from a map/moving MarkerArray, their centres at the stamp of the cubes' headers (s);
    ValueError naming the problem (another frame, a cube without its arrow, non-finite or bad values)."""
    cubes, arrows, stamp = {}, {}, None
    for m in msg.markers:
        if m.action != Marker.ADD:
            continue
        if m.header.frame_id not in ('', frame_id):
            raise ValueError(f'moving marker {m.ns}/{m.id} is in frame {m.header.frame_id!r}, not {frame_id!r}')
        if m.ns == 'moving' and m.type == Marker.CUBE:
            cubes[m.id] = (np.array([m.pose.position.x, m.pose.position.y, m.pose.position.z]), m.scale.x)
            stamp = m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec
        elif m.ns == 'moving_velocity' and m.type == Marker.ARROW:
            if len(m.points) != 2:
                raise ValueError(f'moving_velocity/{m.id}: an arrow needs 2 points, got {len(m.points)}')
            arrows[m.id] = np.array([[p.x, p.y, p.z] for p in m.points])
    if set(cubes) != set(arrows):
        raise ValueError(f'moving cubes {sorted(set(cubes) ^ set(arrows))} lack their cube or arrow')
    if not cubes:
        return None
    ids = sorted(cubes)
    centres = np.array([cubes[i][0] for i in ids])
    velocities = np.array([arrows[i][1] - arrows[i][0] for i in ids])
    return MovingCubes(from_enu(k, centres), [cubes[i][1] for i in ids], from_enu(k, velocities), stamp)


def subscribe_moving(node, k, log):
    """node.moving: the newest MovingCubes of map/moving (None before the first, or when none move); a message
    that cannot be used is logged (log: a diagnostics.Throttle) and the last good cubes stay."""
    def receive(msg):
        try:
            node.moving = markers_to_moving(k, msg)
        except ValueError as e:
            log.error(f'map/moving refused, keeping the last moving cubes: {e}')
    node.moving = None
    node.create_subscription(MarkerArray, 'map/moving', receive, STREAM)


def subscribe_bodies(node, k, params, log):
    """node.bodies: the robots' bodies heard on params['bodies_topic'] (swarm.Bodies; none while it is empty); a
    message that cannot be used is logged (log: a diagnostics.Throttle) and the last good bodies stay."""
    def receive(msg):
        try:
            bodies, gone = markers_to_bodies(k, msg)
            for body in bodies:
                node.bodies.update(*body)
        except ValueError as e:
            return log.error(f"{params['bodies_topic']} refused, keeping the last bodies: {e}")
        for name in gone:
            node.bodies.remove(name)
    node.bodies = Bodies(params['body_stale'])
    if params['bodies_topic']:
        node.create_subscription(MarkerArray, params['bodies_topic'], receive, BODIES)


def route_to_path(k, points, stamp, frame_id='map'):
    msg = Path()
    msg.header.stamp, msg.header.frame_id = stamp, frame_id
    for p in to_enu(k, points):
        pose = PoseStamped()
        pose.header = msg.header
        pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = map(float, p)
        pose.pose.orientation.w = 1.0
        msg.poses.append(pose)
    return msg
