"""
Two robots on one DDS domain: ``flexjoint run --namespace`` keeps them apart.

``/robot1`` runs the paper's path, ``/robot2`` the same path started 30 mm further in
-x, so that every one of its messages differs from robot 1's from step 0 on, and a
different number of steps: a message of the other robot in a bag, its run_state or
its ready flags reaching the wrong plant would break the bit-for-bit equality with the
core loop, the counts, or the run summary's foreign traffic (dropped, duplicates).
The bag tools then read the namespaced bags (replay, replay --out, bag recover).
"""

import os
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest
from run_helpers import env as graph_env, leased_domain_id
import yaml

from flexjoint_ros.bag import reader
from flexjoint_ros.bag.recover import recover
from flexjoint_ros.core.simulation import simulate
from flexjoint_ros.ros import topics
from flexjoint_ros.tools.bagdata import history_of, namespace_of, scenario_of
from flexjoint_ros.tools.param_changes import parameter_changes
from flexjoint_ros.tools.play import topic_names
from flexjoint_ros.tools.replay import replay, write_replay_bag

pytestmark = pytest.mark.graph

REPO = Path(__file__).resolve().parents[2]
ROBOTS = {'/robot1': 0.03, '/robot2': 0.04}   # namespace: sim seconds
FIELDS = ('stamp_ns', 'state', 'measured_q_m', 'measured_qd_m', 'gamma_m', 'force', 'q_ref',
          'qd_ref', 'est_q', 'est_qd', 'est_force')


def shifted_scenario(path: Path) -> Path:
    """Write the paper scenario with the tool line (and the stock with it) 30 mm in -x."""
    doc = yaml.safe_load((REPO / 'config' / 'scenario_paper.yaml').read_text())
    params = doc['/**']['ros__parameters']
    for group in ('path', 'workpiece'):
        params[group]['line_origin_m'] = [0.42, -0.26]
    params['scenario']['name'] = 'paper_shifted'
    path.write_text(yaml.safe_dump(doc))
    return path


def start(bag: Path, namespace: str, duration_s: float, domain: int, *extra):
    cmd = [sys.executable, '-m', 'flexjoint_ros.tools.cli', 'run', *extra, '--bag', str(bag),
           '--duration', str(duration_s), '--no-report', '--timeout', '200',
           '--domain-id', str(domain), '--namespace', namespace]
    return subprocess.Popen(cmd, env=graph_env(), cwd=REPO, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def test_two_robots_on_one_domain_do_not_mix(tmp_path):
    domain = leased_domain_id()
    scenario2 = shifted_scenario(tmp_path / 'shifted.yaml')
    bags = {ns: tmp_path / ns.strip('/') for ns in ROBOTS}
    procs = {'/robot1': start(bags['/robot1'], '/robot1', ROBOTS['/robot1'], domain),
             '/robot2': start(bags['/robot2'], '/robot2', ROBOTS['/robot2'], domain,
                              str(scenario2))}
    for ns, proc in procs.items():
        try:
            _, err = proc.communicate(timeout=240)
        except subprocess.TimeoutExpired:
            proc.kill()
            _, err = proc.communicate()
        assert proc.returncode == 0, f'{ns}: {err[-3000:]}'
        assert f'namespace {ns}' in err

    histories = {}
    for ns, bag in bags.items():
        n_steps = int(round(ROBOTS[ns] / 1e-4)) + 1
        assert namespace_of(bag) == ns
        counts = reader.topic_counts(bag)
        assert all(name.startswith(ns + '/') for name in counts), sorted(counts)
        assert {counts[topics.resolve(ns, t)] for t in topics.PER_STEP} == {n_steps}
        assert counts[topics.resolve(ns, topics.CLOCK)] == -(-n_steps // 10)
        summary = yaml.safe_load(reader.custom_data(bag)['flexjoint_ros.run_summary'])
        assert (summary['complete'], summary['dropped'], summary['duplicates']) == \
            (True, {}, {}), summary
        history, core = history_of(bag), simulate(scenario_of(bag))
        assert len(history) == len(core) == n_steps
        for field in FIELDS:
            assert np.array_equal(getattr(history, field), getattr(core, field)), (ns, field)
        histories[ns] = history
    # the two robots really differ, in every sample
    assert np.all(histories['/robot1'].state[:301, 0] != histories['/robot2'].state[:301, 0])

    # the bag tools on a namespaced bag: replay with the recorded tuning is the recorded
    # estimate, its new bag and a recovered copy keep the namespace
    bag = bags['/robot2']
    assert parameter_changes(bag) == []
    result = replay(bag)
    _, q_hat, qd_hat, f_hat, _, _ = result['_estimates']
    assert np.array_equal(q_hat, histories['/robot2'].est_q)
    assert np.array_equal(f_hat[:, :2], histories['/robot2'].est_force)
    out = tmp_path / 'replayed'
    counts = write_replay_bag(bag, out, result)
    assert '/robot2/recorded/estimated_wrench' in counts
    assert np.array_equal(history_of(out).est_q, histories['/robot2'].est_q)
    os.remove(next(bag.glob('*.mcap')).with_name('metadata.yaml'))   # a recorder that died
    recovered = tmp_path / 'recovered'
    recover(bag, recovered)
    assert namespace_of(recovered) == '/robot2'
    assert np.array_equal(history_of(recovered).state, histories['/robot2'].state)


@pytest.mark.parametrize('given, namespace', [
    ('', '/'), ('/', '/'), ('robot1', '/robot1'), ('/robot1/', '/robot1'),
    ('/cell_2/robot1', '/cell_2/robot1')])
def test_a_namespace_is_normalised_like_rcl(given, namespace):
    assert topics.namespace(given) == namespace


@pytest.mark.parametrize('given', ['/1robot', '/robot-1', '/robot 1'])
def test_a_bad_namespace_is_refused_naming_the_token(given):
    with pytest.raises(ValueError, match='is not a valid name token'):
        topics.namespace(given)


def test_names_are_applied_and_stripped_in_one_place():
    assert topics.resolve('/robot1', topics.CLOCK) == '/robot1/clock'
    assert topics.resolve('/', topics.CLOCK) == '/clock'
    assert topics.resolve('/robot1', topics.DIAGNOSTICS) == '/diagnostics'
    assert topics.relative('/robot1', '/robot1/plant/joint_states') == 'plant/joint_states'
    assert topics.relative('/robot1', '/robot2/plant/joint_states') == \
        '/robot2/plant/joint_states'
    # play's --topics: relative, absolute or with the bag's namespace, all one topic
    assert topic_names(['motor_encoder/joint_states', '/motor_encoder/joint_states',
                        '/robot1/motor_encoder/joint_states'], '/robot1') == \
        (topics.ENCODER_JOINT_STATES,)
