"""
Only the step a reader expects reaches the physics.

The gate alone (a property: whatever else arrives, the accepted stream is the
graph's), then each lockstep reader fed well-formed messages with wrong stamps
before and between the real ones: its answers stay those of the core.
"""

import math
import struct

from conftest import spin_for, spin_until
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from hypothesis import given, settings, strategies as st
import numpy as np
import pytest
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from test_nodes import _controller_io, DT_NS, DT_S, MODEL, NAMES, SCENARIO, wait_ready

from flexjoint_ros.core.encoder import EncoderQuantizer
from flexjoint_ros.core.milling import MillingModel
from flexjoint_ros.core.robot import inverse_kinematics
from flexjoint_ros.core.simulation import tool_point
from flexjoint_ros.core.timebase import ns_to_s
from flexjoint_ros.core.trajectory import joint_reference
from flexjoint_ros.nodes.encoder_quantizer import EncoderQuantizerNode
from flexjoint_ros.nodes.observer import ObserverNode
from flexjoint_ros.nodes.process_force import ProcessForceNode
from flexjoint_ros.ros import lockstep, qos, topics
from flexjoint_ros.ros.convert import joint_state, stamp_to_ns, wrench
from flexjoint_ros.ros.lockstep import StepGate
from flexjoint_ros.ros.wire import JointStateCodec

CODEC = JointStateCodec(NAMES)
PERIOD_NS = 100_000


def message(stamp_ns: int, value: float = 0.0) -> bytes:
    return CODEC.encode(stamp_ns, (value, 0.0), (0.0, 0.0), (0.0, 0.0))


# -- the gate ------------------------------------------------------------------------------

def test_gate_takes_the_next_stamp_once_and_names_everything_else():
    gate = StepGate(PERIOD_NS)
    assert gate.classify(PERIOD_NS, message(PERIOD_NS)) == lockstep.FUTURE
    assert gate.classify(0, message(0)) == lockstep.NEXT
    assert gate.classify(0, message(0)) == lockstep.REPEAT
    assert gate.classify(0, message(0, 1.0)) == lockstep.CONFLICTING_REPEAT
    assert gate.classify(-PERIOD_NS, message(-PERIOD_NS)) == lockstep.PAST
    assert gate.classify(PERIOD_NS, message(PERIOD_NS)) == lockstep.NEXT
    assert gate.classify(0, message(0)) == lockstep.PAST
    gate.stop()
    assert gate.classify(PERIOD_NS, message(PERIOD_NS)) == lockstep.REPEAT
    assert gate.classify(2 * PERIOD_NS, message(2 * PERIOD_NS)) == lockstep.NOT_RUNNING
    waiting = StepGate(PERIOD_NS, running=False)
    assert waiting.classify(0, message(0)) == lockstep.NOT_RUNNING
    waiting.start(0)
    assert waiting.classify(0, message(0)) == lockstep.NEXT


# A foreign message: any stamp with content no real step has (value -1), or a real step's
# exact bytes again (a resend).
foreign = st.one_of(
    st.builds(lambda k: (k * PERIOD_NS, -1.0), st.integers(-5, 60)),
    st.builds(lambda ns: (ns, -1.0), st.integers(-10**12, 10**12)),
)


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 40), foreign), max_size=60),
       st.lists(st.integers(0, 39), max_size=20))
def test_gate_passes_the_real_stream_whatever_is_mixed_in(injected, resent):
    """
    Real steps 0..39 in order, foreign messages and resends anywhere: 40 taken, in order.

    Except a foreign message stamped exactly as the step expected at its arrival: no
    stamp rule can tell it from the real one (rclpy gives no publisher id), so it is
    not generated; docs/interfaces.md states the limit.
    """
    n = 40
    arrivals = []
    for k in range(n):
        arrivals += [(ns, value) for at, (ns, value) in injected
                     if at == k and ns != k * PERIOD_NS]
        arrivals.append((k * PERIOD_NS, float(k)))
        arrivals += [(k * PERIOD_NS, float(k))] * resent.count(k)
    gate = StepGate(PERIOD_NS)
    taken = []
    for ns, value in arrivals:
        verdict = gate.classify(ns, message(ns, value))
        assert verdict in lockstep.CATEGORIES + (lockstep.NEXT, lockstep.REPEAT)
        if verdict == lockstep.NEXT:
            taken.append((ns, value))
        if value == -1.0:
            assert verdict not in (lockstep.NEXT, lockstep.REPEAT), (ns, verdict)
    assert taken == [(k * PERIOD_NS, float(k)) for k in range(n)]


# -- the lockstep readers ------------------------------------------------------------------

def wrong_stamps(k: int) -> list:
    """Well-formed wrong stamps around step k: past, last, future, far future, off-period."""
    return [s for s in ((k - 2) * DT_NS, (k - 1) * DT_NS, (k + 1) * DT_NS, (k + 7) * DT_NS,
                        100 * 10**9, k * DT_NS + 1) if s >= 0]


def test_process_force_answers_only_the_expected_step(make_node, probe, executor):
    """A foreign state stamped t_k+7 gets no wrench: only the expected step is answered."""
    node = make_node(ProcessForceNode, 'expected_subscribers:=[process_force/wrench=1]')
    states = probe.publisher(JointState, topics.PLANT_JOINT_STATES)
    wrenches = probe.inbox(WrenchStamped, topics.PROCESS_WRENCH)
    ready = probe.inbox(String, topics.READY, qos.READY)
    wait_ready(executor, ready, 'process_force')
    milling = MillingModel(SCENARIO.milling, SCENARIO.workpiece)
    in_cut = inverse_kinematics(MODEL, 0.45, 0.0, 1)
    feed = (0.05, -0.1)
    for k in range(3):
        for stamp_ns in wrong_stamps(k):
            # another pose: were it used, the force would differ
            states.publish(joint_state(stamp_ns, NAMES, (in_cut[0] + 0.01, in_cut[1]), feed,
                                       (0.0, 0.0)))
        states.publish(joint_state(k * DT_NS, NAMES, in_cut, feed, (0.0, 0.0)))
        assert spin_until(executor, lambda: len(wrenches) == k + 1), f'no wrench for {k}'
    spin_for(executor, 0.2)
    assert [stamp_to_ns(m.header.stamp) for m in wrenches] == [0, DT_NS, 2 * DT_NS]
    expected = milling.force(*tool_point(MODEL, in_cut, feed))
    assert {(m.wrench.force.x, m.wrench.force.y) for m in wrenches} == {expected}
    counts = {category: n for (_, category), n in node.drops.counts.items()}
    assert counts == {'past': 1, 'conflicting_repeat': 2, 'future': 9, 'off_period': 3}


def test_encoder_is_not_locked_by_a_future_stamp_before_the_first_step(
        make_node, probe, executor):
    """A first message stamped 100 s is not the encoder's start: step 0 still is."""
    make_node(EncoderQuantizerNode, 'expected_subscribers:=[motor_encoder/joint_states=1]',
              'speed_source:=finite_difference')
    states = probe.publisher(JointState, topics.PLANT_MOTOR_STATES)
    measured = probe.inbox(JointState, topics.ENCODER_JOINT_STATES)
    ready = probe.inbox(String, topics.READY, qos.READY)
    wait_ready(executor, ready, 'encoder_quantizer')
    states.publish(joint_state(100 * 10**9, NAMES, (1.0, 1.0), (0.0, 0.0), (0.0, 0.0)))
    spin_for(executor, 0.1)
    core = EncoderQuantizer(SCENARIO.robot.gear_ratios, 4096, 'finite_difference', True)
    for k in range(4):
        q_m = (0.3 + 1e-3 * k, -1.2 - 2e-3 * k)
        for stamp_ns in wrong_stamps(k):
            states.publish(joint_state(stamp_ns, NAMES, (5.0, 5.0), (0.0, 0.0), (0.0, 0.0)))
        states.publish(joint_state(k * DT_NS, NAMES, q_m, (0.0, 0.0), (0.0, 0.0)))
        assert spin_until(executor, lambda: len(measured) == k + 1), f'no answer to {k}'
        position, speed = core.step(q_m, (0.0, 0.0), DT_S)
        assert tuple(measured[-1].position) == position
        assert tuple(measured[-1].velocity) == speed, 'a wrong stamp stepped the speed filter'


def test_controller_integrators_advance_only_on_the_expected_step(make_node, probe, executor):
    """Wrong stamps, even the last one again with other values, do not step the PI/PID."""
    node, measurements, torques, core = _controller_io(make_node, probe, executor)
    for k in range(5):
        q_ref, qd_ref = joint_reference(MODEL, SCENARIO.path, ns_to_s(k * DT_NS))
        q_m, qd_m = (q_ref[0] + 1e-4 * k, q_ref[1] - 1e-4), (0.01, -0.02 * k)
        for stamp_ns in wrong_stamps(k):
            measurements.publish(joint_state(stamp_ns, NAMES, (1.0, 1.0), (9.0, 9.0),
                                             (0.0, 0.0)))
        measurements.publish(joint_state(k * DT_NS, NAMES, q_m, qd_m, (0.0, 0.0)))
        assert spin_until(executor, lambda: len(torques) == k + 1), f'no torque for {k}'
        assert tuple(torques[-1].effort) == core.step(q_ref, qd_ref, q_m, qd_m, DT_S)
        if k == 2:
            # step 2 again, other values: refused; the same bytes: answered from cache
            measurements.publish(joint_state(k * DT_NS, NAMES, (1.0, 1.0), qd_m, (0.0, 0.0)))
            measurements.publish(joint_state(k * DT_NS, NAMES, q_m, qd_m, (0.0, 0.0)))
            assert spin_until(executor, lambda: len(torques) == k + 2)
            assert torques[-1].effort == torques[-2].effort
            del torques[-1]
    spin_for(executor, 0.2)
    assert len(torques) == 5
    topic = topics.ENCODER_JOINT_STATES
    assert node.drops.counts[(topic, 'conflicting_repeat')] == 4 + 1
    assert node.drops.repeats == {topic: 1}


def test_observer_starts_at_stamp_0_whatever_arrives_first(make_node, probe, executor):
    """A future-stamped measurement that arrives first does not lock the observer onto it."""
    node = make_node(ObserverNode, 'expected_subscribers:=[observer/joint_states=1, '
                     'estimated_wrench=1]')
    measurements = probe.publisher(JointState, topics.ENCODER_JOINT_STATES)
    torques = probe.publisher(JointState, topics.MOTOR_TORQUE)
    estimates = probe.inbox(JointState, topics.OBSERVER_JOINT_STATES)
    probe.inbox(WrenchStamped, topics.ESTIMATED_WRENCH)
    ready = probe.inbox(String, topics.READY, qos.READY)
    wait_ready(executor, ready, 'observer')
    q0 = inverse_kinematics(MODEL, 0.45, -0.26, 1)
    measurements.publish(joint_state(100 * 10**9, NAMES, (1.0, 1.0), (0.0, 0.0), (0.0, 0.0)))
    torques.publish(joint_state(100 * 10**9, NAMES, (1.0, 1.0), (0.0, 0.0), (5.0, 5.0)))
    spin_for(executor, 0.1)
    assert estimates == []
    for k in range(3):
        measurements.publish(joint_state(k * DT_NS, NAMES, q0, (0.0, 0.0), (0.0, 0.0)))
        torques.publish(joint_state(k * DT_NS, NAMES, q0, (0.0, 0.0), (0.0, 0.0)))
        assert spin_until(executor, lambda: len(estimates) == k + 1)
    assert [stamp_to_ns(m.header.stamp) for m in estimates] == [0, DT_NS, 2 * DT_NS]
    # at rest with no torque the estimate stays at the measured pose
    assert np.allclose([m.position for m in estimates], [q0] * 3, atol=1e-12)
    assert not any(math.isnan(v) for m in estimates for v in m.position)
    assert node.drops.counts == {(topics.ENCODER_JOINT_STATES, 'future'): 1,
                                 (topics.MOTOR_TORQUE, 'future'): 1}


@pytest.mark.parametrize('flood', [300])
def test_diagnostics_stay_bounded_under_a_flood(make_node, probe, executor, flood):
    """Keys by topic and category: a flood of distinct bad stamps adds no key."""
    node = make_node(ProcessForceNode, 'expected_subscribers:=[process_force/wrench=1]')
    states = probe.publisher(JointState, topics.PLANT_JOINT_STATES)
    diagnostics = probe.inbox(DiagnosticArray, topics.DIAGNOSTICS, 10)
    probe.inbox(WrenchStamped, topics.PROCESS_WRENCH)
    ready = probe.inbox(String, topics.READY, qos.READY)
    wait_ready(executor, ready, 'process_force')
    for i in range(flood):
        states.publish(joint_state((1000 + i) * DT_NS + i % 2, NAMES, (0.0, 1.0), (0.0, 0.0),
                                   (0.0, 0.0)))
        # the lockstep reader's queue is 10 deep: let it take what was sent
        assert spin_until(executor, lambda: node.drops.total == i + 1)
    assert len(node.drops.counts) == 2
    node.drops.publish()
    assert spin_until(executor, lambda: any(
        s.values[0].value == str(flood) for m in diagnostics for s in m.status))
    status = [s for m in diagnostics for s in m.status][-1]
    assert len(status.values) == 3   # dropped_total and the two categories


def test_a_non_finite_torque_marks_a_wrench_as_not_the_graphs():
    """An injected wrench with a finite force and a NaN torque was taken as the force."""
    from flexjoint_ros.codec import MessageError
    from flexjoint_ros.ros.wire import WrenchCodec
    codec = WrenchCodec('tool0')
    good = codec.encode(DT_NS, (1.0, 2.0))
    assert codec.decode(good) == (DT_NS, (1.0, 2.0))
    # the torque's y component is the second-to-last float64 of the fixed layout
    bad = bytearray(good)
    bad[-16:-8] = struct.pack('<d', math.nan)
    with pytest.raises(MessageError, match='torque'):
        codec.decode(bytes(bad))
    message = wrench(DT_NS, (1.0, 2.0), 'tool0')
    message.wrench.torque.z = math.inf
    with pytest.raises(MessageError, match='torque'):
        codec.decode(serialize_message(message))


def test_a_foreign_publisher_does_not_make_a_reader_ready_before_the_graph_writer(
        context, executor):
    """
    A reader told its graph writer waits for that writer, whatever else publishes there.

    A reliable volatile reader that matches a writer only after the writer has sent
    takes nothing of what was sent: under load the recorder once matched the process
    force's writer 0.2 s after step 0, counted the injector's publisher as "a
    publisher", was ready, and lost steps 0 to 2 of /process_force/wrench for good
    (the bag short by every sample, exit 1). The rule without ``writers`` is shown
    ready on the foreign publisher alone, the one with it not, until the named writer
    is matched; a best-effort publisher (it never matches a reliable reader) is not
    waited for.
    """
    topic = '/' + topics.PLANT_JOINT_STATES
    reader = rclpy.create_node('readiness_reader', context=context)
    foreign = rclpy.create_node('flexjoint_injector', context=context)
    for node in (reader, foreign):
        executor.add_node(node)
    sub = reader.create_subscription(JointState, topic, lambda _: None, qos.DEEP, raw=True)
    at_ready = []
    named = lockstep.Readiness(reader, {}, {topic: sub}, writers={topic: '/plant_simulator'},
                               on_ready=lambda: at_ready.append(sub.get_publisher_count()))
    anyone = lockstep.Readiness(reader, {}, {topic: sub})
    foreign.create_publisher(JointState, topic, qos.DEEP)
    best_effort = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
    foreign.create_publisher(JointState, topic, best_effort)
    assert spin_until(executor, lambda: sub.get_publisher_count() >= 1
                      and len(reader.get_publishers_info_by_topic(topic)) == 2, 30.0)
    named.check()
    anyone.check()
    assert anyone.ready                  # the old rule: any publisher will do
    assert not named.ready
    assert named.missing() == [f'{topic}: no publisher from /plant_simulator']

    writer = rclpy.create_node('plant_simulator', context=context)
    executor.add_node(writer)
    writer.create_publisher(JointState, topic, qos.DEEP)
    assert spin_until(executor, lambda: named.ready, 30.0), named.missing()
    assert at_ready == [2]               # the foreign reliable one and the graph's: matched
    for node in (reader, foreign, writer):
        executor.remove_node(node)
        node.destroy_node()
