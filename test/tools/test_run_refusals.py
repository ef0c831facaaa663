"""
``flexjoint run`` refuses a bad parameter set before any process starts (exit 2, one line).

Values that only a node rejects must not start six processes, end with exit
status 1 and leave an empty bag directory that blocks re-running the same
command: the run builds every node in-process first (a dry run), and a node
that still refuses at start ends the run with 2 and its empty bag removed. The
refusals before any process run the command in the test's process (cli.main): what is
tested is the line and the status, and a new interpreter per case cost about 1 s.
"""

import os
from pathlib import Path
import subprocess
import sys

import pytest
from run_helpers import env, leased_domain_id, REPO

CONFIG = REPO / 'config'


def scenario_with(tmp_path: Path, old: str = None, new: str = None, extra: str = '') -> Path:
    """Return a copy of the paper scenario with one replacement and/or an extra section."""
    text = (CONFIG / 'scenario_paper.yaml').read_text(encoding='utf-8')
    if old is not None:
        assert old in text
        text = text.replace(old, new, 1)
    path = tmp_path / 'scenario.yaml'
    path.write_text(text + extra, encoding='utf-8')
    return path


def assert_refused(result, bag: Path, *words):
    """Exit 2, one stderr line holding ``words``, no node started, no bag left."""
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2, result.stderr[-3000:]
    assert len(lines) == 1, result.stderr[-3000:]
    for word in words:
        assert word in lines[0], lines[0]
    assert not bag.exists()


SHARED = '/**:\n  ros__parameters:\n'
CASES = {
    'int_for_float': (('spindle_speed_rpm: 18000.0', 'spindle_speed_rpm: 18000'), '',
                      ('process_force', 'milling.spindle_speed_rpm', 'DOUBLE')),
    'joint_names': ((None, None), SHARED + '    joint_names: [joint1]\n',
                    ('joint_names', 'must be 2 distinct names')),
    'expected_subscribers': ((None, None), SHARED + '    expected_subscribers: [nonsense]\n',
                             ('expected_subscribers', 'nonsense')),
    'name_of_no_node': ((None, None), SHARED + '    plant_substep: 2\n',
                        ("'plant_substep'", 'scenario.yaml', "'plant_substeps'")),
    'bad_timeout': ((None, None), 'plant_simulator:\n  ros__parameters:\n'
                    '    resend_after_s: -1.0\n', ('resend_after_s', 'must be >=')),
}


@pytest.mark.parametrize('case', sorted(CASES))
def test_a_value_only_a_node_rejects_is_refused_before_any_process(tmp_path, case, run):
    (old, new), extra, words = CASES[case]
    bag = tmp_path / 'bag'
    result = run(scenario_with(tmp_path, old, new, extra), '--bag', bag)
    assert_refused(result, bag, *words)


def test_an_unwritable_bag_path_is_refused_before_any_process(run):
    bag = Path('/proc/flexjoint_bag')   # not creatable, even by root
    assert_refused(run('--bag', bag), bag, str(bag), 'cannot create')


def test_single_process_runs_refuse_the_same_way(tmp_path, run):
    bag = tmp_path / 'bag'
    result = run(scenario_with(tmp_path, extra=SHARED + '    joint_names: [joint1]\n'),
                 '--bag', bag, '--single-process')
    assert_refused(result, bag, 'joint_names')


def test_tls_runs_refuse_the_same_way(run, tmp_path):
    # the dry run of a TLS part runs in a child interpreter on loopback UDP (preflight.py);
    # with a participant alive in this process, as after a first run in it: a forked child
    # hung on a lock of the middleware's threads
    import rclpy
    from rclpy.context import Context

    from flexjoint_ros.tools.certs import make_certs
    make_certs(tmp_path / 'certs', ['a=127.0.100.1'], days=1)
    bag = tmp_path / 'bag'
    context = Context()
    rclpy.init(context=context, domain_id=leased_domain_id())
    node = rclpy.create_node('a_participant_already_up', context=context)
    try:
        result = run(scenario_with(tmp_path, extra=SHARED + '    joint_names: [joint1]\n'),
                     '--bag', bag, '--certs', tmp_path / 'certs' / 'a', '--domain-id', 17,
                     '--nodes', 'plant_simulator,bag_recorder')
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    assert_refused(result, bag, 'joint_names')


# A node that refuses at start although the dry run let it through: skip the dry run.
NO_DRY_RUN = """
import sys
from flexjoint_ros.tools import runner
runner.check_run = lambda arguments_of, bag_path, domain_id=None: None
from flexjoint_ros.tools.cli import main
sys.exit(main(sys.argv[1:]))
"""


@pytest.mark.graph
def test_a_node_refusing_at_start_ends_the_run_with_2_and_removes_its_empty_bag(tmp_path):
    bag = tmp_path / 'bag'
    scenario = scenario_with(tmp_path, extra=SHARED + '    expected_subscribers: [nonsense]\n')
    cmd = [sys.executable, '-c', NO_DRY_RUN, 'run', str(scenario), '--bag', str(bag),
           '--duration', '0.02', '--no-report', '--timeout', '60']
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=120, env=env(),
                            cwd=REPO)
    assert result.returncode == 2, result.stderr[-3000:]
    assert 'refused its parameters at start' in result.stderr, result.stderr[-3000:]
    assert not bag.exists(), os.listdir(bag)
    # and the same command can be run again: nothing blocks it
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=120, env=env(),
                           cwd=REPO)
    assert 'exists' not in again.stderr and again.returncode == 2, again.stderr[-3000:]
