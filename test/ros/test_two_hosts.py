"""
A cell controller on another host: two network namespaces, one veth pair.

The graph runs in namespace A (127.0.100.1); a plain rclpy subscriber of
``/estimated_wrench`` with a ROS install's default middleware settings runs in
namespace B (127.0.100.2), with a correct QoS (reliable, KEEP_LAST 10000).

- ``--discovery subnet --wait-subscribers 1``: the graph stays on A's loopback, a gateway
  republishes the estimates; B, an outsider, receives every one (one per step), discovers
  the gateway's writers and nothing else, and its forgeries (a parameter set, run_state,
  parameter_changes, the same-stamp race) change no sample of the bag;
- the default (``localhost``): B receives nothing, and the run is complete;
- the graph split over A (plant, recorder) and B (encoder, controller, process force,
  observer), ``--nodes`` and ``--certs`` on each side (TLS only): the bag equals the core
  loop's (which the one-host graph equals bit for bit, test_graph.py), the far part ends
  by itself once the plant and the recorder have left, and a participant on B with a
  certificate of another CA discovers no node and injects nothing, while one with B's
  own certificate discovers the graph.
"""

from pathlib import Path
import signal
import subprocess
import sys

import cell_controller
from netns_helpers import ADDRESSES, cell_env, in_namespace, two_hosts
import numpy as np
import outsider
import pytest
from run_helpers import env as graph_env
import tls_outsider
import yaml

from flexjoint_ros.bag import reader
from flexjoint_ros.bag.reader import custom_data, read_strings
from flexjoint_ros.core.simulation import simulate
from flexjoint_ros.ros import tls, topics
from flexjoint_ros.tools.bagdata import history_of, scenario_of
from flexjoint_ros.tools.certs import make_certs
from flexjoint_ros.tools.domains import free_domain_id

pytestmark = pytest.mark.graph

REPO = Path(__file__).resolve().parents[2]
DURATION_S = 0.05
N_STEPS = int(round(DURATION_S / 1e-4)) + 1
# the gateway's run: the 5001 of 5001 estimates
GATEWAY_DURATION_S = 0.5
GATEWAY_STEPS = int(round(GATEWAY_DURATION_S / 1e-4)) + 1
LISTEN_UNTIL_KILLED_S = 24 * 3600.0


def start_subscriber(namespace: str, domain: int, want: int, listen_s: float,
                     script: str = cell_controller.SCRIPT):
    # the cell PC's side: nothing of flexjoint_ros, only rclpy and a ROS install's defaults
    proc = subprocess.Popen(in_namespace(namespace, [sys.executable, script,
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


def run_in(namespace: str, bag: Path, domain: int, *extra, duration_s: float = DURATION_S):
    cmd = in_namespace(namespace, [
        sys.executable, '-m', 'flexjoint_ros.tools.cli', 'run', '--bag', str(bag),
        '--duration', str(duration_s), '--no-report', '--timeout', '200',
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


def test_gateway_gives_the_network_the_estimates_and_nothing_else(hosts, domain, tmp_path):
    far = start_subscriber(hosts[1], domain, GATEWAY_STEPS, 400.0, outsider.SCRIPT)
    try:
        code, err = finish(run_in(hosts[0], tmp_path / 'bag', domain, '--discovery', 'subnet',
                                  '--wait-subscribers', '1', duration_s=GATEWAY_DURATION_S),
                           timeout_s=400)
        seen = outsider.report(far.communicate(timeout=120)[0])
    finally:
        far.kill()
    assert code == 0, err[-3000:]
    assert '--wait-subscribers 1: 1 of 1 external subscribers of /estimated_wrench' in err
    assert (seen['received'], seen['in_order']) == (GATEWAY_STEPS, True), seen
    # one node on the network, a writer of the estimates (and rclpy's own parameter events,
    # which it never sends: it has no parameter service); no reader, no service
    assert seen['nodes'] == {'/flexjoint_gateway': {
        'publishers': ['/estimated_wrench', '/parameter_events'], 'subscribers': [],
        'services': []}}, seen['nodes']
    assert seen['parameter_sets'] == []
    assert min(seen['forged'].values()) > 0, seen['forged']
    # the forgeries changed nothing: every step as the core loop computes it (which the
    # one-host graph equals bit for bit), no change recorded, the run complete
    bag = tmp_path / 'bag'
    history, core = history_of(bag), simulate(scenario_of(bag))
    assert len(history.stamp_ns) == GATEWAY_STEPS
    for field in ('stamp_ns', 'state', 'measured_q_m', 'measured_qd_m', 'gamma_m', 'force',
                  'q_ref', 'qd_ref', 'est_q', 'est_qd', 'est_force'):
        assert np.array_equal(getattr(history, field), getattr(core, field)), field
    assert list(read_strings(bag, '/flexjoint/parameter_changes')) == []
    summary = yaml.safe_load(custom_data(bag)['flexjoint_ros.run_summary'])
    assert (summary['ended'], summary['complete'], summary['steps']) == (
        'finished', True, GATEWAY_STEPS), summary
    assert 'gateway: /estimated_wrench 5001 forwarded, 0 dropped' in err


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


def start_participant(namespace: str, env: dict, mode: str, listen_s: float, *want):
    proc = subprocess.Popen(in_namespace(namespace, [sys.executable, tls_outsider.SCRIPT,
                                                      mode, str(listen_s), *want]),
                            env=env, stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == 'started'
    return proc


def participant_report(proc, stop: bool = False, timeout_s: float = 120) -> dict:
    if stop:
        proc.send_signal(signal.SIGINT)
    try:
        out, _ = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate()
    return tls_outsider.report(out)


def test_graph_split_over_tls_equals_the_one_host_graph_and_admits_no_outsider(hosts, domain,
                                                                              tmp_path):
    # as the README says: `flexjoint certs`, then --nodes and --certs DIR/HOST on each side
    certs, rogue = tmp_path / 'certs', tmp_path / 'rogue'
    make_certs(certs, [f'a={ADDRESSES[0]}', f'b={ADDRESSES[1]}'], days=1)
    make_certs(rogue, [f'x={ADDRESSES[1]}'], days=1)
    host_b = tls.TlsHost(certs / 'b')
    # the outsider on host b trusts the run's CA, has a certificate of another CA and
    # tries every port of the graph
    (tmp_path / 'rogue.xml').write_text(tls_outsider.foreign_profile(host_b, domain,
                                                                     rogue / 'x'))
    # the vantage point works: a participant of host b itself, in the visualizer's slot
    # (not run here), discovers the graph
    (tmp_path / 'own.xml').write_text(host_b.profile(domain, tls.SLOTS['visualizer']))
    (tmp_path / 'openssl.cnf').write_text(tls.openssl_conf_text())
    base = dict(cell_env(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='SUBNET')
    outsider = start_participant(hosts[1], dict(
        base, FASTRTPS_DEFAULT_PROFILES_FILE=str(tmp_path / 'rogue.xml')), 'forge',
        LISTEN_UNTIL_KILLED_S)
    own = start_participant(hosts[1], dict(
        base, FASTRTPS_DEFAULT_PROFILES_FILE=str(tmp_path / 'own.xml'),
        OPENSSL_CONF=str(tmp_path / 'openssl.cnf')), 'watch', 150.0, 'plant_simulator',
        'observer')
    try:
        recorder_side = run_in(hosts[0], tmp_path / 'split', domain, '--certs', certs / 'a',
                               '--nodes', 'plant_simulator,bag_recorder')
        other_side = run_in(hosts[1], tmp_path / 'unused', domain, '--certs', certs / 'b',
                            '--nodes',
                            'encoder_quantizer,axis_controller,process_force,observer')
        code_a, err_a = finish(recorder_side)
        # the far part ends by itself once it saw the plant and the recorder leave
        code_b, err_b = finish(other_side, timeout_s=60)
        seen_by_own = participant_report(own)
    finally:
        seen_by_outsider = participant_report(outsider, stop=True)
        own.kill()
    assert code_a == 0, err_a[-3000:] + '\n-- other side:\n' + err_b[-2000:]
    assert code_b == 0, err_b[-3000:]
    assert 'TLS only, this host b (127.0.100.2)' in err_b
    assert 'left the graph' in err_b
    assert not (tmp_path / 'unused').exists()
    assert {'plant_simulator', 'observer'} <= seen_by_own['seen'], seen_by_own
    # the outsider discovered nothing, received nothing, and its forgeries reached no one
    assert seen_by_outsider['seen'] == set(), seen_by_outsider
    assert seen_by_outsider['estimates'] == 0 and seen_by_outsider['forged'] > 0
    split = step_messages(tmp_path / 'split')
    assert {n: len(m) for n, m in split.items()} == {n: N_STEPS for n in topics.PER_STEP}
    history, core = history_of(tmp_path / 'split'), simulate(scenario_of(tmp_path / 'split'))
    for field in ('stamp_ns', 'state', 'measured_q_m', 'measured_qd_m', 'gamma_m', 'force',
                  'q_ref', 'qd_ref', 'est_q', 'est_qd', 'est_force'):
        assert np.array_equal(getattr(history, field), getattr(core, field)), field
