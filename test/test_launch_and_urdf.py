"""
launch/flexjoint.launch.py and urdf/scara.urdf against the runner and config/robot.yaml.

The launch package is not among the wheels here: the launch file is run against a
stub of ``launch`` and ``launch_ros`` that records what it creates, so its nodes
and parameter files cannot drift from the runner's.
"""

import importlib.util
from pathlib import Path
import sys
import types
import xml.etree.ElementTree as ET

import pytest
import yaml

from flexjoint_ros.param_files import NODE_NAMES, parameter_files
from flexjoint_ros.tools import runner

REPO = Path(__file__).resolve().parents[1]


class _Recorded:
    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


class _Config:
    def __init__(self, name):
        self.name = name


@pytest.fixture
def description(monkeypatch, tmp_path):
    launch = types.ModuleType('launch')
    launch.LaunchDescription = _Recorded
    actions = types.ModuleType('launch.actions')
    actions.DeclareLaunchArgument = _Recorded
    substitutions = types.ModuleType('launch.substitutions')
    substitutions.LaunchConfiguration = _Config
    launch_ros = types.ModuleType('launch_ros')
    ros_actions = types.ModuleType('launch_ros.actions')
    ros_actions.Node = _Recorded
    for name, module in (('launch', launch), ('launch.actions', actions),
                         ('launch.substitutions', substitutions), ('launch_ros', launch_ros),
                         ('launch_ros.actions', ros_actions)):
        monkeypatch.setitem(sys.modules, name, module)
    share = tmp_path / 'share'
    share.mkdir()
    (share / 'config').symlink_to(REPO / 'config')
    import ament_index_python.packages as packages
    monkeypatch.setattr(packages, 'get_package_share_directory', lambda name: str(share))
    spec = importlib.util.spec_from_file_location('flexjoint_launch',
                                                  REPO / 'launch' / 'flexjoint.launch.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    out = module.generate_launch_description()
    arguments = {a.args[0]: a.kwargs for a in out.args[0] if a.kwargs.get('description')}
    nodes = [a.kwargs for a in out.args[0] if 'executable' in a.kwargs]
    return arguments, nodes, share


def _resolve(value, arguments):
    return arguments[value.name]['default_value'] if isinstance(value, _Config) else value


def test_launch_starts_the_runners_nodes_with_its_parameter_files(description):
    arguments, nodes, share = description
    assert [n['executable'] for n in nodes] == list(NODE_NAMES)
    assert [n['name'] for n in nodes] == list(NODE_NAMES)
    for node in nodes:
        files = [_resolve(p, arguments) for p in node['parameters'] if not isinstance(p, dict)]
        expected = [str(p) for p in parameter_files(node['name'])]
        assert [Path(f).name for f in files] == [Path(p).name for p in expected]
        assert [Path(f).resolve() for f in files] == [Path(p).resolve() for p in expected]
        assert node['package'] == 'flexjoint_ros'
        assert isinstance(node['namespace'], _Config) and node['namespace'].name == 'namespace'
    assert 'namespace' in arguments


def test_launch_recorder_records_the_runners_topics(description):
    _, nodes, _ = description
    recorder = next(n for n in nodes if n['name'] == 'bag_recorder')
    topics = next(p for p in recorder['parameters'] if isinstance(p, dict))['topics']
    # relative, so that the namespace argument moves them too
    assert list(topics) == runner.recorded_topics(visualizer=True)   # it launches the visualizer
    assert not any(t.startswith('/') for t in topics)


def test_urdf_matches_robot_yaml():
    robot = yaml.safe_load((REPO / 'config' / 'robot.yaml').read_text())['/**']
    robot = robot['ros__parameters']
    table = robot['robot']
    root = ET.parse(REPO / 'urdf' / 'scara.urdf').getroot()
    links = {link.get('name'): link for link in root.findall('link')}
    joints = {joint.get('name'): joint for joint in root.findall('joint')}
    revolute = [j for j in root.findall('joint') if j.get('type') == 'revolute']
    assert [j.get('name') for j in revolute] == robot['joint_names']
    assert 'base_link' in links and 'tool0' in links

    def xyz(element):
        return [float(v) for v in element.get('xyz').split()]

    j1, j2 = (joints[n] for n in robot['joint_names'])
    assert j1.find('parent').get('link') == 'base_link'
    for joint in (j1, j2):
        assert xyz(joint.find('axis')) == [0.0, 0.0, 1.0]
        limit = joint.find('limit')
        assert float(limit.get('lower')) < 0.0 < float(limit.get('upper'))
    assert xyz(j2.find('origin')) == [table['link_lengths_m'][0], 0.0, 0.0]
    link1, link2 = j1.find('child').get('link'), j2.find('child').get('link')
    for name, mass, com in zip((link1, link2), table['link_masses_kg'],
                               table['com_distances_m']):
        inertial = links[name].find('inertial')
        assert float(inertial.find('mass').get('value')) == mass
        assert xyz(inertial.find('origin')) == [com, 0.0, 0.0]
    # link 2's end: the spindle's mass and the tool frame
    ends = [j for j in root.findall('joint') if j.get('type') == 'fixed'
            and j.find('parent').get('link') == link2]
    assert len(ends) == 1 and xyz(ends[0].find('origin')) == [table['link_lengths_m'][1], 0, 0]
    spindle = links[ends[0].find('child').get('link')]
    assert float(spindle.find('inertial/mass').get('value')) == table['spindle_mass_kg']
    tool = joints['tool0_joint']
    assert tool.find('parent').get('link') == spindle.get('name')
    assert xyz(tool.find('origin')) == [0.0, 0.0, 0.0]


def test_launch_and_urdf_are_installed():
    setup = (REPO / 'setup.py').read_text()
    assert "glob('launch/*.launch.py')" in setup and "glob('urdf/*.urdf')" in setup
