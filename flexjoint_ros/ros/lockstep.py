"""
Start-up readiness of the lockstep graph (docs/interfaces.md, Time).

A node is ready when each of its publishers has matched the number of
subscribers the graph expects and each of its subscriptions has matched a
publisher. It then publishes its name, latched, on ``flexjoint/ready``. The
plant starts step 0 only when every node it waits for is ready and its own
publishers are matched: discovery, not a sleep. Until then a steady-clock
timeout names what is missing.
"""

from rclpy.clock import Clock, ClockType
from std_msgs.msg import String

from . import qos, topics


def parse_expected(entries) -> dict:
    """['topic=count', ...] to {topic: count}; ValueError names a malformed entry."""
    out = {}
    for entry in entries:
        name, sep, count = str(entry).rpartition('=')
        if not sep or not name or not count.isdigit():
            raise ValueError(f'expected_subscribers entry {entry!r} is not topic=count')
        out[name] = int(count)
    return out


class Readiness:
    """Watch matching of a node's endpoints; publish the ready flag once all match."""

    CHECK_PERIOD_S = 0.02

    def __init__(self, node, publishers: dict, subscriptions: dict, on_ready=None):
        """Watch ``publishers`` {topic: (pub, expected count)} and subscriptions {topic: sub}."""
        self.node = node
        self.publishers = publishers
        self.subscriptions = subscriptions
        self.on_ready = on_ready
        self.ready = False
        self.flag = node.create_publisher(String, topics.READY, qos.READY)
        self._timer = node.create_timer(self.CHECK_PERIOD_S, self.check,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))

    def missing(self) -> list:
        """List what is not matched yet, as readable strings."""
        out = []
        for topic, (pub, expected) in self.publishers.items():
            have = pub.get_subscription_count()
            if have < expected:
                out.append(f'{topic}: {have} of {expected} subscribers')
        for topic, sub in self.subscriptions.items():
            if sub.get_publisher_count() < 1:
                out.append(f'{topic}: no publisher')
        return out

    def check(self) -> None:
        if self.ready or self.missing():
            return
        self.ready = True
        self._timer.cancel()
        self.flag.publish(String(data=self.node.get_name()))
        if self.on_ready is not None:
            self.on_ready()
