"""
The MCAP side of the reader and of recovery: the ``mcap`` library, and numpy where it is slow.

The library reads the summary (``make_reader(...).get_summary()``: schemas, channels,
chunk indexes, statistics), each chunk record (``Chunk.read``), decompresses it and checks
its CRC (``get_chunk_data_stream``), and walks a file whose writer died
(``StreamReader(emit_chunks=True)`` and ``breakup_chunk``). Two parts are ours, because
the library does them one Python object per message (docs/decisions.md has the figures):

- the message index entries of a chunk, read as one numpy array (``_index_entries``);
- the gather of every message's bytes of a channel into one array (``_gather``), which the
  reader then decodes in batches of one byte layout.

A damaged chunk (CRC, decompression, size, an index pointing off a message) raises
:class:`McapFormatError` naming the chunk (its number and byte offset) in one line.
"""

from dataclasses import dataclass, field
import io
from pathlib import Path
import struct

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, DataEnd, Footer, Header, Message, Schema
from mcap.stream_reader import (
    breakup_chunk,
    CRCValidationError,
    get_chunk_data_stream,
    StreamReader,
)
import numpy as np

from ..core.timebase import ns_to_s

MAGIC = b'\x89MCAP0\r\n'
# plain ints: numpy compares an array with an IntEnum element by element in Python
OP_CHUNK = int(Opcode.CHUNK)
OP_MESSAGE = int(Opcode.MESSAGE)
OP_MESSAGE_INDEX = int(Opcode.MESSAGE_INDEX)
_RECORD_HEAD = 1 + 8                # opcode, body length
_MESSAGE_HEAD = 2 + 4 + 8 + 8       # channel id, sequence, log time, publish time
# From a message record's first byte to its data.
MESSAGE_DATA_OFFSET = _RECORD_HEAD + _MESSAGE_HEAD
_INDEX_HEAD = _RECORD_HEAD + 2 + 4  # a message index's record head, channel id, byte length
# What the library raises on bytes that are not what the spec says.
_FORMAT_ERRORS = (McapError, struct.error, ValueError, UnicodeDecodeError, EOFError,
                  KeyError, OSError)


class McapFormatError(ValueError):
    """A record that is cut, damaged, or not what the spec says; one line."""


@dataclass
class ChannelMessages:
    """
    The messages of one channel, in file order, as numpy arrays.

    ``data`` holds every message's CDR bytes back to back; message ``i`` is
    ``data[start[i]:start[i] + length[i]]``.
    """

    log_time_ns: np.ndarray
    start: np.ndarray
    length: np.ndarray
    data: np.ndarray

    def message(self, i: int) -> bytes:
        return self.data[self.start[i]:self.start[i] + self.length[i]].tobytes()


def _gather(records: np.ndarray, data_start: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """Concatenate ``records[data_start[i]:data_start[i] + lengths[i]]`` for every i."""
    if len(lengths) and np.all(lengths == lengths[0]):
        index = data_start[:, None] + np.arange(lengths[0], dtype=np.int64)
        return records[index].reshape(-1)
    out_start = np.concatenate(([0], np.cumsum(lengths)[:-1]))
    index = np.repeat(data_start - out_start, lengths) + np.arange(int(lengths.sum()))
    return records[index]


def _le_u64(records: np.ndarray, at: np.ndarray) -> np.ndarray:
    """Read the little-endian uint64 at each byte offset ``at`` of ``records``, as int64."""
    raw = records[at[:, None] + np.arange(8)]
    return np.ascontiguousarray(raw).view('<u8').reshape(-1).astype(np.int64)


def _index_entries(raw: bytes, pos: int):
    """``(log_times, offsets)`` of the Message Index record at ``raw[pos:]``, as int64."""
    if len(raw) < pos + _INDEX_HEAD or raw[pos] != OP_MESSAGE_INDEX:
        raise McapFormatError('its message index is not where the chunk index says')
    (nbytes,) = struct.unpack_from('<I', raw, pos + _INDEX_HEAD - 4)
    if nbytes % 16 or pos + _INDEX_HEAD + nbytes > len(raw):
        raise McapFormatError('its message index is cut')
    entries = np.frombuffer(raw, dtype='<u8', count=nbytes // 8,
                            offset=pos + _INDEX_HEAD).reshape(-1, 2)
    return entries[:, 0].astype(np.int64), entries[:, 1].astype(np.int64)


def chunk_records(chunk: Chunk) -> bytes:
    """
    Return the uncompressed records of ``chunk`` (mcap: decompression and the CRC check).

    Raises McapFormatError when they do not decompress, fail the chunk's CRC (a chunk
    without one, CRC 0, is not checked) or do not have the size the chunk states.
    """
    try:
        stream, size = get_chunk_data_stream(chunk, validate_crc=True)
    except CRCValidationError as err:
        raise McapFormatError(f'its CRC does not match its records (stored 0x{err.expected:08x}, '
                              f'computed 0x{err.actual:08x})') from None
    except Exception as err:   # zstandard.ZstdError, lz4's RuntimeError, ...
        reason = str(err).replace('\n', ' ') or type(err).__name__
        raise McapFormatError(f'its {chunk.compression or "records"} do not decompress '
                              f'({reason})') from None
    if size != chunk.uncompressed_size:
        raise McapFormatError(f'it holds {size} bytes of records, its header says '
                              f'{chunk.uncompressed_size}')
    return stream.read(size)


class IndexedMcap:
    """
    A complete MCAP file (with its summary), read through its indexes.

    ``summary`` is the mcap library's Summary. The chunks read are kept, decompressed
    and checked, for the next topic (a run's chunks hold every topic). Raises
    McapFormatError when the file has no footer or summary.
    """

    def __init__(self, path):
        self.path = Path(path)
        with self.path.open('rb') as fileobj:
            size = fileobj.seek(0, 2)
            fileobj.seek(0)
            if fileobj.read(len(MAGIC)) != MAGIC:
                raise McapFormatError('the file does not start with the MCAP magic')
            fileobj.seek(max(0, size - len(MAGIC)))
            if size < 2 * len(MAGIC) or fileobj.read(len(MAGIC)) != MAGIC:
                raise McapFormatError('the file does not end with the MCAP magic')
            fileobj.seek(0)
            try:
                summary = make_reader(fileobj).get_summary()
            except _FORMAT_ERRORS as err:
                raise McapFormatError(f'its footer or summary does not parse '
                                      f'({type(err).__name__}: {err})'.replace('\n', ' ')) \
                    from None
        if summary is None:
            raise McapFormatError('the file has no MCAP summary section')
        self.summary = summary
        self.chunk_indexes = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
        self._chunks = {}   # chunk number -> (records as uint8, {channel: (times, offsets)})

    def topic_channels(self, topic: str) -> list:
        return [c for c in self.summary.channels.values() if c.topic == topic]

    def describe_chunk(self, number: int) -> str:
        chunk = self.chunk_indexes[number]
        return (f'chunk {number + 1} of {len(self.chunk_indexes)} (at byte '
                f'{chunk.chunk_start_offset}, log times {ns_to_s(chunk.message_start_time):.4f}-'
                f'{ns_to_s(chunk.message_end_time):.4f} s)')

    def _chunk(self, fileobj, number: int):
        cached = self._chunks.get(number)
        if cached is not None:
            return cached
        index = self.chunk_indexes[number]
        fileobj.seek(index.chunk_start_offset)
        raw = fileobj.read(index.chunk_length + index.message_index_length)
        try:
            if len(raw) < index.chunk_length or raw[0] != OP_CHUNK:
                raise McapFormatError('it is not where the chunk index says')
            try:
                chunk = Chunk.read(ReadDataStream(io.BytesIO(raw[_RECORD_HEAD:
                                                                 index.chunk_length])))
            except _FORMAT_ERRORS as err:
                raise McapFormatError(f'its header does not parse ({err})') from None
            records = np.frombuffer(chunk_records(chunk), dtype=np.uint8)
            entries = {cid: _index_entries(raw, offset - index.chunk_start_offset)
                       for cid, offset in index.message_index_offsets.items()}
        except McapFormatError as err:
            raise McapFormatError(f'{self.describe_chunk(number)} is damaged: {err}') from None
        self._chunks[number] = records, entries, chunk
        return self._chunks[number]

    def messages(self, channel_ids) -> ChannelMessages:
        """
        Every message of the channels ``channel_ids`` (file order; chunks in file order).

        Uses each chunk's message index; a chunk without one is walked by mcap.
        """
        channel_ids = set(channel_ids)
        times, starts, lengths, pieces = [], [], [], []
        offset = 0
        with self.path.open('rb') as fileobj:
            for number, index in enumerate(self.chunk_indexes):
                indexed = channel_ids & index.message_index_offsets.keys()
                if index.message_index_offsets and not indexed:
                    continue
                records, entries, chunk = self._chunk(fileobj, number)
                if index.message_index_offsets:
                    t, n, piece = self._indexed(number, records, entries, indexed)
                else:
                    t, n, piece = self._walked(chunk, channel_ids)
                if not len(t):
                    continue
                times.append(t)
                starts.append(offset + np.concatenate(([0], np.cumsum(n)[:-1])))
                lengths.append(n)
                pieces.append(piece)
                offset += int(n.sum())
        if not times:
            empty = np.zeros(0, dtype=np.int64)
            return ChannelMessages(empty, empty, empty, np.zeros(0, dtype=np.uint8))
        return ChannelMessages(np.concatenate(times), np.concatenate(starts),
                               np.concatenate(lengths), np.concatenate(pieces))

    def _indexed(self, number: int, records: np.ndarray, entries: dict, channel_ids):
        picked = [entries[cid] for cid in sorted(channel_ids)]
        t = np.concatenate([p[0] for p in picked])
        s = np.concatenate([p[1] for p in picked])
        order = np.argsort(s, kind='stable')  # file order across channels
        t, s = t[order], s[order]
        if np.any(s < 0) or np.any(s + MESSAGE_DATA_OFFSET > len(records)) \
                or np.any(records[s] != OP_MESSAGE):
            raise McapFormatError(f'{self.describe_chunk(number)} is damaged: a message '
                                  'index entry points off a message')
        n = _le_u64(records, s + 1) - _MESSAGE_HEAD
        data_start = s + MESSAGE_DATA_OFFSET
        if np.any(n < 0) or np.any(data_start + n > len(records)):
            raise McapFormatError(f'{self.describe_chunk(number)} is damaged: a message '
                                  'overruns it')
        return t, n, _gather(records, data_start, n)

    @staticmethod
    def _walked(chunk: Chunk, channel_ids):
        messages = [r for r in breakup_chunk(chunk) if isinstance(r, Message)
                    and r.channel_id in channel_ids]
        t = np.array([m.log_time for m in messages], dtype=np.int64)
        n = np.array([len(m.data) for m in messages], dtype=np.int64)
        piece = np.frombuffer(b''.join(m.data for m in messages), dtype=np.uint8)
        return t, n, piece


@dataclass
class ScanResult:
    """What a record-by-record walk of a (possibly cut) data section found."""

    profile: str = ''
    schemas: dict = field(default_factory=dict)
    channels: dict = field(default_factory=dict)
    # (channel_id, log_time, data bytes) in file order.
    messages: list = field(default_factory=list)
    complete_chunks: int = 0
    # Why the walk stopped before the end of a data section, or '' when it did not.
    stopped: str = ''
    stopped_at: int = -1


def scan(buf) -> ScanResult:
    """
    Walk an MCAP file's data section (mcap's StreamReader); keep every whole chunk.

    A chunk counts only when it is whole (it decompresses to its size, passes its CRC when
    it has one, and its records parse): the walk stops at the first chunk or record that
    is cut or damaged, whose messages are dropped, never half-taken.
    """
    result = ScanResult()
    if bytes(buf[:len(MAGIC)]) != MAGIC:
        raise McapFormatError('the file does not start with the MCAP magic')
    stream = io.BytesIO(buf)
    records = StreamReader(stream, emit_chunks=True, record_size_limit=len(buf)).records
    while True:
        at = stream.tell()
        try:
            record = next(records)
        except StopIteration:
            return result
        except _FORMAT_ERRORS as err:
            if at == len(buf):   # ends between records: a writer that never closed the file
                return result
            result.stopped = f'record cut or damaged at byte {at} ({type(err).__name__}: {err})'
            result.stopped_at = at
            return result
        if isinstance(record, Header):
            result.profile = record.profile
        elif isinstance(record, Chunk):
            try:
                chunk_records(record)   # its size and CRC
                inner = breakup_chunk(record)
            except (McapFormatError, *_FORMAT_ERRORS) as err:
                result.stopped = f'chunk at byte {at} is damaged: {err}'
                result.stopped_at = at
                return result
            _take(inner, result)
            result.complete_chunks += 1
        elif isinstance(record, (Schema, Channel, Message)):
            _take([record], result)
        elif isinstance(record, (DataEnd, Footer)):
            return result


def _take(records, result: ScanResult) -> None:
    for record in records:
        if isinstance(record, Schema):
            result.schemas[record.id] = record
        elif isinstance(record, Channel):
            result.channels[record.id] = record
        elif isinstance(record, Message):
            result.messages.append((record.channel_id, record.log_time, record.data))
