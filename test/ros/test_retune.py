"""
A runtime retune is recorded with the step it applies from, and replay applies it there.

Node tests: each tunable node publishes an accepted change on
flexjoint/parameter_changes stamped with the first step it computes with the new
values (the observer: its next estimate, however far it lags the plant).

A graph run is retuned mid-run as a user would: a separate process sets
``observer.a`` through the observer's parameter service once it sees the
estimate stamped 0.05 s. ``flexjoint replay`` with the recorded tuning must
then reproduce every recorded estimate bit for bit, which it can only do by
applying the change at the step the observer applied it.
"""

import os
from pathlib import Path
import signal
import subprocess
import sys

from conftest import spin_until
from geometry_msgs.msg import WrenchStamped
import numpy as np
import pytest
from rclpy.parameter import Parameter
from run_helpers import env as _env, record, SINGLE_PROCESS
from sensor_msgs.msg import JointState
from std_msgs.msg import String
import yaml

from flexjoint_ros.core.observer import ObserverParams
from flexjoint_ros.core.simulation import observe_measurements, simulate
from flexjoint_ros.nodes.axis_controller import AxisControllerNode
from flexjoint_ros.nodes.observer import ObserverNode
from flexjoint_ros.nodes.process_force import ProcessForceNode
from flexjoint_ros.param_files import load_scenario
from flexjoint_ros.ros import qos, topics
from flexjoint_ros.ros.convert import joint_state, stamp_to_ns
from flexjoint_ros.tools.analysis import format_table, paper_table
from flexjoint_ros.tools.bagdata import history_of, scenario_of
from flexjoint_ros.tools.domains import free_domain_id
from flexjoint_ros.tools.param_changes import parameter_changes
from flexjoint_ros.tools.replay import replay
from flexjoint_ros.tools.report import summary_markdown

REPO = Path(__file__).resolve().parents[2]
DT_NS = 100_000
NAMES = ('joint1', 'joint2')
DURATION_S = 0.4
N_STEPS = int(round(DURATION_S / 1e-4)) + 1
TRIGGER_NS = 50_000_000
NEW_A = 1500.0

def _changes_inbox(probe):
    received = probe.inbox(String, topics.PARAMETER_CHANGES, qos.PARAMETER_CHANGES)
    return lambda: [yaml.safe_load(m.data) for m in received]


def _ready(executor, probe, node_name):
    ready = probe.inbox(String, topics.READY, qos.READY)
    assert spin_until(executor, lambda: node_name in [m.data for m in ready])


def test_observer_change_applies_from_its_next_estimate_not_the_plant_step(
        make_node, probe, executor):
    node = make_node(ObserverNode, 'expected_subscribers:=[observer/joint_states=1, '
                     'estimated_wrench=1]')
    measurements = probe.publisher(JointState, topics.ENCODER_JOINT_STATES)
    torques = probe.publisher(JointState, topics.MOTOR_TORQUE)
    estimates = probe.inbox(JointState, topics.OBSERVER_JOINT_STATES)
    probe.inbox(WrenchStamped, topics.ESTIMATED_WRENCH)   # its readiness waits for one
    changes = _changes_inbox(probe)
    _ready(executor, probe, 'observer')
    history = simulate(load_scenario(overrides={'duration_s': 0.002}))
    n = len(history)

    def send_measurement(k):
        measurements.publish(joint_state(k * DT_NS, NAMES, history.measured_q_m[k],
                                         history.measured_qd_m[k], (0.0, 0.0)))

    def send_torque(k):
        torques.publish(joint_state(k * DT_NS, NAMES, history.q_ref[k], history.qd_ref[k],
                                    history.gamma_m[k]))

    # the plant is at step 12, the observer lags: torques up to step 5 only, so the
    # estimates 0..6 are out and the next one it computes is stamped 7
    for k in range(13):
        send_measurement(k)
    for k in range(6):
        send_torque(k)
    assert spin_until(executor, lambda: len(estimates) == 7)
    assert spin_until(executor, lambda: node.next_stamp_ns == 7 * DT_NS)
    new = ObserverParams(a=1500.0)
    assert node.set_parameters([Parameter('observer.a', value=new.a)])[0].successful
    assert spin_until(executor, lambda: len(changes()) == 1)
    assert changes() == [{'node': 'observer', 'applies_from_stamp_ns': 7 * DT_NS,
                          'parameters': {'observer.a': 1500.0}}]
    for k in range(6, n - 1):
        send_torque(k)
    for k in range(13, n):
        send_measurement(k)
    assert spin_until(executor, lambda: len(estimates) == n)
    got = np.array([m.position for m in estimates])
    assert [stamp_to_ns(m.header.stamp) for m in estimates] == history.stamp_ns.tolist()
    scenario = load_scenario()
    q_hat, _, _ = observe_measurements(history.measured_q_m, history.measured_qd_m,
                                       history.gamma_m, scenario.observer,
                                       scenario.observer_robot, DT_NS * 1e-9,
                                       retunes=[(7, new)])
    assert np.array_equal(got, q_hat)
    assert np.array_equal(got[:7], history.est_q[:7])
    assert not np.array_equal(got[7], history.est_q[7])


def test_controller_and_milling_changes_apply_from_the_next_step_they_answer(
        make_node, probe, executor):
    controller = make_node(AxisControllerNode,
                           'expected_subscribers:=[axis_controller/motor_torque=1]')
    force = make_node(ProcessForceNode, 'expected_subscribers:=[process_force/wrench=1]')
    changes = _changes_inbox(probe)
    torques = probe.inbox(JointState, topics.MOTOR_TORQUE)
    probe.inbox(WrenchStamped, topics.PROCESS_WRENCH)
    measurements = probe.publisher(JointState, topics.ENCODER_JOINT_STATES)
    states = probe.publisher(JointState, topics.PLANT_JOINT_STATES)
    _ready(executor, probe, 'axis_controller')
    # before any step: from stamp 0, the change is part of the start
    assert force.set_parameters([Parameter('milling.teeth', value=3)])[0].successful
    assert spin_until(executor, lambda: len(changes()) == 1)
    for k in range(4):
        measurements.publish(joint_state(k * DT_NS, NAMES, (-1.0, 1.3), (0.0, 0.0),
                                         (0.0, 0.0)))
        assert spin_until(executor, lambda: len(torques) == k + 1)
    assert controller.set_parameters(
        [Parameter('controller.velocity_bandwidth_rad_s', value=[900.0, 900.0])])[0].successful
    states.publish(joint_state(0, NAMES, (-1.0, 1.3), (0.0, 0.0), (0.0, 0.0)))
    assert spin_until(executor, lambda: force.gates[topics.PLANT_JOINT_STATES].next_ns == DT_NS)
    assert force.set_parameters([Parameter('milling.teeth', value=2)])[0].successful
    assert spin_until(executor, lambda: len(changes()) == 3)
    assert changes() == [
        {'node': 'process_force', 'applies_from_stamp_ns': 0,
         'parameters': {'milling.teeth': 3}},
        {'node': 'axis_controller', 'applies_from_stamp_ns': 4 * DT_NS,
         'parameters': {'controller.velocity_bandwidth_rad_s': [900.0, 900.0]}},
        {'node': 'process_force', 'applies_from_stamp_ns': DT_NS,
         'parameters': {'milling.teeth': 2}}]


# Subscribes /estimated_wrench (raw: it only reads the stamp, so it keeps up), which with
# --wait-subscribers 1 also holds step 0 until it is there; sets observer.a once.
RETUNER = r"""
import struct, sys
import rclpy
from geometry_msgs.msg import WrenchStamped
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
trigger_ns, value = int(sys.argv[1]), float(sys.argv[2])
rclpy.init()
node = rclpy.create_node('retuner')
client = AsyncParameterClient(node, 'observer')
if not client.wait_for_services(timeout_sec=120):
    print('no service', flush=True)
    sys.exit(1)
state = {'future': None}
def on_estimate(data):
    sec, nsec = struct.unpack_from('<iI', data, 4)
    if state['future'] is None and sec * 10**9 + nsec >= trigger_ns:
        state['future'] = client.set_parameters([Parameter('observer.a', value=value)])
qos = QoSProfile(depth=10000, history=HistoryPolicy.KEEP_LAST,
                 reliability=ReliabilityPolicy.RELIABLE)
node.create_subscription(WrenchStamped, '/estimated_wrench', on_estimate, qos, raw=True)
while rclpy.ok() and not (state['future'] and state['future'].done()):
    rclpy.spin_once(node, timeout_sec=0.1)
print(all(r.successful for r in state['future'].result().results), flush=True)
"""


@pytest.fixture(scope='module')
def retuned_bag(tmp_path_factory):
    lease = free_domain_id()   # held until the run ends: no other runner takes the domain
    domain = lease.domain
    env = dict(_env(), ROS_DOMAIN_ID=str(domain))
    retuner = subprocess.Popen([sys.executable, '-c', RETUNER, str(TRIGGER_NS), str(NEW_A)],
                               env=env, stdout=subprocess.PIPE, text=True,
                               start_new_session=True)
    try:
        bag, _ = record(tmp_path_factory.mktemp('retune') / 'retuned', DURATION_S,
                        '--domain-id', str(domain), '--wait-subscribers', '1',
                        *SINGLE_PROCESS, environment=env)
        out, _ = retuner.communicate(timeout=60)
    finally:
        if retuner.poll() is None:
            os.killpg(retuner.pid, signal.SIGKILL)
            retuner.wait()
        lease.release()
    assert out.strip() == 'True', out
    return bag


@pytest.mark.graph
def test_replay_with_the_recorded_tuning_reproduces_a_retuned_run(retuned_bag):
    recorded = history_of(retuned_bag)
    result = replay(retuned_bag)
    _, q_hat, qd_hat, f_hat, _, _ = result['_estimates']
    assert len(recorded) == N_STEPS
    assert np.array_equal(q_hat, recorded.est_q)
    assert np.array_equal(qd_hat, recorded.est_qd)
    assert np.array_equal(f_hat, recorded.est_force)


@pytest.mark.graph
def test_the_change_is_recorded_with_the_step_it_applied_from(retuned_bag):
    changes = parameter_changes(retuned_bag)
    assert [(c['node'], c['parameters']) for c in changes] == [
        ('observer', {'observer.a': NEW_A})]
    stamp_ns = changes[0]['applies_from_stamp_ns']
    # the retuner saw the estimate stamped TRIGGER_NS first: the observer was past it
    assert TRIGGER_NS < stamp_ns < (N_STEPS - 1) * 100_000
    assert stamp_ns % 100_000 == 0
    recorded = history_of(retuned_bag)
    k = int(np.searchsorted(recorded.stamp_ns, stamp_ns))
    # without the change replay follows the estimates up to that step exactly and
    # departs from them there: the change took effect at that very estimate
    _, q_hat, _, f_hat, _, _ = replay(retuned_bag, {'observer.a': 2000.0})['_estimates']
    assert np.array_equal(f_hat[:k], recorded.est_force[:k])
    assert not np.array_equal(f_hat[k], recorded.est_force[k])


@pytest.mark.graph
def test_replay_json_the_table_and_the_summary_name_the_change(retuned_bag):
    result = replay(retuned_bag)
    assert result['tuning']['observer.a'] == 2000.0   # the start tuning (run_info)
    assert [c['parameters'] for c in result['tuning_changes']] == [{'observer.a': NEW_A}]
    # a user's tuning replaces the recorded one for the whole run
    assert replay(retuned_bag, {'observer.G': 1.0})['tuning_changes'] == []
    table = paper_table(history_of(retuned_bag), scenario_of(retuned_bag),
                        changes=parameter_changes(retuned_bag))
    assert table['parameter_changes'] == result['tuning_changes']
    assert 'observer.a = 1500.0' in summary_markdown(table, retuned_bag)
    assert 'observer.a = 1500.0' in format_table(table)
