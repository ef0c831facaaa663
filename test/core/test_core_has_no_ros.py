"""
The core imports nothing but the standard library, numpy and scipy, at any depth.

The core is numpy only (README layers): no ROS, message, bag or node package, none
of the package's own ROS layers, and not the install layout (ament_index). What
"allowed" means is a short list (stdlib, numpy, scipy, flexjoint_ros.core), not a
guess at what ROS modules are called. Two checks: importing every core module in a
fresh interpreter adds no other module to sys.modules, and the core's source has no
import statement of another module anywhere, so an import inside a function (which
the first check never runs) is caught too. Each check is shown to flag a real import.
"""

import json
import os
from pathlib import Path
import subprocess
import sys

from import_helpers import imported_modules, package_imports
import pytest

REPO = Path(__file__).resolve().parents[2]

# Run in a fresh interpreter: report every module that importing the core added to
# sys.modules and is not allowed. ``extra`` is imported after the core (the self-test).
PROBE = """
import importlib, json, pkgutil, sys
before = set(sys.modules)
import flexjoint_ros.core as core
names = [core.__name__]
for info in pkgutil.walk_packages(core.__path__, core.__name__ + '.'):
    importlib.import_module(info.name)
    names.append(info.name)
for extra in {extra!r}:
    importlib.import_module(extra)
ALLOWED = {{'numpy', 'scipy'}}
import os, sysconfig
STDLIB = sysconfig.get_path('stdlib') + os.sep   # not platstdlib: a venv's holds site-packages
def allowed(name):
    top = name.split('.')[0]
    if top in sys.stdlib_module_names or top in ALLOWED:
        return True
    if name == 'flexjoint_ros' or name.startswith('flexjoint_ros.core'):
        return True
    # a top-level helper module of the interpreter or of numpy/scipy's compiled code
    # (_sysconfigdata_*, cython_runtime, _cyutility; scipy's Cython extensions such as
    # sparse's _csparsetools or ndimage's _ni_label also register a top-level name): no
    # file, a stdlib file, or a file inside scipy's package
    path = getattr(sys.modules[name], '__file__', None)
    if path is None or path.startswith(STDLIB) and 'site-packages' not in path:
        return True
    return name.startswith('_') and (os.sep + 'scipy' + os.sep) in path
added = sorted(set(sys.modules) - before)
print(json.dumps({{'imported': names, 'added': added,
                  'refused': [n for n in added if not allowed(n)]}}))
"""


def _probe(extra=()) -> dict:
    env = dict(os.environ, PYTHONPATH=str(REPO))
    result = subprocess.run([sys.executable, '-c', PROBE.format(extra=list(extra))], cwd=REPO,
                            env=env, capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout.strip().splitlines()[-1])


@pytest.fixture(scope='module')
def imported():
    return _probe()


def test_every_core_module_is_imported(imported):
    core_files = {p.stem for p in (REPO / 'flexjoint_ros' / 'core').glob('*.py')}
    expected = {f'flexjoint_ros.core.{stem}' for stem in core_files if stem != '__init__'}
    assert expected <= set(imported['imported'])
    assert 'flexjoint_ros.core.plant' in imported['added']


def test_core_imports_no_ros(imported):
    assert imported['refused'] == []


@pytest.mark.parametrize('extra', ['rcl_interfaces.msg', 'flexjoint_ros.bag.reader', 'mcap'])
def test_the_probe_flags_a_real_ros_or_bag_import(extra):
    """The same probe, with one ROS-side module imported too, refuses it (and only such)."""
    refused = _probe([extra])['refused']
    assert extra.split('.')[0] in {name.split('.')[0] for name in refused}
    assert all(not name.startswith('flexjoint_ros.core') for name in refused)


# -- the source: every import statement, at any depth (a lazy import never runs above) ----------

CORE = 'flexjoint_ros.core'
ALLOWED_TOP = {'numpy', 'scipy'}


def allowed_module(name: str) -> bool:
    top = name.split('.')[0]
    return (top in sys.stdlib_module_names or top in ALLOWED_TOP
            or name == CORE or name.startswith(CORE + '.'))


def refused_imports(source: str) -> list:
    return [(line, name) for line, name in imported_modules(source, CORE)
            if not allowed_module(name)]


def test_core_source_imports_no_ros_at_any_depth():
    found = package_imports(REPO / 'flexjoint_ros' / 'core', CORE)
    refused = {file: [(line, name) for line, name in imports if not allowed_module(name)]
               for file, imports in found.items()}
    assert {file: names for file, names in refused.items() if names} == {}


@pytest.mark.parametrize('source, refused', [
    ('def config_dir():\n'
     '    from ament_index_python.packages import get_package_share_directory\n',
     'ament_index_python.packages.get_package_share_directory'),
    ('class A:\n    def f(self):\n        import rclpy\n', 'rclpy'),
    ('from ..ros import wire\n', 'flexjoint_ros.ros.wire'),
    ('from .. import bag\n', 'flexjoint_ros.bag'),
    ('import yaml\n', 'yaml'),
    ('import importlib\nimportlib.import_module("rclpy.node")\n', 'rclpy.node'),
    ('name = "rclpy"\n__import__(name)\n', '<dynamic>'),
])
def test_the_source_scan_flags_a_lazy_or_relative_import(source, refused):
    assert [name for _, name in refused_imports(source)] == [refused]


def test_the_source_scan_admits_the_core_numpy_and_stdlib():
    source = ('import math\nimport numpy as np\nimport scipy.linalg\n'
              'from . import validation as check\nfrom .robot import RobotParams\n'
              'def f():\n    from dataclasses import field\n')
    assert imported_modules(source, CORE)[3:5] == [(4, 'flexjoint_ros.core.validation'),
                                             (5, 'flexjoint_ros.core.robot.RobotParams')]
    assert refused_imports(source) == []
