"""Rosbag2 (Jazzy, MCAP storage) bags: writing, reading and message type lookup."""

from .reader import BagReader, TopicInfo, info
from .schema import BagError, canonical_type_name, message_class, message_definition, type_hash
from .writer import BagWriter

__all__ = [
    'BagError',
    'BagReader',
    'BagWriter',
    'TopicInfo',
    'canonical_type_name',
    'info',
    'message_class',
    'message_definition',
    'type_hash',
]
