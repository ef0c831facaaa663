"""
Prototype for bench/graph_speed.py --raw-prototype: per-step messages as CDR bytes.

The graph's JointState and WrenchStamped go out and come in without rclpy message
objects. Loaded by sitecustomize.py when FJB_HOOK_RAW=1; nothing in flexjoint_ros is
edited.

- ``flexjoint_ros.ros.convert.joint_state`` and ``wrench`` return the CDR bytes of the
  message (a serialized template of the layout, stamp and values written in place; other
  layouts fall back to the original functions), which ``Publisher.publish`` sends as they
  are;
- every JointState and WrenchStamped subscription is made raw, and its callback gets a
  light object with the fields the nodes read (``header.stamp``, ``header.frame_id``,
  ``name``, ``position``, ``velocity``, ``effort``, ``wrench.force``) decoded with struct
  from bytes of the template layout (other bytes: rclpy's deserialize_message).

The values are the same float64, so the graph computes the same; bench/graph_speed.py
checks that the recorded runs are equal.
"""

import struct

from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

import flexjoint_ros.ros.convert as convert

_STAMP = struct.Struct('<iI')
_PAIR = struct.Struct('<2d')
_NS = 1_000_000_000


class _Obj:
    __slots__ = ('__dict__',)

    def __init__(self, **fields):
        self.__dict__.update(fields)


def _layout(frame_id: str, strings=None, arrays=None, doubles=0):
    """
    Offsets in the CDR of a Header message: (fixed byte ranges, offsets of float64 runs).

    Fixed ranges hold what a layout is recognised by (string lengths and bytes, sequence
    counts); padding, which rclpy does not zero, is in none of them. ``strings`` is a
    string sequence after the header, ``arrays`` the lengths of float64 sequences after
    it; ``doubles`` is a run of plain float64 after the header instead.
    """
    fixed, runs = [], []
    rel = 8                      # after the stamp (int32 sec, uint32 nanosec)

    def at(n):
        nonlocal rel
        rel = (rel + n - 1) // n * n
        return 4 + rel           # offsets count from the byte after the CDR header

    def string(text):
        nonlocal rel
        start = at(4)
        rel += 4 + len(text.encode()) + 1
        fixed.append((start, 4 + rel))

    string(frame_id)
    if strings is not None:
        start = at(4)
        rel += 4
        fixed.append((start, 4 + rel))
        for text in strings:
            string(text)
    for count in arrays or ():
        start = at(4)
        rel += 4
        fixed.append((start, 4 + rel))
        if count:
            runs.append(at(8))
            rel += 8 * count
    if doubles:
        runs.append(at(8))
        rel += 8 * doubles
    return fixed, runs, 4 + rel


class _JointStateLayout:
    """CDR of a 2-joint JointState with fixed names: the stamp and 3 float64 pairs vary."""

    def __init__(self, names):
        probe = JointState()
        probe.name = list(names)
        probe.position, probe.velocity, probe.effort = [1.5, 1.5], [2.5, 2.5], [3.5, 3.5]
        self.template = serialize_message(probe)
        self.fixed, self.pairs, size = _layout('', list(names), (2, 2, 2))
        assert size == len(self.template)
        assert [_PAIR.unpack_from(self.template, o) for o in self.pairs] == [
            (1.5, 1.5), (2.5, 2.5), (3.5, 3.5)]
        self.names = list(names)
        self.size = size

    def encode(self, stamp_ns, position, velocity, effort) -> bytes:
        out = bytearray(self.template)
        _STAMP.pack_into(out, 4, stamp_ns // _NS, stamp_ns % _NS)
        p, v, e = self.pairs
        _PAIR.pack_into(out, p, float(position[0]), float(position[1]))
        _PAIR.pack_into(out, v, float(velocity[0]), float(velocity[1]))
        _PAIR.pack_into(out, e, float(effort[0]), float(effort[1]))
        return bytes(out)

    def decode(self, data):
        if len(data) != self.size or data[:4] != self.template[:4]:
            return None
        template = self.template
        for a, b in self.fixed:
            if data[a:b] != template[a:b]:
                return None
        sec, nanosec = _STAMP.unpack_from(data, 4)
        p, v, e = self.pairs
        return _Obj(header=_Obj(stamp=_Obj(sec=sec, nanosec=nanosec), frame_id=''),
                    name=self.names, position=_PAIR.unpack_from(data, p),
                    velocity=_PAIR.unpack_from(data, v), effort=_PAIR.unpack_from(data, e))


class _WrenchLayout:
    """CDR of a WrenchStamped in one frame: the stamp and F_x, F_y vary (F_z, torque 0)."""

    def __init__(self, frame_id: str):
        probe = WrenchStamped()
        probe.header.frame_id = frame_id
        probe.wrench.force.x, probe.wrench.force.y = 1.5, 2.5
        self.template = serialize_message(probe)
        self.fixed, (self.force,), size = _layout(frame_id, doubles=6)
        assert size == len(self.template)
        assert _PAIR.unpack_from(self.template, self.force) == (1.5, 2.5)
        self.frame_id = frame_id
        self.size = size
        self.vector = struct.Struct('<3d')

    def encode(self, stamp_ns, force_xy) -> bytes:
        out = bytearray(self.template)
        _STAMP.pack_into(out, 4, stamp_ns // _NS, stamp_ns % _NS)
        _PAIR.pack_into(out, self.force, float(force_xy[0]), float(force_xy[1]))
        return bytes(out)

    def decode(self, data):
        if len(data) != self.size or data[:4] != self.template[:4]:
            return None
        for a, b in self.fixed:
            if data[a:b] != self.template[a:b]:
                return None
        sec, nanosec = _STAMP.unpack_from(data, 4)
        x, y, z = self.vector.unpack_from(data, self.force)
        return _Obj(header=_Obj(stamp=_Obj(sec=sec, nanosec=nanosec), frame_id=self.frame_id),
                    wrench=_Obj(force=_Obj(x=x, y=y, z=z)))


_joint_layouts = {}
_wrench_layouts = {}
_original_joint_state = convert.joint_state
_original_wrench = convert.wrench


def joint_state(stamp_ns, names, position, velocity, effort):
    names = tuple(names)
    if len(names) != 2 or not (len(position) == len(velocity) == len(effort) == 2):
        return _original_joint_state(stamp_ns, names, position, velocity, effort)
    layout = _joint_layouts.get(names)
    if layout is None:
        layout = _joint_layouts[names] = _JointStateLayout(names)
    return layout.encode(stamp_ns, position, velocity, effort)


def wrench(stamp_ns, force_xy, frame_id):
    layout = _wrench_layouts.get(frame_id)
    if layout is None:
        layout = _wrench_layouts[frame_id] = _WrenchLayout(frame_id)
    return layout.encode(stamp_ns, force_xy)


def _decoder(msg_type):
    layouts = _joint_layouts if msg_type is JointState else _wrench_layouts

    def decode(data):
        for layout in layouts.values():
            msg = layout.decode(data)
            if msg is not None:
                return msg
        msg = deserialize_message(data, msg_type)
        # learn the layout of what arrived, so that the next ones decode fast
        if msg_type is JointState and len(msg.name) == 2 and len(msg.position) == 2 \
                and len(msg.velocity) == 2 and len(msg.effort) == 2:
            names = tuple(msg.name)
            if names not in layouts:
                layouts[names] = _JointStateLayout(names)
        elif msg_type is WrenchStamped and msg.header.frame_id not in layouts:
            layouts[msg.header.frame_id] = _WrenchLayout(msg.header.frame_id)
        return msg
    return decode


def install() -> None:
    convert.joint_state = joint_state
    convert.wrench = wrench
    original_create = Node.create_subscription

    def create_subscription(node, msg_type, topic, callback, qos_profile, *args, **kwargs):
        if msg_type in (JointState, WrenchStamped) and not kwargs.get('raw', False):
            decode = _decoder(msg_type)
            kwargs['raw'] = True
            inner = callback

            def callback(data):
                return inner(decode(data))
        return original_create(node, msg_type, topic, callback, qos_profile, *args, **kwargs)

    Node.create_subscription = create_subscription
