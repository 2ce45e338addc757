"""Bags that read but need a word: a schema text that does not define its type, a chunk
failing its CRC, an unreadable metadata.yaml -- through info, plot and replay --check.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path
import shutil

from mcap.reader import make_reader
from mcap.writer import Writer as McapWriter
import pytest

from bagcli_testlib import child_env, run_commands, write_sim_run
from cob_icm_controller.cli import main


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


def _run(args: list[str], capsys: pytest.CaptureFixture, caplog: pytest.LogCaptureFixture
         ) -> tuple[int, list[str]]:
    """Run the bag commands in this process; return (status, stderr and warning lines)."""
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger='cob_icm_controller.bag'):
        status = main(args)
    err = capsys.readouterr().err
    assert 'Traceback' not in err
    return status, [r.getMessage() for r in caplog.records] + err.splitlines()


def test_good_bag_says_nothing(bags: dict[str, Path], tmp_path: Path, capsys, caplog) -> None:
    """The undamaged run: info and plot exit 0 with nothing to say."""
    for args in (['info', str(bags['good'])], ['plot', str(bags['good']), '-o',
                                               str(tmp_path / 'f')]):
        assert _run(args, capsys, caplog) == (0, [])


def test_schema_text_of_another_type(bags: dict[str, Path], tmp_path: Path, capsys,
                                     caplog) -> None:
    """Info warns in one line; plot and replay --check refuse in one line (status 1)."""
    status, lines = _run(['info', str(bags['wrong schema'])], capsys, caplog)
    assert status == 0 and len(lines) == 1 and lines[0].startswith('warning: '), lines
    assert '/wheel_commands' in lines[0] and 'trajectory_msgs/msg/JointTrajectory' in lines[0]
    for args in (['plot', str(bags['wrong schema']), '-o', str(tmp_path / 'f')],
                 ['replay', '--check', str(bags['wrong schema'])]):
        status, lines = _run(args, capsys, caplog)
        errors = [line for line in lines if ': error: ' in line]
        assert status == 1 and len(errors) == 1, lines
        assert 'cannot be trusted' in errors[0]


def test_chunk_failing_its_crc(bags: dict[str, Path], tmp_path: Path, capsys, caplog) -> None:
    """info, plot and replay --check: one error line naming the damaged chunk, status 1."""
    for args in (['info', str(bags['crc'])],
                 ['plot', str(bags['crc']), '-o', str(tmp_path / 'f')],
                 ['replay', '--check', str(bags['crc'])]):
        status, lines = _run(args, capsys, caplog)
        assert status == 1 and len(lines) == 1, (args, lines)
        assert 'damaged chunk' in lines[0] and 'crc' in lines[0].lower()


def test_unreadable_metadata_yaml(bags: dict[str, Path], tmp_path: Path, capsys,
                                  caplog) -> None:
    """Everything is read from the .mcap file, and one warning line says metadata.yaml."""
    for args in (['info', str(bags['bad yaml'])],
                 ['plot', str(bags['bad yaml']), '-o', str(tmp_path / 'f')]):
        status, lines = _run(args, capsys, caplog)
        assert status == 0 and len(lines) == 1, (args, lines)
        assert lines[0].startswith('warning: ') and 'metadata.yaml is unreadable' in lines[0]
    assert (tmp_path / 'f').is_dir() and any((tmp_path / 'f').iterdir())


def test_warning_reaches_stderr_of_a_real_process(bags: dict[str, Path]) -> None:
    """Without a logging setup the warning is one plain line on stderr; exit 0."""
    result = run_commands(['info', str(bags['bad yaml'])],
                          env=child_env(ROS_AUTOMATIC_DISCOVERY_RANGE='OFF'))
    assert result.returncode == 0, result
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith('warning: '), result.stderr
    assert 'metadata.yaml' in lines[0] and 'Files:' in result.stdout


def test_info_lists_the_warnings_in_its_report(bags: dict[str, Path], capsys, caplog) -> None:
    """The warning said on stderr is also a line of the printed report (and of --json)."""
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger='cob_icm_controller.bag'):
        assert main(['info', str(bags['bad yaml'])]) == 0
    report = [line for line in capsys.readouterr().out.splitlines()
              if line.startswith('Warning:')]
    assert len(report) == 1 and 'metadata.yaml is unreadable' in report[0], report
    assert main(['info', str(bags['good'])]) == 0
    assert 'Warning:' not in capsys.readouterr().out


def test_replay_says_each_warning_once(bags: dict[str, Path]) -> None:
    """Replay reads the bag twice (a check before ROS starts, then the player): one line."""
    result = run_commands(['replay', str(bags['bad yaml']), '--rate', '20', '--delay', '0'],
                          env=child_env(ROS_AUTOMATIC_DISCOVERY_RANGE='OFF'), timeout=60)
    assert result.returncode == 0, result.stderr
    warnings = [line for line in result.stderr.splitlines() if line.startswith('warning: ')]
    assert len(warnings) == 1 and 'metadata.yaml' in warnings[0], result.stderr
    assert 'published ' in result.stdout
