"""
The node graph end to end: equal to the core loop, lossless, isolated, observable.

Each test runs ``flexjoint run`` as a user would (its own DDS domain, every node
its own process unless ``--single-process``) and reads the bag back.
"""

import math
import os
from pathlib import Path
import signal
import subprocess
import sys

import cell_controller
import numpy as np
import pytest
from run_helpers import env as _env, leased_domain_id, record
import yaml

from flexjoint_ros.bag import reader
from flexjoint_ros.core.simulation import simulate
from flexjoint_ros.ros import topics
from flexjoint_ros.tools.analysis import format_table, paper_table
from flexjoint_ros.tools.bagdata import history_of, run_info, scenario_of
from flexjoint_ros.tools.param_changes import parameter_changes

pytestmark = pytest.mark.graph

REPO = Path(__file__).resolve().parents[2]
# first contact at 0.531 s: 0.7 s gives the entry, the steady cut and more than 50 ms of
# cutting (the session's run, conftest.recorded_run)
DURATION_S = 0.7
N_STEPS = int(round(DURATION_S / 1e-4)) + 1
# the runs that ask no window of the cut: lossless beside a hog, an external subscriber
SHORT_S = 0.3
N_SHORT = int(round(SHORT_S / 1e-4)) + 1


def run_cli(bag: Path, *extra, duration_s=DURATION_S, timeout=240, check=True,
            environment=None):
    """Run the graph into ``bag`` (see run_helpers.record); return (bag, result)."""
    return record(bag, duration_s, *extra, timeout_s=timeout, check=check,
                  environment=environment)


@pytest.fixture(scope='module')
def multi_bag(recorded_run):
    """Return the session's 0.7 s multi-process run: the command run_cli would run."""
    return recorded_run


def test_graph_equals_core_loop_bit_for_bit(multi_bag):
    """Every recorded per-step topic equals the in-process loop exactly (float64 end to end)."""
    bag, _ = multi_bag
    history = history_of(bag)
    scenario = scenario_of(bag)
    core = simulate(scenario)
    assert len(history) == len(core) == N_STEPS
    for field in ('stamp_ns', 'state', 'measured_q_m', 'measured_qd_m', 'gamma_m', 'force',
                  'q_ref', 'qd_ref', 'est_q', 'est_qd', 'est_force'):
        ours, theirs = getattr(history, field), getattr(core, field)
        assert np.array_equal(ours, theirs), (
            f'{field}: max difference {np.abs(ours - theirs).max()}')
    # the run includes first contact and at least 50 ms of cutting
    cutting = np.flatnonzero(np.linalg.norm(history.force, axis=1) > 0)
    assert cutting.size > 500
    assert history.t_s[cutting[0]] < DURATION_S - 0.05


def test_every_topic_is_complete(multi_bag):
    bag, result = multi_bag
    counts = reader.topic_counts(bag)
    for topic in topics.PER_STEP:
        assert counts['/' + topic] == N_STEPS, topic
    assert counts['/' + topics.CLOCK] == math.ceil(N_STEPS / 10)
    assert counts['/' + topics.RUN_INFO] >= 1
    info = run_info(bag)
    assert info['node_parameters']['observer']['observer.a'] == 2000.0
    # the run prints the paper table of the bag it recorded, whole (--no-report: from the bag)
    table = paper_table(history_of(bag), scenario_of(bag), changes=parameter_changes(bag))
    assert format_table(table) in result.stdout
    assert set(table['windows']) >= {'entry'} and len(table['cases']) >= 2


def test_single_process_bag_equals_multi_process_bag(multi_bag, tmp_path):
    bag, _ = multi_bag
    single, _ = run_cli(tmp_path / 'single', '--single-process')
    a, b = history_of(bag), history_of(single)
    for field in ('stamp_ns', 'state', 'gamma_m', 'force', 'est_q', 'est_qd', 'est_force'):
        assert np.array_equal(getattr(a, field), getattr(b, field)), field


def test_controller_waiting_for_the_estimate_runs_the_same_graph(multi_bag, two_runs_at_once):
    """wait_for_estimate puts the observer on the critical path; the result stays the same."""
    bag, _ = multi_bag
    waiting = two_runs_at_once[1]
    info = run_info(waiting)
    assert info['node_parameters']['axis_controller']['wait_for_estimate'] is True
    a, b = history_of(bag), history_of(waiting)
    n = len(b)
    assert n == int(round(0.3 / 1e-4)) + 1
    for field in ('stamp_ns', 'state', 'gamma_m', 'force', 'est_q', 'est_qd', 'est_force'):
        assert np.array_equal(getattr(a, field)[:n], getattr(b, field)), field


def test_lossless_with_a_cpu_hog_beside_the_graph(tmp_path):
    hog = subprocess.Popen([sys.executable, '-c', 'while True: pass'])
    try:
        bag, _ = run_cli(tmp_path / 'hog', duration_s=SHORT_S)
    finally:
        hog.kill()
        hog.wait()
    counts = reader.topic_counts(bag)
    for topic in topics.PER_STEP:
        assert counts['/' + topic] == N_SHORT, topic


def test_external_subscriber_receives_every_estimate_in_order(tmp_path):
    """--wait-subscribers 1 holds step 0 until a cell controller has matched."""
    domain = str(leased_domain_id())
    env = dict(_env(), ROS_DOMAIN_ID=domain)
    # the cell controller keeps the middleware defaults of a ROS install (shared memory
    # and UDP, default discovery): it must find the graph without our profile
    sub_env = dict(env, ROS_AUTOMATIC_DISCOVERY_RANGE='SUBNET')
    sub_env.pop('FASTRTPS_DEFAULT_PROFILES_FILE')
    sub = subprocess.Popen([sys.executable, cell_controller.SCRIPT, str(N_SHORT), '60'],
                           env=sub_env, stdout=subprocess.PIPE, text=True, start_new_session=True)
    try:
        run_cli(tmp_path / 'ext', '--domain-id', domain, '--wait-subscribers', '1',
                duration_s=SHORT_S, environment=env)
        out, _ = sub.communicate(timeout=60)
    finally:
        if sub.poll() is None:
            os.killpg(sub.pid, signal.SIGKILL)
            sub.wait()
    got = cell_controller.report(out)
    assert got['received'] == N_SHORT
    assert got['first'] == 0 and got['last'] == (N_SHORT - 1) * 100000
    assert got['evenly'] is True


@pytest.fixture(scope='module')
def two_runs_at_once(tmp_path_factory):
    """
    Two 0.3 s runs at the same time: the paper's graph, and one whose controller waits.

    One pair of runs, two probes: no cross-talk between concurrent runs (each bag
    complete, both the same loop), and wait_for_estimate (the observer on the critical
    path) changes no sample. Each had a run of its own. Return the two bags.
    """
    tmp = tmp_path_factory.mktemp('two_runs')
    scenario = yaml.safe_load((REPO / 'config' / 'scenario_paper.yaml').read_text())
    scenario['axis_controller'] = {'ros__parameters': {'wait_for_estimate': True}}
    scenario_file = tmp / 'waiting.yaml'
    scenario_file.write_text(yaml.safe_dump(scenario))
    from concurrent.futures import ThreadPoolExecutor
    with ThreadPoolExecutor(2) as pool:
        runs = list(pool.map(lambda args: record(tmp / args[0], 0.3, *args[1:]),
                             [('one',), ('waiting', str(scenario_file))]))
    return [bag for bag, _ in runs]


def test_two_runs_at_once_do_not_cross_talk(two_runs_at_once):
    n = int(round(0.3 / 1e-4)) + 1
    for bag in two_runs_at_once:
        counts = reader.topic_counts(bag)
        for topic in topics.PER_STEP:
            assert counts['/' + topic] == n, (bag, topic)
    a, b = (history_of(bag) for bag in two_runs_at_once)
    assert np.array_equal(a.state, b.state)
