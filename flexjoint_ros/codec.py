"""
The graph's messages as plain CDR, and their checks, with no rclpy: the one codec module.

Wire format (ROS 2 Jazzy, XCDR1 plain CDR): a 4-byte encapsulation header (``00 01 00
00``, little-endian); every primitive aligned to its own size counted from the byte after
that header; a string is a uint32 length counting its NUL, the bytes and the NUL; a
sequence is a uint32 count and the elements, aligned only when there is one. Padding is
not zeroed by every serializer, and rclpy may add trailing bytes: nothing here depends
on either. A Header's stamp (and a Clock's value) is the (int32 sec, uint32 nanosec) at
byte 4: :func:`stamp_ns` is the one parser of it (:func:`stamps_ns` its batch form).

The layout description (:class:`Layout`, :func:`joint_state_layout`) tells the graph's
fast codecs (``ros/wire.py``) how to pack a message and the bag reader where a recorded
message's values are, so that it decodes a topic with numpy. :class:`MessageError` and
the checks of a decoded JointState or WrenchStamped (:func:`check_joint_state`,
:func:`check_wrench`) are shared by the fast codecs and the rclpy message readers
(``ros/convert.py``). The bag package, the nodes and the ROS layer import this module;
it imports none of them and no rclpy.
"""

from dataclasses import dataclass
import math
from operator import itemgetter
import struct

import numpy as np

from .core.timebase import NS_PER_S

ENCAPSULATION = b'\x00\x01\x00\x00'     # little-endian plain CDR, no options
ENCAPSULATION_SIZE = 4
STAMP_OFFSET = ENCAPSULATION_SIZE
_STAMP = {1: struct.Struct('<iI'), 0: struct.Struct('>iI')}   # by the byte-order flag


class MessageError(ValueError):
    """A received message that must not reach the physics; ``reason`` names the fault."""

    def __init__(self, reason: str):
        super().__init__(reason)
        self.reason = reason


def stamp_of(sec, nanosec):
    """Integer nanoseconds of a builtin_interfaces/Time (ints or numpy int64 arrays)."""
    return sec * NS_PER_S + nanosec


def stamp_ns(data, offset: int = STAMP_OFFSET) -> int:
    """
    Integer nanoseconds of the Time that opens a message (a Header's stamp, a Clock's value).

    Only the 8 bytes at ``offset`` (default: right after the encapsulation header) are
    read; ValueError for bytes that are too short or not plain CDR.
    """
    if len(data) < offset + 8 or data[0] != 0 or data[1] not in _STAMP:
        raise ValueError(f'not a stamped plain CDR message ({len(data)} bytes, '
                         f'encapsulation 0x{bytes(data[:2]).hex()})')
    sec, nanosec = _STAMP[data[1]].unpack_from(data, offset)
    return stamp_of(sec, nanosec)


# A message that opens with a sequence of stamped messages (visualization_msgs/MarkerArray):
# the first element's Header follows the sequence's 4-byte length.
FIRST_ELEMENT_STAMP_OFFSET = STAMP_OFFSET + 4


def first_element_stamp_ns(data):
    """Return the stamp of the first element of a leading sequence, or None if it is empty."""
    if len(data) >= STAMP_OFFSET + 4 and data[0] == 0 and data[1] in _STAMP:
        order = '<' if data[1] == 1 else '>'
        if struct.unpack_from(order + 'I', data, STAMP_OFFSET)[0] == 0:
            return None
    return stamp_ns(data, FIRST_ELEMENT_STAMP_OFFSET)


def stamps_ns(rows: np.ndarray) -> np.ndarray:
    """:func:`stamp_ns` of every row of an (n, size) uint8 array of little-endian messages."""
    at = STAMP_OFFSET
    sec = np.ascontiguousarray(rows[:, at:at + 4]).view('<i4').reshape(-1).astype(np.int64)
    nanosec = np.ascontiguousarray(rows[:, at + 4:at + 8]).view('<u4').reshape(-1)
    return stamp_of(sec, nanosec.astype(np.int64))


@dataclass(frozen=True)
class Layout:
    """
    Where a message's values sit in its bytes.

    Two messages of the same ``size`` whose bytes agree at every ``fixed`` range (the
    encapsulation kind, lengths, counts, string contents; never padding) have their values
    at the same offsets. ``arrays`` maps a field name to ``(offset, count)`` of its float64
    values (offset -1 when count is 0). The stamp is at ``STAMP_OFFSET``.
    """

    size: int
    fixed: tuple
    arrays: dict


class LayoutBuilder:
    """
    Builds the struct format of a fixed-layout message, field by field.

    Alignment counts from the byte after the encapsulation header (CDR); padding is
    ``x`` (zero when packed, skipped when unpacked). ``fixed`` collects the indices and
    values of the unpacked items that identify the layout (string lengths and bytes,
    sequence counts), ``ranges`` their byte ranges and ``arrays`` each float64 field's
    ``(byte offset, count)``.
    """

    def __init__(self):
        self.format = '<4s'
        self.offset = 0                     # bytes after the encapsulation header
        self.items = 1
        self.fixed = []
        self.ranges = [(0, 2)]              # the encapsulation kind; not its options
        self.arrays = {}

    def _align(self, size: int) -> None:
        pad = -self.offset % size
        self.format += 'x' * pad
        self.offset += pad

    def _take(self, nbytes: int) -> tuple:
        start = ENCAPSULATION_SIZE + self.offset
        self.offset += nbytes
        return start, start + nbytes

    def stamp(self) -> None:
        self.format += 'iI'
        self._take(8)
        self.items += 2

    def uint32(self, value: int) -> None:
        self._align(4)
        self.format += 'I'
        self.fixed.append((self.items, value))
        self.ranges.append(self._take(4))
        self.items += 1

    def string(self, text: str) -> None:
        raw = text.encode('utf-8') + b'\x00'
        self.uint32(len(raw))
        self.format += f'{len(raw)}s'
        self.fixed.append((self.items, raw))
        self.ranges.append(self._take(len(raw)))
        self.items += 1

    def float64s(self, count: int, name: str = None) -> int:
        """Append ``count`` float64 values; return the index of the first one."""
        if count:
            self._align(8)
        first = self.items
        self.format += 'd' * count
        start, _ = self._take(8 * count)
        if name is not None:
            self.arrays[name] = (start if count else -1, count)
        self.items += count
        return first

    def layout(self) -> Layout:
        return Layout(ENCAPSULATION_SIZE + self.offset, tuple(self.ranges), dict(self.arrays))

    def build(self):
        indices = [i for i, _ in self.fixed]
        expected = tuple(v for _, v in self.fixed)
        getter = itemgetter(*indices) if len(indices) > 1 else (lambda t: (t[indices[0]],))
        return struct.Struct(self.format), getter, expected


JOINT_FIELDS = ('position', 'velocity', 'effort')


def joint_state_builder(frame_id: str, names, counts) -> LayoutBuilder:
    """Return the :class:`LayoutBuilder` of a JointState (the fast codec packs by it)."""
    layout = LayoutBuilder()
    layout.stamp()
    layout.string(frame_id)
    layout.uint32(len(names))
    for name in names:
        layout.string(name)
    for field, count in zip(JOINT_FIELDS, counts):
        layout.uint32(count)
        layout.float64s(count, field)
    return layout


def wrench_stamped_builder(frame_id: str) -> LayoutBuilder:
    """Return the :class:`LayoutBuilder` of a geometry_msgs/WrenchStamped in ``frame_id``."""
    layout = LayoutBuilder()
    layout.stamp()
    layout.string(frame_id)
    layout.float64s(3, 'force')
    layout.float64s(3, 'torque')
    return layout


def joint_state_layout(frame_id: str, names, counts) -> Layout:
    """Return the :class:`Layout` of a JointState; ``counts``: its three array lengths."""
    return joint_state_builder(frame_id, names, counts).layout()


def wrench_stamped_layout(frame_id: str) -> Layout:
    """Return the :class:`Layout` of a geometry_msgs/WrenchStamped in ``frame_id``."""
    return wrench_stamped_builder(frame_id).layout()


def finite(values) -> bool:
    """Whether every value is finite (the fast codecs' check; NaN is never a pass)."""
    return all(map(math.isfinite, values))


def check_joint_state(stamp_ns, name, position, velocity, effort, names) -> tuple:
    """
    Return (stamp_ns, position, velocity, effort) of JointState fields in ``names`` order.

    Raises MessageError for unknown or missing joint names, wrong array lengths
    and non-finite values.
    """
    expected = len(names)
    if list(name) != list(names):
        if sorted(name) != sorted(names):
            raise MessageError(f'joint names {list(name)} are not {list(names)}')
        order = [list(name).index(n) for n in names]
    else:
        order = range(expected)
    arrays = []
    for field, values in (('position', position), ('velocity', velocity), ('effort', effort)):
        if len(values) != expected:
            raise MessageError(f'{field} has {len(values)} entries, expected {expected}')
        picked = tuple(float(values[i]) for i in order)
        if not all(math.isfinite(v) for v in picked):
            raise MessageError(f'{field} has a non-finite value')
        arrays.append(picked)
    return (stamp_ns, *arrays)



def check_wrench(stamp_ns, frame_id: str, force, expected_frame: str,
                 torque=(0.0, 0.0, 0.0)) -> tuple:
    """Return (stamp_ns, (F_x, F_y)); MessageError for another frame or a non-finite value."""
    if frame_id != expected_frame:
        raise MessageError(f'frame {frame_id!r} is not {expected_frame!r}')
    if not all(math.isfinite(v) for v in force):
        raise MessageError('force has a non-finite value')
    if not all(math.isfinite(v) for v in torque):
        raise MessageError('torque has a non-finite value')
    return stamp_ns, (force[0], force[1])
