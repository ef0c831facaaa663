"""
The unknown-name rule on nodes built in-process: what is refused, what is let through.

The shared files (robot.yaml and the scenario, under ``/**``) carry names that
only some nodes declare; every node of the graph must accept them with the
standard files, and refuse a name of its own that it does not declare.
"""

import importlib

from conftest import node_cli_args
import pytest

from flexjoint_ros.core.scenario import NODE_NAMES
from flexjoint_ros.ros.parameter_check import refuse_unknown_parameters, section_scope
from flexjoint_ros.ros.parameters import ParameterError


def node_class(name: str):
    module = importlib.import_module(f'flexjoint_ros.nodes.{name}')
    return next(c for c in vars(module).values()
                if isinstance(c, type) and getattr(c, 'NODE_NAME', None) == name)


def build(context, name: str, args: list):
    return node_class(name)(context=context, use_global_arguments=False, cli_args=args)


def recorder_args(tmp_path) -> list:
    return ['-p', f'bag_path:={tmp_path / "bag"}',
            '-p', "topics:=['/clock:rosgraph_msgs/msg/Clock']"]


@pytest.mark.parametrize('name', NODE_NAMES)
def test_every_node_accepts_the_standard_files(context, tmp_path, name):
    args = node_cli_args(name)
    if name == 'bag_recorder':
        args += recorder_args(tmp_path)
    node = build(context, name, args)
    try:
        refuse_unknown_parameters(node, args)   # must not raise
    finally:
        getattr(node, 'close_bag', lambda: None)()
        node.destroy_node()


@pytest.mark.parametrize('name, given', [
    ('observer', 'observer.aa:=1.0'),              # under a prefix the node declares
    ('plant_simulator', 'scenario.nmae:=x'),
    ('encoder_quantizer', 'encoder_quantizer:counts_per_rv:=10'),   # addressed by name
    ('axis_controller', 'axis_controller:wait_for_estimat:=true'),
])
def test_a_name_of_the_nodes_own_is_refused(context, name, given):
    args = node_cli_args(name) + ['-p', given]
    node = build(context, name, args)
    try:
        with pytest.raises(ParameterError, match=given.split(':=')[0].rsplit(':', 1)[-1]):
            refuse_unknown_parameters(node, args)
    finally:
        node.destroy_node()


@pytest.mark.parametrize('name, given', [
    ('observer', 'milling.tooth:=4'),              # process_force's group: not the observer's
    ('observer', 'plant_substeps:=2'),             # a top-level name of another node
    ('observer', 'plant_simulator:reply_timout_s:=1.0'),   # a section of another node
])
def test_names_of_other_nodes_are_let_through(context, name, given):
    args = node_cli_args(name) + ['-p', given]
    node = build(context, name, args)
    try:
        refuse_unknown_parameters(node, args)   # must not raise
    finally:
        node.destroy_node()


@pytest.mark.parametrize('section, scope', [
    ('/**', 'shared'), ('/*', 'shared'), ('observer', 'node'), ('/observer', 'node'),
    ('/**/observer', 'node'), ('plant_simulator', None), ('/robot1/observer', None),
])
def test_sections_are_matched_like_rcl(section, scope):
    assert section_scope(section, 'observer', '/observer') == scope
