"""
The recorded run under bad input and resends equals the core loop, bit for bit.

Each test runs ``flexjoint run`` as a user would and compares every per-step
topic of the bag with the in-process core loop, bit for bit.
"""

from pathlib import Path
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from run_helpers import env as graph_env, REPO
from sensor_msgs.msg import JointState
import yaml

from flexjoint_ros.bag import reader
from flexjoint_ros.core.simulation import simulate
from flexjoint_ros.ros import qos, topics, transport
from flexjoint_ros.ros.convert import joint_state, stamp_to_ns
from flexjoint_ros.tools.bagdata import history_of, scenario_of
from flexjoint_ros.tools.domains import free_domain_id

pytestmark = pytest.mark.graph

DURATION_S = 0.3
N_STEPS = int(round(DURATION_S / 1e-4)) + 1
DT_NS = 100_000
FIELDS = ('stamp_ns', 'state', 'measured_q_m', 'measured_qd_m', 'gamma_m', 'force', 'q_ref',
          'qd_ref', 'est_q', 'est_qd', 'est_force')


def run(bag: Path, scenario: Path = None, *extra, environment=None):
    cmd = [sys.executable, '-m', 'flexjoint_ros.tools.cli', 'run', *([str(scenario)]
           if scenario else []), '--bag', str(bag), '--duration', str(DURATION_S),
           '--no-report', '--timeout', '200', *extra]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=environment or graph_env(), cwd=REPO)


def assert_equals_core(bag: Path) -> dict:
    """Every per-step topic complete and equal to the core loop; return the run summary."""
    history = history_of(bag)
    core = simulate(scenario_of(bag))
    assert len(history) == len(core) == N_STEPS
    for field in FIELDS:
        ours, theirs = getattr(history, field), getattr(core, field)
        assert np.array_equal(ours, theirs), f'{field}: {np.abs(ours - theirs).max()}'
    counts = reader.topic_counts(bag)
    for topic in topics.PER_STEP:
        assert counts['/' + topic] == N_STEPS, topic
    summary = yaml.safe_load(reader.custom_data(bag)['flexjoint_ros.run_summary'])
    assert summary['complete'] is True and summary['missing'] == {}
    return summary


def test_forced_resends_leave_the_bag_complete_and_equal_to_the_core(tmp_path):
    """Every 7th step published twice, as a resend does: no sample lost, none changed."""
    scenario = tmp_path / 'scenario.yaml'
    text = (REPO / 'config' / 'scenario_paper.yaml').read_text()
    scenario.write_text(text + '\nplant_simulator:\n  ros__parameters:\n'
                        '    test_resend_every_n_steps: 7\n')
    process = run(tmp_path / 'bag', scenario)
    out, err = process.communicate(timeout=240)
    assert process.returncode == 0, err[-3000:]
    summary = assert_equals_core(tmp_path / 'bag')
    resent = len(range(0, N_STEPS, 7))
    # each resent state is seen again by the recorder, and answered again from cache by
    # the encoder, the controller and the force model: all counted, none recorded twice
    for topic in (topics.PLANT_JOINT_STATES, topics.PLANT_MOTOR_STATES,
                  topics.ENCODER_JOINT_STATES, topics.MOTOR_TORQUE, topics.PROCESS_WRENCH):
        assert summary['duplicates']['/' + topic] >= resent, topic
    assert summary['dropped'] == {}


class Injector:
    """A foreign node in the run's domain: well-formed encoder messages with wrong stamps."""

    def __init__(self, domain_id: int):
        transport.apply_to_this_process(transport.graph_environment(domain_id=domain_id))
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node('intruder', context=self.context)
        self.pub = self.node.create_publisher(JointState, topics.ENCODER_JOINT_STATES,
                                              qos.DEEP)
        self.latest_ns = -1
        self.node.create_subscription(JointState, topics.PLANT_MOTOR_STATES, self._on_state,
                                      qos.DEEP)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.sent = 0

    def _on_state(self, msg) -> None:
        self.latest_ns = max(self.latest_ns, stamp_to_ns(msg.header.stamp))

    def send(self, stamp_ns: int) -> None:
        self.pub.publish(joint_state(stamp_ns, ('joint1', 'joint2'), (0.5, 1.5), (3.0, -3.0),
                                     (0.0, 0.0)))
        self.sent += 1

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def test_wrong_stamps_on_the_encoder_topic_change_nothing(tmp_path):
    """
    The issue's probe: past, 100 s and a 300 Hz stream of future stamps mid-run.

    Before the gate the controller took them (5359 of 8001 plant samples changed, 965 N m
    of rotor torque) and the recorder's filter lost the rest of the topic.
    """
    lease = free_domain_id()
    injector = Injector(lease.domain)
    try:
        process = run(tmp_path / 'bag', None, '--domain-id', str(lease.domain),
                      environment=graph_env())
        done = threading.Event()
        threading.Thread(target=lambda: (process.wait(), done.set()), daemon=True).start()
        past_sent = far_sent = False
        end_ns = N_STEPS * DT_NS
        deadline = time.monotonic() + 240
        last_send = 0.0
        while not done.is_set() and time.monotonic() < deadline:
            injector.executor.spin_once(timeout_sec=1 / 300)
            # inject while the run steps (the recorder closes after its last step), once
            # the controller, the observer and the recorder have matched the intruder
            if not 0 <= injector.latest_ns < end_ns - 100 * DT_NS \
                    or time.monotonic() - last_send < 1 / 300 \
                    or injector.pub.get_subscription_count() < 3:
                continue
            last_send = time.monotonic()
            if not past_sent and injector.latest_ns >= 1000 * DT_NS:
                injector.send(injector.latest_ns - 1000 * DT_NS)    # 0.1 s in the past
                past_sent = True
            if not far_sent:
                injector.send(100 * 10**9)
                far_sent = True
            # a stream of well-formed future stamps, all beyond the run's end
            injector.send(end_ns + injector.sent * DT_NS)
        out, err = process.communicate(timeout=60)
    finally:
        injector.close()
        lease.release()
    assert process.returncode == 0, err[-3000:]
    assert past_sent and far_sent and injector.sent > 20
    summary = assert_equals_core(tmp_path / 'bag')
    topic = '/' + topics.ENCODER_JOINT_STATES
    # the recorder counted the foreign messages it read, and recorded none; it closes once
    # the graph's samples are in, so under load some foreign ones are still in flight (or
    # being repaired) then: at most all, and one in five was seen missing on a loaded machine
    assert 0 < sum(summary['dropped'][topic].values()) <= injector.sent
    assert set(summary['dropped'][topic]) <= {'past', 'future'}
