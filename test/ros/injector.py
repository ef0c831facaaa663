"""
A hostile publisher in a live graph run: the injector of the lockstep property test and soak.

The injector is one rclpy node in the caller's process, in the run's DDS domain with the
graph's transport (:func:`join_run_domain`). It publishes foreign messages on every
input topic of the graph (``TOPICS``) and learns where the run is from the plant's own
``/plant/motor_states`` (and ``/clock`` until that has matched); it also collects
``/diagnostics``. :func:`run_with_injector` runs ``flexjoint run`` with it.

Both step readers keep only the newest sample (:data:`NEWEST`): the injector needs the
step the plant is at, not every step. A reader that queued every step made the injector's
pace the one of its Python callbacks: in a loaded fresh-clone CI, two CPU hogs beside, it
fell more than 2600 steps behind a free-running 5001-step run, which ended with two items
of the malformed flood never sent. The newest sample is on hand after one callback,
however far behind the injector's process has been scheduled. What it takes for the
plant's step is the newest stamp it has read that is still inside the run: its own
well-formed injections on those topics never qualify, by the stamp rule below
(``test_injections_are_malformed_or_stale_for_every_reader``), and its malformed ones do
not decode.

What it sends (``KINDS``), one :class:`Injection` at a time:

- malformed, stamped with the step the plant is at or the next one (the stamps a
  lockstep reader is waiting for): ``wrong_length`` (an array of 1 or 3 values),
  ``nonfinite`` (NaN, +inf or -inf), ``unknown_name`` (a joint not in the graph, or a
  name twice), ``missing_name`` (one joint only, arrays to match), ``wrong_frame``
  (a wrench in another frame), ``garbage`` (random bytes, half of them behind a valid
  CDR header and stamp) and ``truncated`` (a valid message cut short by at least 4
  bytes: Fast DDS pads a raw payload with zeros to a multiple of 4), the last two
  published raw;
- well-formed (finite values, the graph's joints, in either order) with a stamp that is
  wrong for every reader when it arrives: ``off_period`` (not a multiple of the
  period), ``past`` (a stale step, see below), ``repeat`` (a byte-identical stale
  repeat: a clean run's bytes of that step and topic when given, else the plant's
  ``/plant/motor_states`` bytes of a stale step it saw),
  ``future`` (beyond the end of the run and at least ``FUTURE_STEPS`` ahead, or near
  the largest int32 second) and ``negative`` (negative seconds).

The stamp rule. rclpy gives a subscriber no publisher id, so a well-formed message with
exactly the stamp a reader expects next is, for that reader, the real one: no gate can
drop it. A well-formed injection therefore only uses stamps that are wrong for every
reader at arrival, however far a reader lags or leads: off the period, negative, beyond
the run's end and ``FUTURE_STEPS`` ahead, or a step at least ``PAST_STEPS`` behind the
latest step seen. (A step seen ``OLD_S`` of wall time ago, ``old_s``, is not safe by
default: a reliable reader repairing a lost sample of a graph writer delivers nothing
newer from that writer meanwhile, while an injection from another writer goes through,
so the recorder was seen more than 0.5 s behind on a topic in a loaded run.) A malformed
message may carry any stamp, the expected one included: it must be dropped for being
malformed.

Garbage on ``/clock`` also reaches the runner's own progress subscription.
"""

import bisect
from dataclasses import dataclass
import math
from operator import itemgetter
import os
from pathlib import Path
import random
import signal
import struct
import subprocess
import sys
import tempfile
import time

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
import rclpy
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String
import yaml

from flexjoint_ros.ros import qos, topics, transport
from flexjoint_ros.ros.wire import JointStateCodec
from flexjoint_ros.tools import runner

REPO = Path(__file__).resolve().parents[2]

DT_NS = 100_000
NS_PER_S = 1_000_000_000
JOINTS = ('joint1', 'joint2')
CLOCK_EVERY = 10
# a stamp this many steps behind the latest step seen is stale for every reader (module
# docstring); so is one seen OLD_S ago, unless a reader is repairing a lost sample
PAST_STEPS = 2000
OLD_S = 0.5
FUTURE_STEPS = 5000
PER_TICK = 8                 # injections at most per tick
# the step readers: the newest sample only (module docstring), reliable as the graph's writers
NEWEST = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                    reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.VOLATILE)

CLOCK_TOPIC = '/' + topics.CLOCK   # the graph's clock in the root namespace
JOINT_STATE_TOPICS = ('/' + topics.PLANT_JOINT_STATES, '/' + topics.PLANT_MOTOR_STATES,
                      '/' + topics.ENCODER_JOINT_STATES, '/' + topics.MOTOR_TORQUE,
                      '/' + topics.OBSERVER_JOINT_STATES)
WRENCH_TOPICS = ('/' + topics.PROCESS_WRENCH, '/' + topics.ESTIMATED_WRENCH)
TOPICS = JOINT_STATE_TOPICS + WRENCH_TOPICS + (CLOCK_TOPIC,)
MSG_TYPE = {**{t: JointState for t in JOINT_STATE_TOPICS},
            **{t: WrenchStamped for t in WRENCH_TOPICS}, CLOCK_TOPIC: Clock}
# Subscribers of each topic in the standard graph (the recorder among them); /clock: the
# recorder and the runner's progress. The visualizer reads four of them (best effort): were
# it not counted, an injection could go out once it had matched but not yet the recorder,
# and the recorder, volatile, would never get it.
GRAPH_SUBSCRIBERS = {
    # process_force, the recorder, the visualizer
    '/' + topics.PLANT_JOINT_STATES: 3, '/' + topics.PLANT_MOTOR_STATES: 2,
    '/' + topics.ENCODER_JOINT_STATES: 3, '/' + topics.MOTOR_TORQUE: 3,
    # the plant, the recorder, the axis controller (its tool-path correction), the visualizer
    '/' + topics.PROCESS_WRENCH: 4,
    # the recorder, the visualizer
    '/' + topics.OBSERVER_JOINT_STATES: 2,
    # the recorder, the axis controller, the visualizer
    '/' + topics.ESTIMATED_WRENCH: 3,
    # the recorder, the runner's progress, and this injector's own /clock listener
    CLOCK_TOPIC: 3,
}

MALFORMED = ('wrong_length', 'nonfinite', 'unknown_name', 'missing_name', 'wrong_frame',
             'garbage', 'truncated')
WRONG_STAMP = ('off_period', 'past', 'repeat', 'future', 'negative')
KINDS = MALFORMED + WRONG_STAMP
# the drop category the recorder counts each kind under: a negative stamp is past to it,
# as to the lockstep nodes (before every stamp they expect)
EXPECTED_CATEGORY = {**{k: 'malformed' for k in MALFORMED}, 'off_period': 'off_period',
                     'past': 'past', 'repeat': 'past', 'future': 'future',
                     'negative': 'past'}


def kinds_for(topic: str) -> tuple:
    """Return the kinds that apply to ``topic``'s message type."""
    if topic == CLOCK_TOPIC:
        return ('garbage', 'truncated') + WRONG_STAMP
    if topic in WRENCH_TOPICS:
        return ('nonfinite', 'wrong_frame', 'garbage', 'truncated') + WRONG_STAMP
    return tuple(k for k in KINDS if k != 'wrong_frame')


@dataclass(frozen=True)
class Injection:
    """
    One foreign message to publish: what, where, when, and the draws that shape it.

    ``at`` (0..1) places it in the injection window of the run; ``variant`` picks the
    sub-case (which array, which stamp, ...); ``values`` (6 finite floats) fill a
    well-formed message; ``payload`` is the garbage; ``reorder`` lists the joints as
    joint2, joint1.
    """

    topic: str
    kind: str
    at: float = 0.0
    variant: int = 0
    reorder: bool = False
    values: tuple = (0.0,) * 6
    payload: bytes = b'\x00'


def random_injection(rng: random.Random, at: float = 0.0) -> Injection:
    """Draw one injection on any topic (the soak's source; the test uses hypothesis)."""
    topic = rng.choice(TOPICS)
    return Injection(topic, rng.choice(kinds_for(topic)), at, rng.getrandbits(32),
                     rng.random() < 0.5, tuple(rng.uniform(-1e3, 1e3) for _ in range(6)),
                     rng.randbytes(rng.randint(1, 200)))


# The injector's writers announce a heartbeat this often (Fast DDS: 3 s), so that a lost
# injection is repaired, and every reader acknowledges it, within tens of milliseconds.
HEARTBEAT_PERIOD_NS = 10_000_000
_WRITER_PROFILE = f"""  <data_writer profile_name="flexjoint_injector" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>{HEARTBEAT_PERIOD_NS}</nanosec></heartbeatPeriod>
    </times>
  </data_writer>
</profiles>"""


def _injector_profile(graph_profile: str) -> str:
    """
    Write the graph's Fast DDS profile plus a short writer heartbeat; return its path.

    Test-only: the graph's own writers keep Fast DDS's 3 s (docs/decisions.md,
    "Flaky"). rmw_fastrtps starts each writer from the default data_writer
    profile and sets only the ROS QoS policies on it, so the period holds.
    """
    text = Path(graph_profile).read_text(encoding='utf-8')
    if text.count('</profiles>') != 1:
        raise ValueError(f'{graph_profile}: expected one </profiles>')
    path = Path(tempfile.gettempdir()) / f'flexjoint_injector_{os.getpid()}.xml'
    path.write_text(text.replace('</profiles>', _WRITER_PROFILE), encoding='utf-8')
    return str(path)


def join_run_domain(domain_id: int) -> dict:
    """
    Put this process in the graph's middleware setup on ``domain_id``; return the old env.

    The graph's transport, with the injector's short writer heartbeat. Call before
    ``rclpy.init``; :func:`restore_environment` undoes it.
    """
    saved = dict(os.environ)
    env = transport.graph_environment(domain_id=domain_id)
    env['FASTRTPS_DEFAULT_PROFILES_FILE'] = _injector_profile(
        env['FASTRTPS_DEFAULT_PROFILES_FILE'])
    transport.apply_to_this_process(env)
    return saved


def restore_environment(saved: dict) -> None:
    """Undo :func:`join_run_domain`; remove its profile file (read once, at rclpy.init)."""
    profile = os.environ.get('FASTRTPS_DEFAULT_PROFILES_FILE', '')
    if Path(profile).name.startswith('flexjoint_injector_'):
        Path(profile).unlink(missing_ok=True)
    os.environ.clear()
    os.environ.update(saved)


def _time(stamp_ns: int) -> Time:
    sec, nanosec = divmod(stamp_ns, NS_PER_S)
    return Time(sec=sec, nanosec=nanosec)


def _stamp_of(data: bytes) -> int:
    sec, nanosec = struct.unpack_from('<iI', data, 4)
    return sec * NS_PER_S + nanosec


class Injector:
    """
    The injector node: publishes :class:`Injection` s into a run and counts them.

    ``n_steps`` is the run's step count (stamps 0 .. n_steps - 1). Call :meth:`tick`
    between spins of the executor the node is on; it publishes what is due: the items
    of ``plan`` whose place ``at`` in the window ``[start_step, stop_step)`` the plant
    has reached, and with ``source`` (a callable returning an Injection) one item every
    ``1 / rate_hz`` s. ``reference`` ({topic: {step: bytes}}, a clean run's bag) gives
    ``repeat`` the real bytes of every topic; without it a repeat resends the plant's
    ``/plant/motor_states`` bytes seen by this node.

    Start-up matching. The graph starts once every graph writer has matched the
    subscribers it expects, by count, and every reader has a publisher; the recorder's
    readers wait for the graph's own writer by name (ros/lockstep.py, Readiness). This
    node must not stand in for a graph endpoint there, so before the run is running it
    has only its per-step publishers and subscriptions to ``/clock`` (the plant counts
    no /clock subscriber), run_state and /diagnostics. The ``/clock`` publisher and the
    ``/plant/motor_states`` subscription (the plant counts its subscribers) come once
    the run is running; until the latter has matched, the step is known from /clock.
    """

    def __init__(self, context, n_steps: int, plan=(), start_step: int = 100,
                 stop_step: int = None, source=None, rate_hz: float = 0.0,
                 old_s: float = None, reference: dict = None):
        self.node = rclpy.create_node('flexjoint_injector', context=context)
        self.n_steps = n_steps
        self.start_step = start_step
        self.stop_step = n_steps - 1000 if stop_step is None else stop_step
        self.old_s = old_s
        self.reference = reference
        self.pending = sorted(plan, key=lambda item: item.at)
        self.source = source if rate_hz > 0 else None
        self.period_s = 1.0 / rate_hz if rate_hz > 0 else 0.0
        self.next_due = 0.0
        self.codec = JointStateCodec(JOINTS)
        self.motor_latest = -1       # the last step seen on /plant/motor_states
        self.clock_latest = -1       # the last step seen on /clock
        self.first_step = None       # the first step seen on /plant/motor_states
        self.seen = []               # (step, monotonic time, bytes) of the plant's states
        self.step_times = []         # (monotonic time, latest step), one a 0.5 s
        self.run_state = {}
        self.diagnostics = {}        # status name -> {key: value}, the last of each node
        self.injected = {}           # topic -> {kind: count}
        self.log = []                # (topic, kind, stamp_ns or None, latest step)
        self.unpublishable = []      # (Injection, error) that rmw refused to send
        self.stopped = False
        self.last_publish = None     # monotonic time of the last injection
        self.acked_at_step = None    # latest step seen when all injections so far were acked
        self.publishers = {topic: self.node.create_publisher(MSG_TYPE[topic], topic, qos.DEEP)
                           for topic in TOPICS if topic != CLOCK_TOPIC}
        self.motor_sub = None
        self.node.create_subscription(Clock, CLOCK_TOPIC, self._on_clock, NEWEST, raw=True)
        self.node.create_subscription(String, topics.RUN_STATE, self._on_run_state,
                                      qos.LATCHED)
        self.node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS,
                                      self._on_diagnostics, 100)

    @property
    def latest(self) -> int:
        """Return the latest step of the plant known here (-1 before any)."""
        return max(self.motor_latest, self.clock_latest)

    # -- listening ---------------------------------------------------------------------
    def _on_run_state(self, msg) -> None:
        self.run_state = yaml.safe_load(msg.data) or {}
        if self.run_state.get('state') == 'running' and self.motor_sub is None:
            self.publishers[CLOCK_TOPIC] = self.node.create_publisher(
                Clock, CLOCK_TOPIC, qos.DEEP)
            self.motor_sub = self.node.create_subscription(
                JointState, '/' + topics.PLANT_MOTOR_STATES, self._on_motor_states,
                NEWEST, raw=True)

    def _plausible(self, step: int, previous: int) -> bool:
        """
        Tell whether ``step`` can be where the plant is (our own injections arrive too).

        Newer than the last step taken and inside the run; and, joining late, not
        behind the step /clock says. Steps may be skipped (the reader keeps the newest).
        """
        return max(previous + 1, self.clock_latest, 0) <= step < self.n_steps

    def _on_clock(self, data: bytes) -> None:
        if len(data) != 12 or data[:2] != b'\x00\x01':
            return
        stamp = _stamp_of(data)
        step, off = divmod(stamp, DT_NS)
        if off or step % CLOCK_EVERY or not 0 <= step < self.n_steps:
            return
        if step > self.clock_latest:
            self.clock_latest = step

    def _on_motor_states(self, data: bytes) -> None:
        try:
            stamp = self.codec.decode(data)[0]
        except ValueError:
            return
        step, off = divmod(stamp, DT_NS)
        if len(data) != self.codec.size or off or not self._plausible(step,
                                                                     self.motor_latest):
            return
        if self.first_step is None:
            self.first_step = step
        self.motor_latest = step
        now = time.monotonic()
        self.seen.append((step, now, bytes(data)))
        if len(self.seen) > 40000:
            del self.seen[:20000]
        if not self.step_times or now - self.step_times[-1][0] >= 0.5:
            self.step_times.append((now, self.latest))

    def _on_diagnostics(self, msg) -> None:
        for status in msg.status:
            self.diagnostics[status.name] = {kv.key: kv.value for kv in status.values}

    @property
    def finished(self) -> bool:
        return self.run_state.get('state') in ('finished', 'failed')

    def matched(self, topic: str) -> bool:
        """Tell whether ``topic``'s publisher has matched every graph subscriber of it."""
        pub = self.publishers.get(topic)
        if pub is None:
            return False
        want = GRAPH_SUBSCRIBERS[topic]
        if topic == '/' + topics.PLANT_MOTOR_STATES and self.motor_sub is not None:
            want += 1      # our own subscription matches our publisher too
        return pub.get_subscription_count() >= want

    def all_acked(self) -> bool:
        return all(pub.wait_for_all_acked(Duration(seconds=0))
                   for pub in self.publishers.values())

    # -- injecting ---------------------------------------------------------------------
    def tick(self) -> None:
        """Publish the due injections (PER_TICK at most); stop at ``stop_step``, watch acks."""
        # every injection so far acknowledged by every reader, while the run still runs
        # (reset by the next injection)
        if self.acked_at_step is None and self.last_publish is not None \
                and not self.finished and self.all_acked():
            self.acked_at_step = self.latest
        if self.stopped or self.finished or self.latest >= self.stop_step:
            self.stopped = True
            return
        if self.latest < self.start_step:
            return
        if self.source is not None:
            now = time.monotonic()
            if now >= self.next_due:
                self.next_due = max(now, self.next_due + self.period_s)
                self.pending.append(self.source())
        # several a tick: one a tick fell behind a flood and pushed its last items into
        # the run's final seconds
        for _ in range(PER_TICK):
            if not self._publish_due():
                break

    def _publish_due(self) -> bool:
        """Publish the first due injection that can go out; tell whether one went."""
        span = max(1, self.stop_step - self.start_step)
        for i, item in enumerate(self.pending):
            if self.start_step + item.at * span > self.latest:
                break
            if not self.matched(item.topic):
                continue           # its publisher has not met every graph reader yet
            built = self.build(item)
            if built is None:
                continue           # a stale stamp is not available yet: keep it for later
            del self.pending[i]
            msg, stamp_ns = built
            try:
                self.publishers[item.topic].publish(msg)
            except RuntimeError as error:  # rclpy.RCLError
                # not sent, so not counted; the report lists it
                self.unpublishable.append((item, str(error)))
                return False
            self.last_publish = time.monotonic()
            self.acked_at_step = None
            counts = self.injected.setdefault(item.topic, {})
            counts[item.kind] = counts.get(item.kind, 0) + 1
            if self.source is None:
                self.log.append((item.topic, item.kind, stamp_ns, self.latest))
            return True
        return False

    def count(self, topic: str) -> int:
        return sum(self.injected.get(topic, {}).values())

    def expected_drops(self) -> dict:
        """{topic: {category: count}} as the gate should count what was injected."""
        out = {}
        for topic, kinds in self.injected.items():
            for kind, n in kinds.items():
                cats = out.setdefault(topic, {})
                cat = EXPECTED_CATEGORY[kind]
                cats[cat] = cats.get(cat, 0) + n
        return out

    def _stale_step(self, item: Injection):
        """Return a step stale for every reader (module docstring), or None yet."""
        limit = self.latest - PAST_STEPS
        if item.kind == 'repeat' and item.topic in JOINT_STATE_TOPICS \
                and self.reference is None:
            # the plant's bytes of a step this node saw
            eligible = bisect.bisect_right(self.seen, limit, key=itemgetter(0))
            if self.old_s is not None:
                eligible = max(eligible, bisect.bisect_right(
                    self.seen, time.monotonic() - self.old_s, key=itemgetter(1)))
            return self.seen[item.variant % eligible][0] if eligible else None
        if self.old_s is not None and self.seen:
            old = bisect.bisect_right(self.seen, time.monotonic() - self.old_s,
                                      key=itemgetter(1))
            if old:
                limit = max(limit, self.seen[old - 1][0])
        if limit < 0:
            return None
        return item.variant % (limit + 1)

    def _stamp(self, item: Injection):
        """Return the stamp (ns) of a well-formed injection, or None when not yet possible."""
        v = item.variant
        if item.kind == 'off_period':
            k = max(0, self.latest + v % 3 - 1)
            return k * DT_NS + 1 + v % (DT_NS - 1)
        if item.kind in ('past', 'repeat'):
            k = self._stale_step(item)
            if k is None:
                return None
            if item.topic == CLOCK_TOPIC:
                k -= k % CLOCK_EVERY
            return k * DT_NS
        if item.kind == 'future':
            if v % 4 == 0:
                return (2**31 - 1 - v % 1000) * NS_PER_S
            k = max(self.n_steps, self.latest + FUTURE_STEPS) + v % 1_000_000
            return (k - k % CLOCK_EVERY + CLOCK_EVERY) * DT_NS
        if item.kind == 'negative':
            return -(1 + v % 2**20) * NS_PER_S + (v % 10_000) * DT_NS
        # malformed: the stamp of the plant's current step or of the next one
        return (self.latest + v % 2) * DT_NS

    def build(self, item: Injection):
        """Return (message or bytes, stamp ns or None) for ``item``, or None (not yet)."""
        stamp_ns = self._stamp(item)
        if stamp_ns is None:
            return None
        topic, kind, v = item.topic, item.kind, item.variant
        if kind == 'repeat' and self.reference is not None:
            return self.reference[topic][stamp_ns // DT_NS], stamp_ns
        if kind == 'repeat' and topic in JOINT_STATE_TOPICS:
            data = next(d for k, _, d in self.seen if k * DT_NS == stamp_ns)
            return data, stamp_ns
        if kind == 'garbage':
            return self._garbage(item, stamp_ns), None
        if topic == CLOCK_TOPIC:
            msg = Clock(clock=_time(stamp_ns))
        elif topic in WRENCH_TOPICS:
            msg = self._wrench(item, stamp_ns)
        else:
            msg = self._joint_state(item, stamp_ns)
        if kind == 'truncated':
            # Fast DDS pads a raw payload with zeros to a multiple of 4 bytes: a message
            # cut by less than that arrives whole again (its last value's top bytes
            # zeroed), well-formed, so cut at least 4 bytes off
            data = serialize_message(msg)
            return data[:1 + v % (len(data) - 4)], stamp_ns
        return msg, stamp_ns

    def _garbage(self, item: Injection, stamp_ns: int) -> bytes:
        """
        Return random bytes: behind a valid CDR header and stamp for odd variants.

        Without the header the first two bytes are never the CDR kind 00 01. Fast DDS
        publishes no more than a bounded type's largest size (12 bytes for a Clock), and
        a header and stamp are already a whole Clock, so there the stamp is cut short.
        """
        payload = bytes(item.payload)
        if item.variant % 2 == 0:
            if payload[:2] == b'\x00\x01':
                payload = b'\xff' + payload[1:]
            return payload[:12] if item.topic == CLOCK_TOPIC else payload
        data = b'\x00\x01\x00\x00' + struct.pack('<iI', *divmod(stamp_ns, NS_PER_S)) + payload
        # a Clock cut to 9-11 bytes arrives padded to 12 (Fast DDS pads to 4): a whole Clock,
        # whose stamp the cut decides; cut to at most 7 bytes it stays short (8 at most)
        return data[:4 + item.variant % 4] if item.topic == CLOCK_TOPIC else data

    def _joint_state(self, item: Injection, stamp_ns: int) -> JointState:
        v = item.variant
        names = list(JOINTS)
        arrays = [list(item.values[0:2]), list(item.values[2:4]), list(item.values[4:6])]
        if item.reorder:
            names.reverse()
            for values in arrays:
                values.reverse()
        if item.kind == 'wrong_length':
            which = arrays[v % 3]
            if (v // 3) % 2:
                which.append(item.values[0])
            else:
                del which[1:]
        elif item.kind == 'nonfinite':
            arrays[v % 3][(v // 3) % 2] = (math.nan, math.inf, -math.inf)[(v // 6) % 3]
        elif item.kind == 'unknown_name':
            names[v % 2] = ('joint3', 'Joint1', 'joint1 ', names[1 - v % 2])[(v // 2) % 4]
        elif item.kind == 'missing_name':
            del names[v % 2:v % 2 + 1]
            for values in arrays:
                del values[v % 2:v % 2 + 1]
        msg = JointState()
        msg.header.stamp = _time(stamp_ns)
        msg.name = names
        msg.position, msg.velocity, msg.effort = arrays
        return msg

    def _wrench(self, item: Injection, stamp_ns: int) -> WrenchStamped:
        v = item.variant
        msg = WrenchStamped()
        msg.header.stamp = _time(stamp_ns)
        msg.header.frame_id = topics.TOOL_FRAME
        msg.wrench.force.x, msg.wrench.force.y = item.values[0:2]
        if item.kind == 'wrong_frame':
            msg.header.frame_id = ('base_link', '', 'tool1', 'TOOL0')[v % 4]
        elif item.kind == 'nonfinite':
            value = (math.nan, math.inf, -math.inf)[(v // 6) % 3]
            vector = (msg.wrench.force, msg.wrench.torque)[(v // 3) % 2]
            setattr(vector, 'xyz'[v % 3], value)
        return msg

    def close(self) -> None:
        self.node.destroy_node()


@dataclass
class Outcome:
    """A finished run with the injector: the runner's exit status and output, the node."""

    returncode: int
    output: str
    injector: Injector
    wall_s: float


def run_with_injector(bag: Path, duration_s: float, plan=(), *, source=None,
                      rate_hz: float = 0.0, stop_margin_steps: int = 1000,
                      reference: dict = None, timeout_s: float = 240.0, every=None,
                      every_s: float = 1.0) -> Outcome:
    """
    Run ``flexjoint run --duration duration_s --no-report`` into ``bag`` with an Injector.

    The run gets a free domain (held for the whole run); this process joins it for the
    injector's node and leaves it afterwards. ``every(proc, injector)`` is called every
    ``every_s`` of wall time while the runner lives (the soak samples memory there).
    """
    lease = runner.free_domain_id()
    saved = join_run_domain(lease.domain)
    context = Context()
    rclpy.init(context=context)
    executor = SingleThreadedExecutor(context=context)
    n_steps = int(round(duration_s / (DT_NS * 1e-9))) + 1
    node = Injector(context, n_steps, plan, source=source, rate_hz=rate_hz,
                    stop_step=n_steps - stop_margin_steps, reference=reference)
    executor.add_node(node.node)
    env = dict(os.environ)
    env['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(transport.profile_path())   # the graph's own
    env['PYTHONPATH'] = str(REPO) + os.pathsep + env.get('PYTHONPATH', '')
    cmd = [sys.executable, '-m', 'flexjoint_ros.tools.cli', 'run', '--bag', str(bag),
           '--duration', repr(float(duration_s)), '--no-report', '--timeout', str(timeout_s),
           '--domain-id', str(lease.domain)]
    started = time.monotonic()
    with tempfile.TemporaryFile('w+') as out:
        proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, env=env, cwd=REPO,
                                start_new_session=True)
        try:
            next_every = started
            while proc.poll() is None:
                executor.spin_once(timeout_sec=0.001)
                node.tick()
                now = time.monotonic()
                if every is not None and now >= next_every:
                    next_every = now + every_s
                    every(proc, node)
                if now - started > timeout_s + 60:
                    os.killpg(proc.pid, signal.SIGINT)
                    proc.wait(timeout=30)
            # the last diagnostics of the nodes may still be on their way
            deadline = time.monotonic() + 0.2
            while time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.01)
        finally:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
            executor.shutdown()
            node.close()
            rclpy.try_shutdown(context=context)
            restore_environment(saved)
            lease.release()
        out.seek(0)
        output = out.read()
    return Outcome(proc.returncode, output, node, time.monotonic() - started)
