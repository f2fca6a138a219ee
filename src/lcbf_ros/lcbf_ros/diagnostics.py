"""diagnostic_msgs/DiagnosticArray for /diagnostics, published when the level or message changes.

Each (level, message) is logged when it begins, and at most once a second: a status that flips
at the command rate does not flood the log."""
import re
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR


class Reporter:
    """Publishes a node's status on change, and at least every `period` seconds."""

    def __init__(self, node, period=1.0):
        self.node, self.period = node, period
        self.pub = node.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.last = None
        self.last_time = None
        self.logged = {}           # (level, message) -> when it was last logged (s)

    def report(self, level, message, values=None, now=None):
        """values: a dict, or a function returning one (called only when a message goes out)."""
        now = self.node.get_clock().now() if now is None else now
        key = (level, message)
        due = self.last_time is None or (now - self.last_time).nanoseconds * 1e-9 >= self.period
        if key == self.last and not due:
            return
        seconds = now.nanoseconds * 1e-9
        if key != self.last and seconds - self.logged.get(key, -float('inf')) >= self.period:
            self.logged[key] = seconds
            # one call site per severity: rclpy's logger requires it
            if level == ERROR:
                self.node.get_logger().error(message)
            elif level == WARN:
                self.node.get_logger().warning(message)
            else:
                self.node.get_logger().info(message)
        self.last, self.last_time = key, now
        # In a namespace, the full name: /diagnostics is shared, and a fleet has a tello_bridge per drone.
        name = self.node.get_name() if self.node.get_namespace() == '/' else self.node.get_fully_qualified_name()
        status = DiagnosticStatus(level=level, name=name, message=message, hardware_id=name)
        values = values() if callable(values) else values
        status.values = [KeyValue(key=k, value=str(v)) for k, v in (values or {}).items()]
        msg = DiagnosticArray()
        msg.header.stamp = now.to_msg()
        msg.status = [status]
        self.pub.publish(msg)


NUMBER = re.compile(r'[-+]?(\d+\.?\d*|\.\d+)(e[-+]?\d+)?|\bnan\b|\binf\b')


def kind_of(message):
    """The message with its numbers left out: what Throttle counts as one kind of problem."""
    return NUMBER.sub('#', message)


class Throttle:
    """Logs each kind of problem at most once a second; rclpy's own throttle is per call site, so one
    kind would hide the others.  The kind is the message with its numbers left out."""

    def __init__(self, node, period=1.0):
        self.node, self.period = node, period
        self.last = {}

    def due(self, message):
        kind = kind_of(message)
        now = time.monotonic()
        if now - self.last.get(kind, -float('inf')) < self.period:
            return False
        self.last[kind] = now
        return True

    def warning(self, message):
        if self.due(message):
            self.node.get_logger().warning(message)

    def error(self, message):
        if self.due(message):
            self.node.get_logger().error(message)
