"""
``flexjoint sweep`` on a bag recorded by the real graph: rows equal replay, files agree.

The bag is made once for the module by ``flexjoint run --duration 0.7
--no-report`` through the node graph: first contact at 0.53 s, so every
window (entry, steady_cut, whole_cut) holds samples.
"""

import csv
import json
import os
from pathlib import Path
import shutil
import subprocess
import sys

import numpy as np
import pytest

from flexjoint_ros.tools.replay import replay, ReplayError
from flexjoint_ros.tools.sweep import grid_points, parse_grid, sweep

REPO = Path(__file__).resolve().parents[2]
RTOL = 1e-12


@pytest.fixture(scope='module')
def recorded_bag(tmp_path_factory):
    """Record 0.7 s of the paper scenario through the graph (the real runner)."""
    from run_helpers import record
    bag, _ = record(tmp_path_factory.mktemp('sweep_bag') / 'paper_0p7', 0.7)
    return bag


def cli(*args, timeout=180):
    return subprocess.run([sys.executable, '-m', 'flexjoint_ros.tools.cli', *map(str, args)],
                          capture_output=True, text=True, timeout=timeout,
                          env=dict(os.environ, MPLBACKEND='Agg'))


def _assert_rows_equal_replay(bag, result, case=None):
    for point, row in zip(result['points'], result['rows']):
        reference = replay(bag, point, case)['windows']
        assert list(row) == list(reference)
        for window, metrics in reference.items():
            assert list(row[window]) == list(metrics)
            for key, value in metrics.items():
                assert np.allclose(row[window][key], value, rtol=RTOL, atol=0.0), \
                    (point, window, key, row[window][key], value)


def test_each_row_equals_replay_with_that_tuning(recorded_bag):
    grid = [parse_grid('a=500:5000:3'), parse_grid('G=1,2')]
    result = sweep(recorded_bag, grid, write=False)
    assert result['groups'] == 1                      # one vectorised pass
    assert [p['observer.a'] for p in result['points']][::2] == pytest.approx(
        [500.0, 1581.1388, 5000.0])
    _assert_rows_equal_replay(recorded_bag, result)


def test_a_kalman_grid_over_its_own_parameters_equals_replay(recorded_bag):
    grid = [parse_grid('method=hgo,kalman'), parse_grid('kalman_force_rate_psd_n2_s3=1e4,1e6')]
    result = sweep(recorded_bag, grid, case='quantized_fd_speed', write=False)
    # hgo (one vectorised pass; kalman_* do not enter it) and kalman (one pass per tuning)
    assert result['groups'] == 3
    _assert_rows_equal_replay(recorded_bag, result, 'quantized_fd_speed')
    force = [row['whole_cut']['force_err_max_n'] for row in result['rows']]
    assert force[0] == force[1] and force[2] != force[3]


def test_a_grid_no_swept_method_reads_is_refused(recorded_bag):
    # a gain grid over the Kalman filter alone would be rows that cannot differ
    grid = [parse_grid('method=kalman'), parse_grid('a=1000,3000')]
    with pytest.raises(ReplayError, match=r'--grid observer\.a: not read by the swept '
                                          r'method \(kalman\); add --grid method=hgo'):
        sweep(recorded_bag, grid, write=False)


def test_rows_equal_replay_for_another_case_and_both_forms(recorded_bag):
    grid = [parse_grid('form=corrected,literal'), parse_grid('a=1000,3000')]
    result = sweep(recorded_bag, grid, case='exact', write=False)
    assert result['groups'] == 2 and result['case'] == 'exact'
    _assert_rows_equal_replay(recorded_bag, result, 'exact')


@pytest.fixture(scope='module')
def cli_sweep(recorded_bag, tmp_path_factory):
    out = tmp_path_factory.mktemp('sweep') / 'out'
    result = cli('sweep', recorded_bag, '--grid', 'a=800:3200:3', '--grid', 'G=1,2',
                 '--out', out)
    assert result.returncode == 0, result.stderr
    return out, result.stdout


def test_cli_csv_json_and_summary_agree(cli_sweep):
    out, stdout = cli_sweep
    with open(out / 'sweep.csv', newline='') as stream:
        table = list(csv.reader(stream))
    header, rows = table[0], table[1:]
    assert header[:2] == ['observer.a', 'observer.G']
    windows = ('entry', 'steady_cut', 'whole_cut', 'before_contact')
    assert {c.split('.')[0] for c in header[2:]} == set(windows)
    for window in windows:
        for metric in ('q_err_max_rad', 'q_err_rms_rad', 'qd_err_max_rad_s',
                       'qd_err_rms_rad_s'):
            assert f'{window}.{metric}.1' in header and f'{window}.{metric}.2' in header
        assert f'{window}.force_err_max_n' in header and f'{window}.force_err_rms_n' in header
    assert len(rows) == 6 and all(len(r) == len(header) for r in rows)
    assert [float(r[0]) for r in rows[::2]] == pytest.approx([800.0, 1600.0, 3200.0])
    assert [r[1] for r in rows[:2]] == ['1', '2']
    doc = json.loads((out / 'sweep.json').read_text())
    assert doc['case'] == 'quantized_exact_speed'
    assert doc['grid']['observer.G'] == [1, 2] and len(doc['grid']['observer.a']) == 3
    assert set(doc['best']) == set(header[2:])
    values = np.array([[float(v) for v in r[2:]] for r in rows])
    for c, column in enumerate(header[2:]):
        best = doc['best'][column]
        r = int(np.argmin(values[:, c]))
        assert best['value'] == values[r, c]
        assert best['tuning'] == {'observer.a': float(rows[r][0]), 'observer.G': int(rows[r][1])}
    best = doc['best']['whole_cut.force_err_rms_n']
    assert 'best whole_cut.force_err_rms_n' in stdout
    assert f"{best['value']:.4g}" in stdout


def test_cli_writes_a_png(cli_sweep):
    out, _ = cli_sweep
    data = (out / 'sweep.png').read_bytes()
    assert data[:8] == b'\x89PNG\r\n\x1a\n' and len(data) > 10_000


def test_default_output_directory_is_in_the_bag(recorded_bag, tmp_path):
    bag = tmp_path / 'bag'
    shutil.copytree(recorded_bag, bag)
    result = sweep(bag, [parse_grid('a=1000,2000')])
    assert {p.name for p in (bag / 'sweep').iterdir()} == {'sweep.csv', 'sweep.json',
                                                           'sweep.png'}
    assert result['paths']['csv'] == bag / 'sweep' / 'sweep.csv'


def test_log_spaced_grid_is_inclusive_geomspace():
    name, values = parse_grid('a=500:5000:4')
    assert name == 'observer.a'
    assert values == pytest.approx([500.0, 1077.2173, 2320.7944, 5000.0], rel=1e-7)
    assert values[0] == 500.0 and values[-1] == 5000.0
    assert all(isinstance(v, float) for v in values)
    assert parse_grid('observer.G=1,2') == ('observer.G', [1, 2])
    assert parse_grid('deflection_bound_rad=1e-5,0.05') == ('observer.deflection_bound_rad',
                                                            [1e-5, 0.05])
    assert parse_grid('form=corrected,literal') == ('observer.form', ['corrected', 'literal'])
    assert parse_grid('substeps=1,2')[1] == [1, 2]
    points = grid_points([parse_grid('a=1,2'), parse_grid('G=1,2,3')])
    assert len(points) == 6 and points[1] == {'observer.a': 1, 'observer.G': 2}


def test_model_error_grids_are_swept_one_group_at_a_time():
    grid = [parse_grid('a=1,2'), parse_grid('model_error.stiffness=-0.1,0,0.1'),
            parse_grid('model_error.link_mass=0.2,0')]
    points = grid_points(grid)
    models = [{'model_error.stiffness': -0.1, 'model_error.link_mass': 0.0},
              {'model_error.stiffness': 0, 'model_error.link_mass': 0.0},
              {'model_error.stiffness': 0.1, 'model_error.link_mass': 0.0},
              {'model_error.stiffness': 0.0, 'model_error.link_mass': 0.2}]
    assert points == [{'observer.a': a, **m} for a in (1, 2) for m in models]


def test_a_model_error_sweep_is_replay_with_that_error(recorded_bag, tmp_path):
    grid = [parse_grid('model_error.stiffness=-0.1,0,0.1'), parse_grid('a=1000,2000'),
            parse_grid('model_error.rotor_inertia=0.2')]
    result = sweep(recorded_bag, grid, out_dir=tmp_path / 'out')
    assert result['groups'] == 1                      # the 4 models in one pass
    assert len(result['points']) == 8
    _assert_rows_equal_replay(recorded_bag, result)
    header = next(csv.reader(open(tmp_path / 'out' / 'sweep.csv', newline='')))
    assert header[:3] == ['model_error.stiffness', 'observer.a', 'model_error.rotor_inertia']
    assert (tmp_path / 'out' / 'sweep.png').stat().st_size > 10_000



def test_a_sweep_on_a_model_file_is_replay_on_that_model(recorded_bag, tmp_path):
    """``sweep --model FILE``: the grid over the file's robot, as ``replay --model FILE``."""
    model = {'robot.joint_stiffness_nm_per_rad': [3.303e4, 8.01e3]}
    result = sweep(recorded_bag, [parse_grid('a=1000,2000')], write=False, model=model)
    assert result['recorded']['observer.a'] == 2000.0
    for point, row in zip(result['points'], result['rows']):
        reference = replay(recorded_bag, {**model, **point})['windows']
        plain = replay(recorded_bag, point)['windows']
        for window, metrics in reference.items():
            assert np.allclose(row[window]['force_err_max_n'], metrics['force_err_max_n'],
                               rtol=RTOL, atol=0.0)
        # the model moved the estimate: a softer K reads another force
        assert reference['steady_cut']['force_err_max_n'] != \
            plain['steady_cut']['force_err_max_n']


def test_a_method_by_model_error_sweep_names_both_in_each_row(recorded_bag, tmp_path):
    """--grid method=hgo,kalman --grid model_error.stiffness=..: 6 rows, each replay's."""
    grid = [parse_grid('method=hgo,kalman'), parse_grid('model_error.stiffness=-0.1,0,0.1')]
    result = sweep(recorded_bag, grid, out_dir=tmp_path / 'out')
    _assert_rows_equal_replay(recorded_bag, result)
    rows = list(csv.reader(open(tmp_path / 'out' / 'sweep.csv', newline='')))
    assert rows[0][:2] == ['observer.method', 'model_error.stiffness']
    assert [tuple(r[:2]) for r in rows[1:]] == [(m, e) for m in ('hgo', 'kalman')
                                               for e in ('-0.1', '0', '0.1')]
    # the methods differ (the Kalman filter was run, not the hgo twice)
    by_point = {tuple(r[:2]): r[2:] for r in rows[1:]}
    assert by_point[('hgo', '0')] != by_point[('kalman', '0')]

@pytest.mark.parametrize('spec, words', [
    ('a', 'expected NAME='),
    ('a=', 'expected NAME='),
    ('=1,2', 'expected NAME='),
    ('bogus=1,2', "unknown observer parameter 'bogus'"),
    ('robot.bogus=1', "unknown observer parameter 'robot.bogus'"),
    ('a=500:5000', 'three fields'),
    ('a=0:5000:4', 'START, STOP > 0'),
    ('a=-5:5000:4', 'START, STOP > 0'),
    ('a=500:5000:1', 'COUNT must be >= 2'),
    ('a=500:5000:2.5', 'COUNT must be an integer'),
    ('a=500:x:4', 'START and STOP must be numbers'),
    ('a=500:500:3', 'START equals STOP'),
    ('a=1,1', 'repeated value'),
    ('a=[1,', 'not a comma-separated YAML list'),
    ('a=1,,2', 'not a comma-separated YAML list'),
    ('a=1,~', 'empty value'),
    ('model_error.stifness=0.1', "unknown model error group 'stifness' (known: stiffness,"),
])
def test_bad_grid_specs_are_one_line_errors(spec, words):
    with pytest.raises(ReplayError) as info:
        parse_grid(spec)
    message = str(info.value)
    assert words in message and '\n' not in message
    assert isinstance(info.value, ValueError)


def test_a_grid_point_that_does_not_validate_is_named(recorded_bag):
    with pytest.raises(ReplayError) as info:
        sweep(recorded_bag, [parse_grid('a=1000,2000'), parse_grid('G=1,0.5')], write=False)
    message = str(info.value)
    assert message.startswith('grid point a=1000, G=0.5: bad tuning: G must be >= 1')
    assert '\n' not in message
    with pytest.raises(ReplayError, match='names observer.a more than once'):
        sweep(recorded_bag, [parse_grid('a=1,2'), parse_grid('observer.a=3,4')], write=False)
    with pytest.raises(ReplayError, match='--case must be one of'):
        sweep(recorded_bag, [parse_grid('a=1000,2000')], case='nope', write=False)


def test_cli_bad_input_exits_2_with_one_line(recorded_bag, tmp_path):
    for args in (['--grid', 'bogus=1,2'], ['--grid', 'G=0.5,1'], ['--grid', 'a=1:2'],
                 ['--grid', 'model_error.stifness=0.1'], ['--grid', 'model_error.stiffness=1,0']):
        result = cli('sweep', recorded_bag, *args, '--out', tmp_path / 'x')
        assert result.returncode == 2, result.stderr
        lines = result.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith('flexjoint sweep: '), result.stderr
    assert not (tmp_path / 'x').exists()


def test_the_model_error_figure_labels_read_apart():
    # a=500:8000:3 gives 2000.0000000000002; steady-cut errors that differ in the fourth
    # digit got y ticks all reading '183'
    from flexjoint_ros.tools.model_error_plot import distinct_labels, sweep_records
    assert distinct_labels([182.85, 182.9, 182.95]) == ['182.85', '182.9', '182.95']
    assert distinct_labels([1e-5, 2e-5, 5e-5]) == ['1e-05', '2e-05', '5e-05']
    result = {'grid': ['observer.a', 'model_error.stiffness'], 'case': 'exact',
              'points': [{'observer.a': 2000.0000000000002, 'model_error.stiffness': 0.1}],
              'rows': [{'steady_cut': {}}]}
    assert sweep_records(result, 'steady_cut')[0]['line'] == 'case exact, a=2000'


@pytest.mark.parametrize('low, high', [(0.921, 1.004), (3.36, 3.40), (2e-5, 9e-3)])
def test_log_axes_always_show_two_labelled_ticks(low, high):
    # a kalman force RMS from 0.92 to 1.0 N (under a decade) was labelled '1' alone
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    from flexjoint_ros.tools.model_error_plot import log_ticks
    fig, ax = plt.subplots()
    ax.plot([-10.0, 10.0], [low, high])
    ax.set_yscale('log')
    log_ticks(ax.yaxis)
    fig.canvas.draw()
    bottom, top = ax.get_ylim()
    labelled = [(t.get_position()[1], t.get_text()) for t in ax.get_yticklabels()
                if t.get_text() and bottom <= t.get_position()[1] <= top]
    plt.close(fig)
    assert len(labelled) >= 2, labelled
    assert len({text for _, text in labelled}) == len(labelled)   # they read apart
