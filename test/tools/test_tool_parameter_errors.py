"""
Bad parameter input to the tools: one line on stderr naming it, exit status 2.

None of these cases gets as far as starting a node or reading a bag, so each command
runs in the test's process (the ``cli`` fixture, cli_helpers.cli_in_process): what is tested is
its one line and its exit status, and a new interpreter per case cost about 1 s.
"""

from pathlib import Path

import pytest
from run_helpers import REPO

CONFIG = REPO / 'config'


def assert_one_line(result, *words):
    """Exit status 2 and exactly one stderr line that contains every one of ``words``."""
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2, result.stderr[-3000:]
    assert len(lines) == 1, result.stderr[-3000:]
    for word in words:
        assert word in lines[0], lines[0]


def scenario_copy(tmp_path: Path, old: str, new: str) -> Path:
    """Return a copy of the paper scenario with one text replacement."""
    text = (CONFIG / 'scenario_paper.yaml').read_text(encoding='utf-8')
    assert old in text
    path = tmp_path / 'scenario.yaml'
    path.write_text(text.replace(old, new, 1), encoding='utf-8')
    return path


# -- YAML syntax errors -------------------------------------------------------------------

@pytest.mark.parametrize('command', [['paper-table', '--duration', '0.01'],
                                     ['run', '--duration', '0.01', '--no-report']])
def test_a_yaml_syntax_error_in_the_scenario_is_one_line(tmp_path, command, cli):
    scenario = scenario_copy(tmp_path, 'teeth: 4', 'teeth: [4,')
    extra = ['--bag', tmp_path / 'bag'] if command[0] == 'run' else []
    result = cli(command[0], scenario, *command[1:], *extra)
    assert_one_line(result, str(scenario), 'invalid YAML at line')
    assert not (tmp_path / 'bag').exists()


def test_a_yaml_syntax_error_in_a_replay_value_is_one_line(tmp_path, cli):
    # the -p values are read before the bag, so no bag is needed to meet the error
    result = cli('replay', tmp_path / 'no_bag', '-p', 'a:=[1500,')
    assert_one_line(result, "-p 'a:=[1500,'", 'invalid YAML')


def test_a_stray_word_taken_as_the_scenario_is_named_as_one(tmp_path, cli):
    # '--namespace robot 1' leaves '1' as the positional scenario file
    result = cli('run', '--duration', '0.01', '--no-report', '--bag', tmp_path / 'bag',
                 '--namespace', 'robot', '1')
    assert_one_line(result, "flexjoint run: scenario '1': no such file")
    assert not (tmp_path / 'bag').exists()


# -- unknown parameter names ---------------------------------------------------------------

def test_paper_table_refuses_an_unknown_name_in_the_scenario(tmp_path, cli):
    scenario = scenario_copy(tmp_path, 'teeth: 4', 'tooth: 4')
    result = cli('paper-table', scenario, '--duration', '0.01')
    assert_one_line(result, "'milling.tooth'", str(scenario), "'milling.teeth'")


def test_replay_refuses_an_unknown_name_in_its_params_file(tmp_path, cli):
    tuning = tmp_path / 'tuning.yaml'
    tuning.write_text('observer:\n  ros__parameters:\n    observer:\n      aa: 1500.0\n',
                      encoding='utf-8')
    # the file is read before the bag, so no bag is needed to meet the error
    result = cli('replay', tmp_path / 'no_bag', '--params', tuning)
    assert_one_line(result, "'observer.aa'", str(tuning))


# -- the observer's method and its parameters -----------------------------------------------

@pytest.mark.parametrize('command', ['paper-table', 'run'])
@pytest.mark.parametrize('assignment, words', [
    ('method:=kalmann', ("method must be one of ['hgo', 'kalman', 'ekf']", "'kalmann'")),
    ('kalman_force_psd_n2_s:=-1', ('kalman_force_psd_n2_s must be > 0',)),
    ('kalman_nosie:=1', ("unknown observer parameter 'kalman_nosie'",)),
])
def test_a_bad_method_or_kalman_parameter_is_one_line(tmp_path, command, assignment, words, cli):
    extra = ['--bag', tmp_path / 'bag', '--no-report'] if command == 'run' else []
    result = cli(command, '--duration', '0.01', '-p', assignment, *extra)
    assert_one_line(result, *words)
    assert not (tmp_path / 'bag').exists()


def test_run_refuses_a_model_error_before_the_graph_starts(tmp_path, cli):
    # a model error is a replay's and a sweep's; the observer node would refuse it only
    # after the whole graph had started
    result = cli('run', '--duration', '0.01', '--no-report', '--bag', tmp_path / 'bag',
                 '-p', 'model_error.stiffness:=0.1')
    assert_one_line(result, '-p model_error.stiffness: a model error is for replay and sweep')
    assert not (tmp_path / 'bag').exists()


def test_an_exponent_without_a_dot_is_a_number_as_in_the_readme():
    # README: -p kalman_force_rate_psd_n2_s3:=3e5; PyYAML (YAML 1.1) reads '3e5' as a string
    from flexjoint_ros.tools.replay import parse_assignments
    assert parse_assignments(['kalman_force_rate_psd_n2_s3:=3e5', 'method:=kalman']) == {
        'observer.kalman_force_rate_psd_n2_s3': 3e5, 'observer.method': 'kalman'}


# -- a refused value names its group and its file (param_files.load_scenario) ----------------

def _node_file(tmp_path: Path, node: str, body: str) -> Path:
    path = tmp_path / f'{node}_extra.yaml'
    path.write_text(f'/**/{node}:\n  ros__parameters:\n{body}', encoding='utf-8')
    return path


@pytest.mark.parametrize('group', ['fsw', 'milling', 'path', 'observer', 'controller'])
def test_a_refused_group_value_names_the_group_field_and_the_file(tmp_path, group):
    from flexjoint_ros.param_files import load_scenario
    scenario, extra = None, ()
    if group == 'fsw':
        text = (CONFIG / 'scenario_fsw.yaml').read_text(encoding='utf-8')
        scenario = tmp_path / 'scenario.yaml'
        scenario.write_text(text.replace('tilt_deg: 1.0', 'tilt_deg: 9.0'), encoding='utf-8')
        source, words = scenario, 'fsw.tilt_deg must be <= 5.0, got 9.0'
    elif group == 'milling':
        scenario = source = scenario_copy(tmp_path, 'teeth: 4', 'teeth: 0')
        words = 'milling.teeth must be'
    elif group == 'path':
        scenario = source = scenario_copy(tmp_path, 'speed_m_s: 0.06', 'speed_m_s: -0.06')
        words = 'path.speed_m_s must be'
    elif group == 'observer':
        source = _node_file(tmp_path, 'observer', '    observer:\n      a: -5.0\n')
        extra, words = (source,), 'observer.a must be'
    else:
        source = _node_file(tmp_path, 'axis_controller', '    controller:\n'
                            '      position_bandwidth_rad_s: [2000.0, 2000.0]\n')
        extra, words = (source,), 'controller.position_bandwidth_rad_s must be below'
    with pytest.raises(ValueError) as raised:
        load_scenario(scenario, extra=extra)
    message = str(raised.value)
    assert message.startswith(words), message
    assert message.endswith(f'(in {source})'), message
    assert '\n' not in message


def test_run_names_the_group_and_the_file_of_a_bad_fsw_value(tmp_path, cli):
    text = (CONFIG / 'scenario_fsw.yaml').read_text(encoding='utf-8')
    scenario = tmp_path / 'scenario.yaml'
    scenario.write_text(text.replace('tilt_deg: 1.0', 'tilt_deg: 9.0'), encoding='utf-8')
    result = cli('run', scenario, '--bag', tmp_path / 'bag', '--no-report')
    assert_one_line(result, f'flexjoint run: fsw.tilt_deg must be <= 5.0, got 9.0 (in {scenario})')
    assert not (tmp_path / 'bag').exists()
