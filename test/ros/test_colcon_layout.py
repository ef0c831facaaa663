"""
A colcon build gives the layout ``ros2 run flexjoint_ros <exe>`` resolves, and a node runs from it.

There is no ``ros2`` CLI on PyPI, so ros2run's lookup is done by hand: the
package prefix from the ament index (``get_package_prefix``), then the
executables in ``<prefix>/lib/flexjoint_ros``. The package is built the way a
ROS 2 workspace builds it: sources copied to ``ws/src``, ``colcon build`` with
the isolated install layout. One node is then started from the install tree
with the installed parameter files and read back through its parameter
service.
"""

import json
import os
from pathlib import Path
import random
import shutil
import signal
import subprocess
import sys
import textwrap
import time
import uuid

import pytest
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import GetParameters
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor

from flexjoint_ros.ros import transport

pytestmark = [pytest.mark.slow, pytest.mark.graph]   # a colcon build; nodes from it

REPO = Path(__file__).resolve().parents[2]
PACKAGE = 'flexjoint_ros'
EXECUTABLES = [
    'plant_simulator',
    'encoder_quantizer',
    'axis_controller',
    'process_force',
    'observer',
    'bag_recorder',
    'flexjoint',
]
SOURCES = ['package.xml', 'setup.py', 'setup.cfg', 'resource', PACKAGE, 'config']
IGNORED = ('.venv', 'build', 'install', 'log', 'bags', '.git', '__pycache__', '*.egg-info')
VENV_BIN = Path(sys.prefix) / 'bin'
BUILD_TIMEOUT_S = 300.0
SERVICE_TIMEOUT_S = 20.0
CALL_TIMEOUT_S = 10.0
OBSERVER_A = 1234.5

# ros2pkg's get_executable_paths, as `ros2 run` uses it, after the index lookup.
RESOLVE = textwrap.dedent("""
    import json, os, sys
    from ament_index_python.packages import get_package_prefix, get_package_share_directory
    package = sys.argv[1]
    prefix = get_package_prefix(package)
    base = os.path.join(prefix, 'lib', package)
    executables = []
    for dirpath, dirnames, filenames in os.walk(base):
        dirnames[:] = [d for d in dirnames if not d.startswith('.')]
        for name in filenames:
            path = os.path.join(dirpath, name)
            if os.access(path, os.X_OK):
                executables.append(os.path.relpath(path, base))
    print(json.dumps({'prefix': prefix, 'share': get_package_share_directory(package),
                      'executables': sorted(executables)}))
""")

# Where the node's interpreter imports the package and its distribution from.
WHERE = textwrap.dedent("""
    import importlib.metadata, json
    import flexjoint_ros, flexjoint_ros.nodes.observer
    dist = importlib.metadata.distribution('flexjoint_ros')
    print(json.dumps({'package': flexjoint_ros.__file__,
                      'observer': flexjoint_ros.nodes.observer.__file__,
                      'distribution': str(dist.locate_file(''))}))
""")


def _tail(path, limit=6000):
    try:
        text = Path(path).read_text(errors='replace')
    except OSError as error:
        return f'<{path}: {error}>'
    return text if len(text) <= limit else '...' + text[-limit:]


def _colcon_logs(ws):
    latest = ws / 'log' / 'latest_build'
    parts = []
    for name in ('logger_all.log', PACKAGE + '/stdout_stderr.log', PACKAGE + '/command.log'):
        parts.append(f'--- log/latest_build/{name}\n{_tail(latest / name)}')
    return '\n'.join(parts)


def _base_env():
    env = dict(os.environ)
    env['PATH'] = os.pathsep.join([str(VENV_BIN), env.get('PATH', '')])
    # Neither the repository nor a sourced workspace may leak into what is checked here.
    for name in ('AMENT_PREFIX_PATH', 'COLCON_PREFIX_PATH', 'CMAKE_PREFIX_PATH'):
        env.pop(name, None)
    env['PYTHONPATH'] = os.pathsep.join(
        p for p in env.get('PYTHONPATH', '').split(os.pathsep)
        if p and Path(p).resolve() != REPO)
    return env


def _run_python(code, env, cwd, *args):
    result = subprocess.run([sys.executable, '-c', code, *args], env=env, cwd=cwd,
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, f'{code}\nstdout:\n{result.stdout}\nstderr:\n{result.stderr}'
    return json.loads(result.stdout.strip().splitlines()[-1])


def _shm_files():
    return set(Path('/dev/shm').glob('*fastrtps*'))


def _shm_in_use():
    """Return the /dev/shm paths some live process maps or holds open."""
    used = set()
    for proc in Path('/proc').iterdir():
        if not proc.name.isdigit():
            continue
        try:
            for line in (proc / 'maps').read_text().splitlines():
                if '/dev/shm/' in line:
                    used.add(line[line.index('/dev/shm/'):].removesuffix(' (deleted)'))
            for fd in (proc / 'fd').iterdir():
                target = os.readlink(fd)
                if target.startswith('/dev/shm/'):
                    used.add(target)
        except OSError:
            continue  # gone, or not ours to read
    return used


def _remove_stale_shm(before):
    """Remove the Fast DDS segments that appeared since ``before`` and nobody uses now."""
    used = _shm_in_use()
    for path in sorted(_shm_files() - before):
        # A segment's '_el' lock file and 'sem.<segment>_mutex' live as long as it does.
        owner = str(path.with_name(path.name.removeprefix('sem.')))
        owner = owner.removesuffix('_el').removesuffix('_mutex')
        if str(path) in used or owner in used:
            continue
        try:
            path.unlink()
        except FileNotFoundError:
            pass


def _stop(process):
    """SIGINT the process group, then SIGKILL it if still there after 5 s."""
    if process.poll() is not None:
        return
    try:
        os.killpg(process.pid, signal.SIGINT)
        process.wait(timeout=5)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        process.wait(timeout=5)
    except ProcessLookupError:
        process.wait(timeout=5)


@pytest.fixture(scope='module')
def workspace(tmp_path_factory):
    """Build a copy of the package with colcon; return the workspace directory."""
    ws = tmp_path_factory.mktemp('colcon') / 'ws'
    src = ws / 'src' / PACKAGE
    src.mkdir(parents=True)
    for name in SOURCES:
        source = REPO / name
        if source.is_dir():
            shutil.copytree(source, src / name, ignore=shutil.ignore_patterns(*IGNORED))
        else:
            shutil.copy2(source, src / name)
    command = [str(VENV_BIN / 'colcon'), 'build', '--base-paths', 'src',
               '--build-base', 'build', '--install-base', 'install']
    try:
        result = subprocess.run(command, cwd=ws, env=_base_env(), capture_output=True,
                                text=True, timeout=BUILD_TIMEOUT_S)
    except subprocess.TimeoutExpired as error:
        pytest.fail(f'colcon build took over {BUILD_TIMEOUT_S} s\n{error}\n{_colcon_logs(ws)}')
    assert result.returncode == 0, (
        f'colcon build failed ({result.returncode})\nstdout:\n{result.stdout}\n'
        f'stderr:\n{result.stderr}\n{_colcon_logs(ws)}')
    return ws


@pytest.fixture(scope='module')
def prefix(workspace):
    return workspace / 'install' / PACKAGE


@pytest.fixture(scope='module')
def site_packages(prefix):
    found = sorted(prefix.glob('lib/python3.*/site-packages'))
    assert len(found) == 1, f'one site-packages under {prefix}/lib, found {found}'
    assert (found[0] / PACKAGE / '__init__.py').is_file()
    return found[0]


@pytest.fixture(scope='module')
def resolved(workspace, prefix):
    env = _base_env()
    env['AMENT_PREFIX_PATH'] = str(prefix)
    return _run_python(RESOLVE, env, workspace.parent, PACKAGE)


@pytest.fixture(scope='module')
def node_env(workspace, prefix, site_packages):
    env = _base_env()
    env['AMENT_PREFIX_PATH'] = os.pathsep.join([str(prefix), sys.prefix])
    env['PYTHONPATH'] = os.pathsep.join(
        p for p in [str(site_packages), env['PYTHONPATH']] if p)
    env['ROS_DOMAIN_ID'] = str(random.randint(1, 101))
    env = transport.graph_environment(env)
    env['ROS_LOG_DIR'] = str(workspace.parent / 'ros_log')
    return env


def test_ament_index_gives_the_install_prefix(resolved, prefix):
    assert Path(resolved['prefix']) == prefix
    assert Path(resolved['share']) == prefix / 'share' / PACKAGE


@pytest.mark.parametrize('executable', EXECUTABLES)
def test_ros2_run_finds_the_executable(resolved, executable):
    assert executable in resolved['executables'], resolved['executables']
    path = Path(resolved['prefix']) / 'lib' / PACKAGE / executable
    assert path.is_file(), path
    assert os.access(path, os.X_OK), path


def test_share_directory_and_index_marker(prefix):
    share = prefix / 'share' / PACKAGE
    assert (share / 'package.xml').is_file()
    assert (prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / PACKAGE).is_file()
    installed = sorted(p.name for p in (share / 'config').glob('*.yaml'))
    assert installed, f'no config/*.yaml under {share}'
    assert installed == sorted(p.name for p in (REPO / 'config').glob('*.yaml'))


def test_node_imports_the_package_from_the_install_tree(workspace, node_env, site_packages):
    where = _run_python(WHERE, node_env, workspace.parent)
    for key in ('package', 'observer', 'distribution'):
        assert Path(where[key]).resolve().is_relative_to(site_packages), where


def test_observer_from_the_install_serves_its_parameter_file(workspace, prefix, node_env,
                                                              monkeypatch):
    share = prefix / 'share' / PACKAGE
    override = workspace.parent / 'observer_override.yaml'
    override.write_text(
        f'observer:\n  ros__parameters:\n    observer:\n      a: {OBSERVER_A}\n')
    command = [
        str(prefix / 'lib' / PACKAGE / 'observer'), '--ros-args',
        '--params-file', str(share / 'config' / 'robot.yaml'),
        '--params-file', str(share / 'config' / 'scenario_paper.yaml'),
        '--params-file', str(override),
    ]
    log = workspace.parent / 'observer.log'
    shm_before = _shm_files()
    with open(log, 'w') as output:
        process = subprocess.Popen(command, env=node_env, cwd=workspace.parent,
                                   stdout=output, stderr=subprocess.STDOUT,
                                   start_new_session=True)
    # rcl reads these at init: this side uses the graph's transport too.
    graph = transport.graph_environment()
    for key in ('RMW_IMPLEMENTATION', 'ROS_AUTOMATIC_DISCOVERY_RANGE',
                'FASTRTPS_DEFAULT_PROFILES_FILE'):
        monkeypatch.setenv(key, graph[key])
    for key in transport.CLEARED:
        monkeypatch.delenv(key, raising=False)
    context = Context()
    try:
        rclpy.init(context=context, domain_id=int(node_env['ROS_DOMAIN_ID']))
        node = rclpy.create_node('colcon_layout_' + uuid.uuid4().hex[:8], context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        try:
            client = node.create_client(GetParameters, '/observer/get_parameters')
            deadline = time.monotonic() + SERVICE_TIMEOUT_S
            while not client.wait_for_service(timeout_sec=0.25):
                assert process.poll() is None, (
                    f'observer exited with {process.returncode}:\n{_tail(log)}')
                assert time.monotonic() < deadline, (
                    f'no /observer/get_parameters within {SERVICE_TIMEOUT_S} s '
                    f'(ROS_DOMAIN_ID={node_env["ROS_DOMAIN_ID"]}):\n{_tail(log)}')
            future = client.call_async(GetParameters.Request(names=['observer.a']))
            executor.spin_until_future_complete(future, timeout_sec=CALL_TIMEOUT_S)
            assert future.done(), f'get_parameters gave no answer:\n{_tail(log)}'
            values = future.result().values
            node.destroy_client(client)
        finally:
            executor.remove_node(node)
            executor.shutdown()
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
        _stop(process)
        _remove_stale_shm(shm_before)
    assert len(values) == 1
    assert values[0].type == ParameterType.PARAMETER_DOUBLE, values[0]
    assert values[0].double_value == OBSERVER_A
