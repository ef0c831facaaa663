"""
Start-up readiness of the lockstep graph (docs/interfaces.md, Time).

A node is ready when each of its publishers has matched the number of
subscribers the graph expects and each of its subscriptions has matched a
publisher. It then publishes its name, latched, on ``flexjoint/ready``. The
plant starts step 0 only when every node it waits for is ready and its own
publishers are matched: discovery, not a sleep. Until then a steady-clock
timeout names what is missing.

A subscription told its graph writer (``writers``, the recorder's) is ready only once
that writer is known and every reliable publisher known on the topic is matched: any
publisher would do for "matched a publisher", a foreign one too, and a reader that
matches the graph's writer only after the run started loses the first steps for good
(a volatile reader takes nothing sent before it matched).

Per-step messages pass a :class:`StepGate` per reader and topic: only the
stamp the reader expects next reaches the physics, an identical repeat of the
last one (a resent step) is answered from cache, and anything else is dropped
under one of a fixed set of categories (docs/interfaces.md, Bad input). The last
stamp again with other content (``conflicting_repeat``) is a second publisher of
a step: the reader fails the run (:func:`conflict_reason`).
"""

from rclpy.clock import Clock, ClockType
from rclpy.qos import ReliabilityPolicy
from std_msgs.msg import String

from . import qos, topics

# Drop categories: the keys of /diagnostics and of a bag's run summary. Fixed, so that a
# flood of bad messages cannot grow either (the detail goes into the warning only).
MALFORMED = 'malformed'                    # undecodable, wrong lengths/names/frame, non-finite
OFF_PERIOD = 'off_period'                  # stamp not a multiple of the control period
PAST = 'past'                              # before the expected stamp, not the last one
FUTURE = 'future'                          # after the expected stamp
CONFLICTING_REPEAT = 'conflicting_repeat'  # the last stamp again, with other content: fails
NOT_RUNNING = 'not_running'                # the reader expects nothing (before start, after end)
FOREIGN = 'foreign'                        # not this run's: run_info, or an unsigned run_state
#                                            or parameter_changes (ros/run_key.py)
CATEGORIES = (MALFORMED, OFF_PERIOD, PAST, FUTURE, CONFLICTING_REPEAT, NOT_RUNNING, FOREIGN)

NEXT = 'next'        # the expected stamp: use it
REPEAT = 'repeat'    # the last stamp with the same bytes: a resent step, answer from cache


class StepGate:
    """
    The lockstep rule of one reader on one per-step topic (issue: lockstep integrity).

    The stamps a topic carries are known in advance: ``first_ns``, then one
    every ``period_ns``. :meth:`classify` says what a message stamped
    ``stamp_ns`` with CDR bytes ``data`` is: :data:`NEXT` (the one expected,
    and :meth:`classify` takes it: the gate then expects the one after),
    :data:`REPEAT` (the last accepted stamp with identical bytes: the graph
    resends a step byte for byte), or a drop category. A message that is not
    the next step can therefore neither advance an integrator nor block the
    steps after it: the gate keeps waiting for the real next stamp.
    """

    def __init__(self, period_ns: int, first_ns: int = 0, running: bool = True):
        self.period_ns = int(period_ns)
        self.next_ns = int(first_ns) if running else None
        self.last_ns = None
        self._last_data = None

    @property
    def running(self) -> bool:
        return self.next_ns is not None

    def start(self, first_ns: int = 0) -> None:
        """Expect ``first_ns`` next (a reader that waited for the run to start)."""
        self.next_ns = int(first_ns)

    def stop(self) -> None:
        """Expect nothing more; identical repeats of the last stamp stay repeats."""
        self.next_ns = None

    def classify(self, stamp_ns: int, data) -> str:
        """Return NEXT (and take the message), REPEAT, or the drop category of a message."""
        if stamp_ns == self.next_ns:
            self.last_ns = stamp_ns
            self._last_data = bytes(data)
            self.next_ns = stamp_ns + self.period_ns
            return NEXT
        if stamp_ns == self.last_ns:
            return REPEAT if data == self._last_data else CONFLICTING_REPEAT
        if self.next_ns is None:
            return NOT_RUNNING
        return PAST if stamp_ns < self.next_ns else FUTURE


def conflict_reason(reader: str, topic: str, stamp_ns: int, period_ns: int) -> str:
    """
    Return the one line of a run failed on a ``conflicting_repeat``: reader, topic, step.

    Two different messages with the stamp a reader takes are two writers of one
    step: one of them is not the graph's, and whichever came first may have been
    used. The graph never sends that (a resent step is byte for byte
    the first), so the run is failed, not counted on.
    """
    return (f'{reader}: two different messages on {topic} for step {stamp_ns // period_ns} '
            f'(stamp {stamp_ns} ns): a second publisher on a lockstep topic (conflicting_repeat)')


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
    """
    Watch matching of a node's endpoints; publish the ready flag once all match.

    A node still waiting after ``SAY_AFTER_S`` says once what it waits for: a node
    started by hand would otherwise wait in silence.
    """

    CHECK_PERIOD_S = 0.02
    SAY_AFTER_S = 3.0

    def __init__(self, node, publishers: dict, subscriptions: dict, on_ready=None,
                 writers: dict = None):
        """
        Watch ``publishers`` {topic: (pub, expected count)} and subscriptions {topic: sub}.

        ``writers`` {topic: node's full name}: the graph's writer each of those
        subscriptions must have matched (see the module's docstring).
        """
        self.node = node
        self.publishers = publishers
        self.subscriptions = subscriptions
        self.writers = dict(writers or {})
        self.on_ready = on_ready
        self.ready = False
        self.flag = node.create_publisher(String, topics.READY, qos.READY)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._created_ns = self._steady.now().nanoseconds
        self._said = False
        self._timer = node.create_timer(self.CHECK_PERIOD_S, self.check, clock=self._steady)

    def missing(self) -> list:
        """List what is not matched yet, as readable strings."""
        out = []
        for topic, (pub, expected) in self.publishers.items():
            have = pub.get_subscription_count()
            if have < expected:
                out.append(f'{topic}: {have} of {expected} subscribers')
        for topic, sub in self.subscriptions.items():
            have = sub.get_publisher_count()
            writer = self.writers.get(topic)
            if writer is None:
                if have < 1:
                    out.append(f'{topic}: no publisher')
                continue
            known = self.node.get_publishers_info_by_topic(topic)
            # a node's full name is its name resolved in its namespace, as a topic's
            if writer not in {topics.resolve(i.node_namespace, i.node_name) for i in known}:
                out.append(f'{topic}: no publisher from {writer}')
                continue
            # a best-effort writer never matches these reliable readers: it is not waited for
            reliable = sum(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE
                           for i in known)
            if have < reliable:
                out.append(f'{topic}: {have} of {reliable} known publishers matched')
        return out

    def check(self) -> None:
        if self.ready:
            return
        missing = self.missing()
        if missing:
            if not self._said and (self._steady.now().nanoseconds - self._created_ns
                                   > self.SAY_AFTER_S * 1e9):
                self._said = True
                self.node.get_logger().info('waiting before ready: ' + '; '.join(missing))
            return
        self.ready = True
        self._timer.cancel()
        self.flag.publish(String(data=self.node.get_name()))
        if self.on_ready is not None:
            self.on_ready()
