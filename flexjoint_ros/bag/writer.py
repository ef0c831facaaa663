"""
Writing rosbag2 bags (metadata version 9, MCAP storage, CDR) from serialized messages.

:class:`BagWriter` wraps ``rosbags.rosbag2.Writer``. What it adds:

- every topic's full message definition (with its dependencies, from rosbags' ROS 2 Jazzy
  typestore) goes into the MCAP schema, so that a reader needs nothing but the file;
- ``custom_data`` (str -> str) goes into metadata.yaml;
- chunks are closed at ``chunk_size_bytes`` (rosbags' own limit is 1 MiB) and the file is
  flushed after each one, so a writer that is killed loses at most its open chunk and
  ``flexjoint_ros.bag.recover`` can salvage the rest;
- leaving the ``with`` block on an exception still closes the bag (rosbags' own context
  manager aborts and drops the open chunk and the summary);
- bad input raises :class:`~flexjoint_ros.bag.errors.BagError`, ValueError or TypeError
  naming the argument.

Log times are integer nanoseconds (``log_time_ns``); for our bags, the header stamp in sim
time (see the design's Interfaces).
"""

import functools
import operator
from pathlib import Path

from rosbags.interfaces import Qos
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
from rosbags.rosbag2.metadata import parse_qos
from rosbags.typesys import get_types_from_msg, get_typestore, Stores

from .errors import BagError

BAG_VERSION = 9
DEFAULT_CHUNK_SIZE_BYTES = 256 * 1024
# rosbags' MCAP writer closes a chunk by itself past 1 MiB, without flushing the file.
MAX_CHUNK_SIZE_BYTES = 2**20
_MAX_LOG_TIME_NS = 2**64 - 1
_MSGDEF_SEPARATOR = '=' * 80 + '\n'


@functools.lru_cache(maxsize=1)
def typestore():
    """Return the (shared, read-only) rosbags typestore of ROS 2 Jazzy's message types."""
    return get_typestore(Stores.ROS2_JAZZY)


def log_time_source(msgtype: str) -> str:
    """
    Where a recorded message of ``msgtype`` takes its log time from.

    ``'header'`` when its first field is a std_msgs/Header (the stamp), ``'time'`` when it
    is a builtin_interfaces/Time (rosgraph_msgs/Clock: its value), else ``'none'`` (the
    recorder uses the latest sim time it has seen). Raises BagError for a type the Jazzy
    typestore does not know.
    """
    store = typestore()
    if msgtype not in store.fielddefs:
        raise BagError(f'message type {msgtype!r} is not a ROS 2 Jazzy type known to rosbags '
                       "(expected 'package/msg/Type')")
    fields = store.fielddefs[msgtype][1]
    first = fields[0][1][1] if fields else None
    if first == 'std_msgs/msg/Header':
        return 'header'
    if first == 'builtin_interfaces/msg/Time':
        return 'time'
    return 'none'


def qos_profiles(offered_qos) -> list:
    """
    Normalize ``offered_qos`` to a list of rosbags ``Qos``.

    Accepts None or '' (no profile), the YAML text of metadata.yaml's
    ``offered_qos_profiles`` (a list of mappings), a list of such mappings, or a list of
    ``rosbags.interfaces.Qos``.
    """
    if offered_qos is None or (isinstance(offered_qos, str) and not offered_qos.strip()):
        return []
    if isinstance(offered_qos, str):
        items = offered_qos
    elif isinstance(offered_qos, (list, tuple)):
        if all(isinstance(item, Qos) for item in offered_qos):
            return list(offered_qos)
        items = list(offered_qos)
    else:
        raise TypeError(f'offered_qos must be YAML text or a list of profiles, '
                        f'got {type(offered_qos).__name__}')
    try:
        return parse_qos(items)
    except (KeyError, TypeError, AttributeError, ValueError) as err:
        raise ValueError(f'offered_qos is not a list of complete QoS profiles: {err!r}') from None


def _check_custom_data(custom_data) -> dict:
    if custom_data is None:
        return {}
    if not isinstance(custom_data, dict):
        raise TypeError(f'custom_data must be a dict of str to str, got '
                        f'{type(custom_data).__name__}')
    for key, value in custom_data.items():
        if not isinstance(key, str) or not isinstance(value, str):
            raise TypeError(f'custom_data must map str to str, got {key!r}: {value!r}')
    return dict(custom_data)


def _typestore_with(msgtype: str, msgdef: str):
    """Return a private typestore that also knows ``msgtype`` from its definition."""
    store = get_typestore(Stores.ROS2_JAZZY)
    sections = msgdef.split(_MSGDEF_SEPARATOR)
    types = dict(get_types_from_msg(sections[0], msgtype))
    for section in sections[1:]:
        header, _, text = section.partition('\n')
        if not header.startswith('MSG: '):
            raise BagError(f'message definition of {msgtype!r} has a section without '
                           f"'MSG: ' header: {header!r}")
        name = header[len('MSG: '):].strip()
        if '/msg/' not in name:
            name = name.replace('/', '/msg/', 1)
        types.update(get_types_from_msg(text, name))
    store.register(types)
    return store


class BagWriter:
    """
    A new rosbag2 bag directory ``path`` (MCAP storage), open for writing on construction.

    Parameters
    ----------
    path : str or Path
        The bag directory; it must not exist (a bag is never overwritten).
    custom_data : dict of str to str, optional
        Written into metadata.yaml's ``custom_data``.
    chunk_size_bytes : int
        An MCAP chunk is closed and flushed to disk once it holds this many bytes
        (at most 1 MiB); it bounds what a crash loses.

    """

    def __init__(self, path, custom_data=None, *,
                 chunk_size_bytes: int = DEFAULT_CHUNK_SIZE_BYTES):
        if isinstance(chunk_size_bytes, bool) or not isinstance(chunk_size_bytes, int) \
                or not 0 < chunk_size_bytes <= MAX_CHUNK_SIZE_BYTES:
            raise ValueError(f'chunk_size_bytes must be an integer in (0, '
                             f'{MAX_CHUNK_SIZE_BYTES}], got {chunk_size_bytes!r}')
        custom = _check_custom_data(custom_data)
        self.path = Path(path)
        self.chunk_size_bytes = chunk_size_bytes
        if self.path.exists():
            raise BagError(f'{self.path} exists already: a bag is never overwritten')
        try:
            self._writer = Writer(self.path, version=BAG_VERSION,
                                  storage_plugin=StoragePlugin.MCAP)
            for key, value in custom.items():
                self._writer.set_custom_data(key, value)
            self._writer.open()
        except WriterError as err:
            raise BagError(f'cannot create bag {self.path}: {err}') from None
        storage = self._writer.storage
        # Chunk control reaches into rosbags' MCAP writer (tested with rosbags 0.11.x).
        if not (hasattr(storage, 'close_chunk') and hasattr(storage, 'bio')
                and hasattr(getattr(storage, 'chunk', None), 'bio')):
            self._writer.abort()
            raise RuntimeError('this rosbags version has an MCAP writer without the chunk '
                               'internals BagWriter uses (tested with rosbags 0.11.x)')
        self._storage = storage
        self._connections = {}
        self._counts = {}

    @property
    def closed(self) -> bool:
        return self._storage is None

    @property
    def message_counts(self) -> dict:
        """Messages written so far, per topic (every added topic, zero included)."""
        return dict(self._counts)

    @property
    def connections(self) -> dict:
        """The connection of each added topic."""
        return dict(self._connections)

    def add_topic(self, name: str, msgtype: str, offered_qos=None, *, msgdef: str = None):
        """
        Add topic ``name`` of ``msgtype`` ('sensor_msgs/msg/JointState'); return its connection.

        ``offered_qos`` is what :func:`qos_profiles` accepts. ``msgdef`` (concatenated
        ros2msg text, as MCAP schemas hold it) is needed only for a type the Jazzy typestore
        does not know.
        """
        self._check_open()
        if not isinstance(name, str) or not name.startswith('/'):
            raise ValueError(f'topic name must be an absolute name, got {name!r}')
        if name in self._connections:
            raise BagError(f'topic {name} was added to bag {self.path} already')
        profiles = qos_profiles(offered_qos)
        store = typestore()
        if msgtype not in store.fielddefs:
            if not msgdef:
                raise BagError(f'topic {name}: message type {msgtype!r} is not known to '
                               'the ROS 2 Jazzy typestore and no msgdef was given')
            store = _typestore_with(msgtype, msgdef)
        connection = self._writer.add_connection(
            name, msgtype, typestore=store, serialization_format='cdr',
            offered_qos_profiles=profiles)
        self._connections[name] = connection
        self._counts[name] = 0
        return connection

    def set_custom_data(self, key: str, value: str) -> None:
        """Set one custom metadata entry (written with metadata.yaml when the bag closes)."""
        self._check_open()
        _check_custom_data({key: value})
        self._writer.set_custom_data(key, value)

    def write_raw(self, connection, log_time_ns: int, cdr_bytes) -> None:
        """Write one serialized (CDR, with its encapsulation header) message."""
        self._check_open()
        try:
            if isinstance(log_time_ns, bool):
                raise TypeError
            log_time_ns = operator.index(log_time_ns)  # ints and numpy integers, no floats
        except TypeError:
            raise TypeError(f'log_time_ns must be an integer, got {log_time_ns!r}') from None
        if not 0 <= log_time_ns <= _MAX_LOG_TIME_NS:
            raise ValueError(f'log_time_ns must be in [0, 2**64), got {log_time_ns}')
        try:
            self._writer.write(connection, log_time_ns, cdr_bytes)
        except WriterError as err:
            raise BagError(f'bag {self.path}: {err}') from None
        self._counts[connection.topic] += 1
        if self._storage.chunk.bio.tell() >= self.chunk_size_bytes:
            self._close_chunk()

    def flush(self) -> None:
        """Close the open chunk (if it holds a message) and flush the file to the OS."""
        self._check_open()
        if self._storage.chunk.msgs:
            self._close_chunk()

    def _close_chunk(self) -> None:
        self._storage.close_chunk()
        self._storage.bio.flush()

    def close(self) -> None:
        """Write the open chunk, the MCAP summary and metadata.yaml; a second call does nothing."""
        if self._storage is None:
            return
        self._storage = None
        try:
            self._writer.close()
        except BaseException:
            self._writer.abort()
            raise

    def _check_open(self) -> None:
        if self._storage is None:
            raise BagError(f'bag {self.path} is closed')

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc_value, traceback):
        # Close on an exception too: the messages written so far are worth keeping.
        self.close()
        return False
