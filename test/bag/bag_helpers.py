"""Message builders for the bag tests: CDR bytes made by rosbags' own serializer."""

import numpy as np
from rosbags.typesys import get_typestore, Stores

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
JOINT_STATE = 'sensor_msgs/msg/JointState'
WRENCH_STAMPED = 'geometry_msgs/msg/WrenchStamped'
STRING = 'std_msgs/msg/String'
CLOCK = 'rosgraph_msgs/msg/Clock'
NS_PER_S = 1_000_000_000

_T = TYPESTORE.types


def time_msg(stamp_ns: int):
    return _T['builtin_interfaces/msg/Time'](sec=stamp_ns // NS_PER_S,
                                             nanosec=stamp_ns % NS_PER_S)


def header(stamp_ns: int, frame_id: str = ''):
    return _T['std_msgs/msg/Header'](stamp=time_msg(stamp_ns), frame_id=frame_id)


def joint_state(stamp_ns, names, position, velocity, effort, frame_id=''):
    return _T[JOINT_STATE](
        header=header(stamp_ns, frame_id), name=list(names),
        position=np.asarray(position, dtype=np.float64),
        velocity=np.asarray(velocity, dtype=np.float64),
        effort=np.asarray(effort, dtype=np.float64))


def wrench_stamped(stamp_ns, force, torque, frame_id='tool0'):
    vector3 = _T['geometry_msgs/msg/Vector3']
    wrench = _T['geometry_msgs/msg/Wrench'](force=vector3(*map(float, force)),
                                           torque=vector3(*map(float, torque)))
    return _T[WRENCH_STAMPED](header=header(stamp_ns, frame_id), wrench=wrench)


def string(text: str):
    return _T[STRING](data=text)


def clock(stamp_ns: int):
    return _T[CLOCK](clock=time_msg(stamp_ns))


def cdr(msg) -> bytes:
    return bytes(TYPESTORE.serialize_cdr(msg, msg.__msgtype__))


def deserialize(data: bytes, msgtype: str):
    return TYPESTORE.deserialize_cdr(data, msgtype)


def stamp_ns_of(msg) -> int:
    return msg.header.stamp.sec * NS_PER_S + msg.header.stamp.nanosec


def bits(values) -> np.ndarray:
    """Float64 values as their bit patterns, so that -0.0, NaN and denormals compare exactly."""
    return np.asarray(values, dtype=np.float64).reshape(-1).view(np.int64)
