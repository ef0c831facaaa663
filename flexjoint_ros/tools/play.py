"""
``flexjoint play``: feed a recorded run's measurements and commands to a live observer.

Publishes the played topics of a bag (default: the measurement
``/motor_encoder/joint_states`` and the command ``/axis_controller/motor_torque``),
with the recorded bytes unchanged, plus one ``/clock`` per step from the
stamps, so that a running ``observer`` node (with another tuning, say)
re-estimates the run live while another process records its output.

A step is every message of one log time (= header stamp, docs/interfaces.md,
Bags): its ``/clock`` first, then its messages in the order of ``--topics``.
Both modes start only when the observer is ready (its ``flexjoint/ready`` flag
``observer``, transient-local) and every publisher of the player, and its own
reader of ``observer/joint_states``, has matched; the messages are otherwise
lost to discovery.

- lockstep (default): after a step with a measurement stamped t_k, wait for
  the estimate stamped t_k before the next step. Nothing is dropped and the
  result is deterministic; a steady-clock ``timeout_s`` names the silent topic.
- ``rate``: pace the steps to ``rate`` x real time from the stamps, like
  ``ros2 bag play --clock -r RATE``, without waiting for estimates.

The player reads both outputs of the observer, ``observer/joint_states`` and
``estimated_wrench``: an observer started by hand with its defaults
(``expected_subscribers`` one reader of each) is then ready as soon as the
player has matched. With a recorder beside the player, count both
(``observer/joint_states=2``, ``estimated_wrench=2``). ``out`` writes a new bag
(``flexjoint play --out``): the played bag's topics, its estimates under
``/recorded/...``, and the live estimates as received, to compare with ``replay``.

Namespaces: the player's topics are the graph's relative names, read from the bag in
the namespace it was recorded in (tools/bagdata.py) and published in ``namespace``
(default: the same one), so a bag of ``flexjoint run --namespace /robot1`` plays to an
observer in ``/robot1``; ``--namespace /`` plays it to one in the root namespace.
"""

from dataclasses import dataclass, field
import importlib
import math
from pathlib import Path
import sys
import time

import numpy as np
import rclpy
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from ..bag import reader
from ..codec import stamp_ns as cdr_stamp_ns  # the header stamp of serialized bytes
from ..core.timebase import ns_to_s
from ..ros import qos, topics
from ..ros.convert import ns_to_stamp
from ..ros.spin import make_executor

# relative names (ros/topics.py): the bag's namespace applies when reading, the player's
# when publishing
DEFAULT_TOPICS = (topics.ENCODER_JOINT_STATES, topics.MOTOR_TORQUE)
MEASUREMENT = topics.ENCODER_JOINT_STATES
ESTIMATE = topics.OBSERVER_JOINT_STATES
WRENCH = topics.ESTIMATED_WRENCH
OBSERVER = 'observer'
DEFAULT_TIMEOUT_S = 10.0
PROGRESS_PERIOD_S = 2.0
_SPIN_S = 0.05


class PlayError(RuntimeError):
    """A play that could not finish; the one-line message names the topic at fault."""


def _spin(executor, timeout_s: float) -> None:
    """
    Spin once; raise KeyboardInterrupt once the context is shut down.

    rclpy's SIGINT handler shuts the context down instead of raising.
    """
    if not executor.context.ok():
        raise KeyboardInterrupt
    executor.spin_once(timeout_sec=timeout_s)


@dataclass
class Steps:
    """A bag's played messages, grouped by log time into steps."""

    types: dict                       # topic -> message type name
    stamp_ns: list                    # per step: its log time
    messages: list                    # per step: [(topic, CDR bytes), ...]
    measured: list                    # per step: True if it holds a measurement
    counts: dict = field(default_factory=dict)   # the bag's topic name -> messages

    def __len__(self) -> int:
        return len(self.stamp_ns)


def topic_names(names, namespace: str = topics.ROOT) -> tuple:
    """
    Return the played topics as the graph's relative names, in order, each once.

    A name may be given relative, absolute (``/motor_encoder/joint_states``) or with the
    bag's ``namespace`` (``/robot1/motor_encoder/joint_states``). ValueError if bad.
    """
    out = []
    for name in names or DEFAULT_TOPICS:
        name = topics.relative(namespace, name).lstrip('/')
        if name == topics.CLOCK:
            raise ValueError('--topics: /clock is published from the stamps; leave it out')
        if name not in out:
            out.append(name)
    return tuple(out)


def load_steps(bag, names=None) -> Steps:
    """
    Read the played topics of ``bag``; group them into steps (log time, then topic order).

    The steps' topics are the graph's relative names (``types``, ``messages``); ``counts``
    names the bag's topics.
    """
    from .bagdata import namespace_of, topic_of
    path = bag
    bag = reader.open_bag(bag)
    ns = namespace_of(path)
    names = topic_names(names, ns)
    times, ranks, raws, counts = [], [], [], {}
    for rank, name in enumerate(names):
        bag.check_topic(topic_of(path, name, ns))
        raw = bag.raw_messages(topic_of(path, name, ns))
        times.append(np.asarray(raw.log_time_ns, dtype=np.int64))
        ranks.append(np.full(len(raw.length), rank))
        raws.append(raw)
        counts[topic_of(path, name, ns)] = len(raw.length)   # by the bag's names
    if not sum(counts.values()):
        raise ValueError(f'bag {bag.path} has no message on {", ".join(names)}')
    time_all = np.concatenate(times)
    rank_all = np.concatenate(ranks)
    index_all = np.concatenate([np.arange(len(t)) for t in times])
    order = np.lexsort((index_all, rank_all, time_all))   # by time, topic, file order
    stamps, messages, measured = [], [], []
    last = None
    for i in order.tolist():
        stamp, rank = int(time_all[i]), int(rank_all[i])
        if stamp != last:
            stamps.append(stamp)
            messages.append([])
            measured.append(False)
            last = stamp
        messages[-1].append((names[rank], raws[rank].message(int(index_all[i]))))
        measured[-1] = measured[-1] or names[rank] == MEASUREMENT
    return Steps({n: bag.topics[topic_of(path, n, ns)] for n in names}, stamps, messages,
                 measured, counts)


def message_class(type_name: str):
    """Import the class of a message type name such as ``sensor_msgs/msg/JointState``."""
    package, kind, name = type_name.split('/')
    try:
        return getattr(importlib.import_module(f'{package}.{kind}'), name)
    except (ImportError, AttributeError):
        raise ValueError(f'message type {type_name} is not installed') from None



class Player:
    """The player's node: the played topics' publishers, /clock, the ready flag, estimates."""

    def __init__(self, context, types: dict, observer: str = OBSERVER,
                 namespace: str = topics.ROOT):
        # in the observer's namespace: every topic below is relative
        self.node = rclpy.create_node('flexjoint_play', context=context,
                                      namespace=topics.namespace(namespace))
        self.observer = observer
        self.observer_ready = False
        self.estimates = []
        self.received = set()
        self.raw_estimates = {ESTIMATE: {}, WRENCH: {}}   # topic -> {stamp: CDR bytes}
        # Created before the ready reader: discovery announces a participant's endpoints
        # in order, so the observer has matched this reader once the ready flag comes in.
        self.estimate_sub = self.node.create_subscription(
            JointState, ESTIMATE, self._on_estimate, qos.DEEP, raw=True)
        from geometry_msgs.msg import WrenchStamped
        self.wrench_sub = self.node.create_subscription(
            WrenchStamped, WRENCH, self._on_wrench, qos.DEEP, raw=True)
        self.publishers = {}
        self.raw = {}
        for name, type_name in types.items():
            msg_type = message_class(type_name)
            self.publishers[name] = self.node.create_publisher(msg_type, name, qos.DEEP)
            self.raw[name] = True
        self.clock_pub = self.node.create_publisher(Clock, topics.CLOCK, qos.DEEP)
        self.ready_sub = self.node.create_subscription(String, topics.READY,
                                                       self._on_ready, qos.READY)

    def _on_ready(self, msg) -> None:
        if msg.data == self.observer:
            self.observer_ready = True

    def _on_estimate(self, data: bytes) -> None:
        stamp = cdr_stamp_ns(data)
        self.estimates.append(stamp)
        self.received.add(stamp)
        self.raw_estimates[ESTIMATE].setdefault(stamp, bytes(data))

    def _on_wrench(self, data: bytes) -> None:
        self.raw_estimates[WRENCH].setdefault(cdr_stamp_ns(data), bytes(data))

    def missing(self) -> list:
        """List what the start waits for, as readable strings."""
        out = []
        full = self.node.resolve_topic_name
        if not self.observer_ready:
            out.append(f'{full(topics.READY)}: no ready flag {self.observer!r} (is the '
                       'observer up on this domain and in this namespace, with its '
                       'expected_subscribers met?)')
        for name, pub in self.publishers.items():
            if pub.get_subscription_count() < 1:
                out.append(f'{full(name)}: no subscriber')
        for name, sub in ((ESTIMATE, self.estimate_sub), (WRENCH, self.wrench_sub)):
            if sub.get_publisher_count() < 1:
                out.append(f'{full(name)}: no publisher')
        return out

    def publish_step(self, stamp_ns: int, messages) -> None:
        self.clock_pub.publish(Clock(clock=ns_to_stamp(stamp_ns)))
        for name, data in messages:
            pub = self.publishers[name]
            if self.raw[name]:
                try:
                    pub.publish(data)
                    continue
                except (TypeError, AttributeError, NotImplementedError, RuntimeError):
                    self.raw[name] = False   # no serialized publishing: deserialize from now on
            pub.publish(deserialize_message(data, pub.msg_type))

    def unacked(self, executor, timeout_s: float) -> list:
        """
        Wait until every sample is acknowledged; return the topics still unacknowledged.

        Spins meanwhile, so that the estimates coming in never hold the observer up.
        """
        pending = dict(self.publishers, **{topics.CLOCK: self.clock_pub})
        deadline = time.monotonic() + timeout_s
        while pending and time.monotonic() < deadline:
            pending = {name: pub for name, pub in pending.items()
                       if pub.get_subscription_count()
                       and not pub.wait_for_all_acked(Duration(nanoseconds=0))}
            if pending:
                _spin(executor, 0.01)
        return list(pending)

    def destroy(self) -> None:
        self.node.destroy_node()


class _Progress:
    """One line on stderr every PROGRESS_PERIOD_S of wall time."""

    def __init__(self, steps: Steps, stream):
        self.steps = steps
        self.stream = stream
        self.started = self.last_time = time.monotonic()
        self.last_step = 0

    def report(self, step: int, estimates: int, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now - self.last_time < PROGRESS_PERIOD_S:
            return
        if self.stream is not None:
            n = len(self.steps)
            rate = (step - self.last_step) / max(now - self.last_time, 1e-9)
            sim_s = ns_to_s(self.steps.stamp_ns[min(step, n) - 1]) if step else 0.0
            print(f'  step {step:>7d} / {n} ({100.0 * step / n:5.1f} %)  sim t {sim_s:7.4f} s  '
                  f'{rate:7.0f} steps/s  estimates {estimates}  '
                  f'wall {now - self.started:6.1f} s', file=self.stream, flush=True)
        self.last_time, self.last_step = now, step


def _wait_ready(player: Player, executor, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while True:
        missing = player.missing()
        if not missing:
            return
        if time.monotonic() > deadline:
            raise PlayError(f'not ready after {timeout_s:g} s: ' + '; '.join(missing))
        _spin(executor, _SPIN_S)


def _wait_estimate(player: Player, executor, stamp_ns: int, step: int, timeout_s: float,
                   progress) -> None:
    if stamp_ns in player.received:
        return
    deadline = time.monotonic() + timeout_s
    while stamp_ns not in player.received:
        now = time.monotonic()
        if now > deadline:
            hint = '' if player.estimates else (
                ' (an observer estimates each stamp once: restart it for another play)')
            raise PlayError(f'no estimate stamped {ns_to_s(stamp_ns):.4f} s (step {step}) on '
                            f'{player.node.resolve_topic_name(ESTIMATE)} within '
                            f'{timeout_s:g} s{hint}')
        _spin(executor, min(_SPIN_S, deadline - now))
        progress.report(step, len(player.estimates))


class _Pacer:
    """Hold each step until its due time (rate mode); drain the estimates meanwhile."""

    DRAIN_PERIOD_S = 0.01

    def __init__(self, executor, player: Player, progress):
        self.executor, self.player, self.progress = executor, player, progress
        self.last_spin = time.monotonic()

    def wait_until(self, due: float, step: int) -> None:
        """Spin until the monotonic time ``due``; behind time, spin only every 10 ms."""
        now = time.monotonic()
        if now >= due and now - self.last_spin < self.DRAIN_PERIOD_S:
            return   # a spin costs about 0.1 ms: behind time, publish first
        while True:
            _spin(self.executor, max(0.0, min(_SPIN_S, due - now)))
            now = self.last_spin = time.monotonic()
            self.progress.report(step, len(self.player.estimates))
            if now >= due:
                return


def _wait_last_estimates(player: Player, executor, steps: Steps, timeout_s: float) -> None:
    """Spin until both outputs hold the estimate of the last measured step, or timeout."""
    measured = [stamp for stamp, m in zip(steps.stamp_ns, steps.measured) if m]
    if not measured:
        return
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and not all(
            measured[-1] in by_stamp for by_stamp in player.raw_estimates.values()):
        _spin(executor, _SPIN_S)


def write_play_bag(src, dst, player: Player, rate) -> dict:
    """
    Write ``dst``: ``src``'s topics, its estimates under recorded/..., the live ones.

    Every name in ``src``'s namespace (that of its run_info), wherever the play went.
    """
    import yaml

    from ..bag import BagWriter
    from .bagdata import namespace_of, topic_of
    from .replay import RECORDED_PREFIX

    src_bag = reader.open_bag(src)
    ns = namespace_of(src)
    estimates = {topic_of(src, name, ns): name for name in player.raw_estimates}
    custom = dict(src_bag.custom_data)
    custom['flexjoint_ros.play'] = yaml.safe_dump({
        'source': str(src), 'mode': 'lockstep' if rate is None else f'rate {rate:g}',
        'estimates': 'live observer (its tuning is not in this bag)'})
    counts = {}
    with BagWriter(dst, custom) as out:
        for name, msgtype in src_bag.topics.items():
            target = (topic_of(src, RECORDED_PREFIX + estimates[name], ns)
                      if name in estimates else name)
            conn = out.add_topic(target, msgtype)
            raw = src_bag.raw_messages(name)
            for i in np.argsort(raw.log_time_ns, kind='stable'):
                out.write_raw(conn, int(raw.log_time_ns[i]), raw.message(i))
            counts[target] = len(raw.length)
        for name, by_stamp in player.raw_estimates.items():
            target = topic_of(src, name, ns)
            conn = out.add_topic(target, src_bag.topics.get(target) or (
                'sensor_msgs/msg/JointState' if name == ESTIMATE
                else 'geometry_msgs/msg/WrenchStamped'))
            for stamp in sorted(by_stamp):
                out.write_raw(conn, stamp, by_stamp[stamp])
            counts[target] = len(by_stamp)
    return counts


def play(bag, names=None, rate: float = None, domain_id: int = None,
         timeout_s: float = DEFAULT_TIMEOUT_S, stream=sys.stderr,
         observer: str = OBSERVER, out=None, namespace: str = None) -> dict:
    """
    Play ``bag`` to a live observer; return what was played.

    Lockstep unless ``rate`` (x real time) is given. ``domain_id`` None: the
    environment's ROS_DOMAIN_ID. ``namespace`` None: the bag's (its run_info's).
    Raises PlayError (naming the topic) when the observer is not ready or an
    estimate does not come within ``timeout_s`` (steady clock), ValueError for a
    bad bag or argument. The result:
    ``steps``, ``messages`` ({topic: count}), ``estimates`` (stamps received
    on observer/joint_states, in arrival order), ``ready_s``, ``play_s`` (wall
    time of the steps), ``nominal_s`` (sim time span / rate, or None), ``unacked``
    (topics with samples not acknowledged at the end, rate mode), ``out`` (the
    new bag's {topic: count}, if ``out`` was given).
    """
    if out is not None and Path(out).exists():
        raise ValueError(f'--out {out} exists; choose another --out')
    if rate is not None and not (math.isfinite(rate) and rate > 0.0):
        raise ValueError(f'--rate must be a positive number, got {rate!r}')
    if not timeout_s > 0.0:
        raise ValueError(f'--timeout must be > 0, got {timeout_s!r}')
    steps = load_steps(bag, names)
    if namespace is None:
        from .bagdata import namespace_of
        namespace = namespace_of(bag)
    namespace = topics.namespace(namespace)
    if rate is None and MEASUREMENT not in steps.types:
        raise ValueError(f'lockstep waits for the estimate of each {MEASUREMENT} message: '
                         'play that topic too, or give --rate')
    for type_name in steps.types.values():
        message_class(type_name)
    context = Context()
    if domain_id is None:
        rclpy.init(context=context)
    else:
        rclpy.init(context=context, domain_id=int(domain_id))
    player = executor = None
    try:
        executor = make_executor(context)
        player = Player(context, steps.types, observer, namespace)
        executor.add_node(player.node)
        if stream is not None:
            mode = f'rate {rate:g}' if rate is not None else 'lockstep'
            print(f'flexjoint play: {len(steps)} steps of '
                  f'{", ".join(player.node.resolve_topic_name(t) for t in steps.types)} '
                  f'({mode}, ROS_DOMAIN_ID={context.get_domain_id()})',
                  file=stream, flush=True)
        started = time.monotonic()
        _wait_ready(player, executor, timeout_s)
        ready_s = time.monotonic() - started
        progress = _Progress(steps, stream)
        t0_ns = steps.stamp_ns[0]
        pacer = _Pacer(executor, player, progress)
        play_start = time.monotonic()
        for k, (stamp_ns, messages) in enumerate(zip(steps.stamp_ns, steps.messages)):
            if rate is not None:
                pacer.wait_until(play_start + ns_to_s(stamp_ns - t0_ns) / rate, k)
            player.publish_step(stamp_ns, messages)
            if rate is None and steps.measured[k]:
                _wait_estimate(player, executor, stamp_ns, k, timeout_s, progress)
            progress.report(k + 1, len(player.estimates))
        play_s = time.monotonic() - play_start
        progress.report(len(steps), len(player.estimates), force=True)
        unacked = player.unacked(executor, timeout_s) if rate is not None else []
        if unacked and stream is not None:
            print(f'flexjoint play: warning: {", ".join(unacked)}: not every sample '
                  f'acknowledged within {timeout_s:g} s', file=stream, flush=True)
        span_s = ns_to_s(steps.stamp_ns[-1] - t0_ns)
        if out is not None:
            # the last estimates (the wrench after the joint state) may still be on their way
            _wait_last_estimates(player, executor, steps, timeout_s)
        written = write_play_bag(bag, out, player, rate) if out is not None else None
        return {'out': written, 'steps': len(steps), 'messages': dict(steps.counts),
                'estimates': list(player.estimates), 'ready_s': ready_s, 'play_s': play_s,
                'nominal_s': span_s / rate if rate is not None else None,
                'unacked': unacked}
    except Exception:
        if not context.ok():   # SIGINT: rclpy shut the context down under a publish
            raise KeyboardInterrupt from None
        raise
    finally:
        if executor is not None:
            executor.shutdown()
        if player is not None:
            player.destroy()
        rclpy.try_shutdown(context=context)
