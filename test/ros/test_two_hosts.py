"""
A cell controller on another host: two network namespaces, one veth pair.

The graph runs in namespace A (127.0.100.1); a plain rclpy subscriber of
``/estimated_wrench`` with a ROS install's default middleware settings runs in
namespace B (127.0.100.2), with a correct QoS (reliable, KEEP_LAST 10000).

- ``--discovery subnet --wait-subscribers 1``: B receives every sample (one per step);
- the default (``localhost``): B receives nothing, and the run is complete;
- the graph split over A (plant, recorder) and B (encoder, controller, process force,
  observer), ``--nodes`` on each side: the bag equals the core loop's (which the
  one-host graph equals bit for bit, test_graph.py), and the far part ends by itself
  once the plant and the recorder have left.
"""

import os
from pathlib import Path
import subprocess
import sys

import cell_controller
from netns_helpers import in_namespace, two_hosts
import numpy as np
import pytest
from run_helpers import env as graph_env

from flexjoint_ros.bag import reader
from flexjoint_ros.core.simulation import simulate
from flexjoint_ros.ros import topics
from flexjoint_ros.tools.bagdata import history_of, scenario_of
from flexjoint_ros.tools.domains import free_domain_id

pytestmark = pytest.mark.graph

REPO = Path(__file__).resolve().parents[2]
DURATION_S = 0.05
N_STEPS = int(round(DURATION_S / 1e-4)) + 1
LISTEN_UNTIL_KILLED_S = 24 * 3600.0


def cell_env(domain: int) -> dict:
    """Return a cell PC's environment: the domain, Fast DDS, no flexjoint settings."""
    env = {k: v for k, v in os.environ.items()
           if k not in ('FASTRTPS_DEFAULT_PROFILES_FILE', 'ROS_STATIC_PEERS',
                        'ROS_AUTOMATIC_DISCOVERY_RANGE', 'FASTDDS_BUILTIN_TRANSPORTS',
                        'ROS_LOCALHOST_ONLY')}
    env.update(ROS_DOMAIN_ID=str(domain), RMW_IMPLEMENTATION='rmw_fastrtps_cpp')
    return env


def start_subscriber(namespace: str, domain: int, want: int, listen_s: float):
    # the cell PC's side: nothing of flexjoint_ros, only rclpy and a ROS install's defaults
    proc = subprocess.Popen(in_namespace(namespace, [sys.executable, cell_controller.SCRIPT,
                                                      str(want), str(listen_s)]),
                            env=cell_env(domain), stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == 'subscribed'
    return proc


def received(proc, timeout_s: float = 120) -> tuple:
    """Return (count, in order) printed by the subscriber."""
    try:
        out, _ = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate()
    words = out.split()
    assert 'received' in words, out
    i = words.index('received')
    return int(words[i + 1]), words[i + 3] == 'True'


def run_in(namespace: str, bag: Path, domain: int, *extra, timeout_s: float = 240):
    cmd = in_namespace(namespace, [
        sys.executable, '-m', 'flexjoint_ros.tools.cli', 'run', '--bag', str(bag),
        '--duration', str(DURATION_S), '--no-report', '--timeout', '200',
        '--domain-id', str(domain), *extra])
    return subprocess.Popen(cmd, env=graph_env(), cwd=REPO, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def finish(proc, timeout_s: float = 240):
    try:
        out, err = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
    return proc.returncode, err


def step_messages(bag: Path) -> dict:
    """Every per-step topic's messages, as bytes, in file order."""
    opened = reader.open_bag(bag)
    out = {}
    for name in topics.PER_STEP:
        raw = opened.raw_messages('/' + name)
        out[name] = [bytes(raw.message(i)) for i in range(len(raw.length))]
    return out


@pytest.fixture
def hosts():
    with two_hosts() as names:
        yield names


@pytest.fixture
def domain():
    lease = free_domain_id()
    yield lease.domain
    lease.release()


def test_subnet_run_reaches_a_subscriber_on_the_other_host(hosts, domain, tmp_path):
    far = start_subscriber(hosts[1], domain, N_STEPS, 150.0)
    try:
        code, err = finish(run_in(hosts[0], tmp_path / 'bag', domain, '--discovery', 'subnet',
                                  '--wait-subscribers', '1'))
        assert code == 0, err[-3000:]
        assert '--wait-subscribers 1: 1 of 1 external subscribers of /estimated_wrench' in err
        count, in_order = received(far)
    finally:
        far.kill()
    assert (count, in_order) == (N_STEPS, True)


def test_default_run_stays_on_its_host(hosts, domain, tmp_path):
    # listening longer than any run lasts: it exits only on a sample (or the kill below)
    far = start_subscriber(hosts[1], domain, 1, LISTEN_UNTIL_KILLED_S)
    try:
        code, err = finish(run_in(hosts[0], tmp_path / 'bag', domain))
        assert code == 0, err[-3000:]
        # still listening when the run is over: no sample reached it, and it heard the
        # whole run (an event, where a wall-clock bound on the run's length stood)
        assert far.poll() is None, far.communicate()[0]
    finally:
        far.kill()   # still listening: it prints and exits as soon as one sample comes
    out, _ = far.communicate(timeout=30)
    assert 'received' not in out, out
    counts = {name: len(msgs) for name, msgs in step_messages(tmp_path / 'bag').items()}
    assert set(counts.values()) == {N_STEPS}, counts


def test_default_run_waiting_for_a_far_subscriber_gives_up_without_a_bag(hosts, domain,
                                                                        tmp_path):
    far = start_subscriber(hosts[1], domain, 1, 60.0)
    try:
        code, err = finish(run_in(hosts[0], tmp_path / 'bag', domain,
                                  '--wait-subscribers', '1', '--wait-timeout', '3'))
    finally:
        far.kill()
    assert code == 1
    assert '--wait-subscribers 1: 0 of 1 external subscribers of /estimated_wrench' in err
    assert 'no bag written' in err
    assert not (tmp_path / 'bag').exists()


def test_graph_split_over_two_hosts_equals_the_one_host_graph(hosts, domain, tmp_path):
    # as the README says: the same --domain-id and --discovery subnet, --nodes on each side
    recorder_side = run_in(hosts[0], tmp_path / 'split', domain, '--discovery', 'subnet',
                           '--nodes', 'plant_simulator,bag_recorder')
    other_side = run_in(hosts[1], tmp_path / 'unused', domain, '--discovery', 'subnet',
                        '--nodes', 'encoder_quantizer,axis_controller,process_force,observer')
    code_a, err_a = finish(recorder_side)
    # the far part ends by itself once it saw the plant and the recorder leave
    code_b, err_b = finish(other_side, timeout_s=60)
    assert code_a == 0, err_a[-3000:] + '\n-- other side:\n' + err_b[-2000:]
    assert code_b == 0, err_b[-3000:]
    assert 'left the graph' in err_b
    assert not (tmp_path / 'unused').exists()
    split = step_messages(tmp_path / 'split')
    assert {n: len(m) for n, m in split.items()} == {n: N_STEPS for n in topics.PER_STEP}
    history, core = history_of(tmp_path / 'split'), simulate(scenario_of(tmp_path / 'split'))
    for field in ('stamp_ns', 'state', 'measured_q_m', 'measured_qd_m', 'gamma_m', 'force',
                  'q_ref', 'qd_ref', 'est_q', 'est_qd', 'est_force'):
        assert np.array_equal(getattr(history, field), getattr(core, field)), field
