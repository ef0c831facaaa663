"""
Dedicated CDR decoders for the message types the bags hold in bulk.

rosbags' generic deserializer builds one Python object per message, which is too slow for
the hundreds of thousands of JointState messages of a run. These decoders read the bytes
directly, and also describe a message's byte *layout*, so that the reader can decode all
messages with the same layout at once with numpy.

Wire format (ROS 2 Jazzy, Fast DDS, XCDR1 "plain" CDR, as rosbags and rclpy write it):

- a 4-byte encapsulation header, ``00 01 00 00`` for little-endian CDR (only this one is
  accepted);
- every primitive aligned to its own size (4 for int32/uint32 and string lengths, 8 for
  float64), counted from the first byte *after* the encapsulation header;
- a string is a uint32 length that counts the terminating NUL, then the bytes and NUL;
- a sequence is a uint32 element count, then the elements; the alignment before the first
  element is applied only when there is one (an empty float64[] adds no padding);
- padding bytes are not zeroed by every serializer (rclpy leaves whatever was in the
  buffer), so nothing here, nor a layout, depends on them.

``std_msgs/Header`` is ``builtin_interfaces/Time stamp`` (int32 sec, uint32 nanosec) then
``string frame_id``: the stamp is always the 8 bytes after the encapsulation header, and
so is the value of a ``rosgraph_msgs/Clock``.
"""

from dataclasses import dataclass
import struct
from typing import NamedTuple

ENCAPSULATION_SIZE = 4

_U32 = struct.Struct('<I')
_STAMP = struct.Struct('<iI')
_VECTOR3 = struct.Struct('<3d')
_NS_PER_S = 1_000_000_000


class JointStateMsg(NamedTuple):
    """A decoded sensor_msgs/JointState; stamps in integer nanoseconds."""

    stamp_ns: int
    frame_id: str
    name: list
    position: tuple
    velocity: tuple
    effort: tuple


class WrenchStampedMsg(NamedTuple):
    """A decoded geometry_msgs/WrenchStamped; stamps in integer nanoseconds."""

    stamp_ns: int
    frame_id: str
    force: tuple
    torque: tuple


@dataclass(frozen=True)
class Layout:
    """
    Where a message's values sit in its bytes.

    Two messages of the same ``size`` whose bytes agree at every ``fixed`` range (the
    encapsulation kind, lengths, counts, string contents; never padding) have their values
    at the same offsets. ``arrays`` maps a field name to ``(offset, count)`` of its float64
    values (offset -1 when count is 0). The stamp is always (int32 sec, uint32 nanosec) at
    byte 4.
    """

    size: int
    fixed: tuple
    arrays: dict


def _check_encapsulation(data) -> None:
    if len(data) < ENCAPSULATION_SIZE:
        raise ValueError(f'CDR message of {len(data)} bytes is shorter than its 4-byte header')
    if data[0] != 0 or data[1] != 1:
        raise ValueError(
            f'unsupported CDR encapsulation 0x{bytes(data[:2]).hex()} '
            '(only little-endian plain CDR, 0x0001, is read)')


def stamp_ns(data) -> int:
    """
    Integer nanoseconds of the Time that opens a message (a Header's stamp, a Clock's value).

    Only the first 8 bytes after the encapsulation header are read.
    """
    _check_encapsulation(data)
    if len(data) < ENCAPSULATION_SIZE + _STAMP.size:
        raise ValueError(f'CDR message of {len(data)} bytes is too short for a stamp')
    sec, nanosec = _STAMP.unpack_from(data, ENCAPSULATION_SIZE)
    return sec * _NS_PER_S + nanosec


class _Cursor:
    """Reads CDR primitives in order; optionally records the fixed (non-value) ranges."""

    __slots__ = ('data', 'pos', 'fixed')

    def __init__(self, data, record: bool):
        _check_encapsulation(data)
        self.data = data
        self.pos = ENCAPSULATION_SIZE
        # The encapsulation kind is part of the layout; its 2 option bytes are not.
        self.fixed = [(0, 2)] if record else None

    def align(self, size: int) -> None:
        self.pos += -(self.pos - ENCAPSULATION_SIZE) % size

    def need(self, nbytes: int, what: str) -> None:
        if self.pos + nbytes > len(self.data):
            raise ValueError(
                f'truncated CDR message: {what} needs {nbytes} bytes at offset {self.pos}, '
                f'message has {len(self.data)}')

    def stamp(self) -> int:
        self.need(_STAMP.size, 'stamp')
        sec, nanosec = _STAMP.unpack_from(self.data, self.pos)
        self.pos += _STAMP.size
        return sec * _NS_PER_S + nanosec

    def uint32(self, what: str) -> int:
        self.align(4)
        self.need(4, what)
        (value,) = _U32.unpack_from(self.data, self.pos)
        if self.fixed is not None:
            self.fixed.append((self.pos, self.pos + 4))
        self.pos += 4
        return value

    def string(self, what: str) -> str:
        length = self.uint32(what + ' length')
        if length == 0:
            return ''
        self.need(length, what)
        start = self.pos
        self.pos += length
        if self.fixed is not None:
            self.fixed.append((start, self.pos))
        return bytes(self.data[start:self.pos - 1]).decode('utf-8')

    def float64_sequence(self, what: str):
        count = self.uint32(what + ' count')
        if count == 0:
            return -1, 0, ()
        self.align(8)
        self.need(8 * count, what)
        offset = self.pos
        values = struct.unpack_from(f'<{count}d', self.data, offset)
        self.pos += 8 * count
        return offset, count, values

    def vector3(self, what: str):
        self.align(8)
        self.need(_VECTOR3.size, what)
        offset = self.pos
        values = _VECTOR3.unpack_from(self.data, offset)
        self.pos += _VECTOR3.size
        return offset, values


def _header(cursor: _Cursor):
    stamp = cursor.stamp()
    frame_id = cursor.string('header.frame_id')
    return stamp, frame_id


def _joint_state(data, record: bool):
    cursor = _Cursor(data, record)
    stamp, frame_id = _header(cursor)
    count = cursor.uint32('name count')
    names = [cursor.string(f'name[{i}]') for i in range(count)]
    arrays = {}
    values = {}
    for field in ('position', 'velocity', 'effort'):
        offset, n, vals = cursor.float64_sequence(field)
        arrays[field] = (offset, n)
        values[field] = vals
    msg = JointStateMsg(stamp, frame_id, names, values['position'], values['velocity'],
                        values['effort'])
    if not record:
        return msg, None
    return msg, Layout(len(data), tuple(cursor.fixed), arrays)


def decode_joint_state(data) -> JointStateMsg:
    """Decode a CDR sensor_msgs/JointState (``data`` includes the encapsulation header)."""
    return _joint_state(data, False)[0]


def joint_state_layout(data):
    """Decode a CDR sensor_msgs/JointState; return ``(JointStateMsg, Layout)``."""
    return _joint_state(data, True)


def _wrench_stamped(data, record: bool):
    cursor = _Cursor(data, record)
    stamp, frame_id = _header(cursor)
    force_offset, force = cursor.vector3('wrench.force')
    torque_offset, torque = cursor.vector3('wrench.torque')
    msg = WrenchStampedMsg(stamp, frame_id, force, torque)
    if not record:
        return msg, None
    arrays = {'force': (force_offset, 3), 'torque': (torque_offset, 3)}
    return msg, Layout(len(data), tuple(cursor.fixed), arrays)


def decode_wrench_stamped(data) -> WrenchStampedMsg:
    """Decode a CDR geometry_msgs/WrenchStamped (``data`` includes the header)."""
    return _wrench_stamped(data, False)[0]


def wrench_stamped_layout(data):
    """Decode a CDR geometry_msgs/WrenchStamped; return ``(WrenchStampedMsg, Layout)``."""
    return _wrench_stamped(data, True)


def decode_string(data) -> str:
    """Decode a CDR std_msgs/String (``data`` includes the encapsulation header)."""
    return _Cursor(data, False).string('data')
