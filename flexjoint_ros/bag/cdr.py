"""
CDR for the bag reader: rosbags' deserializer for the general path, codec layouts for numpy.

No CDR is parsed by hand here. A message is decoded by rosbags' ROS 2 Jazzy typestore
(its generated deserializer, called through ``get_msgdef``, so that the trailing bytes
rclpy may leave after a message are ignored as rclpy and Fast DDS ignore them; rosbags'
``deserialize_cdr`` refuses more than 3). Where the values sit in the bytes (the
:class:`~flexjoint_ros.codec.Layout` the reader's batch decode uses) and the stamp come
from :mod:`flexjoint_ros.codec`, the one hand-written description of the format.

Only little-endian plain CDR (encapsulation ``00 01``) is read, as ROS 2 writes it.
"""

import dataclasses
import struct
from typing import NamedTuple

from ..codec import (
    ENCAPSULATION_SIZE,
    joint_state_layout as _joint_state_layout,
    Layout,
    stamp_ns,
    stamp_of,
    wrench_stamped_layout as _wrench_layout,
)
from .writer import typestore

__all__ = [
    'decode_joint_state', 'decode_string', 'decode_wrench_stamped', 'deserialize',
    'ENCAPSULATION_SIZE', 'joint_state_layout', 'JointStateMsg', 'Layout', 'stamp_ns',
    'wrench_stamped_layout', 'WrenchStampedMsg',
]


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


def deserialize(data, msgtype: str):
    """
    Decode CDR ``data`` (with its encapsulation header) into a rosbags message of ``msgtype``.

    Raises ValueError naming the problem: a short or non-little-endian header, or bytes
    that end before the message does ('truncated').
    """
    if len(data) < ENCAPSULATION_SIZE:
        raise ValueError(f'CDR message of {len(data)} bytes is shorter than its 4-byte header')
    if data[0] != 0 or data[1] != 1:
        raise ValueError(f'unsupported CDR encapsulation 0x{bytes(data[:2]).hex()} '
                         '(only little-endian plain CDR, 0x0001, is read)')
    store = typestore()
    msgdef = store.get_msgdef(msgtype)
    try:
        message, _ = msgdef.deserialize_cdr_le(bytes(data[ENCAPSULATION_SIZE:]), 0,
                                               msgdef.cls, store)
    except (struct.error, ValueError) as err:   # numpy: 'buffer is smaller than requested'
        raise ValueError(f'truncated CDR message of {len(data)} bytes: {err}') from None
    except (UnicodeDecodeError, IndexError) as err:
        raise ValueError(f'CDR message does not decode: {err}') from None
    return message


def _stamp(header) -> int:
    return stamp_of(header.stamp.sec, header.stamp.nanosec)


def decode_joint_state(data) -> JointStateMsg:
    """Decode a CDR sensor_msgs/JointState (``data`` includes the encapsulation header)."""
    msg = deserialize(data, 'sensor_msgs/msg/JointState')
    return JointStateMsg(_stamp(msg.header), msg.header.frame_id, list(msg.name),
                         tuple(msg.position.tolist()), tuple(msg.velocity.tolist()),
                         tuple(msg.effort.tolist()))


def joint_state_layout(data):
    """Decode a CDR sensor_msgs/JointState; return ``(JointStateMsg, Layout)``."""
    msg = decode_joint_state(data)
    layout = _joint_state_layout(msg.frame_id, msg.name,
                                 (len(msg.position), len(msg.velocity), len(msg.effort)))
    return msg, _sized(layout, data)


def decode_wrench_stamped(data) -> WrenchStampedMsg:
    """Decode a CDR geometry_msgs/WrenchStamped (``data`` includes the header)."""
    msg = deserialize(data, 'geometry_msgs/msg/WrenchStamped')
    f, t = msg.wrench.force, msg.wrench.torque
    return WrenchStampedMsg(_stamp(msg.header), msg.header.frame_id, (f.x, f.y, f.z),
                            (t.x, t.y, t.z))


def wrench_stamped_layout(data):
    """Decode a CDR geometry_msgs/WrenchStamped; return ``(WrenchStampedMsg, Layout)``."""
    msg = decode_wrench_stamped(data)
    return msg, _sized(_wrench_layout(msg.frame_id), data)


def _sized(layout: Layout, data) -> Layout:
    # the message's own size: trailing bytes after the values keep it in its size group
    if layout.size > len(data):
        raise ValueError(f'CDR message of {len(data)} bytes is shorter than its layout '
                         f'({layout.size} bytes)')
    return dataclasses.replace(layout, size=len(data))


def decode_string(data) -> str:
    """Decode a CDR std_msgs/String (``data`` includes the encapsulation header)."""
    return deserialize(data, 'std_msgs/msg/String').data
