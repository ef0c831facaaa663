"""
Message conversions: the only place that builds or reads JointState and WrenchStamped objects.

A one-way adaptor from rclpy message objects to the checks of ``flexjoint_ros/codec.py``:
readers validate and raise its :class:`~flexjoint_ros.codec.MessageError` with a short
reason; a node drops such a message, counts it and warns (never feeds it to the physics).
"""

from builtin_interfaces.msg import Time
from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import JointState

from ..codec import check_joint_state, check_wrench, stamp_of
from ..core.timebase import NS_PER_S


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


