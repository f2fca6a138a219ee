"""QoS of each stream, chosen for a ground station and a vehicle on a lossy Wi-Fi link.

- LATCHED (the map, the collision flag, the route): reliable and transient local, depth 1: it must
  arrive, and a node that starts or restarts late must still get the last one.
- STREAM, for the publishers of state and commands: reliable, depth 1, so a subscriber that asks for
  reliability (a robot base on cmd_vel, `ros2 topic echo`) gets it, and only the newest is kept for it.
- NEWEST, for our own subscriptions to state and commands: best effort, depth 1.  Only the newest
  matters: a lost odom or nominal is replaced 10 ms later, while retransmitting it over a lossy link
  would hold the fresh one up behind it.  (A best-effort reader takes a reliable writer's messages.)
- SENSOR, for our subscription to point clouds: best effort, depth 5, as ROS's sensor-data profile: a
  lost scan is no loss when the next comes 0.1 s later, and a few may queue while one is voxelised.
- BODIES, for our subscription to the robots' bodies (docs/swarm.md): best effort, depth 16.  One topic
  carries every robot's stream; with no key it is one history, and a depth of 1 would let one robot's body
  push another's out before it is read.
- GOAL: reliable, depth 1: a goal is sent once.
- CLOCK: as rclpy's time source subscribes to /clock.
"""
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
STREAM = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
NEWEST = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE)
SENSOR = QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE)
BODIES = QoSProfile(depth=16, reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE)
GOAL = STREAM
CLOCK = NEWEST
