"""
Shared fixtures of the node tests, in rclpy's own test style.

Every test gets a private ``rclpy.context.Context`` (init / try_shutdown), a
local SingleThreadedExecutor on it, a factory that builds graph nodes
in-process from the config files, and a probe node that publishes and
collects messages. Nothing is spun in the background: a test spins the
executor itself until a condition holds or a timeout passes.
"""

from pathlib import Path
import time
import uuid

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor

from flexjoint_ros.ros import qos, runtime_changes

REPO = Path(__file__).resolve().parents[2]
CONFIG = REPO / 'config'
TIMEOUT_S = 5.0


def parameter_files(node_name: str) -> list:
    """Return the files a node loads, in order: robot, scenario, its own file (if any)."""
    files = [CONFIG / 'robot.yaml', CONFIG / 'scenario_paper.yaml']
    own = CONFIG / f'{node_name}.yaml'
    if own.exists():
        files.append(own)
    return files


def node_cli_args(node_name: str, *overrides: str) -> list:
    """
    Return ``--ros-args`` with the node's parameter files and ``-p`` overrides.

    Each override is given for the node (``-p node:name:=value``): a plain
    ``-p name:=value`` belongs to ``/**`` and rclpy applies the node's own
    section of a parameter file after ``/**`` (robot.yaml opens it), so it
    would not override a value of ``config/<node>.yaml``.
    """
    args = ['--ros-args']
    for path in parameter_files(node_name):
        args += ['--params-file', str(path)]
    for override in overrides:
        args += ['-p', f'{node_name}:{override}']
    return args


def spin_until(executor, condition, timeout_s: float = TIMEOUT_S) -> bool:
    """Spin ``executor`` until ``condition()`` is true; False if ``timeout_s`` passes first."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            return False
        executor.spin_once(timeout_sec=0.01)
    return True


def spin_for(executor, duration_s: float) -> None:
    """Spin ``executor`` for ``duration_s`` of wall time."""
    spin_until(executor, lambda: False, duration_s)


class Probe:
    """The test's own node: publishers into the node under test and inboxes of its output."""

    def __init__(self, context, executor):
        self.node = rclpy.create_node('probe_' + uuid.uuid4().hex[:8], context=context)
        executor.add_node(self.node)

    def publisher(self, msg_type, topic: str, qos_profile=qos.DEEP):
        return self.node.create_publisher(msg_type, topic, qos_profile)

    def inbox(self, msg_type, topic: str, qos_profile=qos.DEEP) -> list:
        """Subscribe ``topic``; return the list every received message is appended to."""
        received = []
        self.node.create_subscription(msg_type, topic, received.append, qos_profile)
        return received


@pytest.fixture
def context():
    ctx = Context()
    rclpy.init(context=ctx)
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)


@pytest.fixture
def executor(context):
    ex = SingleThreadedExecutor(context=context)
    try:
        yield ex
    finally:
        ex.shutdown()


@pytest.fixture
def make_node(context, executor):
    """Build a node class in-process with its config files and ``-p`` overrides; spin it."""
    created = []

    def make(node_class, *overrides: str):
        node = node_class(context=context, use_global_arguments=False,
                          cli_args=node_cli_args(node_class.NODE_NAME, *overrides))
        # as ros.spin.main_for: retunes refused for the run, or each recorded
        runtime_changes.guard(node)
        created.append(node)
        executor.add_node(node)
        return node

    yield make
    for node in created:
        executor.remove_node(node)
        node.destroy_node()


@pytest.fixture
def probe(context, executor):
    p = Probe(context, executor)
    yield p
    executor.remove_node(p.node)
    p.node.destroy_node()
