"""
One process of the bare ring of bench/graph_speed.py: the graph's traffic without its work.

``python ring_node.py ROLE STEPS`` with ROLE one of plant, encoder, controller, force,
observer, recorder. The ring has the graph's topology, topic names, message types, QoS
(flexjoint_ros.ros.qos, as the nodes use it), executor (flexjoint_ros.ros.spin.make_executor
spun with ``spin_once(timeout_sec=0.1)`` like every node) and lockstep rule, and no
physics: every answer is a copy of what it answers.

- plant publishes plant/joint_states and plant/motor_states stamped t_k (and /clock every
  10 steps), waits for axis_controller/motor_torque and process_force/wrench stamped t_k,
  then publishes step k + 1; like the plant node, it publishes the current step again
  after 0.5 s (steady clock) without both replies, and ignores replies to older steps;
- encoder answers motor_states with motor_encoder/joint_states, controller answers those
  with motor_torque, force answers joint_states with a WrenchStamped;
- observer takes the measurement of step k and the torque of step k - 1 (as the node does,
  skipping steps it has estimated) and publishes observer/joint_states and
  estimated_wrench;
- recorder subscribes the 8 recorded data topics raw and counts each step once (the stamp
  read from the bytes, as the recorder node does);
- visualizer (niced by 10, as the runner starts it) reads plant/joint_states,
  observer/joint_states, process_force/wrench and estimated_wrench best effort and deep,
  like the visualizer node, and keeps nothing; the controller also reads both wrench
  topics (the axis controller reads them in every correction mode, through their gates).

``FJB_RING_TRAFFIC=bare`` leaves out the visualizer's and the controller's wrench readers:
the ring as it was before the graph had them (six processes, 14 deliveries a step against
the graph's 20), for comparisons with figures measured then.

Start on discovery: each node publishes its name on flexjoint/ready (latched) once its
endpoints are matched (flexjoint_ros.ros.lockstep.Readiness, the graph's own check); the
plant starts when all five are ready and its own publishers are matched. The plant prints
one JSON line ``{"role": "plant", "steps": N, "elapsed_s": S, "resends": R}`` (steady
clock, from just before step 0 is published to the arrival of the last replies), and
``{"role": "plant", "progress": K, "elapsed_s": S}`` at every 1000th step before; the
recorder prints ``{"role": "recorder", "counts": {...}}`` once every topic holds its count.
Both then spin on until SIGINT.
"""

import faulthandler
import json
import math
import os
import signal
import struct
import sys
import time

from builtin_interfaces.msg import Time
from geometry_msgs.msg import WrenchStamped
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from flexjoint_ros.codec import stamp_ns as raw_stamp_ns
from flexjoint_ros.ros import qos, topics
from flexjoint_ros.ros.lockstep import Readiness
from flexjoint_ros.ros.spin import make_executor

# the graph's traffic (default), or the ring before the visualizer and the controller's
# wrench readers ('bare')
BARE = os.environ.get('FJB_RING_TRAFFIC', 'graph') == 'bare'
ROLES = ('plant', 'encoder', 'controller', 'force', 'observer', 'recorder') + (
    () if BARE else ('visualizer',))
NAMES = ['joint1', 'joint2']
DT_NS = 100_000
CLOCK_EVERY = 10
FRAME = topics.TOOL_FRAME
SPIN_TIMEOUT_S = 0.1
RESEND_AFTER_S = 0.5
PROGRESS_EVERY = 1000
# The graph's profiles: lockstep readers STEP; publishers and the observer's and recorder's
# readers the deep profile (qos.DEEP; qos.KEEP_ALL in versions before it).
STEP = qos.STEP
DEEP = getattr(qos, 'DEEP', None) or getattr(qos, 'KEEP_ALL')
# Like the graph (flexjoint_ros/ros/wire.py), every per-step message is CDR bytes in and
# out (raw subscriptions, publish(bytes)); FJB_RING_RAW=0 uses rclpy message objects.
RAW = os.environ.get('FJB_RING_RAW', '1') == '1'
_STAMP = struct.Struct('<iI')
_PAIR = struct.Struct('<2d')


def _templates():
    js = JointState()
    js.name = NAMES
    js.position, js.velocity, js.effort = [1.5, 1.5], [2.5, 2.5], [3.5, 3.5]
    data = serialize_message(js)
    pairs = [data.index(struct.pack('<2d', v, v)) for v in (1.5, 2.5, 3.5)]
    return data, pairs, serialize_message(wrench_of(Time(), 0.0, 0.0))


def stamped(template: bytes, stamp_bytes: bytes) -> bytes:
    """Return a template message with its stamp (8 bytes after the CDR header) replaced."""
    return template[:4] + stamp_bytes + template[12:]


def stamp_of(k: int) -> Time:
    ns = k * DT_NS
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def ns_of(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def copy_state(msg, effort=None) -> JointState:
    out = JointState()
    out.header.stamp = msg.header.stamp
    out.name = NAMES
    out.position = msg.position
    out.velocity = msg.velocity
    out.effort = msg.effort if effort is None else effort
    return out


def wrench_of(stamp, x: float, y: float) -> WrenchStamped:
    out = WrenchStamped()
    out.header.stamp = stamp
    out.header.frame_id = FRAME
    out.wrench.force.x = x
    out.wrench.force.y = y
    return out


def emit(record: dict) -> None:
    print(json.dumps(record), flush=True)


class Plant:
    def __init__(self, node, steps: int):
        self.node = node
        self.steps = steps
        self.k = 0
        self.torque = self.wrench = False
        self.started = self.done = False
        self.ready = set()
        self.resends = 0
        self.published = 0.0
        self.js_template, self.pairs, _ = _templates()
        self.js_pub = node.create_publisher(JointState, topics.PLANT_JOINT_STATES, DEEP)
        self.ms_pub = node.create_publisher(JointState, topics.PLANT_MOTOR_STATES, DEEP)
        self.clock_pub = node.create_publisher(ClockMsg, topics.CLOCK, DEEP)
        self.torque_sub = node.create_subscription(JointState, topics.MOTOR_TORQUE,
                                                   self.on_torque, STEP, raw=RAW)
        self.wrench_sub = node.create_subscription(WrenchStamped, topics.PROCESS_WRENCH,
                                                   self.on_wrench, STEP, raw=RAW)
        node.create_subscription(String, topics.READY, lambda m: self.ready.add(m.data),
                                 qos.READY)
        # the plant node's watchdog: start on discovery, resend a step without replies
        node.create_timer(0.02, self.watchdog, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def watchdog(self) -> None:
        if self.done:
            return
        if self.started:
            if time.monotonic() - self.published > RESEND_AFTER_S:
                self.resends += 1
                print(f'ring plant: no reply for step {self.k} after {RESEND_AFTER_S:g} s: '
                      f'publishing it again', file=sys.stderr, flush=True)
                self.publish_step()
            return
        if len(self.ready) < len(ROLES) - 1:
            return
        if self.js_pub.get_subscription_count() < 2 or self.ms_pub.get_subscription_count() < 2 \
                or self.clock_pub.get_subscription_count() < 1 \
                or self.torque_sub.get_publisher_count() < 1 \
                or self.wrench_sub.get_publisher_count() < 1:
            return
        self.started = True
        self.t0 = time.monotonic()
        self.publish_step()

    def publish_step(self) -> None:
        k = self.k
        stamp = stamp_of(k)
        if k % CLOCK_EVERY == 0:
            self.clock_pub.publish(ClockMsg(clock=stamp))
        v = float(k)
        if RAW:
            data = bytearray(self.js_template)
            _STAMP.pack_into(data, 4, stamp.sec, stamp.nanosec)
            for offset in self.pairs:
                _PAIR.pack_into(data, offset, v, v)
            data = bytes(data)
            self.js_pub.publish(data)
            self.ms_pub.publish(data)
            self.published = time.monotonic()
            return
        # two messages, as the graph's plant builds two
        for pub in (self.js_pub, self.ms_pub):
            msg = JointState()
            msg.header.stamp = stamp
            msg.name = NAMES
            msg.position = [v, v]
            msg.velocity = [v, v]
            msg.effort = [v, v]
            pub.publish(msg)
        self.published = time.monotonic()

    def status(self) -> dict:
        return {'k': self.k, 'started': self.started, 'done': self.done,
                'torque': self.torque, 'wrench': self.wrench, 'resends': self.resends,
                'matched': [self.js_pub.get_subscription_count(),
                            self.ms_pub.get_subscription_count(),
                            self.torque_sub.get_publisher_count(),
                            self.wrench_sub.get_publisher_count()]}

    def current(self, msg) -> bool:
        stamp_ns = raw_stamp_ns(msg) if RAW else ns_of(msg.header.stamp)
        return self.started and not self.done and stamp_ns == self.k * DT_NS

    def on_torque(self, msg) -> None:
        if self.current(msg):
            self.torque = True
            self.advance()

    def on_wrench(self, msg) -> None:
        if self.current(msg):
            self.wrench = True
            self.advance()

    def advance(self) -> None:
        if not (self.torque and self.wrench):
            return
        self.torque = self.wrench = False
        if self.k == self.steps - 1:
            self.done = True
            emit({'role': 'plant', 'steps': self.steps,
                  'elapsed_s': time.monotonic() - self.t0, 'resends': self.resends})
            return
        self.k += 1
        if self.k % PROGRESS_EVERY == 0:
            emit({'role': 'plant', 'progress': self.k, 'elapsed_s': time.monotonic() - self.t0})
        self.publish_step()


class Answer:
    """Answer every message of one lockstep topic with a copy (encoder, controller, force)."""

    IN = OUT = OUT_TYPE = None
    SUBSCRIBERS = 0

    READS = ()         # other topics read and dropped (the controller's wrench readers)

    def __init__(self, node, steps: int):
        self.received = 0
        self.pub = node.create_publisher(self.OUT_TYPE, self.OUT, DEEP)
        self.sub = node.create_subscription(JointState, self.IN, self.on_state, STEP, raw=RAW)
        self.wrench_template = _templates()[2]
        subs = {self.IN: self.sub}
        for topic in () if BARE else self.READS:
            subs[topic] = node.create_subscription(WrenchStamped, topic, self.on_read, DEEP,
                                                   raw=RAW)
        Readiness(node, {self.OUT: (self.pub, self.subscribers())}, subs)

    @classmethod
    def subscribers(cls) -> int:
        return cls.SUBSCRIBERS

    def on_read(self, msg) -> None:
        self.read_stamp_ns = raw_stamp_ns(msg) if RAW else ns_of(msg.header.stamp)

    def status(self) -> dict:
        return {'received': self.received, 'matched': [self.sub.get_publisher_count(),
                                                       self.pub.get_subscription_count()]}

    def on_state(self, msg) -> None:
        self.received += 1
        self.pub.publish(self.answer_raw(msg) if RAW else self.answer(msg))

    def answer_raw(self, data: bytes) -> bytes:
        return data   # the same layout: a JointState answers a JointState


class Encoder(Answer):
    IN, OUT, OUT_TYPE, SUBSCRIBERS = (topics.PLANT_MOTOR_STATES, topics.ENCODER_JOINT_STATES,
                                      JointState, 3)

    def answer(self, msg):
        return copy_state(msg, [0.0, 0.0])


class Controller(Answer):
    IN, OUT, OUT_TYPE, SUBSCRIBERS = (topics.ENCODER_JOINT_STATES, topics.MOTOR_TORQUE,
                                      JointState, 3)
    READS = (topics.PROCESS_WRENCH, topics.ESTIMATED_WRENCH)

    def answer(self, msg):
        return copy_state(msg)


class Force(Answer):
    IN, OUT, OUT_TYPE, SUBSCRIBERS = (topics.PLANT_JOINT_STATES, topics.PROCESS_WRENCH,
                                      WrenchStamped, 2)

    @classmethod
    def subscribers(cls) -> int:
        return cls.SUBSCRIBERS + (0 if BARE else 1)   # and the controller

    def answer(self, msg):
        return wrench_of(msg.header.stamp, msg.position[0], msg.position[1])

    def answer_raw(self, data: bytes) -> bytes:
        return stamped(self.wrench_template, data[4:12])


class Observer:
    """Estimate of step k from the measurement of k and the torque of k - 1, like the node."""

    def __init__(self, node, steps: int):
        self.est_pub = node.create_publisher(JointState, topics.OBSERVER_JOINT_STATES, DEEP)
        self.wrench_pub = node.create_publisher(WrenchStamped, topics.ESTIMATED_WRENCH, DEEP)
        meas = node.create_subscription(JointState, topics.ENCODER_JOINT_STATES,
                                        self.on_measurement, DEEP, raw=RAW)
        torque = node.create_subscription(JointState, topics.MOTOR_TORQUE, self.on_torque,
                                          DEEP, raw=RAW)
        self.wrench_template = _templates()[2]
        Readiness(node, {topics.OBSERVER_JOINT_STATES: (self.est_pub, 1),
                         topics.ESTIMATED_WRENCH: (self.wrench_pub, 1 if BARE else 2)},
                  {topics.ENCODER_JOINT_STATES: meas, topics.MOTOR_TORQUE: torque})
        self.measurements = {}
        self.torques = {}
        self.next_ns = None

    def status(self) -> dict:
        return {'next_ns': self.next_ns, 'pending_measurements': len(self.measurements),
                'pending_torques': len(self.torques)}

    def done(self, stamp_ns: int) -> bool:
        return self.next_ns is not None and stamp_ns < self.next_ns

    def on_measurement(self, msg) -> None:
        stamp_ns = raw_stamp_ns(msg) if RAW else ns_of(msg.header.stamp)
        if not self.done(stamp_ns):
            self.measurements[stamp_ns] = msg
            self.advance()

    def on_torque(self, msg) -> None:
        stamp_ns = raw_stamp_ns(msg) if RAW else ns_of(msg.header.stamp)
        if not self.done(stamp_ns + DT_NS):
            self.torques[stamp_ns] = msg
            self.advance()

    def advance(self) -> None:
        while self.measurements:
            stamp_ns = min(self.measurements) if self.next_ns is None else self.next_ns
            if stamp_ns not in self.measurements:
                return
            if self.next_ns is not None and self.torques.pop(stamp_ns - DT_NS, None) is None:
                return
            msg = self.measurements.pop(stamp_ns)
            self.next_ns = stamp_ns + DT_NS
            if RAW:
                self.est_pub.publish(msg)
                self.wrench_pub.publish(stamped(self.wrench_template, msg[4:12]))
                continue
            self.est_pub.publish(copy_state(msg))
            self.wrench_pub.publish(wrench_of(msg.header.stamp, msg.position[0],
                                              msg.position[1]))


class Recorder:
    """Count the 8 recorded data topics (raw), each step once; report when all are complete."""

    TOPICS = ((topics.CLOCK, ClockMsg),
              (topics.PLANT_JOINT_STATES, JointState),
              (topics.PLANT_MOTOR_STATES, JointState),
              (topics.ENCODER_JOINT_STATES, JointState),
              (topics.MOTOR_TORQUE, JointState),
              (topics.PROCESS_WRENCH, WrenchStamped),
              (topics.OBSERVER_JOINT_STATES, JointState),
              (topics.ESTIMATED_WRENCH, WrenchStamped))

    def __init__(self, node, steps: int):
        self.counts = {name: 0 for name, _ in self.TOPICS}
        self.last = {name: -1 for name, _ in self.TOPICS}
        self.raw = {name: 0 for name, _ in self.TOPICS}
        self.expected = {name: steps for name, _ in self.TOPICS}
        self.expected[topics.CLOCK] = math.ceil(steps / CLOCK_EVERY)
        self.bytes = 0
        self.reported = False
        subs = {}
        for name, msgtype in self.TOPICS:
            subs[name] = node.create_subscription(
                msgtype, name, lambda data, n=name: self.on_message(n, data), DEEP, raw=True)
        Readiness(node, {}, subs)

    def status(self) -> dict:
        return {'counts': self.counts, 'raw': self.raw}

    def on_message(self, name: str, data: bytes) -> None:
        self.raw[name] += 1
        stamp_ns = raw_stamp_ns(data)
        if stamp_ns <= self.last[name]:
            return  # a resent step, counted already
        self.last[name] = stamp_ns
        self.counts[name] += 1
        self.bytes += len(data)
        if self.counts[name] == self.expected[name] and not self.reported \
                and self.counts == self.expected:
            self.reported = True
            emit({'role': 'recorder', 'counts': self.counts, 'bytes': self.bytes})


class Visualizer:
    """The visualizer's readers: four per-step topics, best effort and deep; nothing kept."""

    TOPICS = ((topics.PLANT_JOINT_STATES, JointState),
              (topics.OBSERVER_JOINT_STATES, JointState),
              (topics.PROCESS_WRENCH, WrenchStamped),
              (topics.ESTIMATED_WRENCH, WrenchStamped))
    WATCH = QoSProfile(depth=10000, reliability=ReliabilityPolicy.BEST_EFFORT,
                       history=HistoryPolicy.KEEP_LAST)

    def __init__(self, node, steps: int):
        os.nice(10)   # as the runner starts the visualizer node
        self.received = 0
        subs = {name: node.create_subscription(msgtype, name, self.on_message, self.WATCH,
                                               raw=True)
                for name, msgtype in self.TOPICS}
        Readiness(node, {}, subs)

    def status(self) -> dict:
        return {'received': self.received}

    def on_message(self, data: bytes) -> None:
        # the node reads the stamp and decodes only a frame's messages (1 in 200)
        raw_stamp_ns(data)
        self.received += 1


KINDS = dict(zip(ROLES, (Plant, Encoder, Controller, Force, Observer, Recorder, Visualizer)))


def main(argv) -> int:
    if len(argv) != 3 or argv[1] not in KINDS or not argv[2].isdigit():
        print(f'usage: {argv[0]} {{{"|".join(ROLES)}}} STEPS', file=sys.stderr)
        return 2
    role, steps = argv[1], int(argv[2])
    faulthandler.register(signal.SIGUSR1, all_threads=True)  # stacks of a stuck node
    # SIGINT and SIGTERM only end the spin, so the status can still be read (as the
    # recorder node does it)
    stop = []
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda number, frame: stop.append(number))
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node(f'ring_{role}')
    executor = make_executor()
    part = None
    try:
        part = KINDS[role](node, steps)
        executor.add_node(node)
        context = executor.context
        while context.ok() and not stop:
            executor.spin_once(timeout_sec=SPIN_TIMEOUT_S)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:  # noqa: BLE001 - a publish under a SIGINT shutdown raises: clean end
        if rclpy.ok():
            raise
    finally:
        if part is not None:
            print(json.dumps({'role': role, 'status': part.status()}), file=sys.stderr,
                  flush=True)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv))
