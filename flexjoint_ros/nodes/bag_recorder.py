"""
bag_recorder: record topics, byte for byte, into an MCAP rosbag2 bag until the run ends.

Each topic of ``topics`` ('name:package/msg/Type') is subscribed with ``raw=True`` and the
serialized bytes are written unchanged (re-serializing in rclpy can append bytes that
rosbags refuses). QoS: reliable, deep KEEP_LAST (ros.qos.DEEP); transient-local for
flexjoint/run_info and flexjoint/run_state (100 deep; their writers keep 1) and
flexjoint/parameter_changes (ros.qos.PARAMETER_CHANGES, as deep as its writers keep),
so that what was published before the recorder matched is still recorded. Offered QoS
profiles of the publishers go into the bag metadata. Its /diagnostics status adds
``recorded[<topic>]``: the messages written so far, an event a test can wait on.

Log time (docs/interfaces.md): a message with a std_msgs/Header is logged at its header
stamp, a rosgraph_msgs/Clock at its value (both read from the first 8 bytes after the CDR
header, without deserializing); a message without either (std_msgs/String) at the latest
sim time seen so far (0 before any).

End of run: the plant publishes on flexjoint/run_state a YAML std_msgs/String
``{state: finished, steps: N, clock_every: M}``. The recorder then waits until every
per-step topic (all but Clock, flexjoint/*, diagnostics) holds N messages, the Clock
topic ceil(N / M) and flexjoint/run_info (when recorded) one message, or until
``drain_timeout_s`` passes on the steady clock (a warning names the short topics); it
closes the bag and exits 0. run_info counts because DDS does not order it before the
other topics (it was seen to arrive after all the data of a short run).
``state: failed`` closes the bag at once and exits 1.

Signals: SIGINT and SIGTERM close the bag (summary and metadata.yaml written) and exit 0;
a bad parameter exits 2. rclpy's own signal handlers are not installed: they would raise
inside a write, and the bag would lose its open chunk.
"""

from dataclasses import dataclass
import importlib
import math
import time

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.exceptions import InvalidParameterTypeException, ParameterException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from rclpy.serialization import deserialize_message
from std_msgs.msg import String
import yaml

from ..bag import BagError, BagWriter
from ..bag.writer import log_time_source
from ..codec import first_element_stamp_ns, MessageError, stamp_ns
from ..core.timebase import ns_to_s, period_ns
from ..ros import qos, run_key, topics
from ..ros.diagnostics import DropCounter
from ..ros.lockstep import (
    conflict_reason,
    CONFLICTING_REPEAT,
    FOREIGN,
    MALFORMED,
    NEXT,
    OFF_PERIOD,
    PAST,
    Readiness,
    REPEAT,
    StepGate,
)
from ..ros.parameter_check import arguments_of, refuse_unknown_parameters
from ..ros.parameters import declare_scenario_field, declare_setting, ParameterError
from ..ros.spin import exit_with
from ..ros.topics import JOINT_STATE_TYPE, WRENCH_TYPE
from ..ros.wire import JointStateCodec, WrenchCodec

NODE_NAME = 'bag_recorder'
CLOCK_TYPE = 'rosgraph_msgs/msg/Clock'
# custom metadata: the run description (given by the runner) and what was recorded of it
RUN_INFO_KEY = 'flexjoint_ros.run_info'
RUN_SUMMARY_KEY = 'flexjoint_ros.run_summary'
# The open chunk is written out at least this often (steady clock), so a crash while the
# plant waits loses little.
FLUSH_PERIOD_S = 1.0
# the longest wait for its failed run_state's acknowledgement before the recorder exits
STATE_ACK_TIMEOUT_S = 5.0
SPIN_TIMEOUT_S = 0.1
# run_info and run_state: reliable, and late joiners get what was published before; 100
# deep, far beyond the one message their writers keep (ros.qos.LATCHED).
LATCHED_DEEP = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL,
                          history=HistoryPolicy.KEEP_LAST)


@dataclass
class RecordedTopic:
    """One recorded topic: resolved name, type, where its log time comes from, its count."""

    name: str
    msgtype: str
    # 'header' | 'time' | 'first_header' | 'none' (see bag.writer.log_time_source)
    time_source: str
    # 'step' (one message per control step) | 'clock' | 'info' (run_info: one) | 'other'
    kind: str
    connection: object = None
    count: int = 0
    # per-step and clock topics: the lockstep rule (ros.lockstep.StepGate) and the
    # content check of the graph's readers (a codec's decode, or None: stamp only)
    gate: object = None
    decode: object = None


def parse_topic_entry(entry: str) -> tuple:
    """Split 'name:package/msg/Type' (or 'name:package/Type'); ValueError names the rule."""
    name, sep, msgtype = entry.partition(':')
    name, msgtype = name.strip(), msgtype.strip()
    if not sep or not name or not msgtype:
        raise ValueError(f"entry {entry!r} is not 'name:package/msg/Type'")
    parts = msgtype.split('/')
    if len(parts) == 2:
        parts = [parts[0], 'msg', parts[1]]
    if len(parts) != 3 or parts[1] != 'msg' or not all(parts):
        raise ValueError(f"entry {entry!r}: type must be 'package/msg/Type'")
    return name, '/'.join(parts)


def parse_custom_data(text: str) -> dict:
    """Parse a YAML mapping of str to str (scalars are converted); ValueError names the rule."""
    if not text.strip():
        return {}
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as error:
        raise ValueError(f'not YAML: {error}'.replace('\n', ' ')) from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ValueError(f'must be a YAML mapping of str to str, got {type(data).__name__}')
    custom = {}
    for key, value in data.items():
        if isinstance(value, (dict, list)) or value is None:
            raise ValueError(f'key {key!r}: value must be a string (quote YAML in YAML), '
                             f'got {type(value).__name__}')
        custom[str(key)] = value if isinstance(value, str) else str(value)
    return custom


def decode_string(data: bytes) -> str:
    """Decode a serialized std_msgs/String (rclpy); ValueError for bytes it refuses."""
    try:
        return deserialize_message(data, String).data
    except Exception as error:   # rclpy's RMWError, whatever the bytes
        raise ValueError(f'undecodable String: {error}') from None


def _message_class(msgtype: str):
    package, _, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{package}.msg'), name)


def _policy_name(value, policy_class) -> str:
    name = getattr(value, 'name', None) or policy_class(value).name
    return name.lower()


def _duration(duration) -> dict:
    ns = duration.nanoseconds
    return {'sec': ns // 1_000_000_000, 'nsec': ns % 1_000_000_000}


def qos_profile_dict(profile) -> dict:
    """Convert an rclpy QoSProfile to a rosbag2 metadata ``offered_qos_profiles`` entry."""
    return {
        'history': _policy_name(profile.history, HistoryPolicy),
        'depth': int(profile.depth),
        'reliability': _policy_name(profile.reliability, ReliabilityPolicy),
        'durability': _policy_name(profile.durability, DurabilityPolicy),
        'deadline': _duration(profile.deadline),
        'lifespan': _duration(profile.lifespan),
        'liveliness': _policy_name(profile.liveliness, LivelinessPolicy),
        'liveliness_lease_duration': _duration(profile.liveliness_lease_duration),
        'avoid_ros_namespace_conventions': bool(profile.avoid_ros_namespace_conventions),
    }


class BagRecorderNode(Node):
    """Record ``topics`` into the new bag ``bag_path``; set ``exit_code`` when done."""

    NODE_NAME = NODE_NAME
    CHECKS_OWN_PARAMETER_NAMES = True     # before the bag exists (see __init__)

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        self.exit_code = None
        self._writer = None
        bag_path = self._declare_required(
            'bag_path', Parameter.Type.STRING, 'bag directory to create; it must not exist')
        entries = self._declare_required(
            'topics', Parameter.Type.STRING_ARRAY,
            "topics to record, each 'name:package/msg/Type', e.g. "
            "'/plant/joint_states:sensor_msgs/msg/JointState'")
        custom_yaml = self._declare(
            'custom_data_yaml', '',
            "YAML mapping of str to str, written as the bag's custom metadata")
        writer_entries = self._declare(
            'writers', [f'{name}={node}' for name, node in topics.WRITERS.items()],
            "'topic=node' of the recorded per-step topics and /clock: the graph's writer "
            'each reader must have matched before ready; a topic not named takes any')
        # the node-only parameters: descriptor and check from core.node_settings
        self.drain_timeout_s = declare_setting(self, 'drain_timeout_s')
        chunk_size_bytes = declare_setting(self, 'chunk_size_bytes')
        names = declare_setting(self, 'joint_names')
        period_s = declare_scenario_field(self, 'control_period_s', 'control_period_s')
        clock_every = declare_setting(self, 'clock_every_n_steps')
        if not bag_path.strip():
            raise ParameterError("parameter 'bag_path': must name a new bag directory")
        try:
            self.dt_ns = period_ns(period_s)
        except ValueError as error:
            raise ParameterError(f"parameter 'control_period_s': {error}") from None
        self._codecs = {JOINT_STATE_TYPE: JointStateCodec(tuple(names)).decode,
                        WRENCH_TYPE: WrenchCodec(topics.TOOL_FRAME).decode,
                        CLOCK_TYPE: None}
        self._clock_every = clock_every
        self._state_topic = self.resolve_topic_name(topics.RUN_STATE)
        self._info_topic = self.resolve_topic_name(topics.RUN_INFO)
        self._changes_topic = self.resolve_topic_name(topics.PARAMETER_CHANGES)
        try:
            # run_state and parameter_changes count only signed with it (ros/run_key.py)
            self._run_key = run_key.key_from_environment()
        except ValueError as error:
            raise ParameterError(str(error)) from None
        self._changes_seen = set()
        # transient-local readers: what was published before the recorder matched is
        # recorded; parameter changes as deep as their writers keep them, so none is lost
        latched = {self._info_topic: LATCHED_DEEP, self._state_topic: LATCHED_DEEP,
                   self._changes_topic: qos.PARAMETER_CHANGES}
        self._topics = self._parse_topics(entries)
        self._writers = self._parse_writers(writer_entries)
        try:
            custom = parse_custom_data(custom_yaml)
        except ValueError as error:
            raise ParameterError(f"parameter 'custom_data_yaml': {error}") from None
        # before the bag exists: a refused name must not leave an empty bag behind
        refuse_unknown_parameters(self, arguments_of(kwargs))
        # the run description this run publishes (the runner gives both the same text)
        self._run_info = custom.get(RUN_INFO_KEY)
        self._steps = None        # from run_state finished
        self._ended = None        # how recording ended: finished | failed | signal
        self._reason = None       # why the run failed (run summary)

        try:
            self._writer = BagWriter(bag_path, custom, chunk_size_bytes=chunk_size_bytes)
        except (BagError, OSError) as error:
            raise ParameterError(f"parameter 'bag_path': {error}") from None
        self.bag_path = self._writer.path
        self._sim_time_ns = 0
        self._finish = None  # (steps, clock_every, steady deadline) once the run finished
        self._last_flush = time.monotonic()
        try:
            self.drops = DropCounter(self, recorded=self.recorded_counts)
            subscriptions = {}
            for topic in self._topics.values():
                profile = latched.get(topic.name, qos.DEEP)
                subscriptions[topic.name] = self.create_subscription(
                    _message_class(topic.msgtype), topic.name,
                    lambda data, t=topic: self._on_message(t, data), profile, raw=True)
            if self._state_topic not in self._topics:
                self.create_subscription(String, self._state_topic, self._on_state_only,
                                         LATCHED_DEEP, raw=True)
            # a forged step seen here ends the run (conflicting_repeat): said on run_state
            self._state_pub = self.create_publisher(String, self._state_topic, qos.LATCHED)
            # ready (flexjoint/ready) once every recorded topic has a publisher
            # and, by name, the graph's own writer of each: a foreign publisher on a
            # per-step topic must not make the recorder ready before it (ros/lockstep.py)
            self.readiness = Readiness(self, {}, {
                name: sub for name, sub in subscriptions.items()
                if self._topics[name].kind in ('step', 'clock')}, writers=self._writers)
            self.create_timer(SPIN_TIMEOUT_S, self.tick,
                              clock=Clock(clock_type=ClockType.STEADY_TIME))
        except BaseException:
            self.close_bag()  # the node is not returned: leave a closed, empty bag
            raise
        self.get_logger().info(
            f'recording {len(self._topics)} topics into {self.bag_path}: '
            + ', '.join(self._topics))

    # -- parameters ------------------------------------------------------------------------
    def _declare(self, name, default, description, **ranges):
        descriptor = ParameterDescriptor(description=description, read_only=True, **ranges)
        try:
            return self.declare_parameter(name, default, descriptor).value
        except (InvalidParameterTypeException, ParameterException) as error:
            raise ParameterError(f'parameter {name!r}: {error}') from None

    def _declare_required(self, name, parameter_type, description):
        descriptor = ParameterDescriptor(description=description, read_only=True)
        try:
            value = self.declare_parameter(name, parameter_type, descriptor).value
        except (InvalidParameterTypeException, ParameterException) as error:
            raise ParameterError(f'parameter {name!r}: {error}') from None
        if value is None:
            raise ParameterError(f'parameter {name!r} is required: {description}')
        return value

    def _parse_topics(self, entries) -> dict:
        if not entries:
            raise ParameterError("parameter 'topics': name at least one topic to record")
        result = {}
        for entry in entries:
            try:
                name, msgtype = parse_topic_entry(entry)
                name = self.resolve_topic_name(name)
                source = log_time_source(msgtype)
                _message_class(msgtype)
            except (ValueError, ImportError, AttributeError, RuntimeError) as error:
                # RuntimeError: rclpy's RCLError for a name that does not resolve.
                raise ParameterError(f"parameter 'topics': {entry!r}: {error}") from None
            if name in result:
                raise ParameterError(f"parameter 'topics': {name} is listed twice")
            topic = RecordedTopic(name, msgtype, source, self._kind(name, msgtype))
            if topic.kind == 'step':
                topic.gate = StepGate(self.dt_ns)
            elif topic.kind == 'clock':
                topic.gate = StepGate(self.dt_ns * self._clock_every)
            topic.decode = self._codecs.get(msgtype)
            result[name] = topic
        return result

    def _parse_writers(self, entries) -> dict:
        """['topic=node', ...] to {absolute topic: node's full name}, recorded topics only."""
        result = {}
        for entry in entries:
            name, sep, node = str(entry).partition('=')
            try:
                if not sep or not name or not node:
                    raise ValueError('is not topic=node')
                name = self.resolve_topic_name(name)
                if '/' in node and not node.startswith('/'):
                    raise ValueError(f'{node!r} is not a node name')
                # a full name, or a name in this recorder's namespace (the graph's)
                full_name = topics.namespace(topics.resolve(self.get_namespace(), node))
                if full_name == topics.ROOT:
                    raise ValueError(f'{node!r} is not a node name')
            except (ValueError, RuntimeError) as error:
                raise ParameterError(f"parameter 'writers': {entry!r}: {error}") from None
            if name not in self._topics:
                continue    # a writer of a topic this recorder does not record
            if self._topics[name].kind not in ('step', 'clock'):
                raise ParameterError(f"parameter 'writers': {entry!r}: {name} is not a "
                                     'per-step topic or /clock')
            result[name] = full_name
        return result

    def _kind(self, name: str, msgtype: str) -> str:
        if msgtype == CLOCK_TYPE:
            return 'clock'
        if name == self._info_topic:
            return 'info'
        if ('/flexjoint/' in name or '/visualization/' in name
                or msgtype not in (JOINT_STATE_TYPE, WRENCH_TYPE)):
            # not a per-step message of the graph (the visualizer's come at its frame
            # rate): recorded as it comes
            return 'other'
        return 'step'

    # -- recording -------------------------------------------------------------------------
    def _on_message(self, topic: RecordedTopic, data: bytes) -> None:
        # Never raises: a raising callback would end the spin and lose the open chunk.
        try:
            if self._writer is None:
                return
            if topic.time_source == 'first_header':
                log_time_ns = first_element_stamp_ns(data)
                if log_time_ns is None:
                    log_time_ns = self._sim_time_ns
            elif topic.time_source == 'none':
                log_time_ns = self._sim_time_ns
            else:
                log_time_ns = stamp_ns(data)
                if log_time_ns < 0:
                    # as the lockstep readers count it: before every expected stamp
                    self.drops.drop(topic.name, PAST, f'negative stamp {log_time_ns} ns')
                    return
            if not self._admit(topic, data, log_time_ns):
                return
            if topic.time_source != 'none':
                self._sim_time_ns = max(self._sim_time_ns, log_time_ns)
            if topic.connection is None:
                topic.connection = self._writer.add_topic(
                    topic.name, topic.msgtype, self._offered_qos(topic.name))
            self._writer.write_raw(topic.connection, log_time_ns, data)
            topic.count += 1
        except (ValueError, TypeError, BagError, OSError) as error:
            self.drops.drop(topic.name, MALFORMED, str(error))
            return
        if topic.name == self._state_topic:
            self._on_run_state(data)
        elif self._finish is not None:
            self._check_drained()

    def _admit(self, topic: RecordedTopic, data: bytes, log_time_ns: int) -> bool:
        """
        Tell whether a message is one of the graph's samples to record.

        The checks of the graph's own readers: per-step and clock topics take
        each stamp once, in order, from 0, with the content the nodes accept
        (joint names, lengths, finite values, frame); the run description
        only if it is this run's. A repeat of the last step (a resent step) is
        counted, not written; anything else is dropped and counted by category,
        so foreign traffic can neither enter the bag nor push a real sample out.
        """
        if topic.name in (self._state_topic, self._changes_topic):
            return self._admit_signed(topic, data)
        if topic.kind == 'info' and self._run_info is not None:
            if decode_string(data) != self._run_info:
                self.drops.drop(topic.name, FOREIGN, 'not the run_info of this run')
                return False
            if topic.count:
                self.drops.repeat(topic.name)
                return False
            return True
        if topic.gate is None:
            return True
        if topic.decode is not None:
            try:
                topic.decode(data)
            except MessageError as error:
                self.drops.drop(topic.name, MALFORMED, error.reason)
                return False
        if log_time_ns % self.dt_ns:
            self.drops.drop(topic.name, OFF_PERIOD,
                            f'stamp {log_time_ns} ns is not a multiple of {self.dt_ns} ns')
            return False
        verdict = topic.gate.classify(log_time_ns, data)
        if verdict == NEXT:
            return True
        if verdict == REPEAT:
            self.drops.repeat(topic.name)
        else:
            self.drops.drop(topic.name, verdict,
                            f'stamp {log_time_ns} ns, expected {topic.gate.next_ns} ns')
            if verdict == CONFLICTING_REPEAT:
                self._fail(conflict_reason(NODE_NAME, topic.name, log_time_ns,
                                           topic.gate.period_ns))
        return False

    def _admit_signed(self, topic: RecordedTopic, data: bytes) -> bool:
        """
        Admit a run_state or parameter_changes message only from the run's own writers.

        Signed with the run key (ros/run_key.py), else ``foreign``. A byte-identical
        parameter change again (a replay of a genuine one) is a repeat, recorded once.
        """
        if not run_key.is_signed(decode_string(data), self._run_key):
            self.drops.drop(topic.name, FOREIGN, 'not signed with the key of this run')
            return False
        if topic.name == self._changes_topic:
            if data in self._changes_seen:
                self.drops.repeat(topic.name)
                return False
            self._changes_seen.add(bytes(data))
        return True

    def _fail(self, reason: str) -> None:
        """End the run as failed: ``reason`` on run_state and in the summary, exit 1."""
        if self.exit_code is not None:
            return
        self.get_logger().error(f'run failed ({reason}): closing the bag')
        self._ended, self._reason = 'failed', reason
        self._state_pub.publish(String(data=run_key.sign(
            yaml.safe_dump({'state': 'failed', 'reason': reason}), self._run_key)))
        self.close_bag()
        self.exit_code = 1
        # the runner names the cause from this message (bounded: a reader gone)
        self._state_pub.wait_for_all_acked(Duration(seconds=STATE_ACK_TIMEOUT_S))

    def _on_state_only(self, data: bytes) -> None:
        try:
            signed = run_key.is_signed(decode_string(data), self._run_key)
        except ValueError as error:
            self.drops.drop(self._state_topic, MALFORMED, f'bad run_state: {error}')
            return
        if not signed:
            self.drops.drop(self._state_topic, FOREIGN, 'not signed with the key of this run')
            return
        self._on_run_state(data)

    def _on_run_state(self, data: bytes) -> None:
        try:
            body = yaml.safe_load(decode_string(data))
            state = body.get('state') if isinstance(body, dict) else None
            if state == 'finished':
                steps, clock_every = int(body['steps']), int(body.get('clock_every', 1))
                if steps < 0 or clock_every < 1:
                    raise ValueError(f'steps {steps} and clock_every {clock_every} out of range')
        except (ValueError, TypeError, KeyError, yaml.YAMLError) as error:
            # a fixed category: the error text is only the (throttled) warning's detail
            self.drops.drop(self._state_topic, MALFORMED, f'bad run_state: {error}')
            return
        if state == 'failed' and self.exit_code is None:
            reason = body.get('reason', '')
            self.get_logger().error(f'run failed ({reason}): closing the bag')
            self._ended, self._reason = 'failed', str(reason)
            self.close_bag()
            self.exit_code = 1
        elif state == 'finished' and self._finish is None and self.exit_code is None:
            if clock_every != self._clock_every:
                self.get_logger().warning(
                    f'the plant publishes /clock every {clock_every} steps, this recorder '
                    f'expects {self._clock_every} (clock_every_n_steps): /clock will be short')
            self._steps = steps
            self._finish = (steps, clock_every, time.monotonic() + self.drain_timeout_s)
            self.get_logger().info(f'run finished after {steps} steps: draining')
            self._check_drained()

    def recorded_counts(self) -> dict:
        """Return the messages written so far per topic ({name: count}, every topic)."""
        return {t.name: t.count for t in self._topics.values()}

    def _offered_qos(self, name: str) -> list:
        try:
            return [qos_profile_dict(info.qos_profile)
                    for info in self.get_publishers_info_by_topic(name)]
        except (ValueError, TypeError, AttributeError, RuntimeError):
            return []

    def short_topics(self) -> dict:
        """Topics still short of their end-of-run count: {name: (count, expected)}."""
        if self._finish is None:
            return {}
        steps, clock_every, _ = self._finish
        expected = {'step': steps, 'clock': math.ceil(steps / clock_every), 'info': 1}
        return {t.name: (t.count, expected[t.kind]) for t in self._topics.values()
                if t.kind in expected and t.count < expected[t.kind]}

    def _check_drained(self) -> None:
        if self._finish is None or self.exit_code is not None:
            return
        short = self.short_topics()
        if short and time.monotonic() < self._finish[2]:
            return
        self._ended = 'finished'
        if short:
            # a bag without every sample is a failed run: say which and where it breaks
            self.get_logger().error(
                f'bag incomplete after the drain timeout ({self.drain_timeout_s:g} s): '
                + self.describe_missing(short))
        self.close_bag()
        self.exit_code = 1 if short else 0

    def describe_missing(self, short: dict) -> str:
        """One line: each short topic, how many samples it has, the stamps it lacks."""
        parts = []
        for name, (got, want) in short.items():
            topic = self._topics[name]
            step_ns = topic.gate.period_ns if topic.gate is not None else 0
            gap = (f' (missing stamps {ns_to_s(got * step_ns):.4f} s to '
                   f'{ns_to_s((want - 1) * step_ns):.4f} s)' if step_ns else '')
            parts.append(f'{name} {got} of {want}{gap}')
        return '; '.join(parts)

    def run_summary(self) -> dict:
        """Return what the bag holds against what the run published (custom data, at close)."""
        short = self.short_topics()
        summary = {
            'ended': self._ended or 'interrupted',
            'steps': self._steps,
            'complete': self._ended == 'finished' and not short,
            'missing': {name: {'recorded': got, 'expected': want}
                        for name, (got, want) in short.items()},
            'dropped': self.drops.by_topic(),
            'duplicates': dict(sorted(self.drops.repeats.items())),
        }
        if self._reason is not None:
            summary['reason'] = self._reason   # a failed run only: its one line
        return summary

    def tick(self) -> None:
        """Between spins: end a drain that timed out; write out an old open chunk."""
        self._check_drained()
        now = time.monotonic()
        if self._writer is not None and now - self._last_flush >= FLUSH_PERIOD_S:
            self._last_flush = now
            try:
                self._writer.flush()
            except (BagError, OSError) as error:
                self.get_logger().error(f'cannot write bag {self.bag_path}: {error}')

    def ended_by(self, cause: str) -> None:
        """Note why recording ends early (a signal), for the run summary."""
        self.get_logger().info(f'{cause}: closing the bag')
        if self._ended is None:
            self._ended = cause

    def close(self) -> None:
        """Close the bag (the name every node's shutdown path calls)."""
        self.close_bag()

    def close_bag(self) -> None:
        """Close the bag (summary, metadata.yaml); topics without messages are listed too."""
        writer, self._writer = self._writer, None
        if writer is None:
            return
        for topic in self._topics.values():
            if topic.connection is None:
                try:
                    topic.connection = writer.add_topic(topic.name, topic.msgtype,
                                                        self._offered_qos(topic.name))
                except (BagError, ValueError):
                    pass
        writer.set_custom_data(RUN_SUMMARY_KEY, yaml.safe_dump(self.run_summary(),
                                                               sort_keys=False))
        writer.close()
        counts = writer.message_counts
        self.get_logger().info(
            f'closed bag {writer.path}: {sum(counts.values())} messages ('
            + ', '.join(f'{name} {n}' for name, n in counts.items()) + ')')


def main(args=None):
    exit_with(BagRecorderNode)


if __name__ == '__main__':
    main()
