"""The dedicated CDR decoders agree with rosbags' deserializer and with rclpy's bytes."""

import random
import struct

from bag_helpers import (
    bits,
    cdr,
    clock,
    deserialize,
    JOINT_STATE,
    joint_state,
    stamp_ns_of,
    string,
    WRENCH_STAMPED,
    wrench_stamped,
)
import numpy as np
import pytest

from flexjoint_ros.bag import cdr as fast

SPECIAL = [0.0, -0.0, 1e308, -1e308, 5e-324, -5e-324, 1e-300, 2.2250738585072014e-308,
           float('inf'), float('-inf'), float('nan')]
ALPHABET = 'abcdefghijklmnopqrstuvwxyz_0123456789/é'


def random_float(rng: random.Random) -> float:
    choice = rng.random()
    if choice < 0.3:
        return rng.choice(SPECIAL)
    if choice < 0.6:
        return rng.uniform(-1.0, 1.0) * 10.0 ** rng.randint(-300, 300)
    return rng.gauss(0.0, 1.0)


def random_text(rng: random.Random, max_length: int = 9) -> str:
    return ''.join(rng.choice(ALPHABET) for _ in range(rng.randint(0, max_length)))


def random_stamp_ns(rng: random.Random) -> int:
    return rng.choice([0, rng.randint(0, 10**9 - 1), rng.randint(0, 2**31 - 1) * 10**9
                       + rng.randint(0, 10**9 - 1)])


def random_joint_state(rng: random.Random):
    return joint_state(
        random_stamp_ns(rng),
        [random_text(rng) for _ in range(rng.randint(0, 3))],
        [random_float(rng) for _ in range(rng.randint(0, 3))],
        [random_float(rng) for _ in range(rng.randint(0, 3))],
        [random_float(rng) for _ in range(rng.randint(0, 3))],
        frame_id=random_text(rng))


def assert_same_joint_state(decoded, reference):
    assert decoded.stamp_ns == stamp_ns_of(reference)
    assert decoded.frame_id == reference.header.frame_id
    assert decoded.name == list(reference.name)
    for field in ('position', 'velocity', 'effort'):
        np.testing.assert_array_equal(bits(getattr(decoded, field)),
                                      bits(getattr(reference, field)))


def test_joint_state_decoder_equals_rosbags_on_random_messages():
    rng = random.Random(20240611)
    for _ in range(200):
        data = cdr(random_joint_state(rng))
        reference = deserialize(data, JOINT_STATE)
        assert_same_joint_state(fast.decode_joint_state(data), reference)
        msg, layout = fast.joint_state_layout(data)
        assert_same_joint_state(msg, reference)
        assert layout.size == len(data)
        for field, (offset, count) in layout.arrays.items():
            assert count == len(getattr(reference, field))
            if count:
                values = struct.unpack_from(f'<{count}d', data, offset)
                np.testing.assert_array_equal(bits(values), bits(getattr(reference, field)))


def test_wrench_stamped_decoder_equals_rosbags_on_random_messages():
    rng = random.Random(7)
    for _ in range(200):
        msg = wrench_stamped(random_stamp_ns(rng), [random_float(rng) for _ in range(3)],
                             [random_float(rng) for _ in range(3)], frame_id=random_text(rng))
        data = cdr(msg)
        reference = deserialize(data, WRENCH_STAMPED)
        decoded = fast.decode_wrench_stamped(data)
        assert decoded.stamp_ns == stamp_ns_of(reference)
        assert decoded.frame_id == reference.header.frame_id
        force = reference.wrench.force
        torque = reference.wrench.torque
        np.testing.assert_array_equal(bits(decoded.force), bits([force.x, force.y, force.z]))
        np.testing.assert_array_equal(bits(decoded.torque),
                                      bits([torque.x, torque.y, torque.z]))


def test_empty_sequences_add_no_alignment_padding():
    # After the names, the position count ends 4 bytes past an 8-byte boundary; an empty
    # position must not push the velocity count to the next 8-byte boundary.
    for names in ([], ['a'], ['ab', 'c']):
        data = cdr(joint_state(5, names, [], [1.5], [], frame_id='x'))
        decoded = fast.decode_joint_state(data)
        assert decoded.position == () and decoded.velocity == (1.5,) and decoded.effort == ()


def test_string_and_stamp():
    for text in ('', 'state: finished\nsteps: 3\n', 'é' * 5):
        assert fast.decode_string(cdr(string(text))) == text
    assert fast.stamp_ns(cdr(clock(12_345_678_901))) == 12_345_678_901
    assert fast.stamp_ns(cdr(joint_state(7, [], [], [], []))) == 7


def test_decoders_read_rclpy_bytes_with_junk_padding():
    # rclpy's serializer leaves padding bytes unzeroed and may add trailing bytes (rosbags'
    # deserializer refuses more than 3): the decoders must read the values all the same.
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    msg = JointState()
    msg.header.stamp.sec = 3
    msg.header.stamp.nanosec = 400
    msg.header.frame_id = 'ab'
    msg.name = ['joint1', 'j2']
    msg.velocity = [1.0, -0.0]
    msg.effort = [2.5, 1e-310]
    data = serialize_message(msg)
    decoded = fast.decode_joint_state(data)
    assert decoded == fast.JointStateMsg(3 * 10**9 + 400, 'ab', ['joint1', 'j2'], (),
                                         (1.0, -0.0), (2.5, 1e-310))


@pytest.mark.parametrize('data, words', [
    (b'\x00\x01', 'shorter than its 4-byte header'),
    (b'\x00\x00\x00\x00' + bytes(40), 'encapsulation'),
    (cdr(joint_state(1, ['joint1'], [1.0], [], []))[:-3], 'truncated'),
])
def test_bad_bytes_raise_value_error(data, words):
    with pytest.raises(ValueError, match=words):
        fast.decode_joint_state(data)
