"""
Message conversions: the only place that builds or reads JointState and WrenchStamped.

Readers validate and raise :class:`MessageError` with a short reason; a node
drops such a message, counts it and warns (never feeds it to the physics).
"""

import math

from builtin_interfaces.msg import Time
from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import JointState

from ..core.timebase import NS_PER_S

# the nodes take MessageError from here; it lives with the byte codecs, which need no rclpy
from .wire import MessageError, stamp_of  # noqa: F401


def stamp_to_ns(stamp) -> int:
    """builtin_interfaces/Time to integer nanoseconds."""
    return stamp_of(stamp.sec, stamp.nanosec)


def ns_to_stamp(stamp_ns: int) -> Time:
    """Integer nanoseconds to builtin_interfaces/Time."""
    return Time(sec=stamp_ns // NS_PER_S, nanosec=stamp_ns % NS_PER_S)


def joint_state(stamp_ns: int, names, position, velocity, effort) -> JointState:
    """JointState with all three arrays filled, in joint order."""
    msg = JointState()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.name = list(names)
    msg.position = [float(v) for v in position]
    msg.velocity = [float(v) for v in velocity]
    msg.effort = [float(v) for v in effort]
    return msg


def read_joint_state(msg, names) -> tuple:
    """
    Return (stamp_ns, position, velocity, effort) of a JointState as tuples in ``names`` order.

    Raises MessageError as :func:`check_joint_state` does.
    """
    return check_joint_state(stamp_to_ns(msg.header.stamp), msg.name, msg.position,
                             msg.velocity, msg.effort, names)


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


def wrench(stamp_ns: int, force_xy, frame_id: str) -> WrenchStamped:
    """In-plane force as a WrenchStamped (F_z and the torque zero)."""
    msg = WrenchStamped()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame_id
    msg.wrench.force.x = float(force_xy[0])
    msg.wrench.force.y = float(force_xy[1])
    return msg


def read_wrench(msg, frame_id: str) -> tuple:
    """Return (stamp_ns, (F_x, F_y)) of a WrenchStamped; MessageError as check_wrench."""
    f, t = msg.wrench.force, msg.wrench.torque
    return check_wrench(stamp_to_ns(msg.header.stamp), msg.header.frame_id, (f.x, f.y, f.z),
                        frame_id, (t.x, t.y, t.z))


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
