"""Record every topic of the graph to an MCAP file (ros2msg schemas, CDR messages), as ros2 bag does.

Topics are discovered while recording; each is subscribed raw, with the durability its publishers
offer, so latched topics (the map) are recorded too.  Foxglove and `ros2 bag` read the file.
"""
import importlib
import os
import re

from ament_index_python.packages import get_package_share_directory
from mcap.writer import Writer
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message

SEPARATOR = '=' * 80
PRIMITIVES = {'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16', 'int32',
              'uint32', 'int64', 'uint64', 'string', 'wstring', 'time', 'duration'}


def get_message(type_name):
    """The Python class of 'pkg/msg/Name'."""
    package, _, name = type_name.split('/')
    return getattr(importlib.import_module(f'{package}.msg'), name)


def _msg_text(package, name):
    with open(os.path.join(get_package_share_directory(package), 'msg', f'{name}.msg')) as fh:
        return fh.read()


def message_definition(type_name):
    """The concatenated ros2msg definition of 'pkg/msg/Name' with every nested type after it."""
    package, _, name = type_name.split('/')
    parts, seen, todo = [], set(), [(package, name)]
    while todo:
        pkg, msg = todo.pop(0)
        if (pkg, msg) in seen:
            continue
        seen.add((pkg, msg))
        text = _msg_text(pkg, msg)
        parts.append(text if not parts else f'{SEPARATOR}\nMSG: {pkg}/{msg}\n{text}')
        for line in text.splitlines():
            line = line.split('#')[0].strip()
            if not line:
                continue
            field_type = re.sub(r'(<=\d+)?(\[.*\])?$', '', line.split()[0])
            if field_type in PRIMITIVES or re.match(r'^(w?string)<=\d+$', field_type):
                continue
            dep_pkg, dep = field_type.split('/') if '/' in field_type else (pkg, field_type)
            if dep == 'Header' and '/' not in field_type:
                dep_pkg = 'std_msgs'
            todo.append((dep_pkg, dep.split('/')[-1]))
    return '\n'.join(parts)


class McapRecorder:
    """Subscribes `node` to every topic it discovers and writes each message to `path`."""

    def __init__(self, node, path, exclude=()):
        self.node, self.exclude = node, set(exclude)
        self.fh = open(path, 'wb')
        self.writer = Writer(self.fh)
        self.writer.start(profile='ros2', library='lcbf_ros recorder')
        self.channels, self.counts, self.subscriptions = {}, {}, []
        self.listeners = {}          # topic -> callback(deserialised message)
        self.discover()
        self.timer = node.create_timer(0.5, self.discover)

    def listen(self, topic, callback):
        """Also hand each message of `topic`, deserialised, to callback."""
        self.listeners[topic] = callback

    def discover(self):
        for topic, types in self.node.get_topic_names_and_types():
            if topic in self.channels or topic in self.exclude or not types:
                continue
            publishers = self.node.get_publishers_info_by_topic(topic)
            if not publishers:          # its QoS is not known yet: look again next round
                continue
            type_name = types[0]
            try:
                schema = self.writer.register_schema(name=type_name, encoding='ros2msg',
                                                     data=message_definition(type_name).encode())
            except (OSError, ValueError, LookupError, ImportError, AttributeError) as e:
                self.node.get_logger().warning(f'not recording {topic} ({type_name}): {e}')
                self.channels[topic] = None
                continue
            msg_type = get_message(type_name)
            self.channels[topic] = self.writer.register_channel(topic=topic, message_encoding='cdr',
                                                                schema_id=schema)
            self.counts[topic] = 0
            latched = any(info.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for info in publishers)
            qos = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)
            self.subscriptions.append(self.node.create_subscription(
                msg_type, topic, lambda data, t=topic, m=msg_type: self.on_message(t, m, data), qos, raw=True))

    def on_message(self, topic, msg_type, data):
        now = self.node.get_clock().now().nanoseconds
        self.writer.add_message(channel_id=self.channels[topic], log_time=now, publish_time=now, data=data,
                                sequence=self.counts[topic])
        self.counts[topic] += 1
        if topic in self.listeners:
            self.listeners[topic](deserialize_message(data, msg_type))

    def close(self):
        self.node.destroy_timer(self.timer)
        self.writer.finish()
        self.fh.close()
