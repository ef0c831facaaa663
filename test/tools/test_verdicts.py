"""Verdicts that can fail: bounds, divergence, NaN, and the one line each command ends with."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from run_helpers import env, REPO, SINGLE_PROCESS

from flexjoint_ros.core.observer import NonFiniteEstimateError
from flexjoint_ros.core.simulation import simulate
from flexjoint_ros.param_files import load_scenario
from flexjoint_ros.tools.analysis import (
    format_table,
    judge,
    OBSERVER_FIGURES,
    observer_verdict,
    origin_line,
    paper_table,
    tracking_verdict,
)

# The printed form of eq. 26 is unstable for every gain (docs/observer_derivation.md: its
# error polynomial has a positive real root); with its force saturation lifted nothing
# bounds it, and its estimate overflows within a few tens of steps. A destabilised
# estimator by construction: no fix of the loop makes it converge.
OVERFLOWING = ('-p', 'form:=literal', '-p', 'a:=2e4', '-p', 'force_bound_n:=1e300')
# the printed form with its saturation: bounded, its force pinned far off (about 5e4 N)
PINNED_OFF = ('-p', 'form:=literal')


def _row(q=(1e-7, 1e-7), qd=(1e-4, 1e-4), f=1.0, along=1e-4, across=1e-6):
    return {'q_err_max_rad': list(q), 'qd_err_max_rad_s': list(qd), 'force_err_max_n': f,
            'tool_err_along_max_m': along, 'tool_err_across_max_m': across}


def test_nan_is_never_a_pass():
    nan = float('nan')
    for row in (_row(q=(nan, 1e-7)), _row(qd=(1e-4, nan)), _row(f=nan)):
        verdict = observer_verdict('exact', row)
        assert verdict['status'] == 'diverged' and 'not finite' in verdict['verdict']
        # even with a bound that would cover any finite figure
        covering = {'q_err_max_rad': [1.0, 1.0], 'qd_err_max_rad_s': [1.0, 1.0],
                    'force_err_max_n': 1e9}
        assert observer_verdict('exact', row, bound=covering)['status'] == 'diverged'
    assert tracking_verdict(_row(along=nan))['status'] == 'diverged'
    assert observer_verdict('exact', _row())['status'] == 'within_paper'


def test_each_verdict_is_the_figure_against_its_bound():
    assert judge(_row(f=2.9), OBSERVER_FIGURES, {'q_err_rad': 1e-7, 'qd_err_rad_s': 1e-4,
                                                 'force_err_n': 1.0})['status'] == 'within_paper'
    paper = {'q_err_rad': 1e-7, 'qd_err_rad_s': 1e-4, 'force_err_n': 1.0}
    assert judge(_row(f=31.0), OBSERVER_FIGURES, paper)['verdict'] == \
        'worse than the paper (x 31)'
    bound = {'q_err_max_rad': [2e-7] * 2, 'qd_err_max_rad_s': [2e-4] * 2,
             'force_err_max_n': 40.0}
    assert judge(_row(f=31.0), OBSERVER_FIGURES, paper, bound)['verdict'] == \
        'within the derived bound'
    assert judge(_row(f=80.0), OBSERVER_FIGURES, paper, bound)['verdict'] == \
        'worse than the paper (x 80) and the derived bound (x 2)'
    # over 1 kN is a divergence, unless the run's bound predicts it (a bounded observer
    # fed a differenced quantized speed)
    assert observer_verdict('exact', _row(f=2e3))['verdict'] == 'diverged (F err 2e+03 N > 1000 N)'
    assert observer_verdict('exact', _row(f=2e3), bound=dict(bound, force_err_max_n=3e3))[
        'status'] == 'within_bound'
    # the tool off the path by over 1 mm: diverged, whatever the bound
    assert tracking_verdict(_row(along=1.5e-3), bound={'tool_err_along_max_m': 1.0,
                                                       'tool_err_across_max_m': 1.0})[
        'verdict'] == 'diverged (tool along 0.0015 m > 0.001 m)'


def test_a_tuning_rk4_cannot_integrate_is_refused_at_start(cli):
    """The issue's NaN rows: a = 5e4 is past the limit of RK4 at 0.1 ms (2.785e4)."""
    result = cli('paper-table', '--duration', '0.8', '-p', 'a:=5e4', timeout=60)
    assert result.returncode == 2, result.stdout[-2000:]
    assert result.stdout == ''
    line, = result.stderr.strip().splitlines()
    assert line.startswith('flexjoint paper-table: observer: a = 50000 rad/s with G = 1')
    assert 'a <= 27852.9, or raise substeps' in line


def test_a_diverging_loop_is_judged_diverged_and_the_command_exits_1(cli):
    """The printed observer's pinned-off force through the correction drives the tool away."""
    result = cli('paper-table', '--duration', '0.56', '--correction', 'estimated',
                 *PINNED_OFF, timeout=120)
    assert result.returncode == 1, result.stderr[-2000:]
    last = result.stderr.strip().splitlines()[-1]
    assert last.startswith('flexjoint paper-table: diverged: case quantized_exact_speed '
                           '[recorded], window '), last
    assert 'reproduced' not in result.stdout and 'within the paper' not in result.stdout
    tracking = [line for line in result.stdout.splitlines() if line.startswith('  ')]
    assert tracking and all('diverged (tool along' in line for line in tracking), tracking


def _in_process_divergence_step(correction: str) -> int:
    scenario = load_scenario(overrides={'duration_s': 0.05})
    scenario = replace(scenario, observer=replace(
        scenario.observer, form='literal', a=2e4, force_bound_n=1e300),
        correction=replace(scenario.correction, mode=correction)).validate()
    with pytest.raises(NonFiniteEstimateError) as error:
        simulate(scenario)
    return error.value.step


def test_a_non_finite_estimate_ends_paper_table_naming_estimator_and_step(cli):
    step = _in_process_divergence_step('estimated')
    assert 10 < step < 500
    result = cli('paper-table', '--duration', '0.05', '--correction', 'estimated',
                 *OVERFLOWING, timeout=60)
    assert result.returncode == 1, result.stderr[-2000:]
    assert result.stderr.strip().splitlines()[-1] == (
        f'flexjoint paper-table: the hgo estimate is not finite at step {step} '
        f'(t = {step * 1e-4:.4f} s): the estimator diverged')
    assert 'Traceback' not in result.stderr and 'NaN' not in result.stderr


def test_replay_of_a_non_finite_tuning_ends_in_one_line(short_recorded_run, cli):
    bag, _ = short_recorded_run
    result = cli('replay', bag, *OVERFLOWING, timeout=60)
    assert result.returncode == 1, result.stderr[-2000:]
    assert result.stdout == ''
    line, = result.stderr.strip().splitlines()
    assert line.startswith('flexjoint replay: the hgo estimate is not finite at step ')
    assert line.endswith('the estimator diverged; no figure printed, no bag written')


@pytest.mark.graph
def test_run_ends_on_a_non_finite_estimate_naming_the_observer_and_step(tmp_path):
    """The graph's observer says it on run_state: the run's one line is not a reply timeout."""
    import subprocess
    import sys
    step = _in_process_divergence_step('estimated')
    cmd = [sys.executable, '-m', 'flexjoint_ros.tools.cli', 'run', '--bag',
           str(tmp_path / 'bag'), '--duration', '0.05', '--no-report', '--timeout', '120',
           '--correction', 'estimated', *OVERFLOWING, *SINGLE_PROCESS]
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=200, env=env(),
                            cwd=REPO)
    assert result.returncode == 1, result.stderr[-3000:]
    failure = result.stderr.strip().splitlines()[-1]
    assert failure.startswith('flexjoint run: node '), result.stderr[-3000:]
    assert f'(observer: the hgo estimate is not finite at step {step} ' in failure, failure
    # the plant may warn of the missing reply and resend meanwhile: not the failure line
    assert 'no reply' not in failure


def test_a_weld_row_is_judged_by_its_own_bounds_and_can_say_worse():
    scenario = load_scenario(Path(REPO) / 'config' / 'scenario_fsw.yaml', {'duration_s': 0.3})
    history = simulate(scenario)
    table = paper_table(history, scenario, set_by='scenario')
    loop = scenario.encoder_case
    plunge = table['verdicts'][loop]['plunge']
    assert plunge['paper'] is None and plunge['bound'] is not None
    assert plunge['verdict'] == 'within the derived bound'
    assert table['tracking_verdicts']['plunge']['verdict'] == 'within the derived bound'
    # the same run with a biased force estimate and the link 0.2 mm off along the seam:
    # the weld's bounds (quantum, compliance) do not cover them
    biased = replace(history, est_force=history.est_force + np.array([0.0, 200.0]))
    worse = paper_table(biased, scenario, set_by='scenario')['verdicts'][loop]['plunge']
    assert worse['verdict'].startswith('worse than the derived bound (x '), worse
    off = history.state.copy()
    off[:, 0] += 2e-4 / 0.5          # about 0.2 mm at the tool
    moved = paper_table(replace(history, state=off), scenario, set_by='scenario')
    assert moved['tracking_verdicts']['plunge']['verdict'].startswith(
        'worse than the derived bound (x '), moved['tracking_verdicts']
    assert 'no paper figure' not in format_table(moved)


def test_replay_and_report_say_where_each_figure_comes_from(short_recorded_run, tmp_path, cli):
    from flexjoint_ros.tools.bagdata import history_of, scenario_of
    from flexjoint_ros.tools.replay import (
        origin_line as replay_origins,
        replay,
        write_replay_bag,
    )
    from flexjoint_ros.tools.report import replay_document
    bag, _ = short_recorded_run
    text = cli('replay', bag, '-p', 'a:=1500', timeout=60).stdout
    assert "  origins: the truth, the torques and the tool path are the recorded loop's; " \
        "the estimates and their errors are the replayed estimator's, over the recorded " \
        'measurements' in text.splitlines(), text
    corrected = replay_origins('quantized_exact_speed', 'quantized_exact_speed', 'estimated')
    assert 'correction estimated) and is not re-run' in corrected
    out = tmp_path / 'replayed'
    write_replay_bag(bag, out, replay(bag, {'observer.a': 1500}))
    table = paper_table(history_of(out), scenario_of(out), replayed=replay_document(out))
    assert table['sources']['quantized_exact_speed'] == 'replay'
    assert origin_line(table).startswith(
        "origins: the tracking and the true force are the recorded loop's; the "
        "quantized_exact_speed rows are the replayed estimator's (replay --out)")
    plain = paper_table(history_of(bag), scenario_of(bag))
    assert origin_line(plain) == ("origins: the tracking and the quantized_exact_speed rows "
                                  "are the recorded loop's; exact, quantized_fd_speed: "
                                  'observer passes over the recorded truth')
