"""
The graph's per-step messages as CDR bytes, without rclpy message objects: the one fast path.

Every step crosses five links with a JointState or a WrenchStamped; building an rclpy
message, converting it to C and serializing it (and the reverse on the other side) cost
more than the physics. A graph node publishes the bytes these codecs write and
subscribes with ``raw=True``. The bytes are the plain little-endian CDR that rclpy writes
for the same message, with zeroed padding, so any ROS subscriber, the recorder and
rosbags read them as usual. The format and its layouts are ``flexjoint_ros/codec.py``.

Decoding has a fast path for the layout the graph itself sends (the same joint names in
the same order, every array as long as the names, ``frame_id`` as expected) and falls
back to rclpy's deserializer for anything else: an external publisher's message with
other padding, joints in another order, or a malformed one, which raises
:class:`MessageError` with the reason through the same checks as the object readers of
``convert.py``. The dependencies point one way: wire -> convert -> codec.
"""

import struct

from geometry_msgs.msg import WrenchStamped
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState

from ..codec import (
    ENCAPSULATION,
    finite,
    JOINT_FIELDS,
    joint_state_builder,
    MessageError,
    NS_PER_S,
    stamp_of,
    wrench_stamped_builder,
)
from .convert import read_joint_state, read_wrench


def _rclpy_message(data, msgtype: str):
    """Decode by the general path, rclpy's deserializer; MessageError for what it refuses."""
    message_class = JointState if msgtype == 'JointState' else WrenchStamped
    try:
        return deserialize_message(bytes(data), message_class)
    except Exception as error:   # rclpy's RMWError and the like, whatever the bytes
        raise MessageError(f'undecodable {msgtype}: {error}') from None


_CLOCK = struct.Struct('<4siI')


def clock_bytes(stamp_ns: int) -> bytes:
    """Return a rosgraph_msgs/Clock of ``stamp_ns`` as CDR bytes (rclpy's bytes for it)."""
    sec, nanosec = divmod(stamp_ns, NS_PER_S)
    return _CLOCK.pack(ENCAPSULATION, sec, nanosec)


class JointStateCodec:
    """sensor_msgs/JointState of the graph: empty frame_id, ``names``, 3 full arrays."""

    def __init__(self, names, frame_id: str = ''):
        self.names = tuple(names)
        self.frame_id = frame_id
        n = len(self.names)
        if n == 0:
            raise ValueError('a JointState codec needs at least one joint name')
        layout = joint_state_builder(frame_id, self.names, (n, n, n))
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
        sec, nanosec = divmod(stamp_ns, NS_PER_S)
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
                # one check over the three arrays and the counts between them (integers,
                # finite): the field is looked for only in a message that fails it
                if not finite(items[p - 1:e + n]):
                    field = next(f for f, values in zip(JOINT_FIELDS, arrays)
                                 if not finite(values))
                    raise MessageError(f'{field} has a non-finite value')
                return (stamp_of(items[1], items[2]), *arrays)
        return read_joint_state(_rclpy_message(data, 'JointState'), self.names)


class WrenchCodec:
    """geometry_msgs/WrenchStamped of the graph: in-plane force in ``frame_id``."""

    def __init__(self, frame_id: str):
        self.frame_id = frame_id
        layout = wrench_stamped_builder(frame_id)
        self.layout = layout.layout()
        self._struct, self._fixed_of, self._fixed = layout.build()
        self.size = self._struct.size
        self._middle = tuple(v for _, v in layout.fixed)
        self._force = 1 + 2 + len(self._middle)

    def encode(self, stamp_ns: int, force_xy) -> bytes:
        """Return the CDR bytes of the in-plane force (F_z and the torque zero)."""
        sec, nanosec = divmod(stamp_ns, NS_PER_S)
        return self._struct.pack(ENCAPSULATION, sec, nanosec, *self._middle,
                                 force_xy[0], force_xy[1], 0.0, 0.0, 0.0, 0.0)

    def encode_force(self, stamp_ns: int, force_xyz) -> bytes:
        """Return the CDR bytes of a force with all three components (the torque zero)."""
        sec, nanosec = divmod(stamp_ns, NS_PER_S)
        return self._struct.pack(ENCAPSULATION, sec, nanosec, *self._middle,
                                 force_xyz[0], force_xyz[1], force_xyz[2], 0.0, 0.0, 0.0)

    def decode(self, data) -> tuple:
        """Return ``(stamp_ns, (F_x, F_y))``; MessageError for another frame or bad values."""
        if len(data) == self.size and data[0] == 0 and data[1] == 1:
            items = self._struct.unpack(data)
            if self._fixed_of(items) == self._fixed:
                f = self._force
                # the torque follows the force: unused, but a non-finite one marks the
                # message as not the graph's (an injected NaN torque was taken as a force);
                # one check over both, the part named only in a message that fails it
                if not finite(items[f:f + 6]):
                    part = 'force' if not finite(items[f:f + 3]) else 'torque'
                    raise MessageError(f'{part} has a non-finite value')
                return stamp_of(items[1], items[2]), items[f:f + 2]
        return read_wrench(_rclpy_message(data, 'WrenchStamped'), self.frame_id)
