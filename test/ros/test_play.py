"""
``flexjoint play`` against a live observer process, recorded by a subscriber here.

A short run is recorded once; an observer with another tuning (observer.a
1500 instead of 2000) runs in its own process on a private DDS domain; the
recorded measurements and commands are played to it; this process records
its output. Lockstep, the live estimates equal ``flexjoint replay``'s with the
same tuning bit for bit; with ``--rate`` the play is paced and estimates come.
"""

import os
from pathlib import Path
import re
import subprocess
import sys
import time

import numpy as np
import pytest
import rclpy
from rclpy.context import Context
import yaml

from flexjoint_ros.ros import qos, topics, transport
from flexjoint_ros.ros.convert import stamp_to_ns
from flexjoint_ros.ros.spin import make_executor
from flexjoint_ros.tools.bagdata import history_of
from flexjoint_ros.tools.domains import free_domain_id
from flexjoint_ros.tools.replay import replay
from flexjoint_ros.tools.runner import terminate_children

REPO = Path(__file__).resolve().parents[2]
CONFIG = REPO / 'config'
DURATION_S = 0.3
N_STEPS = int(round(DURATION_S / 1e-4)) + 1
NEW_A = 1500.0


def _env(domain: int, tmp_path: Path, repo_on_path: bool = True) -> dict:
    env = transport.graph_environment(domain_id=domain)
    env['ROS_LOG_DIR'] = str(tmp_path / 'ros_log')
    if repo_on_path:
        env['PYTHONPATH'] = str(REPO) + os.pathsep + env.get('PYTHONPATH', '')
    return env


@pytest.fixture(scope='module')
def bag(short_recorded_run):
    """Return the session's 0.3 s run (read-only: play only reads it)."""
    path, _ = short_recorded_run
    assert len(history_of(path)) == N_STEPS      # the session run is DURATION_S long
    return path


@pytest.fixture(scope='module')
def replayed(bag):
    return replay(bag, {'observer.a': NEW_A})


def observer_command(tmp_path: Path) -> tuple:
    """
    Return (argv prefix, whether the repo must be on PYTHONPATH) to start the observer.

    The installed console script when this interpreter's environment has the
    package installed (the project's .venv), else the module from the repo.
    """
    script = os.path.join(sys.prefix, 'bin', 'observer')
    if os.path.exists(script):
        env = {k: v for k, v in os.environ.items() if k != 'PYTHONPATH'}
        probe = subprocess.run([sys.executable, '-c', 'import flexjoint_ros'], cwd=tmp_path,
                               env=env, capture_output=True, timeout=60)
        if probe.returncode == 0:
            return [script], False
    return [sys.executable, '-m', 'flexjoint_ros.nodes.observer'], True


class Recorder:
    """A subscriber in this process (private context) of the observer's two outputs."""

    def __init__(self, domain: int):
        from geometry_msgs.msg import WrenchStamped
        from sensor_msgs.msg import JointState

        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.executor = make_executor(self.context)
        self.node = rclpy.create_node('play_test_recorder', context=self.context)
        self.executor.add_node(self.node)
        self.states, self.wrenches, self.arrivals = [], [], []
        self.node.create_subscription(JointState, topics.OBSERVER_JOINT_STATES,
                                      self._on_state, qos.DEEP)
        self.node.create_subscription(WrenchStamped, topics.ESTIMATED_WRENCH,
                                      self._on_wrench, qos.DEEP)

    def _on_state(self, msg) -> None:
        self.states.append((stamp_to_ns(msg.header.stamp), tuple(msg.position),
                            tuple(msg.velocity), tuple(msg.effort)))
        self.arrivals.append(time.monotonic())

    def _on_wrench(self, msg) -> None:
        f = msg.wrench.force
        self.wrenches.append((stamp_to_ns(msg.header.stamp), (f.x, f.y, f.z),
                              msg.header.frame_id))

    def spin_until(self, condition, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while not condition():
            if time.monotonic() > deadline:
                return False
            self.executor.spin_once(timeout_sec=0.01)
        return True

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


class Live:
    """The observer process with the new tuning, and the recorder, on one private domain."""

    def __init__(self, tmp_path: Path):
        self.tmp_path = tmp_path
        self.lease = free_domain_id()      # held (a lock file) until close()
        self.domain = self.lease.domain
        params = tmp_path / 'new.yaml'
        # observer/joint_states=2: the player's reader and the recorder's; the observer's
        # ready flag then means both are matched, so neither misses the first estimates.
        params.write_text(yaml.safe_dump({'observer': {'ros__parameters': {
            'observer': {'a': NEW_A},
            'expected_subscribers': [f'{topics.OBSERVER_JOINT_STATES}=2',
                                     f'{topics.ESTIMATED_WRENCH}=1']}}}), encoding='utf-8')
        argv, repo_on_path = observer_command(tmp_path)
        argv = argv + ['--ros-args']
        for path in (CONFIG / 'robot.yaml', CONFIG / 'scenario_paper.yaml',
                     CONFIG / 'observer.yaml', params):
            argv += ['--params-file', str(path)]
        self.log_path = tmp_path / 'observer.log'
        self.log = self.log_path.open('w')
        self.observer = self.recorder = None
        try:
            self.observer = subprocess.Popen(
                argv, env=_env(self.domain, tmp_path, repo_on_path), stdout=self.log,
                stderr=subprocess.STDOUT, start_new_session=True)
            self.recorder = Recorder(self.domain)
        except BaseException:
            self.close()
            raise

    def play(self, bag: Path, *extra: str, timeout_s: float = 60.0) -> str:
        """Run ``flexjoint play`` while spinning the recorder; return its stderr."""
        # what the recorder holds is this play's: a test's wait cannot be met by the last one
        for received in (self.recorder.states, self.recorder.wrenches, self.recorder.arrivals):
            received.clear()
        err_path = self.tmp_path / 'play.err'
        with err_path.open('w') as err:
            proc = subprocess.Popen(
                [sys.executable, '-m', 'flexjoint_ros.tools.cli', 'play', str(bag),
                 '--domain-id', str(self.domain), '--timeout', '20', *extra],
                env=_env(self.domain, self.tmp_path), cwd=REPO, stdout=subprocess.DEVNULL,
                stderr=err, start_new_session=True)
            try:
                finished = self.recorder.spin_until(lambda: proc.poll() is not None,
                                                    timeout_s)
            finally:
                _stop(proc)
        stderr = err_path.read_text()
        assert finished, f'play did not end within {timeout_s} s: {stderr[-2000:]}'
        assert proc.returncode == 0, stderr[-2000:] + self.observer_log()
        return stderr

    def observer_log(self) -> str:
        self.log.flush()
        return '\nobserver log:\n' + self.log_path.read_text()[-2000:]

    def close(self) -> None:
        try:
            if self.observer is not None:
                _stop(self.observer)
        finally:
            self.log.close()
            if self.recorder is not None:
                self.recorder.close()
            self.lease.release()


def _stop(proc) -> None:
    """SIGINT the process group, SIGKILL it after the grace period (the runner's teardown)."""
    terminate_children({'process': proc})


@pytest.fixture
def live(tmp_path):
    graph = Live(tmp_path)
    try:
        yield graph
    finally:
        graph.close()


def test_lockstep_play_equals_replay_bit_for_bit(bag, replayed, live):
    """Every estimate of the live observer equals the offline replay with the same tuning."""
    stderr = live.play(bag)
    recorder = live.recorder
    complete = recorder.spin_until(   # a hang guard: the wait ends at the last message
        lambda: len(recorder.states) >= N_STEPS and len(recorder.wrenches) >= N_STEPS, 120.0)
    assert complete, (f'{len(recorder.states)} states, {len(recorder.wrenches)} wrenches of '
                      f'{N_STEPS}' + live.observer_log())
    assert f'played {N_STEPS} steps' in stderr
    assert f'{N_STEPS} estimates received' in stderr

    history, q_hat, qd_hat, f_hat, q_meas, robot = replayed['_estimates']
    expected_stamps = history.stamp_ns.tolist()
    stamps = [s[0] for s in recorder.states]
    assert stamps == expected_stamps          # all 3001, in order, none twice
    assert [w[0] for w in recorder.wrenches] == expected_stamps
    position = np.array([s[1] for s in recorder.states])
    velocity = np.array([s[2] for s in recorder.states])
    effort = np.array([s[3] for s in recorder.states])
    force = np.array([w[1] for w in recorder.wrenches])
    stiffness = np.array(robot.joint_stiffness_nm_per_rad)
    for name, ours, theirs in (('q_hat', position, q_hat), ('qd_hat', velocity, qd_hat),
                               ('joint torque', effort, stiffness * (q_meas - q_hat)),
                               ('F_hat', force[:, :2], f_hat)):
        assert np.array_equal(ours, theirs), (
            f'{name}: max difference {np.abs(ours - theirs).max()}')
    assert not force[:, 2].any()
    assert {w[2] for w in recorder.wrenches} == {topics.TOOL_FRAME}
    # the new tuning was applied: the recorded run (a = 2000) estimated otherwise
    assert not np.array_equal(position, history.est_q)


def _play_at(live, bag, rate: float) -> tuple:
    """Play ``bag`` at ``rate``; return (wall time of the play in s, its nominal, stderr)."""
    stderr = live.play(bag, '--rate', str(rate))
    match = re.search(r'played (\d+) steps, \d+ messages in ([0-9.]+) s', stderr)
    assert match, stderr
    assert int(match.group(1)) == N_STEPS
    return float(match.group(2)), (N_STEPS - 1) * 1e-4 / rate, stderr


def test_rate_paces_the_play_and_estimates_arrive(bag, live):
    """--rate 5 plays the 0.3 s run, never faster than its 0.06 s; every estimate arrives."""
    play_s, nominal_s, stderr = _play_at(live, bag, 5.0)
    # a load can only make the play slower: the upper bound is the soak test's
    assert 0.9 * nominal_s <= play_s, stderr
    recorder = live.recorder
    # Reliable and deep (qos.DEEP holds 1 s of steps): every estimate arrives, in order,
    # the observer working off its backlog after the fast play. A checked wait: an
    # estimate missing is a failure, not a shorter list; 120 s is a hang guard, not a
    # margin (the wait ends at the last estimate).
    complete = recorder.spin_until(lambda: len(recorder.states) >= N_STEPS, 120.0)
    assert complete, f'{len(recorder.states)} of {N_STEPS} estimates' + live.observer_log()
    stamps = [s[0] for s in recorder.states]
    assert stamps == [k * 100_000 for k in range(N_STEPS)]


@pytest.mark.soak
def test_rate_5_plays_within_3_s_of_its_nominal_time(bag, live):
    # Soak: 3 s of slack over the 0.06 s nominal is a wall-clock margin; with the suite in
    # two workers beside two hogs the play took 3.21 s (849 steps/s)
    play_s, nominal_s, stderr = _play_at(live, bag, 5.0)
    assert 0.9 * nominal_s <= play_s <= nominal_s + 3.0, stderr
