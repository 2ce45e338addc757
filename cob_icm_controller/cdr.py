"""CDR of ROS 2 messages (plain XCDR1, what rmw sends and rosbag2 stores): read, write, patch.

Hand-written: no PyPI library serializes ROS messages from a type name alone (rclpy needs
the generated Python class, which tf2_msgs does not ship on PyPI), and none tells where a
field lies in rclpy's bytes so that they can be patched in place.

One alignment rule (:func:`padding`): a primitive of size s (and a string's or a
sequence's uint32 length) starts at a multiple of s counted from the end of the 4-byte
encapsulation header.  A message's layout (:func:`plan`) comes from its type description,
the one rosidl installs beside the .msg file (``share/<pkg>/msg/<Type>.json``) and hashes
for the RIHS01 type hash; the few types used here that PyPI does not install
(tf2_msgs/msg/TFMessage) are described in :data:`EMBEDDED_MSG`.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
import functools
import hashlib
from itertools import repeat
import json
import os
from pathlib import Path
import struct
import sys
from typing import Any, Iterable, Mapping, Sequence

from .errors import CobIcmError

__all__ = [
    'CdrError',
    'EMBEDDED_MSG',
    'HEADER_LE',
    'Layout',
    'clean',
    'decode',
    'encode',
    'package_share_directory',
    'padding',
    'plan',
    'read_joint_state',
    'read_stamp',
    'serialize',
    'type_description',
    'type_hash',
    'walk',
]

HEADER_LE = b'\x00\x01\x00\x00'     # encapsulation: plain CDR, little-endian
_HEADER_BE = b'\x00\x00\x00\x00'


class CdrError(CobIcmError, ValueError):
    """Bytes that are no CDR message of the expected type, or a type with no layout."""


def padding(offset: int, size: int) -> int:
    """Return the bytes to skip at ``offset`` (in the buffer) before a value of ``size``.

    Alignment counts from the end of the 4-byte encapsulation header, so the first payload
    byte (offset 4) is aligned for every size.
    """
    return -(offset - 4) % size


# ------------------------------------------------------------------ type descriptions
def _prefixes() -> list[Path]:
    """Return the install prefixes searched for package share directories."""
    env = os.environ.get('AMENT_PREFIX_PATH', '')
    prefixes = [Path(p) for p in env.split(os.pathsep) if p]
    if not prefixes:
        prefixes = [Path(sys.prefix)]
    return prefixes


def package_share_directory(package: str) -> Path | None:
    """Return the share directory of an installed ROS package, or None."""
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    except ImportError:  # pragma: no cover - ament_index_python ships with rclpy
        get_package_share_directory = None  # type: ignore[assignment]
        PackageNotFoundError = LookupError  # type: ignore[assignment,misc]
    if get_package_share_directory is not None:
        if os.environ.get('AMENT_PREFIX_PATH'):
            try:
                return Path(get_package_share_directory(package))
            except (PackageNotFoundError, ValueError, OSError):
                pass
        else:
            for prefix in _prefixes():
                marker = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages'
                if (marker / package).is_file() and (prefix / 'share' / package).is_dir():
                    return prefix / 'share' / package
    fallback = Path(sys.prefix) / 'share' / package
    if fallback.is_dir():
        return fallback
    return None


#: .msg texts of message types rosbag2 records here that PyPI does not install, verbatim;
#: their dependencies (geometry_msgs, std_msgs, builtin_interfaces) are installed
EMBEDDED_MSG: dict[str, str] = {
    'tf2_msgs/msg/TFMessage': 'geometry_msgs/TransformStamped[] transforms\n',
}

# type_description_interfaces/msg/FieldType ids
_NESTED = 1
_PRIMITIVES = {     # type id -> (struct format char, size)
    2: ('b', 1), 3: ('B', 1), 4: ('h', 2), 5: ('H', 2), 6: ('i', 4), 7: ('I', 4),
    8: ('q', 8), 9: ('Q', 8), 10: ('f', 4), 11: ('d', 8), 13: ('B', 1), 15: ('?', 1),
    16: ('B', 1),
}
_STRINGS = {17, 19, 21}             # string, fixed string, bounded string
_ARRAY, _BOUNDED, _UNBOUNDED = 48, 96, 144
_MSG_TYPE_IDS = {
    'int8': 2, 'uint8': 3, 'int16': 4, 'uint16': 5, 'int32': 6, 'uint32': 7, 'int64': 8,
    'uint64': 9, 'float32': 10, 'float64': 11, 'char': 13, 'bool': 15, 'byte': 16,
    'string': 17,
}


def _installed_description(type_name: str) -> dict[str, Any] | None:
    """Return the type description rosidl installed for a type (with its references)."""
    package, kind, name = type_name.split('/')
    share = package_share_directory(package)
    path = share / kind / f'{name}.json' if share is not None else None
    if path is None or not path.is_file():
        return None
    try:
        return json.loads(path.read_text(encoding='utf-8'))['type_description_msg']
    except (OSError, ValueError, KeyError) as err:
        raise CdrError(f'unreadable type description {path}: {err}') from None


def _msg_field(package: str, line: str) -> dict[str, Any] | None:
    """Return the type description field of one .msg line (None: blank, comment, constant)."""
    line = line.split('#', 1)[0].strip()
    if not line:
        return None
    field_type, rest = line.split(None, 1)
    name = rest.split(None, 1)[0]
    if '=' in name or rest[len(name):].lstrip().startswith('='):
        return None
    base, capacity, offset = field_type, 0, 0
    if base.endswith(']'):
        base, size = base[:-1].split('[', 1)
        if size.startswith('<='):
            capacity, offset = int(size[2:]), _BOUNDED
        elif size:
            capacity, offset = int(size), _ARRAY
        else:
            offset = _UNBOUNDED
    if base in _MSG_TYPE_IDS:
        type_id, nested = _MSG_TYPE_IDS[base], ''
    else:
        pkg, _, short = base.rpartition('/')
        type_id, nested = _NESTED, f'{pkg or package}/msg/{short}'
    return {'name': name, 'type': {'type_id': type_id + offset, 'capacity': capacity,
                                   'string_capacity': 0, 'nested_type_name': nested},
            'default_value': ''}


def _embedded_description(type_name: str) -> dict[str, Any]:
    """Return the type description of an embedded .msg, its references from installed ones."""
    package = type_name.split('/', 1)[0]
    fields = [f for f in (_msg_field(package, line)
                          for line in EMBEDDED_MSG[type_name].splitlines()) if f]
    referenced: dict[str, dict[str, Any]] = {}
    for nested in sorted({f['type']['nested_type_name'] for f in fields} - {''}):
        description = type_description(nested)
        referenced[nested] = description['type_description']
        for other in description['referenced_type_descriptions']:
            referenced[other['type_name']] = other
    return {'type_description': {'type_name': type_name, 'fields': fields},
            'referenced_type_descriptions': [referenced[k] for k in sorted(referenced)]}


@functools.lru_cache(maxsize=256)
def _description(type_name: str) -> dict[str, Any]:
    """Return (cached) a type description: installed or embedded."""
    if type_name in EMBEDDED_MSG:
        return _embedded_description(type_name)
    description = _installed_description(type_name)
    if description is None:
        raise CdrError(f'no type description for {type_name} (is its package installed?)')
    return description


def type_description(type_name: str) -> dict[str, Any]:
    """Return the rosidl type description of 'pkg/msg/Type' with its referenced types."""
    return copy.deepcopy(_description(type_name))


@functools.lru_cache(maxsize=256)
def type_hash(type_name: str) -> str:
    """Return the RIHS01 type hash of a message type, computed as rosidl computes it.

    SHA-256 of the JSON of the type description and its referenced types (default values
    left out), written with rosidl's separators and key order.
    """
    hashable = type_description(type_name)
    for description in [hashable['type_description'],
                        *hashable['referenced_type_descriptions']]:
        for item in description['fields']:
            item.pop('default_value', None)
    text = json.dumps(hashable, skipkeys=False, ensure_ascii=True, check_circular=True,
                      allow_nan=False, indent=None, separators=(', ', ': '), sort_keys=False)
    return 'RIHS01_' + hashlib.sha256(text.encode('utf-8')).hexdigest()


# ------------------------------------------------------------------------ layouts
@dataclass(frozen=True)
class Field:
    """One field of a message layout."""

    name: str
    kind: str                       # 'primitive', 'string' or 'struct'
    format: str = ''                # struct format char of a primitive
    size: int = 0                   # bytes of a primitive
    nested: tuple['Field', ...] = ()    # a struct's fields
    array: int = 0                  # fixed array length (0: a single value or a sequence)
    sequence: bool = False          # a uint32 count, then the values


def _fields(type_name: str, descriptions: Mapping[str, Any]) -> tuple[Field, ...]:
    """Return the layout of one described type."""
    out = []
    for item in descriptions[type_name]['fields']:
        type_id = item['type']['type_id']
        container, base = divmod(type_id, 48)
        array = item['type']['capacity'] if container == 1 else 0
        sequence = container in (2, 3)
        name = item['name']
        if base in _PRIMITIVES:
            fmt, size = _PRIMITIVES[base]
            out.append(Field(name, 'primitive', fmt, size, array=array, sequence=sequence))
        elif base in _STRINGS:
            out.append(Field(name, 'string', array=array, sequence=sequence))
        elif base == _NESTED:
            nested = _fields(item['type']['nested_type_name'], descriptions)
            out.append(Field(name, 'struct', nested=nested, array=array, sequence=sequence))
        else:
            raise CdrError(f'{type_name}.{name}: field type {type_id} is not supported')
    # an empty message is serialized with one uint8 placeholder
    return tuple(out) or (Field('structure_needs_at_least_one_member', 'primitive', 'B', 1),)


@functools.lru_cache(maxsize=256)
def plan(type_name: str) -> tuple[Field, ...]:
    """Return the layout (fields, nested) of a 'pkg/msg/Type' message."""
    description = _description(type_name)
    descriptions = {d['type_name']: d for d in description['referenced_type_descriptions']}
    descriptions[type_name] = description['type_description']
    return _fields(type_name, descriptions)


def _type_name(message_type: Any) -> str:
    """Return 'pkg/msg/Type' for a type name, a message class or a message."""
    if isinstance(message_type, str):
        return message_type
    cls = message_type if isinstance(message_type, type) else type(message_type)
    parts = (getattr(cls, '__module__', '') or '').split('.')
    if len(parts) < 2 or parts[1] != 'msg':
        raise CdrError(f'{cls.__name__} is not a ROS message type')
    return f'{parts[0]}/msg/{cls.__name__}'


# ------------------------------------------------------------------------ reading
@dataclass
class Layout:
    """Where a message's bytes end, where padding lies, and (optionally) where fields are."""

    end: int
    gaps: list[tuple[int, int]]                 # (offset, size) of each padding run
    offsets: dict[tuple[Any, ...], int] | None  # field path -> offset of its first value


class _Walker:
    """Walk (and optionally decode) CDR bytes along a layout."""

    def __init__(self, data: bytes, decode: bool, offsets: bool) -> None:
        """Check the encapsulation header; choose the byte order."""
        if len(data) < 4 or data[0] != 0 or data[1] not in (0, 1) or data[2:4] != b'\0\0':
            raise CdrError('no plain CDR encapsulation header')
        self.data = data
        self.order = '<' if data[1] == 1 else '>'
        self.u32 = struct.Struct(self.order + 'I').unpack_from
        self.pos = 4
        self.gaps: list[tuple[int, int]] = []
        self.decode = decode
        self.offsets: dict[tuple[Any, ...], int] | None = {} if offsets else None

    def align(self, size: int) -> None:
        """Skip the padding before a value of ``size`` bytes."""
        gap = padding(self.pos, size)
        if gap:
            self.gaps.append((self.pos, gap))
            self.pos += gap

    def need(self, size: int) -> None:
        """Raise CdrError unless ``size`` more bytes are there."""
        if self.pos + size > len(self.data):
            raise CdrError('data ends early')

    def count(self) -> int:
        """Read a sequence's or a string's uint32 length."""
        self.align(4)
        self.need(4)
        (value,) = self.u32(self.data, self.pos)
        self.pos += 4
        return value

    def fields(self, fields: Sequence[Field], path: tuple[Any, ...]) -> dict[str, Any] | None:
        """Walk a struct's fields; return their values when decoding."""
        values: dict[str, Any] | None = {} if self.decode else None
        for item in fields:
            value = self.field(item, path + (item.name,))
            if values is not None:
                values[item.name] = value
        return values

    def field(self, item: Field, path: tuple[Any, ...]) -> Any:
        """Walk one field (its count first, for a sequence)."""
        if item.sequence:
            n = self.count()
            if n > len(self.data):          # every element takes at least one byte
                raise CdrError(f'sequence {".".join(map(str, path))} claims {n} elements')
        else:
            n = item.array or 1
        if item.kind == 'primitive':
            if n:
                self.align(item.size)
            if self.offsets is not None:
                self.offsets[path] = self.pos
            self.need(item.size * n)
            value = None
            if self.decode:
                value = struct.unpack_from(f'{self.order}{n}{item.format}', self.data, self.pos)
                if item.format == '?':
                    value = tuple(bool(v) for v in value)
            self.pos += item.size * n
        elif item.kind == 'string':
            if self.offsets is not None:
                self.offsets[path] = self.pos + padding(self.pos, 4)
            value = [self.string() for _ in repeat(None, n)]
        else:
            if self.offsets is not None:
                self.offsets[path] = self.pos
            value = [self.fields(item.nested, path + (k,) if n > 1 or item.sequence else path)
                     for k in range(n)]
        if not self.decode:
            return None
        if item.sequence or item.array:
            return list(value)
        return value[0]

    def string(self) -> str:
        """Read one string (uint32 length with the NUL, the bytes, the NUL)."""
        length = self.count()
        self.need(length)
        if length == 0 or self.data[self.pos + length - 1] != 0:
            raise CdrError('string without its terminating NUL')
        text = self.data[self.pos:self.pos + length - 1]
        self.pos += length
        if not self.decode:
            return ''
        try:
            return text.decode('utf-8')
        except UnicodeDecodeError:
            raise CdrError('string is not UTF-8') from None


def walk(message_type: Any, data: bytes, *, offsets: bool = False) -> Layout:
    """Return the layout of CDR bytes of a message type (name, class or message).

    ``offsets=True`` also records where each field's first value lies, keyed by its path
    (``('header', 'stamp', 'sec')``, ``('points', 0, 'positions')``); a sequence's path
    gives its first element, after the count.
    """
    walker = _Walker(bytes(data), False, offsets)
    walker.fields(plan(_type_name(message_type)), ())
    return Layout(walker.pos, walker.gaps, walker.offsets)


def decode(message_type: Any, data: bytes) -> dict[str, Any]:
    """Return the field values of CDR bytes as nested dicts and lists."""
    walker = _Walker(bytes(data), True, False)
    values = walker.fields(plan(_type_name(message_type)), ())
    assert values is not None
    return values


def clean(message_type: Any, data: bytes) -> bytes:
    """Return CDR bytes without trailing slack and with their padding zeroed.

    rclpy's serialized buffer can be longer than the message and its padding bytes are not
    initialised; the result holds only the message, the same bytes each time.
    """
    layout = walk(message_type, data)
    if not layout.gaps:
        return bytes(data[:layout.end])
    out = bytearray(data[:layout.end])
    for offset, size in layout.gaps:
        out[offset:offset + size] = bytes(size)
    return bytes(out)


_serialize_message: Any = None


def serialize(message: Any) -> bytes:
    """Return an rclpy message's CDR bytes: rclpy's serializer, then :func:`clean`.

    A type without a layout here (e.g. one using wstring) keeps rclpy's bytes as they are.
    """
    global _serialize_message
    if _serialize_message is None:
        from rclpy.serialization import serialize_message
        _serialize_message = serialize_message
    data = bytes(_serialize_message(message))
    try:
        return clean(message, data)
    except CdrError:
        return data


# ------------------------------------------------------------------------ writing
class _Encoder:
    """Write values along a layout, little-endian, padding zeroed."""

    def __init__(self) -> None:
        """Start with the encapsulation header."""
        self.out = bytearray(HEADER_LE)

    def align(self, size: int) -> None:
        """Zero-pad to the alignment of a value of ``size`` bytes."""
        gap = padding(len(self.out), size)
        if gap:
            self.out += bytes(gap)

    def fields(self, fields: Sequence[Field], values: Any, path: tuple[Any, ...]) -> None:
        """Write a struct's fields from a mapping (or an object's attributes)."""
        if type(values) is dict or isinstance(values, Mapping):
            get = values.get
        else:
            def get(name: str, default: Any) -> Any:
                return getattr(values, name, default)
        for item in fields:
            value = get(item.name, _MISSING)
            if value is _MISSING:
                value = _default(item)
            self.field(item, value, path + (item.name,))

    def field(self, item: Field, value: Any, path: tuple[Any, ...]) -> None:
        """Write one field (``path`` names it in an error)."""
        if item.sequence or item.array:
            items = list(value)
            if item.array and len(items) != item.array:
                raise CdrError(f'{_path(path)} needs {item.array} values, not {len(items)}')
            if item.sequence:
                self.align(4)
                self.out += _U32_PACK(len(items))
        else:
            items = [value]
        if item.kind == 'primitive':
            if items:
                self.align(item.size)
            try:
                self.out += _packer(len(items), item.format)(*items)
            except struct.error as err:
                raise CdrError(f'{_path(path)}: {err}') from None
        elif item.kind == 'string':
            for text in items:
                raw = str(text).encode('utf-8')
                if b'\0' in raw:
                    raise CdrError(f'{_path(path)}: a string cannot hold NUL')
                self.align(4)
                self.out += _U32_PACK(len(raw) + 1) + raw + b'\0'
        else:
            for k, element in enumerate(items):
                self.fields(item.nested, element, path + (k,) if item.sequence else path)


_U32_PACK = struct.Struct('<I').pack


@functools.lru_cache(maxsize=256)
def _packer(count: int, fmt: str) -> Any:
    """Return the pack function of ``count`` little-endian values of struct format ``fmt``."""
    return struct.Struct(f'<{count}{fmt}').pack


def _path(path: tuple[Any, ...]) -> str:
    """Return a field path as text: ``transforms[2].header.frame_id``."""
    text = ''
    for part in path:
        text += f'[{part}]' if isinstance(part, int) else (f'.{part}' if text else part)
    return text


_MISSING = object()


def _default(item: Field) -> Any:
    """Return a field's zero value (ROS messages default to zeros and empty strings)."""
    if item.sequence:
        return []
    one = 0 if item.kind == 'primitive' else '' if item.kind == 'string' else {}
    if item.kind == 'primitive' and item.format in 'fd':
        one = 0.0
    return [one] * item.array if item.array else one


def encode(message_type: Any, values: Any) -> bytes:
    """Return the little-endian CDR bytes of a message from nested mappings (or objects).

    Missing fields take their zero value; numbers are packed with their exact type's
    range (a CdrError otherwise).
    """
    encoder = _Encoder()
    encoder.fields(plan(_type_name(message_type)), values, ())
    return bytes(encoder.out)


# ------------------------------------------------------------------ std_msgs/Header
_STAMP = struct.Struct('<iI')


def read_stamp(raw: bytes) -> int | None:
    """Return ``header.stamp`` (ns) of little-endian CDR bytes of a stamped message.

    A message that starts with a std_msgs/Header holds its stamp (int32 sec, uint32
    nanosec) right after the encapsulation header.  The header's options (bytes 2 and 3)
    are not looked at: a sender may note there the padding it appended.  None for another
    encapsulation or bytes too short to hold a stamp.
    """
    if len(raw) < 12 or raw[0] != 0 or raw[1] != 1:
        return None
    sec, nanosec = _STAMP.unpack_from(raw, 4)
    return sec * 1_000_000_000 + nanosec


# -------------------------------------------------------------- sensor_msgs/JointState
_U32 = struct.Struct('<I').unpack_from
_DOUBLES: dict[int, struct.Struct] = {}


def _doubles(raw: bytes, off: int) -> tuple[tuple[float, ...], int]:
    """Read a little-endian sequence<double> at off (its count first)."""
    off += padding(off, 4)
    (count,) = _U32(raw, off)
    off += 4
    if count:
        off += padding(off, 8)
    if off + 8 * count > len(raw):
        raise CdrError('data ends early')
    fmt = _DOUBLES.get(count)
    if fmt is None:
        fmt = struct.Struct(f'<{count}d')
        if len(_DOUBLES) < 64:
            _DOUBLES[count] = fmt
    return fmt.unpack_from(raw, off), off + 8 * count


def read_joint_state(raw: bytes, names_cache: dict[int, tuple[bytes, tuple[str, ...]]]
                     ) -> tuple[tuple[str, ...], tuple[float, ...], tuple[float, ...]]:
    """Return (names, positions, velocities) of a little-endian CDR sensor_msgs/JointState.

    The general :func:`decode` costs tens of us a message; this reads the three fields a
    controller needs at 100 Hz in a few.  ``names_cache`` keeps, per offset, the bytes of
    the last name list read there with the names they hold: a driver sends the same names
    every time, and bytes equal there (padding included) take those names undecoded.
    Raises CdrError for anything else (another byte order, bytes that are no JointState).
    """
    if len(raw) < 16 or raw[:4] != HEADER_LE:
        raise CdrError('not little-endian plain CDR')
    try:
        # header.stamp (int32 sec, uint32 nanosec) at 4, header.frame_id's length at 12
        (length,) = _U32(raw, 12)
        off = 16 + length
        off += padding(off, 4)
        known = names_cache.get(off)
        if known is not None and raw.startswith(known[0], off):
            names = known[1]
            off += len(known[0])
        else:
            start = off
            (count,) = _U32(raw, off)
            off += 4
            if count * 5 > len(raw):
                raise CdrError('name list longer than the message')
            read = []
            for _ in repeat(None, count):
                off += padding(off, 4)
                (length,) = _U32(raw, off)
                first, end = off + 4, off + 3 + length
                if not length or raw[end] != 0 or raw.find(0, first, end) != -1:
                    raise CdrError('a name without its terminating NUL, or with a NUL inside')
                read.append(raw[first:end].decode())
                off = end + 1
            names = tuple(read)
            if known is not None or len(names_cache) < 16:
                names_cache[start] = (raw[start:off], names)
        position, off = _doubles(raw, off)
        velocity, off = _doubles(raw, off)
        _, off = _doubles(raw, off)        # effort: read only to check the length
    except (struct.error, IndexError, UnicodeDecodeError):
        raise CdrError('not a JointState') from None
    return names, position, velocity


def field_offsets(message_type: Any, data: bytes,
                  paths: Iterable[tuple[Any, ...]]) -> tuple[int, ...]:
    """Return where the given fields' first values lie in CDR bytes (for patching in place)."""
    layout = walk(message_type, data, offsets=True)
    assert layout.offsets is not None
    try:
        return tuple(layout.offsets[tuple(p)] for p in paths)
    except KeyError as err:
        raise CdrError(f'{_type_name(message_type)} has no field {err.args[0]}') from None
