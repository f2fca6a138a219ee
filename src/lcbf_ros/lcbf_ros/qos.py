"""QoS profiles shared by the nodes."""
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

# Latched data (the map, the collision flag): late subscribers still get the last message.
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
# Streams (state, commands): the newest message matters.
STREAM = QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
# /clock: as the ROS 2 time source subscribes to it (best effort, newest only).
CLOCK = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE)
