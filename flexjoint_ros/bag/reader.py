"""
Reading rosbag2/MCAP bags into numpy arrays, fast.

A topic's messages come out of the MCAP indexes as one byte array (see ``_mcap``); the
messages that share a byte layout (for a run: all of them) are then decoded at once by
numpy views at the offsets of the first one's layout (:mod:`flexjoint_ros.bag.cdr`:
decoded by rosbags, laid out by :mod:`flexjoint_ros.codec`). Messages whose layout
differs fall back to the per-message decoder (rosbags). Results are in log-time order
(stable, so equal log times keep their recorded order).

Times are integer nanoseconds (``stamp_ns``: the header stamp; ``log_time_ns``: the bag's
log time, which our recorder sets to the header stamp).

Every problem raises :class:`BagError` with a one-line message naming the bag and what is
wrong: a missing directory, no metadata.yaml, no .mcap file, an empty bag, an MCAP file
without its summary (a recorder that died: salvage it with ``flexjoint bag recover``), an
unknown topic or a topic of another type.
"""

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from ..codec import stamps_ns
from . import _mcap, cdr
from .errors import BagError

__all__ = [
    'Bag', 'BagError', 'custom_data', 'open_bag', 'read_joint_states', 'read_strings',
    'read_wrenches', 'topic_counts',
]

JOINT_STATE = 'sensor_msgs/msg/JointState'
WRENCH_STAMPED = 'geometry_msgs/msg/WrenchStamped'
STRING = 'std_msgs/msg/String'
# Layout groups tried per message size before decoding the rest one by one.
_MAX_LAYOUT_GROUPS = 8
_JOINT_FIELDS = ('position', 'velocity', 'effort')
_RECOVER_HINT = 'salvage it with `flexjoint bag recover {src} <new_bag_dir>`'


@dataclass
class Bag:
    """
    An opened, complete bag: its metadata and its MCAP file's summary.

    ``topics`` maps each topic to its message type; ``counts`` to its message count.
    """

    path: Path
    mcap_path: Path
    metadata: dict
    topics: dict
    counts: dict
    custom_data: dict
    mcap_index: _mcap.IndexedMcap

    @property
    def message_count(self) -> int:
        return sum(self.counts.values())

    def check_topic(self, topic: str, msgtype: str = None) -> None:
        """Raise BagError unless the bag has ``topic`` (of ``msgtype``, when given)."""
        if topic not in self.topics:
            known = ', '.join(sorted(self.topics)) or 'none'
            raise BagError(f'bag {self.path} has no topic {topic} (topics: {known})')
        if msgtype is not None and self.topics[topic] != msgtype:
            raise BagError(f'bag {self.path}: topic {topic} is {self.topics[topic]}, '
                           f'not {msgtype}')

    def raw_messages(self, topic: str) -> _mcap.ChannelMessages:
        """Return the serialized messages of ``topic``, in file order."""
        self.check_topic(topic)
        ids = [c.id for c in self.mcap_index.topic_channels(topic)]
        try:
            return self.mcap_index.messages(ids)
        except (_mcap.McapFormatError, ValueError) as err:
            raise BagError(f'bag {self.path}: cannot read topic {topic}: {err}') from None


# the C loader where PyYAML has it: metadata.yaml holds the whole run_info, which the
# pure-Python loader took about 0.05 s to parse, each time a tool reads it
YAML_LOADER = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)


def open_bag(path, *, allow_empty: bool = False) -> Bag:
    """
    Open the bag directory ``path`` for reading; raise BagError when it is not a good bag.

    A bag without messages is an error unless ``allow_empty``. The ``read_*`` functions
    accept an opened Bag in place of a path (so an empty one can be read).
    """
    if isinstance(path, Bag):
        return path
    path = Path(path)
    if not path.exists():
        raise BagError(f'bag directory {path} does not exist')
    if not path.is_dir():
        raise BagError(f'{path} is not a bag directory (a rosbag2 bag is a directory)')
    entries = list(path.iterdir())
    if not entries:
        raise BagError(f'bag directory {path} is empty: no metadata.yaml, no .mcap file')
    mcap_files = sorted(p for p in entries if p.suffix == '.mcap')
    metapath = path / 'metadata.yaml'
    if not metapath.is_file():
        if mcap_files:
            raise BagError(f'bag {path} has no metadata.yaml: its recorder did not close it; '
                           + _RECOVER_HINT.format(src=path))
        raise BagError(f'{path} has no metadata.yaml and no .mcap file: not a rosbag2 bag')
    try:
        metadata = yaml.load(metapath.read_text('utf-8'), Loader=YAML_LOADER)
        info = metadata['rosbag2_bagfile_information']
    except (yaml.YAMLError, KeyError, TypeError, UnicodeDecodeError) as err:
        raise BagError(f'bag {path}: metadata.yaml is not rosbag2 metadata '
                       f'({type(err).__name__}: {err})'.replace('\n', ' ')) from None
    storage = info.get('storage_identifier')
    if storage != 'mcap':
        raise BagError(f'bag {path} has storage {storage!r}; only mcap bags are read')
    if info.get('compression_mode'):
        raise BagError(f'bag {path} is compressed ({info.get("compression_mode")}); '
                       'only uncompressed bags are read')
    names = info.get('relative_file_paths') or []
    if len(names) > 1:
        raise BagError(f'bag {path} is split into {len(names)} files; only one is read')
    if not names:
        raise BagError(f'bag {path}: metadata.yaml names no storage file')
    mcap_path = path / names[0]
    if not mcap_path.is_file():
        raise BagError(f'bag {path} has no .mcap file {names[0]} (named by metadata.yaml)')
    if mcap_path.stat().st_size == 0:
        raise BagError(f'bag {path}: {mcap_path.name} is empty (0 bytes); '
                       + _RECOVER_HINT.format(src=path))
    try:
        indexed = _mcap.IndexedMcap(mcap_path)
    except (_mcap.McapFormatError, ValueError, UnicodeDecodeError) as err:
        raise BagError(f'bag {path}: {mcap_path.name} is not a complete MCAP file ({err}); '
                       + _RECOVER_HINT.format(src=path)) from None
    summary = indexed.summary
    stats = summary.statistics
    topics, counts = {}, {}
    for channel in summary.channels.values():
        schema = summary.schemas.get(channel.schema_id)
        topics[channel.topic] = schema.name if schema else ''
        counts[channel.topic] = counts.get(channel.topic, 0) \
            + (stats.channel_message_counts.get(channel.id, 0) if stats else 0)
    if stats is None:
        counts = {t['topic_metadata']['name']: int(t['message_count'])
                  for t in info.get('topics_with_message_count') or []}
    bag = Bag(path, mcap_path, metadata, topics, counts, dict(info.get('custom_data') or {}),
              indexed)
    if not allow_empty and bag.message_count == 0:
        raise BagError(f'bag {path} is empty: it holds no message')
    return bag


def custom_data(path) -> dict:
    """metadata.yaml's ``custom_data`` of the bag ``path`` (str -> str; {} when none)."""
    return dict(open_bag(path, allow_empty=True).custom_data)


def topic_counts(path) -> dict:
    """Message count per topic of the bag ``path`` (topics without messages included)."""
    return dict(open_bag(path, allow_empty=True).counts)


def _sorted(raw: _mcap.ChannelMessages):
    order = np.argsort(raw.log_time_ns, kind='stable')
    return order


def _rows(raw: _mcap.ChannelMessages, select: np.ndarray, size: int) -> np.ndarray:
    """Return the messages ``select`` (all ``size`` bytes long) as an (n, size) uint8 array."""
    if len(select) == len(raw.length) and len(select) and \
            int(raw.start[-1]) == size * (len(select) - 1):
        return raw.data[:size * len(select)].reshape(len(select), size)
    return raw.data[raw.start[select][:, None] + np.arange(size)]


def _batch_decode(raw: _mcap.ChannelMessages, layout_fn, decode_fn, topic: str, path):
    """
    Decode every message, in batches of ``(indices, msgs, layout, rows)``.

    A layout group has ``msgs`` its first message decoded, and ``rows`` all of its messages
    as an (n, size) uint8 array with that message's ``layout``. After a few groups of one
    size, or one group that took few of the messages left, the rest of that size comes as
    one batch: ``msgs`` the list of those messages decoded one by one, ``layout`` and
    ``rows`` None (so a topic whose every message differs stays linear in time).
    """

    def fail(index, err):
        raise BagError(f'bag {path}: topic {topic}: message {index} does not decode: '
                       f'{err}') from None

    for size in np.unique(raw.length):
        select = np.flatnonzero(raw.length == size)
        for _ in range(_MAX_LAYOUT_GROUPS):
            if not len(select):
                break
            try:
                msg, layout = layout_fn(raw.message(select[0]))
            except ValueError as err:
                fail(select[0], err)
            rows = _rows(raw, select, int(size))
            fixed = np.concatenate([np.arange(a, b) for a, b in layout.fixed])
            same = np.all(rows[:, fixed] == rows[0, fixed], axis=1)
            yield select[same], msg, layout, rows[same]
            taken = int(np.count_nonzero(same))
            select = select[~same]
            if taken * _MAX_LAYOUT_GROUPS < len(select):
                break  # layouts this scattered are cheaper one message at a time
        if len(select):
            msgs = []
            for index in select:
                try:
                    msgs.append(decode_fn(raw.message(index)))
                except ValueError as err:
                    fail(index, err)
            yield select, msgs, None, None


def _float_field(rows: np.ndarray, offset: int, count: int) -> np.ndarray:
    if count == 0:
        return np.zeros((len(rows), 0))
    raw = np.ascontiguousarray(rows[:, offset:offset + 8 * count])
    return raw.view('<f8').reshape(len(rows), count).astype(np.float64)


def _check_count(path, topic, index, field, count, joints) -> None:
    if count not in (0, joints):
        raise BagError(f'bag {path}: topic {topic}: message {index} has {count} {field} '
                       f'values for {joints} joints')


def read_joint_states(path, topic: str) -> dict:
    """
    Every sensor_msgs/JointState of ``topic`` as arrays, in log-time order.

    Returns
    -------
    dict
        ``stamp_ns`` (n,) int64 header stamps; ``position``, ``velocity``, ``effort``
        (n, k) float64 in the joint order of ``names`` (a list of k str). A message that
        leaves an array empty has NaN in that row. Raises BagError when the joint names
        change within the topic or an array has neither k nor 0 entries.

    """
    bag = open_bag(path)
    bag.check_topic(topic, JOINT_STATE)
    raw = bag.raw_messages(topic)
    n = len(raw.length)
    stamp_ns = np.zeros(n, dtype=np.int64)
    names = None
    arrays = None
    for select, msgs, layout, rows in _batch_decode(
            raw, cdr.joint_state_layout, cdr.decode_joint_state, topic, bag.path):
        batch = [msgs] if layout is not None else msgs
        if names is None:
            names = list(batch[0].name)
            arrays = {f: np.full((n, len(names)), np.nan) for f in _JOINT_FIELDS}
        for i, msg in zip(select, batch):
            if msg.name != names:
                raise BagError(f'bag {bag.path}: topic {topic}: joint names change from '
                               f'{names} to {msg.name} at message {i}')
        if layout is not None:
            stamp_ns[select] = stamps_ns(rows)
            counts = {field: count for field, (_, count) in layout.arrays.items()}
        else:
            stamp_ns[select] = [msg.stamp_ns for msg in msgs]
        for field in _JOINT_FIELDS:
            if layout is not None:
                offset, count = layout.arrays[field]
                _check_count(bag.path, topic, select[0], field, counts[field], len(names))
                if count:
                    arrays[field][select] = _float_field(rows, offset, count)
                continue
            for i, msg in zip(select, msgs):
                values = getattr(msg, field)
                _check_count(bag.path, topic, i, field, len(values), len(names))
                if values:
                    arrays[field][i] = values
    if names is None:
        names = []
        arrays = {f: np.zeros((0, 0)) for f in _JOINT_FIELDS}
    order = _sorted(raw)
    return {
        'stamp_ns': stamp_ns[order],
        'position': arrays['position'][order],
        'velocity': arrays['velocity'][order],
        'effort': arrays['effort'][order],
        'names': names,
    }


def read_wrenches(path, topic: str) -> dict:
    """
    Every geometry_msgs/WrenchStamped of ``topic`` as arrays, in log-time order.

    Returns
    -------
    dict
        ``stamp_ns`` (n,) int64; ``force`` (n, 3) in N; ``torque`` (n, 3) in N m;
        ``frame_id`` str (of the first message; BagError when it changes).

    """
    bag = open_bag(path)
    bag.check_topic(topic, WRENCH_STAMPED)
    raw = bag.raw_messages(topic)
    n = len(raw.length)
    stamp_ns = np.zeros(n, dtype=np.int64)
    force = np.zeros((n, 3))
    torque = np.zeros((n, 3))
    frame_id = None
    for select, msgs, layout, rows in _batch_decode(
            raw, cdr.wrench_stamped_layout, cdr.decode_wrench_stamped, topic, bag.path):
        batch = [msgs] if layout is not None else msgs
        if frame_id is None:
            frame_id = batch[0].frame_id
        for i, msg in zip(select, batch):
            if msg.frame_id != frame_id:
                raise BagError(f'bag {bag.path}: topic {topic}: frame_id changes from '
                               f'{frame_id!r} to {msg.frame_id!r} at message {i}')
        if layout is not None:
            stamp_ns[select] = stamps_ns(rows)
            force[select] = _float_field(rows, *layout.arrays['force'])
            torque[select] = _float_field(rows, *layout.arrays['torque'])
        else:
            stamp_ns[select] = [msg.stamp_ns for msg in msgs]
            force[select] = [msg.force for msg in msgs]
            torque[select] = [msg.torque for msg in msgs]
    order = _sorted(raw)
    return {
        'stamp_ns': stamp_ns[order],
        'force': force[order],
        'torque': torque[order],
        'frame_id': frame_id or '',
    }


def read_strings(path, topic: str) -> list:
    """Every std_msgs/String of ``topic`` as ``(log_time_ns, text)``, in log-time order."""
    bag = open_bag(path)
    bag.check_topic(topic, STRING)
    raw = bag.raw_messages(topic)
    result = []
    for i in _sorted(raw):
        try:
            text = cdr.decode_string(raw.message(i))
        except ValueError as err:
            raise BagError(f'bag {bag.path}: topic {topic}: message {i} does not decode: '
                           f'{err}') from None
        result.append((int(raw.log_time_ns[i]), text))
    return result
