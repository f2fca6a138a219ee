"""A MultiThreadedExecutor for running several of our nodes in one process.

rclpy 7.1 (Jazzy) re-yields a task that is still queued in the executor's thread pool and submits
it again, so the spinning thread busy-loops holding the GIL and callbacks starve: four of our
nodes in one process ran /odom at 10 Hz instead of 100 (ros2/rclpy#1452, fixed upstream by
ros2/rclpy#1547, not in the Jazzy wheels used here).  This subclass skips a task it has already
submitted and yields the GIL instead.
"""
import time

from rclpy.executors import (
    ConditionReachedException,
    ExternalShutdownException,
    MultiThreadedExecutor,
    ShutdownException,
    TimeoutException,
)


class QueuedTaskSafeExecutor(MultiThreadedExecutor):
    def _spin_once_impl(self, timeout_sec=None, wait_condition=lambda: False):
        try:
            handler, _, _ = self.wait_for_ready_callbacks(timeout_sec, None, wait_condition)
        except (ExternalShutdownException, ShutdownException, TimeoutException, ConditionReachedException):
            return
        if any(f is handler for f in self._futures):
            time.sleep(0.0005)            # still queued in the pool: let a worker take it
            return
        self._executor.submit(handler)
        self._futures.append(handler)
        for future in self._futures[:]:
            if future.done():
                self._futures.remove(future)
                future.result()           # raise any exception of the callback
