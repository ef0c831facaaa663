"""Counting of dropped messages, a throttled warning, and /diagnostics."""

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType

from . import topics

PUBLISH_PERIOD_S = 1.0


class DropCounter:
    """
    Drop, count and report bad messages of one node.

    ``drop(topic, reason)`` never raises: it counts, warns (throttled to one
    line a second per node) and publishes the counts on /diagnostics at once
    (throttled) and every second on the steady clock.
    """

    def __init__(self, node):
        self.node = node
        self.counts = {}
        self.publisher = node.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, 10)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._last_publish_ns = 0
        node.create_timer(PUBLISH_PERIOD_S, self.publish, clock=self._steady)

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    def drop(self, topic: str, reason: str) -> None:
        key = (topic, reason)
        self.counts[key] = self.counts.get(key, 0) + 1
        self.node.get_logger().warning(
            f'dropped a message on {topic}: {reason} ({self.total} dropped so far)',
            throttle_duration_sec=1.0)
        now = self._steady.now().nanoseconds
        if now - self._last_publish_ns > 0.2e9:
            self.publish()

    def publish(self) -> None:
        self._last_publish_ns = self._steady.now().nanoseconds
        status = DiagnosticStatus()
        status.name = f'flexjoint_ros/{self.node.get_name()}'
        status.hardware_id = self.node.get_fully_qualified_name()
        status.level = DiagnosticStatus.WARN if self.counts else DiagnosticStatus.OK
        status.message = f'{self.total} messages dropped' if self.counts else 'ok'
        status.values = [KeyValue(key='dropped_total', value=str(self.total))] + [
            KeyValue(key=f'dropped[{topic}] {reason}', value=str(n))
            for (topic, reason), n in sorted(self.counts.items())]
        msg = DiagnosticArray()
        msg.header.stamp = self.node.get_clock().now().to_msg()
        msg.status = [status]
        self.publisher.publish(msg)
