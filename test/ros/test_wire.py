"""The graph's CDR codecs against rclpy's own serializer (an independent implementation)."""

import math
import random

from builtin_interfaces.msg import Time
from geometry_msgs.msg import WrenchStamped
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from flexjoint_ros.codec import MessageError
from flexjoint_ros.ros.convert import joint_state, wrench
from flexjoint_ros.ros.wire import clock_bytes, JointStateCodec, WrenchCodec

NAMES = ('joint1', 'joint2')
FRAME = 'tool0'


def _values(rng, n=2):
    return [rng.uniform(-1e3, 1e3) for _ in range(n)]


def test_joint_state_bytes_are_what_rclpy_reads_and_writes():
    rng = random.Random(3)
    codec = JointStateCodec(NAMES)
    for _ in range(200):
        stamp_ns = rng.randrange(0, 10**12)
        p, v, e = _values(rng), _values(rng), _values(rng)
        data = codec.encode(stamp_ns, p, v, e)
        msg = deserialize_message(data, JointState)
        assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == stamp_ns
        assert msg.header.frame_id == '' and list(msg.name) == list(NAMES)
        assert (list(msg.position), list(msg.velocity), list(msg.effort)) == (p, v, e)
        reference = serialize_message(joint_state(stamp_ns, NAMES, p, v, e))
        assert len(reference) == len(data)
        # rclpy's bytes take the fast path too, whatever its padding holds
        assert codec.decode(reference) == (stamp_ns, tuple(p), tuple(v), tuple(e))
        assert codec.decode(data) == (stamp_ns, tuple(p), tuple(v), tuple(e))


def test_wrench_bytes_are_what_rclpy_reads_and_writes():
    rng = random.Random(4)
    codec = WrenchCodec(FRAME)
    for _ in range(200):
        stamp_ns = rng.randrange(0, 10**12)
        f = _values(rng)
        data = codec.encode(stamp_ns, f)
        msg = deserialize_message(data, WrenchStamped)
        assert msg.header.frame_id == FRAME
        assert (msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z) == (f[0], f[1], 0.0)
        assert (msg.wrench.torque.x, msg.wrench.torque.y, msg.wrench.torque.z) == (0, 0, 0)
        reference = serialize_message(wrench(stamp_ns, f, FRAME))
        assert codec.decode(reference) == (stamp_ns, tuple(f))
        assert codec.decode(data) == (stamp_ns, tuple(f))


def test_clock_bytes_are_what_rclpy_writes():
    rng = random.Random(5)
    for stamp_ns in [0, 999_999_999, 10**9] + [rng.randrange(0, 10**12) for _ in range(200)]:
        sec, nanosec = divmod(stamp_ns, 10**9)
        reference = serialize_message(Clock(clock=Time(sec=sec, nanosec=nanosec)))
        assert clock_bytes(stamp_ns) == reference
        msg = deserialize_message(clock_bytes(stamp_ns), Clock)
        assert msg.clock.sec * 10**9 + msg.clock.nanosec == stamp_ns


def test_other_layouts_take_the_general_decoder():
    codec = JointStateCodec(NAMES)
    # joints in the other order are put back in the node's order
    msg = joint_state(5, ('joint2', 'joint1'), [2.0, 1.0], [20.0, 10.0], [0.2, 0.1])
    assert codec.decode(serialize_message(msg)) == (5, (1.0, 2.0), (10.0, 20.0), (0.1, 0.2))
    msg.header.frame_id = 'base_link'
    assert codec.decode(serialize_message(msg))[1] == (1.0, 2.0)


@pytest.mark.parametrize('change, reason', [
    (lambda m: setattr(m, 'name', ['joint1', 'jointX']), 'joint names'),
    (lambda m: setattr(m, 'velocity', [1.0]), 'velocity has 1 entries'),
    (lambda m: setattr(m, 'position', [math.nan, 0.0]), 'position has a non-finite'),
    (lambda m: setattr(m, 'effort', [0.0, math.inf]), 'effort has a non-finite'),
])
def test_bad_joint_states_are_refused_with_the_reason(change, reason):
    msg = joint_state(5, NAMES, [1.0, 2.0], [3.0, 4.0], [5.0, 6.0])
    change(msg)
    with pytest.raises(MessageError, match=reason):
        JointStateCodec(NAMES).decode(serialize_message(msg))


def test_non_finite_values_on_the_fast_path_are_refused():
    codec = JointStateCodec(NAMES)
    with pytest.raises(MessageError, match='velocity has a non-finite'):
        codec.decode(codec.encode(1, [0.0, 0.0], [0.0, math.nan], [0.0, 0.0]))
    with pytest.raises(MessageError, match='force has a non-finite'):
        WrenchCodec(FRAME).decode(WrenchCodec(FRAME).encode(1, [math.inf, 0.0]))


@pytest.mark.parametrize('field', range(3))
@pytest.mark.parametrize('joint', range(2))
@pytest.mark.parametrize('bad', [math.nan, math.inf, -math.inf])
def test_the_fast_path_names_the_field_that_is_not_finite(field, joint, bad):
    codec = JointStateCodec(NAMES)
    arrays = [[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]]
    arrays[field][joint] = bad
    data = codec.encode(1, *arrays)
    assert len(data) == codec.size   # the fast path's layout
    name = ('position', 'velocity', 'effort')[field]
    with pytest.raises(MessageError, match=f'^{name} has a non-finite'):
        codec.decode(data)


@pytest.mark.parametrize('part, axis', [(p, a) for p in ('force', 'torque') for a in 'xyz'])
def test_a_non_finite_force_or_torque_is_named_on_the_fast_path(part, axis):
    msg = wrench(1, [1.0, 2.0], FRAME)
    setattr(getattr(msg.wrench, part), axis, math.nan)
    data = serialize_message(msg)
    assert len(data) == WrenchCodec(FRAME).size
    with pytest.raises(MessageError, match=f'^{part} has a non-finite'):
        WrenchCodec(FRAME).decode(data)


def test_truncated_and_foreign_bytes_are_refused():
    codec = JointStateCodec(NAMES)
    data = codec.encode(1, [0.0, 0.0], [0.0, 0.0], [0.0, 0.0])
    for bad in (data[:-3], data[:6], b'', b'\x01\x00' + data[2:]):
        with pytest.raises(MessageError, match='undecodable'):
            codec.decode(bad)
    other = WrenchStamped()
    other.header.frame_id = 'flange'
    with pytest.raises(MessageError, match="frame 'flange' is not 'tool0'"):
        WrenchCodec(FRAME).decode(serialize_message(other))


def test_ros_imports_no_bag_and_codec_no_rclpy():
    # ros/ sits below the bag package's users, and bag/ uses the codec: no rclpy in codec.
    import subprocess
    import sys

    code = ('import sys, flexjoint_ros.codec; '
            "assert not [m for m in sys.modules if m.split('.')[0] in "
            "('rclpy', 'sensor_msgs', 'geometry_msgs')], 'codec imports rclpy'; "
            'import flexjoint_ros.ros.wire, flexjoint_ros.ros.convert, '
            'flexjoint_ros.ros.lockstep, flexjoint_ros.ros.parameters, '
            'flexjoint_ros.ros.diagnostics, '
            'flexjoint_ros.ros.spin, flexjoint_ros.ros.param_log; '
            "bad = [m for m in sys.modules if m.startswith('flexjoint_ros.bag')]; "
            'print(bad); sys.exit(1 if bad else 0)')
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 0, result.stdout + result.stderr
