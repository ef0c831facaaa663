"""Counting of dropped and repeated messages, a throttled warning, and /diagnostics."""

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType

from . import qos, topics

PUBLISH_PERIOD_S = 1.0
# At most one /diagnostics message a node publishes on a drop within this time (the 1 Hz
# timer reports the rest): a flood of bad input must not become a flood of reports.
DROP_REPORT_PERIOD_S = 0.2


class DropCounter:
    """
    Drop, count and report bad messages of one node.

    ``drop(topic, category, detail)`` never raises: it counts under the fixed
    key (topic, category) (``ros.lockstep.CATEGORIES``), warns with the
    detail (throttled to one line a second per node) and publishes the counts
    on /diagnostics soon (throttled) and every second on the steady clock.
    The report's size is bounded by the node's topics times the categories,
    whatever arrives; the last detail travels in the status message.
    ``repeat(topic)`` counts an identical repeat of the last step (a resent
    step, answered from cache), which is not a drop. ``recorded`` (the
    recorder's), a callable returning {topic: count}, adds those counts as
    ``recorded[<topic>]``. ``extra`` (the gateway's), a callable returning {key: value},
    adds its own keys.
    """

    def __init__(self, node, recorded=None):
        self.node = node
        self.recorded = recorded
        self.extra = None
        self.counts = {}
        self.repeats = {}
        self.last_detail = ''
        self.publisher = node.create_publisher(DiagnosticArray, topics.DIAGNOSTICS,
                                               qos.DIAGNOSTICS)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._last_publish_ns = 0
        node.create_timer(PUBLISH_PERIOD_S, self.publish, clock=self._steady)

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    def drop(self, topic: str, category: str, detail: str = '') -> None:
        key = (topic, category)
        self.counts[key] = self.counts.get(key, 0) + 1
        self.last_detail = f'{topic} {category}' + (f': {detail}' if detail else '')
        self.node.get_logger().warning(
            f'dropped a message on {self.last_detail} ({self.total} dropped so far)',
            throttle_duration_sec=1.0)
        now = self._steady.now().nanoseconds
        if now - self._last_publish_ns > DROP_REPORT_PERIOD_S * 1e9:
            self.publish()

    def repeat(self, topic: str) -> None:
        self.repeats[topic] = self.repeats.get(topic, 0) + 1

    def by_topic(self) -> dict:
        """Return the drops as {topic: {category: count}} (the bag's run summary layout)."""
        out = {}
        for (topic, category), n in sorted(self.counts.items()):
            out.setdefault(topic, {})[category] = n
        return out

    def publish(self) -> None:
        self._last_publish_ns = self._steady.now().nanoseconds
        status = DiagnosticStatus()
        # the full name: /diagnostics is global, and robots in other namespaces share it
        status.name = 'flexjoint_ros' + self.node.get_fully_qualified_name()
        status.hardware_id = self.node.get_fully_qualified_name()
        status.level = DiagnosticStatus.WARN if self.counts else DiagnosticStatus.OK
        status.message = (f'{self.total} messages dropped; last: {self.last_detail}'
                          if self.counts else 'ok')
        status.values = [KeyValue(key='dropped_total', value=str(self.total))] + [
            KeyValue(key=f'dropped[{topic}] {category}', value=str(n))
            for (topic, category), n in sorted(self.counts.items())] + [
            KeyValue(key=f'repeated[{topic}]', value=str(n))
            for topic, n in sorted(self.repeats.items())]
        if self.recorded is not None:
            status.values += [KeyValue(key=f'recorded[{topic}]', value=str(n))
                              for topic, n in sorted(self.recorded().items())]
        if self.extra is not None:
            status.values += [KeyValue(key=key, value=str(v))
                              for key, v in sorted(self.extra().items())]
        msg = DiagnosticArray()
        msg.header.stamp = self.node.get_clock().now().to_msg()
        msg.status = [status]
        try:
            self.publisher.publish(msg)
        except Exception:  # noqa: BLE001 - decided by the context below
            # the 1 Hz timer may fire while the context shuts down: that is not a fault
            if self.node.context.ok():
                raise
