"""
Salvaging a bag whose recorder died (no MCAP summary or footer, perhaps a cut last chunk).

The MCAP data section is walked record by record (``_mcap.scan``, mcap's StreamReader): every
complete chunk (whole, decompressed to its size, its CRC checked when it has one),
with the schemas and channels it holds, is kept; the walk stops at the first record that
is cut or does not decode, and what follows it is lost (with our writer, at most the chunk
that was open). The messages are written unchanged, with their log times, to a new bag by
:class:`~flexjoint_ros.bag.writer.BagWriter`, which rebuilds the summary and
metadata.yaml. ``custom_data`` comes from the old metadata.yaml when it exists, else from
the recorded ``/flexjoint/run_info`` message (its text under ``flexjoint_ros.run_info``,
the key the runner gives the recorder), else it is empty.

Command line: ``python -m flexjoint_ros.bag.recover SRC_BAG_DIR DST_BAG_DIR``.
"""

import logging
from pathlib import Path
import sys

from rosbags.rosbag2 import ReaderError
import yaml

from . import _mcap, cdr
from .errors import BagError
from .writer import BagWriter, DEFAULT_CHUNK_SIZE_BYTES, qos_profiles

RUN_INFO_SUFFIX = 'flexjoint/run_info'
# The custom_data key of the run description (docs/interfaces.md; tools.bagdata reads it).
RUN_INFO_KEY = 'flexjoint_ros.run_info'
_STRING = 'std_msgs/msg/String'

_log = logging.getLogger(__name__)


def _custom_data_from_metadata(src: Path):
    metapath = src / 'metadata.yaml'
    if not metapath.is_file():
        return None
    try:
        info = yaml.safe_load(metapath.read_text('utf-8'))['rosbag2_bagfile_information']
        custom = info.get('custom_data') or {}
    except (yaml.YAMLError, KeyError, TypeError, AttributeError, UnicodeDecodeError):
        _log.warning('%s: metadata.yaml does not parse; custom_data taken from run_info',
                     src)
        return None
    return {str(k): str(v) for k, v in custom.items()}


def custom_data_from_run_info(text: str) -> dict:
    """Return the custom_data a recorder run by the runner writes for this run_info text."""
    return {RUN_INFO_KEY: text}


def recover(src_bag_dir, dst_bag_dir, *,
            chunk_size_bytes: int = DEFAULT_CHUNK_SIZE_BYTES) -> dict:
    """
    Copy every message of every complete chunk of ``src_bag_dir`` into a new bag.

    Returns the message count per topic of the new bag ``dst_bag_dir`` (which must not
    exist). Raises BagError when ``src_bag_dir`` has no .mcap file or one that does not
    start like an MCAP file, or when a topic changes type between channels.
    """
    src, dst = Path(src_bag_dir), Path(dst_bag_dir)
    if not src.is_dir():
        raise BagError(f'bag directory {src} does not exist')
    mcap_files = sorted(src.glob('*.mcap'))
    if not mcap_files:
        raise BagError(f'bag directory {src} has no .mcap file to recover')
    if dst.exists():
        raise BagError(f'{dst} exists already: recover writes a new bag')
    scans = []
    for mcap_path in mcap_files:
        try:
            result = _mcap.scan(mcap_path.read_bytes())
        except _mcap.McapFormatError as err:
            raise BagError(f'cannot recover {mcap_path}: {err}') from None
        if result.stopped:
            _log.warning('%s: kept %d complete chunks; stopped at byte %d: %s', mcap_path,
                         result.complete_chunks, result.stopped_at, result.stopped)
        scans.append(result)

    custom = _custom_data_from_metadata(src)
    if custom is None:
        text = _first_run_info(scans)
        custom = {} if text is None else custom_data_from_run_info(text)

    with BagWriter(dst, custom, chunk_size_bytes=chunk_size_bytes) as writer:
        types = {}
        for result in scans:
            connections = {}
            for channel_id, channel in sorted(result.channels.items()):
                schema = result.schemas.get(channel.schema_id)
                if schema is None:
                    _log.warning('%s: channel %s has no schema; its messages are dropped', src,
                                 channel.topic)
                    continue
                if channel.topic in types:
                    if types[channel.topic] != schema.name:
                        raise BagError(f'cannot recover {src}: topic {channel.topic} is '
                                       f'{types[channel.topic]} and {schema.name}')
                    connections[channel_id] = writer.connections[channel.topic]
                    continue
                types[channel.topic] = schema.name
                connections[channel_id] = writer.add_topic(
                    channel.topic, schema.name, _qos_of(channel),
                    msgdef=schema.data.decode('utf-8'))
            dropped = 0
            for channel_id, log_time, data in result.messages:
                connection = connections.get(channel_id)
                if connection is None:
                    dropped += 1
                    continue
                writer.write_raw(connection, log_time, data)
            if dropped:
                _log.warning('%s: %d messages of unknown channels dropped', src, dropped)
        counts = writer.message_counts
    return counts


def _first_run_info(scans):
    for result in scans:
        for channel_id, _, data in result.messages:
            channel = result.channels.get(channel_id)
            schema = result.schemas.get(channel.schema_id) if channel else None
            if channel and channel.topic.endswith(RUN_INFO_SUFFIX) \
                    and schema is not None and schema.name == _STRING:
                try:
                    return cdr.decode_string(data)
                except ValueError:
                    continue
    return None


def _qos_of(channel) -> str:
    # A profile list that does not parse is not worth losing the messages for.
    try:
        return qos_profiles(channel.metadata.get('offered_qos_profiles', ''))
    except (ValueError, TypeError, ReaderError):
        return []


def main(argv=None) -> int:
    """``python -m flexjoint_ros.bag.recover SRC DST``: recover, print the counts."""
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 2:
        print('usage: python -m flexjoint_ros.bag.recover SRC_BAG_DIR DST_BAG_DIR',
              file=sys.stderr)
        return 2
    logging.basicConfig(level=logging.INFO, format='%(levelname)s: %(message)s')
    try:
        counts = recover(args[0], args[1])
    except BagError as err:
        print(f'error: {err}', file=sys.stderr)
        return 1
    for topic, count in counts.items():
        print(f'{topic}: {count}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
