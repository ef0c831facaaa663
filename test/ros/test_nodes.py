"""
The graph's nodes, one at a time, with real rclpy against the numpy core.

Each node class is built in-process from the config files on a private
context; a probe node plays the rest of the graph. What a node publishes must
equal what the core computes from the same inputs, bit for bit; bad messages
are dropped, counted and reported on /diagnostics; runtime parameter updates
are applied or refused with the core's reason. The last tests start a node as
a process with a bad parameter and expect exit status 2 naming it.
"""

import copy
from dataclasses import replace
import math
import os
import re
import signal
import subprocess
import sys

from conftest import node_cli_args, spin_for, spin_until
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
import numpy as np
import pytest
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock as ClockMsg
from run_helpers import leased_domain_id, run_node
from sensor_msgs.msg import JointState
from std_msgs.msg import String
import yaml

from flexjoint_ros.core.controller import CascadeController, gains_from_bandwidths
from flexjoint_ros.core.encoder import EncoderQuantizer
from flexjoint_ros.core.milling import MillingModel
from flexjoint_ros.core.observer import HighGainObserver
from flexjoint_ros.core.plant import elastic_torque, step as plant_step
from flexjoint_ros.core.robot import inverse_kinematics, jacobian, RobotModel
from flexjoint_ros.core.simulation import initial_state_of_path, simulate, tool_point
from flexjoint_ros.core.timebase import ns_to_s, period_ns
from flexjoint_ros.core.trajectory import joint_reference
from flexjoint_ros.nodes.axis_controller import AxisControllerNode
from flexjoint_ros.nodes.encoder_quantizer import EncoderQuantizerNode
from flexjoint_ros.nodes.observer import ObserverNode
from flexjoint_ros.nodes.plant_simulator import PlantSimulatorNode
from flexjoint_ros.nodes.process_force import ProcessForceNode
from flexjoint_ros.param_files import load_scenario
from flexjoint_ros.ros import qos, topics, transport
from flexjoint_ros.ros.convert import joint_state, stamp_to_ns, wrench

# One DDS domain per test module (read by rclpy.init), so parallel runs do not cross-talk.
DOMAIN_ID = str(leased_domain_id())
os.environ['ROS_DOMAIN_ID'] = DOMAIN_ID
transport.apply_to_this_process(transport.graph_environment())

SCENARIO = load_scenario()
MODEL = RobotModel(SCENARIO.robot)
DT_NS = period_ns(SCENARIO.control_period_s)
DT_S = ns_to_s(DT_NS)
NAMES = ('joint1', 'joint2')
PROCESS_EXIT_TIMEOUT_S = 20.0


# -- helpers -------------------------------------------------------------------------------

def wait_ready(executor, ready: list, node_name: str) -> None:
    """Spin until ``node_name`` has published its ready flag (its endpoints are matched)."""
    assert spin_until(executor, lambda: node_name in [m.data for m in ready]), \
        f'{node_name} never became ready'


def node_diagnostics(received: list, node_name: str) -> list:
    """Return the DiagnosticStatus entries of ``node_name`` in ``received``."""
    return [s for m in received for s in m.status if s.name == f'flexjoint_ros/{node_name}']


def dropped_total(status) -> int:
    return int({kv.key: kv.value for kv in status.values}['dropped_total'])


def expect_dropped(executor, node, diagnostics: list, outputs: list, publish) -> None:
    """Publish one bad message: no output, one more drop, and /diagnostics reports it."""
    before_drops = node.drops.total
    before_outputs = len(outputs)
    # Past the 0.2 s throttle, a drop is reported at once rather than by the 1 Hz timer.
    spin_for(executor, 0.21)
    publish()
    assert spin_until(executor, lambda: node.drops.total == before_drops + 1)
    assert spin_until(executor, lambda: any(
        dropped_total(s) >= node.drops.total
        for s in node_diagnostics(diagnostics, node.NODE_NAME)), timeout_s=3.0), \
        'no /diagnostics with the drop'
    spin_for(executor, 0.05)
    assert len(outputs) == before_outputs, 'a dropped message was answered'


def positions(msg) -> tuple:
    return tuple(msg.position)


# -- encoder_quantizer ---------------------------------------------------------------------

@pytest.mark.parametrize('speed_source', ['exact', 'finite_difference'])
def test_encoder_quantizer_answers_each_state_and_drops_bad_ones(
        make_node, probe, executor, speed_source):
    node = make_node(EncoderQuantizerNode, 'expected_subscribers:=[motor_encoder/joint_states=1]',
                     f'speed_source:={speed_source}')
    states = probe.publisher(JointState, topics.PLANT_MOTOR_STATES)
    measured = probe.inbox(JointState, topics.ENCODER_JOINT_STATES)
    diagnostics = probe.inbox(DiagnosticArray, topics.DIAGNOSTICS, 10)
    ready = probe.inbox(String, topics.READY, qos.READY)
    wait_ready(executor, ready, 'encoder_quantizer')

    core = EncoderQuantizer(SCENARIO.robot.gear_ratios, 4096, speed_source, True)
    quanta = [2.0 * math.pi / 4096 / n for n in SCENARIO.robot.gear_ratios]
    rng = np.random.default_rng(7)

    def good(k):
        q_m = tuple(float(v) for v in (0.3, -1.2) + rng.uniform(-0.01, 0.01, 2) + 1e-3 * k)
        qd_m = tuple(float(v) for v in rng.uniform(-0.5, 0.5, 2))
        return q_m, qd_m

    def send_and_check(k, q_m, qd_m):
        count = len(measured)
        states.publish(joint_state(k * DT_NS, NAMES, q_m, qd_m, (0.1, -0.2)))
        assert spin_until(executor, lambda: len(measured) == count + 1), f'no answer to {k}'
        msg = measured[-1]
        assert stamp_to_ns(msg.header.stamp) == k * DT_NS
        assert tuple(msg.name) == NAMES
        assert list(msg.effort) == [0.0, 0.0]
        for axis in range(2):
            counts = msg.position[axis] / quanta[axis]
            assert abs(counts - round(counts)) <= 1e-12 * max(abs(counts), 1.0)
            assert abs(msg.position[axis] - q_m[axis]) <= 0.5 * quanta[axis] * (1 + 1e-9)
        expected_position, expected_speed = core.step(q_m, qd_m, DT_S)
        assert positions(msg) == expected_position
        assert tuple(msg.velocity) == expected_speed
        if speed_source == 'exact':
            assert tuple(msg.velocity) == qd_m

    n_good = 20
    for k in range(n_good):
        send_and_check(k, *good(k))
    assert node.drops.counts == {}

    k = n_good
    q_m, qd_m = good(k)
    bad = JointState()
    bad.header.stamp = joint_state(k * DT_NS, NAMES, q_m, qd_m, (0, 0)).header.stamp
    bad.name, bad.position, bad.velocity = list(NAMES), [q_m[0]], list(qd_m)
    bad.effort = [0.0, 0.0]
    expect_dropped(executor, node, diagnostics, measured, lambda: states.publish(bad))
    expect_dropped(executor, node, diagnostics, measured,
                   lambda: states.publish(joint_state(k * DT_NS, ('a', 'b'), q_m, qd_m, (0, 0))))
    expect_dropped(executor, node, diagnostics, measured, lambda: states.publish(
        joint_state(k * DT_NS, NAMES, q_m, (qd_m[0], math.nan), (0, 0))))
    expect_dropped(executor, node, diagnostics, measured, lambda: states.publish(
        joint_state((k + 1) * DT_NS, NAMES, q_m, qd_m, (0, 0))))
    topic = topics.PLANT_MOTOR_STATES
    # counted by fixed category (the detail is in the warning and the status message)
    assert node.drops.counts == {(topic, 'malformed'): 3, (topic, 'future'): 1}
    status = node_diagnostics(diagnostics, 'encoder_quantizer')[-1]
    assert dropped_total(status) == 4
    assert status.message == (f'4 messages dropped; last: {topic} future: stamp '
                              f'{(k + 1) * DT_NS} ns, expected {k * DT_NS} ns')

    # The next good states are answered as if the bad ones had never come.
    send_and_check(k, q_m, qd_m)
    send_and_check(k + 1, *good(k + 1))


# -- axis_controller -----------------------------------------------------------------------

def _controller_io(make_node, probe, executor, *overrides):
    """Start an axis_controller; return (node, measurement publisher, torque inbox, core)."""
    node = make_node(AxisControllerNode, *overrides,
                     'expected_subscribers:=[axis_controller/motor_torque=1]')
    measurements = probe.publisher(JointState, topics.ENCODER_JOINT_STATES)
    torques = probe.inbox(JointState, topics.MOTOR_TORQUE)
    ready = probe.inbox(String, topics.READY, qos.READY)
    wait_ready(executor, ready, 'axis_controller')
    robot = SCENARIO.robot
    core = CascadeController(gains_from_bandwidths(SCENARIO.controller, robot),
                             robot.gear_ratios, robot.torque_constants_nm_per_v)
    return node, measurements, torques, core


def test_axis_controller_matches_the_core_and_takes_runtime_gains(make_node, probe, executor):
    node, measurements, torques, core = _controller_io(make_node, probe, executor)
    robot = SCENARIO.robot
    rng = np.random.default_rng(11)

    def step(k, core_controller):
        stamp_ns = k * DT_NS
        q_ref, qd_ref = joint_reference(MODEL, SCENARIO.path, ns_to_s(stamp_ns))
        q_m = tuple(float(v) for v in np.add(q_ref, rng.uniform(-1e-3, 1e-3, 2)))
        qd_m = tuple(float(v) for v in rng.uniform(-0.05, 0.05, 2))
        count = len(torques)
        measurements.publish(joint_state(stamp_ns, NAMES, q_m, qd_m, (0.0, 0.0)))
        assert spin_until(executor, lambda: len(torques) == count + 1), f'no torque for {k}'
        msg = torques[-1]
        assert stamp_to_ns(msg.header.stamp) == stamp_ns
        assert positions(msg) == q_ref
        assert tuple(msg.velocity) == qd_ref
        return tuple(msg.effort), (q_ref, qd_ref, q_m, qd_m)

    for k in range(50):
        gamma, inputs = step(k, core)
        assert gamma == core.step(*inputs, DT_S), f'step {k}'

    result = node.set_parameters(
        [Parameter('controller.velocity_bandwidth_rad_s', value=[1000.0, 1000.0])])[0]
    assert result.successful, result.reason
    old_gains = copy.deepcopy(core)
    core.set_gains(gains_from_bandwidths(
        replace(SCENARIO.controller, velocity_bandwidth_rad_s=(1000.0, 1000.0)), robot))
    gamma, inputs = step(50, core)
    assert gamma == core.step(*inputs, DT_S)
    assert gamma != old_gains.step(*inputs, DT_S)

    result = node.set_parameters(
        [Parameter('controller.position_bandwidth_rad_s', value=[1200.0, 1200.0])])[0]
    assert not result.successful
    assert 'position_bandwidth_rad_s' in result.reason
    assert list(node.get_parameter('controller.position_bandwidth_rad_s').value) == \
        [600.0, 600.0]

    result = node.set_parameters([Parameter('robot.gear_ratios', value=[100.0, 100.0])])[0]
    assert not result.successful
    assert 'robot.gear_ratios' in result.reason and 'read-only' in result.reason

    # The refused updates changed nothing: the next torque follows the accepted gains.
    gamma, inputs = step(51, core)
    assert gamma == core.step(*inputs, DT_S)
    assert node.drops.counts == {}


def test_axis_controller_waits_for_the_estimate_of_the_same_step(make_node, probe, executor):
    """wait_for_estimate: step k is answered only once the observer's estimate of t_k is in."""
    estimates = probe.publisher(JointState, topics.OBSERVER_JOINT_STATES, qos.DEEP)
    _, measurements, torques, core = _controller_io(make_node, probe, executor,
                                                    'wait_for_estimate:=true')
    for k in range(3):
        stamp_ns = k * DT_NS
        q_ref, qd_ref = joint_reference(MODEL, SCENARIO.path, ns_to_s(stamp_ns))
        q_m, qd_m = (q_ref[0] + 1e-4, q_ref[1] - 1e-4), (0.01, -0.02)
        measurements.publish(joint_state(stamp_ns, NAMES, q_m, qd_m, (0.0, 0.0)))
        spin_for(executor, 0.2)
        assert len(torques) == k, f'step {k} answered before its estimate'
        # an estimate of another step does not release it
        estimates.publish(joint_state(1000 * DT_NS, NAMES, q_m, qd_m, (0.0, 0.0)))
        spin_for(executor, 0.2)
        assert len(torques) == k
        estimates.publish(joint_state(stamp_ns, NAMES, q_m, qd_m, (0.0, 0.0)))
        assert spin_until(executor, lambda: len(torques) == k + 1), f'no torque for {k}'
        msg = torques[-1]
        assert stamp_to_ns(msg.header.stamp) == stamp_ns
        # the paper's control law does not use the estimate: the torque is the core's
        assert tuple(msg.effort) == core.step(q_ref, qd_ref, q_m, qd_m, DT_S)


# -- process_force -------------------------------------------------------------------------

def joint_velocity_for(q: tuple, tool_velocity: tuple) -> tuple:
    """Return qd = J(q)^-1 v."""
    j11, j12, j21, j22 = jacobian(MODEL, *q)
    det = j11 * j22 - j12 * j21
    vx, vy = tool_velocity
    return ((j22 * vx - j12 * vy) / det, (j11 * vy - j21 * vx) / det)


def test_process_force_matches_the_milling_model(make_node, probe, executor):
    node = make_node(ProcessForceNode, 'expected_subscribers:=[process_force/wrench=1]')
    states = probe.publisher(JointState, topics.PLANT_JOINT_STATES)
    wrenches = probe.inbox(WrenchStamped, topics.PROCESS_WRENCH)
    diagnostics = probe.inbox(DiagnosticArray, topics.DIAGNOSTICS, 10)
    ready = probe.inbox(String, topics.READY, qos.READY)
    wait_ready(executor, ready, 'process_force')

    def force_at(k, q, qd):
        count = len(wrenches)
        states.publish(joint_state(k * DT_NS, NAMES, q, qd, (0.0, 0.0)))
        assert spin_until(executor, lambda: len(wrenches) == count + 1), f'no wrench for {k}'
        msg = wrenches[-1]
        assert stamp_to_ns(msg.header.stamp) == k * DT_NS
        assert msg.header.frame_id == 'tool0'
        w = msg.wrench
        assert (w.force.z, w.torque.x, w.torque.y, w.torque.z) == (0.0, 0.0, 0.0, 0.0)
        return (w.force.x, w.force.y)

    milling = MillingModel(SCENARIO.milling, SCENARIO.workpiece)
    in_cut = inverse_kinematics(MODEL, 0.45, 0.0, 1)
    feed = joint_velocity_for(in_cut, (0.0, 0.06))
    force = force_at(0, in_cut, feed)
    assert force == milling.force(*tool_point(MODEL, in_cut, feed))
    assert force[1] == pytest.approx(56.5, abs=0.05)

    outside = inverse_kinematics(MODEL, 0.45, -0.25, 1)
    assert force_at(1, outside, joint_velocity_for(outside, (0.0, 0.06))) == (0.0, 0.0)

    expect_dropped(executor, node, diagnostics, wrenches, lambda: states.publish(
        joint_state(2 * DT_NS, NAMES, in_cut, (math.nan, feed[1]), (0.0, 0.0))))
    assert node.drops.counts == {(topics.PLANT_JOINT_STATES, 'malformed'): 1}

    result = node.set_parameters([Parameter('milling.radial_force_ratio', value=0.5)])[0]
    assert result.successful, result.reason
    harder = MillingModel(replace(SCENARIO.milling, radial_force_ratio=0.5), SCENARIO.workpiece)
    changed = force_at(2, in_cut, feed)
    assert changed == harder.force(*tool_point(MODEL, in_cut, feed))
    assert changed != force

    result = node.set_parameters([Parameter('milling.teeth', value=0)])[0]
    assert not result.successful
    assert 'teeth' in result.reason
    assert force_at(3, in_cut, feed) == changed


# -- observer ------------------------------------------------------------------------------

def observer_events(n: int) -> list:
    """
    Return the arrival order ('m' measurement | 't' torque, step) of ``n`` steps.

    A third in lockstep order, a third with each torque before its measurement,
    a third with measurement k+1 before torque k.
    """
    a, b = n // 3, 2 * n // 3
    events = []
    for k in range(a):
        events += [('m', k), ('t', k)]
    for k in range(a, b):
        events += [('t', k), ('m', k)]
    events.append(('m', b))
    for k in range(b, n - 1):
        events += [('m', k + 1), ('t', k)]
    events.append(('t', n - 1))
    assert sorted(events) == sorted([(kind, k) for k in range(n) for kind in 'mt'])
    return events


def test_observer_matches_the_core_in_any_arrival_order(make_node, probe, executor):
    node = make_node(ObserverNode, 'expected_subscribers:=[observer/joint_states=1, '
                     'estimated_wrench=1]')
    measurements = probe.publisher(JointState, topics.ENCODER_JOINT_STATES)
    torques = probe.publisher(JointState, topics.MOTOR_TORQUE)
    estimates = probe.inbox(JointState, topics.OBSERVER_JOINT_STATES)
    wrenches = probe.inbox(WrenchStamped, topics.ESTIMATED_WRENCH)
    ready = probe.inbox(String, topics.READY, qos.READY)
    wait_ready(executor, ready, 'observer')

    scenario = load_scenario(overrides={'duration_s': 0.02})
    history = simulate(scenario)
    n = len(history)
    assert n == 201
    # One step more of the same run, for the step after a retuning.
    longer = simulate(scenario, n_steps=n + 1)
    assert np.array_equal(longer.est_q[:n], history.est_q)

    def processed(kind, k):
        topic = topics.ENCODER_JOINT_STATES if kind == 'm' else topics.MOTOR_TORQUE
        return node.gates[topic].next_ns > k * DT_NS

    for kind, k in observer_events(n):
        stamp_ns = int(history.stamp_ns[k])
        if kind == 'm':
            measurements.publish(joint_state(stamp_ns, NAMES, history.measured_q_m[k],
                                             history.measured_qd_m[k], (0.0, 0.0)))
        else:
            torques.publish(joint_state(stamp_ns, NAMES, history.q_ref[k], history.qd_ref[k],
                                        history.gamma_m[k]))
        assert spin_until(executor, lambda: processed(kind, k)), f'{kind} {k} not taken'
    assert spin_until(executor, lambda: len(estimates) == n and len(wrenches) == n)

    assert [stamp_to_ns(m.header.stamp) for m in estimates] == history.stamp_ns.tolist()
    assert [stamp_to_ns(m.header.stamp) for m in wrenches] == history.stamp_ns.tolist()
    assert np.array_equal([m.position for m in estimates], history.est_q)
    assert np.array_equal([m.velocity for m in estimates], history.est_qd)
    assert np.array_equal([(m.wrench.force.x, m.wrench.force.y) for m in wrenches],
                          history.est_force)
    assert {m.header.frame_id for m in wrenches} == {'tool0'}
    stiffness = np.asarray(scenario.observer_robot.joint_stiffness_nm_per_rad)
    assert np.array_equal([m.effort for m in estimates],
                          stiffness * (history.measured_q_m - history.est_q))
    # Everything is consumed but the last torque, held for a step that has not come.
    assert len(node.measurements) == 0
    assert list(node.torques) == [tuple(history.gamma_m[-1])]
    assert node.drops.counts == {}

    # The core observer over the same inputs, retuned to a = 1000 after step n-1 with its
    # estimate carried over (the node's documented behaviour).
    model = RobotModel(scenario.observer_robot)
    core = HighGainObserver(scenario.observer, model)
    core.reset(tuple(history.measured_q_m[0]), tuple(history.measured_qd_m[0]))
    for k in range(1, n):
        core.step(tuple(history.measured_q_m[k]), tuple(history.measured_qd_m[k]),
                  tuple(history.gamma_m[k - 1]), DT_S)
    assert node.core.z == core.z
    retuned = HighGainObserver(replace(scenario.observer, a=1000.0), model)
    retuned.z, retuned._previous = core.z, core._previous

    result = node.set_parameters([Parameter('observer.a', value=1000.0)])[0]
    assert result.successful, result.reason
    assert node.core.z == core.z, 'the estimate must carry over a retuning'
    result = node.set_parameters([Parameter('observer.a', value=-1.0)])[0]
    assert not result.successful
    # refused by the descriptor's range (from the core's metadata) before the node's check
    assert re.match(r'Parameter observer\.a out of range', result.reason), result.reason
    assert node.get_parameter('observer.a').value == 1000.0
    # the estimator cannot change at runtime (its state differs): refused with the reason
    result = node.set_parameters([Parameter('observer.method', value='kalman')])[0]
    assert not result.successful
    assert 'observer.method cannot change at runtime' in result.reason, result.reason
    assert node.get_parameter('observer.method').value == 'hgo'

    measurements.publish(joint_state(int(longer.stamp_ns[n]), NAMES, longer.measured_q_m[n],
                                     longer.measured_qd_m[n], (0.0, 0.0)))
    assert spin_until(executor, lambda: len(estimates) == n + 1 and len(wrenches) == n + 1)
    retuned.step(tuple(longer.measured_q_m[n]), tuple(longer.measured_qd_m[n]),
                 tuple(longer.gamma_m[n - 1]), DT_S)
    q_hat, qd_hat, f_hat = retuned.estimate()
    assert positions(estimates[-1]) == q_hat and tuple(estimates[-1].velocity) == qd_hat
    assert (wrenches[-1].wrench.force.x, wrenches[-1].wrench.force.y) == f_hat
    assert q_hat != tuple(longer.est_q[n]), 'the new gain must change the estimate'


# -- plant_simulator -----------------------------------------------------------------------

def plant_probe(probe):
    """Return publishers of the replies and inboxes of everything the plant publishes."""
    return dict(
        torque=probe.publisher(JointState, topics.MOTOR_TORQUE),
        wrench=probe.publisher(WrenchStamped, topics.PROCESS_WRENCH),
        joint_states=probe.inbox(JointState, topics.PLANT_JOINT_STATES),
        motor_states=probe.inbox(JointState, topics.PLANT_MOTOR_STATES),
        clock=probe.inbox(ClockMsg, topics.CLOCK),
        run_state=probe.inbox(String, topics.RUN_STATE, qos.LATCHED),
        run_info=probe.inbox(String, topics.RUN_INFO, qos.LATCHED))


def run_states(io) -> list:
    return [yaml.safe_load(m.data) for m in io['run_state']]


def test_plant_simulator_steps_in_lockstep_with_the_core(make_node, probe, executor):
    io = plant_probe(probe)
    node = make_node(PlantSimulatorNode, 'wait_for_nodes:=[]',
                     'expected_subscribers:=[plant/joint_states=1, plant/motor_states=1]',
                     'scenario.duration_s:=0.0003', 'linger_s:=0.1')
    assert node.n_steps == 4
    x = initial_state_of_path(MODEL, SCENARIO.path)
    gamma_applied = (0.0, 0.0)
    rng = np.random.default_rng(3)

    def check_step(k):
        assert spin_until(executor, lambda: len(io['motor_states']) == k + 1), f'no step {k}'
        assert len(io['joint_states']) == k + 1
        js, ms = io['joint_states'][-1], io['motor_states'][-1]
        for msg in (js, ms):
            assert stamp_to_ns(msg.header.stamp) == k * DT_NS
            assert tuple(msg.name) == NAMES
        assert positions(js) == x[0:2] and tuple(js.velocity) == x[2:4]
        assert tuple(js.effort) == elastic_torque(MODEL, x)
        assert positions(ms) == x[4:6] and tuple(ms.velocity) == x[6:8]
        assert tuple(ms.effort) == gamma_applied

    sent = {}

    def reply(k):
        gamma = tuple(float(v) for v in rng.uniform(-0.05, 0.05, 2))
        force = tuple(float(v) for v in rng.uniform(-60.0, 60.0, 2))
        sent[k] = joint_state(k * DT_NS, NAMES, x[0:2], x[2:4], gamma)
        io['torque'].publish(sent[k])
        io['wrench'].publish(wrench(k * DT_NS, force, 'tool0'))
        return gamma, force

    check_step(0)
    assert spin_until(executor, lambda: io['clock'] and io['run_state'])
    assert [stamp_to_ns(m.clock) for m in io['clock']] == [0]
    assert run_states(io)[0] == {'state': 'running', 'steps': 4, 'clock_every': 10,
                                 'completed_steps': 0}
    assert spin_until(executor, lambda: io['run_info'])
    assert yaml.safe_load(io['run_info'][0].data)['scenario'] == 'paper_milling'

    for k in range(3):
        gamma, force = reply(k)
        x = plant_step(MODEL, x, gamma, force, DT_S, 1)
        gamma_applied = gamma
        check_step(k + 1)
        if k == 0:
            # A late identical answer to the last step (a resent one) is counted as a
            # duplicate; a reply stamped ahead of the current step and one off the period
            # are dropped; the plant waits on (the same stamp with other values fails the
            # run: test_a_second_reply_to_a_step_fails_the_run).
            drops = node.drops.total
            io['torque'].publish(sent[0])
            assert spin_until(executor, lambda: node.duplicate_replies == 1)
            io['torque'].publish(joint_state(5 * DT_NS, NAMES, x[0:2], x[2:4], (1.0, 1.0)))
            io['torque'].publish(joint_state(DT_NS + 1, NAMES, x[0:2], x[2:4], (1.0, 1.0)))
            assert spin_until(executor, lambda: node.drops.total == drops + 2)
            assert node.drops.counts == {(topics.MOTOR_TORQUE, 'future'): 1,
                                         (topics.MOTOR_TORQUE, 'off_period'): 1}
            spin_for(executor, 0.05)
            assert node.gamma is None
            assert {stamp_to_ns(m.header.stamp) for m in io['motor_states']} == {0, DT_NS}

    reply(3)
    assert spin_until(executor, lambda: node.exit_code is not None)
    assert node.exit_code == 0
    # acknowledged (the plant's exit) is in the probe's queue, not yet taken: spin for it
    assert spin_until(executor, lambda: run_states(io)[-1].get('state') != 'running')
    assert run_states(io)[-1] == {'state': 'finished', 'steps': 4, 'clock_every': 10,
                                  'completed_steps': 4}
    # every step published (a step waiting over resend_after_s is published again)
    assert {stamp_to_ns(m.header.stamp) for m in io['motor_states']} == {
        k * DT_NS for k in range(4)}


def test_a_second_reply_to_a_step_fails_the_run(make_node, probe, executor):
    """
    Two different replies stamped as the step the plant waits on: a forged one (issue 22).

    Whichever came first was used, so the run cannot be trusted: run_state failed names
    the topic and the step, exit 1. An identical repeat stays a counted duplicate.
    """
    io = plant_probe(probe)
    node = make_node(PlantSimulatorNode, 'wait_for_nodes:=[]',
                     'expected_subscribers:=[plant/joint_states=1, plant/motor_states=1]',
                     'scenario.duration_s:=0.0003', 'linger_s:=0.1')
    x = initial_state_of_path(MODEL, SCENARIO.path)
    assert spin_until(executor, lambda: io['motor_states'])
    reply = joint_state(0, NAMES, x[0:2], x[2:4], (0.01, 0.02))
    io['wrench'].publish(wrench(0, (1.0, 2.0), 'tool0'))
    io['torque'].publish(reply)
    assert spin_until(executor, lambda: len(io['motor_states']) == 2)
    io['torque'].publish(reply)
    assert spin_until(executor, lambda: node.duplicate_replies == 1)
    assert node.exit_code is None
    io['torque'].publish(joint_state(0, NAMES, x[0:2], x[2:4], (0.01, 0.03)))
    assert spin_until(executor, lambda: node.exit_code is not None)
    assert node.exit_code == 1
    assert spin_until(executor, lambda: run_states(io)[-1].get('state') == 'failed')
    assert run_states(io)[-1]['reason'] == (
        'plant_simulator: two different messages on axis_controller/motor_torque for step 0 '
        '(stamp 0 ns): a second publisher on a lockstep topic (conflicting_repeat)')


SLOW_READER = """
import sys, rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
rclpy.init()
node = rclpy.create_node('slow_reader')
node.create_subscription(JointState, 'plant/joint_states', lambda m: None,
                         QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE),
                         raw=True)
print('ready', flush=True)
while rclpy.ok():
    rclpy.spin_once(node, timeout_sec=0.1)
"""


def test_plant_stays_until_a_stopped_reader_has_every_sample(make_node, probe, executor):
    """The plant's samples live only in its writers: it leaves when all are acknowledged."""
    reader = subprocess.Popen([sys.executable, '-c', SLOW_READER], stdout=subprocess.PIPE,
                              text=True, start_new_session=True)
    try:
        assert reader.stdout.readline().strip() == 'ready'
        io = plant_probe(probe)
        node = make_node(PlantSimulatorNode, 'wait_for_nodes:=[]',
                         'expected_subscribers:=[plant/joint_states=2, plant/motor_states=1]',
                         'scenario.duration_s:=0.0003', 'linger_s:=20.0')
        assert spin_until(executor, lambda: len(io['motor_states']) == 1)
        os.kill(reader.pid, signal.SIGSTOP)     # its DDS threads stop: no acknowledgements
        x = initial_state_of_path(MODEL, SCENARIO.path)
        for k in range(4):
            assert spin_until(executor, lambda: len(io['motor_states']) == k + 1)
            io['torque'].publish(joint_state(k * DT_NS, NAMES, x[0:2], x[2:4], (0.0, 0.0)))
            io['wrench'].publish(wrench(k * DT_NS, (0.0, 0.0), 'tool0'))
        assert spin_until(executor, lambda: node.finished)
        spin_for(executor, 1.5)
        assert node.exit_code is None
        assert node.unacknowledged_topics() == ['/plant/joint_states']
        os.kill(reader.pid, signal.SIGCONT)
        assert spin_until(executor, lambda: node.exit_code is not None, timeout_s=10.0)
        assert node.exit_code == 0 and node.unacknowledged_topics() == []
    finally:
        os.killpg(reader.pid, signal.SIGKILL)
        reader.wait()


def test_plant_simulator_names_the_silent_topics(make_node, probe, executor):
    io = plant_probe(probe)
    node = make_node(PlantSimulatorNode, 'wait_for_nodes:=[]', 'expected_subscribers:=[]',
                     'reply_timeout_s:=0.5')
    assert node.wait_for_nodes == [] and node.expected == {}
    assert spin_until(executor, lambda: node.started)
    assert spin_until(executor, lambda: node.exit_code is not None, timeout_s=3.0)
    assert node.exit_code == 1
    # Spinning on after the failure is harmless: the node has stopped.
    assert spin_until(executor, lambda: len(io['run_state']) == 2)
    spin_for(executor, 0.1)
    state = run_states(io)[-1]
    assert state['state'] == 'failed'
    assert 'axis_controller/motor_torque' in state['reason']
    assert 'process_force/wrench' in state['reason']
    assert 'step 0' in state['reason']


def test_plant_simulator_fails_at_start_naming_the_missing_node(make_node, probe, executor):
    io = plant_probe(probe)
    node = make_node(PlantSimulatorNode, "wait_for_nodes:=['encoder_quantizer']",
                     'expected_subscribers:=[]', 'start_timeout_s:=0.5')
    assert spin_until(executor, lambda: node.exit_code is not None, timeout_s=3.0)
    assert node.exit_code == 1 and not node.started
    spin_for(executor, 0.1)
    assert spin_until(executor, lambda: io['run_state'])
    state = run_states(io)[-1]
    assert state['state'] == 'failed'
    assert 'encoder_quantizer' in state['reason']
    assert io['motor_states'] == [] and io['joint_states'] == []


# -- bad parameters at start ---------------------------------------------------------------

@pytest.mark.parametrize('override, names', [
    ('observer.a:=-5.0', ("'observer'", 'a must be > 0')),
    ('observer.method:=kalmann', ("'observer'", 'method must be one of')),
    ('observer.kalman_force_psd_n2_s:=0.0', ("'observer'", 'kalman_force_psd_n2_s must be > 0')),
    ('robot.joint_stiffness_nm_per_rad:=[1.0]', ("'robot'", 'joint_stiffness_nm_per_rad')),
    ('robot.gear_ratios:=[157, 80]', ("'robot.gear_ratios'",)),
])
def test_bad_parameter_stops_the_node_naming_it(override, names):
    result = run_node('observer', node_cli_args('observer', override), DOMAIN_ID,
                      PROCESS_EXIT_TIMEOUT_S)
    stderr = result.stderr
    assert result.returncode == 2, stderr
    assert 'FATAL' in stderr, stderr
    for name in names:
        assert name in stderr, stderr


# -- parameters the standard files leave at their defaults ----------------------------------

def test_link_inertias_can_be_given(make_node):
    # robot.link_inertia_kg_m2 defaults to [] (slender rods); a real value must be taken.
    node = make_node(ObserverNode, 'robot.link_inertia_kg_m2:=[0.17, 0.023]')
    assert node.model.params.link_inertia_kg_m2 == (0.17, 0.023)


def test_node_time_base_is_the_cores(make_node):
    node = make_node(AxisControllerNode, 'control_period_s:=0.0003')
    assert node.dt_ns == 300_000
    assert node.dt_s == ns_to_s(300_000)


def test_a_resent_step_is_answered_from_the_cache(make_node, probe, executor):
    """
    The plant's resend (a lost message or executor event) changes no state anywhere.

    Encoder and controller answer a repeated stamp with their previous answer,
    without measuring or integrating again; the observer skips stamps it has
    estimated.
    """
    encoder = make_node(EncoderQuantizerNode,
                        'expected_subscribers:=[motor_encoder/joint_states=1]',
                        'speed_source:=finite_difference')
    states = probe.publisher(JointState, topics.PLANT_MOTOR_STATES)
    measured = probe.inbox(JointState, topics.ENCODER_JOINT_STATES)
    ready = probe.inbox(String, topics.READY, qos.READY)
    wait_ready(executor, ready, 'encoder_quantizer')
    core = EncoderQuantizer(SCENARIO.robot.gear_ratios, 4096, 'finite_difference', True)
    for k, resend in ((0, False), (1, False), (1, True), (2, False)):
        q_m, qd_m = (0.3 + 1e-4 * k, -1.2 - 2e-4 * k), (0.1, 0.2)
        count = len(measured)
        states.publish(joint_state(k * DT_NS, NAMES, q_m, qd_m, (0.0, 0.0)))
        assert spin_until(executor, lambda: len(measured) == count + 1)
        if resend:
            assert measured[-1] == measured[-2]
        else:
            assert (positions(measured[-1]), tuple(measured[-1].velocity)) == \
                core.step(q_m, qd_m, DT_S)
    assert encoder.drops.counts == {}

    controller = make_node(AxisControllerNode,
                           'expected_subscribers:=[axis_controller/motor_torque=1]')
    measurements = probe.publisher(JointState, topics.ENCODER_JOINT_STATES)
    torques = probe.inbox(JointState, topics.MOTOR_TORQUE)
    wait_ready(executor, ready, 'axis_controller')
    assert spin_until(executor, lambda: measurements.get_subscription_count() >= 1)
    for k, resend in ((0, False), (0, True), (1, False)):
        count = len(torques)
        integrals = list(controller.controller.position_integral)
        measurements.publish(joint_state(k * DT_NS, NAMES, (0.1, 0.2), (0.0, 0.0), (0.0, 0.0)))
        assert spin_until(executor, lambda: len(torques) == count + 1)
        if resend:
            assert torques[-1] == torques[-2]
            assert controller.controller.position_integral == integrals
        else:
            assert controller.controller.position_integral != integrals
