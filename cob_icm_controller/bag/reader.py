"""Read rosbag2 bags (storage 'mcap'): bag directories or bare .mcap files."""

from __future__ import annotations

import heapq
import io
import itertools
import os
import re
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Iterator

from mcap.data_stream import ReadDataStream
from mcap.records import Channel, Chunk, ChunkIndex, Header, Metadata, MetadataIndex, Schema
from mcap.records import Statistics

from .schema import BagError, message_class

__all__ = ['BagReader', 'TopicInfo', 'info']

_MAGIC = b'\x89MCAP0\r\n'
_OP_HEADER = 0x01
_OP_FOOTER = 0x02
_OP_SCHEMA = 0x03
_OP_CHANNEL = 0x04
_OP_MESSAGE = 0x05
_OP_CHUNK = 0x06
_OP_CHUNK_INDEX = 0x08
_OP_STATISTICS = 0x0B
_OP_METADATA = 0x0C
_OP_METADATA_INDEX = 0x0D
_OP_DATA_END = 0x0F
_FOOTER_RECORD = 9 + 20
_MESSAGE_PREFIX = struct.Struct('<HIQQ')  # channel id, sequence, log time, publish time
_MAX_CHUNK_BYTES = 1 << 30


class _Corrupt(Exception):
    """A record is cut short or malformed (internal)."""


class _StrictBytes(io.BytesIO):
    """BytesIO whose reads fail instead of coming back short."""

    def read(self, size: int | None = -1) -> bytes:
        """Read exactly size bytes or raise _Corrupt."""
        data = super().read(size)
        if size is not None and size >= 0 and len(data) != size:
            raise _Corrupt('record ends early')
        return data


def _parse(cls: Any, body: bytes) -> Any:
    """Parse one record body with the mcap library's record class."""
    try:
        return cls.read(ReadDataStream(_StrictBytes(body)))
    except _Corrupt:
        raise
    except Exception as err:
        raise _Corrupt(f'malformed {cls.__name__} record ({type(err).__name__})') from None


def _parse_message(body: bytes) -> tuple[int, int, int, bytes]:
    """Return (channel id, log time, publish time, data) of a Message record body."""
    if len(body) < _MESSAGE_PREFIX.size:
        raise _Corrupt('message record too short')
    channel_id, _, log_time, publish_time = _MESSAGE_PREFIX.unpack_from(body)
    return channel_id, log_time, publish_time, body[_MESSAGE_PREFIX.size:]


def _iter_buffer_records(data: bytes) -> Iterator[tuple[int, bytes]]:
    """Yield (opcode, body) of the records packed in a byte string."""
    pos, end = 0, len(data)
    while pos < end:
        if pos + 9 > end:
            raise _Corrupt('record header cut short')
        opcode = data[pos]
        (length,) = struct.unpack_from('<Q', data, pos + 1)
        if length > end - pos - 9:
            raise _Corrupt('record longer than its container')
        yield opcode, data[pos + 9:pos + 9 + length]
        pos += 9 + length


def _bounded(read: Any, limit: int) -> bytes:
    """Call read(n) until it returns nothing or limit bytes were collected."""
    parts: list[bytes] = []
    total = 0
    while total < limit:
        piece = read(limit - total)
        if not piece:
            break
        parts.append(piece)
        total += len(piece)
    return b''.join(parts)


def _decompress(chunk: Any) -> bytes:
    """Return a chunk's records, decompressed (never past the size it claims) and checked."""
    size = chunk.uncompressed_size
    if size > _MAX_CHUNK_BYTES:
        raise _Corrupt(f'chunk claims {size} bytes uncompressed')
    compression = chunk.compression
    try:
        if compression == '':
            data = chunk.data
        elif compression == 'zstd':
            import zstandard
            reader = zstandard.ZstdDecompressor().stream_reader(chunk.data)
            data = _bounded(reader.read, size + 1)
        elif compression == 'lz4':
            import lz4.frame
            data = lz4.frame.LZ4FrameDecompressor().decompress(chunk.data, max_length=size + 1)
        else:
            raise BagError(f"unsupported chunk compression '{compression}'")
    except (BagError, _Corrupt):
        raise
    except Exception as err:
        raise _Corrupt(f'{compression} chunk does not decompress ({type(err).__name__})') from None
    if len(data) != size:
        raise _Corrupt('chunk size does not match its header')
    if chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
        raise _Corrupt('chunk CRC mismatch')
    return bytes(data)


@dataclass
class _Channel:
    """A channel with its schema's name and encoding."""

    id: int
    topic: str
    message_encoding: str
    type_name: str
    schema_encoding: str
    metadata: dict[str, str]


@dataclass
class _ChunkRef:
    """Where a chunk is and which messages it holds."""

    offset: int
    start: int
    end: int
    channels: frozenset[int] | None  # None: not known, load to find out


@dataclass
class _McapFile:
    """What is known about one .mcap file."""

    path: Path
    size: int
    profile: str = ''
    library: str = ''
    schemas: dict[int, Any] = field(default_factory=dict)
    channels: dict[int, _Channel] = field(default_factory=dict)
    chunks: list[_ChunkRef] = field(default_factory=list)
    loose: list[tuple[int, int, int, bytes]] = field(default_factory=list)
    counts: dict[int, int] = field(default_factory=dict)
    start: int | None = None
    end: int | None = None
    compressions: set[str] = field(default_factory=set)
    rosbag2_metadata: dict[str, str] | None = None
    recovered: bool = False
    problem: str = ''

    def add_channel(self, channel: Any) -> None:
        """Register a Channel record (its schema must be known)."""
        if channel.id in self.channels:
            return
        if channel.schema_id == 0:
            type_name, encoding = '', ''
        else:
            schema = self.schemas.get(channel.schema_id)
            if schema is None:
                raise _Corrupt(f'channel {channel.topic} refers to a missing schema')
            type_name, encoding = schema.name, schema.encoding
        self.channels[channel.id] = _Channel(
            channel.id, channel.topic, channel.message_encoding, type_name, encoding,
            dict(channel.metadata))

    def note_time(self, log_time: int) -> None:
        """Widen the file's time range."""
        self.start = log_time if self.start is None else min(self.start, log_time)
        self.end = log_time if self.end is None else max(self.end, log_time)


def _read_at(handle: Any, offset: int, size: int) -> bytes:
    """Read exactly size bytes at offset or raise _Corrupt."""
    handle.seek(offset)
    data = bytes(handle.read(size))
    if len(data) != size:
        raise _Corrupt('file ends early')
    return data


def _record_at(handle: Any, offset: int, file_size: int) -> tuple[int, bytes]:
    """Return (opcode, body) of the record at offset."""
    if offset < 8 or offset + 9 > file_size:
        raise _Corrupt('record offset outside the file')
    head = _read_at(handle, offset, 9)
    opcode = head[0]
    (length,) = struct.unpack_from('<Q', head, 1)
    if length > file_size - offset - 9:
        raise _Corrupt('record runs past the end of the file')
    return opcode, _read_at(handle, offset + 9, length)


def _chunk_contents(
        mfile: _McapFile, body: bytes) -> tuple[str, list[tuple[int, int, int, bytes]]]:
    """Register a chunk's schemas and channels; return its compression and sorted messages."""
    chunk = _parse(Chunk, body)
    data = _decompress(chunk)
    messages: list[tuple[int, int, int, bytes]] = []
    for opcode, inner in _iter_buffer_records(data):
        if opcode == _OP_MESSAGE:
            channel_id, log_time, publish_time, payload = _parse_message(inner)
            messages.append((log_time, publish_time, channel_id, payload))
        elif opcode == _OP_SCHEMA:
            schema = _parse(Schema, inner)
            mfile.schemas.setdefault(schema.id, schema)
        elif opcode == _OP_CHANNEL:
            mfile.add_channel(_parse(Channel, inner))
    messages.sort(key=lambda m: m[0])
    return chunk.compression, messages


def _load_metadata_record(mfile: _McapFile, body: bytes) -> None:
    """Keep the last 'rosbag2' metadata record."""
    record = _parse(Metadata, body)
    if record.name == 'rosbag2':
        mfile.rosbag2_metadata = dict(record.metadata)


def _read_summary(mfile: _McapFile, handle: Any, data_start: int) -> bool:
    """Fill mfile from the summary section; return False when it is missing or unusable."""
    size = mfile.size
    if size < data_start + _FOOTER_RECORD + 8:
        return False
    tail = _read_at(handle, size - _FOOTER_RECORD - 8, _FOOTER_RECORD + 8)
    if tail[-8:] != _MAGIC or tail[0] != _OP_FOOTER:
        return False
    if struct.unpack_from('<Q', tail, 1)[0] != 20:
        return False
    summary_start, _, summary_crc = struct.unpack_from('<QQI', tail, 9)
    footer_start = size - _FOOTER_RECORD - 8
    if summary_start == 0 or not data_start <= summary_start <= footer_start:
        return False
    blob = _read_at(handle, summary_start, footer_start - summary_start)
    if summary_crc and zlib.crc32(tail[:25], zlib.crc32(blob)) != summary_crc:
        return False
    statistics = None
    chunk_indexes: list[Any] = []
    metadata_indexes: list[Any] = []
    channels: list[Any] = []
    try:
        for opcode, body in _iter_buffer_records(blob):
            if opcode == _OP_SCHEMA:
                schema = _parse(Schema, body)
                mfile.schemas.setdefault(schema.id, schema)
            elif opcode == _OP_CHANNEL:
                channels.append(_parse(Channel, body))
            elif opcode == _OP_STATISTICS:
                statistics = _parse(Statistics, body)
            elif opcode == _OP_CHUNK_INDEX:
                chunk_indexes.append(_parse(ChunkIndex, body))
            elif opcode == _OP_METADATA_INDEX:
                metadata_indexes.append(_parse(MetadataIndex, body))
        for channel in channels:
            mfile.add_channel(channel)
    except _Corrupt:
        return False
    if statistics is None:
        return False
    counts = {int(k): int(v) for k, v in statistics.channel_message_counts.items()}
    if any(cid not in mfile.channels for cid, n in counts.items() if n):
        return False
    if sum(counts.values()) != statistics.message_count:
        return False
    if statistics.message_count and not chunk_indexes:
        return False  # messages outside chunks: only a scan finds them
    for index in chunk_indexes:
        if (index.chunk_start_offset < data_start
                or index.chunk_start_offset + index.chunk_length > summary_start
                or index.message_start_time > index.message_end_time):
            return False
        known = frozenset(int(k) for k in index.message_index_offsets)
        mfile.chunks.append(_ChunkRef(
            index.chunk_start_offset, index.message_start_time, index.message_end_time,
            known or None))
        mfile.compressions.add(index.compression or 'none')
    mfile.counts = counts
    if statistics.message_count:
        mfile.start = statistics.message_start_time
        mfile.end = max(statistics.message_end_time, statistics.message_start_time)
    for index in metadata_indexes:
        if index.name != 'rosbag2':
            continue
        try:
            opcode, body = _record_at(handle, index.offset, size)
            if opcode == _OP_METADATA:
                _load_metadata_record(mfile, body)
        except _Corrupt:
            pass
    return True


def _scan(mfile: _McapFile, handle: Any, data_start: int) -> None:
    """Fill mfile by reading records in order, up to where the file stops being intact.

    A chunk whose contents are damaged (CRC, compression) but whose record framing is
    intact is skipped; any other damage ends the scan.
    """
    mfile.recovered = True
    size = mfile.size
    notes: list[str] = []
    pos = data_start
    while True:
        if pos + 9 > size:
            notes.append(f'file cut short at byte {pos}' if pos != size
                         else 'file has no summary (not closed)')
            break
        head = _read_at(handle, pos, 9)
        opcode = head[0]
        (length,) = struct.unpack_from('<Q', head, 1)
        if length > size - pos - 9:
            notes.append(f'record at byte {pos} cut short')
            break
        if opcode in (_OP_DATA_END, _OP_FOOTER):
            notes.append('summary section unreadable')
            break
        try:
            if opcode == _OP_CHUNK:
                try:
                    compression, messages = _chunk_contents(
                        mfile, _read_at(handle, pos + 9, length))
                except (_Corrupt, BagError) as err:
                    notes.append(f'skipped damaged chunk at byte {pos} ({err})')
                    messages = []
                kept = [m for m in messages if m[2] in mfile.channels]
                if kept:
                    for _, _, channel_id, _ in kept:
                        mfile.counts[channel_id] = mfile.counts.get(channel_id, 0) + 1
                    mfile.note_time(kept[0][0])
                    mfile.note_time(kept[-1][0])
                    mfile.chunks.append(_ChunkRef(
                        pos, kept[0][0], kept[-1][0], frozenset(m[2] for m in kept)))
                    mfile.compressions.add(compression or 'none')
            elif opcode == _OP_SCHEMA:
                schema = _parse(Schema, _read_at(handle, pos + 9, length))
                mfile.schemas.setdefault(schema.id, schema)
            elif opcode == _OP_CHANNEL:
                mfile.add_channel(_parse(Channel, _read_at(handle, pos + 9, length)))
            elif opcode == _OP_MESSAGE:
                channel_id, log_time, publish_time, payload = _parse_message(
                    _read_at(handle, pos + 9, length))
                if channel_id in mfile.channels:
                    mfile.loose.append((log_time, publish_time, channel_id, payload))
                    mfile.counts[channel_id] = mfile.counts.get(channel_id, 0) + 1
                    mfile.note_time(log_time)
            elif opcode == _OP_METADATA:
                _load_metadata_record(mfile, _read_at(handle, pos + 9, length))
        except _Corrupt as err:
            notes.append(f'damaged record at byte {pos}: {err}')
            break
        pos += 9 + length
    mfile.problem = '; '.join(notes)


def _open_mcap(path: Path) -> _McapFile:
    """Read what a .mcap file holds, from its summary or, failing that, by scanning it."""
    try:
        size = path.stat().st_size
        handle = open(path, 'rb')
    except OSError as err:
        raise BagError(f"cannot read '{path}': {err.strerror or err}") from None
    mfile = _McapFile(path, size)
    with handle:
        if size == 0:
            raise BagError(f"'{path}' is empty")
        magic = handle.read(8)
        if magic != _MAGIC:
            if len(magic) < 8 and _MAGIC.startswith(magic):
                raise BagError(f"'{path}' is cut short: it ends inside the MCAP magic")
            raise BagError(f"'{path}' is not an MCAP file")
        try:
            opcode, body = _record_at(handle, 8, size)
            if opcode != _OP_HEADER:
                raise _Corrupt('no header record')
            header = _parse(Header, body)
        except _Corrupt as err:
            raise BagError(f"'{path}' is not a readable MCAP file: {err}") from None
        if header.profile != 'ros2':
            raise BagError(
                f"'{path}' is an MCAP file with profile '{header.profile}', "
                "not a ROS 2 bag (profile 'ros2')")
        mfile.profile, mfile.library = header.profile, header.library
        data_start = 8 + 9 + len(body)
        try:
            usable = _read_summary(mfile, handle, data_start)
        except _Corrupt:
            usable = False
        if not usable:
            fresh = _McapFile(path, size, header.profile, header.library)
            _scan(fresh, handle, data_start)
            mfile = fresh
    return mfile


def _natural_key(path: Path) -> tuple[str, int, str]:
    """Sort 'name_2.mcap' before 'name_10.mcap'."""
    match = re.search(r'_(\d+)$', path.stem)
    if match:
        return path.stem[:match.start()], int(match.group(1)), path.name
    return path.stem, -1, path.name


def _read_metadata_yaml(path: Path) -> dict[str, Any] | None:
    """Return rosbag2_bagfile_information from metadata.yaml, or None when unreadable."""
    try:
        import yaml
        document = yaml.safe_load(path.read_text(encoding='utf-8', errors='replace'))
    except Exception:
        return None
    if not isinstance(document, dict):
        return None
    info_node = document.get('rosbag2_bagfile_information')
    return info_node if isinstance(info_node, dict) else None


@dataclass(frozen=True)
class TopicInfo:
    """One topic of a bag."""

    name: str
    type: str
    count: int
    serialization_format: str
    offered_qos_profiles: str
    type_hash: str


class BagReader:
    """Read a rosbag2 bag directory (metadata.yaml v8/v9 or none) or a bare .mcap file.

    Complete files are read through their summary and indexes.  A file without a
    usable summary (a recording that was killed, a file cut short) is read record by
    record up to the first damaged one; `recovered` is then True.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        """Open the bag and read its index (or recover it from the records)."""
        try:
            self._open(Path(os.fspath(path)))
        except BagError:
            raise
        except Exception as err:  # never a traceback for a bad input
            raise BagError(f"cannot read bag '{path}': {type(err).__name__}: {err}") from None

    def _open(self, path: Path) -> None:
        """Resolve the files of the bag and read each."""
        self._path = path
        self._metadata: dict[str, Any] | None = None
        if not path.exists():
            raise BagError(f"no such bag: '{path}'")
        if path.is_file() and path.name == 'metadata.yaml':
            path = path.parent
            self._path = path
        if path.is_dir():
            files = self._bag_files(path)
        elif path.is_file():
            files = [path]
        else:
            raise BagError(f"'{path}' is neither a bag directory nor a file")
        self._files = [_open_mcap(f) for f in files]

    def _bag_files(self, directory: Path) -> list[Path]:
        """Return the .mcap files of a bag directory."""
        meta_path = directory / 'metadata.yaml'
        listed: list[Path] = []
        if meta_path.is_file():
            self._metadata = _read_metadata_yaml(meta_path)
        if self._metadata is not None:
            storage = self._metadata.get('storage_identifier')
            if isinstance(storage, str) and storage and storage != 'mcap':
                raise BagError(
                    f"bag '{directory}' uses storage '{storage}'; only 'mcap' bags are supported")
            mode = self._metadata.get('compression_mode')
            if isinstance(mode, str) and mode.lower() == 'file':
                raise BagError(
                    f"bag '{directory}' is file-compressed "
                    f"({self._metadata.get('compression_format')}); decompress it first")
            relative = self._metadata.get('relative_file_paths')
            if isinstance(relative, list):
                for entry in relative:
                    if not isinstance(entry, str):
                        continue
                    for candidate in (directory / entry, directory / Path(entry).name):
                        if candidate.is_file():
                            listed.append(candidate)
                            break
        if listed:
            return listed
        found = sorted((p for p in directory.glob('*.mcap') if p.is_file()), key=_natural_key)
        if found:
            return found
        if any(directory.glob('*.db3')):
            raise BagError(f"bag '{directory}' is an sqlite3 bag; only 'mcap' bags are supported")
        if meta_path.is_file():
            raise BagError(f"bag '{directory}' has metadata.yaml but none of its .mcap files")
        raise BagError(f"'{directory}' is not a rosbag2 bag: no metadata.yaml and no .mcap file")

    # -- summary ---------------------------------------------------------------------------

    @property
    def path(self) -> Path:
        """Return the bag path as opened."""
        return self._path

    @property
    def files(self) -> list[Path]:
        """Return the .mcap files read."""
        return [f.path for f in self._files]

    @property
    def recovered(self) -> bool:
        """Return True when a file had no usable summary and was read record by record."""
        return any(f.recovered for f in self._files)

    @property
    def problems(self) -> list[str]:
        """Return a line per file that was recovered, saying why."""
        return [f'{f.path.name}: {f.problem}' for f in self._files if f.recovered]

    @property
    def metadata(self) -> dict[str, Any] | None:
        """Return metadata.yaml's rosbag2_bagfile_information, if the bag has one."""
        return self._metadata

    @property
    def metadata_version(self) -> int | None:
        """Return the rosbag2 metadata version from metadata.yaml, if any."""
        version = (self._metadata or {}).get('version')
        return version if isinstance(version, int) else None

    @property
    def ros_distro(self) -> str:
        """Return the ROS distribution the bag says it was recorded with ('' if unknown)."""
        distro = (self._metadata or {}).get('ros_distro')
        if isinstance(distro, str) and distro:
            return distro
        for mfile in self._files:
            record = mfile.rosbag2_metadata or {}
            if record.get('ROS_DISTRO'):
                return str(record['ROS_DISTRO'])
            text = record.get('serialized_metadata')
            if text:
                try:
                    import yaml
                    node = yaml.safe_load(text)
                    if isinstance(node, dict) and isinstance(node.get('ros_distro'), str):
                        if node['ros_distro']:
                            return str(node['ros_distro'])
                except Exception:
                    pass
        return ''

    @property
    def compression(self) -> str:
        """Return the chunk compression in use: 'none', 'zstd', 'lz4' or a comma list."""
        found = set().union(*(f.compressions for f in self._files))
        return ', '.join(sorted(found)) if found else 'none'

    @property
    def size(self) -> int:
        """Return the total size in bytes of the bag's .mcap files."""
        return sum(f.size for f in self._files)

    @property
    def message_count(self) -> int:
        """Return the number of readable messages."""
        return sum(sum(f.counts.values()) for f in self._files)

    @property
    def start_ns(self) -> int:
        """Return the earliest log time in ns (0 for a bag without messages)."""
        starts = [f.start for f in self._files if f.start is not None]
        return min(starts) if starts else 0

    @property
    def end_ns(self) -> int:
        """Return the latest log time in ns (0 for a bag without messages)."""
        ends = [f.end for f in self._files if f.end is not None]
        return max(ends) if ends else 0

    @property
    def duration_ns(self) -> int:
        """Return end_ns - start_ns."""
        return self.end_ns - self.start_ns

    def topic_info(self) -> list[TopicInfo]:
        """Return one TopicInfo per (topic, type), sorted by topic name."""
        merged: dict[tuple[str, str], list[Any]] = {}
        for mfile in self._files:
            for channel in mfile.channels.values():
                key = (channel.topic, channel.type_name)
                entry = merged.setdefault(key, [
                    0, channel.message_encoding,
                    channel.metadata.get('offered_qos_profiles', ''),
                    channel.metadata.get('topic_type_hash', '')])
                entry[0] += mfile.counts.get(channel.id, 0)
        return [TopicInfo(name, type_name, e[0], e[1], e[2], e[3])
                for (name, type_name), e in sorted(merged.items())]

    def topics(self) -> list[tuple[str, str, int]]:
        """Return (name, type, message count) per topic, sorted by name."""
        return [(t.name, t.type, t.count) for t in self.topic_info()]

    # -- messages --------------------------------------------------------------------------

    def _iter(self, topics: Iterable[str] | str | None
              ) -> Iterator[tuple[_Channel, int, int, bytes]]:
        """Yield (channel, log time, publish time, data) in log-time order."""
        if isinstance(topics, str):
            topics = [topics]
        wanted_topics = None if topics is None else set(topics)
        wanted: list[set[int]] = [
            {c.id for c in f.channels.values()
             if wanted_topics is None or c.topic in wanted_topics}
            for f in self._files]
        sources: list[tuple[int, int, int, Any]] = []
        for index, mfile in enumerate(self._files):
            for ref in mfile.chunks:
                if ref.channels is None or ref.channels & wanted[index]:
                    sources.append((ref.start, index, ref.offset, ref))
            if mfile.loose:
                loose = sorted(mfile.loose, key=lambda m: m[0])
                sources.append((loose[0][0], index, -1, loose))
        sources.sort(key=lambda s: (s[0], s[1], s[2]))
        handles: dict[int, Any] = {}
        heap: list[tuple[int, int, int, int, int, bytes]] = []
        counter = itertools.count()
        position = 0
        try:
            while position < len(sources) or heap:
                while position < len(sources) and (not heap or sources[position][0] <= heap[0][0]):
                    _, index, _, source = sources[position]
                    position += 1
                    if isinstance(source, list):
                        messages = source
                    else:
                        messages = self._load_chunk(index, source, handles)
                    for log_time, publish_time, channel_id, payload in messages:
                        if channel_id in wanted[index]:
                            heapq.heappush(heap, (log_time, next(counter), index, channel_id,
                                                  publish_time, payload))
                if heap:
                    log_time, _, index, channel_id, publish_time, payload = heapq.heappop(heap)
                    yield (self._files[index].channels[channel_id], log_time, publish_time,
                           payload)
        finally:
            for handle in handles.values():
                handle.close()

    def _load_chunk(self, index: int, ref: _ChunkRef,
                    handles: dict[int, Any]) -> list[tuple[int, int, int, bytes]]:
        """Return the messages of one chunk, sorted by log time."""
        mfile = self._files[index]
        try:
            if index not in handles:
                handles[index] = open(mfile.path, 'rb')
            opcode, body = _record_at(handles[index], ref.offset, mfile.size)
            if opcode != _OP_CHUNK:
                raise _Corrupt('index does not point at a chunk')
            _, messages = _chunk_contents(mfile, body)
            return [m for m in messages if m[2] in mfile.channels]
        except _Corrupt as err:
            raise BagError(
                f"damaged chunk at byte {ref.offset} of '{mfile.path}': {err}") from None
        except OSError as err:
            raise BagError(f"cannot read '{mfile.path}': {err.strerror or err}") from None

    def _records(self, topics):
        """Yield (channel, log_time, publish_time, payload), errors as one-line BagErrors."""
        iterator = self._iter(topics)
        while True:
            try:
                record = next(iterator)
            except StopIteration:
                return
            except BagError:
                raise
            except Exception as err:
                raise BagError(f"cannot read bag '{self._path}': {type(err).__name__}: {err}"
                               ) from None
            yield record

    def messages(self, topics: Iterable[str] | str | None = None
                 ) -> Iterator[tuple[str, str, int, int, bytes]]:
        """Yield (topic, type, log_time_ns, publish_time_ns, cdr bytes) in log-time order."""
        for channel, log_time, publish_time, payload in self._records(topics):
            yield channel.topic, channel.type_name, log_time, publish_time, payload

    def decoded(self, topics: Iterable[str] | str | None = None
                ) -> Iterator[tuple[str, str, int, int, Any]]:
        """Yield (topic, type, log_time_ns, publish_time_ns, message object) in log-time order."""
        from rclpy.serialization import deserialize_message
        classes: dict[str, Any] = {}
        for channel, log_time, publish_time, payload in self._records(topics):
            if channel.message_encoding != 'cdr':
                raise BagError(
                    f"topic '{channel.topic}' is encoded as '{channel.message_encoding}', not cdr")
            cls = classes.get(channel.type_name)
            if cls is None:
                if not channel.type_name:
                    raise BagError(f"topic '{channel.topic}' has no message type")
                cls = message_class(channel.type_name)
                classes[channel.type_name] = cls
            try:
                message = deserialize_message(payload, cls)
            except Exception as err:
                raise BagError(
                    f"cannot decode {channel.type_name} on '{channel.topic}' at {log_time} ns: "
                    f'{type(err).__name__}') from None
            yield channel.topic, channel.type_name, log_time, publish_time, message

    def close(self) -> None:
        """Release the reader (files are opened only while iterating)."""

    def __enter__(self) -> 'BagReader':
        """Return the reader."""
        return self

    def __exit__(self, *exc_info: object) -> None:
        """Close the reader."""
        self.close()


def info(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Return a bag's topics, types, counts, time range, compression and size."""
    reader = BagReader(path)
    return {
        'path': str(reader.path),
        'files': [str(p) for p in reader.files],
        'storage_identifier': 'mcap',
        'metadata_version': reader.metadata_version,
        'ros_distro': reader.ros_distro,
        'size': reader.size,
        'compression': reader.compression,
        'message_count': reader.message_count,
        'start_ns': reader.start_ns,
        'end_ns': reader.end_ns,
        'duration_ns': reader.duration_ns,
        'recovered': reader.recovered,
        'problems': reader.problems,
        'topics': [
            {'name': t.name, 'type': t.type, 'count': t.count,
             'serialization_format': t.serialization_format, 'type_hash': t.type_hash}
            for t in reader.topic_info()
        ],
    }
