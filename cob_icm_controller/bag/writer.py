"""Write rosbag2 (Jazzy, storage 'mcap') bag directories."""

from __future__ import annotations

from dataclasses import dataclass
import os
from pathlib import Path
import shutil
import threading
import time
from typing import IO, Any, Sequence

from mcap.writer import CompressionType, Writer as _McapWriter
import yaml

from ..cdr import serialize
from .schema import BagError, canonical_type_name, definition_and_encoding, type_hash, type_name_of

__all__ = [
    'BagWriter',
    'DEFAULT_CHUNK_SIZE',
    'DEFAULT_FLUSH_INTERVAL_S',
    'METADATA_VERSION',
    'default_qos_dict',
    'dump_yaml',
    'qos_to_dict',
    'qos_list_string',
    'serialize',
]

METADATA_VERSION = 9
DEFAULT_CHUNK_SIZE = 256 * 1024
DEFAULT_FLUSH_INTERVAL_S = 1.0
_TIME_MAX = 2**63 - 1  # std::chrono::nanoseconds::max(), rosbag2's "no message yet" start
_COMPRESSIONS = {
    'none': CompressionType.NONE,
    'zstd': CompressionType.ZSTD,
    'lz4': CompressionType.LZ4,
}


def _library_string() -> str:
    """Return the MCAP header's library string naming this package."""
    try:
        from .. import __version__ as version
    except ImportError:  # pragma: no cover - package always has a version
        version = '0'
    return f'cob_icm_controller {version}'


# ----------------------------------------------------------------------------------------
# YAML in the layout yaml-cpp gives rosbag2's metadata (block style, sequences indented)


class _RosbagDumper(yaml.SafeDumper):
    """PyYAML's safe dumper set to yaml-cpp's block layout: sequences indented, None as ~."""

    def increase_indent(self, flow: bool = False, indentless: bool = False) -> None:
        """Indent a sequence under its key, as yaml-cpp does (PyYAML would not)."""
        super().increase_indent(flow, False)


_RosbagDumper.add_representer(
    type(None), lambda dumper, _: dumper.represent_scalar('tag:yaml.org,2002:null', '~'))


def dump_yaml(node: Any, indent: int = 0) -> str:
    """Return block YAML for a dict or list, without a trailing newline (like YAML::Dump)."""
    text = yaml.dump(node, Dumper=_RosbagDumper, default_flow_style=False, sort_keys=False,
                     allow_unicode=True, width=2**31 - 1)
    if text.endswith('\n...\n'):          # a lone scalar ends with a document end marker
        text = text[:-4]
    text = text.rstrip('\n')
    if indent:
        text = '\n'.join(' ' * indent + line if line else line for line in text.split('\n'))
    return text


def _rmw_time(ns: int) -> dict[str, int]:
    """Return an rmw_time_t mapping {sec, nsec} for a duration in nanoseconds."""
    ns = max(0, int(ns))
    return {'sec': ns // 1_000_000_000, 'nsec': ns % 1_000_000_000}


def _policy(value: Any) -> str:
    """Return rmw's string for a QoS policy enum member (e.g. 'keep_last')."""
    name = getattr(value, 'name', None)
    return str(name if name is not None else value).lower()


def qos_to_dict(profile: Any) -> dict[str, Any]:
    """Return rosbag2's version-9 mapping of one rclpy QoSProfile."""
    try:
        return {
            'history': _policy(profile.history),
            'depth': int(profile.depth),
            'reliability': _policy(profile.reliability),
            'durability': _policy(profile.durability),
            'deadline': _rmw_time(profile.deadline.nanoseconds),
            'lifespan': _rmw_time(profile.lifespan.nanoseconds),
            'liveliness': _policy(profile.liveliness),
            'liveliness_lease_duration': _rmw_time(profile.liveliness_lease_duration.nanoseconds),
            'avoid_ros_namespace_conventions': bool(profile.avoid_ros_namespace_conventions),
        }
    except AttributeError as err:
        raise BagError(f'not a QoS profile: {type(profile).__name__} ({err})') from None


def default_qos_dict(depth: int = 10) -> dict[str, Any]:
    """Return the mapping of the package default QoS: keep last 10, reliable, volatile."""
    return {
        'history': 'keep_last',
        'depth': int(depth),
        'reliability': 'reliable',
        'durability': 'volatile',
        'deadline': _rmw_time(0),
        'lifespan': _rmw_time(0),
        'liveliness': 'system_default',
        'liveliness_lease_duration': _rmw_time(0),
        'avoid_ros_namespace_conventions': False,
    }


def qos_list_string(profiles: Sequence[dict[str, Any]]) -> str:
    """Return the 'offered_qos_profiles' channel-metadata string rosbag2 Jazzy writes."""
    return dump_yaml(list(profiles))


def _qos_dicts(qos_profile: Any) -> list[dict[str, Any]]:
    """Return QoS mappings for None, one QoSProfile, a mapping or a sequence of them."""
    if qos_profile is None:
        return [default_qos_dict()]
    if isinstance(qos_profile, dict):
        return [dict(qos_profile)]
    if isinstance(qos_profile, (list, tuple)):
        return [p if isinstance(p, dict) else qos_to_dict(p) for p in qos_profile]
    return [qos_to_dict(qos_profile)]


# ----------------------------------------------------------------------------------------


@dataclass(slots=True, eq=False)
class _Topic:
    """Book-keeping for one recorded topic."""

    name: str
    type_name: str
    qos: list[dict[str, Any]]
    type_hash: str
    channel_id: int
    count: int = 0


class BagWriter:
    """Write a rosbag2 bag directory, as `ros2 bag record -s mcap` on Jazzy writes it.

    The directory holds `<name>_0.mcap` and, once closed, `metadata.yaml`.  Chunks are
    flushed to the operating system as soon as they are complete, and a chunk is
    closed at least every `flush_interval_s` seconds of wall time while messages
    arrive, so a killed recording keeps everything up to its last flushed chunk.
    """

    def __init__(self, path_dir: str | os.PathLike[str], *, compression: str = 'none',
                 chunk_size: int = DEFAULT_CHUNK_SIZE,
                 flush_interval_s: float | None = DEFAULT_FLUSH_INTERVAL_S,
                 custom_data: dict[str, str] | None = None) -> None:
        """Create the bag directory and start its MCAP file."""
        mode = str(compression).lower()
        if mode not in _COMPRESSIONS:
            raise BagError(
                f"unknown compression '{compression}' (expected one of none, zstd, lz4)")
        if isinstance(chunk_size, bool) or not isinstance(chunk_size, int) or chunk_size <= 0:
            raise BagError(f'chunk_size must be a positive integer, not {chunk_size!r}')
        if flush_interval_s is not None and not flush_interval_s >= 0:
            raise BagError(f'flush_interval_s must be >= 0 or None, not {flush_interval_s!r}')
        self._path = Path(os.fspath(path_dir))
        if not self._path.name or self._path.name in ('.', '..'):
            raise BagError(f"output path '{path_dir}' does not name a new directory")
        if self._path.exists() or self._path.is_symlink():
            raise BagError(f"output path '{self._path}' already exists; choose a new name")
        self._compression = mode
        self._flush_interval_s = flush_interval_s
        self._custom_data = {str(k): str(v) for k, v in (custom_data or {}).items()}
        self._ros_distro = os.environ.get('ROS_DISTRO') or 'jazzy'
        self._file_name = f'{self._path.name}_0.mcap'
        self._lock = threading.RLock()
        self._topics: dict[str, _Topic] = {}
        self._schemas: dict[str, int] = {}
        self._count = 0
        self._durable_count = 0
        self._start_ns = _TIME_MAX
        self._end_ns = 0
        self._closed = False
        try:
            self._path.mkdir(parents=True)
        except OSError as err:
            raise BagError(
                f"cannot create bag directory '{self._path}': {err.strerror or err}") from None
        try:
            self._stream: IO[bytes] = open(self._path / self._file_name, 'xb')
        except OSError as err:
            shutil.rmtree(self._path, ignore_errors=True)
            raise BagError(
                f"cannot create '{self._path / self._file_name}': {err.strerror or err}"
            ) from None
        try:
            self._mcap = _McapWriter(
                self._stream, chunk_size=chunk_size, compression=_COMPRESSIONS[mode],
                enable_crcs=True)
            self._mcap.start(profile='ros2', library=_library_string())
            # rosbag2 stores its metadata once when the bag is opened and again on close.
            self._mcap.add_metadata('rosbag2', {'serialized_metadata': self._serialized()})
            self._stream.flush()
        except Exception as err:
            self._stream.close()
            shutil.rmtree(self._path, ignore_errors=True)
            raise BagError(f"cannot write '{self._path / self._file_name}': {err}") from None
        self._last_flush = time.monotonic()

    # -- properties ------------------------------------------------------------------------

    @property
    def path(self) -> Path:
        """Return the bag directory."""
        return self._path

    @property
    def mcap_path(self) -> Path:
        """Return the path of the bag's MCAP file."""
        return self._path / self._file_name

    @property
    def closed(self) -> bool:
        """Return True once the bag has been closed."""
        return self._closed

    @property
    def message_count(self) -> int:
        """Return the number of messages written so far."""
        return self._count

    @property
    def durable_message_count(self) -> int:
        """Return how many messages are already in chunks handed to the operating system."""
        return self._durable_count

    def topic_names(self) -> list[str]:
        """Return the names of the topics added so far."""
        return list(self._topics)

    # -- writing ---------------------------------------------------------------------------

    def add_topic(self, name: str, type_name: str, qos_profile: Any = None) -> None:
        """Add a topic (a no-op when it exists with the same type)."""
        with self._lock:
            self._check_open()
            if not isinstance(name, str) or not name:
                raise BagError(f'topic name must be a non-empty string, not {name!r}')
            canonical = canonical_type_name(type_name)
            existing = self._topics.get(name)
            if existing is not None:
                if existing.type_name != canonical:
                    raise BagError(
                        f"topic '{name}' already recorded as {existing.type_name}, "
                        f'not {canonical}')
                return
            qos = _qos_dicts(qos_profile)
            hash_string = type_hash(canonical)
            try:
                schema_id = self._schemas.get(canonical)
                if schema_id is None:
                    text, encoding = definition_and_encoding(canonical)
                    schema_id = self._mcap.register_schema(
                        name=canonical, encoding=encoding, data=text.encode('utf-8'))
                    self._schemas[canonical] = schema_id
                channel_id = self._mcap.register_channel(
                    topic=name, message_encoding='cdr', schema_id=schema_id,
                    metadata={
                        'offered_qos_profiles': qos_list_string(qos),
                        'topic_type_hash': hash_string,
                    })
            except BagError:
                raise
            except Exception as err:
                raise BagError(f"cannot add topic '{name}': {err}") from None
            self._topics[name] = _Topic(name, canonical, qos, hash_string, channel_id)

    def write(self, topic: str, message_or_bytes: Any, log_time_ns: int,
              publish_time_ns: int | None = None) -> None:
        """Write one message (a ROS message object or its CDR bytes) to an added topic."""
        log_time = self._time(log_time_ns, 'log_time_ns')
        publish_time = log_time if publish_time_ns is None else self._time(
            publish_time_ns, 'publish_time_ns')
        with self._lock:
            self._check_open()
            info = self._topics.get(topic)
            if info is None:
                raise BagError(f"topic '{topic}' was not added to the bag")
            data = self._serialize(info, message_or_bytes)
            before = self._stream.tell()
            try:
                self._mcap.add_message(
                    channel_id=info.channel_id, log_time=log_time, data=data,
                    publish_time=publish_time, sequence=0)
            except Exception as err:
                raise BagError(f"cannot write to '{self.mcap_path}': {err}") from None
            info.count += 1
            self._count += 1
            self._start_ns = min(self._start_ns, log_time)
            self._end_ns = max(self._end_ns, log_time)
            now = time.monotonic()
            try:
                if self._stream.tell() != before:
                    # a chunk was completed: hand it to the OS right away
                    self._stream.flush()
                    self._mark_durable(now)
                elif (self._flush_interval_s is not None
                      and now - self._last_flush >= self._flush_interval_s):
                    self._mcap.flush()
                    self._mark_durable(now)
            except OSError as err:
                raise BagError(f"cannot write to '{self.mcap_path}': {err}") from None

    def flush(self) -> None:
        """Close the chunk in progress and hand everything written to the OS."""
        with self._lock:
            self._check_open()
            try:
                self._mcap.flush()
            except Exception as err:
                raise BagError(f"cannot write to '{self.mcap_path}': {err}") from None
            self._mark_durable(time.monotonic())

    def close(self) -> None:
        """Finish the MCAP file (summary, indexes, statistics) and write metadata.yaml."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            try:
                self._mcap.flush()
                self._mcap.add_metadata('rosbag2', {'serialized_metadata': self._serialized()})
                self._mcap.finish()
                self._stream.flush()
                os.fsync(self._stream.fileno())
            except Exception as err:
                raise BagError(f"cannot finish '{self.mcap_path}': {err}") from None
            finally:
                try:
                    self._stream.close()
                except OSError:
                    pass
            self._durable_count = self._count
            text = 'rosbag2_bagfile_information:\n' + dump_yaml(self._metadata(), 2)
            target = self._path / 'metadata.yaml'
            temporary = self._path / '.metadata.yaml.tmp'
            try:
                with open(temporary, 'w', encoding='utf-8') as out:
                    out.write(text)
                    out.flush()
                    os.fsync(out.fileno())
                os.replace(temporary, target)
            except OSError as err:
                raise BagError(f"cannot write '{target}': {err.strerror or err}") from None

    def __enter__(self) -> 'BagWriter':
        """Return the writer."""
        return self

    def __exit__(self, *exc_info: object) -> None:
        """Close the bag, also when the block raised (Ctrl-C included)."""
        self.close()

    # -- helpers ---------------------------------------------------------------------------

    def _check_open(self) -> None:
        """Raise BagError once the bag is closed."""
        if self._closed:
            raise BagError(f"bag '{self._path}' is closed")

    def _mark_durable(self, now: float) -> None:
        """Record that everything written so far reached the OS."""
        self._durable_count = self._count
        self._last_flush = now

    @staticmethod
    def _time(value: Any, what: str) -> int:
        """Return a validated nanosecond timestamp."""
        try:
            ns = int(value)
        except (TypeError, ValueError):
            raise BagError(f'{what} must be an integer number of nanoseconds') from None
        if isinstance(value, float) and value != ns:
            raise BagError(f'{what} must be an integer number of nanoseconds')
        if not 0 <= ns < 2**63:
            raise BagError(f'{what} out of range: {ns}')
        return ns

    @staticmethod
    def _serialize(info: _Topic, message: Any) -> bytes:
        """Return CDR bytes for a message object or pass bytes through."""
        if isinstance(message, (bytes, bytearray, memoryview)):
            return bytes(message)
        actual = type_name_of(message)
        if actual != info.type_name:
            raise BagError(
                f"a {actual} message cannot be written to topic '{info.name}' of type "
                f'{info.type_name}')
        try:
            return serialize(message)
        except Exception as err:
            raise BagError(f"cannot serialize {actual} for '{info.name}': {err}") from None

    def _metadata(self) -> dict[str, Any]:
        """Return the rosbag2 (version 9) BagMetadata mapping for the bag so far."""
        start = self._start_ns if self._count else _TIME_MAX
        duration = self._end_ns - self._start_ns if self._count else 0
        return {
            'version': METADATA_VERSION,
            'storage_identifier': 'mcap',
            'duration': {'nanoseconds': duration},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': self._count,
            'topics_with_message_count': [
                {
                    'topic_metadata': {
                        'name': t.name,
                        'type': t.type_name,
                        'serialization_format': 'cdr',
                        'offered_qos_profiles': t.qos,
                        'type_description_hash': t.type_hash,
                    },
                    'message_count': t.count,
                }
                for t in self._topics.values()
            ],
            'compression_format': '',
            'compression_mode': '',
            'relative_file_paths': [self._file_name],
            'files': [{
                'path': self._file_name,
                'starting_time': {'nanoseconds_since_epoch': start},
                'duration': {'nanoseconds': duration},
                'message_count': self._count,
            }],
            'custom_data': self._custom_data or None,
            'ros_distro': self._ros_distro,
        }

    def _serialized(self) -> str:
        """Return the metadata as rosbag2 stores it in the MCAP 'rosbag2' record."""
        return dump_yaml(self._metadata())
