"""What the reader says about data it can read but not fully trust: one line each."""

from __future__ import annotations

import logging
from pathlib import Path

from mcap.reader import make_reader
from mcap.writer import Writer as McapWriter
import pytest

from bag_testlib import TOPICS, make_message, sample_stream, write_bag
from cob_icm_controller.bag import BagError, BagReader, info
from cob_icm_controller.bag.writer import serialize


def _bag_with_schema_text(path: Path, text: bytes) -> None:
    """Write a ros2 .mcap file whose Twist channel carries the given schema text."""
    with open(path, 'wb') as handle:
        writer = McapWriter(handle)
        writer.start(profile='ros2', library='test')
        schema = writer.register_schema('geometry_msgs/msg/Twist', 'ros2msg', text)
        channel = writer.register_channel('/cmd_vel', 'cdr', schema)
        for i in range(3):
            writer.add_message(channel, 10 + i,
                               serialize(make_message('geometry_msgs/msg/Twist', i)), 10 + i)
        writer.finish()


def test_schema_text_must_define_its_type(tmp_path: Path,
                                          caplog: pytest.LogCaptureFixture) -> None:
    """A Twist channel whose schema text describes other fields: a warning, then an error."""
    wrong = tmp_path / 'wrong.mcap'
    _bag_with_schema_text(wrong, b'# a comment\nint32 a\nfloat64 B=1.0\nstring name\n')
    with caplog.at_level(logging.WARNING, logger='cob_icm_controller.bag.reader'):
        reader = BagReader(wrong)
    assert len(reader.warnings) == 1
    line = reader.warnings[0]
    assert "'/cmd_vel'" in line and 'geometry_msgs/msg/Twist' in line and '(a, name)' in line
    assert [r.getMessage() for r in caplog.records] == [f'warning: {line}']
    assert reader.topics() == [('/cmd_vel', 'geometry_msgs/msg/Twist', 3)]
    for read in (reader.messages, reader.decoded):
        with pytest.raises(BagError, match='cannot be trusted') as err:
            list(read())
        assert '\n' not in str(err.value)
    assert info(wrong)['warnings'] == [line]


def test_schema_text_that_defines_its_type_is_quiet(tmp_path: Path) -> None:
    """The installed definition (constants and comments around it) passes."""
    from cob_icm_controller.bag.schema import message_definition
    right = tmp_path / 'right.mcap'
    _bag_with_schema_text(right, message_definition('geometry_msgs/msg/Twist').encode())
    reader = BagReader(right)
    assert reader.warnings == []
    assert len(list(reader.decoded())) == 3
    empty = tmp_path / 'empty.mcap'  # no text at all defines no field either
    _bag_with_schema_text(empty, b'')
    assert len(BagReader(empty).warnings) == 1


def test_crc_failure_in_a_complete_file_is_an_error(tmp_path: Path) -> None:
    """Info reads every chunk: a chunk failing its CRC is a one-line BagError."""
    bag = tmp_path / 'bag'
    write_bag(bag, sample_stream(10), chunk_size=1024)
    mcap_file = bag / 'bag_0.mcap'
    with open(mcap_file, 'rb') as handle:
        chunk = make_reader(handle).get_summary().chunk_indexes[1]
    data = bytearray(mcap_file.read_bytes())
    data[chunk.chunk_start_offset + chunk.chunk_length - 3] ^= 0x01
    mcap_file.write_bytes(bytes(data))
    with pytest.raises(BagError, match='damaged chunk.*crc') as err:
        info(bag)
    assert '\n' not in str(err.value)


def test_unreadable_metadata_yaml_is_a_warning(tmp_path: Path,
                                               caplog: pytest.LogCaptureFixture) -> None:
    """Everything is read from the .mcap file; one warning names metadata.yaml."""
    bag = tmp_path / 'bag'
    write_bag(bag, sample_stream(2))
    (bag / 'metadata.yaml').write_bytes(b'rosbag2_bagfile_information: {\xff\xfe')
    with caplog.at_level(logging.WARNING, logger='cob_icm_controller.bag.reader'):
        reader = BagReader(bag)
    assert reader.message_count == 2 * len(TOPICS) and reader.metadata is None
    assert len(reader.warnings) == 1 and 'metadata.yaml is unreadable' in reader.warnings[0]
    assert len(caplog.records) == 1
    (bag / 'metadata.yaml').write_text('- just\n- a list\n')
    assert 'no rosbag2_bagfile_information' in BagReader(bag).warnings[0]


def test_skipped_chunk_of_a_recovered_file_is_logged(
        tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    """A killed recording with a damaged chunk: the rest reads, one warning says so."""
    bag = tmp_path / 'bag'
    write_bag(bag, sample_stream(10), chunk_size=1024)
    mcap_file = bag / 'bag_0.mcap'
    with open(mcap_file, 'rb') as handle:
        chunks = sorted(make_reader(handle).get_summary().chunk_indexes,
                        key=lambda c: c.chunk_start_offset)
    data = bytearray(mcap_file.read_bytes()[:chunks[-1].chunk_start_offset])
    data[chunks[1].chunk_start_offset + chunks[1].chunk_length - 3] ^= 0x01
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(bytes(data))
    with caplog.at_level(logging.WARNING, logger='cob_icm_controller.bag.reader'):
        reader = BagReader(cut)
    assert reader.recovered
    assert len(caplog.records) == 1
    assert 'skipped damaged chunk' in caplog.records[0].getMessage()
    assert len(list(reader.messages())) == reader.message_count > 0
    assert info(cut)['problems'] == reader.problems   # info returns them, does not log
