"""
Just enough of the MCAP format (https://mcap.dev/spec) for our bags, fast and lenient.

The reader needs it to be fast, and recovery to salvage the bags whose writer died.

A file is the 8-byte magic, then records (opcode uint8, body length uint64, body), then the
magic again. Integers are little-endian; a string is a uint32 byte length and UTF-8 bytes;
a map or array is a uint32 byte length and its entries. The data section (header, chunks,
each followed by its message indexes, ...) ends with a Data End record; the summary
section (schemas, channels, chunk indexes, statistics, ...) and a Footer that points to it
follow. A writer that dies leaves only part of the data section, perhaps a cut record.

Two ways through a file are offered: :class:`IndexedMcap` follows the summary and the
message indexes (fast: numpy does the per-message work), and :func:`scan` walks the data
section record by record and stops cleanly at the first incomplete one (for recovery).
"""

from binascii import crc32
from dataclasses import dataclass, field
from pathlib import Path
import struct

import numpy as np

MAGIC = b'\x89MCAP0\r\n'

OP_HEADER = 0x01
OP_FOOTER = 0x02
OP_SCHEMA = 0x03
OP_CHANNEL = 0x04
OP_MESSAGE = 0x05
OP_CHUNK = 0x06
OP_MESSAGE_INDEX = 0x07
OP_CHUNK_INDEX = 0x08
OP_STATISTICS = 0x0B
OP_METADATA = 0x0C
OP_DATA_END = 0x0F

_RECORD_HEAD = struct.Struct('<BQ')  # opcode, body length
_FOOTER_SIZE = _RECORD_HEAD.size + 8 + 8 + 4
_U16 = struct.Struct('<H')
_U32 = struct.Struct('<I')
_U64 = struct.Struct('<Q')
_MESSAGE_HEAD = struct.Struct('<HIQQ')  # channel id, sequence, log time, publish time
# From a message record's first byte to its data: opcode, length, then _MESSAGE_HEAD.
MESSAGE_DATA_OFFSET = _RECORD_HEAD.size + _MESSAGE_HEAD.size
_CHUNK_HEAD = struct.Struct('<QQQI')  # start time, end time, uncompressed size, crc


class McapFormatError(ValueError):
    """A record that is cut, too long for its container, or not what the spec says."""


@dataclass(frozen=True)
class Schema:
    id: int
    name: str
    encoding: str
    data: bytes


@dataclass(frozen=True)
class Channel:
    id: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: dict


@dataclass(frozen=True)
class ChunkIndex:
    message_start_time: int
    message_end_time: int
    chunk_start_offset: int
    chunk_length: int
    message_index_offsets: dict
    message_index_length: int
    compression: str


@dataclass
class Summary:
    schemas: dict = field(default_factory=dict)
    channels: dict = field(default_factory=dict)
    chunk_indexes: list = field(default_factory=list)
    channel_message_counts: dict = field(default_factory=dict)
    message_count: int = 0
    has_statistics: bool = False


class _Body:
    """Sequential reads inside one record body, bounds-checked against its end."""

    __slots__ = ('buf', 'pos', 'end')

    def __init__(self, buf, pos: int, end: int):
        self.buf, self.pos, self.end = buf, pos, end

    def take(self, nbytes: int):
        if nbytes < 0 or self.pos + nbytes > self.end:
            raise McapFormatError(f'field of {nbytes} bytes overruns its record at {self.pos}')
        start = self.pos
        self.pos += nbytes
        return self.buf[start:self.pos]

    def unpack(self, fmt: struct.Struct):
        values = fmt.unpack_from(self.buf, self.pos) if self.pos + fmt.size <= self.end else None
        if values is None:
            raise McapFormatError(f'record field overruns its record at {self.pos}')
        self.pos += fmt.size
        return values

    def u16(self) -> int:
        return self.unpack(_U16)[0]

    def u32(self) -> int:
        return self.unpack(_U32)[0]

    def u64(self) -> int:
        return self.unpack(_U64)[0]

    def sub(self):
        """Return the map or array that starts here (uint32 byte length); step past it."""
        length = self.u32()
        if self.pos + length > self.end:
            raise McapFormatError(f'map or array overruns its record at {self.pos}')
        inner = _Body(self.buf, self.pos, self.pos + length)
        self.pos += length
        return inner

    def string(self) -> str:
        return bytes(self.take(self.u32())).decode('utf-8')

    def string_map(self) -> dict:
        inner = self.sub()
        result = {}
        while inner.pos < inner.end:
            key = inner.string()
            result[key] = inner.string()
        return result


def parse_schema(buf, start: int, end: int) -> Schema:
    body = _Body(buf, start, end)
    schema_id = body.u16()
    name = body.string()
    encoding = body.string()
    data = bytes(body.take(body.u32()))
    return Schema(schema_id, name, encoding, data)


def parse_channel(buf, start: int, end: int) -> Channel:
    body = _Body(buf, start, end)
    channel_id = body.u16()
    schema_id = body.u16()
    topic = body.string()
    encoding = body.string()
    return Channel(channel_id, schema_id, topic, encoding, body.string_map())


def _decompress(compression: str, data, size: int) -> bytes:
    if compression == '':
        return data
    if compression == 'zstd':
        import zstandard  # a dependency of mcap

        return zstandard.ZstdDecompressor().decompress(bytes(data), max_output_size=size)
    if compression == 'lz4':
        import lz4.frame  # a dependency of mcap and rosbags

        return lz4.frame.decompress(bytes(data))
    raise McapFormatError(f'unsupported chunk compression {compression!r}')


def chunk_records(buf, start: int, end: int):
    """
    Return the uncompressed records of the Chunk record body ``buf[start:end]``.

    Raises McapFormatError when the chunk is cut, does not decompress to its stated size,
    or fails its CRC (when the writer stored one).
    """
    body = _Body(buf, start, end)
    _, _, uncompressed_size, crc = body.unpack(_CHUNK_HEAD)
    compression = body.string()
    records = _decompress(compression, body.take(body.u64()), uncompressed_size)
    if len(records) != uncompressed_size:
        raise McapFormatError(
            f'chunk at {start} holds {len(records)} bytes, its header says {uncompressed_size}')
    if crc and crc32(records) != crc:
        raise McapFormatError(f'chunk at {start} fails its CRC')
    return records


def iter_records(buf, start: int, end: int):
    """
    Yield ``(opcode, body_start, body_end)`` for the records in ``buf[start:end]``.

    Raises McapFormatError at a record that does not fit; the records before it are
    yielded first.
    """
    pos = start
    head = _RECORD_HEAD.size
    while pos < end:
        if pos + head > end:
            raise McapFormatError(f'record header cut at offset {pos}')
        opcode, length = _RECORD_HEAD.unpack_from(buf, pos)
        body_start = pos + head
        body_end = body_start + length
        if body_end > end:
            raise McapFormatError(
                f'record 0x{opcode:02x} at offset {pos} needs {length} bytes, '
                f'{end - body_start} remain')
        yield opcode, body_start, body_end
        pos = body_end


def message_head(buf, body_start: int):
    """``(channel_id, sequence, log_time, publish_time)`` of a Message record body."""
    return _MESSAGE_HEAD.unpack_from(buf, body_start)


def read_footer(fileobj, size: int):
    """
    ``(summary_start, summary_offset_start)`` from the file's Footer.

    Raises McapFormatError naming what is missing when the file does not end in a Footer
    and the closing magic (a writer that died, or a cut file).
    """
    if size < len(MAGIC) * 2 + _FOOTER_SIZE:
        raise McapFormatError(f'file of {size} bytes is too short for an MCAP footer')
    fileobj.seek(size - len(MAGIC) - _FOOTER_SIZE)
    tail = fileobj.read(_FOOTER_SIZE + len(MAGIC))
    if tail[-len(MAGIC):] != MAGIC:
        raise McapFormatError('the file does not end with the MCAP magic')
    opcode, length = _RECORD_HEAD.unpack_from(tail, 0)
    if opcode != OP_FOOTER or length != _FOOTER_SIZE - _RECORD_HEAD.size:
        raise McapFormatError('the file has no MCAP footer record')
    summary_start, summary_offset_start = struct.unpack_from('<QQ', tail, _RECORD_HEAD.size)
    return summary_start, summary_offset_start


def _take_definition(buf, opcode: int, start: int, end: int, into) -> bool:
    """Add a schema or channel record to ``into.schemas``/``channels``; False if neither."""
    if opcode == OP_SCHEMA:
        schema = parse_schema(buf, start, end)
        into.schemas[schema.id] = schema
    elif opcode == OP_CHANNEL:
        channel = parse_channel(buf, start, end)
        into.channels[channel.id] = channel
    else:
        return False
    return True


def _parse_summary(buf) -> Summary:
    summary = Summary()
    for opcode, start, end in iter_records(buf, 0, len(buf)):
        if _take_definition(buf, opcode, start, end, summary):
            continue
        if opcode == OP_CHUNK_INDEX:
            body = _Body(buf, start, end)
            t0, t1, offset, length = body.u64(), body.u64(), body.u64(), body.u64()
            inner = body.sub()
            offsets = {}
            while inner.pos < inner.end:
                channel_id = inner.u16()
                offsets[channel_id] = inner.u64()
            index_length = body.u64()
            summary.chunk_indexes.append(
                ChunkIndex(t0, t1, offset, length, offsets, index_length, body.string()))
        elif opcode == OP_STATISTICS:
            body = _Body(buf, start, end)
            summary.message_count = body.u64()
            body.take(2 + 4 + 4 + 4 + 4 + 8 + 8)
            inner = body.sub()
            while inner.pos < inner.end:
                channel_id = inner.u16()
                summary.channel_message_counts[channel_id] = inner.u64()
            summary.has_statistics = True
        elif opcode == OP_FOOTER:
            break
    return summary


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


class IndexedMcap:
    """
    A complete MCAP file (with its summary), read through its indexes.

    Raises McapFormatError when the file has no footer or summary.
    """

    def __init__(self, path):
        self.path = Path(path)
        with self.path.open('rb') as fileobj:
            size = fileobj.seek(0, 2)
            fileobj.seek(0)
            if fileobj.read(len(MAGIC)) != MAGIC:
                raise McapFormatError('the file does not start with the MCAP magic')
            summary_start, _ = read_footer(fileobj, size)
            if summary_start == 0:
                raise McapFormatError('the file has no MCAP summary section')
            fileobj.seek(summary_start)
            summary_end = size - len(MAGIC) - _FOOTER_SIZE
            self.summary = _parse_summary(fileobj.read(summary_end - summary_start))

    def topic_channels(self, topic: str) -> list:
        return [c for c in self.summary.channels.values() if c.topic == topic]

    def messages(self, channel_ids) -> ChannelMessages:
        """
        Every message of the channels ``channel_ids`` (file order; chunks in file order).

        Uses each chunk's message index; a chunk without one is walked record by record.
        """
        channel_ids = set(channel_ids)
        times, starts, lengths, pieces = [], [], [], []
        offset = 0
        with self.path.open('rb') as fileobj:
            chunks = sorted(self.summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
            for chunk in chunks:
                indexed = channel_ids & chunk.message_index_offsets.keys()
                if chunk.message_index_offsets and not indexed:
                    continue
                fileobj.seek(chunk.chunk_start_offset)
                raw = fileobj.read(chunk.chunk_length + chunk.message_index_length)
                records = np.frombuffer(
                    chunk_records(raw, _RECORD_HEAD.size, chunk.chunk_length), dtype=np.uint8)
                if chunk.message_index_offsets:
                    t, s = self._indexed(raw, chunk, indexed)
                else:
                    t, s = self._walked(records, channel_ids)
                if not len(t):
                    continue
                if np.any(records[s] != OP_MESSAGE):
                    raise McapFormatError(f'a message index of chunk at '
                                          f'{chunk.chunk_start_offset} points off a message')
                body_length = _le_u64(records, s + 1)
                n = body_length - _MESSAGE_HEAD.size
                data_start = s + MESSAGE_DATA_OFFSET
                if np.any(data_start + n > len(records)):
                    raise McapFormatError(
                        f'a message of chunk at {chunk.chunk_start_offset} overruns it')
                times.append(t)
                starts.append(offset + np.concatenate(([0], np.cumsum(n)[:-1])))
                lengths.append(n)
                pieces.append(_gather(records, data_start, n))
                offset += int(n.sum())
        if not times:
            empty = np.zeros(0, dtype=np.int64)
            return ChannelMessages(empty, empty, empty, np.zeros(0, dtype=np.uint8))
        return ChannelMessages(np.concatenate(times).astype(np.int64), np.concatenate(starts),
                               np.concatenate(lengths), np.concatenate(pieces))

    @staticmethod
    def _indexed(raw: bytes, chunk: ChunkIndex, channel_ids):
        times, offsets = [], []
        for channel_id in sorted(channel_ids):
            pos = chunk.message_index_offsets[channel_id] - chunk.chunk_start_offset
            opcode, length = _RECORD_HEAD.unpack_from(raw, pos)
            if opcode != OP_MESSAGE_INDEX:
                raise McapFormatError(f'no message index at {pos + chunk.chunk_start_offset}')
            body = _Body(raw, pos + _RECORD_HEAD.size, pos + _RECORD_HEAD.size + length)
            body.u16()
            entries = np.frombuffer(body.take(body.u32()), dtype='<u8').reshape(-1, 2)
            times.append(entries[:, 0])
            offsets.append(entries[:, 1])
        t = np.concatenate(times).astype(np.int64)
        s = np.concatenate(offsets).astype(np.int64)
        order = np.argsort(s, kind='stable')  # file order across channels
        return t[order], s[order]

    @staticmethod
    def _walked(records: np.ndarray, channel_ids):
        buf = records.tobytes()
        times, offsets = [], []
        for opcode, start, _ in iter_records(buf, 0, len(buf)):
            if opcode == OP_MESSAGE:
                channel_id, _, log_time, _ = _MESSAGE_HEAD.unpack_from(buf, start)
                if channel_id in channel_ids:
                    times.append(log_time)
                    offsets.append(start - _RECORD_HEAD.size)
        return np.array(times, dtype=np.int64), np.array(offsets, dtype=np.int64)


def _le_u64(records: np.ndarray, at: np.ndarray) -> np.ndarray:
    """Read the little-endian uint64 at each byte offset ``at`` of ``records``, as int64."""
    raw = records[at[:, None] + np.arange(8)]
    return np.ascontiguousarray(raw).view('<u8').reshape(-1).astype(np.int64)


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
    Walk an MCAP file's data section; keep every complete chunk, stop at the first cut one.

    A chunk counts only when it is whole (its records decompress and parse to the end):
    the messages of a cut or corrupt chunk are dropped, never half-taken.
    """
    result = ScanResult()
    if bytes(buf[:len(MAGIC)]) != MAGIC:
        raise McapFormatError('the file does not start with the MCAP magic')
    try:
        for opcode, start, end in iter_records(buf, len(MAGIC), len(buf)):
            if opcode == OP_HEADER:
                result.profile = _Body(buf, start, end).string()
            elif opcode in (OP_SCHEMA, OP_CHANNEL, OP_MESSAGE):
                _take_records(buf, [(opcode, start, end)], result)
            elif opcode == OP_CHUNK:
                try:
                    records = chunk_records(buf, start, end)
                    inner = list(iter_records(records, 0, len(records)))
                    staged = ScanResult()
                    _take_records(records, inner, staged)
                except (McapFormatError, struct.error, UnicodeDecodeError) as err:
                    result.stopped, result.stopped_at = f'corrupt chunk: {err}', start
                    return result
                result.schemas.update(staged.schemas)
                result.channels.update(staged.channels)
                result.messages.extend(staged.messages)
                result.complete_chunks += 1
            elif opcode in (OP_DATA_END, OP_FOOTER):
                return result
    except McapFormatError as err:
        result.stopped = str(err)
        result.stopped_at = len(buf)
    return result


def _take_records(buf, records, result: ScanResult) -> None:
    for opcode, start, end in records:
        if _take_definition(buf, opcode, start, end, result):
            continue
        if opcode == OP_MESSAGE:
            if end - start < _MESSAGE_HEAD.size:
                raise McapFormatError(f'message record at {start} is too short')
            channel_id, _, log_time, _ = _MESSAGE_HEAD.unpack_from(buf, start)
            data = bytes(buf[start + _MESSAGE_HEAD.size:end])
            result.messages.append((channel_id, log_time, data))
