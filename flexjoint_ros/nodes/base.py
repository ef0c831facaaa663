"""
Common part of the graph's nodes: shared parameters, drop counting, readiness, exit code.

No physics here or in any node: a node converts messages, calls the core and
publishes (STYLE.md).
"""

from rclpy.duration import Duration
from rclpy.node import Node
from std_msgs.msg import String
import yaml

from ..codec import MessageError
from ..core.robot import RobotParams
from ..core.timebase import ns_to_s, period_ns
from ..ros import lockstep, qos, run_key, topics
from ..ros.diagnostics import DropCounter
from ..ros.lockstep import StepGate
from ..ros.parameters import (
    build,
    declare,
    declare_dataclass,
    declare_scenario_field,
    declare_setting,
    ParameterError,
)
from ..ros.wire import JointStateCodec, WrenchCodec

# the longest wait for a failed run_state's acknowledgement before the node exits
STATE_ACK_TIMEOUT_S = 5.0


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
        try:
            self.run_key = run_key.key_from_environment()
        except ValueError as error:
            raise ParameterError(str(error)) from None
        self.drops = DropCounter(self)
        # every node can end the run on run_state (a forged step, a diverged estimate)
        self.state_pub = self.create_publisher(String, topics.RUN_STATE, qos.LATCHED)
        self.joint_names = declare_setting(self, 'joint_names')
        # per-step messages travel as CDR bytes (ros/wire.py says why)
        self.joint_codec = JointStateCodec(self.joint_names)
        self.wrench_codec = WrenchCodec(topics.TOOL_FRAME)
        period_s = declare_scenario_field(self, 'control_period_s', 'control_period_s')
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
        """
        Create the per-step publisher of ``topic``.

        A resent step goes out through this same writer: one writer per topic
        keeps every reader's samples in stamp order (a reliable reader delivers
        a writer's samples in order), which the readers' gates rely on.
        """
        return self.create_publisher(msg_type, topic, qos.DEEP)

    def step_subscription(self, msg_type, topic: str, callback, qos_profile):
        """Subscribe to a per-step topic; ``callback`` gets the message's CDR bytes."""
        return self.create_subscription(msg_type, topic, callback, qos_profile, raw=True)

    def step_gate(self, topic: str, running: bool = True) -> StepGate:
        """Create the gate of a per-step input topic: stamps 0, dt, 2 dt, ... in order."""
        if not hasattr(self, 'gates'):
            self.gates = {}
        self.gates[topic] = StepGate(self.dt_ns, 0, running)
        return self.gates[topic]

    def joint_state_bytes(self, stamp_ns: int, position, velocity, effort) -> bytes:
        """Return a JointState of the node's joints as CDR bytes, ready to publish."""
        return self.joint_codec.encode(stamp_ns, position, velocity, effort)

    def wrench_bytes(self, stamp_ns: int, force_xy) -> bytes:
        """Return an in-plane force in the tool frame as WrenchStamped CDR bytes."""
        return self.wrench_codec.encode(stamp_ns, force_xy)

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
        """Read a per-step JointState through its gate: see :meth:`_read_step`."""
        return self._read_step(self.joint_codec, data, topic)

    def read_step_wrench(self, data: bytes, topic: str):
        """Read a per-step WrenchStamped through its gate: see :meth:`_read_step`."""
        return self._read_step(self.wrench_codec, data, topic)

    def _read_step(self, codec, data: bytes, topic: str):
        """
        Return ``(fresh, decoded)`` for a message the node must handle, else None.

        ``fresh`` is True for the step the topic's gate expects next (use it),
        False for an identical repeat of the last step (answer it from cache).
        Anything else is dropped, counted by category and warned about.
        """
        try:
            read = codec.decode(data)
        except MessageError as error:
            self.drops.drop(topic, lockstep.MALFORMED, error.reason)
            return None
        gate = self.gates[topic]
        if read[0] % self.dt_ns:
            self.drops.drop(topic, lockstep.OFF_PERIOD,
                            f'stamp {read[0]} ns is not a multiple of {self.dt_ns} ns')
            return None
        verdict = gate.classify(read[0], data)
        if verdict == lockstep.NEXT:
            return True, read
        if verdict == lockstep.REPEAT:
            self.drops.repeat(topic)
            return False, read
        expected = 'nothing' if gate.next_ns is None else f'{gate.next_ns} ns'
        self.drops.drop(topic, verdict, f'stamp {read[0]} ns, expected {expected}')
        if verdict == lockstep.CONFLICTING_REPEAT:
            self.fail_run(lockstep.conflict_reason(self.get_name(), topic, read[0],
                                                   self.dt_ns))
        return None

    def publish_state(self, body: dict) -> None:
        """Publish ``body`` on run_state, signed with the run key (ros/run_key.py)."""
        self.state_pub.publish(String(data=run_key.sign(yaml.safe_dump(body), self.run_key)))

    def fail_run(self, reason: str) -> None:
        """
        End the run as failed: ``reason`` on run_state, then exit 1.

        The runner names the cause from this message: every reader holds it before
        the exit that the runner sees first (bounded: a reader gone must not hang us).
        """
        if self.exit_code is not None:
            return
        self.get_logger().error(reason)
        self.publish_state({'state': 'failed', 'reason': reason})
        self.state_pub.wait_for_all_acked(Duration(seconds=STATE_ACK_TIMEOUT_S))
        self.finish(1)

    def change_stamp_ns(self):
        """Return the stamp a runtime change applies from: the next step read (None: none)."""
        stamps = [g.next_ns for g in getattr(self, 'gates', {}).values() if g.running]
        return min(stamps) if stamps else None

    def finish(self, code: int) -> None:
        """End the node's spin with ``code`` (the runner reads the process status)."""
        if self.exit_code is None:
            self.exit_code = code
