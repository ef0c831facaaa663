"""
``--true-robot`` and ``--model`` in the tools (issue 21): files, run_info, table, report.

The graph run with a true robot is in test/ros/test_estimator_graph.py (bit for bit
with the core loop); here the parts that need no graph, each cheap.
"""

import pytest
from test_tool_parameter_errors import assert_one_line, cli
import yaml

from flexjoint_ros.core.scenario import config_dir, load_scenario, parameter_files
from flexjoint_ros.core.simulation import simulate
from flexjoint_ros.tools import runner
from flexjoint_ros.tools.analysis import format_table, paper_table
from flexjoint_ros.tools.report import summary_markdown


def robot_file(path, **values):
    body = ''.join(f'      {key}: {value}\n' for key, value in values.items())
    path.write_text(f'/**:\n  ros__parameters:\n    robot:\n{body}', encoding='utf-8')
    return path


@pytest.fixture
def files(tmp_path):
    model = robot_file(tmp_path / 'model.yaml', motor_inertias_kg_m2=[1.65e-4, 1.12e-4])
    truth = robot_file(tmp_path / 'truth.yaml', joint_stiffness_nm_per_rad=[3.303e4, 8.01e3])
    return model, truth


def test_the_model_reaches_every_node_and_the_true_robot_the_world_only(tmp_path, files):
    model, truth = files
    cfg = config_dir()
    for node in runner.NODE_NAMES:
        plain = parameter_files(node, None, ['x.yaml'])
        given = parameter_files(node, None, ['x.yaml'], (model, truth))
        world = node in ('plant_simulator', 'process_force')
        # robot.yaml, then the model, then (the world's nodes) the true robot
        assert given == plain[:1] + [model] + ([truth] if world else []) + plain[1:], node
        assert plain[0] == cfg / 'robot.yaml'
    # without the options, run_info is today's: no robots key
    _, info = runner.build_run(None, tmp_path / 'bag', 0.5, wait_subscribers=0)
    assert 'robots' not in yaml.safe_load(info)
    _, info = runner.build_run(None, tmp_path / 'bag', 0.5, wait_subscribers=0,
                               robots=(model, truth))
    robots = yaml.safe_load(info)['robots']
    assert robots['model']['file'] == str(model)
    assert robots['plant']['file'] == str(truth)
    assert robots['model']['robot']['motor_inertias_kg_m2'] == [1.65e-4, 1.12e-4]
    assert robots['plant']['robot']['motor_inertias_kg_m2'] == [1.65e-4, 1.12e-4]
    assert robots['model']['robot']['joint_stiffness_nm_per_rad'] == [3.67e4, 8.9e3]
    assert robots['plant']['robot']['joint_stiffness_nm_per_rad'] == [3.303e4, 8.01e3]
    params = yaml.safe_load(info)['node_parameters']
    assert params['observer']['robot.joint_stiffness_nm_per_rad'] == [3.67e4, 8.9e3]
    assert params['process_force']['robot.joint_stiffness_nm_per_rad'] == [3.303e4, 8.01e3]


def test_the_table_and_the_report_name_the_differences(files):
    model, truth = files
    scenario = load_scenario(overrides={'duration_s': 0.62}, robots=(model, truth))
    assert scenario.observer_robot == scenario.robot
    table = paper_table(simulate(scenario), scenario, set_by='scenario')
    line = ('plant differs from the model: joint_stiffness_nm_per_rad: [3.67e+04, 8900] -> '
            '[3.303e+04, 8010]')
    assert table['plant_differs'] == {
        'joint_stiffness_nm_per_rad': [[3.67e4, 8.9e3], [3.303e4, 8.01e3]]}
    assert line in format_table(table).splitlines()
    assert line.capitalize() in summary_markdown(table, 'bag')
    plain = load_scenario(overrides={'duration_s': 0.62}, robots=(model, None))
    assert plain.plant_robot == plain.robot
    assert 'plant_differs' not in paper_table(simulate(plain), plain, set_by='scenario')


PAPER_TABLE = ['paper-table', '--duration', '0.01']
RUN = ['run', '--duration', '0.01', '--no-report']


# replay takes --model only: its plant is the recorded one
@pytest.mark.parametrize('command, option', [
    (PAPER_TABLE, '--model'), (PAPER_TABLE, '--true-robot'), (RUN, '--model'),
    (RUN, '--true-robot'), (['replay', 'no_bag'], '--model')])
def test_a_bad_robot_file_is_refused_in_one_line_naming_key_and_file(tmp_path, command,
                                                                     option):
    bad = robot_file(tmp_path / 'bad.yaml', joint_stiffness_nm_per_rad=[3.67e4, -1.0])
    extra = ['--bag', tmp_path / 'bag'] if command[0] == 'run' else []
    result = cli(*command, option, bad, *extra)
    assert_one_line(result, 'robot.joint_stiffness_nm_per_rad', str(bad))
    assert not (tmp_path / 'bag').exists()
