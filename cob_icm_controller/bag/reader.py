"""Read rosbag2 bags (storage 'mcap'): bag directories or bare .mcap files.

A complete file is read with the ``mcap`` library (its summary, indexes and
``iter_messages`` in log-time order, chunk CRCs validated).  A file without a usable
summary (a recording that was killed, a file cut short) is read by :func:`_scan`, record
by record up to the first damaged one: the ``mcap`` readers need the footer and summary of
a finished file to seek, and stop at the first damaged record of an unfinished one.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import heapq
import io
import logging
import os
from pathlib import Path
import re
import struct
from typing import Any, Iterable, Iterator
import zlib

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import SeekingReader
from mcap.records import Channel, Chunk, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk, get_chunk_data_stream

from .schema import BagError, message_class

__all__ = ['BagReader', 'TopicInfo', 'info']

_log = logging.getLogger(__name__)

_MAGIC = b'\x89MCAP0\r\n'
_FOOTER_RECORD = 1 + 8 + 20     # opcode, length, summary_start, summary_offset_start, crc
_RECORD_HEAD = struct.Struct('<BQ')
_MAX_CHUNK_BYTES = 1 << 30      # a chunk claiming more is damaged (rosbag2 writes < 1 MiB)


class _Corrupt(Exception):
    """A record is cut short or malformed (internal)."""


def _parse(cls: Any, body: bytes) -> Any:
    """Parse one record body with the mcap library's record class."""
    try:
        if cls is Message:
            return Message.read(ReadDataStream(io.BytesIO(body)), len(body))
        record = cls.read(ReadDataStream(io.BytesIO(body)))
    except Exception as err:
        raise _Corrupt(f'malformed {cls.__name__} record ({type(err).__name__})') from None
    return record


def _chunk_records(chunk: Chunk) -> list[Any]:
    """Return a chunk's records, decompressed and CRC-checked by the mcap library."""
    if chunk.uncompressed_size > _MAX_CHUNK_BYTES:
        raise _Corrupt(f'chunk claims {chunk.uncompressed_size} bytes uncompressed')
    try:
        records = breakup_chunk(chunk, validate_crc=True)
    except Exception as err:
        reason = ' '.join(str(err).split()) or type(err).__name__
        raise _Corrupt(f'{chunk.compression or "uncompressed"} chunk unreadable ({reason})'
                       ) from None
    return records


@dataclass
class _Channel:
    """A channel with its schema's name, encoding and text."""

    id: int
    topic: str
    message_encoding: str
    type_name: str
    schema_encoding: str
    schema_text: bytes
    metadata: dict[str, str]


@dataclass
class _McapFile:
    """What is known about one .mcap file."""

    path: Path
    size: int
    profile: str = ''
    library: str = ''
    schemas: dict[int, Any] = field(default_factory=dict)
    channels: dict[int, _Channel] = field(default_factory=dict)
    counts: dict[int, int] = field(default_factory=dict)
    start: int | None = None
    end: int | None = None
    compressions: set[str] = field(default_factory=set)
    rosbag2_metadata: dict[str, str] | None = None
    recovered: bool = False
    problem: str = ''
    # recovered files only: (first log time, offset) of each intact chunk, loose messages
    chunks: list[tuple[int, int]] = field(default_factory=list)
    loose: list[tuple[int, int, int, bytes]] = field(default_factory=list)
    # complete files only: offsets of the chunks the summary indexes
    indexed_chunks: list[int] = field(default_factory=list)

    def add_schema(self, schema: Any) -> None:
        """Register a Schema record (the first of an id counts)."""
        self.schemas.setdefault(schema.id, schema)

    def add_channel(self, channel: Any) -> None:
        """Register a Channel record (its schema must be known)."""
        if channel.id in self.channels:
            return
        if channel.schema_id == 0:
            type_name, encoding, text = '', '', b''
        else:
            schema = self.schemas.get(channel.schema_id)
            if schema is None:
                raise _Corrupt(f'channel {channel.topic} refers to a missing schema')
            type_name, encoding, text = schema.name, schema.encoding, bytes(schema.data)
        self.channels[channel.id] = _Channel(
            channel.id, channel.topic, channel.message_encoding, type_name, encoding, text,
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
    if offset < 8 or offset + _RECORD_HEAD.size > file_size:
        raise _Corrupt('record offset outside the file')
    opcode, length = _RECORD_HEAD.unpack(_read_at(handle, offset, _RECORD_HEAD.size))
    if length > file_size - offset - _RECORD_HEAD.size:
        raise _Corrupt('record runs past the end of the file')
    return opcode, _read_at(handle, offset + _RECORD_HEAD.size, length)


def _keep_rosbag2_metadata(mfile: _McapFile, record: Any) -> None:
    """Keep the last 'rosbag2' metadata record."""
    if record.name == 'rosbag2':
        mfile.rosbag2_metadata = dict(record.metadata)


def _footer_summary_start(handle: Any, size: int, data_start: int) -> int | None:
    """Return where the summary starts if the footer is intact and the summary CRC holds.

    The mcap library reads the summary without checking its CRC; a damaged summary would
    send its seeks astray, so the file is then scanned instead.
    """
    footer_at = size - _FOOTER_RECORD - len(_MAGIC)
    if footer_at < data_start:
        return None
    tail = _read_at(handle, footer_at, _FOOTER_RECORD + len(_MAGIC))
    if tail[-8:] != _MAGIC or tail[0] != Opcode.FOOTER:
        return None
    if struct.unpack_from('<Q', tail, 1)[0] != 20:
        return None
    summary_start, _, summary_crc = struct.unpack_from('<QQI', tail, 9)
    if summary_start == 0 or not data_start <= summary_start <= footer_at:
        return None
    if summary_crc:
        blob = _read_at(handle, summary_start, footer_at - summary_start)
        if zlib.crc32(tail[:25], zlib.crc32(blob)) != summary_crc:
            return None
    return summary_start


def _read_summary(mfile: _McapFile, reader: SeekingReader, handle: Any,
                  data_start: int) -> bool:
    """Fill mfile from the summary section; return False when it is missing or unusable."""
    summary_start = _footer_summary_start(handle, mfile.size, data_start)
    if summary_start is None:
        return False
    try:
        summary = reader.get_summary()
    except Exception:
        return False
    if summary is None or summary.statistics is None:
        return False
    statistics = summary.statistics
    try:
        for schema in summary.schemas.values():
            mfile.add_schema(schema)
        for channel in summary.channels.values():
            mfile.add_channel(channel)
    except _Corrupt:
        return False
    counts = {int(k): int(v) for k, v in statistics.channel_message_counts.items()}
    if any(cid not in mfile.channels for cid, n in counts.items() if n):
        return False
    if sum(counts.values()) != statistics.message_count:
        return False
    if statistics.message_count and not summary.chunk_indexes:
        return False  # messages outside chunks: only a scan finds them
    for index in summary.chunk_indexes:
        if (index.chunk_start_offset < data_start
                or index.chunk_start_offset + index.chunk_length > summary_start
                or index.message_start_time > index.message_end_time
                or index.uncompressed_size > _MAX_CHUNK_BYTES
                or any(int(k) not in mfile.channels for k in index.message_index_offsets)):
            return False
        mfile.compressions.add(index.compression or 'none')
    mfile.indexed_chunks = sorted(index.chunk_start_offset for index in summary.chunk_indexes)
    mfile.counts = counts
    if statistics.message_count:
        mfile.start = statistics.message_start_time
        mfile.end = max(statistics.message_end_time, statistics.message_start_time)
    try:
        for record in reader.iter_metadata():
            _keep_rosbag2_metadata(mfile, record)
    except Exception:
        pass  # the metadata record only adds the distribution's name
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
        if pos + _RECORD_HEAD.size > size:
            notes.append(f'file cut short at byte {pos}' if pos != size
                         else 'file has no summary (not closed)')
            break
        opcode, length = _RECORD_HEAD.unpack(_read_at(handle, pos, _RECORD_HEAD.size))
        if length > size - pos - _RECORD_HEAD.size:
            notes.append(f'record at byte {pos} cut short')
            break
        if opcode in (Opcode.DATA_END, Opcode.FOOTER):
            notes.append('summary section unreadable')
            break
        try:
            if opcode in (Opcode.CHUNK, Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE,
                          Opcode.METADATA):
                body = _read_at(handle, pos + _RECORD_HEAD.size, length)
            if opcode == Opcode.CHUNK:
                try:
                    compression, messages = _chunk_contents(mfile, body)
                except _Corrupt as err:
                    notes.append(f'skipped damaged chunk at byte {pos} ({err})')
                    messages = []
                if messages:
                    for _, _, channel_id, _ in messages:
                        mfile.counts[channel_id] = mfile.counts.get(channel_id, 0) + 1
                    mfile.note_time(messages[0][0])
                    mfile.note_time(messages[-1][0])
                    mfile.chunks.append((messages[0][0], pos))
                    mfile.compressions.add(compression or 'none')
            elif opcode == Opcode.SCHEMA:
                mfile.add_schema(_parse(Schema, body))
            elif opcode == Opcode.CHANNEL:
                mfile.add_channel(_parse(Channel, body))
            elif opcode == Opcode.MESSAGE:
                message = _parse(Message, body)
                if message.channel_id in mfile.channels:
                    mfile.loose.append((message.log_time, message.publish_time,
                                        message.channel_id, bytes(message.data)))
                    mfile.counts[message.channel_id] = mfile.counts.get(
                        message.channel_id, 0) + 1
                    mfile.note_time(message.log_time)
            elif opcode == Opcode.METADATA:
                _keep_rosbag2_metadata(mfile, _parse(Metadata, body))
        except _Corrupt as err:
            notes.append(f'damaged record at byte {pos}: {err}')
            break
        pos += _RECORD_HEAD.size + length
    mfile.loose.sort(key=lambda m: m[0])
    mfile.chunks.sort()
    mfile.problem = '; '.join(notes)


def _chunk_contents(
        mfile: _McapFile, body: bytes) -> tuple[str, list[tuple[int, int, int, bytes]]]:
    """Register a chunk's schemas and channels; return its compression and sorted messages."""
    chunk = _parse(Chunk, body)
    messages: list[tuple[int, int, int, bytes]] = []
    for record in _chunk_records(chunk):
        if isinstance(record, Message):
            messages.append((record.log_time, record.publish_time, record.channel_id,
                             bytes(record.data)))
        elif isinstance(record, Schema):
            mfile.add_schema(record)
        elif isinstance(record, Channel):
            mfile.add_channel(record)
    messages = [m for m in messages if m[2] in mfile.channels]
    messages.sort(key=lambda m: m[0])
    return chunk.compression, messages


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
            if opcode != Opcode.HEADER:
                raise _Corrupt('no header record')
            handle.seek(0)
            reader = SeekingReader(handle, validate_crcs=True, record_size_limit=size)
            header = reader.get_header()
        except (_Corrupt, McapError, ValueError, struct.error) as err:
            raise BagError(f"'{path}' is not a readable MCAP file: {err}") from None
        if header.profile != 'ros2':
            raise BagError(
                f"'{path}' is an MCAP file with profile '{header.profile}', "
                "not a ROS 2 bag (profile 'ros2')")
        mfile.profile, mfile.library = header.profile, header.library
        data_start = 8 + _RECORD_HEAD.size + len(body)
        try:
            usable = _read_summary(mfile, reader, handle, data_start)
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


def _read_metadata_yaml(path: Path) -> tuple[dict[str, Any] | None, str]:
    """Return (rosbag2_bagfile_information, '') or (None, why it cannot be used)."""
    import yaml
    try:
        document = yaml.safe_load(path.read_bytes().decode('utf-8'))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as err:
        reason = ' '.join(str(err).split()[:12]) if isinstance(err, yaml.YAMLError) \
            else type(err).__name__
        return None, f'{path} is unreadable ({reason}); read the .mcap files without it'
    node = document.get('rosbag2_bagfile_information') if isinstance(document, dict) else None
    if not isinstance(node, dict):
        return None, (f'{path} has no rosbag2_bagfile_information mapping; read the .mcap '
                      'files without it')
    return node, ''


_MSG_FIELD = re.compile(r'^\s*([A-Za-z0-9_/]+(?:\[[^\]]*\])?(?:<=\d+)?)\s+([A-Za-z0-9_]+)')


def _schema_fields(text: str) -> list[str]:
    """Return the field names a ros2msg schema text defines for its own type (constants out)."""
    own = text.split('\n' + '=' * 80 + '\n', 1)[0]
    names = []
    for line in own.splitlines():
        line = line.split('#', 1)[0]
        match = _MSG_FIELD.match(line)
        if match is None:
            continue
        rest = line[match.end():].lstrip()
        if rest.startswith('='):
            continue            # a constant
        names.append(match.group(2))
    return names


def schema_mismatch(type_name: str, encoding: str, text: bytes) -> str:
    """Return why a schema's text does not define the installed type it names ('' if it does).

    Only types whose Python class is installed are checked: the bytes are decoded with that
    class, so a text describing other fields means the messages cannot be trusted.
    """
    try:
        cls = message_class(type_name)
    except BagError:
        return ''
    expected = list(cls.get_fields_and_field_types())
    source = bytes(text).decode('utf-8', errors='replace')
    if encoding == 'ros2msg':
        found = _schema_fields(source)
        if found == expected:
            return ''
        shown = ', '.join(found[:6]) + (', ...' if len(found) > 6 else '')
        return (f"its schema text defines the fields ({shown or 'none'}), not those of "
                f"{type_name} ({', '.join(expected)})")
    if encoding == 'ros2idl':
        short = type_name.rsplit('/', 1)[-1]
        if re.search(rf'\bstruct\s+{re.escape(short)}\s*\{{', source):
            return ''
        return f'its IDL schema text defines no struct {short}'
    return f"its schema encoding '{encoding}' is not a ROS 2 one"


@dataclass(frozen=True)
class TopicInfo:
    """One topic of a bag."""

    name: str
    type: str
    count: int
    serialization_format: str
    offered_qos_profiles: str
    type_hash: str


# log time, file index, order within the file, channel id, publish time, data
_Row = tuple[int, int, int, int, int, bytes]


class BagReader:
    """Read a rosbag2 bag directory (metadata.yaml v8/v9 or none) or a bare .mcap file.

    Complete files are read through their summary and indexes.  A file without a
    usable summary (a recording that was killed, a file cut short) is read record by
    record up to the first damaged one; `recovered` is then True.  What could still be
    read in full but needs saying (an unreadable metadata.yaml, a schema text that does
    not define its type, a recovered file) is in `warnings` and `problems` and logged once
    (logger ``cob_icm_controller.bag.reader``, shown on stderr without a logging setup).
    """

    def __init__(self, path: str | os.PathLike[str], *, log_problems: bool = True,
                 log_warnings: bool = True) -> None:
        """Open the bag and read its index (or recover it from the records).

        ``log_problems`` and ``log_warnings`` say whether `problems` and `warnings` are
        logged (off for a second reader of the same bag, or a caller that shows them).
        """
        try:
            self._open(Path(os.fspath(path)))
        except BagError:
            raise
        except Exception as err:  # never a traceback for a bad input
            raise BagError(f"cannot read bag '{path}': {type(err).__name__}: {err}") from None
        self._mismatch: dict[tuple[int, int], str] = {}
        self._warnings = list(self._yaml_problems)
        for index, mfile in enumerate(self._files):
            for channel in mfile.channels.values():
                why = self._schema_problem(index, channel)
                if why:
                    self._warnings.append(
                        f"topic '{channel.topic}' ({channel.type_name}): {why}; its messages "
                        'cannot be decoded as that type')
        said = (self._warnings if log_warnings else []) + (self.problems if log_problems else [])
        for line in said:
            _log.warning('warning: %s', line)

    def _open(self, path: Path) -> None:
        """Resolve the files of the bag and read each."""
        self._path = path
        self._metadata: dict[str, Any] | None = None
        self._yaml_problems: list[str] = []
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
            self._metadata, problem = _read_metadata_yaml(meta_path)
            if problem:
                self._yaml_problems.append(problem)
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

    def _schema_problem(self, index: int, channel: _Channel) -> str:
        """Return (and cache) why a channel's schema text contradicts its type ('' if not)."""
        key = (index, channel.id)
        if key not in self._mismatch:
            self._mismatch[key] = (
                schema_mismatch(channel.type_name, channel.schema_encoding,
                                channel.schema_text) if channel.type_name else '')
        return self._mismatch[key]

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
    def warnings(self) -> list[str]:
        """Return a line per thing that was read in full but needs saying."""
        return list(self._warnings)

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

    def _check_schemas(self, wanted: list[set[int]]) -> None:
        """Raise BagError when a wanted topic's schema text does not define its type."""
        for index, ids in enumerate(wanted):
            for channel_id in sorted(ids):
                channel = self._files[index].channels[channel_id]
                why = self._schema_problem(index, channel)
                if why:
                    raise BagError(
                        f"topic '{channel.topic}' in '{self._files[index].path}' is recorded as "
                        f'{channel.type_name}, but {why}: its messages cannot be trusted')

    def _file_rows(self, index: int, ids: set[int],
                   topics: list[str] | None) -> Iterator[_Row]:
        """Yield one file's wanted messages in log-time order."""
        mfile = self._files[index]
        if not ids:
            return
        if mfile.recovered:
            yield from self._recovered_rows(index, ids)
            return
        try:
            handle = open(mfile.path, 'rb')
        except OSError as err:
            raise BagError(f"cannot read '{mfile.path}': {err.strerror or err}") from None
        with handle:
            reader = SeekingReader(handle, validate_crcs=True, record_size_limit=mfile.size)
            iterator = reader.iter_messages(topics=topics, log_time_order=True)
            order = 0
            while True:
                try:
                    _, channel, message = next(iterator)
                except StopIteration:
                    return
                except MemoryError:
                    raise BagError(f"damaged chunk in '{mfile.path}': a chunk claims more "
                                   'memory than there is') from None
                except Exception as err:
                    reason = ' '.join(str(err).split()) or type(err).__name__
                    raise BagError(f"damaged chunk in '{mfile.path}': {reason}") from None
                if channel.id in ids:
                    order += 1
                    yield (message.log_time, index, order, channel.id, message.publish_time,
                           bytes(message.data))

    def _recovered_rows(self, index: int, ids: set[int]) -> Iterator[_Row]:
        """Yield a recovered file's messages in log-time order, loading chunks as needed."""
        mfile = self._files[index]
        sources: list[tuple[int, int, Any]] = [(start, offset, None)
                                               for start, offset in mfile.chunks]
        if mfile.loose:
            sources.append((mfile.loose[0][0], -1, mfile.loose))
        sources.sort(key=lambda s: (s[0], s[1]))
        heap: list[tuple[int, int, int, int, bytes]] = []
        order = 0
        position = 0
        with open(mfile.path, 'rb') as handle:
            while position < len(sources) or heap:
                while position < len(sources) and (
                        not heap or sources[position][0] <= heap[0][0]):
                    _, offset, loose = sources[position]
                    position += 1
                    if loose is None:
                        try:
                            opcode, body = _record_at(handle, offset, mfile.size)
                            if opcode != Opcode.CHUNK:
                                raise _Corrupt('no chunk where the scan found one')
                            _, loose = _chunk_contents(mfile, body)
                        except (_Corrupt, OSError) as err:
                            raise BagError(f"damaged chunk at byte {offset} of '{mfile.path}': "
                                           f'{err}') from None
                    for log_time, publish_time, channel_id, payload in loose:
                        if channel_id in ids:
                            order += 1
                            heapq.heappush(heap, (log_time, order, channel_id, publish_time,
                                                  payload))
                if heap:
                    log_time, order_of, channel_id, publish_time, payload = heapq.heappop(heap)
                    yield log_time, index, order_of, channel_id, publish_time, payload

    def _records(self, topics: Iterable[str] | str | None, check_schemas: bool = True
                 ) -> Iterator[tuple[_Channel, int, int, bytes]]:
        """Yield (channel, log time, publish time, data) of every file, in log-time order."""
        if isinstance(topics, str):
            topics = [topics]
        names = None if topics is None else sorted(set(topics))
        wanted = [{c.id for c in f.channels.values() if names is None or c.topic in names}
                  for f in self._files]
        if check_schemas:
            self._check_schemas(wanted)
        streams = [self._file_rows(i, ids, names) for i, ids in enumerate(wanted)]
        merged = heapq.merge(*streams, key=lambda row: (row[0], row[1], row[2]))
        try:
            for log_time, index, _, channel_id, publish_time, payload in merged:
                yield self._files[index].channels[channel_id], log_time, publish_time, payload
        except BagError:
            raise
        except Exception as err:
            raise BagError(f"cannot read bag '{self._path}': {type(err).__name__}: {err}"
                           ) from None

    def verify(self) -> None:
        """Read every chunk of the complete files and check its CRC.

        Raises BagError at the first damaged chunk: a chunk whose bytes fail their CRC
        cannot be trusted.  (A recovered file's chunks were checked by its scan.)
        """
        for mfile in self._files:
            if mfile.recovered or not mfile.indexed_chunks:
                continue
            offset = mfile.indexed_chunks[0]
            try:
                with open(mfile.path, 'rb') as handle:
                    for offset in mfile.indexed_chunks:
                        opcode, body = _record_at(handle, offset, mfile.size)
                        if opcode != Opcode.CHUNK:
                            raise _Corrupt('the summary points at no chunk')
                        chunk = _parse(Chunk, body)
                        if chunk.uncompressed_size > _MAX_CHUNK_BYTES:
                            raise _Corrupt(f'chunk claims {chunk.uncompressed_size} bytes')
                        get_chunk_data_stream(chunk, validate_crc=True)
            except _Corrupt as err:
                raise BagError(f"damaged chunk at byte {offset} of '{mfile.path}': {err}"
                               ) from None
            except Exception as err:
                reason = ' '.join(str(err).split()) or type(err).__name__
                raise BagError(f"damaged chunk at byte {offset} of '{mfile.path}': {reason}"
                               ) from None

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
    """Return a bag's topics, types, counts, time range, compression and size.

    Every chunk is read, so that one failing its CRC is found (a BagError).
    """
    reader = BagReader(path, log_problems=False)
    reader.verify()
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
        'warnings': reader.warnings,
        'topics': [
            {'name': t.name, 'type': t.type, 'count': t.count,
             'serialization_format': t.serialization_format, 'type_hash': t.type_hash}
            for t in reader.topic_info()
        ],
    }
