"""
Parameter declaration from one schema, start-up validation and runtime updates.

Every node declares its parameters here, with a descriptor (description with
units, valid range, read-only for structure) made from the core dataclasses'
field metadata (core/validation.param), validates them across fields through the
core's dataclasses, and refuses a bad runtime update with the reason the core
gives. ``ros2 param describe`` shows the description and the range; for arrays
rclpy does not apply a range, the core's validation does (for every entry).
"""

from dataclasses import fields, is_dataclass
import math
import sys

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterException,
)

from ..core import validation as check
from ..core.node_settings import check_setting, setting_field


class ParameterError(ValueError):
    """A parameter that stops the node at start; the message names it and the rule."""


class _OutOfRangeError(ParameterError):
    """An override outside its descriptor's range, refused by rclpy at declaration."""


def _ros_value(value):
    """Return a dataclass default as a value rclpy can type (tuple to list, None to [])."""
    if value is None:
        return []
    if isinstance(value, tuple):
        return list(value)
    return value


def ranges(f) -> dict:
    """
    Return the ``floating_point_range`` or ``integer_range`` of a field (none: no number).

    ROS ranges are inclusive: an exclusive lower bound (``above``, the core's "> 0")
    becomes the next float up, so the bound itself is outside the range, as in the core.
    A missing side is the largest finite value: every number the core takes must be
    finite (validation.scalar, .pair), so a field without bounds still has a range,
    the finite numbers (the int64 ones for an integer), and ``ros2 param describe``
    says so for every numeric parameter.
    """
    meta = f.metadata
    low, high = meta.get('minimum'), meta.get('maximum')
    if meta.get('above') is not None:
        low = math.nextafter(float(meta['above']), math.inf)
    sample = f.default[0] if isinstance(f.default, tuple) else f.default
    if isinstance(sample, (str, bool)):
        return {}
    if isinstance(sample, int) and not isinstance(sample, bool):
        return {'integer_range': [IntegerRange(
            from_value=int(low) if low is not None else -2 ** 63,
            to_value=int(high) if high is not None else 2 ** 63 - 1,
            step=int(meta.get('step') or 0))]}
    return {'floating_point_range': [FloatingPointRange(
        from_value=float(low) if low is not None else -sys.float_info.max,
        to_value=float(high) if high is not None else sys.float_info.max)]}


def descriptor_of(f, read_only: bool = False) -> ParameterDescriptor:
    """Return the ParameterDescriptor of a core dataclass field: description, unit, range."""
    value = _ros_value(f.default)
    return ParameterDescriptor(description=check.describe(f), read_only=read_only,
                               dynamic_typing=isinstance(value, list) and not value, **ranges(f))


def refused_override(node, name: str, default, descriptor: ParameterDescriptor):
    """
    Return the override of ``name`` that rclpy's range check refused at its declaration.

    rclpy keeps a node's overrides private. A refused declaration declares nothing, so
    declaring the parameter again with the same descriptor less its range takes the
    override as its value, through the public API; the core then says why it is
    refused, in its words. Only for a node about to stop on that parameter.
    """
    loose = ParameterDescriptor(description=descriptor.description,
                                read_only=descriptor.read_only,
                                dynamic_typing=descriptor.dynamic_typing)
    return node.declare_parameter(name, _ros_value(default), loose).value


def scenario_field(name: str):
    """Return the field ``name`` of core.scenario.Scenario (a run-level node parameter)."""
    from ..core.scenario import Scenario
    return next(f for f in fields(Scenario) if f.name == name)


def declare_scenario_field(node, parameter: str, field_name: str, read_only: bool = True):
    """Declare a run-level parameter with the descriptor of its Scenario field."""
    f = scenario_field(field_name)
    return declare(node, parameter, f.default, None, read_only, descriptor_of(f, read_only))


def declare_setting(node, name: str, read_only: bool = True):
    """
    Declare a node-only parameter from its row of core.node_settings; return it checked.

    The descriptor (description, range) and the check are the same field's, so a value
    rclpy's range refuses is refused in the core's words, like every other refusal.
    """
    f = setting_field(name)
    descriptor = descriptor_of(f, read_only)
    try:
        value = declare(node, name, f.default, None, read_only, descriptor)
    except _OutOfRangeError:
        _check_setting(name, refused_override(node, name, f.default, descriptor))
        raise
    return _check_setting(name, value)


def _check_setting(name: str, value):
    try:
        return check_setting(name, value)
    except ValueError as error:
        raise ParameterError(f'parameter {name!r}: {error}') from None


def declare(node, name: str, default, description: str, read_only: bool = False,
            descriptor: ParameterDescriptor = None):
    """Declare one parameter; a type clash with an override becomes a ParameterError."""
    value = _ros_value(default)
    # An empty default ([]) gives rclpy no element type to infer (it would take a byte
    # array and refuse every real value): let the parameter files type it.
    if descriptor is None:
        descriptor = ParameterDescriptor(description=description, read_only=read_only,
                                         dynamic_typing=isinstance(value, list) and not value)
    try:
        declared = node.declare_parameter(name, value, descriptor).value
    except InvalidParameterValueException as error:
        # rclpy's range check refused an override (declare_dataclass says the core's words)
        raise _OutOfRangeError(f'parameter {name!r}: {error}') from None
    except (InvalidParameterTypeException, ParameterException) as error:
        raise ParameterError(f'parameter {name!r}: {error}') from None
    if declared is None and isinstance(value, list):
        # rcl cannot type an empty list override (`-p name:=[]`): it arrives unset.
        return []
    return declared


def declare_dataclass(node, prefix: str, instance, read_only: bool = False) -> dict:
    """Declare every field of a core dataclass as ``prefix.field``; return {field: value}."""
    assert is_dataclass(instance)
    values = {}
    for f in fields(instance):
        name = f'{prefix}.{f.name}'
        default, descriptor = getattr(instance, f.name), descriptor_of(f, read_only)
        try:
            values[f.name] = declare(node, name, default, None, read_only, descriptor)
        except _OutOfRangeError:
            # the descriptor range is the core's bound (test_parameter_ranges.py): the
            # core refuses the same value, and says why in the words of every other refusal
            given = refused_override(node, name, default, descriptor)
            try:
                type(instance).from_dict({**{g.name: getattr(instance, g.name)
                                             for g in fields(instance)}, f.name: given})
            except (ValueError, TypeError) as error:
                raise ParameterError(f'parameter group {prefix!r}: {error}') from None
            raise
    return values


def build(prefix: str, cls, values: dict):
    """Build and validate a core dataclass; ValueError becomes a ParameterError naming it."""
    try:
        return cls.from_dict(values)
    except (ValueError, TypeError) as error:
        raise ParameterError(f'parameter group {prefix!r}: {error}') from None


class RuntimeUpdates:
    """
    Validate runtime changes of the tunable groups and apply them between steps.

    ``groups`` maps a prefix to (dataclass, apply_fn) or (dataclass, apply_fn,
    check_fn). A change is accepted only if the whole group, with the change,
    passes the dataclass's validation (and ``check_fn(new_instance)``, which
    raises ValueError for a change valid at start but not at runtime);
    ``apply_fn(new_instance)`` then takes effect from the next step (callbacks
    run between steps on a single-threaded executor). Read-only parameters are
    refused by rclpy itself. Every accepted change of a node, these and any other,
    is recorded by ros/runtime_changes.py.
    """

    def __init__(self, node, groups: dict):
        self.node = node
        self.groups = groups
        node.add_on_set_parameters_callback(self._on_set)

    def _on_set(self, params) -> SetParametersResult:
        staged = {}
        for param in params:
            prefix, _, field = param.name.rpartition('.')
            if prefix not in self.groups:
                continue
            cls = self.groups[prefix][0]
            if prefix not in staged:
                staged[prefix] = {f.name: self.node.get_parameter(f'{prefix}.{f.name}').value
                                  for f in fields(cls)}
            staged[prefix][field] = param.value
        built = {}
        for prefix, values in staged.items():
            cls, check = self.groups[prefix][0], self.groups[prefix][2:]
            try:
                built[prefix] = cls.from_dict(values)
                if check:
                    check[0](built[prefix])
            except (ValueError, TypeError) as error:
                return SetParametersResult(successful=False, reason=str(error))
        for prefix, instance in built.items():
            self.groups[prefix][1](instance)
            self.node.get_logger().info(f'{prefix}.* updated; applies from the next step')
        return SetParametersResult(successful=True)
