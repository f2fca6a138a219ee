"""The command topics of a model, one place for the planner, the filter, the plant and the demo.

A model's input vector travels as geometry_msgs/Vector3Stamped on `cmd/nominal` and `cmd/safe`
(x, y, z = the inputs in order).  A velocity-commanded model (Model.velocity_commands: ENU velocity
set-points in m/s) speaks what existing stacks speak instead: geometry_msgs/TwistStamped, or plain
Twist with enable_stamped_cmd_vel false (as Nav2's), on `cmd_vel_nominal` and `cmd_vel`.

A Twist in `map` is used as is; one in `base_link` (and every plain Twist) is rotated into the map
by the yaw of the latest odometry, and the safe command goes back out in the nominal's frame.
angular.z (a yaw rate: translation is all the filter constrains) passes through unchanged.
"""
import math
from dataclasses import dataclass

import numpy as np
from geometry_msgs.msg import Twist, TwistStamped, Vector3Stamped

from .qos import NEWEST, STREAM

TOPICS = {False: {'nominal': 'cmd/nominal', 'safe': 'cmd/safe'},
          True: {'nominal': 'cmd_vel_nominal', 'safe': 'cmd_vel'}}
# How old a nominal may get: 5 periods of the 100 Hz planner; velocity sources (teleop, Nav2
# controllers) publish at 10-20 Hz.
NOMINAL_TIMEOUTS = {False: 0.05, True: 0.5}
BODY_FRAMES = ('base_link', '')


@dataclass
class Command:
    u: np.ndarray            # the model's input (for a velocity model: ENU m/s in the map frame)
    body_frame: bool         # it came in base_link: answer in base_link
    yaw_rate: float          # angular.z, passed through


def topic(model, role):
    """'cmd/nominal', 'cmd/safe', 'cmd_vel_nominal' or 'cmd_vel' (role: 'nominal' or 'safe')."""
    return TOPICS[model.velocity_commands][role]


def nominal_timeout(model, configured):
    """The configured nominal timeout, or (0) the interface's default."""
    return configured if configured > 0 else NOMINAL_TIMEOUTS[model.velocity_commands]


def input_to_msg(u, stamp, frame_id='base_link'):
    """Vector3Stamped of the model's input u (m,), zero-padded to three."""
    msg = Vector3Stamped()
    msg.header.stamp, msg.header.frame_id = stamp, frame_id
    msg.vector.x, msg.vector.y, msg.vector.z = list(map(float, u)) + [0.0] * (3 - len(u))
    return msg


def msg_to_input(model, msg):
    """The model's input (m,) from a Vector3Stamped (NaN passes through for the filter to reject)."""
    return np.array([msg.vector.x, msg.vector.y, msg.vector.z][:model.m])


def _rotate_z(v, yaw):
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]])


class CommandPublisher:
    """Publishes a model's input on topic(model, role) in the model's message type."""

    def __init__(self, node, model, role, stamped=True, qos=STREAM):
        self.velocity, self.stamped = model.velocity_commands, stamped
        msg_type = (TwistStamped if stamped else Twist) if self.velocity else Vector3Stamped
        self.pub = node.create_publisher(msg_type, topic(model, role), qos)

    def publish(self, u, stamp, yaw=0.0, body_frame=False, yaw_rate=0.0):
        if not self.velocity:
            return self.pub.publish(input_to_msg(u, stamp))
        body_frame = body_frame or not self.stamped
        v = _rotate_z(u, -yaw) if body_frame else np.asarray(u, float)
        twist = Twist()
        twist.linear.x, twist.linear.y, twist.linear.z = map(float, v)
        twist.angular.z = float(yaw_rate)
        if not self.stamped:
            return self.pub.publish(twist)
        msg = TwistStamped(twist=twist)
        msg.header.stamp, msg.header.frame_id = stamp, 'base_link' if body_frame else 'map'
        self.pub.publish(msg)


def to_command(model, msg, yaw=0.0, map_frame='map'):
    """The Command in a message of topic(model, ...), or None for a Twist in a frame we cannot place.

    yaw: of the latest odometry (rad), for a Twist in base_link or a plain Twist."""
    if not model.velocity_commands:
        return Command(msg_to_input(model, msg), True, 0.0)
    twist, frame = (msg.twist, msg.header.frame_id) if isinstance(msg, TwistStamped) else (msg, '')
    body = frame in BODY_FRAMES
    if not body and frame != map_frame:
        return None
    v = np.array([twist.linear.x, twist.linear.y, twist.linear.z])
    return Command(_rotate_z(v, yaw) if body else v, body, twist.angular.z)


def subscribe(node, model, role, callback, stamped=True, yaw=lambda: 0.0, map_frame='map', qos=NEWEST):
    """Subscribe to topic(model, role); callback(Command) for each message in a known frame.

    yaw: returns the yaw (rad) of the latest odometry, for commands in base_link.  A Twist in any
    other frame is refused with a WARN (at most once a second): without tf2 we cannot place it.
    """
    name = topic(model, role)

    def on_message(msg):
        command = to_command(model, msg, yaw(), map_frame)
        if command is None:
            node.get_logger().warning(f'{name} in frame {msg.header.frame_id!r} refused: use {map_frame!r} or '
                                      f'base_link', throttle_duration_sec=1.0)
        else:
            callback(command)
    if model.velocity_commands:
        msg_type = TwistStamped if stamped else Twist
    else:
        msg_type = Vector3Stamped
    return node.create_subscription(msg_type, name, on_message, qos)
