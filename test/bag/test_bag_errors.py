"""A bad bag gives one BagError whose one-line message names the problem."""

from bag_helpers import cdr, JOINT_STATE, joint_state, STRING, string
import pytest

from flexjoint_ros.bag import (
    BagError,
    BagWriter,
    custom_data,
    open_bag,
    read_joint_states,
    read_strings,
    read_wrenches,
    topic_counts,
)


@pytest.fixture
def good_bag(tmp_path):
    path = tmp_path / 'good'
    with BagWriter(path, {'k': 'v'}, chunk_size_bytes=1024) as writer:
        joints = writer.add_topic('/plant/joint_states', JOINT_STATE)
        chatter = writer.add_topic('/chatter', STRING)
        for k in range(100):
            writer.write_raw(joints, k, cdr(joint_state(k, ['joint1'], [k], [k], [k])))
        writer.write_raw(chatter, 1, cdr(string('hi')))
    return path


def assert_bag_error(call, *words):
    with pytest.raises(BagError) as info:
        call()
    message = str(info.value)
    assert '\n' not in message, message
    for word in words:
        assert word in message, message
    return message


def test_missing_directory(tmp_path):
    assert_bag_error(lambda: open_bag(tmp_path / 'nope'), 'does not exist', 'nope')


def test_empty_directory(tmp_path):
    (tmp_path / 'empty').mkdir()
    assert_bag_error(lambda: open_bag(tmp_path / 'empty'), 'is empty', 'no metadata.yaml')


def test_not_a_directory(tmp_path):
    (tmp_path / 'file.mcap').write_bytes(b'')
    assert_bag_error(lambda: open_bag(tmp_path / 'file.mcap'), 'not a bag directory')


def test_missing_metadata_points_to_recover(good_bag):
    (good_bag / 'metadata.yaml').unlink()
    assert_bag_error(lambda: open_bag(good_bag), 'no metadata.yaml', 'flexjoint bag recover')


def test_missing_mcap(good_bag):
    (good_bag / 'good.mcap').unlink()
    assert_bag_error(lambda: read_joint_states(good_bag, '/plant/joint_states'),
                     'no .mcap file', 'good.mcap')


def test_zero_byte_mcap(good_bag):
    (good_bag / 'good.mcap').write_bytes(b'')
    assert_bag_error(lambda: open_bag(good_bag), 'empty (0 bytes)')


@pytest.mark.parametrize('keep', [0.5, 0.98, 0.9999])
def test_truncated_mcap_points_to_recover(good_bag, keep):
    mcap_path = good_bag / 'good.mcap'
    data = mcap_path.read_bytes()
    mcap_path.write_bytes(data[:int(len(data) * keep)])
    message = assert_bag_error(lambda: topic_counts(good_bag), 'not a complete MCAP file',
                               'flexjoint bag recover')
    assert str(good_bag) in message


def test_garbage_metadata(good_bag):
    (good_bag / 'metadata.yaml').write_text('just: [a, list')
    assert_bag_error(lambda: custom_data(good_bag), 'metadata.yaml is not rosbag2 metadata')


def test_unknown_topic_and_wrong_type(good_bag):
    assert_bag_error(lambda: read_joint_states(good_bag, '/nope'), 'no topic /nope',
                     '/plant/joint_states')
    assert_bag_error(lambda: read_wrenches(good_bag, '/plant/joint_states'),
                     'is sensor_msgs/msg/JointState', 'not geometry_msgs/msg/WrenchStamped')
    assert_bag_error(lambda: read_strings(good_bag, '/plant/joint_states'), 'not std_msgs')


def test_joint_names_that_change(tmp_path):
    path = tmp_path / 'names'
    with BagWriter(path, {}) as writer:
        topic = writer.add_topic('/j', JOINT_STATE)
        writer.write_raw(topic, 1, cdr(joint_state(1, ['a', 'b'], [1, 2], [], [])))
        writer.write_raw(topic, 2, cdr(joint_state(2, ['b', 'a'], [1, 2], [], [])))
    assert_bag_error(lambda: read_joint_states(path, '/j'), 'joint names change')


def _chunk_payload_flip_only_the_crc_sees(data: bytes, chunk) -> int:
    """Return a byte of ``chunk``'s zstd payload whose flip still decompresses, wrongly."""
    import zstandard

    # record head 9, times 16, uncompressed size 8, crc 4, compression 4 + 4, data size 8
    start = chunk.chunk_start_offset + 9 + 16 + 8 + 4 + 4 + len('zstd') + 8
    end = chunk.chunk_start_offset + chunk.chunk_length
    good = zstandard.decompress(data[start:end], chunk.uncompressed_size)
    for at in range((start + end) // 2, end):
        damaged = bytearray(data[start:end])
        damaged[at - start] ^= 0x10
        try:
            records = zstandard.decompress(bytes(damaged), chunk.uncompressed_size)
        except zstandard.ZstdError:
            continue
        if len(records) == len(good) and records != good:
            return at
    raise AssertionError('no byte of the chunk decompresses to other records')


def test_a_flipped_byte_inside_a_chunk_is_found_by_its_crc_and_named(good_bag):
    from mcap.reader import make_reader

    mcap_path = good_bag / 'good.mcap'
    with open(mcap_path, 'rb') as stream:
        chunks = sorted(make_reader(stream).get_summary().chunk_indexes,
                        key=lambda c: c.chunk_start_offset)
    assert len(chunks) >= 4
    data = bytearray(mcap_path.read_bytes())
    # damage the record structure cannot show: the records still parse, one value is wrong
    at = _chunk_payload_flip_only_the_crc_sees(bytes(data), chunks[2])
    data[at] ^= 0x10
    mcap_path.write_bytes(bytes(data))
    assert topic_counts(good_bag)['/plant/joint_states'] == 100   # the summary is intact
    message = assert_bag_error(lambda: read_joint_states(good_bag, '/plant/joint_states'),
                               str(good_bag), f'chunk 3 of {len(chunks)}',
                               f'at byte {chunks[2].chunk_start_offset}', 'is damaged',
                               'its CRC does not match')
    assert 'log times' in message


def test_a_chunk_that_does_not_decompress_is_named(good_bag):
    from mcap.reader import make_reader

    mcap_path = good_bag / 'good.mcap'
    with open(mcap_path, 'rb') as stream:
        chunk = sorted(make_reader(stream).get_summary().chunk_indexes,
                       key=lambda c: c.chunk_start_offset)[1]
    data = bytearray(mcap_path.read_bytes())
    # the zstd frame's magic number, the first 4 bytes of the payload
    payload = chunk.chunk_start_offset + 9 + 16 + 8 + 4 + 4 + len('zstd') + 8
    data[payload] ^= 0xFF
    mcap_path.write_bytes(bytes(data))
    assert_bag_error(lambda: read_joint_states(good_bag, '/plant/joint_states'),
                     'chunk 2 of', 'is damaged', 'zstd do not decompress')
