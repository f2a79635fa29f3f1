"""
Reading MCAP bags (ours, or ``ros2 bag record -s mcap``'s) through the ``mcap`` library.

Yields serialized CDR messages with their topic, type and times; decoding is the caller's.
"""

from dataclasses import dataclass
import heapq
import os
import struct
from typing import Iterable, Iterator, List, Optional
import zlib

from mcap.exceptions import McapError
from mcap.reader import make_reader
import numpy as np

from .layout import MetadataError, parse_metadata


_OP_CHUNK, _OP_MESSAGE = 0x06, 0x05
_U16 = struct.Struct('<H').unpack_from
_U32 = struct.Struct('<I').unpack_from
_U64 = struct.Struct('<Q').unpack_from


def _pick_messages(records, channels, out):
    """Append the data of the Message records of ``channels`` found in a chunk's records."""
    position, end = 0, len(records)
    while position + 9 <= end:
        opcode = records[position]
        length = _U64(records, position + 1)[0]
        start = position + 9
        # Message: channel id (u16), sequence (u32), log time, publish time (u64), data.
        if opcode == _OP_MESSAGE and _U16(records, start)[0] in channels:
            out.append(records[start + 22:start + length])
        position = start + length


def _decompressed(data, compression, size):
    """Return a chunk's records, decompressed; ValueError for unknown or corrupt data."""
    if compression == 'zstd':
        import zstandard
        try:
            return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
        except zstandard.ZstdError as error:
            raise ValueError(f'zstd: {error}') from None
    if compression == 'lz4':
        import lz4.frame
        try:
            return lz4.frame.decompress(data)
        except RuntimeError as error:
            raise ValueError(f'lz4: {error}') from None
    if compression:
        raise ValueError(f'unknown chunk compression {compression!r}')
    return data


class BagError(ValueError):
    """A bag that cannot be read: missing, empty, truncated, or without what was asked for."""


@dataclass(frozen=True)
class BagMessage:
    """One recorded message: serialized CDR bytes and its log (receive) and publish times."""

    topic: str
    type_name: str
    data: bytes
    log_time_ns: int
    publish_time_ns: int


def read_metadata_file(path: str) -> dict:
    """Return the bag metadata of a ``metadata.yaml``; BagError (one line) if it is not one."""
    try:
        with open(path, encoding='utf-8') as handle:
            return parse_metadata(handle.read(), path)
    except (MetadataError, UnicodeDecodeError) as error:
        raise BagError(str(error) if isinstance(error, MetadataError)
                       else f'{path} is not text') from None


def custom_data_of(records: dict) -> dict:
    """
    Return the custom data of a file's Metadata records ({name: [metadata dict, ...]}).

    From the last ``rosbag2`` record that carries any (rosbag2 writes one at open and one at
    close), else from the ``furuta_ros`` record of bags this package wrote before.
    """
    for metadata in reversed(records.get('rosbag2', [])):
        try:
            info = parse_metadata(metadata.get('serialized_metadata', ''), 'the rosbag2 record')
        except MetadataError:
            continue
        if isinstance(info.get('custom_data'), dict) and info['custom_data']:
            return {str(k): str(v) for k, v in info['custom_data'].items()}
    for metadata in reversed(records.get('furuta_ros', [])):
        return dict(metadata)
    return {}


def _check_storage(bag, info):
    """Refuse, in one line, a bag whose metadata says it is not plain MCAP."""
    storage = info.get('storage_identifier')
    if storage and storage != 'mcap':
        raise BagError(f'{bag} is a {storage} bag; furuta_ros reads MCAP bags: convert it '
                       'with `ros2 bag convert`')
    if info.get('compression_mode') == 'file':
        raise BagError(f'{bag} is compressed file by file ({info.get("compression_format")}); '
                       'convert it to an uncompressed bag with `ros2 bag convert`')


MCAP_MAGIC = b'\x89MCAP0\r\n'
# What a file that is no MCAP often is: (its first bytes, what to tell the user).
_NOT_MCAP = ((b'SQLite format 3\x00', 'an sqlite3 bag file; furuta_ros reads MCAP: convert '
              'it with `ros2 bag convert`'),
             (b'\x28\xb5\x2f\xfd', 'zstd-compressed; decompress it first (`zstd -d`)'))


def check_magic(path: str) -> None:
    """Raise BagError (one line) unless ``path`` starts as an MCAP file does."""
    with open(path, 'rb') as handle:
        start = handle.read(16)
    if start.startswith(MCAP_MAGIC):
        return
    for prefix, what in _NOT_MCAP:
        if start.startswith(prefix):
            raise BagError(f'{path} is {what}')
    if not start:
        raise BagError(f'{path} is empty')
    if MCAP_MAGIC.startswith(start):
        raise BagError(f'{path} is cut short: {len(start)} bytes, less than an MCAP header')
    raise BagError(f'{path} is not an MCAP file (it starts with {start[:8]!r})')


def mcap_paths(bag: str) -> List[str]:
    """
    Return the .mcap files of a bag, in order: a file itself; a directory's split files.

    The order of ``relative_file_paths`` in metadata.yaml, as rosbag2 splits a recording; with
    no metadata.yaml, the directory's .mcap files by their split number (``<name>_<n>.mcap``).
    """
    if os.path.isfile(bag):
        return [bag]
    if not os.path.isdir(bag):
        raise BagError(f'no bag at {bag}')
    metadata = os.path.join(bag, 'metadata.yaml')
    if os.path.isfile(metadata):
        info = read_metadata_file(metadata)
        _check_storage(bag, info)
        files = [os.path.join(bag, f) for f in info.get('relative_file_paths') or []]
        missing = [f for f in files if not os.path.isfile(f)]
        if files and missing:
            raise BagError(f'{bag}: metadata.yaml lists {len(files)} files, '
                           f'{len(missing)} of them missing ({os.path.basename(missing[0])})')
        if files:
            return files
    found = sorted((f for f in os.listdir(bag) if f.endswith('.mcap')), key=_split_number)
    if not found:
        raise BagError(f'{bag} holds no .mcap file')
    return [os.path.join(bag, f) for f in found]


def _split_number(name):
    """Return a sort key: (the number after the last '_', the name) of a split file."""
    stem = name[:-len('.mcap')]
    tail = stem.rsplit('_', 1)[-1]
    return (int(tail) if tail.isdigit() else -1, name)


def mcap_path(bag: str) -> str:
    """Return the first .mcap file of a bag directory (or the path itself if it is a file)."""
    return mcap_paths(bag)[0]


class BagReader:
    """
    Read a bag directory (one file or split into several) or one .mcap file.

    ``topics`` maps topic -> (type, message count over every file); the messages of a split
    bag come file after file, in the order rosbag2 wrote them.
    """

    def __init__(self, bag: str, skip_damaged: bool = False):
        paths = mcap_paths(bag)
        self.path = paths[0] if len(paths) == 1 else bag
        yaml_path = os.path.join(bag, 'metadata.yaml')
        self.directory_metadata = read_metadata_file(yaml_path) if (
            os.path.isdir(bag) and os.path.isfile(yaml_path)) else {}
        self.files = []
        try:
            for path in paths:
                self.files.append(McapFile(path, skip_damaged))
        except BagError:
            self.close()
            raise
        self.header = self.files[0].header
        self.topics = {}
        for file in self.files:
            for topic, (type_name, count) in file.topics.items():
                known = self.topics.get(topic, (type_name, 0))
                self.topics[topic] = (known[0] or type_name, known[1] + count)

    @property
    def message_count(self) -> int:
        """Return the number of messages in every file (from their statistics)."""
        return sum(f.summary.statistics.message_count for f in self.files
                   if f.summary.statistics)

    @property
    def skipped(self) -> dict:
        """Return the damaged chunks skipped so far, and their messages, over every file."""
        return {key: sum(f.skipped[key] for f in self.files) for key in ('chunks', 'messages')}

    def metadata_records(self) -> dict:
        """Return {name: [metadata dict, ...]} of the Metadata records, file after file."""
        records = {}
        for file in self.files:
            for name, entries in file.metadata_records().items():
                records.setdefault(name, []).extend(entries)
        return records

    def custom_data(self) -> dict:
        """Return the bag's custom data (``ros2 bag record --custom-data``, or ours)."""
        custom = self.directory_metadata.get('custom_data')
        return custom_data_of(self.metadata_records()) or (
            {str(k): str(v) for k, v in custom.items()} if isinstance(custom, dict) else {})

    def channels(self) -> dict:
        """Return the channels by id (the first file's where split files reuse an id)."""
        channels = {}
        for file in reversed(self.files):
            channels.update(file.summary.channels)
        return channels

    def messages(self, topics: Optional[Iterable[str]] = None,
                 log_time_order: bool = True) -> Iterator[BagMessage]:
        """Yield BagMessages (in log-time order, or file order), optionally only of topics."""
        if topics:
            missing = sorted(set(topics) - set(self.topics))
            if missing:
                raise BagError(f'{self.path} has no topic {missing}; it has '
                               f'{sorted(self.topics)}')
        streams = [f.messages(topics, log_time_order) for f in self.files
                   if not topics or set(topics) & set(f.topics)]
        if log_time_order and len(streams) > 1:
            yield from heapq.merge(*streams, key=lambda m: m.log_time_ns)
        else:
            for stream in streams:
                yield from stream

    def payloads(self, topic: str) -> List[bytes]:
        """Return the serialized messages of one topic, file after file, as a list of bytes."""
        self._require(topic)
        out = []
        for file in self.files:
            if topic in file.topics:
                out.extend(file.payloads(topic))
        return out

    def payload_matrix(self, topic: str) -> Optional[np.ndarray]:
        """Return one topic's messages as an (N, size) uint8 array over every file, or None."""
        self._require(topic)
        blocks = [f.payload_matrix(topic) for f in self.files if topic in f.topics]
        if any(block is None for block in blocks):
            return None
        blocks = [block for block in blocks if len(block)]
        if not blocks:
            return np.zeros((0, 0), dtype=np.uint8)
        if len({block.shape[1] for block in blocks}) > 1:
            return None
        return np.concatenate(blocks)

    def _require(self, topic):
        if topic not in self.topics:
            raise BagError(f'{self.path} has no topic {topic!r}; it has {sorted(self.topics)}')

    def close(self) -> None:
        """Close every file."""
        for file in self.files:
            file.close()

    def __enter__(self):
        """Use as a context manager."""
        return self

    def __exit__(self, *_):
        """Close on leaving the block."""
        self.close()


class McapFile:
    """One .mcap file of a bag; ``topics`` maps topic -> (type, message count)."""

    def __init__(self, path, skip_damaged=False):
        self.path = path
        # A chunk whose CRC fails is refused, or, when asked, skipped and counted here.
        self.skip_damaged = skip_damaged
        self.skipped = {'chunks': 0, 'messages': 0}
        check_magic(self.path)
        self._stream = open(self.path, 'rb')
        try:
            self._reader = make_reader(self._stream, validate_crcs=True)
            self.header = self._reader.get_header()
            self.summary = self._reader.get_summary()
        except (McapError, EOFError, ValueError, struct.error) as error:
            self.close()
            raise BagError(f'{self.path} is truncated or not MCAP ({error}); '
                           f'try `furuta-ros bag repair {self.path}`') from None
        if self.summary is None:
            self.close()
            raise BagError(f'{self.path} has no summary (a recording that was killed?); '
                           f'try `furuta-ros bag repair {self.path}`')
        counts = self.summary.statistics.channel_message_counts if (
            self.summary.statistics) else {}
        self.topics = {}
        for channel_id, channel in self.summary.channels.items():
            schema = self.summary.schemas.get(channel.schema_id)
            self.topics[channel.topic] = (schema.name if schema else '',
                                          counts.get(channel_id, 0))

    def metadata_records(self):
        """Return {name: [metadata dict, ...]} of the file's Metadata records, in file order."""
        records = {}
        for record in self._reader.iter_metadata():
            records.setdefault(record.name, []).append(dict(record.metadata))
        return records

    def channels(self):
        """Return the summary's channels by id."""
        return self.summary.channels

    def messages(self, topics=None, log_time_order=True):
        """Yield BagMessages (in log-time order, or file order), optionally only of topics."""
        wanted = set(topics) if topics else None
        if wanted:
            missing = sorted(wanted - set(self.topics))
            if missing:
                raise BagError(f'{self.path} has no topic {missing}; it has '
                               f'{sorted(self.topics)}')
        try:
            for schema, channel, message in self._reader.iter_messages(
                    topics=list(wanted) if wanted else None, log_time_order=log_time_order):
                yield BagMessage(channel.topic, schema.name if schema else '', message.data,
                                 message.log_time, message.publish_time)
        except (McapError, EOFError, struct.error, ValueError) as error:
            # ValueError: the mcap library's CRCValidationError, among others.
            raise BagError(f'{self.path}: {error} (corrupt data)') from None

    def payloads(self, topic):
        """
        Return the serialized messages of one topic, in file order, as a list of bytes.

        The fast path of the analysis: it reads each chunk once and picks the topic's Message
        records out of it by their channel id, without building a record object for every
        message of every topic (the mcap library's iterator does, at ~10 us each).
        """
        channels = {cid for cid, c in self.summary.channels.items() if c.topic == topic}
        if not channels:
            raise BagError(f'{self.path} has no topic {topic!r}; it has {sorted(self.topics)}')
        out = []
        for index in sorted(self.summary.chunk_indexes, key=lambda ci: ci.chunk_start_offset):
            records = self._chunk_records(index)
            _pick_messages(records, channels, out)
        return out

    def payload_matrix(self, topic):
        """
        Return one topic's serialized messages as an (N, size) uint8 array, or None.

        The fastest path: each chunk's message index gives the offsets of the topic's records,
        and when every message has the same size (a recorded JointState stream does) they are
        gathered with one numpy index, no Python object per message. None when the sizes
        differ or the file has no message index (use ``payloads``).
        """
        channels = {cid for cid, c in self.summary.channels.items() if c.topic == topic}
        if not channels:
            raise BagError(f'{self.path} has no topic {topic!r}; it has {sorted(self.topics)}')
        blocks = []
        for index in sorted(self.summary.chunk_indexes, key=lambda ci: ci.chunk_start_offset):
            if not index.message_index_offsets:
                return None  # a file written without message indexes
            offsets = [self._message_offsets(index.message_index_offsets[c])
                       for c in channels if c in index.message_index_offsets]
            if not offsets:
                continue  # no message of this topic in this chunk
            records = self._chunk_records(index)
            if not records:
                continue  # a damaged chunk, skipped as asked
            starts = np.sort(np.concatenate(offsets))
            records = np.frombuffer(records, dtype=np.uint8)
            length_bytes = records[starts[:, None] + 1 + np.arange(8)]
            lengths = length_bytes.copy().view('<u8')[:, 0]
            if np.any(lengths != lengths[0]) or (blocks and lengths[0] != blocks[0].shape[1]
                                                 + 22):
                return None
            size = int(lengths[0]) - 22
            blocks.append(records[starts[:, None] + 9 + 22 + np.arange(size)])
        if not blocks:
            return np.zeros((0, 0), dtype=np.uint8)
        return np.concatenate(blocks)

    def _message_offsets(self, file_offset):
        """Return the record offsets (in its chunk) listed by one MessageIndex record."""
        self._stream.seek(file_offset)
        head = self._stream.read(9)
        body = self._stream.read(_U64(head, 1)[0])
        # MessageIndex: channel id (u16), entries (u32 byte length, then (log time, offset)).
        size = _U32(body, 2)[0]
        entries = np.frombuffer(body[6:6 + size], dtype='<u8').reshape(-1, 2)
        return entries[:, 1].astype(np.int64)

    def _chunk_records(self, index):
        self._stream.seek(index.chunk_start_offset)
        head = self._stream.read(9)
        if len(head) < 9 or head[0] != _OP_CHUNK:
            raise BagError(f'{self.path}: no chunk at offset {index.chunk_start_offset}')
        body = self._stream.read(_U64(head, 1)[0])
        # Chunk: start, end (u64), uncompressed size (u64), crc (u32), compression (string),
        # records (u64-prefixed bytes).
        try:
            name_length = _U32(body, 28)[0]
            compression = body[32:32 + name_length].decode()
            offset = 32 + name_length
            size = _U64(body, offset)[0]
            records = _decompressed(body[offset + 8:offset + 8 + size], compression,
                                    _U64(body, 16)[0])
        except (struct.error, UnicodeDecodeError, ValueError) as error:
            return self._damaged(index, f'unreadable ({error})')
        crc = _U32(body, 24)[0]  # 0: written without one (rosbag2's default, noChunkCRC)
        if crc and zlib.crc32(records) != crc:
            return self._damaged(index, 'fails its CRC')
        return records

    def _damaged(self, index, what):
        """Refuse a damaged chunk by its offset, or count it and return no records."""
        if not self.skip_damaged:
            raise BagError(f'{self.path}: the chunk at byte {index.chunk_start_offset} {what} '
                           '(corrupt data); analyse the rest with --skip-damaged')
        self.skipped['chunks'] += 1
        self.skipped['messages'] += sum(
            self._entry_count(offset) for offset in index.message_index_offsets.values())
        return b''

    def _entry_count(self, file_offset):
        """Return the number of messages one MessageIndex record lists."""
        self._stream.seek(file_offset)
        head = self._stream.read(9)
        body = self._stream.read(_U64(head, 1)[0])
        return _U32(body, 2)[0] // 16

    def close(self) -> None:
        """Close the file."""
        self._stream.close()
