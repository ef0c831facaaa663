"""Report, replay and bad bags on a bag recorded by the real graph."""

import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

from flexjoint_ros.bag import reader
from flexjoint_ros.bag._mcap import IndexedMcap
from flexjoint_ros.tools.bagdata import history_of
from flexjoint_ros.tools.plots import FIGURES
from flexjoint_ros.tools.replay import parse_assignments, replay, ReplayError


def cli(*args, timeout=120):
    return subprocess.run([sys.executable, '-m', 'flexjoint_ros.tools.cli', *map(str, args)],
                          capture_output=True, text=True, timeout=timeout,
                          env=dict(os.environ, MPLBACKEND='Agg'))


@pytest.fixture(scope='module')
def cli_report(recorded_bag, tmp_path_factory):
    """
    Run ``flexjoint report BAG --out DIR --json`` once; return (DIR, its JSON, its stderr).

    A report of the 0.7 s bag is three observer passes and every figure: the two tests
    that read its files and its progress lines share one.
    """
    out = tmp_path_factory.mktemp('cli_report') / 'report'
    result = cli('report', recorded_bag, '--out', out, '--json')
    assert result.returncode == 0, result.stderr[-3000:]
    return out, json.loads(result.stdout), result.stderr


def test_report_writes_every_listed_figure(cli_report):
    out, result, _ = cli_report
    for name in FIGURES:
        path = out / name
        assert path.stat().st_size > 10_000, name
        assert path.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    summary = (out / 'summary.md').read_text()
    assert 'paper' in summary and '| exact |' in summary
    assert set(result['table']['cases']) == {'exact', 'quantized_exact_speed',
                                             'quantized_fd_speed'}
    # the visualizer ran: its recorded markers are drawn too, and listed
    markers = out / 'markers.png'
    assert str(markers) in result['figures'] and markers.stat().st_size > 10_000
    assert '(markers.png)' in summary


def test_replay_with_the_recorded_tuning_reproduces_the_recorded_estimates(recorded_bag):
    result = replay(recorded_bag, {})
    q_hat, qd_hat, f_hat = result['_estimates'][1:4]
    history = history_of(recorded_bag)    # the recorded estimates (replay skips them)
    assert np.array_equal(q_hat, history.est_q)
    assert np.array_equal(qd_hat, history.est_qd)
    assert np.array_equal(f_hat, history.est_force)
    assert result['tuning']['observer.a'] == 2000.0


def test_replay_with_another_gain_changes_the_estimates(recorded_bag):
    slow = replay(recorded_bag, parse_assignments(['a:=800']))
    assert slow['tuning']['observer.a'] == 800
    fast = replay(recorded_bag, {})
    assert slow['windows']['entry']['q_err_max_rad'][1] > \
        fast['windows']['entry']['q_err_max_rad'][1]


def test_replay_cli_json_and_out_bag(recorded_bag, tmp_path):
    out = tmp_path / 'replayed'
    result = cli('replay', recorded_bag, '-p', 'a:=1500', '--case', 'exact', '--json',
                 '--out', out)
    assert result.returncode == 0, result.stderr
    doc = json.loads(result.stdout)
    assert doc['case'] == 'exact' and doc['tuning']['observer.a'] == 1500
    assert set(doc['windows']) == {'entry', 'steady_cut', 'whole_cut', 'before_contact'}
    counts = reader.topic_counts(out)
    n = len(history_of(recorded_bag))
    for topic in ('/observer/joint_states', '/estimated_wrench', '/recorded/estimated_wrench',
                  '/recorded/observer/joint_states', '/plant/joint_states'):
        assert counts[topic] == n, topic
    new = reader.read_wrenches(out, '/estimated_wrench')
    replayed = replay(recorded_bag, {'observer.a': 1500}, 'exact')['_estimates'][3]
    assert np.array_equal(new['force'][:, :2], replayed)


@pytest.mark.parametrize('args, words', [
    (['-p', 'bogus:=1'], 'bogus'),
    (['-p', 'a:=fast'], 'a must be a number'),
    (['-p', 'G:=0.5'], 'G'),
    (['--case', 'nonsense'], 'nonsense'),
    (['--model-error', 'stifness=0.1'], "unknown model error group 'stifness' (known: stiffness,"),
    (['--model-error', 'stiffness=-1.5'], 'model error stiffness must be a relative error in'),
    (['--model-error', 'stiffness=ten'], 'expected GROUP=RELATIVE_ERROR'),
    (['--model-error', 'stiffness'], 'expected GROUP=RELATIVE_ERROR'),
    (['--model-error', 'stiffness=0.1', '--model-error', 'stiffness=0.2'], 'more than once'),
    (['-p', 'model_error.masses:=0.1'], "unknown model error group 'masses'"),
])
def test_replay_errors_are_one_line(recorded_bag, args, words):
    result = cli('replay', recorded_bag, *args)
    assert result.returncode == 2
    assert words in result.stderr
    assert 'Traceback' not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


def test_a_replay_with_a_model_error_names_it_in_its_bag_and_report(recorded_bag, tmp_path):
    from flexjoint_ros.tools.analysis import format_table, paper_table
    from flexjoint_ros.tools.bagdata import scenario_of
    from flexjoint_ros.tools.replay import parse_model_errors, write_replay_bag
    from flexjoint_ros.tools.report import replay_document, summary_markdown
    changes = parse_model_errors(['stiffness=-0.1', 'link_mass=0'])
    assert changes == {'model_error.stiffness': -0.1, 'model_error.link_mass': 0.0}
    result = replay(recorded_bag, changes)
    assert result['model_error'] == {'stiffness': -0.1, 'link_mass': 0.0}
    assert result['tuning'] == replay(recorded_bag, {})['tuning']     # the recorded gains
    # the observer assumed K / 0.9 .. 0.9 K: its q estimate moved by about e / (1 + e) of
    # the deflection (1e-4 rad in the cut), far above the nominal 1e-5 rad of quantization
    assert max(result['windows']['steady_cut']['q_err_max_rad']) > 5e-5
    out = tmp_path / 'mis_modelled'
    write_replay_bag(recorded_bag, out, result)
    replayed = replay_document(out)
    assert replayed['model_error'] == {'stiffness': -0.1, 'link_mass': 0.0}
    table = paper_table(history_of(out), scenario_of(out), replayed=replayed)
    recorded = scenario_of(out).encoder_case
    label = 'a=2000 G=1 model stiffness -10% (replay)'
    assert [line for line in format_table(table).splitlines() if label in line]
    assert all(label in line for line in summary_markdown(table, out).splitlines()
               if line.startswith(f'| {recorded} |'))
    assert 'model' not in ''.join(line for line in format_table(table).splitlines()
                                  if '[observer pass]' in line)
    text = cli('replay', recorded_bag, '--model-error', 'stiffness=-0.1').stdout
    assert 'model stiffness -10%' in text.splitlines()[0]
    assert 'nominal model' in cli('replay', recorded_bag).stdout.splitlines()[0]


def test_parse_assignments_rejects_malformed():
    with pytest.raises(ReplayError, match='NAME:=VALUE'):
        parse_assignments(['a=5'])


def _broken_copies(recorded_bag, tmp_path):
    cases = {}
    no_meta = tmp_path / 'no_metadata'
    shutil.copytree(recorded_bag, no_meta)
    (no_meta / 'metadata.yaml').unlink()
    cases['no_metadata'] = (no_meta, 'metadata.yaml')
    empty = tmp_path / 'empty'
    empty.mkdir()
    cases['empty'] = (empty, 'metadata.yaml')
    truncated = tmp_path / 'truncated'
    shutil.copytree(recorded_bag, truncated)
    mcap = next(truncated.glob('*.mcap'))
    data = mcap.read_bytes()
    mcap.write_bytes(data[:len(data) // 2])
    cases['no_summary'] = (truncated, 'recover')
    corrupt = tmp_path / 'corrupt'
    shutil.copytree(recorded_bag, corrupt)
    mcap = next(corrupt.glob('*.mcap'))
    data = bytearray(mcap.read_bytes())
    # A quarter of the first (zstd) chunk of the run's steps, which holds every per-step
    # topic: every command meets the damage (its CRC or its decompression fails). Not the
    # file's first chunk: the recorder's periodic flush may close one before step 0, with
    # the run description only (its size depends on the machine's load).
    summary = IndexedMcap(mcap).summary
    steps = next(c.id for c in summary.channels.values() if c.topic == '/plant/joint_states')
    chunk = sorted((c for c in summary.chunk_indexes if steps in c.message_index_offsets),
                   key=lambda c: c.chunk_start_offset)[0]
    assert chunk.chunk_length > 4096
    middle = chunk.chunk_start_offset + chunk.chunk_length // 2
    data[middle:middle + chunk.chunk_length // 4] = bytes(chunk.chunk_length // 4)
    mcap.write_bytes(bytes(data))
    cases['corrupt_chunk'] = (corrupt, str(corrupt.name))
    return cases


@pytest.mark.parametrize('command', ['report', 'replay'])
def test_bad_bags_get_one_line_errors(recorded_bag, tmp_path, command):
    for name, (bag, words) in _broken_copies(recorded_bag, tmp_path / command).items():
        result = cli(command, bag)
        assert result.returncode == 2, (name, result.stderr[-2000:])
        assert 'Traceback' not in result.stderr, name
        assert words in result.stderr, (name, result.stderr)


def test_a_bag_of_another_graph_is_named(tmp_path):
    from flexjoint_ros.bag.writer import BagWriter
    bag = tmp_path / 'other_graph'
    with BagWriter(bag) as writer:
        conn = writer.add_topic('/chatter', 'std_msgs/msg/String')
        writer.write_raw(conn, 1, b'\x00\x01\x00\x00\x03\x00\x00\x00hi\x00\x00')
    for command in ('report', 'replay'):
        result = cli(command, bag)
        assert result.returncode == 2, command
        assert f'{bag}: no run_info' in result.stderr and 'not a flexjoint_ros bag' in \
            result.stderr, (command, result.stderr)
        assert 'Traceback' not in result.stderr, command


def test_recover_cli_salvages_a_truncated_bag(recorded_bag, tmp_path):
    truncated = tmp_path / 'cut'
    shutil.copytree(recorded_bag, truncated)
    (truncated / 'metadata.yaml').unlink()
    mcap = next(truncated.glob('*.mcap'))
    data = mcap.read_bytes()
    mcap.write_bytes(data[:int(len(data) * 0.7)])
    result = cli('bag', 'recover', truncated, tmp_path / 'saved')
    assert result.returncode == 0, result.stderr
    counts = reader.topic_counts(tmp_path / 'saved')
    assert 0 < counts['/plant/joint_states'] < len(history_of(recorded_bag))
    from flexjoint_ros.tools.bagdata import run_info
    assert run_info(tmp_path / 'saved')['node_parameters']['observer']['observer.a'] == 2000.0


def test_the_report_of_a_replayed_bag_names_the_tuning_of_every_row(recorded_bag, tmp_path):
    from flexjoint_ros.tools.analysis import format_table, paper_table
    from flexjoint_ros.tools.bagdata import scenario_of
    from flexjoint_ros.tools.param_changes import parameter_changes
    from flexjoint_ros.tools.replay import write_replay_bag
    from flexjoint_ros.tools.report import replay_document, summary_markdown
    out = tmp_path / 'replayed'
    write_replay_bag(recorded_bag, out, replay(recorded_bag, {'observer.a': 1500}))
    assert replay_document(recorded_bag) is None
    replayed = replay_document(out)
    assert replayed['tuning']['observer.a'] == 1500
    scenario = scenario_of(out)
    table = paper_table(history_of(out), scenario, changes=parameter_changes(out),
                        replayed=replayed)
    recorded = scenario.encoder_case
    assert table['tunings'][recorded]['observer.a'] == 1500
    assert table['tunings']['exact']['observer.a'] == 2000
    text = format_table(table)
    # the closed-loop case's rows are the replay's estimates: source [replay], not [recorded]
    rows = [line for line in text.splitlines() if '[replay]' in line or '[observer pass]'
            in line]
    assert len(rows) == 12       # 3 cases x 4 windows (entry, steady, whole, before contact)
    assert '[recorded]' not in text
    for row in rows:
        assert ('a=1500 G=1 (replay)' in row) == ('[replay]' in row), row
        assert ('a=2000 G=1' in row) == ('[observer pass]' in row), row
    summary = summary_markdown(table, out)
    md_rows = [line for line in summary.splitlines() if line.startswith(f'| {recorded} |')]
    assert md_rows and all('a=1500 G=1 (replay)' in line for line in md_rows)
    assert all('a=2000 G=1 |' in line for line in summary.splitlines()
               if line.startswith('| exact |'))


def test_the_report_says_what_it_is_doing_on_stderr(recorded_bag, cli_report):
    stderr = cli_report[2]
    lines = [line for line in stderr.splitlines() if line.startswith('report: ')]
    text = '\n'.join(lines)
    assert lines[0].startswith(f'report: reading {recorded_bag}')
    assert 'recorded estimates of quantized_exact_speed' in text
    for case in ('exact', 'quantized_fd_speed'):
        assert f'observer pass of {case} over' in text
    assert 'paper table' in text and 'for the comparison' in text
    for name in FIGURES:
        assert f'report: figure {name} (' in text, name
    assert lines[-1].startswith('report: wrote ') and 'summary.md' in lines[-1]
    assert all(line.rstrip().endswith(' s)') for line in lines if 'comparison' not in line)


def test_the_figures_show_signed_errors_per_joint_every_case_and_labelled_poses(
        recorded_bag, tmp_path, kept_figures):
    from flexjoint_ros.tools import plots
    from flexjoint_ros.tools.analysis import case_estimates, CASES, PAPER, windows_of
    from flexjoint_ros.tools.bagdata import scenario_of
    history, scenario = history_of(recorded_bag), scenario_of(recorded_bag)
    estimates = {case: case_estimates(history, scenario, case) for case in CASES}
    figures = kept_figures
    tunings = {case: f'a=2000 G=1 {case[:3]}' for case in CASES}
    paths = plots.write_figures(history, scenario, estimates,
                                windows_of(scenario, history.t_s), tmp_path, tunings=tunings)
    assert all(p.is_file() for p in paths)
    levels = {'observer_q_error.png': 'q_err_rad', 'observer_qd_error.png': 'qd_err_rad_s',
              'observer_force_error.png': 'force_err_n'}
    for name, level in levels.items():
        fig = figures[name]
        axes = [ax for ax in fig.axes if ax.get_title()]
        assert len(axes) == 2 * len(CASES), name              # one axis per joint and case
        assert fig.legends and not any(ax.get_legend() for ax in axes), name   # off the data
        for ax in axes:
            assert ax.get_yscale() == 'symlog', name            # signed, not log |error|
            case = next(c for c in CASES if ax.get_title().startswith(c + ','))
            assert tunings[case] in ax.get_title()
            lows = [float(np.min(c.get_paths()[0].vertices[:, 1])) for c in ax.collections
                    if c.get_paths()]
            assert min(lows) < 0.0, (name, ax.get_title())     # the sign is drawn
            hlines = {round(line.get_ydata()[0], 12) for line in ax.get_lines()
                      if len(set(line.get_ydata())) == 1 and len(line.get_ydata()) == 2}
            if case in PAPER:
                assert PAPER[case][level] in hlines and -PAPER[case][level] in hlines
    for name in (*levels, 'process_force.png'):   # the grey shading is named
        labels = [t.get_text() for t in figures[name].legends[0].get_texts()]
        assert 'shaded: entry' in labels, (name, labels)
    force_titles = ' '.join(ax.get_title() for ax in figures['process_force.png'].axes)
    assert all(tunings[case] in force_titles for case in CASES)
    # the poses are named in the legend: labels at their tool ends overlapped
    texts = [t.get_text() for t in figures['tool_path.png'].axes[0].get_legend().get_texts()]
    assert 'arm at t = 0.00 s, start' in texts
    assert any(t.endswith('first contact') for t in texts) and any(t.endswith(', end')
                                                                   for t in texts)


def test_sweep_png_has_ticks_on_its_log_axes_and_marks_the_recorded_tuning(
        recorded_bag, tmp_path, monkeypatch):
    import matplotlib.pyplot as plt

    from flexjoint_ros.tools.sweep import parse_grid, sweep
    monkeypatch.setattr(plt, 'close', lambda fig: None)
    plt.close('all')
    before = set(plt.get_fignums())
    sweep(recorded_bag, [parse_grid('a=500:5000:4')], out_dir=tmp_path)
    fig = plt.figure(next(n for n in plt.get_fignums() if n not in before))
    for ax in fig.axes[:3]:
        ax.figure.canvas.draw()
        assert ax.get_xscale() == 'log'
        labels = [t.get_text() for t in ax.get_xticklabels() if t.get_text()]
        assert labels == ['500', '1077', '2321', '5000']
        assert len([t for t in ax.get_yticklabels() if t.get_text()]) >= 2
        marked = [line for line in ax.get_lines() if line.get_label() == 'recorded a=2000']
        assert marked and list(marked[0].get_xdata()) == [2000.0, 2000.0]


def test_run_info_is_parsed_by_the_c_loader_to_what_safe_load_reads(tmp_path, monkeypatch):
    # a replay reads run_info 4 times; the pure-Python loader took half of a short
    # replay (cProfile, bench/replay_speed.py)
    import yaml

    from flexjoint_ros.bag.writer import BagWriter
    from flexjoint_ros.tools import bagdata
    if not yaml.__with_libyaml__:
        pytest.skip('PyYAML without libyaml: the pure-Python loader is the only one')
    text = yaml.safe_dump({'scenario': 'paper', 'node_parameters': {
        'observer': {'observer.a': 1500.0, 'observer.form': 'corrected', 'robot.x': [1, 2e-3]}}})
    with BagWriter(tmp_path / 'bag', {bagdata.RUN_INFO_KEY: text}):
        pass
    expected = yaml.safe_load(text)

    def pure_python(*args, **kwargs):
        raise AssertionError('run_info parsed by the pure-Python loader')

    monkeypatch.setattr(yaml, 'safe_load', pure_python)
    assert bagdata.run_info(tmp_path / 'bag') == expected
