"""
``--true-robot`` and ``--model`` in the tools (issue 21): files, run_info, table, report.

The graph run with a true robot is in test/ros/test_estimator_graph.py (bit for bit
with the core loop); here the parts that need no graph, each cheap.
"""

from dataclasses import replace

import pytest
from test_tool_parameter_errors import assert_one_line
import yaml

from flexjoint_ros.core.robot import RobotParams
from flexjoint_ros.core.simulation import simulate
from flexjoint_ros.param_files import config_dir, load_scenario, parameter_files
from flexjoint_ros.robot_file import (
    describe_differences,
    differences,
    robot_file_text,
    robot_over,
)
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
                                                                     option, cli):
    bad = robot_file(tmp_path / 'bad.yaml', joint_stiffness_nm_per_rad=[3.67e4, -1.0])
    extra = ['--bag', tmp_path / 'bag'] if command[0] == 'run' else []
    result = cli(*command, option, bad, *extra)
    assert_one_line(result, 'robot.joint_stiffness_nm_per_rad', str(bad))
    assert not (tmp_path / 'bag').exists()


def test_a_robot_file_lays_its_keys_over_the_model(files):
    plant = robot_over(RobotParams(), files[1])
    assert plant.joint_stiffness_nm_per_rad == (3.303e4, 8.01e3)
    assert plant.motor_inertias_kg_m2 == RobotParams().motor_inertias_kg_m2
    text = describe_differences(differences(RobotParams(), plant))
    assert text == ('plant differs from the model: joint_stiffness_nm_per_rad: '
                    '[3.67e+04, 8900] -> [3.303e+04, 8010]')
    assert describe_differences(differences(plant, plant)) == ''
    # a copy of robot.yaml is a robot file (its shared keys repeated, not changed)
    shared = {'joint_names': ['joint1', 'joint2'], 'control_period_s': 1e-4}
    assert robot_over(RobotParams(), config_dir() / 'robot.yaml', shared) == RobotParams()


@pytest.mark.parametrize('body, words', [
    ('    robot:\n      joint_stifness_nm_per_rad: [1.0, 1.0]\n',
     ["unknown key 'robot.joint_stifness_nm_per_rad'"]),
    ('    robot:\n      joint_stiffness_nm_per_rad: [-1.0, 1.0]\n',
     ['robot.joint_stiffness_nm_per_rad', 'bad.yaml']),
    ('    control_period_s: 2.0e-4\n', ['control_period_s', 'differs']),
    ('    observer:\n      a: 100.0\n', ["unknown key 'observer.a'"]),
])
def test_a_bad_robot_file_is_refused_naming_key_and_file(tmp_path, body, words):
    path = tmp_path / 'bad.yaml'
    path.write_text('/**:\n  ros__parameters:\n' + body, encoding='utf-8')
    with pytest.raises(ValueError) as error:
        robot_over(RobotParams(), path, {'control_period_s': 1e-4})
    text = str(error.value)
    assert '\n' not in text and str(path) in text
    for word in words:
        assert word in text


def test_a_written_robot_file_reads_back_as_its_robot(tmp_path):
    truth = replace(RobotParams(), joint_stiffness_nm_per_rad=(3.1e4, 9.2e3),
                    motor_inertias_kg_m2=(1.7e-4, 0.9e-4))
    path = tmp_path / 'identified.yaml'
    path.write_text(robot_file_text(truth, comment='identified\nfrom bag X'), encoding='utf-8')
    assert path.read_text().startswith('# identified\n# from bag X\n/**:')
    assert robot_over(RobotParams(), path) == truth
    # a file of two fields leaves the others to the robot below
    path.write_text(robot_file_text(truth, ['joint_stiffness_nm_per_rad']), encoding='utf-8')
    assert robot_over(RobotParams(), path) == replace(
        RobotParams(), joint_stiffness_nm_per_rad=(3.1e4, 9.2e3))
