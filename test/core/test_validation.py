"""The one from_dict of the core's parameter groups: what a parameter dict holds, as fields."""

from dataclasses import fields, is_dataclass
import importlib
import pkgutil

import pytest

import flexjoint_ros.core as core
from flexjoint_ros.core.controller import ControllerParams
from flexjoint_ros.core.correction import CorrectionParams
from flexjoint_ros.core.robot import RobotParams
from flexjoint_ros.core.scenario import Scenario
from flexjoint_ros.core.validation import ParameterGroup


def _groups() -> list:
    """Return every core dataclass with a from_dict: the parameter groups."""
    found = set()
    for info in pkgutil.iter_modules(core.__path__, core.__name__ + '.'):
        for value in vars(importlib.import_module(info.name)).values():
            if isinstance(value, type) and is_dataclass(value) and hasattr(value, 'from_dict'):
                found.add(value)
    return sorted(found, key=lambda cls: cls.__name__)


GROUPS = _groups()


def test_every_group_shares_one_from_dict():
    names = [cls.__name__ for cls in GROUPS]
    assert names == ['ControllerParams', 'CorrectionParams', 'DampingParams',
                     'ExcitationParams', 'FswParams', 'LinePath', 'MillingParams',
                     'ObserverParams', 'PlantTimeouts', 'RobotParams', 'SceneParams',
                     'Workpiece']
    assert all(cls.from_dict.__func__ is ParameterGroup.from_dict.__func__ for cls in GROUPS)
    assert Scenario not in GROUPS             # built from the groups, not from one dict


def _as_ros_parameters(instance) -> dict:
    """Return the values as a YAML file or a ROS node holds them: lists, [] for None, ints."""
    out = {'not_a_field': 1.0}
    for f in fields(instance):
        value = getattr(instance, f.name)
        if isinstance(value, tuple):
            value = [int(v) if float(v).is_integer() else v for v in value]
        elif value is None:
            value = []
        elif isinstance(value, float) and value.is_integer():
            value = int(value)
        out[f.name] = value
    return out


@pytest.mark.parametrize('cls', GROUPS, ids=lambda cls: cls.__name__)
def test_the_parameter_form_of_the_defaults_builds_the_defaults(cls):
    default = cls()
    built = cls.from_dict(_as_ros_parameters(default))
    assert built == default
    # the same types too: a float field holds a float, a pair a tuple of floats
    for f in fields(cls):
        got, want = getattr(built, f.name), getattr(default, f.name)
        assert type(got) is type(want), f.name
        if isinstance(want, tuple):
            assert all(type(v) is float for v in got), f.name


def test_an_empty_list_is_none_only_where_none_is_the_default():
    assert RobotParams.from_dict({'link_inertia_kg_m2': []}).link_inertia_kg_m2 is None
    assert RobotParams.from_dict({'link_inertia_kg_m2': [0.1, 0.2]}).link_inertia_kg_m2 == (
        0.1, 0.2)
    with pytest.raises(ValueError, match='link_lengths_m must have 2 entries'):
        RobotParams.from_dict({'link_lengths_m': []})


@pytest.mark.parametrize('cls, values, message', [
    (CorrectionParams, {'blend_s': True}, 'blend_s must be a number'),
    (ControllerParams, {'velocity_damping_ratio': 'fast'},
     'velocity_damping_ratio must be a sequence of 2 numbers'),
    (ControllerParams, {'velocity_damping_ratio': 1.0},
     'velocity_damping_ratio must be a sequence of 2 numbers'),
    (RobotParams, {'spindle_mass_kg': float('nan')}, 'spindle_mass_kg must be finite'),
])
def test_what_no_field_type_takes_is_refused_by_validate_naming_the_field(cls, values,
                                                                          message):
    with pytest.raises(ValueError, match=message):
        cls.from_dict(values)
