"""The ament_python skeleton: package.xml, setup.py, setup.cfg and the install they make."""

import ast
import configparser
import importlib
import importlib.metadata
import importlib.util
import os
from pathlib import Path
import sys
import xml.etree.ElementTree as ET

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGE = 'flexjoint_ros'

# The rosdep key of each third-party Python module the package imports; a ROS package's
# module has its package's name. Anything else the code imports must be added here.
PYTHON_KEYS = {
    'numpy': 'python3-numpy',
    'scipy': 'python3-scipy',
    'yaml': 'python3-yaml',
    'matplotlib': 'python3-matplotlib',
    'rosbags': 'python3-rosbags-pip',
    'mcap': 'python3-mcap-pip',
    'mcap_ros2': 'python3-mcap-ros2-support-pip',
    'foxglove': 'python3-foxglove-sdk-pip',
}


def _imported_top_levels() -> dict:
    """{top-level module: first file importing it} of the package's and launch files' code."""
    found = {}
    files = sorted((REPO / PACKAGE).rglob('*.py')) + sorted((REPO / 'launch').glob('*.py'))
    for path in files:
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                names = [node.module]
            else:
                continue
            for name in names:
                top = name.split('.')[0]
                if top not in sys.stdlib_module_names and top != PACKAGE:
                    found.setdefault(top, str(path.relative_to(REPO)))
    return found


IMPORTED = _imported_top_levels()


def _load_setup_module():
    # setup.py runs setup() only as __main__, so importing it under another name is safe.
    spec = importlib.util.spec_from_file_location('flexjoint_setup', REPO / 'setup.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _parse_entry_point(line):
    name, target = (part.strip() for part in line.split('=', 1))
    module_name, function_name = target.split(':')
    return name, module_name.strip(), function_name.strip()


@pytest.fixture(scope='module')
def package_xml():
    return ET.parse(REPO / 'package.xml').getroot()


@pytest.fixture(scope='module')
def setup_module():
    return _load_setup_module()


def test_package_xml_format_name_and_build_type(package_xml):
    assert package_xml.tag == 'package'
    assert package_xml.get('format') == '3'
    assert package_xml.findtext('name') == PACKAGE
    assert package_xml.findtext('export/build_type') == 'ament_python'
    assert package_xml.findtext('license') == 'Apache-2.0'


@pytest.mark.parametrize('module', sorted(IMPORTED))
def test_every_imported_package_is_an_exec_depend(package_xml, module):
    """What the code imports (read from the code, not from package.xml) is declared."""
    key = PYTHON_KEYS.get(module, module)
    declared = [e.text for e in package_xml.findall('exec_depend')]
    assert key in declared, f'{IMPORTED[module]} imports {module}: add <exec_depend>{key}'


def test_the_import_scan_sees_the_runtime_dependencies():
    """The scan is not empty-handed: the ROS client, messages and the numpy core are in it."""
    assert {'rclpy', 'sensor_msgs', 'numpy', 'launch'} <= set(IMPORTED)


def test_versions_agree(package_xml):
    import flexjoint_ros

    assert flexjoint_ros.__version__ == package_xml.findtext('version')
    assert importlib.metadata.version(PACKAGE) == package_xml.findtext('version')


def test_setup_cfg_puts_scripts_where_ros2_run_looks():
    config = configparser.ConfigParser()
    config.read(REPO / 'setup.cfg')
    assert config.get('develop', 'script_dir') == '$base/lib/' + PACKAGE
    assert config.get('install', 'install_scripts') == '$base/lib/' + PACKAGE


def test_resource_marker_exists():
    assert (REPO / 'resource' / PACKAGE).is_file()


def test_setup_console_scripts(setup_module):
    names = [_parse_entry_point(line)[0] for line in setup_module.CONSOLE_SCRIPTS]
    assert 'flexjoint' in names
    assert len(names) == len(set(names))
    for node in setup_module.NODE_EXECUTABLES:
        assert (REPO / PACKAGE / 'nodes' / (node + '.py')).is_file(), node


def test_every_console_script_target_is_importable(setup_module):
    for line in setup_module.CONSOLE_SCRIPTS:
        name, module_name, function_name = _parse_entry_point(line)
        module = importlib.import_module(module_name)
        assert callable(getattr(module, function_name)), name


def test_installed_entry_points_match_setup_py(setup_module):
    # make test installs the package first; a stale install would disagree here.
    installed = {
        ep.name: ep.value
        for ep in importlib.metadata.distribution(PACKAGE).entry_points
        if ep.group == 'console_scripts'
    }
    expected = {
        name: f'{module_name}:{function_name}'
        for name, module_name, function_name in map(
            _parse_entry_point, setup_module.CONSOLE_SCRIPTS)
    }
    assert installed == expected


def test_ament_index_finds_installed_share_directory(monkeypatch):
    from ament_index_python.packages import get_package_share_directory

    # The Makefile exports AMENT_PREFIX_PATH=.venv; a bare pytest run gets the same here.
    if not os.environ.get('AMENT_PREFIX_PATH'):
        monkeypatch.setenv('AMENT_PREFIX_PATH', sys.prefix)
    share = Path(get_package_share_directory(PACKAGE))
    assert (share / 'package.xml').is_file()
    installed_configs = sorted(p.name for p in (share / 'config').glob('*.yaml'))
    assert installed_configs == sorted(p.name for p in (REPO / 'config').glob('*.yaml'))
