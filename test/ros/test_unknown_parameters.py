"""
The unknown-name rule on nodes built in-process: what is refused, what is let through.

The shared files (robot.yaml and the scenario, under ``/**``) carry names that
only some nodes declare; every node of the graph must accept them with the
standard files, and refuse a name of its own that it does not declare.
"""

import importlib

from conftest import node_cli_args, parameter_files
import pytest

from flexjoint_ros.param_files import load_parameter_files, NODE_NAMES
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


@pytest.mark.parametrize('section, scope', [
    ('/**', 'shared'), ('observer', None), ('/observer', None), ('/**/observer', 'node'),
    ('/robot1/observer', 'node'), ('/robot2/observer', None), ('/*/observer', 'node'),
])
def test_sections_of_a_namespaced_node_are_matched_like_rcl(section, scope):
    assert section_scope(section, 'observer', '/robot1/observer') == scope


@pytest.mark.parametrize('name', NODE_NAMES)
def test_every_node_takes_its_own_file_in_a_namespace(context, tmp_path, name):
    """The config files' ``/**/<node>`` sections reach the node under ``-r __ns:=``."""
    args = node_cli_args(name) + ['-r', '__ns:=/robot1']
    if name == 'bag_recorder':
        args += recorder_args(tmp_path)
    node = build(context, name, args)
    try:
        assert node.get_fully_qualified_name() == f'/robot1/{name}'
        refuse_unknown_parameters(node, args)   # must not raise
        expected = load_parameter_files(parameter_files(name), name)
        declared = node.get_parameters_by_prefix('')
        given = {k: v for k, v in expected.items() if k in declared}
        assert given, 'the standard files give this node nothing'
        values = {k: declared[k].value for k in given}
        assert {k: v if isinstance(v, (str, bool, int, float)) else list(v)
                for k, v in values.items()} == given
    finally:
        getattr(node, 'close_bag', lambda: None)()
        node.destroy_node()


def test_a_bare_section_that_misses_a_namespaced_node_is_refused(context, tmp_path):
    own = tmp_path / 'observer.yaml'
    own.write_text('observer:\n  ros__parameters:\n    observer:\n      a: 1500.0\n')
    args = node_cli_args('observer') + ['--params-file', str(own), '-r', '__ns:=/robot1']
    node = build(context, 'observer', args)
    try:
        with pytest.raises(ParameterError, match=r"'observer' addresses /observer, not this "
                           r"node /robot1/observer.*'/\*\*/observer'"):
            refuse_unknown_parameters(node, args)
    finally:
        node.destroy_node()


@pytest.mark.parametrize('namespace', [[], ['-r', '__ns:=/robot1']])
def test_a_plain_override_of_a_name_the_nodes_own_file_sets_is_refused(context, namespace):
    # a user starting the observer by hand with the README's files and -p observer.a:=..
    args = node_cli_args('observer') + ['-p', 'observer.a:=1500.0'] + namespace
    node = build(context, 'observer', args)
    try:
        # rcl applied config/observer.yaml's /**/observer section over the /** -p
        assert node.get_parameter('observer.a').value == 2000.0
        with pytest.raises(ParameterError, match=r"-p observer.a:=1500.0: does not apply: "
                           r".*observer.yaml sets 'observer.a'.*'/\*\*/observer'"):
            refuse_unknown_parameters(node, args)
    finally:
        node.destroy_node()
