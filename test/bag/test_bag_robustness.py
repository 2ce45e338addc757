"""Killed recordings, truncated and damaged files, bad paths, and a fuzz of the reader."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
import signal
import subprocess
import textwrap
import time

from hypothesis import HealthCheck, given, settings, strategies as st
from mcap.reader import make_reader
from mcap.writer import Writer as McapWriter
import pytest

from bag_testlib import TOPICS, make_message, sample_stream, write_bag
from cob_icm_controller.bag import BagError, BagReader, BagWriter, info

CHILD = textwrap.dedent("""
    import faulthandler, signal, sys, time
    from cob_icm_controller.bag import BagWriter
    faulthandler.register(signal.SIGUSR1)   # the test asks for the stacks of a hung child
    from geometry_msgs.msg import Twist
    path, chunk_size, interval, use_with = sys.argv[1], int(sys.argv[2]), sys.argv[3], sys.argv[4]
    interval = None if interval == 'none' else float(interval)

    def record(writer):
        writer.add_topic('/cmd_vel', 'geometry_msgs/msg/Twist')
        writer.add_topic('/never', 'rosgraph_msgs/msg/Clock')
        shown, i = -1, 0
        stop = time.monotonic() + 30
        while time.monotonic() < stop:
            message = Twist()
            message.linear.x = float(i)
            writer.write('/cmd_vel', message, 1_000_000_000 + 1000 * i)
            i += 1
            if writer.durable_message_count != shown:
                shown = writer.durable_message_count
                print(shown, flush=True)
            time.sleep(0.0002)

    if use_with == 'with':
        with BagWriter(path, chunk_size=chunk_size, flush_interval_s=interval) as writer:
            record(writer)
    else:
        record(BagWriter(path, chunk_size=chunk_size, flush_interval_s=interval))
""")


def _sha(path: Path) -> str:
    """Return the SHA-256 of a file."""
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _run_and_signal(python: str, env: dict[str, str], tmp_path: Path, bag: Path,
                    chunk_size: int, interval: str, use_with: str, sig: int,
                    at_least: int) -> int:
    """Run the recording child until at_least messages are durable, signal it; return that."""
    script = tmp_path / 'child.py'
    script.write_text(CHILD)
    durable = 0
    with subprocess.Popen(
            [python, str(script), str(bag), str(chunk_size), interval, use_with],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env, text=True) as child:
        try:
            assert child.stdout is not None and child.stderr is not None
            deadline = time.monotonic() + 20
            while durable < at_least and time.monotonic() < deadline:
                line = child.stdout.readline()
                if not line:
                    break
                durable = int(line)
            if durable < at_least:
                child.kill()
                pytest.fail(f'child wrote too little: {child.stderr.read()[-2000:]}')
            child.send_signal(sig)
            sent = time.monotonic()
            try:
                child.wait(timeout=20)
            except subprocess.TimeoutExpired:
                # say where it hangs: the child's stacks, then its stderr
                child.send_signal(signal.SIGUSR1)
                time.sleep(1.0)
                child.kill()
                _, err = child.communicate()
                pytest.fail(f'child still running {time.monotonic() - sent:.1f} s after '
                            f'signal {sig}; its stderr:\n{err[-4000:]}')
        finally:
            if child.poll() is None:
                child.kill()
                child.wait()
    return durable


@pytest.mark.parametrize('chunk_size,interval', [(2048, 'none'), (10_000_000, '0.05')])
def test_sigkill_keeps_flushed_messages(python: str, child_env: dict[str, str], tmp_path: Path,
                                        chunk_size: int, interval: str) -> None:
    """A writer killed with SIGKILL leaves every message of its flushed chunks readable."""
    bag = tmp_path / 'killed'
    durable = _run_and_signal(python, child_env, tmp_path, bag, chunk_size, interval,
                              'plain', signal.SIGKILL, 300)
    assert not (bag / 'metadata.yaml').exists()  # rosbag2 leaves none after a kill either
    before = _sha(bag / 'killed_0.mcap')
    reader = BagReader(bag)
    assert reader.recovered and reader.problems
    count = reader.message_count
    assert count >= durable
    assert ('/cmd_vel', 'geometry_msgs/msg/Twist', count) in reader.topics()
    got = list(reader.decoded())
    assert [m.linear.x for *_, m in got] == [float(i) for i in range(count)]
    assert [t for _, _, t, _, _ in got] == [1_000_000_000 + 1000 * i for i in range(count)]
    assert reader.start_ns == 1_000_000_000
    assert reader.end_ns == 1_000_000_000 + 1000 * (count - 1)
    assert info(bag)['recovered'] is True
    assert BagReader(bag / 'killed_0.mcap').message_count == count
    assert _sha(bag / 'killed_0.mcap') == before  # reading never changes the file


def test_sigint_finishes_the_bag(python: str, child_env: dict[str, str],
                                 tmp_path: Path) -> None:
    """Ctrl-C (SIGINT) inside `with BagWriter(...)` leaves a finished bag."""
    bag = tmp_path / 'interrupted'
    durable = _run_and_signal(python, child_env, tmp_path, bag, 2048, 'none', 'with',
                              signal.SIGINT, 100)
    assert (bag / 'metadata.yaml').is_file()
    reader = BagReader(bag)
    assert not reader.recovered
    assert reader.message_count >= durable
    assert reader.metadata['message_count'] == reader.message_count
    from rosbags.rosbag2 import Reader
    with Reader(bag) as other:
        assert other.message_count == reader.message_count
        assert {c.topic for c in other.connections} == {'/cmd_vel', '/never'}


@pytest.fixture(scope='module')
def valid_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Return a complete .mcap file with many small chunks."""
    bag = tmp_path_factory.mktemp('valid') / 'valid'
    write_bag(bag, sample_stream(10), chunk_size=1024)
    return bag / 'valid_0.mcap'


def test_truncated_files_give_their_intact_chunks(valid_file: Path, tmp_path: Path) -> None:
    """A file cut anywhere yields exactly the messages of the chunks before the cut."""
    data = valid_file.read_bytes()
    with open(valid_file, 'rb') as handle:
        summary = make_reader(handle).get_summary()
    assert summary is not None
    chunks = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    header_end = chunks[0].chunk_start_offset
    full = {(m[0], m[2], m[4]) for m in BagReader(valid_file).messages()}
    cuts = sorted({header_end + 1, len(data) - 1, len(data) - 30, len(data) - 41,
                   *range(header_end, len(data), max(1, len(data) // 40))})
    cut_file = tmp_path / 'cut.mcap'
    for cut in cuts:
        cut_file.write_bytes(data[:cut])
        reader = BagReader(cut_file)
        got = list(reader.messages())
        times = [g[2] for g in got]
        assert times == sorted(times)
        assert {(g[0], g[2], g[4]) for g in got} <= full
        intact = [c for c in chunks if c.chunk_start_offset + c.chunk_length <= cut]
        expected = sum(_chunk_message_count(valid_file, c) for c in intact)
        if cut < len(data):
            assert reader.recovered
        assert len(got) == expected, cut


def _chunk_message_count(path: Path, chunk_index: object) -> int:
    """Return how many messages a chunk holds (read with the mcap library)."""
    from mcap.data_stream import ReadDataStream
    from mcap.records import Chunk, Message
    from mcap.stream_reader import breakup_chunk
    with open(path, 'rb') as handle:
        handle.seek(chunk_index.chunk_start_offset + 9)  # type: ignore[attr-defined]
        chunk = Chunk.read(ReadDataStream(handle))
    return sum(isinstance(r, Message) for r in breakup_chunk(chunk))


def _assert_one_line_error(path: Path, match: str = '') -> str:
    """Assert that opening path raises a one-line BagError and leaves its bytes alone."""
    before = _sha(path) if path.is_file() else None
    with pytest.raises(BagError) as err:
        reader = BagReader(path)
        list(reader.decoded())
    message = str(err.value)
    assert message and '\n' not in message
    assert match.lower() in message.lower()
    if before is not None:
        assert _sha(path) == before
    return message


def test_bad_inputs_raise_one_line_bag_errors(valid_file: Path, tmp_path: Path) -> None:
    """Empty, random, cut-in-header, wrong profile, unknown type, missing: BagError."""
    empty = tmp_path / 'empty.mcap'
    empty.write_bytes(b'')
    _assert_one_line_error(empty, 'empty')
    noise = tmp_path / 'noise.mcap'
    noise.write_bytes(os.urandom(4096))
    _assert_one_line_error(noise, 'not an MCAP file')
    text = tmp_path / 'notes.txt'
    text.write_text('hello\n')
    _assert_one_line_error(text, 'not an MCAP file')
    data = valid_file.read_bytes()
    for cut in (3, 8, 12, 20):
        cut_file = tmp_path / f'cut{cut}.mcap'
        cut_file.write_bytes(data[:cut])
        _assert_one_line_error(cut_file)
    _assert_one_line_error(tmp_path / 'missing', 'no such bag')
    not_a_bag = tmp_path / 'dir'
    not_a_bag.mkdir()
    (not_a_bag / 'readme.txt').write_text('x')
    _assert_one_line_error(not_a_bag, 'not a rosbag2 bag')
    sqlite = tmp_path / 'sqlite'
    sqlite.mkdir()
    (sqlite / 'sqlite_0.db3').write_bytes(b'SQLite format 3\x00')
    _assert_one_line_error(sqlite, 'sqlite3')
    listed_missing = tmp_path / 'listed'
    listed_missing.mkdir()
    (listed_missing / 'metadata.yaml').write_text(
        'rosbag2_bagfile_information:\n  version: 9\n  storage_identifier: mcap\n'
        '  relative_file_paths:\n    - gone_0.mcap\n')
    _assert_one_line_error(listed_missing, 'metadata.yaml')

    for profile in ('', 'ros1', 'protobuf'):
        foreign = tmp_path / f'profile_{profile or "none"}.mcap'
        with open(foreign, 'wb') as handle:
            writer = McapWriter(handle)
            writer.start(profile=profile, library='x')
            writer.finish()
        _assert_one_line_error(foreign, 'profile')

    unknown = tmp_path / 'unknown_type.mcap'
    with open(unknown, 'wb') as handle:
        writer = McapWriter(handle)
        writer.start(profile='ros2', library='x')
        schema = writer.register_schema('no_such_pkg/msg/Thing', 'ros2msg', b'int32 a\n')
        channel = writer.register_channel('/thing', 'cdr', schema)
        writer.add_message(channel, 1, b'\x00\x01\x00\x00\x05\x00\x00\x00', 1)
        writer.finish()
    assert BagReader(unknown).topics() == [('/thing', 'no_such_pkg/msg/Thing', 1)]
    assert len(list(BagReader(unknown).messages())) == 1  # raw access still works
    _assert_one_line_error(unknown, 'no_such_pkg/msg/Thing')

    garbage = tmp_path / 'garbage_cdr'
    with BagWriter(garbage) as bag_writer:
        bag_writer.add_topic('/odom', 'nav_msgs/msg/Odometry')
        bag_writer.write('/odom', b'\x00\x01\x00\x00\xff\xff\xff\xff', 1)
    _assert_one_line_error(garbage / 'garbage_cdr_0.mcap', 'cannot decode')


def test_metadata_yaml_damage_falls_back_to_the_mcap(tmp_path: Path) -> None:
    """An unreadable metadata.yaml does not hide an intact .mcap file."""
    bag = tmp_path / 'bag'
    write_bag(bag, sample_stream(2))
    (bag / 'metadata.yaml').write_text(':\n  - [unbalanced')
    assert BagReader(bag).message_count == 2 * len(TOPICS)
    (bag / 'metadata.yaml').write_bytes(os.urandom(300))
    assert BagReader(bag).message_count == 2 * len(TOPICS)


def test_damaged_chunk_in_complete_file(valid_file: Path, tmp_path: Path) -> None:
    """A flipped byte inside an indexed chunk gives a BagError when read, not garbage."""
    data = bytearray(valid_file.read_bytes())
    with open(valid_file, 'rb') as handle:
        summary = make_reader(handle).get_summary()
    assert summary is not None
    chunk = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)[2]
    data[chunk.chunk_start_offset + chunk.chunk_length - 5] ^= 0xFF
    damaged = tmp_path / 'damaged.mcap'
    damaged.write_bytes(bytes(data))
    reader = BagReader(damaged)
    with pytest.raises(BagError, match='damaged chunk'):
        list(reader.messages())


def test_damaged_chunk_in_unfinished_file_is_skipped(valid_file: Path, tmp_path: Path) -> None:
    """Without a summary, a damaged chunk is skipped and the chunks after it still read."""
    with open(valid_file, 'rb') as handle:
        summary = make_reader(handle).get_summary()
    assert summary is not None
    chunks = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    data = bytearray(valid_file.read_bytes()[:chunks[-1].chunk_start_offset])  # no summary
    bad = chunks[2]
    data[bad.chunk_start_offset + bad.chunk_length - 5] ^= 0xFF
    damaged = tmp_path / 'damaged.mcap'
    damaged.write_bytes(bytes(data))
    reader = BagReader(damaged)
    expected = sum(_chunk_message_count(valid_file, c) for c in chunks[:-1]) - (
        _chunk_message_count(valid_file, bad))
    assert reader.message_count == expected
    assert len(list(reader.messages())) == expected
    assert any('skipped damaged chunk' in p for p in reader.problems)


@pytest.fixture(scope='module')
def fuzz_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Return a directory for the fuzzed files."""
    return tmp_path_factory.mktemp('fuzz')


@settings(max_examples=250, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(data=st.data())
def test_fuzz_reader_only_raises_bag_error(valid_file: Path, fuzz_dir: Path,
                                           data: st.DataObject) -> None:
    """Mutated bytes of a valid file: the reader either reads or raises BagError."""
    original = valid_file.read_bytes()
    mutated = bytearray(original)
    for _ in range(data.draw(st.integers(1, 6), label='mutations')):
        kind = data.draw(st.sampled_from(['flip', 'set', 'cut', 'insert', 'delete']))
        if not mutated:
            break
        where = data.draw(st.integers(0, len(mutated) - 1), label='where')
        if kind == 'flip':
            mutated[where] ^= 1 << data.draw(st.integers(0, 7))
        elif kind == 'set':
            mutated[where] = data.draw(st.integers(0, 255))
        elif kind == 'cut':
            del mutated[where:]
        elif kind == 'insert':
            mutated[where:where] = data.draw(st.binary(min_size=1, max_size=16))
        else:
            del mutated[where:where + data.draw(st.integers(1, 64))]
    path = fuzz_dir / 'fuzz.mcap'
    path.write_bytes(bytes(mutated))
    try:
        reader = BagReader(path)
        reader.topics()
        _ = (reader.start_ns, reader.end_ns, reader.duration_ns, reader.compression)
        list(reader.messages())
        list(reader.decoded())
        info(path)
    except BagError as err:
        assert '\n' not in str(err)
    assert path.read_bytes() == bytes(mutated)


def test_writer_flush_makes_messages_durable(tmp_path: Path) -> None:
    """flush() hands the open chunk to the OS; a copy taken then reads back."""
    with BagWriter(tmp_path / 'live', flush_interval_s=None) as writer:
        writer.add_topic('/cmd_vel', 'geometry_msgs/msg/Twist')
        for i in range(5):
            writer.write('/cmd_vel', make_message('geometry_msgs/msg/Twist', i), 100 + i)
        assert writer.durable_message_count == 0
        writer.flush()
        assert writer.durable_message_count == 5
        snapshot = tmp_path / 'snapshot.mcap'
        snapshot.write_bytes(writer.mcap_path.read_bytes())
        reader = BagReader(snapshot)
        assert reader.recovered and reader.message_count == 5
        assert reader.topics() == [('/cmd_vel', 'geometry_msgs/msg/Twist', 5)]
