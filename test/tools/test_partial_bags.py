"""
Bags whose topics end at different stamps (a SIGTERM'd run, a salvaged bag) can be analysed.

The interrupted bag is made once for the module by the real runner: a run of 1 s
stopped with SIGTERM once the plant is past first contact (0.53 s), so the bag
holds a cut; the recorder closes it with each topic wherever it was. The
salvaged bag is that bag cut as a dead recorder leaves it (no summary, no
metadata.yaml, half a chunk at the end) and put through ``flexjoint bag recover``.
"""

import json
import re
import signal

from cli_helpers import cli, cli_in_process, draw_no_report_figures, interrupted_run
import numpy as np
import pytest

from flexjoint_ros.bag import reader
from flexjoint_ros.bag._mcap import IndexedMcap
from flexjoint_ros.tools.bagdata import history_of
from flexjoint_ros.tools.replay import replay

pytestmark = pytest.mark.graph       # every test reads the interrupted run's bag

PLANNED = 10001                      # steps of the 1 s run
STOP_AT_S = 0.66                     # past first contact: every window holds samples
EARLY = re.compile(r'bag ends early: using the 0\.000-(\d+\.\d{4}) s every topic holds '
                   r'\((\d+) of (\d+) steps; (\S+ ends first|every topic ends there)\)')


@pytest.fixture(scope='module')
def interrupted_bag(tmp_path_factory):
    bag = tmp_path_factory.mktemp('partial') / 'sigterm'
    code, stderr = interrupted_run(bag, signal.SIGTERM, STOP_AT_S)
    assert code != 0, stderr[-3000:]        # the exit status itself: test_cli_hygiene.py
    counts = reader.topic_counts(bag)
    assert STOP_AT_S * 1e4 < counts['/plant/joint_states'] < PLANNED, counts
    return bag


@pytest.fixture(scope='module')
def salvaged_bag(interrupted_bag, tmp_path_factory):
    work = tmp_path_factory.mktemp('salvage')
    crashed = work / 'crashed'
    crashed.mkdir()
    mcap = next(interrupted_bag.glob('*.mcap'))
    chunks = sorted(IndexedMcap(mcap).summary.chunk_indexes,
                    key=lambda c: c.chunk_start_offset)
    last = chunks[-3]                 # lose the last two and a half chunks
    data = mcap.read_bytes()
    (crashed / mcap.name).write_bytes(data[:last.chunk_start_offset + last.chunk_length // 2])
    salvaged = work / 'salvaged'
    result = cli('bag', 'recover', crashed, salvaged)
    assert result.returncode == 0, result.stderr
    return salvaged


def _early_line(stderr, bag):
    lines = [line for line in stderr.splitlines() if 'bag ends early' in line]
    assert len(lines) == 1, stderr
    assert lines[0].startswith(f'{bag}: ')
    match = EARLY.search(lines[0])
    assert match, lines[0]
    return float(match.group(1)), int(match.group(2)), int(match.group(3))


PER_STEP = ('/plant/joint_states', '/plant/motor_states', '/motor_encoder/joint_states',
            '/axis_controller/motor_torque', '/process_force/wrench')
ESTIMATES = ('/observer/joint_states', '/estimated_wrench')


@pytest.mark.parametrize('which', ['interrupted', 'salvaged'])
def test_replay_uses_the_steps_every_topic_holds(which, interrupted_bag, salvaged_bag):
    bag = {'interrupted': interrupted_bag, 'salvaged': salvaged_bag}[which]
    counts = reader.topic_counts(bag)
    result = cli('replay', bag, '--json')
    assert result.returncode == 0, result.stderr[-3000:]
    end_s, n, planned = _early_line(result.stderr, bag)
    assert planned == PLANNED
    assert n == min(counts[t] for t in PER_STEP) < PLANNED     # replay reads these five
    assert end_s == pytest.approx((n - 1) * 1e-4, abs=1e-4)
    assert set(json.loads(result.stdout)['windows']) == {'entry', 'steady_cut', 'whole_cut',
                                                         'before_contact'}


def test_the_common_range_is_aligned_replay_reproduces_the_recorded_estimates(
        interrupted_bag):
    history = history_of(interrupted_bag)          # recorded estimates, cut to the range
    counts = reader.topic_counts(interrupted_bag)
    n = min(counts[t] for t in PER_STEP + ESTIMATES)
    assert len(history.stamp_ns) == n
    np.testing.assert_array_equal(history.stamp_ns, np.arange(n) * 100_000)
    q_hat, qd_hat, f_hat = replay(interrupted_bag, {})['_estimates'][1:4]
    m = min(len(q_hat), n)
    assert np.array_equal(q_hat[:m], history.est_q[:m])
    assert np.array_equal(qd_hat[:m], history.est_qd[:m])
    assert np.array_equal(f_hat[:m], history.est_force[:m])


@pytest.mark.parametrize('which', ['interrupted', 'salvaged'])
def test_report_and_sweep_analyse_a_partial_bag(which, interrupted_bag, salvaged_bag,
                                                tmp_path, capfd, monkeypatch):
    bag = {'interrupted': interrupted_bag, 'salvaged': salvaged_bag}[which]
    if which == 'interrupted':
        report = cli('report', bag, '--out', tmp_path / 'report')
    else:
        # a shorter cut of the same run: the interrupted bag's report draws the paper's
        # figures of a cut run; this one, in this process, is about the range it reads
        draw_no_report_figures(monkeypatch)
        report = cli_in_process(capfd, 'report', bag, '--out', tmp_path / 'report')
    assert report.returncode == 0, report.stderr[-3000:]
    _early_line(report.stderr, bag)
    assert (tmp_path / 'report' / 'summary.md').is_file()
    swept = cli('sweep', bag, '--grid', 'a=1000,2000', '--out', tmp_path / 'sweep')
    assert swept.returncode == 0, swept.stderr[-3000:]
    _early_line(swept.stderr, bag)
    assert (tmp_path / 'sweep' / 'sweep.csv').is_file()


def test_a_topic_without_step_0_is_named(interrupted_bag, tmp_path):
    from flexjoint_ros.bag.writer import BagWriter
    src = reader.open_bag(interrupted_bag)
    bag = tmp_path / 'late_encoder'
    with BagWriter(bag, dict(src.custom_data)) as out:
        for name in PER_STEP:
            conn = out.add_topic(name, src.topics[name])
            raw = src.raw_messages(name)
            for i in np.argsort(raw.log_time_ns, kind='stable'):
                if name == '/motor_encoder/joint_states' and raw.log_time_ns[i] < 1_000_000:
                    continue                                # its first 10 steps lost
                out.write_raw(conn, int(raw.log_time_ns[i]), raw.message(i))
    result = cli('replay', bag)
    assert result.returncode == 2
    assert 'Traceback' not in result.stderr
    assert result.stderr.strip().splitlines() == [
        f'flexjoint replay: {bag}: motor_encoder/joint_states does not start at step 0 '
        '(first stamp 1000000 ns): nothing to analyse']


def test_the_line_names_the_topic_that_ends_first_only_if_one_does(interrupted_bag, capsys):
    from flexjoint_ros.tools.bagdata import common_steps
    steps = {'stamp_ns': np.arange(50) * 100_000}
    assert common_steps(interrupted_bag, {'a': steps, 'b': steps}) == 50
    assert capsys.readouterr().err.rstrip().endswith('(50 of 10001 steps; every topic ends there)')
    short = {'stamp_ns': steps['stamp_ns'][:40]}
    assert common_steps(interrupted_bag, {'a': steps, 'b': short}) == 40
    assert capsys.readouterr().err.rstrip().endswith('(40 of 10001 steps; b ends first)')
