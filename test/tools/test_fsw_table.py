"""paper-table of the FSW scenario: the milling JSON's format, the weld's windows."""

import json
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest

from flexjoint_ros.tools.analysis import format_table

REPO = Path(__file__).resolve().parents[2]


def test_fsw_paper_table_json_has_the_weld_windows():
    result = subprocess.run([sys.executable, '-m', 'flexjoint_ros.tools.cli', 'paper-table',
                             'config/scenario_fsw.yaml', '--json', '--duration', '2.0'],
                            capture_output=True, text=True, timeout=120, cwd=REPO)
    assert result.returncode == 0, result.stderr[-3000:]
    table = json.loads(result.stdout)
    assert set(table) >= {'scenario', 'closed_loop_case', 'correction', 'steady_force_n',
                          'windows', 'sources', 'tunings', 'cases'}
    # 2 s: plunge, dwell and the first 0.5 s of the weld; no retract yet
    assert table['windows'] == {'plunge': [0.0, 1.0], 'dwell': [1.0, 1.5], 'weld': [1.5, 2.0]}
    assert set(table['cases']) == {'exact', 'quantized_exact_speed', 'quantized_fd_speed'}
    row = table['cases']['quantized_exact_speed']['weld']
    assert {'force_err_max_n', 'force_err_rms_n', 'q_err_max_rad', 'tool_err_along_max_m',
            'tool_err_across_mean_m'} <= set(row)
    # the weld force: traverse plus the tilt's share of the axial force, along +y
    assert 55.0 < table['steady_force_n']['y'] < 68.4
    # no contact window in a weld: no contact delay, and the text does not say 'never'
    assert table['contact_delay_s'] == {}
    text = format_table(table)
    assert 'contact detection' not in text
    # the paper has milling figures only: no weld row is judged by their levels
    assert table['process_model'] == 'fsw'
    rows = [line for line in text.splitlines()
            if line.startswith(tuple(table['cases'])) or line.startswith('  ')]
    assert len(rows) == 9 + 3, rows
    for line in rows:
        assert line.endswith("no paper figure (weld): docs/results.md "
                             "'Friction stir welding: one seam (issue 12)'"), line
        assert 'reproduced' not in line and 'explained' not in line
        assert '1e-07, 1e-04' not in line and '(paper: 1e-04 along' not in line


def test_the_weld_figure_keeps_its_legends_off_the_data():
    from flexjoint_ros.core import metrics
    from flexjoint_ros.core.robot import RobotModel
    from flexjoint_ros.core.simulation import simulate
    from flexjoint_ros.param_files import load_scenario
    from flexjoint_ros.tools import plots
    from flexjoint_ros.tools.analysis import case_estimates, windows_of

    scenario = load_scenario(REPO / 'config' / 'scenario_fsw.yaml', {'duration_s': 0.05})
    history = simulate(scenario)
    estimates = {scenario.encoder_case: case_estimates(history, scenario,
                                                       scenario.encoder_case)}
    along, across = metrics.tool_errors(RobotModel(scenario.robot), history.state[:, :2],
                                        scenario.path, history.t_s)
    fig = plots._fsw_figure(history, scenario, estimates, windows_of(scenario, history.t_s),
                            along, across, 'case')
    fig.canvas.draw()
    with_legend = [ax for ax in fig.axes if ax.get_legend()]
    assert len(with_legend) == 3
    for ax in with_legend:
        legend = ax.get_legend().get_window_extent()
        assert legend.y0 >= ax.get_window_extent().y1 - 1.0, ax.get_ylabel()   # above the axes
        lo, hi = ax.get_ylim()
        data = np.concatenate([line.get_ydata() for line in ax.get_lines()])
        labels = ' '.join(t.get_text() for t in ax.get_legend().get_texts())
        assert ('clipped' in labels) == bool(data.min() < lo or data.max() > hi), labels
    plots.plt.close(fig)


def test_the_weld_tool_path_zooms_on_the_seam_and_names_the_poses_apart():
    from flexjoint_ros.core.robot import forward_kinematics_array, RobotModel
    from flexjoint_ros.core.simulation import simulate
    from flexjoint_ros.param_files import load_scenario
    from flexjoint_ros.tools import plots
    from flexjoint_ros.tools.analysis import windows_of

    scenario = load_scenario(REPO / 'config' / 'scenario_fsw.yaml', {'duration_s': 0.05})
    history = simulate(scenario)
    model = RobotModel(scenario.robot)
    tool = forward_kinematics_array(model, history.state[:, :2])
    ref = np.array([scenario.path.tool_reference(float(t))[0] for t in history.t_s])
    fig = plots._tool_path_figure(model, scenario, history.t_s, history.state, tool, ref,
                                  windows_of(scenario, history.t_s))
    fig.canvas.draw()
    arm, near, _ = fig.axes
    poses = [t.get_text() for t in arm.get_legend().get_texts() if t.get_text().startswith('arm')]
    assert len(poses) == len(set(poses)) == 2 and not arm.texts   # start, end; no labels
    # the zoom is in mm, a few shoulder diameters wide: the seam and the tool path show
    assert near.get_xlabel() == 'x (mm)'
    width_mm = np.ptp(near.get_xlim())
    assert 2e3 * scenario.fsw.shoulder_diameter_m / 2 < width_mm < 4e3 * \
        scenario.fsw.shoulder_diameter_m
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert {'desired X_d', 'real X_l (link side)'} <= set(labels)
    assert any(lab.startswith('seam') for lab in labels)
    assert any(lab.startswith('sheets') for lab in labels)


def test_the_weld_figures_name_their_shading_and_compare_cases_on_one_symlog_scale(
        tmp_path, kept_figures):
    from flexjoint_ros.core.simulation import simulate
    from flexjoint_ros.param_files import load_scenario
    from flexjoint_ros.tools import plots
    from flexjoint_ros.tools.analysis import case_estimates, windows_of

    scenario = load_scenario(REPO / 'config' / 'scenario_fsw.yaml', {'duration_s': 0.05})
    history = simulate(scenario)
    # identical estimates under a case with a paper level and one without
    same = case_estimates(history, scenario, scenario.encoder_case)
    estimates = {'quantized_exact_speed': same, 'quantized_fd_speed': same}
    figures = kept_figures
    plots.write_figures(history, scenario, estimates, windows_of(scenario, history.t_s),
                        tmp_path)
    for name in ('observer_q_error.png', 'observer_force_error.png', 'process_force.png'):
        labels = [t.get_text() for t in figures[name].legends[0].get_texts()]
        assert 'shaded: plunge' in labels, (name, labels)
    for name in ('tool_error.png', 'joint_positions.png'):   # one title, not a legend per axes
        assert 'shaded: plunge' in figures[name].axes[0].get_title(), name
    for name in ('observer_q_error.png', 'observer_qd_error.png', 'observer_force_error.png'):
        panels = [ax for ax in figures[name].axes if ax.get_title()]
        thresholds = {ax.yaxis.get_transform().linthresh for ax in panels}
        assert len(panels) == 4 and len(thresholds) == 1, (name, thresholds)
    assert figures['observer_force_error.png'].axes[0].yaxis.get_transform().linthresh == \
        pytest.approx(0.1)   # a decade under a tenth of the paper's exact 1 N
