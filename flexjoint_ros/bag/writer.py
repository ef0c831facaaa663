"""
Writing rosbag2 bags (metadata version 9, MCAP storage, CDR) from serialized messages.

:class:`BagWriter` writes the MCAP file through ``mcap.writer.Writer`` and metadata.yaml
itself, in the layout rosbag2 Jazzy (and rosbags' writer) gives it. What it adds:

- every topic's full message definition (with its dependencies, from rosbags' ROS 2 Jazzy
  typestore) goes into the MCAP schema, so that a reader needs nothing but the file; the
  channel carries rosbag2's ``offered_qos_profiles`` and ``topic_type_hash``;
- chunks are zstd-compressed with their CRC (of the uncompressed records) stored, and the
  data section's CRC goes into Data End;
- a chunk is closed once it holds ``chunk_size_bytes`` of (uncompressed) records, and the
  file is flushed to the OS after each one (the writer's output is a write-through
  stream), so a writer that is killed loses at most its open chunk and
  ``flexjoint_ros.bag.recover`` can salvage the rest;
- ``custom_data`` (str -> str) goes into metadata.yaml, which also goes into the MCAP file
  as rosbag2's ``rosbag2`` metadata record;
- leaving the ``with`` block on an exception still closes the bag;
- bad input raises :class:`~flexjoint_ros.bag.errors.BagError`, ValueError or TypeError
  naming the argument.

Log times are integer nanoseconds (``log_time_ns``); for our bags, the header stamp in sim
time (see the design's Interfaces).
"""

from dataclasses import dataclass
import functools
import operator
import os
from pathlib import Path

from mcap.writer import CompressionType, IndexType, LIBRARY_IDENTIFIER, Writer
from rosbags.interfaces import Nodetype, Qos
from rosbags.rosbag2.metadata import dump_qos_v9, parse_qos
from rosbags.typesys import get_types_from_msg, get_typestore, Stores
import yaml

from .errors import BagError

BAG_VERSION = 9
ROS_DISTRO = 'jazzy'
PROFILE = 'ros2'
LIBRARY = f'flexjoint_ros, {LIBRARY_IDENTIFIER}'
DEFAULT_CHUNK_SIZE_BYTES = 256 * 1024
# A crash loses at most one open chunk: the chunk size bounds what is lost (and what the
# recorder holds in memory); 1 MiB was rosbags' own limit and stays ours.
MAX_CHUNK_SIZE_BYTES = 2**20
_MAX_LOG_TIME_NS = 2**64 - 1
_NO_MESSAGE_START_NS = 2**63 - 1   # rosbag2's starting time of a bag without messages
_MSGDEF_SEPARATOR = '=' * 80 + '\n'


@functools.lru_cache(maxsize=1)
def typestore():
    """Return the (shared, read-only) rosbags typestore of ROS 2 Jazzy's message types."""
    return get_typestore(Stores.ROS2_JAZZY)


def log_time_source(msgtype: str) -> str:
    """
    Where a recorded message of ``msgtype`` takes its log time from.

    ``'header'`` when its first field is a std_msgs/Header (the stamp), ``'time'`` when it
    is a builtin_interfaces/Time (rosgraph_msgs/Clock: its value), ``'first_header'`` when
    it is a sequence of messages that open with a Header (visualization_msgs/MarkerArray:
    the first element's stamp), else ``'none'`` (the recorder uses the latest sim time it
    has seen, as for an empty sequence). Raises BagError for a type the Jazzy typestore
    does not know.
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
    if fields and fields[0][1][0] == Nodetype.SEQUENCE:
        element = fields[0][1][1][0]
        if element[0] == Nodetype.NAME and log_time_source(element[1]) == 'header':
            return 'first_header'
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


def _yaml_text(data) -> str:
    return yaml.safe_dump(data, default_flow_style=False, sort_keys=False)


@dataclass(frozen=True)
class Connection:
    """One topic of a bag being written: what ``add_topic`` returns, ``write_raw`` takes."""

    id: int
    topic: str
    msgtype: str
    msgdef: str
    digest: str             # the type's RIHS01 hash (rosbag2's type_description_hash)
    offered_qos_profiles: tuple
    serialization_format: str = 'cdr'


# The index groups of the summary: only those a bag has. A bag never holds attachments, and
# mcap's Writer writes an empty AttachmentIndex group with a SummaryOffset to it when asked
# for IndexType.ALL, which MCAP checkers (pymcap-cli doctor) report as an error; rosbag2's
# own writer writes no such group either (docs/decisions.md, "Flaky").
INDEX_TYPES = IndexType.CHUNK | IndexType.MESSAGE | IndexType.METADATA


class _WriteThrough:
    """
    The output stream of the MCAP writer: every write reaches the OS before it returns.

    The writer writes only whole records outside a chunk (header, each closed chunk and its
    message indexes, the summary), so what is on disk is always a clean prefix of the file.
    """

    def __init__(self, fileobj):
        self._file = fileobj

    def write(self, data) -> int:
        written = self._file.write(data)
        self._file.flush()
        return written

    def tell(self) -> int:
        return self._file.tell()

    def flush(self) -> None:
        self._file.flush()

    def close(self) -> None:
        self._file.close()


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
        An MCAP chunk is closed and flushed to disk once it holds this many bytes of
        records, before compression (at most 1 MiB); it bounds what a crash loses.

    """

    def __init__(self, path, custom_data=None, *,
                 chunk_size_bytes: int = DEFAULT_CHUNK_SIZE_BYTES):
        if isinstance(chunk_size_bytes, bool) or not isinstance(chunk_size_bytes, int) \
                or not 0 < chunk_size_bytes <= MAX_CHUNK_SIZE_BYTES:
            raise ValueError(f'chunk_size_bytes must be an integer in (0, '
                             f'{MAX_CHUNK_SIZE_BYTES}], got {chunk_size_bytes!r}')
        self._custom = _check_custom_data(custom_data)
        self.path = Path(path)
        self.chunk_size_bytes = chunk_size_bytes
        self.mcap_path = self.path / f'{self.path.name}.mcap'
        try:
            self.path.mkdir(mode=0o755, parents=True)
        except FileExistsError:
            raise BagError(f'{self.path} exists already: a bag is never overwritten') from None
        except OSError as err:
            raise BagError(f'cannot create bag {self.path}: {err}') from None
        self._stream = _WriteThrough(self.mcap_path.open('xb'))
        self._mcap = Writer(self._stream, chunk_size=chunk_size_bytes,
                            compression=CompressionType.ZSTD, enable_crcs=True,
                            enable_data_crcs=True, index_types=INDEX_TYPES)
        self._mcap.start(profile=PROFILE, library=LIBRARY)
        self._schemas = {}          # msgtype -> schema id
        self._connections = {}
        self._counts = {}
        self._min_ns = _NO_MESSAGE_START_NS
        self._max_ns = 0
        self._open = True

    @property
    def closed(self) -> bool:
        return not self._open

    @property
    def message_counts(self) -> dict:
        """Messages written so far, per topic (every added topic, zero included)."""
        return dict(self._counts)

    @property
    def connections(self) -> dict:
        """The connection of each added topic."""
        return dict(self._connections)

    def add_topic(self, name: str, msgtype: str, offered_qos=None, *,
                  msgdef: str = None) -> Connection:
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
        text, _ = store.generate_msgdef(msgtype, ros_version=2)
        digest = store.hash_rihs01(msgtype)
        if msgtype not in self._schemas:
            self._schemas[msgtype] = self._mcap.register_schema(
                msgtype, 'ros2msg', text.encode('utf-8'))
        dumped = dump_qos_v9(profiles)
        channel_id = self._mcap.register_channel(
            name, 'cdr', self._schemas[msgtype],
            {'offered_qos_profiles': _yaml_text(dumped).strip(), 'topic_type_hash': digest})
        connection = Connection(channel_id, name, msgtype, text, digest, tuple(profiles))
        self._connections[name] = connection
        self._counts[name] = 0
        return connection

    def set_custom_data(self, key: str, value: str) -> None:
        """Set one custom metadata entry (written with metadata.yaml when the bag closes)."""
        self._check_open()
        _check_custom_data({key: value})
        self._custom[key] = value

    def write_raw(self, connection: Connection, log_time_ns: int, cdr_bytes) -> None:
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
        if self._connections.get(getattr(connection, 'topic', None)) is not connection:
            raise BagError(f'bag {self.path}: {connection!r} is not a topic of this bag')
        # the chunk that fills up is written (and flushed) by the MCAP writer
        self._mcap.add_message(connection.id, log_time_ns, bytes(cdr_bytes), log_time_ns)
        self._counts[connection.topic] += 1
        if log_time_ns < self._min_ns:
            self._min_ns = log_time_ns
        if log_time_ns > self._max_ns:
            self._max_ns = log_time_ns

    def flush(self) -> None:
        """Close the open chunk (if it holds a message) and flush the file to the OS."""
        self._check_open()
        self._mcap.flush()

    def metadata(self) -> dict:
        """Return metadata.yaml's ``rosbag2_bagfile_information`` for what is written so far."""
        count = sum(self._counts.values())
        start = self._min_ns
        duration = max(0, self._max_ns - self._min_ns)
        return {
            'version': BAG_VERSION,
            'storage_identifier': 'mcap',
            'duration': {'nanoseconds': duration},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': count,
            'topics_with_message_count': [
                {
                    'topic_metadata': {
                        'name': c.topic,
                        'type': c.msgtype,
                        'serialization_format': c.serialization_format,
                        'offered_qos_profiles': dump_qos_v9(list(c.offered_qos_profiles)),
                        'type_description_hash': c.digest,
                    },
                    'message_count': self._counts[c.topic],
                }
                for c in self._connections.values()
            ],
            # chunk compression is the storage's: rosbag2 leaves both empty for it
            'compression_format': '',
            'compression_mode': '',
            'relative_file_paths': [self.mcap_path.name],
            'files': [{
                'path': self.mcap_path.name,
                'starting_time': {'nanoseconds_since_epoch': start},
                'duration': {'nanoseconds': duration},
                'message_count': count,
            }],
            'custom_data': dict(self._custom) or None,
            'ros_distro': ROS_DISTRO,
        }

    def close(self) -> None:
        """Write the open chunk, the MCAP summary and metadata.yaml; a second call does nothing."""
        if not self._open:
            return
        self._open = False
        try:
            info = self.metadata()
            # rosbag2's MCAP storage keeps the metadata in the file too (for `ros2 bag reindex`)
            self._mcap.add_metadata('rosbag2', {'serialized_metadata': _yaml_text(info)})
            self._mcap.finish()
        finally:
            self._stream.close()
        text = _yaml_text({'rosbag2_bagfile_information': info})
        tmp = self.path / 'metadata.yaml.tmp'
        tmp.write_text(text, 'utf-8')
        os.replace(tmp, self.path / 'metadata.yaml')

    def _check_open(self) -> None:
        if not self._open:
            raise BagError(f'bag {self.path} is closed')

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc_value, traceback):
        # Close on an exception too: the messages written so far are worth keeping.
        self.close()
        return False
