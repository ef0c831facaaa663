"""
Common part of the graph's nodes: shared parameters, drop counting, readiness, exit code.

No physics here or in any node: a node converts messages, calls the core and
publishes (STYLE.md).
"""

from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node

from ..core.robot import RobotParams
from ..core.timebase import ns_to_s, period_ns
from ..ros import lockstep, qos, topics
from ..ros.convert import MessageError
from ..ros.diagnostics import DropCounter
from ..ros.parameters import build, declare, declare_dataclass, ParameterError
from ..ros.wire import JointStateCodec, WrenchCodec


class GraphNode(Node):
    """
    A node of the lockstep graph.

    Subclasses set ``NODE_NAME`` and ``EXPECTED_SUBSCRIBERS`` (the subscribers
    each of their publishers has in the standard graph: the runner overrides
    them, e.g. for external cell controllers).
    """

    NODE_NAME = ''
    EXPECTED_SUBSCRIBERS = {}

    def __init__(self, **kwargs):
        super().__init__(self.NODE_NAME, **kwargs)
        self.exit_code = None
        self.drops = DropCounter(self)
        names = declare(self, 'joint_names', ['joint1', 'joint2'],
                        'joint order of every JointState', read_only=True)
        if len(names) != 2 or len(set(names)) != 2:
            raise ParameterError(f"parameter 'joint_names': need 2 distinct names, got {names}")
        self.joint_names = tuple(names)
        # per-step messages travel as CDR bytes (ros/wire.py says why)
        self.joint_codec = JointStateCodec(self.joint_names)
        self.wrench_codec = WrenchCodec(topics.TOOL_FRAME)
        period_s = declare(self, 'control_period_s', 1e-4,
                           'control period, s: every stamp is a multiple of it', read_only=True)
        try:
            self.dt_ns = period_ns(period_s)
        except ValueError as error:
            raise ParameterError(f"parameter 'control_period_s': {error}") from None
        self.dt_s = ns_to_s(self.dt_ns)
        entries = declare(self, 'expected_subscribers',
                          [f'{k}={v}' for k, v in self.EXPECTED_SUBSCRIBERS.items()],
                          'topic=count: subscribers each publisher waits for before ready',
                          read_only=True)
        try:
            self.expected = lockstep.parse_expected(entries)
        except ValueError as error:
            raise ParameterError(f"parameter 'expected_subscribers': {error}") from None

    def step_publisher(self, msg_type, topic: str):
        """Create a per-step publisher that :meth:`republish` can replace."""
        if not hasattr(self, '_step_pubs'):
            self._step_pubs = {}
            self._pending = {}
            self._retired = []
            self._pending_timer = self.create_timer(
                0.01, self._flush_pending, clock=Clock(clock_type=ClockType.STEADY_TIME))
        pub = self.create_publisher(msg_type, topic, qos.DEEP)
        self._step_pubs[topic] = (msg_type, pub)
        return pub

    def step_subscription(self, msg_type, topic: str, callback, qos_profile):
        """Subscribe to a per-step topic; ``callback`` gets the message's CDR bytes."""
        return self.create_subscription(msg_type, topic, callback, qos_profile, raw=True)

    def joint_state_bytes(self, stamp_ns: int, position, velocity, effort) -> bytes:
        """Return a JointState of the node's joints as CDR bytes, ready to publish."""
        return self.joint_codec.encode(stamp_ns, position, velocity, effort)

    def wrench_bytes(self, stamp_ns: int, force_xy) -> bytes:
        """Return an in-plane force in the tool frame as WrenchStamped CDR bytes."""
        return self.wrench_codec.encode(stamp_ns, force_xy)

    def publisher_of(self, topic: str):
        return self._step_pubs[topic][1]

    def republish(self, topic: str, msg) -> None:
        """
        Publish ``msg`` again on ``topic`` through a new publisher (a resent step).

        A resent step means an answer did not arrive: a reliable link of this
        writer may be stuck (seen under load: a reader waiting for ever on a
        sample that is never repaired). A new writer starts every link afresh;
        the message goes out once the new writer has matched the subscribers
        the graph expects (or after 5 s).
        """
        msg_type, old = self._step_pubs[topic]
        # the old writer stays until its readers have acknowledged what it sent: a slow
        # reader (the recorder) may still be repairing samples only it holds
        self._retired.append(old)
        pub = self.create_publisher(msg_type, topic, qos.DEEP)
        self._step_pubs[topic] = (msg_type, pub)
        self._pending[topic] = (msg, 0)
        self.republished = getattr(self, 'republished', 0) + 1
        self._flush_pending()

    def step_publishers(self) -> list:
        """Every per-step writer of this node: the current ones and retired ones alive."""
        if not hasattr(self, '_step_pubs'):
            return []
        return [pub for _, pub in self._step_pubs.values()] + list(self._retired)

    def _flush_pending(self) -> None:
        for pub in [p for p in self._retired if p.wait_for_all_acked(Duration(seconds=0))]:
            self._retired.remove(pub)
            self.destroy_publisher(pub)
        for topic, (msg, ticks) in list(self._pending.items()):
            pub = self._step_pubs[topic][1]
            if pub.get_subscription_count() >= max(1, self.expected_count(topic)) \
                    or ticks >= 500:
                pub.publish(msg)
                del self._pending[topic]
            else:
                self._pending[topic] = (msg, ticks + 1)

    def declare_robot(self, read_only: bool = True) -> RobotParams:
        """Declare ``robot.*`` (Table 1) and return it validated."""
        values = declare_dataclass(self, 'robot', RobotParams(), read_only=read_only)
        return build('robot', RobotParams, values)

    def expected_count(self, topic: str) -> int:
        return self.expected.get(topic, 0)

    def start_readiness(self, publishers: dict, subscriptions: dict, on_ready=None):
        """Publish the ready flag once ``publishers`` ({topic: pub}) and subs are matched."""
        pubs = {t: (p, self.expected_count(t)) for t, p in publishers.items()}
        self.readiness = lockstep.Readiness(self, pubs, subscriptions, on_ready)
        return self.readiness

    def read_step_joint_state(self, data: bytes, topic: str):
        """Read a per-step JointState; None (dropped and counted) if it must not be used."""
        return self._read_step(self.joint_codec, data, topic)

    def read_step_wrench(self, data: bytes, topic: str):
        """Read a per-step WrenchStamped: (stamp_ns, force); None if dropped and counted."""
        return self._read_step(self.wrench_codec, data, topic)

    def _read_step(self, codec, data: bytes, topic: str):
        try:
            read = codec.decode(data)
            if read[0] % self.dt_ns:
                raise MessageError(f'stamp {read[0]} ns is not a multiple of the period')
        except MessageError as error:
            self.drops.drop(topic, error.reason)
            return None
        return read

    def finish(self, code: int) -> None:
        """End the node's spin with ``code`` (the runner reads the process status)."""
        if self.exit_code is None:
            self.exit_code = code
