"""
Every parameter of every node: a description, and a range that is the core's own bound.

The nodes are built in process with the standard files; what ``ros2 param describe``
would show is read back with ``describe_parameters``. Every numeric parameter has a
range: a field without bounds has the finite numbers. For each range, the core's rule
(a dataclass group's validate() through from_dict, as the node builds it, or the
node-only parameters' table, core/node_settings.py) refuses a value just outside and
accepts the bound itself, or refuses it only by a rule that names another field (a
cross-field rule, e.g. omega_1 < omega_01); and a node given a node-only parameter just
outside its range stops with the one line naming it.
"""

from dataclasses import fields
import importlib
import math
import re
import sys

from conftest import node_cli_args
import pytest
from rcl_interfaces.msg import ParameterType
import rclpy
from rclpy.context import Context

from flexjoint_ros.core.controller import ControllerParams
from flexjoint_ros.core.correction import CorrectionParams
from flexjoint_ros.core.damping import DampingParams
from flexjoint_ros.core.excitation import ExcitationParams
from flexjoint_ros.core.fsw import FswParams
from flexjoint_ros.core.milling import MillingParams, Workpiece
from flexjoint_ros.core.node_settings import check_setting, NodeSettings
from flexjoint_ros.core.observer import ObserverParams
from flexjoint_ros.core.robot import RobotParams
from flexjoint_ros.core.scenario import Scenario
from flexjoint_ros.core.scene import SceneParams
from flexjoint_ros.core.timeouts import PlantTimeouts
from flexjoint_ros.core.trajectory import LinePath
from flexjoint_ros.param_files import NODE_NAMES
from flexjoint_ros.ros.parameters import ParameterError

GROUPS = {'robot': RobotParams, 'observer': ObserverParams, 'controller': ControllerParams,
          'correction': CorrectionParams, 'damping': DampingParams, 'path': LinePath,
          'milling': MillingParams, 'workpiece': Workpiece, 'fsw': FswParams,
          'excitation': ExcitationParams, 'visualizer': SceneParams, '': PlantTimeouts}
NUMERIC = {ParameterType.PARAMETER_DOUBLE, ParameterType.PARAMETER_INTEGER,
           ParameterType.PARAMETER_DOUBLE_ARRAY, ParameterType.PARAMETER_INTEGER_ARRAY}
INT64 = (-2 ** 63, 2 ** 63 - 1)
# the run-level parameters a node declares from a Scenario field: parameter -> field
SCENARIO_FIELDS = {'control_period_s': 'control_period_s', 'plant_substeps': 'plant_substeps',
                   'scenario.duration_s': 'duration_s', 'counts_per_rev': 'counts_per_rev',
                   'process_model': 'process_model',
                   'computation_delay_steps': 'computation_delay_steps',
                   'current_loop_bandwidth_rad_s': 'current_loop_bandwidth_rad_s'}


def _node(context, tmp_path, name, *extra):
    module = importlib.import_module(f'flexjoint_ros.nodes.{name}')
    cls = next(c for c in vars(module).values()
               if isinstance(c, type) and getattr(c, 'NODE_NAME', None) == name)
    args = node_cli_args(name)
    if name == 'bag_recorder':
        args += ['-p', f'bag_path:={tmp_path / "bag"}',
                 '-p', "topics:=['/clock:rosgraph_msgs/msg/Clock']"]
    args += [word for value in extra for word in ('-p', value)]
    return cls(context=context, use_global_arguments=False, cli_args=args)


@pytest.fixture(scope='module')
def described(tmp_path_factory):
    """{node: {parameter: (descriptor, type)}} of every node of the graph."""
    context = Context()
    rclpy.init(context=context)
    try:
        return _describe_all(context, tmp_path_factory)
    finally:
        rclpy.try_shutdown(context=context)


def _describe_all(context, tmp_path_factory) -> dict:
    out = {}
    for name in NODE_NAMES:
        node = _node(context, tmp_path_factory.mktemp(name), name)
        try:
            names = sorted(n for n in node.list_parameters([], 0).names if n != 'use_sim_time')
            descriptors = node.describe_parameters(names)
            out[name] = {n: (d, node.get_parameter(n).type_.value)
                         for n, d in zip(names, descriptors)}
        finally:
            getattr(node, 'close_bag', lambda: None)()
            node.destroy_node()
    return out


SETTINGS = {f.name for f in fields(NodeSettings)}


def _group_field(parameter: str):
    if parameter in SCENARIO_FIELDS:
        return Scenario, SCENARIO_FIELDS[parameter]
    if parameter in SETTINGS:
        return NodeSettings, parameter
    prefix, _, name = parameter.rpartition('.')
    cls = GROUPS.get(prefix)
    if cls is None or name not in {f.name for f in fields(cls)}:
        return None, None
    return cls, name


def _verdict(cls, name, value):
    """None if from_dict accepts ``name = value`` (others at defaults), else the reason."""
    if cls is NodeSettings:
        try:
            check_setting(name, value)
        except ValueError as error:
            return str(error)
        return None
    default = cls()
    values = {f.name: getattr(default, f.name) for f in fields(cls)}
    old = values[name]
    if isinstance(old, tuple):
        values[name] = (value,) + old[1:]
    elif next(f for f in fields(cls) if f.name == name).type is tuple:
        values[name] = (value, value)             # a pair whose default is None
    else:
        values[name] = value
    try:
        if cls is Scenario:
            Scenario(**values).validate()
        else:
            cls.from_dict(values)
    except (ValueError, TypeError) as error:
        return str(error)
    return None


def test_every_parameter_has_a_description(described):
    bare = [(node, p) for node, params in described.items() for p, (d, _) in params.items()
            if not d.description.strip() or d.description.strip() == p.rpartition('.')[2]]
    assert bare == []


def test_every_numeric_parameter_of_every_node_has_a_range_from_the_core(described):
    """Every numeric parameter: a range, from a core field (a group's, or the node-only table)."""
    checked = 0
    for node, params in described.items():
        for parameter, (descriptor, ptype) in params.items():
            if ptype not in NUMERIC:
                continue
            cls, name = _group_field(parameter)
            assert cls is not None, f'{node}: {parameter} has no core field (node_settings)'
            assert len(descriptor.floating_point_range) + len(descriptor.integer_range) == 1, (
                node, parameter)
            meta = _field(cls, name).metadata
            if not any(meta.get(k) is not None for k in ('minimum', 'maximum', 'above')):
                # unbounded: the finite numbers (the core refuses inf and nan)
                (span,) = list(descriptor.floating_point_range) or descriptor.integer_range
                assert (span.from_value, span.to_value) in (
                    (-sys.float_info.max, sys.float_info.max), INT64), (node, parameter)
            checked += 1
    assert checked > 60


def test_descriptor_ranges_are_the_cores_validation_bounds(described):
    """Just outside each range the core refuses (naming the field); at the bound it accepts."""
    checked = set()
    for node, params in described.items():
        for parameter, (descriptor, _) in params.items():
            cls, name = _group_field(parameter)
            ranges = list(descriptor.floating_point_range) + list(descriptor.integer_range)
            if cls is None or not ranges:
                continue
            (span,) = ranges
            integer = bool(descriptor.integer_range)
            low, high = span.from_value, span.to_value
            outside, inside = [], [low, high]
            if integer:
                outside += [v for v in (low - 1, high + 1) if INT64[0] <= v <= INT64[1]]
                if span.step > 1:
                    outside.append(low + 1)          # between two valid values
                inside = [v for v in inside if INT64[0] < v < INT64[1]]
            else:
                outside += [math.nextafter(low, -math.inf), math.nextafter(high, math.inf)]
                # a side at the largest float is no bound of the core's: only the finite
                # rule (inf, just outside, refused) is its; its edge is not a valid value
                inside = [v for v in inside if abs(v) < sys.float_info.max]
            for value in outside:
                reason = _verdict(cls, name, value)
                assert reason is not None and name in reason, (node, parameter, value, reason)
            # a cross-field rule names the other field (every such name is long: no 'a', 'G')
            others = [re.compile(rf'\b{f.name}\b') for f in fields(cls)
                      if f.name != name and len(f.name) > 2]
            for value in inside:
                reason = _verdict(cls, name, value)
                assert reason is None or any(o.search(reason) for o in others), (
                    node, parameter, value, reason)
            checked.add(parameter)
    # every numeric field of every group, and of the node-only table, reached some node
    expected = {f'{prefix}.{f.name}' if prefix else f.name for prefix, cls in GROUPS.items()
                for f in fields(cls) if _numeric(f)}
    expected |= {p for p, name in SCENARIO_FIELDS.items() if _numeric(_field(Scenario, name))}
    expected |= {f.name for f in fields(NodeSettings) if _numeric(f)}
    assert checked == expected


def _numeric(f) -> bool:
    sample = f.default[0] if isinstance(f.default, tuple) else f.default
    return sample is None or not isinstance(sample, (str, bool))


def _just_outside(descriptor) -> list:
    """Return the values just outside a descriptor's range that a parameter can hold."""
    (span,) = list(descriptor.floating_point_range) + list(descriptor.integer_range)
    if descriptor.integer_range:
        return [v for v in (span.from_value - 1, span.to_value + 1) if INT64[0] <= v <= INT64[1]]
    return [v for v in (math.nextafter(span.from_value, -math.inf),
                        math.nextafter(span.to_value, math.inf)) if math.isfinite(v)]


def _yaml(value) -> str:
    """
    Return ``value`` as rcl's ``-p`` reads it back (a float with a dot: YAML 1.1).

    rcl takes a subnormal (strtod's ERANGE) for a string: the next float below 0 is
    given as the smallest normal one below 0 instead.
    """
    if isinstance(value, int):
        return str(value)
    if 0.0 < abs(value) < sys.float_info.min:
        value = math.copysign(sys.float_info.min, value)
    return f'{value:.17e}'


NODE_ONLY = sorted({f.name for f in fields(NodeSettings) if _numeric(f)})


@pytest.mark.parametrize('parameter', NODE_ONLY)
def test_a_node_refuses_a_node_only_parameter_just_outside_its_range(described, tmp_path,
                                                                     parameter):
    """Each node that declares it stops at start with one line naming it, in the core's words."""
    context = Context()
    rclpy.init(context=context)
    tried = 0
    try:
        for name, params in described.items():
            if parameter not in params:
                continue
            for value in _just_outside(params[parameter][0]):
                with pytest.raises(ParameterError) as refused:
                    node = _node(context, tmp_path / f'{name}_{tried}', name,
                                 f'{parameter}:={_yaml(value)}')
                    getattr(node, 'close_bag', lambda: None)()
                    node.destroy_node()
                message = str(refused.value)
                assert message.startswith(f'parameter {parameter!r}: {parameter} must be'), (
                    name, value, message)
                assert '\n' not in message
                tried += 1
    finally:
        rclpy.try_shutdown(context=context)
    assert tried >= 1


def _field(cls, name):
    return next(f for f in fields(cls) if f.name == name)


def test_the_recorders_chunk_size_bounds_are_the_bag_writers():
    from flexjoint_ros.bag.writer import DEFAULT_CHUNK_SIZE_BYTES, MAX_CHUNK_SIZE_BYTES
    from flexjoint_ros.core.node_settings import CHUNK_SIZE_BYTES
    assert CHUNK_SIZE_BYTES[0] == DEFAULT_CHUNK_SIZE_BYTES
    assert CHUNK_SIZE_BYTES[2] == MAX_CHUNK_SIZE_BYTES
