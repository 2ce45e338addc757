"""Bags that read but need a word: a schema text that does not define its type, a chunk
failing its CRC, an unreadable metadata.yaml -- through info, plot and replay --check."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap.writer import Writer as McapWriter

from bagcli_testlib import child_env, run_commands, write_sim_run


@pytest.fixture(scope='module')
def bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Return {kind: bag path}: a good sim run and three damaged copies of it."""
    root = tmp_path_factory.mktemp('untrusted')
    good = root / 'good'
    write_sim_run(good, duration=1.0)
    mcap_file = good / 'good_0.mcap'

    # the same messages, with the schema of /wheel_commands replaced by another type's text
    wrong = root / 'wrong_schema.mcap'
    with open(mcap_file, 'rb') as src, open(wrong, 'wb') as dst:
        reader = make_reader(src)
        writer = McapWriter(dst)
        writer.start(profile='ros2', library='test')
        channels: dict[int, int] = {}
        for schema, channel, message in reader.iter_messages():
            if channel.id not in channels:
                text = b'int32 a\n' if channel.topic == '/wheel_commands' else schema.data
                schema_id = writer.register_schema(schema.name, schema.encoding, text)
                channels[channel.id] = writer.register_channel(
                    channel.topic, channel.message_encoding, schema_id, channel.metadata)
            writer.add_message(channels[channel.id], message.log_time, message.data,
                               message.publish_time)
        writer.finish()

    # one byte flipped inside the first chunk (its CRC fails)
    crc = root / 'crc'
    shutil.copytree(good, crc)
    data = bytearray((crc / 'good_0.mcap').read_bytes())
    with open(mcap_file, 'rb') as handle:
        summary = make_reader(handle).get_summary()
    first = min(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    data[first.chunk_start_offset + first.chunk_length // 2] ^= 0x55
    (crc / 'good_0.mcap').write_bytes(bytes(data))

    yaml_bag = root / 'bad_yaml'
    shutil.copytree(good, yaml_bag)
    (yaml_bag / 'metadata.yaml').write_bytes(b'rosbag2_bagfile_information: [\x00\xff' +
                                             os.urandom(64))
    return {'good': good, 'wrong schema': wrong, 'crc': crc, 'bad yaml': yaml_bag}


def _run(args: list[str]):
    """Run the bag commands in a process of their own."""
    return run_commands(args, env=child_env(ROS_AUTOMATIC_DISCOVERY_RANGE='OFF'))


def test_good_bag_says_nothing(bags: dict[str, Path], tmp_path: Path) -> None:
    """The undamaged run: info and plot exit 0 with nothing on stderr."""
    for args in (['info', str(bags['good'])], ['plot', str(bags['good']), '-o',
                                               str(tmp_path / 'f')]):
        result = _run(args)
        assert result.returncode == 0 and result.stderr == '', result


def test_schema_text_of_another_type(bags: dict[str, Path], tmp_path: Path) -> None:
    """info warns in one line; plot and replay --check refuse in one line (status 1)."""
    result = _run(['info', str(bags['wrong schema'])])
    assert result.returncode == 0, result
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith('warning: '), result.stderr
    assert '/wheel_commands' in lines[0] and 'trajectory_msgs/msg/JointTrajectory' in lines[0]
    for args in (['plot', str(bags['wrong schema']), '-o', str(tmp_path / 'f')],
                 ['replay', '--check', str(bags['wrong schema'])]):
        result = _run(args)
        assert result.returncode == 1, result
        error = [line for line in result.stderr.splitlines() if ': error: ' in line]
        assert len(error) == 1 and 'cannot be trusted' in error[0], result.stderr
        assert 'Traceback' not in result.stderr


def test_chunk_failing_its_crc(bags: dict[str, Path], tmp_path: Path) -> None:
    """info, plot and replay --check: one error line naming the damaged chunk, status 1."""
    for args in (['info', str(bags['crc'])],
                 ['plot', str(bags['crc']), '-o', str(tmp_path / 'f')],
                 ['replay', '--check', str(bags['crc'])]):
        result = _run(args)
        assert result.returncode == 1, (args, result)
        assert result.stderr.count('\n') == 1 and 'damaged chunk' in result.stderr, result
        assert 'crc' in result.stderr.lower()


def test_unreadable_metadata_yaml(bags: dict[str, Path], tmp_path: Path) -> None:
    """Everything is read from the .mcap file, and one warning line says metadata.yaml."""
    for args in (['info', str(bags['bad yaml'])],
                 ['plot', str(bags['bad yaml']), '-o', str(tmp_path / 'f')]):
        result = _run(args)
        assert result.returncode == 0, (args, result)
        lines = result.stderr.splitlines()
        assert len(lines) == 1 and lines[0].startswith('warning: '), result.stderr
        assert 'metadata.yaml' in lines[0] and 'unreadable' in lines[0]
    assert (tmp_path / 'f').is_dir() and any((tmp_path / 'f').iterdir())
