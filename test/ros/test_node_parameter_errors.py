"""
Bad parameter sources given to a node: one fatal line naming them, exit status 2.

The node executables are started as processes, the way a user or the runner
starts them, with the standard config files and one bad source added.
"""

import os
import signal
import subprocess
import sys

from conftest import node_cli_args, REPO
import pytest
from run_helpers import leased_domain_id

from flexjoint_ros.param_files import parameter_files

DOMAIN_ID = str(leased_domain_id())
EXIT_TIMEOUT_S = 20.0


def run_node(node_name: str, args: list) -> subprocess.CompletedProcess:
    """Run ``flexjoint_ros.nodes.<node_name>`` with ``args``; it must exit by itself."""
    env = dict(os.environ, ROS_DOMAIN_ID=DOMAIN_ID,
               PYTHONPATH=os.pathsep.join([str(REPO)] + [
                   p for p in os.environ.get('PYTHONPATH', '').split(os.pathsep) if p]))
    proc = subprocess.Popen([sys.executable, '-m', f'flexjoint_ros.nodes.{node_name}', *args],
                            cwd=REPO, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        stdout, stderr = proc.communicate(timeout=EXIT_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        pytest.fail(f'{node_name} {args} still running after {EXIT_TIMEOUT_S} s')
    return subprocess.CompletedProcess(proc.args, proc.returncode, stdout, stderr)


def assert_fatal_line(result, *words):
    """Exit status 2 and exactly one stderr line, a FATAL one, holding every word."""
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2, result.stderr[-3000:]
    assert len(lines) == 1, result.stderr[-3000:]
    assert 'FATAL' in lines[0], lines[0]
    for word in words:
        assert word in lines[0], lines[0]


# -- unreadable parameter files (finding 9) ------------------------------------------------

BROKEN_FILES = {
    'missing': None,
    'yaml_syntax': 'observer:\n  ros__parameters:\n    observer: {a: [1,\n',
    # YAML that PyYAML reads but rcl refuses (a list of mixed types)
    'rcl_refuses': 'observer:\n  ros__parameters:\n    observer:\n      a: [1, abc]\n',
}


@pytest.mark.parametrize('node_name', ['observer', 'bag_recorder'])
@pytest.mark.parametrize('case', sorted(BROKEN_FILES))
def test_an_unreadable_params_file_is_one_fatal_line(tmp_path, node_name, case):
    path = tmp_path / 'broken.yaml'
    if BROKEN_FILES[case] is not None:
        path.write_text(BROKEN_FILES[case], encoding='utf-8')
    args = node_cli_args(node_name) + ['--params-file', str(path)]
    assert_fatal_line(run_node(node_name, args), str(path))


# -- unknown parameter names (finding 6) -----------------------------------------------------

def params_file(tmp_path, name: str, text: str):
    path = tmp_path / name
    path.write_text(text, encoding='utf-8')
    return path


def scenario_with(tmp_path, old: str, new: str):
    text = (REPO / 'config' / 'scenario_paper.yaml').read_text(encoding='utf-8')
    assert old in text
    return params_file(tmp_path, 'scenario.yaml', text.replace(old, new, 1))


def test_an_unknown_name_in_the_nodes_own_group_stops_it(tmp_path):
    path = params_file(tmp_path, 'tuning.yaml',
                       'observer:\n  ros__parameters:\n    observer:\n      aa: 1500.0\n')
    args = node_cli_args('observer') + ['--params-file', str(path)]
    assert_fatal_line(run_node('observer', args), "'observer.aa'", str(path), "'observer.a'")


def test_an_unknown_name_in_a_section_of_the_node_stops_it(tmp_path):
    path = params_file(tmp_path, 'plant.yaml',
                       'plant_simulator:\n  ros__parameters:\n    reply_timout_s: 5.0\n')
    args = node_cli_args('plant_simulator') + ['--params-file', str(path)]
    assert_fatal_line(run_node('plant_simulator', args), "'reply_timout_s'", str(path))


def test_an_unknown_name_in_the_shared_scenario_stops_the_node_that_owns_the_group(tmp_path):
    scenario = scenario_with(tmp_path, 'teeth: 4', 'tooth: 4')
    args = ['--ros-args', '--params-file', str(REPO / 'config' / 'robot.yaml'),
            '--params-file', str(scenario)]
    assert_fatal_line(run_node('process_force', args), "'milling.tooth'", str(scenario))


def test_an_unknown_name_on_the_command_line_stops_the_node():
    args = node_cli_args('observer') + ['-p', 'observer.aa:=1500.0']
    assert_fatal_line(run_node('observer', args), "'observer.aa'", '-p observer.aa:=1500.0')


def test_the_recorder_refuses_an_unknown_name_before_it_creates_the_bag(tmp_path):
    bag = tmp_path / 'bag'
    path = params_file(tmp_path, 'recorder.yaml', (
        'bag_recorder:\n  ros__parameters:\n'
        f'    bag_path: {bag}\n'
        "    topics: ['/clock:rosgraph_msgs/msg/Clock']\n"
        '    drain_timeout: 3.0\n'))
    result = run_node('bag_recorder', ['--ros-args', '--params-file', str(path)])
    assert_fatal_line(result, "'drain_timeout'", str(path), "'drain_timeout_s'")
    assert not bag.exists()


# -- friction stir welding (issue 12) ------------------------------------------------------

def fsw_args(*overrides: str) -> list:
    """process_force with robot.yaml and config/scenario_fsw.yaml, then ``-p`` overrides."""
    args = ['--ros-args']
    for path in parameter_files('process_force', REPO / 'config' / 'scenario_fsw.yaml'):
        args += ['--params-file', str(path)]
    for override in overrides:
        args += ['-p', f'process_force:{override}']
    return args


def test_a_bad_fsw_parameter_stops_process_force_naming_it():
    result = run_node('process_force', fsw_args('fsw.pin_diameter_m:=0.01'))
    assert_fatal_line(result, "'fsw'", 'pin_diameter_m')


def test_an_unholdable_weld_stops_process_force_naming_the_limit():
    # a 6 mm plate's tool and speed on the shipped seam: kilonewtons in the plane
    result = run_node('process_force', fsw_args(
        'fsw.shoulder_diameter_m:=0.02', 'fsw.pin_diameter_m:=0.006',
        'fsw.pin_length_m:=0.0057', 'fsw.sheet_thickness_m:=0.0062',
        'fsw.plunge_depth_m:=0.0002', 'fsw.tilt_deg:=2.5', 'fsw.rotation_speed_rpm:=1000.0'))
    assert_fatal_line(result, 'joint1', 'above its motor limit 172.5 N m',
                      'fsw.command_limit_v')
