"""BagWriter -> reader round trips, and the same bags read by rosbags and by mcap alone."""

from pathlib import Path
import subprocess
import sys

from bag_helpers import (
    bits,
    cdr,
    CLOCK,
    clock,
    deserialize,
    JOINT_STATE,
    joint_state,
    STRING,
    string,
    WRENCH_STAMPED,
    wrench_stamped,
)
from import_helpers import imported_modules, package_imports
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.interfaces import QosDurability, QosHistory, QosReliability
import yaml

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

REPO = Path(__file__).resolve().parents[2]
PERIOD_NS = 100_000
N = 300
NAMES = ['joint1', 'joint2']
CUSTOM = {'scenario': 'paper', 'version': '0.1.0', 'note': 'a: b\nc: [1, 2]'}
QOS = [{
    'history': 'keep_last', 'depth': 10, 'reliability': 'reliable',
    'durability': 'transient_local', 'deadline': {'sec': 9223372036, 'nsec': 854775807},
    'lifespan': {'sec': 9223372036, 'nsec': 854775807}, 'liveliness': 'automatic',
    'liveliness_lease_duration': {'sec': 9223372036, 'nsec': 854775807},
    'avoid_ros_namespace_conventions': False,
}]


def expected_joint_states():
    k = np.arange(N)
    position = np.stack([np.sin(k * 1e-3), -0.0 * k - 1e-300], axis=1)
    velocity = np.stack([np.cos(k * 1e-3), k * 1e200], axis=1)
    effort = np.stack([k * 0.5, -k * 0.25], axis=1)
    return k * PERIOD_NS, position, velocity, effort


def write_sample_bag(path: Path, chunk_size_bytes: int = 4096) -> None:
    stamps, position, velocity, effort = expected_joint_states()
    with BagWriter(path, CUSTOM, chunk_size_bytes=chunk_size_bytes) as writer:
        run_info = writer.add_topic('/flexjoint/run_info', STRING, QOS)
        clock_topic = writer.add_topic('/clock', CLOCK)
        joints = writer.add_topic('/plant/joint_states', JOINT_STATE)
        wrench = writer.add_topic('/estimated_wrench', WRENCH_STAMPED, yaml.safe_dump(QOS))
        writer.write_raw(run_info, 0, cdr(string('scenario: paper\n')))
        for k, stamp in enumerate(stamps):
            stamp = int(stamp)
            if k % 10 == 0:
                writer.write_raw(clock_topic, stamp, cdr(clock(stamp)))
            writer.write_raw(joints, stamp, cdr(joint_state(
                stamp, NAMES, position[k], velocity[k], effort[k])))
            writer.write_raw(wrench, stamp, cdr(wrench_stamped(
                stamp, [k, 2.0 * k, -0.0], [0.0, 0.0, 0.0])))


@pytest.fixture
def sample_bag(tmp_path):
    path = tmp_path / 'run'
    write_sample_bag(path)
    return path


def test_joint_states_round_trip(sample_bag):
    stamps, position, velocity, effort = expected_joint_states()
    result = read_joint_states(sample_bag, '/plant/joint_states')
    assert result['names'] == NAMES
    assert result['stamp_ns'].dtype == np.int64
    np.testing.assert_array_equal(result['stamp_ns'], stamps)
    for field, expected in (('position', position), ('velocity', velocity),
                            ('effort', effort)):
        assert result[field].shape == (N, 2)
        np.testing.assert_array_equal(bits(result[field]), bits(expected))


def test_wrenches_strings_counts_and_custom_data_round_trip(sample_bag):
    result = read_wrenches(sample_bag, '/estimated_wrench')
    k = np.arange(N)
    np.testing.assert_array_equal(result['stamp_ns'], k * PERIOD_NS)
    np.testing.assert_array_equal(bits(result['force']),
                                  bits(np.stack([k, 2.0 * k, -0.0 * k], axis=1)))
    np.testing.assert_array_equal(result['torque'], np.zeros((N, 3)))
    assert result['frame_id'] == 'tool0'
    assert read_strings(sample_bag, '/flexjoint/run_info') == [(0, 'scenario: paper\n')]
    assert topic_counts(sample_bag) == {'/flexjoint/run_info': 1, '/clock': N // 10,
                                        '/plant/joint_states': N, '/estimated_wrench': N}
    assert custom_data(sample_bag) == CUSTOM
    bag = open_bag(sample_bag)
    assert bag.topics['/clock'] == CLOCK
    assert len(bag.mcap_index.summary.chunk_indexes) > 10  # the small chunk size was honoured


def test_metadata_yaml_has_custom_data_and_offered_qos(sample_bag):
    info = yaml.safe_load((sample_bag / 'metadata.yaml').read_text())
    info = info['rosbag2_bagfile_information']
    assert info['version'] == 9 and info['storage_identifier'] == 'mcap'
    assert info['custom_data'] == CUSTOM
    topics = {t['topic_metadata']['name']: t for t in info['topics_with_message_count']}
    assert topics['/flexjoint/run_info']['topic_metadata']['offered_qos_profiles'] == QOS
    assert topics['/estimated_wrench']['topic_metadata']['offered_qos_profiles'] == QOS
    assert topics['/clock']['topic_metadata']['offered_qos_profiles'] == []
    assert topics['/plant/joint_states']['message_count'] == N


def test_rosbags_anyreader_reads_the_bag(sample_bag):
    stamps, position, _, _ = expected_joint_states()
    with AnyReader([sample_bag]) as reader:
        connections = {c.topic: c for c in reader.connections}
        qos = connections['/flexjoint/run_info'].ext.offered_qos_profiles[0]
        assert qos.durability == QosDurability.TRANSIENT_LOCAL
        assert qos.reliability == QosReliability.RELIABLE
        assert qos.history == QosHistory.KEEP_LAST
        joints = connections['/plant/joint_states']
        seen = []
        for connection, log_time, raw in reader.messages(connections=[joints]):
            msg = reader.deserialize(raw, connection.msgtype)
            seen.append((log_time, msg.header.stamp.nanosec, list(msg.name), msg.position))
        clocks = [t for _, t, _ in reader.messages(connections=[connections['/clock']])]
    assert [s[0] for s in seen] == list(stamps)
    assert all(s[0] == s[1] and s[2] == NAMES for s in seen)
    np.testing.assert_array_equal(bits([s[3] for s in seen]), bits(position))
    assert clocks == list(stamps[::10])


def test_mcap_decodes_from_the_embedded_schemas_alone(sample_bag):
    # No typestore, no ROS: mcap_ros2 builds its decoders from the file's schemas.
    decoded = {}
    with open(sample_bag / 'run.mcap', 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert {s.encoding for s in summary.schemas.values()} == {'ros2msg'}
        for schema, channel, message, msg in reader.iter_decoded_messages():
            decoded.setdefault(channel.topic, []).append((schema.name, message.log_time, msg))
    name, log_time, joints = decoded['/plant/joint_states'][7]
    assert name == JOINT_STATE and log_time == 7 * PERIOD_NS
    assert joints.header.stamp.nanosec == 7 * PERIOD_NS and list(joints.name) == NAMES
    assert list(joints.effort) == [3.5, -1.75]
    name, log_time, wrench = decoded['/estimated_wrench'][3]
    assert (wrench.wrench.force.x, wrench.wrench.force.y) == (3.0, 6.0)
    assert wrench.header.frame_id == 'tool0'
    assert decoded['/clock'][2][2].clock.nanosec == 20 * PERIOD_NS
    assert decoded['/flexjoint/run_info'][0][2].data == 'scenario: paper\n'
    assert len(decoded['/plant/joint_states']) == N


def test_reader_groups_layouts_and_falls_back_per_message(tmp_path):
    # Frame ids of one length but different text make many layouts of one size; other
    # lengths make other sizes; empty arrays come back as NaN rows.
    path = tmp_path / 'mixed'
    rng = np.random.default_rng(3)
    expected = []
    with BagWriter(path, {}) as writer:
        topic = writer.add_topic('/j', JOINT_STATE)
        for k in range(400):
            frame = ('f%02d' % (k % 20)) if k % 3 else 'x' * (k % 7)
            values = rng.normal(size=(3, 2))
            velocity = [] if k % 11 == 0 else values[1]
            data = cdr(joint_state(1000 - k, NAMES, values[0], velocity, values[2], frame))
            writer.write_raw(topic, 1000 - k, data)
            expected.append(deserialize(data, JOINT_STATE))
    result = read_joint_states(path, '/j')
    expected.reverse()  # log times run backwards: the reader sorts them
    np.testing.assert_array_equal(result['stamp_ns'], [1000 - k for k in range(399, -1, -1)])
    for i, msg in enumerate(expected):
        np.testing.assert_array_equal(result['position'][i], msg.position)
        if len(msg.velocity):
            np.testing.assert_array_equal(result['velocity'][i], msg.velocity)
        else:
            assert np.all(np.isnan(result['velocity'][i]))


def test_empty_topic_and_empty_bag(tmp_path):
    path = tmp_path / 'empty'
    with BagWriter(path, {'a': 'b'}) as writer:
        writer.add_topic('/plant/joint_states', JOINT_STATE)
    assert topic_counts(path) == {'/plant/joint_states': 0}
    assert custom_data(path) == {'a': 'b'}
    with pytest.raises(BagError, match='is empty: it holds no message'):
        read_joint_states(path, '/plant/joint_states')
    result = read_joint_states(open_bag(path, allow_empty=True), '/plant/joint_states')
    assert result['stamp_ns'].shape == (0,) and result['names'] == []


def test_writer_closes_the_bag_when_the_with_block_raises(tmp_path):
    path = tmp_path / 'raised'
    with pytest.raises(RuntimeError, match='boom'):
        with BagWriter(path, {}) as writer:
            topic = writer.add_topic('/chatter', STRING)
            writer.write_raw(topic, 5, cdr(string('kept')))
            raise RuntimeError('boom')
    assert read_strings(path, '/chatter') == [(5, 'kept')]


@pytest.mark.parametrize('call, error, words', [
    (lambda w: w.add_topic('relative', STRING), ValueError, 'absolute'),
    (lambda w: w.add_topic('/x', 'my_msgs/msg/Unknown'), BagError, 'not known'),
    (lambda w: w.add_topic('/x', STRING, [{'depth': 1}]), ValueError, 'offered_qos'),
    (lambda w: w.write_raw(w.add_topic('/x', STRING), -1, b''), ValueError, 'log_time_ns'),
    (lambda w: w.write_raw(w.add_topic('/x', STRING), 1.5, b''), TypeError, 'log_time_ns'),
])
def test_writer_refuses_bad_input(tmp_path, call, error, words):
    with BagWriter(tmp_path / 'bad', {}) as writer:
        with pytest.raises(error, match=words):
            call(writer)


def test_writer_refuses_an_existing_path_and_bad_arguments(tmp_path):
    with pytest.raises(BagError, match='exists already'):
        BagWriter(tmp_path, {})
    with pytest.raises(TypeError, match='custom_data'):
        BagWriter(tmp_path / 'a', {'k': 1})
    with pytest.raises(ValueError, match='chunk_size_bytes'):
        BagWriter(tmp_path / 'b', {}, chunk_size_bytes=2**21)


def test_the_bag_package_imports_no_rclpy():
    # It sits below the recorder node and the tools: numpy, yaml, rosbags and mcap only.
    code = ('import sys, flexjoint_ros.bag, flexjoint_ros.bag.recover; '
            "bad = sorted(m for m in sys.modules if m.split('.')[0] in "
            "('rclpy', 'sensor_msgs', 'std_msgs', 'geometry_msgs', 'rosgraph_msgs')); "
            'print(bad); sys.exit(1 if bad else 0)')
    result = subprocess.run([sys.executable, '-c', code], cwd=REPO, capture_output=True,
                            text=True, timeout=60)
    assert result.returncode == 0, result.stdout + result.stderr


def test_the_bag_package_imports_nothing_from_ros_at_any_depth():
    # bag/ sits below the recorder node and the tools, beside ros/: the CDR layouts it
    # shares with the graph's codecs come from flexjoint_ros.codec, not from ros/wire
    def from_ros(imports):
        return [(line, name) for line, name in imports
                if name.startswith(('flexjoint_ros.ros', 'flexjoint_ros.nodes', 'rclpy'))]

    lazy = imported_modules('def f():\n    from ..ros.wire import stamps_ns\n',
                            'flexjoint_ros.bag')
    assert from_ros(lazy) == [(2, 'flexjoint_ros.ros.wire.stamps_ns')]
    found = package_imports(REPO / 'flexjoint_ros' / 'bag', 'flexjoint_ros.bag')
    assert {file: from_ros(imports) for file, imports in found.items() if from_ros(imports)} == {}


def _rosbags_reference(src: Path, path: Path) -> None:
    """Write the messages of bag ``src``, with its topics, with rosbags' rosbag2 writer."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    from flexjoint_ros.bag.writer import qos_profiles, typestore

    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    for key, value in CUSTOM.items():
        writer.set_custom_data(key, value)
    with writer:
        conns = {}
        for topic, msgtype, qos in (('/flexjoint/run_info', STRING, QOS), ('/clock', CLOCK, []),
                                    ('/plant/joint_states', JOINT_STATE, []),
                                    ('/estimated_wrench', WRENCH_STAMPED, QOS)):
            conns[topic] = writer.add_connection(topic, msgtype, typestore=typestore(),
                                                 offered_qos_profiles=qos_profiles(qos))
        with open(src / f'{src.name}.mcap', 'rb') as stream:
            for _, channel, message in make_reader(stream).iter_messages(log_time_order=False):
                writer.write(conns[channel.topic], message.log_time, message.data)


def _keys(tree):
    """Return the nested key structure of a YAML tree (lists by their first item)."""
    if isinstance(tree, dict):
        return {key: _keys(value) for key, value in tree.items()}
    if isinstance(tree, list):
        return [_keys(tree[0])] if tree else []
    return type(tree).__name__


def test_metadata_yaml_is_rosbag2_s_layout(tmp_path):
    # rosbags' writer makes rosbag2's metadata.yaml (version 9, rosbag2 Jazzy): ours must
    # have the same fields and, but for ros_distro, the same values for the same messages.
    write_sample_bag(tmp_path / 'ours')
    _rosbags_reference(tmp_path / 'ours', tmp_path / 'reference' / 'ours')

    def info(path):
        return yaml.safe_load((path / 'metadata.yaml').read_text())[
            'rosbag2_bagfile_information']

    ours, reference = info(tmp_path / 'ours'), info(tmp_path / 'reference' / 'ours')
    assert _keys(ours) == _keys(reference)
    assert (ours.pop('ros_distro'), reference.pop('ros_distro')) == ('jazzy', 'rosbags')
    assert ours == reference
    # and the MCAP records rosbag2 readers use: schemas, channel metadata, rosbag2 metadata
    with open(tmp_path / 'ours' / 'ours.mcap', 'rb') as a, \
            open(tmp_path / 'reference' / 'ours' / 'ours.mcap', 'rb') as b:
        mine, theirs = make_reader(a), make_reader(b)
        assert mine.get_header().profile == theirs.get_header().profile == 'ros2'
        s_mine, s_theirs = mine.get_summary(), theirs.get_summary()
        assert [(s.name, s.encoding, s.data) for s in s_mine.schemas.values()] == \
            [(s.name, s.encoding, s.data) for s in s_theirs.schemas.values()]
        for c_mine, c_theirs in zip(s_mine.channels.values(), s_theirs.channels.values()):
            assert (c_mine.topic, c_mine.message_encoding) == \
                (c_theirs.topic, c_theirs.message_encoding)
            assert yaml.safe_load(c_mine.metadata['offered_qos_profiles']) == \
                yaml.safe_load(c_theirs.metadata['offered_qos_profiles'])
            # rosbag2 Jazzy also stores the type hash on the channel
            topic = next(t for t in ours['topics_with_message_count']
                         if t['topic_metadata']['name'] == c_mine.topic)
            assert c_mine.metadata['topic_type_hash'] == \
                topic['topic_metadata']['type_description_hash']
        [record] = [m for m in mine.iter_metadata() if m.name == 'rosbag2']
        embedded = yaml.safe_load(record.metadata['serialized_metadata'])
        embedded.pop('ros_distro')
        assert embedded == ours


def test_chunks_are_zstd_with_crcs_that_validate(sample_bag):
    from mcap.reader import NonSeekingReader
    from mcap.records import Chunk, DataEnd
    from mcap.stream_reader import StreamReader

    with open(sample_bag / 'run.mcap', 'rb') as stream:
        records = list(StreamReader(stream, emit_chunks=True, validate_crcs=True).records)
    chunks = [r for r in records if isinstance(r, Chunk)]
    assert len(chunks) > 10 and all(c.compression == 'zstd' for c in chunks)
    assert all(c.uncompressed_crc != 0 for c in chunks)
    assert [r for r in records if isinstance(r, DataEnd)][0].data_section_crc != 0
    with open(sample_bag / 'run.mcap', 'rb') as stream:   # every chunk and the data section
        count = sum(1 for _ in NonSeekingReader(stream, validate_crcs=True).iter_messages())
    assert count == 1 + N // 10 + 2 * N


def test_bags_of_the_rosbags_writer_before_are_still_read(tmp_path):
    # Bags recorded before the mcap writer: rosbags' MCAP writer, no CRC, no compression.
    write_sample_bag(tmp_path / 'ours')
    _rosbags_reference(tmp_path / 'ours', tmp_path / 'old' / 'ours')
    old = tmp_path / 'old' / 'ours'
    with open(old / 'ours.mcap', 'rb') as stream:
        chunks = make_reader(stream).get_summary().chunk_indexes
    assert {c.compression for c in chunks} == {''}
    for topic, read in (('/plant/joint_states', read_joint_states),
                        ('/estimated_wrench', read_wrenches)):
        a, b = read(old, topic), read(tmp_path / 'ours', topic)
        for key in a:
            if isinstance(a[key], np.ndarray):
                np.testing.assert_array_equal(bits(a[key]), bits(b[key]))
            else:
                assert a[key] == b[key]
    assert read_strings(old, '/flexjoint/run_info') == [(0, 'scenario: paper\n')]
    assert topic_counts(old) == topic_counts(tmp_path / 'ours')
    assert custom_data(old) == CUSTOM
