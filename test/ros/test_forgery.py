"""
A run that can tell a forgery (issue 22, section 3), from the host, as an outsider would.

The outsider is plain rclpy on the run's domain, in this test process, beside a real
``flexjoint run``. Two runs:

- with ``--no-retune``: it sets ``observer.a = 100`` through the parameter service,
  and once the run is running publishes a run_state ``finished, steps: 500`` and a
  parameter_changes retune of the observer, both well-formed and unsigned; all along
  it floods ``/process_force/wrench`` with garbage (up to ~200 messages/s). The set is
  refused with the reason, the run goes on to its last step and exits 0, the bag is
  complete and its per-step topics are byte for byte the clean run's (the first 0.1 s
  of the session's 0.3 s run), no change is recorded, the recorder counts both
  forgeries as ``foreign``, and the runner's progress line names the flooded topic
  and its drop rate. On the code before, the forged finished ended the run at step 500
  as a success, the forged retune was recorded, and nothing named the flood.
- the same-stamp race: it answers each ``/plant/joint_states`` at once with a
  well-formed ``/process_force/wrench`` of the same stamp and one of the next (the run
  paced, so that the forgery is there when the readers expect that step). The run fails: exit 1, a
  failure line naming the topic and the step, ``complete: false``. Before, about one
  step in five used the forged force and the run exited 0, complete.
"""

import subprocess
import sys
import time

from geometry_msgs.msg import WrenchStamped
import injector
import pytest
from rcl_interfaces.msg import Parameter as ParameterMsg, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from run_helpers import env as graph_env, leased_domain_id, REPO
from sensor_msgs.msg import JointState
from std_msgs.msg import String
import yaml

from flexjoint_ros.bag import reader
from flexjoint_ros.ros import qos, topics
from flexjoint_ros.ros.convert import stamp_to_ns
from flexjoint_ros.tools.param_changes import parameter_changes

pytestmark = pytest.mark.graph

DURATION_S = 0.1             # the clean reference: the first 0.1 s of short_recorded_run's
N_STEPS = int(round(DURATION_S / 1e-4)) + 1
DT_NS = 100_000
FORGED_STEPS = 500
SUMMARY_KEY = 'flexjoint_ros.run_summary'
STEPPED = tuple('/' + t for t in topics.PER_STEP) + (injector.CLOCK_TOPIC,)
RUN_TIMEOUT_S = 240.0


@pytest.fixture
def outsider():
    """Yield (domain id, node, executor): a participant of no graph on a leased domain."""
    domain = leased_domain_id()
    saved = injector.join_run_domain(domain)
    context = Context()
    rclpy.init(context=context)
    executor = SingleThreadedExecutor(context=context)
    node = rclpy.create_node('cell_pc', context=context)
    executor.add_node(node)
    try:
        yield domain, node, executor
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        injector.restore_environment(saved)


def start_run(bag, domain: int, *extra) -> subprocess.Popen:
    cmd = [sys.executable, '-m', 'flexjoint_ros.tools.cli', 'run', '--bag', str(bag),
           '--duration', str(DURATION_S), '--no-report', '--timeout', '200',
           '--domain-id', str(domain), *extra]
    return subprocess.Popen(cmd, cwd=REPO, env=graph_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def spin_until(executor, condition, proc, each=None, timeout_s: float = RUN_TIMEOUT_S) -> bool:
    """Spin (calling ``each()`` between spins) until ``condition()`` or the run's exit."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return True
        if proc.poll() is not None:
            return condition()
        if each is not None:
            each()
        executor.spin_once(timeout_sec=0.01)
    return False


def finish(executor, proc, each=None) -> tuple:
    """Spin (answering) until the run exits; return (status, stderr)."""
    spin_until(executor, lambda: False, proc, each)
    if proc.poll() is None:
        proc.kill()
        pytest.fail('the run did not end')
    _, stderr = proc.communicate()
    return proc.returncode, stderr


def summary(bag) -> dict:
    return yaml.safe_load(reader.custom_data(bag)[SUMMARY_KEY])


def messages(bag, topic: str) -> list:
    raw = reader.open_bag(bag).raw_messages(topic)
    order = sorted(range(len(raw.length)), key=lambda i: int(raw.log_time_ns[i]))
    return [(int(raw.log_time_ns[i]), bytes(raw.message(i))) for i in order]


def test_forged_end_retune_and_parameter_set_change_nothing(outsider, short_recorded_run,
                                                             tmp_path):
    domain, node, executor = outsider
    states = []
    node.create_subscription(String, topics.RUN_STATE,
                             lambda m: states.append(yaml.safe_load(m.data)), qos.LATCHED)
    forged_state = node.create_publisher(String, topics.RUN_STATE, qos.LATCHED)
    forged_change = node.create_publisher(String, topics.PARAMETER_CHANGES,
                                          qos.PARAMETER_CHANGES)
    client = node.create_client(SetParameters, '/observer/set_parameters')
    garbage = node.create_publisher(WrenchStamped, topics.PROCESS_WRENCH, qos.DEEP)

    def flood() -> None:
        if garbage.get_subscription_count():
            for _ in range(2):
                garbage.publish(b'\x00\x01\x00\x00garbage')   # undecodable CDR, raw

    # The call goes out only once the observer's own estimate writer has matched this
    # node, with step 0 held for that (--wait-subscribers 1). The client's reply reader was
    # announced before that subscription, in order, so the observer knows it then: a reply
    # sent while the server has not matched the reader is lost, and a call made as soon as
    # the service looked ready from here (during the nodes' start) once never had one.
    estimates = []
    node.create_subscription(WrenchStamped, topics.ESTIMATED_WRENCH, estimates.append,
                             qos.DEEP)
    bag = tmp_path / 'forged'
    # paced: 0.1 s of sim time take 2 s or more, two of the runner's progress windows
    proc = start_run(bag, domain, '--no-retune', '--rate', '0.05', '--wait-subscribers', '1')
    try:
        assert spin_until(executor, lambda: bool(estimates), proc, flood), 'no estimate'
        assert client.service_is_ready(), 'no service'
        future = client.call_async(SetParameters.Request(parameters=[ParameterMsg(
            name='observer.a', value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                                                    double_value=100.0))]))
        assert spin_until(executor, future.done, proc, flood)
        assert spin_until(executor, lambda: any(s.get('state') == 'running' for s in states),
                          proc, flood)
        during = [s.get('state') for s in states]
        forged_state.publish(String(data=yaml.safe_dump(
            {'state': 'finished', 'steps': FORGED_STEPS, 'clock_every': 10,
             'completed_steps': FORGED_STEPS})))
        forged_change.publish(String(data=yaml.safe_dump(
            {'node': 'observer', 'applies_from_stamp_ns': 100_000_000,
             'parameters': {'observer.a': 100.0}})))
        status, stderr = finish(executor, proc, flood)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    (result,) = future.result().results
    assert not result.successful
    assert result.reason == 'runtime parameter changes are off for this run (--no-retune)'
    assert 'finished' not in during, 'the forgeries came after the end of the run'
    assert status == 0, stderr[-3000:]
    run = summary(bag)
    assert run['complete'] is True and run['steps'] == N_STEPS, run
    dropped = {t.lstrip('/'): c for t, c in run['dropped'].items()}
    assert dropped[topics.RUN_STATE] == {'foreign': 1}, run['dropped']
    assert dropped[topics.PARAMETER_CHANGES] == {'foreign': 1}, run['dropped']
    assert parameter_changes(bag) == []
    assert 'ignored 1 run_state message(s) not signed by this run' in stderr, stderr[-3000:]
    # the flood: named with its rate in the progress line, and nothing else
    flooded = [line for line in stderr.splitlines() if 'process_force/wrench flooded: ' in line]
    assert flooded and 'dropped/s (malformed, at /' in flooded[0], stderr[-3000:]
    clean = short_recorded_run[0]
    for topic in STEPPED:
        assert messages(bag, topic) == [
            (stamp, data) for stamp, data in messages(clean, topic)
            if stamp < N_STEPS * DT_NS], topic


# Soak, not make test: whether the forgery wins the race depends on the outsider keeping
# pace with the paced graph in wall time. Beside two CPU hogs it fell 200 steps behind, and
# every forgery came in `past` (a loaded fresh-clone CI). The nodes' and the recorder's
# refusal of a same-stamp repeat is tested on events in test_nodes, test_lockstep_gate and
# test_bag_recorder.
@pytest.mark.soak
def test_a_same_stamp_race_fails_the_run(outsider, tmp_path):
    domain, node, executor = outsider
    wrench = node.create_publisher(WrenchStamped, topics.PROCESS_WRENCH, qos.DEEP)
    answered = []

    def answer(msg) -> None:
        # a well-formed force of the step the plant waits on, at once, and one of the step
        # after, ahead: beside two CPU hogs the answer of the same step came in after the
        # readers had moved on every time (447 of 447 `past`, the run clean, exit 0); the
        # paced run (below) then waits for the step after with the forgery already there
        stamp_ns = stamp_to_ns(msg.header.stamp)
        for step_ns in (stamp_ns, stamp_ns + DT_NS):
            forged = WrenchStamped()
            forged.header.stamp.sec, forged.header.stamp.nanosec = divmod(step_ns, 10**9)
            forged.header.frame_id = topics.TOOL_FRAME
            forged.wrench.force.x = 500.0
            wrench.publish(forged)
        answered.append(stamp_ns)

    steps = node.create_subscription(JointState, topics.PLANT_JOINT_STATES, answer, qos.DEEP)
    bag = tmp_path / 'raced'
    # step 0 waits for one subscriber of the estimate, which the outsider makes only once
    # it has matched the plant's writer and a reader of its forgeries: under load the run
    # was over before discovery (the outsider saw no step)
    # paced (0.1 s of sim time in 5 s or more): a step waits for the wall clock with its
    # readers already expecting the next force, the window the ahead answer lands in
    proc = start_run(bag, domain, '--wait-subscribers', '1', '--rate', '0.02')
    try:
        assert spin_until(executor, lambda: steps.get_publisher_count() >= 1
                          and wrench.get_subscription_count() >= 1, proc), 'no match'
        node.create_subscription(WrenchStamped, topics.ESTIMATED_WRENCH, lambda _: None,
                                 qos.DEEP)
        status, stderr = finish(executor, proc)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert answered, 'the outsider saw no step'
    assert status == 1, stderr[-3000:]
    last = stderr.strip().splitlines()[-1]
    assert 'process_force/wrench for step ' in last, last
    assert 'conflicting_repeat' in last, last
    assert summary(bag)['complete'] is False

