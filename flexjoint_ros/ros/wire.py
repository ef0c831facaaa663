"""
The graph's per-step messages as CDR bytes, without rclpy message objects.

Every step crosses five links with a JointState or a WrenchStamped; building an rclpy
message, converting it to C and serializing it (and the reverse on the other side) cost
more than the physics. A graph node publishes the bytes these codecs write and
subscribes with ``raw=True``. The bytes are the plain little-endian CDR that rclpy writes
for the same message (``bag/cdr.py`` describes the format), with zeroed padding, so any
ROS subscriber, the recorder and rosbags read them as usual.

Decoding has a fast path for the layout the graph itself sends (the same joint names in
the same order, every array as long as the names, ``frame_id`` as expected) and falls
back to the general decoder for anything else: an external publisher's message with
other padding, joints in another order, or a malformed one, which raises
:class:`MessageError` with the reason like the object readers of ``convert.py``.
"""

import math
from operator import itemgetter
import struct

from ..bag import cdr
from .convert import check_joint_state, check_wrench, MessageError

ENCAPSULATION = b'\x00\x01\x00\x00'     # little-endian plain CDR, no options
_NS_PER_S = 1_000_000_000


class _Layout:
    """
    Builds the struct format of a fixed-layout message, field by field.

    Alignment counts from the byte after the encapsulation header (CDR); padding is
    ``x`` (zero when packed, skipped when unpacked). ``fixed`` collects the indices and
    values of the unpacked items that identify the layout (string lengths and bytes,
    sequence counts).
    """

    def __init__(self):
        self.format = '<4s'
        self.offset = 0                     # bytes after the encapsulation header
        self.items = 1
        self.fixed = []

    def _align(self, size: int) -> None:
        pad = -self.offset % size
        self.format += 'x' * pad
        self.offset += pad

    def stamp(self) -> None:
        self.format += 'iI'
        self.offset += 8
        self.items += 2

    def uint32(self, value: int) -> None:
        self._align(4)
        self.format += 'I'
        self.fixed.append((self.items, value))
        self.offset += 4
        self.items += 1

    def string(self, text: str) -> None:
        raw = text.encode('utf-8') + b'\x00'
        self.uint32(len(raw))
        self.format += f'{len(raw)}s'
        self.fixed.append((self.items, raw))
        self.offset += len(raw)
        self.items += 1

    def float64s(self, count: int) -> int:
        """Append ``count`` float64 values; return the index of the first one."""
        if count:
            self._align(8)
        first = self.items
        self.format += 'd' * count
        self.offset += 8 * count
        self.items += count
        return first

    def build(self):
        indices = [i for i, _ in self.fixed]
        expected = tuple(v for _, v in self.fixed)
        getter = itemgetter(*indices) if len(indices) > 1 else (lambda t: (t[indices[0]],))
        return struct.Struct(self.format), getter, expected


def _finite(values) -> bool:
    return all(map(math.isfinite, values))


class JointStateCodec:
    """sensor_msgs/JointState of the graph: empty frame_id, ``names``, 3 full arrays."""

    def __init__(self, names, frame_id: str = ''):
        self.names = tuple(names)
        self.frame_id = frame_id
        n = len(self.names)
        if n == 0:
            raise ValueError('a JointState codec needs at least one joint name')
        layout = _Layout()
        layout.stamp()
        layout.string(frame_id)
        layout.uint32(n)
        for name in self.names:
            layout.string(name)
        self._starts = []
        for _ in range(3):
            layout.uint32(n)
            self._starts.append(layout.float64s(n))
        self._struct, self._fixed_of, self._fixed = layout.build()
        self.size = self._struct.size
        # the items between the stamp and the first value, in pack order
        self._middle = tuple(v for _, v in layout.fixed[:-3])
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
                for field, values in zip(('position', 'velocity', 'effort'), arrays):
                    if not _finite(values):
                        raise MessageError(f'{field} has a non-finite value')
                return (items[1] * _NS_PER_S + items[2], *arrays)
        try:
            msg = cdr.decode_joint_state(data)
        except (ValueError, UnicodeDecodeError, struct.error) as error:
            raise MessageError(f'undecodable JointState: {error}') from None
        return check_joint_state(msg.stamp_ns, msg.name, msg.position, msg.velocity,
                                 msg.effort, self.names)


class WrenchCodec:
    """geometry_msgs/WrenchStamped of the graph: in-plane force in ``frame_id``."""

    def __init__(self, frame_id: str):
        self.frame_id = frame_id
        layout = _Layout()
        layout.stamp()
        layout.string(frame_id)
        self._force = layout.float64s(3)
        layout.float64s(3)
        self._struct, self._fixed_of, self._fixed = layout.build()
        self.size = self._struct.size
        self._middle = tuple(v for _, v in layout.fixed)

    def encode(self, stamp_ns: int, force_xy) -> bytes:
        """Return the CDR bytes of the in-plane force (F_z and the torque zero)."""
        sec, nanosec = divmod(stamp_ns, _NS_PER_S)
        return self._struct.pack(ENCAPSULATION, sec, nanosec, *self._middle,
                                 force_xy[0], force_xy[1], 0.0, 0.0, 0.0, 0.0)

    def decode(self, data) -> tuple:
        """Return ``(stamp_ns, (F_x, F_y))``; MessageError for another frame or bad values."""
        if len(data) == self.size and data[0] == 0 and data[1] == 1:
            items = self._struct.unpack(data)
            if self._fixed_of(items) == self._fixed:
                f = self._force
                if not _finite(items[f:f + 3]):
                    raise MessageError('force has a non-finite value')
                return items[1] * _NS_PER_S + items[2], items[f:f + 2]
        try:
            msg = cdr.decode_wrench_stamped(data)
        except (ValueError, UnicodeDecodeError, struct.error) as error:
            raise MessageError(f'undecodable WrenchStamped: {error}') from None
        return check_wrench(msg.stamp_ns, msg.frame_id, msg.force, self.frame_id)
