"""The paper table: its stable JSON, its windows, and the figures the paper states."""

import json

from cli_helpers import cli_in_process
import numpy as np
import pytest

from flexjoint_ros.core.simulation import simulate
from flexjoint_ros.param_files import load_scenario
from flexjoint_ros.tools.analysis import CASES, paper_table

METRICS = ('q_err_max_rad', 'q_err_rms_rad', 'qd_err_max_rad_s', 'qd_err_rms_rad_s',
           'q_track_err_max_rad', 'force_err_max_n', 'force_err_rms_n',
           'tool_err_along_max_m', 'tool_err_across_max_m')


@pytest.fixture(scope='module')
def table(paper_loop):
    """Table of a 1.2 s run: ramp, first contact, entry and 0.5 s of steady cut."""
    # the session's paper loop (conftest.paper_loop), not a fourth simulation of it
    scenario, history = paper_loop(1.2)
    return paper_table(history, scenario)


def test_json_has_the_documented_keys(table):
    assert table['process_model'] == 'milling'
    assert set(table['windows']) == {'entry', 'steady_cut', 'whole_cut', 'before_contact'}
    assert set(table['cases']) == set(CASES)
    assert table['sources']['quantized_exact_speed'] == 'recorded'
    assert table['sources']['exact'] == 'observer pass'
    for case in CASES:
        for window in table['windows']:
            row = table['cases'][case][window]
            assert set(METRICS) <= set(row)
            for key in ('q_err_max_rad', 'qd_err_max_rad_s', 'q_track_err_max_rad'):
                assert len(row[key]) == 2
    json.dumps(table)


def test_windows_follow_the_engagement_geometry(table):
    """First contact when the 60 degree end of the arc reaches the corner (at full speed)."""
    t0, t1 = table['windows']['entry']
    scenario = load_scenario()
    path = scenario.path
    travel_to_contact = 0.03 - 0.010 * np.sin(np.pi / 3)
    t_contact = (path.dwell_s + path.ramp_s
                 + (travel_to_contact - 0.5 * path.speed_m_s * path.ramp_s) / path.speed_m_s)
    assert t0 == pytest.approx(t_contact, abs=2e-4)
    t_full = t_contact + 0.010 * np.sin(np.pi / 3) / path.speed_m_s
    assert t1 == pytest.approx(t_full + 0.020, abs=2e-4)


def test_stated_figures_of_the_paper(table):
    """
    Hold what reproduces the paper (docs/results.md), so a regression fails CI.

    Steady F_y about 60 N; exact case 1e-7 rad, 1e-4 rad/s, 1 N in the steady
    cut (the entry peaks on axis 2 are derived in docs/observer_derivation.md);
    quantized case about 1e-5 rad and 1e-2 rad/s.
    """
    assert table['steady_force_n']['y'] == pytest.approx(60.0, rel=0.05)
    exact = table['cases']['exact']['steady_cut']
    assert max(exact['q_err_max_rad']) < 1e-7
    assert max(exact['qd_err_max_rad_s']) < 2e-4
    assert exact['force_err_max_n'] < 1.0
    entry = table['cases']['exact']['entry']
    assert entry['q_err_max_rad'][0] < 1e-7 and entry['q_err_max_rad'][1] < 1.5e-6
    quant = table['cases']['quantized_exact_speed']['whole_cut']
    assert 2e-6 < max(quant['q_err_max_rad']) < 3e-5
    assert 3e-3 < max(quant['qd_err_max_rad_s']) < 5e-2
    assert quant['force_err_rms_n'] < 5.0


def test_the_real_table_judges_each_row_against_the_paper_or_its_derived_bound(table):
    """Each hgo row carries the run's bounds; the figures the derivation explains meet them."""
    verdicts = table['verdicts']
    assert verdicts['exact']['steady_cut']['status'] == 'within_paper'
    # axis 2's entry peak, 10x the paper's 1e-7 rad: the bound 4 sup|w'| / a^3 holds it
    entry = verdicts['exact']['entry']
    assert entry['status'] == 'within_bound'
    assert table['cases']['exact']['entry']['q_err_max_rad'][1] <= entry['bound'][
        'q_err_max_rad'][1] < 3.0 * table['cases']['exact']['entry']['q_err_max_rad'][1]
    for case in CASES:
        for window, verdict in verdicts[case].items():
            assert verdict['status'] in ('within_paper', 'within_bound'), (case, window)
            assert verdict['bound'] is not None
    for verdict in table['tracking_verdicts'].values():
        assert verdict['status'] == 'within_bound' and verdict['bound']
    assert table['diverged'] == []


def test_cli_prints_the_json(capfd):
    result = cli_in_process(capfd, 'paper-table', '--json', '--duration', '0.7')
    assert result.returncode == 0, result.stderr[-2000:]
    table = json.loads(result.stdout)
    assert table['scenario'] == 'paper_milling'
    assert 'steady_force_n' in table
    # no bag, no run_info: the in-process rows say their tuning is the scenario's
    assert {t['set_by'] for t in table['tunings'].values()} == {'scenario'}
    assert table['tunings']['exact']['observer.a'] == 2000.0


def test_a_kalman_row_names_its_own_parameters_not_the_unused_gain():
    from dataclasses import replace

    from flexjoint_ros.tools.analysis import case_tunings, tuning_label
    scenario = load_scenario(overrides={'duration_s': 0.002})
    kalman = replace(scenario, observer=replace(scenario.observer, method='kalman',
                                                kalman_force_psd_n2_s=4.0)).validate()
    tunings = case_tunings(simulate(kalman), kalman, set_by='scenario')
    for tuning in tunings.values():
        assert 'observer.a' not in tuning and 'observer.G' not in tuning
        assert tuning['observer.kalman_force_psd_n2_s'] == 4.0
        assert tuning_label(tuning) == 'kalman S_F=4 S_R=100000'   # the scenario's own: no '()'
    hgo = case_tunings(simulate(scenario), scenario)['exact']
    assert tuning_label(hgo) == 'a=2000 G=1' and hgo['set_by'] == 'run_info'
    assert tuning_label({**hgo, 'set_by': 'replay'}) == 'a=2000 G=1 (replay)'


def test_cli_names_a_missing_scenario_file(tmp_path, capfd):
    result = cli_in_process(capfd, 'paper-table', tmp_path / 'nope.yaml')
    assert result.returncode == 2
    assert 'nope.yaml' in result.stderr
    assert 'Traceback' not in result.stderr


def _row(q, qd, f, along=6.9e-4, across=4.4e-4):
    return {'q_err_max_rad': q, 'qd_err_max_rad_s': qd, 'force_err_max_n': f,
            'force_err_rms_n': f / 3, 'q_track_err_max_rad': [1e-3, 2e-3],
            'tool_err_along_max_m': along, 'tool_err_across_max_m': across,
            'tool_err_along_rms_m': along / 2, 'tool_err_across_rms_m': across / 2}


def test_an_estimate_over_the_level_before_contact_is_not_a_zero_delay(table):
    # the hgo on differenced speed reads > 10 N from the start: its 'delay' would be 0 ms
    from flexjoint_ros.tools.analysis import format_table
    line = next(x for x in format_table(table).splitlines() if x.startswith('contact detection'))
    fd = table['cases']['quantized_fd_speed']['before_contact']['force_err_max_n']
    assert fd > 10.0
    assert f'quantized_fd_speed reads > 10 N before contact (max {fd:.3g} N)' in line, line
    exact_ms = 1e3 * table['contact_delay_s']['exact']
    assert f'exact {exact_ms:.1f} ms' in line, line


def test_every_console_row_has_a_verdict_from_the_measured_value():
    from flexjoint_ros.tools.analysis import format_table
    table = {'scenario': 's', 'closed_loop_case': 'quantized_exact_speed', 'correction': 'none',
             'windows': {'steady_cut': [0.7, 8.2]},
             'sources': {c: 'observer pass' for c in CASES},
             'cases': {'exact': {'steady_cut': _row([4.9e-9, 3.1e-8], [1.5e-5, 9e-5], 0.09)},
                       'quantized_exact_speed': {
                           'steady_cut': _row([8.2e-6, 1.6e-5], [1.2e-2, 2.3e-2], 21.9)},
                       'quantized_fd_speed': {'steady_cut': _row([1e-2, 1e-2], [15, 27], 1e4)}}}
    lines = format_table(table).splitlines()
    assert lines[[i for i, line in enumerate(lines) if 'verdict' in line][0]].rstrip() \
        .endswith('verdict')
    row = {case: next(line for line in lines if line.startswith(case + ' ')) for case in CASES}
    # no derived bound in a hand-built table: each figure against the paper alone
    assert row['exact'].endswith('none                      within the paper')
    assert row['quantized_exact_speed'].endswith('worse than the paper (x 4.4)')
    # 1e4 N with no bound that predicts it: a divergence
    assert row['quantized_fd_speed'].endswith('diverged (F err 1e+04 N > 1000 N)')
    tracking = next(line for line in lines if line.startswith('  steady_cut'))
    assert tracking.endswith('worse than the paper (x 4.4e+02)'), tracking
    corrected = format_table(dict(table, correction='estimated', cases={
        c: {'steady_cut': _row([1e-9] * 2, [1e-5] * 2, 0.1, 1.8e-6, 7e-7)} for c in CASES}))
    assert corrected.splitlines()[-1].endswith('within the paper')


def test_the_console_columns_stay_aligned_with_the_longest_window_name():
    from flexjoint_ros.tools.analysis import format_table
    row = _row([1e-5, 1e-5], [1e-2, 1e-2], 1.0)
    table = {'scenario': 's', 'closed_loop_case': 'quantized_exact_speed', 'correction': 'none',
             'windows': {'entry': [0.5, 0.6], 'before_contact': [0.05, 0.5]},
             'sources': {c: 'observer pass' for c in CASES},
             'tunings': {c: {'observer.method': 'kalman', 'observer.kalman_force_psd_n2_s': 1.0,
                             'observer.kalman_force_rate_psd_n2_s3': 1e5, 'retunes': 0,
                             'set_by': 'run_info'} for c in CASES},
             'cases': {c: {'entry': row, 'before_contact': row} for c in CASES}}
    lines = format_table(table).splitlines()
    rows = [line for line in lines if line.startswith(tuple(CASES))]
    # the label is longer than the column's 19 characters: the column widens with it
    assert len(rows) == 6 and len({line.index(' kalman ') for line in rows}) == 1, rows
    assert len({line.index(' 1.00e-05 ') for line in rows}) == 1, rows
    tracking = [line for line in lines if line.startswith('  ') and ' joint ' in line]
    assert len({line.index(' joint ') for line in tracking}) == 1, tracking


def test_a_table_without_a_cut_prints_no_empty_sections():
    from flexjoint_ros.tools.analysis import format_table
    table = {'scenario': 's', 'closed_loop_case': 'quantized_exact_speed', 'correction': 'none',
             'windows': {}, 'sources': {c: 'observer pass' for c in CASES},
             'cases': {c: {} for c in CASES}, 'contact_delay_s': {}}
    lines = format_table(table).splitlines()
    assert lines[-1] == 'no cut: no window to measure'
    assert not any('verdict' in line or line.startswith('tracking') for line in lines), lines
