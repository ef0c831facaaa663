"""Small argument checks that raise ValueError naming the argument."""

from array import array
from dataclasses import fields
import math
from typing import Sequence


def pair(name: str, value, positive: bool = False, nonnegative: bool = False) -> tuple:
    """Return ``value`` as a tuple of two finite floats, or raise ValueError naming it."""
    if not isinstance(value, (list, tuple)) and not hasattr(value, '__array__'):
        raise ValueError(f'{name} must be a sequence of 2 numbers, got {value!r}')
    if any(isinstance(v, (str, bytes, bool)) for v in value):
        raise ValueError(f'{name} must be a sequence of 2 numbers, got {value!r}')
    try:
        items = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f'{name} must be a sequence of 2 numbers, got {value!r}') from None
    if len(items) != 2:
        raise ValueError(f'{name} must have 2 entries (one per axis), got {len(items)}')
    for v in items:
        if not math.isfinite(v):
            raise ValueError(f'{name} must be finite, got {value!r}')
        if positive and not v > 0.0:
            raise ValueError(f'{name} must be > 0, got {value!r}')
        if nonnegative and v < 0.0:
            raise ValueError(f'{name} must be >= 0, got {value!r}')
    return items


def scalar(name: str, value, positive: bool = False, nonnegative: bool = False,
           minimum: float = None, maximum: float = None) -> float:
    """Return ``value`` as a finite float within the bounds, or raise ValueError naming it."""
    if isinstance(value, (bool, str, bytes)):
        raise ValueError(f'{name} must be a number, got {value!r}')
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f'{name} must be a number, got {value!r}') from None
    if not math.isfinite(v):
        raise ValueError(f'{name} must be finite, got {value!r}')
    if positive and not v > 0.0:
        raise ValueError(f'{name} must be > 0, got {value!r}')
    if nonnegative and v < 0.0:
        raise ValueError(f'{name} must be >= 0, got {value!r}')
    if minimum is not None and v < minimum:
        raise ValueError(f'{name} must be >= {minimum}, got {value!r}')
    if maximum is not None and v > maximum:
        raise ValueError(f'{name} must be <= {maximum}, got {value!r}')
    return v


def choice(name: str, value: str, allowed: Sequence[str]) -> str:
    """Return ``value`` if it is one of ``allowed``, or raise ValueError naming it."""
    if value not in allowed:
        raise ValueError(f'{name} must be one of {list(allowed)}, got {value!r}')
    return value


# -- parameter metadata ------------------------------------------------------------------
# Each field of a core parameter dataclass says, in dataclasses.field(metadata=...), what it
# is and its valid range; ros/parameters.py makes the ROS descriptor (description, range)
# of it, and test_parameter_metadata.py holds the range equal to what validate() refuses.

def param(default, description: str, unit: str = '', minimum=None, maximum=None,
          above=None, step=None):
    """
    Return a dataclass field with its parameter metadata.

    ``minimum``/``maximum``: inclusive bounds; ``above``: an exclusive lower bound (the
    value must be > it, as ``positive=True``); ``step``: integer fields, the spacing of
    valid values from ``minimum``. For a pair, the bounds hold for each entry.
    """
    from dataclasses import field
    return field(default=default, metadata={
        'description': description, 'unit': unit, 'minimum': minimum, 'maximum': maximum,
        'above': above, 'step': step})


def describe(f) -> str:
    """Return one line for the field ``f``: its description, unit and valid range."""
    meta = f.metadata
    text = meta.get('description', f.name)
    if meta.get('unit'):
        text += f' [{meta["unit"]}]'
    low = f'> {meta["above"]:g}' if meta.get('above') is not None else (
        f'>= {meta["minimum"]:g}' if meta.get('minimum') is not None else None)
    high = f'<= {meta["maximum"]:g}' if meta.get('maximum') is not None else None
    rule = ', '.join(r for r in (low, high) if r)
    if rule:
        each = 'each entry ' if isinstance(f.default, tuple) else ''
        text += f' ({each}{rule})'
    return text


# -- building a parameter group from a dict ---------------------------------------------


class ParameterGroup:
    """
    Base of the core's parameter dataclasses: the one ``from_dict`` of all of them.

    A parameter dict (a file's, a node's, a bag's run_info) holds what YAML and ROS
    parameters can hold, so each field's declared type says how its value is taken
    (:func:`field_value`); then the dataclass's own ``validate()`` decides.
    """

    __slots__ = ()

    @classmethod
    def from_dict(cls, values: dict):
        """Build from a parameter dict, ignoring keys that are not fields, and validate."""
        return cls(**{f.name: field_value(f, values[f.name])
                      for f in fields(cls) if f.name in values}).validate()


def field_value(f, value):
    """
    Return ``value`` as the dataclass field ``f`` holds it.

    A ``tuple`` field (one entry per axis) takes any sequence as a tuple of floats, and
    an empty one as None where None is the default (a ROS parameter cannot be None); a
    ``float`` field takes an int as the same float. Anything else is left to
    ``validate()``, which names the field it refuses.
    """
    if f.type is tuple and _is_sequence(value):
        if len(value) == 0 and f.default is None:
            return None
        return tuple(float(v) for v in value)
    if f.type is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return value


def _is_sequence(value) -> bool:
    # a YAML list, a tuple, rclpy's array('d') of a double array, a numpy array
    return isinstance(value, (list, tuple, array)) or hasattr(value, '__array__')
