"""
bag_recorder as a process: end of run, SIGINT/SIGTERM, SIGKILL + recover, bad input.

Each test runs the recorder in its own ROS domain (from the pid) and publishes from a
private rclpy Context of the test process. Every process started is ended (SIGINT, then
SIGKILL after a grace period); the shared-memory files of a killed one are removed.
"""

import fcntl
import itertools
import math
from pathlib import Path
import signal
import subprocess
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from run_helpers import leased_domain_id
from sensor_msgs.msg import JointState
from std_msgs.msg import String
import yaml

from flexjoint_ros.bag import (
    _mcap,
    BagError,
    custom_data,
    open_bag,
    read_joint_states,
    read_strings,
    recover,
    topic_counts,
)
from flexjoint_ros.ros import transport

pytestmark = pytest.mark.graph   # the recorder as a process on DDS

REPO = Path(__file__).resolve().parents[2]
PERIOD_NS = 100_000
CLOCK_EVERY = 10
TOPICS = [
    '/plant/joint_states:sensor_msgs/msg/JointState',
    '/clock:rosgraph_msgs/msg/Clock',
    '/flexjoint/run_info:std_msgs/msg/String',
    '/flexjoint/run_state:std_msgs/msg/String',
]
RUN_INFO = 'scenario: test\nnode_parameters: {}\n'
CUSTOM_YAML = yaml.safe_dump({'flexjoint_ros.run_info': RUN_INFO, 'flexjoint_ros.version': '0'})
MATCH_TIMEOUT_S = 20.0
# The recorder's /diagnostics status: its counts are the events the tests wait on
RECORDER_STATUS = 'flexjoint_ros/bag_recorder'
REPORT_TIMEOUT_S = 20.0
EXIT_TIMEOUT_S = 30.0
GRACE_S = 5.0
_domains = itertools.count()

RELIABLE_ALL = QoSProfile(depth=1000, history=HistoryPolicy.KEEP_ALL,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)
LATCHED = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


def unique_domain_id() -> int:
    # Distinct per test in this process, spread by pid across concurrent test runs.
    return leased_domain_id()


def _shm_files() -> set:
    shm = Path('/dev/shm')
    return {p.name for p in shm.glob('fastrtps_*')} if shm.is_dir() else set()


def _mapped_shm_files() -> set:
    """Names of the /dev/shm files some live process has mapped."""
    mapped = set()
    for maps in Path('/proc').glob('[0-9]*/maps'):
        try:
            text = maps.read_text()
        except OSError:
            continue
        mapped.update(line.rsplit('/', 1)[-1] for line in text.splitlines()
                      if '/dev/shm/fastrtps_' in line)
    return mapped


def remove_dead_shm(before: set) -> None:
    """
    Remove the Fast DDS shared-memory files that appeared since ``before`` and have no owner.

    A segment or port is alive while its owner holds the flock on its ``_el``/``_sl`` file;
    a port file without a lock file is one a sender re-created for a listener that is gone,
    dead once no process maps it.
    """
    shm = Path('/dev/shm')
    new = _shm_files() - before
    for name in sorted(n for n in new if n.endswith(('_el', '_sl'))):
        try:
            with open(shm / name, 'ab') as handle:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            continue  # locked: its owner lives
        base = name[:-3]
        for leftover in (base, name, f'sem.{base}_mutex'):
            (shm / leftover).unlink(missing_ok=True)
    mapped = _mapped_shm_files()
    for name in sorted(new):
        lockless = not name.endswith(('_el', '_sl')) and not (shm / f'{name}_el').exists() \
            and not (shm / f'{name}_sl').exists()
        if lockless and name not in mapped and (shm / name).exists():
            (shm / name).unlink(missing_ok=True)
            Path(shm / f'sem.{name}_mutex').unlink(missing_ok=True)


class Recorder:
    """The recorder process of one test."""

    def __init__(self, tmp_path: Path, domain_id: int, shm_before: set, **params):
        self.bag = tmp_path / 'bag'
        self.log_path = tmp_path / 'recorder.log'
        params_file = tmp_path / 'recorder.yaml'
        values = {'custom_data_yaml': CUSTOM_YAML, 'drain_timeout_s': 10.0}
        values.update(params)
        params_file.write_text(yaml.safe_dump({'bag_recorder': {'ros__parameters': values}}))
        topics = '[' + ','.join(f"'{t}'" for t in TOPICS) + ']'
        env = transport.graph_environment(domain_id=domain_id)
        env['PYTHONUNBUFFERED'] = '1'
        env.setdefault('AMENT_PREFIX_PATH', sys.prefix)
        env.setdefault('ROS_LOG_DIR', str(tmp_path / 'ros_log'))
        self.shm_before = shm_before
        self.log = open(self.log_path, 'w')
        self.process = subprocess.Popen(
            [sys.executable, '-m', 'flexjoint_ros.nodes.bag_recorder', '--ros-args',
             '-p', f'bag_path:={self.bag}', '-p', f'topics:={topics}',
             '--params-file', str(params_file)],
            cwd=REPO, env=env, stdout=self.log, stderr=subprocess.STDOUT)
        self.killed = False

    def output(self) -> str:
        self.log.flush()
        return self.log_path.read_text()

    def wait(self, timeout_s: float = EXIT_TIMEOUT_S) -> int:
        try:
            return self.process.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            pytest.fail(f'recorder still running after {timeout_s} s:\n{self.output()}')

    def kill(self) -> None:
        self.process.send_signal(signal.SIGKILL)
        self.process.wait()
        self.killed = True

    def end(self) -> None:
        """SIGINT, then SIGKILL after a grace period; clean up what a kill leaves behind."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(timeout=GRACE_S)
            except subprocess.TimeoutExpired:
                self.kill()
        if self.killed:
            # After the test's own participant is gone: it re-creates the port of a
            # reader it still believes alive.
            remove_dead_shm(self.shm_before)
        self.log.close()


class Publisher:
    """The plant's side of a run, in a private rclpy Context of the test process."""

    def __init__(self, domain_id: int):
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node('fake_plant', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.joints = self.node.create_publisher(JointState, '/plant/joint_states',
                                                 RELIABLE_ALL)
        self.clock = self.node.create_publisher(Clock, '/clock', RELIABLE_ALL)
        self.run_info = self.node.create_publisher(String, '/flexjoint/run_info', LATCHED)
        self.run_state = self.node.create_publisher(String, '/flexjoint/run_state', LATCHED)
        self.report = {}     # the recorder's last /diagnostics values, {key: value}
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics,
                                      100)
        self.step = 0

    def _on_diagnostics(self, msg) -> None:
        for status in msg.status:
            if status.name == RECORDER_STATUS:
                self.report = {kv.key: kv.value for kv in status.values}

    def wait_for_report(self, recorder: Recorder, **counts) -> None:
        """
        Spin until the recorder's /diagnostics reports ``counts`` (key: count).

        Keys are the report's, e.g. ``'recorded[/plant/joint_states]'``: pass them as
        ``**{key: n}``. An event, not a delay: the test goes on once the recorder says
        it has written (or dropped) that much, and fails naming what it last said.
        """
        want = {key: str(n) for key, n in counts.items()}
        deadline = time.monotonic() + REPORT_TIMEOUT_S
        while any(self.report.get(key) != n for key, n in want.items()):
            if recorder.process.poll() is not None or time.monotonic() > deadline:
                pytest.fail(f'the recorder did not report {want}; last report '
                            f'{self.report}:\n{recorder.output()}')
            self.executor.spin_once(timeout_sec=0.05)

    def wait_for_recorder(self, recorder: Recorder) -> None:
        publishers = (self.joints, self.clock, self.run_info, self.run_state)
        deadline = time.monotonic() + MATCH_TIMEOUT_S
        while any(p.get_subscription_count() < 1 for p in publishers):
            if recorder.process.poll() is not None or time.monotonic() > deadline:
                pytest.fail(f'recorder did not subscribe:\n{recorder.output()}')
            self.executor.spin_once(timeout_sec=0.05)

    def publish_steps(self, count: int) -> None:
        for _ in range(count):
            self.joints.publish(self.step_message(self.step))
            if self.step % CLOCK_EVERY == 0:
                tick = Clock()
                tick.clock.sec, tick.clock.nanosec = divmod(self.step * PERIOD_NS,
                                                            1_000_000_000)
                self.clock.publish(tick)
            self.step += 1

    @staticmethod
    def step_message(step: int, stamp_ns: int = None) -> JointState:
        """Return the JointState of ``step`` (stamped ``stamp_ns``, default its own)."""
        stamp_ns = step * PERIOD_NS if stamp_ns is None else stamp_ns
        msg = JointState()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
        msg.name = ['joint1', 'joint2']
        msg.position = [float(step), -float(step)]
        msg.velocity = [0.5 * step, 1.0]
        msg.effort = [0.0, 1e-3 * step]
        return msg

    def all_acked(self, timeout_s: float = 20.0) -> None:
        for publisher in (self.joints, self.clock):
            assert publisher.wait_for_all_acked(Duration(seconds=timeout_s))

    def publish_state(self, **body) -> None:
        self.run_state.publish(String(data=yaml.safe_dump(body)))

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
        # Finalize the DDS participant now, not at interpreter exit: the shared-memory
        # clean-up after a killed recorder must come after its last write.
        self.context.destroy()


@pytest.fixture
def graph(tmp_path):
    """Start a recorder and a publisher in a fresh domain; end both afterwards."""
    started = []

    def start(**params):
        domain_id = unique_domain_id()
        # Before the publisher: its own port can be left behind too, after a kill.
        shm_before = _shm_files()
        publisher = Publisher(domain_id)
        started.append(publisher)
        recorder = Recorder(tmp_path, domain_id, shm_before, **params)
        started.append(recorder)
        publisher.wait_for_recorder(recorder)
        publisher.run_info.publish(String(data=RUN_INFO))
        # Received before the data, as the plant's run_info normally is (DDS does not order
        # it before the other topics by itself).
        assert publisher.run_info.wait_for_all_acked(Duration(seconds=MATCH_TIMEOUT_S))
        return recorder, publisher

    yield start
    # The publisher first: alive, it keeps writing to a killed recorder's shared memory.
    for item in started:
        if isinstance(item, Publisher):
            item.close()
    for item in started:
        if isinstance(item, Recorder):
            item.end()


def on_disk(bag: Path) -> dict:
    """Count the messages per topic in the whole chunks the recorder has written so far."""
    scanned = _mcap.scan((bag / 'bag.mcap').read_bytes())
    topic_of = {cid: channel.topic for cid, channel in scanned.channels.items()}
    counts = {}
    for cid, _, _ in scanned.messages:
        counts[topic_of[cid]] = counts.get(topic_of[cid], 0) + 1
    return counts


def wait_on_disk(recorder: Recorder, want: dict) -> None:
    """Poll the bag file until it holds ``want`` ({topic: count}); fail naming what it has."""
    deadline = time.monotonic() + REPORT_TIMEOUT_S
    while True:
        have = on_disk(recorder.bag)
        if all(have.get(topic, 0) >= n for topic, n in want.items()):
            return
        if recorder.process.poll() is not None or time.monotonic() > deadline:
            pytest.fail(f'the bag file holds {have}, not {want}:\n{recorder.output()}')
        time.sleep(0.05)


def assert_steps_recorded(bag: Path, count: int) -> None:
    """Check that the bag holds steps 0..count-1 once each, logged at their stamps."""
    joints = read_joint_states(bag, '/plant/joint_states')
    k = np.arange(count)
    np.testing.assert_array_equal(joints['stamp_ns'], k * PERIOD_NS)
    np.testing.assert_array_equal(joints['position'], np.stack([k, -k], axis=1))
    assert joints['names'] == ['joint1', 'joint2']
    raw = open_bag(bag).raw_messages('/plant/joint_states')
    np.testing.assert_array_equal(raw.log_time_ns, k * PERIOD_NS)


def test_run_finished_closes_the_bag_with_every_message(graph):
    recorder, plant = graph()
    plant.publish_steps(500)
    plant.publish_state(state='finished', steps=500, clock_every=CLOCK_EVERY)
    assert recorder.wait() == 0, recorder.output()

    assert_steps_recorded(recorder.bag, 500)
    counts = topic_counts(recorder.bag)
    assert counts['/plant/joint_states'] == 500
    assert counts['/clock'] == 50
    clock = open_bag(recorder.bag).raw_messages('/clock')
    np.testing.assert_array_equal(clock.log_time_ns, np.arange(0, 500, 10) * PERIOD_NS)
    # A message without a header is logged at the latest sim time seen when it arrives;
    # DDS does not order run_info before the other topics' first messages.
    (info_time, info), = read_strings(recorder.bag, '/flexjoint/run_info')
    assert info == RUN_INFO and 0 <= info_time <= 499 * PERIOD_NS
    (state_time, state), = read_strings(recorder.bag, '/flexjoint/run_state')
    assert yaml.safe_load(state)['state'] == 'finished'
    assert 0 <= state_time <= 499 * PERIOD_NS  # the latest sim time seen
    custom = custom_data(recorder.bag)
    assert yaml.safe_load(custom.pop('flexjoint_ros.run_summary')) == {
        'ended': 'finished', 'steps': 500, 'complete': True, 'missing': {}, 'dropped': {},
        'duplicates': {}}
    assert custom == yaml.safe_load(CUSTOM_YAML)
    info = yaml.safe_load((recorder.bag / 'metadata.yaml').read_text())
    qos = {t['topic_metadata']['name']: t['topic_metadata']['offered_qos_profiles']
           for t in info['rosbag2_bagfile_information']['topics_with_message_count']}
    assert qos['/flexjoint/run_info'][0]['durability'] == 'transient_local'
    assert qos['/plant/joint_states'][0]['reliability'] == 'reliable'
    assert 'closed bag' in recorder.output()


def test_a_short_bag_is_a_failed_run_naming_the_topic_and_the_missing_stamps(graph):
    recorder, plant = graph(drain_timeout_s=1.0)
    plant.publish_steps(20)
    # all 20 written before the 1 s drain starts: a lost sample is repaired only at its
    # writer's next heartbeat (3 s), which the short drain would not wait for
    plant.all_acked()
    plant.wait_for_report(recorder, **{'recorded[/plant/joint_states]': 20,
                                       'recorded[/clock]': 2})
    plant.publish_state(state='finished', steps=30, clock_every=CLOCK_EVERY)
    assert recorder.wait() == 1, recorder.output()
    assert_steps_recorded(recorder.bag, 20)
    assert ('/plant/joint_states 20 of 30 (missing stamps 0.0020 s to 0.0029 s)'
            in recorder.output())
    summary = yaml.safe_load(custom_data(recorder.bag)['flexjoint_ros.run_summary'])
    assert summary['complete'] is False
    assert summary['missing'] == {'/plant/joint_states': {'recorded': 20, 'expected': 30},
                                  '/clock': {'recorded': 2, 'expected': 3}}


def _summary(bag: Path) -> dict:
    return yaml.safe_load(custom_data(bag)['flexjoint_ros.run_summary'])


def test_foreign_messages_neither_enter_the_bag_nor_erase_real_samples(graph):
    """Garbage and wrong stamps on a recorded topic are counted, not recorded."""
    recorder, plant = graph()
    plant.publish_steps(100)
    bad = {
        'future': plant.step_message(7, 100 * 1_000_000_000),   # 100 s: erased the rest
        'past': plant.step_message(3),
        'off_period': plant.step_message(5, 100 * PERIOD_NS + 1),
    }
    nan = plant.step_message(100)
    nan.position = [math.nan, 0.0]
    names = plant.step_message(100)
    names.name = ['joint2', 'jointX']
    for msg in bad.values():
        plant.joints.publish(msg)
    plant.joints.publish(nan)
    plant.joints.publish(names)
    plant.joints.publish(plant.step_message(99))        # a resent step, byte for byte
    plant.publish_steps(100)
    plant.publish_state(state='finished', steps=200, clock_every=CLOCK_EVERY)
    assert recorder.wait() == 0, recorder.output()
    assert_steps_recorded(recorder.bag, 200)
    summary = _summary(recorder.bag)
    assert summary['complete'] is True
    assert summary['dropped'] == {'/plant/joint_states': {
        'future': 1, 'past': 1, 'off_period': 1, 'malformed': 2}}
    assert summary['duplicates'] == {'/plant/joint_states': 1}


def test_two_different_messages_of_one_step_fail_the_run(graph):
    """A second publisher on a step topic (issue 22): never a complete bag."""
    recorder, plant = graph()
    plant.publish_steps(10)
    forged = plant.step_message(9)
    forged.position = [42.0, 0.0]
    plant.joints.publish(forged)
    assert recorder.wait() == 1, recorder.output()
    summary = _summary(recorder.bag)
    assert summary['complete'] is False and summary['ended'] == 'failed'
    assert summary['reason'] == (
        'bag_recorder: two different messages on /plant/joint_states for step 9 (stamp '
        '900000 ns): a second publisher on a lockstep topic (conflicting_repeat)')
    assert summary['dropped'] == {'/plant/joint_states': {'conflicting_repeat': 1}}


def test_a_foreign_run_info_is_not_recorded(graph):
    recorder, plant = graph()
    plant.run_info.publish(String(data='scenario: someone else\n'))
    # DDS does not order it before run_state: the run may only end once it was dropped
    plant.wait_for_report(recorder, **{'dropped[/flexjoint/run_info] foreign': 1})
    plant.publish_steps(10)
    plant.publish_state(state='finished', steps=10, clock_every=CLOCK_EVERY)
    assert recorder.wait() == 0, recorder.output()
    assert [text for _, text in read_strings(recorder.bag, '/flexjoint/run_info')] == [
        RUN_INFO]
    assert _summary(recorder.bag)['dropped'] == {'/flexjoint/run_info': {'foreign': 1}}


def test_a_bad_run_state_is_counted_under_a_fixed_category(graph):
    """The error text is a warning's detail, never a drop key: the keys stay bounded."""
    recorder, plant = graph()
    plant.publish_state(state='finished', steps=-3, clock_every=CLOCK_EVERY)
    plant.wait_for_report(recorder, **{'dropped[/flexjoint/run_state] malformed': 1})
    plant.publish_steps(10)
    plant.publish_state(state='finished', steps=10, clock_every=CLOCK_EVERY)
    assert recorder.wait() == 0, recorder.output()
    assert_steps_recorded(recorder.bag, 10)
    assert _summary(recorder.bag)['dropped'] == {'/flexjoint/run_state': {'malformed': 1}}
    assert 'bad run_state: steps -3' in recorder.output()


def test_run_failed_closes_at_once_and_exits_1(graph):
    recorder, plant = graph()
    plant.publish_steps(10)
    plant.all_acked()
    # acknowledged is in the recorder's DDS queue, not yet written: wait for its count
    plant.wait_for_report(recorder, **{'recorded[/plant/joint_states]': 10,
                                       'recorded[/clock]': 1})
    plant.publish_state(state='failed', steps=100, clock_every=CLOCK_EVERY, reason='boom')
    assert recorder.wait() == 1, recorder.output()
    assert_steps_recorded(recorder.bag, 10)
    assert 'boom' in recorder.output()


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM])
def test_signal_mid_stream_closes_a_readable_bag(graph, signum):
    recorder, plant = graph()
    plant.publish_steps(200)
    plant.all_acked()
    # acknowledged is received by DDS: wait until the recorder says it wrote them
    plant.wait_for_report(recorder, **{'recorded[/plant/joint_states]': 200,
                                       'recorded[/clock]': 20})
    plant.publish_steps(50)
    recorder.process.send_signal(signum)
    plant.publish_steps(50)
    assert recorder.wait() == 0, recorder.output()
    assert (recorder.bag / 'metadata.yaml').is_file()
    count = topic_counts(recorder.bag)['/plant/joint_states']
    assert 200 <= count <= 300
    assert_steps_recorded(recorder.bag, count)
    assert f'{signal.Signals(signum).name}: closing the bag' in recorder.output()
    summary = _summary(recorder.bag)
    assert summary['ended'] == signal.Signals(signum).name and summary['complete'] is False


def test_sigkill_leaves_chunks_that_recover_salvages(graph, tmp_path):
    recorder, plant = graph(chunk_size_bytes=4096)
    plant.publish_steps(300)
    plant.all_acked()
    plant.wait_for_report(recorder, **{'recorded[/plant/joint_states]': 300,
                                       'recorded[/clock]': 30})
    # the recorder writes its open chunk out once a second: kill once the file holds all
    wait_on_disk(recorder, {'/plant/joint_states': 300, '/clock': 30})
    recorder.kill()
    assert not (recorder.bag / 'metadata.yaml').exists()
    with pytest.raises(BagError, match='flexjoint bag recover'):
        open_bag(recorder.bag)
    scanned = _mcap.scan((recorder.bag / 'bag.mcap').read_bytes())
    assert scanned.complete_chunks >= 5

    counts = recover(recorder.bag, tmp_path / 'recovered')
    assert counts['/plant/joint_states'] == 300
    assert counts['/clock'] == 30
    assert_steps_recorded(tmp_path / 'recovered', 300)
    assert custom_data(tmp_path / 'recovered') == {'flexjoint_ros.run_info': RUN_INFO}


@pytest.mark.parametrize('args, words', [
    (['-p', "topics:=['/a:std_msgs/msg/String']"], "parameter 'bag_path' is required"),
    (['-p', 'bag_path:={bag}', '-p', "topics:=['/a']"], "parameter 'topics'"),
    (['-p', 'bag_path:={bag}', '-p', "topics:=['/a:no_msgs/msg/Nothing']"], 'no_msgs'),
    (['-p', 'bag_path:={tmp}', '-p', "topics:=['/a:std_msgs/msg/String']"], 'exists already'),
    (['-p', 'bag_path:={bag}', '-p', f'topics:={TOPICS}', '-p',
      "writers:=['/plant/joint_states']"], "parameter 'writers': '/plant/joint_states'"),
    (['-p', 'bag_path:={bag}', '-p', f'topics:={TOPICS}', '-p',
      "writers:=['/plant/joint_states=a/b']"], "'a/b' is not a node name"),
    (['-p', 'bag_path:={bag}', '-p', f'topics:={TOPICS}', '-p',
      "writers:=['/flexjoint/run_info=plant']"], 'is not a per-step topic or /clock'),
])
def test_bad_parameters_exit_2_naming_them(tmp_path, args, words):
    args = [a.format(bag=tmp_path / 'bag', tmp=tmp_path) for a in args]
    env = transport.graph_environment(domain_id=unique_domain_id())
    env.setdefault('AMENT_PREFIX_PATH', sys.prefix)
    env.setdefault('ROS_LOG_DIR', str(tmp_path / 'ros_log'))
    before = _shm_files()
    process = subprocess.Popen(
        [sys.executable, '-m', 'flexjoint_ros.nodes.bag_recorder', '--ros-args', *args],
        cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        output, _ = process.communicate(timeout=EXIT_TIMEOUT_S)
    finally:
        if process.poll() is None:
            process.send_signal(signal.SIGINT)
            try:
                process.wait(timeout=GRACE_S)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
                remove_dead_shm(before)
    assert process.returncode == 2, output
    assert words in output
    assert not (tmp_path / 'bag').exists()
