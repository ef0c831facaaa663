"""Importing every module of flexjoint_ros.core pulls in no ROS, message or bag package."""

import json
import os
from pathlib import Path
import subprocess
import sys

import pytest

REPO = Path(__file__).resolve().parents[2]

IMPORT_ALL = """
import importlib, json, pkgutil, sys
import flexjoint_ros.core as core
names = [core.__name__]
for info in pkgutil.walk_packages(core.__path__, core.__name__ + '.'):
    importlib.import_module(info.name)
    names.append(info.name)
print(json.dumps({'imported': names, 'modules': sorted(sys.modules)}))
"""


def _is_ros(name):
    top = name.split('.')[0]
    return top.startswith('rclpy') or top.endswith('_msgs') or top in ('rosbags', 'mcap')


@pytest.mark.parametrize('name, ros', [
    ('rclpy', True),
    ('rclpy.node', True),
    ('sensor_msgs', True),
    ('sensor_msgs.msg', True),
    ('rosbags.rosbag2', True),
    ('mcap', True),
    ('numpy', False),
    ('flexjoint_ros.core.plant', False),
    ('mcap_like', False),
])
def test_ros_module_predicate(name, ros):
    assert _is_ros(name) is ros


@pytest.fixture(scope='module')
def imported():
    env = dict(os.environ, PYTHONPATH=str(REPO))
    result = subprocess.run([sys.executable, '-c', IMPORT_ALL], cwd=REPO, env=env,
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout.strip().splitlines()[-1])


def test_every_core_module_is_imported(imported):
    core_files = {p.stem for p in (REPO / 'flexjoint_ros' / 'core').glob('*.py')}
    expected = {f'flexjoint_ros.core.{stem}' for stem in core_files if stem != '__init__'}
    assert expected <= set(imported['imported'])
    assert 'flexjoint_ros.core.plant' in imported['modules']


def test_core_imports_no_ros(imported):
    ros = [name for name in imported['modules'] if _is_ros(name)]
    assert ros == []
