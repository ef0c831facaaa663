"""recover() salvages every complete chunk of a bag whose writer died."""

import shutil

from bag_helpers import cdr, CLOCK, clock, JOINT_STATE, joint_state, STRING, string
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Message
from mcap.stream_reader import breakup_chunk, StreamReader
import numpy as np
import pytest
import yaml

from flexjoint_ros.bag import (
    BagError,
    BagWriter,
    custom_data,
    open_bag,
    read_joint_states,
    read_strings,
    recover,
    topic_counts,
)

N = 2000
RUN_INFO = 'scenario: paper\nnodes: {plant: {control_period_s: 0.0001}}\nversion: 0.1.0\n'
QOS = [{
    'history': 'keep_all', 'depth': 0, 'reliability': 'reliable',
    'durability': 'transient_local', 'deadline': {'sec': 0, 'nsec': 0},
    'lifespan': {'sec': 0, 'nsec': 0}, 'liveliness': 'automatic',
    'liveliness_lease_duration': {'sec': 0, 'nsec': 0},
    'avoid_ros_namespace_conventions': False,
}]


def write_run(path, writer_hook=None):
    with BagWriter(path, {'scenario': 'paper', 'seed': '3'}, chunk_size_bytes=2048) as writer:
        info = writer.add_topic('/flexjoint/run_info', STRING, QOS)
        writer.write_raw(info, 0, cdr(string(RUN_INFO)))
        clock_topic = writer.add_topic('/clock', CLOCK)
        joints = writer.add_topic('/plant/joint_states', JOINT_STATE)
        for k in range(N):
            stamp = k * 100_000
            if k % 10 == 0:
                writer.write_raw(clock_topic, stamp, cdr(clock(stamp)))
            writer.write_raw(joints, stamp, cdr(joint_state(
                stamp, ['joint1', 'joint2'], [k, -k], [0.5 * k, 1.0], [0.0, k * 1e-3])))
            if writer_hook is not None:
                writer_hook(writer, k)


def messages_by_chunk(mcap_path):
    """Each chunk's messages as (topic, log_time, data), read with the mcap library."""
    with open(mcap_path, 'rb') as stream:
        records = list(StreamReader(stream, emit_chunks=True).records)
    topics = {}
    chunks = []
    for record in records:
        if not isinstance(record, Chunk):
            continue
        messages = []
        for inner in breakup_chunk(record, validate_crc=True):
            if isinstance(inner, Channel):
                topics[inner.id] = inner.topic
            elif isinstance(inner, Message):
                messages.append((topics[inner.channel_id], inner.log_time, inner.data))
        chunks.append(messages)
    return chunks


def recovered_messages(bag_path):
    with open(open_bag(bag_path).mcap_path, 'rb') as stream:
        reader = make_reader(stream)
        return [(channel.topic, message.log_time, message.data)
                for _, channel, message in reader.iter_messages(log_time_order=False)]


def test_recover_a_bag_cut_in_its_last_chunk(tmp_path):
    src = tmp_path / 'crashed'
    write_run(src)
    mcap_path = src / 'crashed.mcap'
    with open(mcap_path, 'rb') as stream:
        chunk_indexes = sorted(make_reader(stream).get_summary().chunk_indexes,
                               key=lambda c: c.chunk_start_offset)
    assert len(chunk_indexes) > 20
    chunks = messages_by_chunk(mcap_path)
    assert len(chunks) == len(chunk_indexes)
    last = chunk_indexes[-1]
    cut = last.chunk_start_offset + last.chunk_length // 2
    data = mcap_path.read_bytes()
    mcap_path.write_bytes(data[:cut])
    (src / 'metadata.yaml').unlink()
    with pytest.raises(BagError, match='flexjoint bag recover'):
        open_bag(src)

    dst = tmp_path / 'recovered'
    counts = recover(src, dst)

    expected = [m for chunk in chunks[:-1] for m in chunk]
    assert recovered_messages(dst) == expected
    assert sum(counts.values()) == len(expected) < N + N // 10 + 1
    assert counts == topic_counts(dst)
    # Without metadata.yaml, custom_data comes from the recorded run_info.
    assert custom_data(dst) == {'flexjoint_ros.run_info': RUN_INFO}
    joints = read_joint_states(dst, '/plant/joint_states')
    n = counts['/plant/joint_states']
    np.testing.assert_array_equal(joints['stamp_ns'], np.arange(n) * 100_000)
    np.testing.assert_array_equal(joints['position'][:, 1], -np.arange(n))
    info = yaml.safe_load((dst / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    qos = {t['topic_metadata']['name']: t['topic_metadata']['offered_qos_profiles']
           for t in info['topics_with_message_count']}
    assert qos['/flexjoint/run_info'] == QOS


def test_recover_a_writer_that_never_closed(tmp_path):
    # A copy taken while the writer is open is what a SIGKILL leaves: header and the
    # chunks closed so far, no summary, no footer, no metadata.yaml.
    snapshot = tmp_path / 'killed'
    snapshot.mkdir()
    taken = {}

    def hook(writer, k):
        if k == 1234:
            writer.flush()
            shutil.copy(writer.path / 'live.mcap', snapshot / 'live.mcap')
            taken['joints'] = writer.message_counts['/plant/joint_states']

    write_run(tmp_path / 'live', hook)
    counts = recover(snapshot, tmp_path / 'salvaged')
    assert counts['/plant/joint_states'] == taken['joints'] == 1235
    assert counts['/clock'] == 124
    assert read_strings(tmp_path / 'salvaged', '/flexjoint/run_info') == [(0, RUN_INFO)]


def test_recover_keeps_metadata_custom_data_and_a_complete_bag_whole(tmp_path):
    src = tmp_path / 'complete'
    write_run(src)
    counts = recover(src, tmp_path / 'copy')
    assert counts == topic_counts(src) == {'/flexjoint/run_info': 1, '/clock': N // 10,
                                           '/plant/joint_states': N}
    assert custom_data(tmp_path / 'copy') == {'scenario': 'paper', 'seed': '3'}
    assert recovered_messages(tmp_path / 'copy') == recovered_messages(src)


def test_recover_errors(tmp_path):
    with pytest.raises(BagError, match='does not exist'):
        recover(tmp_path / 'nope', tmp_path / 'out')
    (tmp_path / 'bare').mkdir()
    with pytest.raises(BagError, match='no .mcap file'):
        recover(tmp_path / 'bare', tmp_path / 'out')
    (tmp_path / 'bare' / 'x.mcap').write_bytes(b'not an mcap file at all')
    with pytest.raises(BagError, match='MCAP magic'):
        recover(tmp_path / 'bare', tmp_path / 'out')
    with pytest.raises(BagError, match='exists already'):
        recover(tmp_path / 'bare', tmp_path / 'bare')
