"""
The graph's per-step messages as CDR bytes, without rclpy message objects: the one fast path.

Every step crosses five links with a JointState or a WrenchStamped; building an rclpy
message, converting it to C and serializing it (and the reverse on the other side) cost
more than the physics. A graph node publishes the bytes these codecs write and
subscribes with ``raw=True``. The bytes are the plain little-endian CDR that rclpy writes
for the same message, with zeroed padding, so any ROS subscriber, the recorder and
rosbags read them as usual.

Wire format (ROS 2 Jazzy, XCDR1 plain CDR): a 4-byte encapsulation header (``00 01 00
00``, little-endian); every primitive aligned to its own size counted from the byte after
that header; a string is a uint32 length counting its NUL, the bytes and the NUL; a
sequence is a uint32 count and the elements, aligned only when there is one. Padding is
not zeroed by every serializer, and rclpy may add trailing bytes: nothing here depends
on either. A Header's stamp (and a Clock's value) is the (int32 sec, uint32 nanosec) at
byte 4: :func:`stamp_ns` is the one parser of it (:func:`stamps_ns` its batch form).

Decoding has a fast path for the layout the graph itself sends (the same joint names in
the same order, every array as long as the names, ``frame_id`` as expected) and falls
back to rclpy's deserializer for anything else: an external publisher's message with
other padding, joints in another order, or a malformed one, which raises
:class:`MessageError` with the reason like the object readers of ``convert.py``. The same
layout description (:class:`Layout`, :func:`joint_state_layout`) tells the bag reader
where a recorded message's values are, so that it decodes a topic with numpy.

This module imports no rclpy at load (the bag package uses it); the fallback does.
"""

from dataclasses import dataclass
import math
from operator import itemgetter
import struct

import numpy as np

ENCAPSULATION = b'\x00\x01\x00\x00'     # little-endian plain CDR, no options
ENCAPSULATION_SIZE = 4
STAMP_OFFSET = ENCAPSULATION_SIZE
_STAMP = {1: struct.Struct('<iI'), 0: struct.Struct('>iI')}   # by the byte-order flag
_NS_PER_S = 1_000_000_000


class MessageError(ValueError):
    """A received message that must not reach the physics; ``reason`` names the fault."""

    def __init__(self, reason: str):
        super().__init__(reason)
        self.reason = reason


def stamp_of(sec, nanosec):
    """Integer nanoseconds of a builtin_interfaces/Time (ints or numpy int64 arrays)."""
    return sec * _NS_PER_S + nanosec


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


class _Layout:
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


_JOINT_FIELDS = ('position', 'velocity', 'effort')


def _joint_state(frame_id: str, names, counts) -> _Layout:
    layout = _Layout()
    layout.stamp()
    layout.string(frame_id)
    layout.uint32(len(names))
    for name in names:
        layout.string(name)
    for field, count in zip(_JOINT_FIELDS, counts):
        layout.uint32(count)
        layout.float64s(count, field)
    return layout


def _wrench_stamped(frame_id: str) -> _Layout:
    layout = _Layout()
    layout.stamp()
    layout.string(frame_id)
    layout.float64s(3, 'force')
    layout.float64s(3, 'torque')
    return layout


def joint_state_layout(frame_id: str, names, counts) -> Layout:
    """Return the :class:`Layout` of a JointState; ``counts``: its three array lengths."""
    return _joint_state(frame_id, names, counts).layout()


def wrench_stamped_layout(frame_id: str) -> Layout:
    """Return the :class:`Layout` of a geometry_msgs/WrenchStamped in ``frame_id``."""
    return _wrench_stamped(frame_id).layout()


def _finite(values) -> bool:
    return all(map(math.isfinite, values))


def _rclpy_message(data, msgtype: str):
    """Decode by the general path, rclpy's deserializer; MessageError for what it refuses."""
    from geometry_msgs.msg import WrenchStamped
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    message_class = JointState if msgtype == 'JointState' else WrenchStamped
    try:
        return deserialize_message(bytes(data), message_class)
    except Exception as error:   # rclpy's RMWError and the like, whatever the bytes
        raise MessageError(f'undecodable {msgtype}: {error}') from None


class JointStateCodec:
    """sensor_msgs/JointState of the graph: empty frame_id, ``names``, 3 full arrays."""

    def __init__(self, names, frame_id: str = ''):
        self.names = tuple(names)
        self.frame_id = frame_id
        n = len(self.names)
        if n == 0:
            raise ValueError('a JointState codec needs at least one joint name')
        layout = _joint_state(frame_id, self.names, (n, n, n))
        self.layout = layout.layout()
        self._struct, self._fixed_of, self._fixed = layout.build()
        self.size = self._struct.size
        # the items between the stamp and the first value, in pack order
        self._middle = tuple(v for _, v in layout.fixed[:-3])
        first = 1 + 2 + len(self._middle)               # encapsulation, sec, nanosec, ...
        self._starts = [first + i * (n + 1) + 1 for i in range(3)]
        self._n = n

    def encode(self, stamp_ns: int, position, velocity, effort) -> bytes:
        """Return the CDR bytes of a JointState (values in ``names`` order)."""
        n = self._n
        if not (len(position) == len(velocity) == len(effort) == n):
            raise ValueError(f'JointState arrays must each have {n} values')
        sec, nanosec = divmod(stamp_ns, _NS_PER_S)
        return self._struct.pack(ENCAPSULATION, sec, nanosec, *self._middle,
                                 n, *position, n, *velocity, n, *effort)

    def decode(self, data) -> tuple:
        """
        Return ``(stamp_ns, position, velocity, effort)`` as tuples in ``names`` order.

        Raises MessageError for undecodable bytes, other joint names, wrong array lengths
        and non-finite values.
        """
        if len(data) == self.size and data[0] == 0 and data[1] == 1:
            items = self._struct.unpack(data)
            if self._fixed_of(items) == self._fixed:
                n = self._n
                p, v, e = self._starts
                arrays = (items[p:p + n], items[v:v + n], items[e:e + n])
                for field, values in zip(_JOINT_FIELDS, arrays):
                    if not _finite(values):
                        raise MessageError(f'{field} has a non-finite value')
                return (stamp_of(items[1], items[2]), *arrays)
        from .convert import read_joint_state

        return read_joint_state(_rclpy_message(data, 'JointState'), self.names)


class WrenchCodec:
    """geometry_msgs/WrenchStamped of the graph: in-plane force in ``frame_id``."""

    def __init__(self, frame_id: str):
        self.frame_id = frame_id
        layout = _wrench_stamped(frame_id)
        self.layout = layout.layout()
        self._struct, self._fixed_of, self._fixed = layout.build()
        self.size = self._struct.size
        self._middle = tuple(v for _, v in layout.fixed)
        self._force = 1 + 2 + len(self._middle)

    def encode(self, stamp_ns: int, force_xy) -> bytes:
        """Return the CDR bytes of the in-plane force (F_z and the torque zero)."""
        sec, nanosec = divmod(stamp_ns, _NS_PER_S)
        return self._struct.pack(ENCAPSULATION, sec, nanosec, *self._middle,
                                 force_xy[0], force_xy[1], 0.0, 0.0, 0.0, 0.0)

    def encode_force(self, stamp_ns: int, force_xyz) -> bytes:
        """Return the CDR bytes of a force with all three components (the torque zero)."""
        sec, nanosec = divmod(stamp_ns, _NS_PER_S)
        return self._struct.pack(ENCAPSULATION, sec, nanosec, *self._middle,
                                 force_xyz[0], force_xyz[1], force_xyz[2], 0.0, 0.0, 0.0)

    def decode(self, data) -> tuple:
        """Return ``(stamp_ns, (F_x, F_y))``; MessageError for another frame or bad values."""
        if len(data) == self.size and data[0] == 0 and data[1] == 1:
            items = self._struct.unpack(data)
            if self._fixed_of(items) == self._fixed:
                f = self._force
                if not _finite(items[f:f + 3]):
                    raise MessageError('force has a non-finite value')
                # the torque follows the force: unused, but a non-finite one marks the
                # message as not the graph's (an injected NaN torque was taken as a force)
                if not _finite(items[f + 3:f + 6]):
                    raise MessageError('torque has a non-finite value')
                return stamp_of(items[1], items[2]), items[f:f + 2]
        from .convert import read_wrench

        return read_wrench(_rclpy_message(data, 'WrenchStamped'), self.frame_id)
