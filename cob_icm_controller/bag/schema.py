"""Message type lookup: names, Python classes, rosbag2-style schema text and type hashes."""

from __future__ import annotations

import functools
import importlib
import json
from pathlib import Path
import re
from typing import Any

from ..cdr import EMBEDDED_MSG, package_share_directory, type_hash as _computed_type_hash
from ..errors import BagError

__all__ = [
    'BagError',
    'canonical_type_name',
    'definition_and_encoding',
    'message_class',
    'message_definition',
    'package_share_directory',
    'type_hash',
    'type_name_of',
]


# 'pkg/Type', 'pkg/msg/Type' (and 'pkg/srv/Type' for service event types).
_TYPE_NAME = re.compile(r'^([A-Za-z][A-Za-z0-9_]*)/(?:(msg|srv)/)?([A-Za-z][A-Za-z0-9_]*)$')

# Types rosbag2 treats as primitives when it scans a .msg text for dependencies.
_MSG_PRIMITIVES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string',
})

# A field type at the start of a line (after optional blanks), an optional array
# suffix, then whitespace.  rosbag2 finds dependencies with this rule over the raw
# text (comments included), so the same rule is used here to get the same order.
_MSG_FIELD_TYPE = re.compile(r'(?:\A|\n)\s*([A-Za-z0-9_/]+)(?:\[[^\]]*\])?\s+', re.ASCII)

# '#include "pkg/msg/Type.idl"' or '#include <pkg/msg/Type.idl>' in .idl files.
_IDL_INCLUDE = re.compile(r'(?:\A|\n)#include\s+(?:"|<)([A-Za-z0-9_/]+)\.idl(?:"|>)', re.ASCII)

_DELIMITER = '=' * 80 + '\n'
_MAX_DEPTH = 50


def _split_type_name(type_name: str) -> tuple[str, str, str]:
    """Return (package, interface kind, type) for a ROS interface type name."""
    if not isinstance(type_name, str):
        raise BagError(f'message type must be a string, not {type(type_name).__name__}')
    match = _TYPE_NAME.match(type_name.strip())
    if match is None:
        raise BagError(
            f"unknown message type '{type_name}' (expected 'pkg/msg/Type' or 'pkg/Type')")
    return match.group(1), match.group(2) or 'msg', match.group(3)


def canonical_type_name(type_name: str) -> str:
    """Return the 'pkg/msg/Type' form of 'pkg/Type' or 'pkg/msg/Type'."""
    package, kind, name = _split_type_name(type_name)
    return f'{package}/{kind}/{name}'


def _interface_file(package: str, kind: str, name: str, extension: str) -> Path | None:
    """Return the path of an interface definition file, or None when it is missing."""
    share = package_share_directory(package)
    if share is None:
        return None
    path = share / kind / f'{name}{extension}'
    return path if path.is_file() else None


class _NotFound(Exception):
    """A definition file is missing (internal)."""


def _read_definition(dep_name: str, extension: str) -> tuple[str, str]:
    """Return (text, package) of a .msg or .idl file named as rosbag2 names it."""
    match = _TYPE_NAME.match(dep_name)
    if match is None:
        raise BagError(f"message type name '{dep_name}' not understood")
    package, kind, name = match.group(1), match.group(2) or 'msg', match.group(3)
    path = _interface_file(package, 'srv' if kind == 'srv' else 'msg', name, extension)
    if path is None:
        embedded = EMBEDDED_MSG.get(f'{package}/{kind}/{name}')
        if embedded is not None and extension == '.msg':
            return embedded, package
        raise _NotFound(dep_name)
    # Read bytes and decode without newline translation: the text is kept verbatim.
    return path.read_bytes().decode('utf-8', errors='replace'), package


def _msg_dependencies(text: str, package: str) -> list[str]:
    """Return the sorted dependency names of a .msg text, as rosbag2 finds them."""
    found: set[str] = set()
    for match in _MSG_FIELD_TYPE.finditer(text):
        field_type = match.group(1)
        if field_type in _MSG_PRIMITIVES:
            continue
        found.add(field_type if '/' in field_type else f'{package}/{field_type}')
    return sorted(found)


def _idl_dependencies(text: str) -> list[str]:
    """Return the sorted dependency names of an .idl text."""
    return sorted(set(_IDL_INCLUDE.findall(text)))


def _full_text(root: str, fmt: str) -> str:
    """Concatenate a definition with all its dependencies, depth first, each once."""
    extension = '.msg' if fmt == 'MSG' else '.idl'
    seen: set[str] = set()
    texts: dict[str, tuple[str, list[str]]] = {}

    def load(name: str) -> tuple[str, list[str]]:
        if name not in texts:
            text, package = _read_definition(name, extension)
            deps = _msg_dependencies(text, package) if fmt == 'MSG' else _idl_dependencies(text)
            texts[name] = (text, deps)
        return texts[name]

    def expand(name: str, depth: int) -> str:
        if depth <= 0:
            raise BagError(f'message definition of {root} nests too deeply')
        text, deps = load(name)
        parts = [text]
        for dep in deps:
            if dep in seen:
                continue
            seen.add(dep)
            parts.append('\n' + _DELIMITER + f'{fmt}: {dep}\n' + expand(dep, depth - 1))
        return ''.join(parts)

    if fmt == 'MSG':
        return expand(root, _MAX_DEPTH)
    return _DELIMITER + f'IDL: {root}\n' + expand(root, _MAX_DEPTH)


@functools.lru_cache(maxsize=256)
def definition_and_encoding(type_name: str) -> tuple[str, str]:
    """Return (schema text, schema encoding) for a message type, as rosbag2 Jazzy builds them."""
    package, kind, name = _split_type_name(type_name)
    if kind != 'msg':
        raise BagError(f"'{type_name}' is not a message type")
    root = f'{package}/{kind}/{name}'
    try:
        return _full_text(root, 'MSG'), 'ros2msg'
    except _NotFound:
        pass
    try:
        return _full_text(root, 'IDL'), 'ros2idl'
    except _NotFound as err:
        raise BagError(
            f"no definition found for message type '{root}' (missing {err.args[0]})") from None


def message_definition(type_name: str) -> str:
    """Return the MCAP schema text for a message type, exactly as rosbag2 Jazzy writes it."""
    return definition_and_encoding(type_name)[0]


@functools.lru_cache(maxsize=256)
def type_hash(type_name: str) -> str:
    """Return the RIHS01 type hash string of a message type ('' when unknown)."""
    package, kind, name = _split_type_name(type_name)
    canonical = f'{package}/{kind}/{name}'
    path = _interface_file(package, kind, name, '.json')
    if path is None:
        return _computed_type_hash(canonical) if canonical in EMBEDDED_MSG else ''
    try:
        data = json.loads(path.read_text(encoding='utf-8'))
        for entry in data.get('type_hashes', []):
            if entry.get('type_name') == canonical:
                return str(entry.get('hash_string', ''))
    except (OSError, ValueError, AttributeError):
        return ''
    return ''


@functools.lru_cache(maxsize=256)
def message_class(type_name: str) -> Any:
    """Return the Python message class for 'pkg/msg/Type' or 'pkg/Type'."""
    package, kind, name = _split_type_name(type_name)
    if kind != 'msg':
        raise BagError(f"'{type_name}' is not a message type")
    try:
        module = importlib.import_module(f'{package}.msg')
    except ImportError:
        raise BagError(
            f"unknown message type '{type_name}' (no Python package '{package}')") from None
    except Exception as err:  # a broken generated package
        raise BagError(f"cannot import message package '{package}': {err}") from None
    cls = getattr(module, name, None)
    if not isinstance(cls, type) or not hasattr(cls, 'get_fields_and_field_types'):
        raise BagError(f"unknown message type '{type_name}'")
    return cls


def type_name_of(message: Any) -> str:
    """Return the 'pkg/msg/Type' name of a ROS message instance or class."""
    cls = message if isinstance(message, type) else type(message)
    module = getattr(cls, '__module__', '') or ''
    parts = module.split('.')
    if len(parts) < 2 or parts[1] != 'msg' or not hasattr(cls, 'get_fields_and_field_types'):
        raise BagError(f'{cls.__name__} is not a ROS message type')
    return f'{parts[0]}/msg/{cls.__name__}'
