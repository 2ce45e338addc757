"""Bags written by BagWriter, read back by rosbags, by mcap + mcap_ros2 and by BagReader."""

from __future__ import annotations

from pathlib import Path
import random
from typing import Any

from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer as McapWriter
import pytest
import yaml

from bag_testlib import TOPICS, assert_same_fields, make_message, sample_stream, write_bag
from cob_icm_controller.bag import BagError, BagReader, BagWriter, info, message_definition
from cob_icm_controller.bag.schema import type_hash
from cob_icm_controller.bag.writer import qos_list_string, qos_to_dict

DEFAULT_QOS_STRING = (
    '- history: keep_last\n'
    '  depth: 10\n'
    '  reliability: reliable\n'
    '  durability: volatile\n'
    '  deadline:\n'
    '    sec: 0\n'
    '    nsec: 0\n'
    '  lifespan:\n'
    '    sec: 0\n'
    '    nsec: 0\n'
    '  liveliness: system_default\n'
    '  liveliness_lease_duration:\n'
    '    sec: 0\n'
    '    nsec: 0\n'
    '  avoid_ros_namespace_conventions: false'
)


@pytest.fixture(scope='module')
def stream() -> list[tuple[str, str, int, Any]]:
    """Return the sample messages (every recorded type, interleaved)."""
    return sample_stream(12)


@pytest.fixture(scope='module', params=['none', 'zstd', 'lz4'])
def bag(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory,
        stream: list[tuple[str, str, int, Any]]) -> Path:
    """Write the sample bag once per compression, with small chunks (several per bag)."""
    path = tmp_path_factory.mktemp(f'bag-{request.param}-') / 'run'
    write_bag(path, stream, compression=request.param, chunk_size=4096)
    return path


def test_layout_and_metadata_yaml(bag: Path, stream: list[tuple[str, str, int, Any]]) -> None:
    """The directory holds metadata.yaml (rosbag2 version 9) and <name>_0.mcap."""
    assert sorted(p.name for p in bag.iterdir()) == ['metadata.yaml', 'run_0.mcap']
    doc = yaml.safe_load((bag / 'metadata.yaml').read_text())
    meta = doc['rosbag2_bagfile_information']
    assert list(meta) == [
        'version', 'storage_identifier', 'duration', 'starting_time', 'message_count',
        'topics_with_message_count', 'compression_format', 'compression_mode',
        'relative_file_paths', 'files', 'custom_data', 'ros_distro']
    assert meta['version'] == 9
    assert meta['storage_identifier'] == 'mcap'
    assert meta['message_count'] == len(stream)
    start, end = stream[0][2], stream[-1][2]
    assert meta['starting_time'] == {'nanoseconds_since_epoch': start}
    assert meta['duration'] == {'nanoseconds': end - start}
    assert meta['relative_file_paths'] == ['run_0.mcap']
    assert meta['files'] == [{'path': 'run_0.mcap',
                              'starting_time': {'nanoseconds_since_epoch': start},
                              'duration': {'nanoseconds': end - start},
                              'message_count': len(stream)}]
    assert meta['compression_format'] == '' and meta['compression_mode'] == ''
    assert meta['custom_data'] is None
    assert meta['ros_distro'] == 'jazzy'
    topics = {t['topic_metadata']['name']: t for t in meta['topics_with_message_count']}
    assert set(topics) == set(TOPICS)
    for name, type_name in TOPICS.items():
        entry = topics[name]
        assert entry['message_count'] == 12
        assert entry['topic_metadata']['type'] == type_name
        assert entry['topic_metadata']['serialization_format'] == 'cdr'
        assert entry['topic_metadata']['type_description_hash'] == type_hash(type_name)
        assert entry['topic_metadata']['offered_qos_profiles'] == [
            yaml.safe_load(DEFAULT_QOS_STRING)[0]]
    # yaml-cpp's block style: sequences indented under their key, no trailing newline
    text = (bag / 'metadata.yaml').read_text()
    assert '\n    - topic_metadata:\n        name: ' in text
    assert '\n        offered_qos_profiles:\n          - history: keep_last\n' in text
    assert '\n  custom_data: ~\n  ros_distro: jazzy' in text and not text.endswith('\n')


def test_mcap_records(bag: Path) -> None:
    """Header, schemas, channels, rosbag2 metadata record, indexes and statistics."""
    with open(bag / 'run_0.mcap', 'rb') as handle:
        reader = make_reader(handle)
        header = reader.get_header()
        assert header.profile == 'ros2'
        assert header.library.startswith('cob_icm_controller ')
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        assert summary.statistics.message_count == 12 * len(TOPICS)
        assert summary.chunk_indexes, 'chunk indexes'
        assert len(summary.chunk_indexes) > 1
        assert all(ci.message_index_offsets for ci in summary.chunk_indexes), 'message indexes'
        schemas = {s.name: s for s in summary.schemas.values()}
        assert set(schemas) == set(TOPICS.values())  # one schema per type
        for name, schema in schemas.items():
            assert schema.encoding == 'ros2msg'
            assert schema.data.decode() == message_definition(name)
        for channel in summary.channels.values():
            assert channel.message_encoding == 'cdr'
            assert set(channel.metadata) == {'offered_qos_profiles', 'topic_type_hash'}
            assert channel.metadata['offered_qos_profiles'] == DEFAULT_QOS_STRING
            assert channel.metadata['topic_type_hash'] == type_hash(
                summary.schemas[channel.schema_id].name)
        records = [m for m in reader.iter_metadata() if m.name == 'rosbag2']
        assert len(records) == 2  # as rosbag2: one at open, one at close
        assert set(records[-1].metadata) == {'serialized_metadata'}
        final = yaml.safe_load(records[-1].metadata['serialized_metadata'])
        on_disk = yaml.safe_load((bag / 'metadata.yaml').read_text())
        assert final == on_disk['rosbag2_bagfile_information']
        first = yaml.safe_load(records[0].metadata['serialized_metadata'])
        assert first['message_count'] == 0 and first['ros_distro'] == 'jazzy'


def test_rosbags_reads_every_field(bag: Path, stream: list[tuple[str, str, int, Any]]) -> None:
    """Rosbags (independent) reads the bag; types come from the bag's own schema text."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    typestore = get_typestore(Stores.EMPTY)
    with Reader(bag) as reader:
        assert {c.topic: c.msgtype for c in reader.connections} == TOPICS
        for connection in reader.connections:
            assert connection.msgcount == 12
            assert connection.digest == type_hash(connection.msgtype)
            qos = connection.ext.offered_qos_profiles
            assert len(qos) == 1 and qos[0].depth == 10
            assert qos[0].reliability.name == 'RELIABLE'
            assert qos[0].durability.name == 'VOLATILE'
            types = get_types_from_msg(connection.msgdef.data, connection.msgtype)
            typestore.register(types)
        got = [(c.topic, t, typestore.deserialize_cdr(raw, c.msgtype))
               for c, t, raw in reader.messages()]
    assert len(got) == len(stream)
    for (topic, _, log_time, message), (r_topic, r_time, r_message) in zip(stream, got):
        assert (r_topic, r_time) == (topic, log_time)
        assert_same_fields(message, r_message)


def test_mcap_ros2_decoder_reads_every_field(
        bag: Path, stream: list[tuple[str, str, int, Any]]) -> None:
    """The mcap library with mcap_ros2's decoder (parses our schema text) reads the bag."""
    from mcap_ros2.decoder import DecoderFactory

    with open(bag / 'run_0.mcap', 'rb') as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        got = [(c.topic, m.log_time, d) for _, c, m, d in reader.iter_decoded_messages()]
    assert len(got) == len(stream)
    for (topic, _, log_time, message), (r_topic, r_time, r_message) in zip(stream, got):
        assert (r_topic, r_time) == (topic, log_time)
        assert_same_fields(message, r_message)


def test_bag_reader_reads_every_field(
        bag: Path, stream: list[tuple[str, str, int, Any]]) -> None:
    """BagReader: topics, time range, raw bytes and decoded messages."""
    from rclpy.serialization import serialize_message

    from cob_icm_controller.bag.writer import serialize
    reader = BagReader(bag)
    assert not reader.recovered
    assert reader.topics() == sorted((t, ty, 12) for t, ty in TOPICS.items())
    assert reader.start_ns == stream[0][2] and reader.end_ns == stream[-1][2]
    assert reader.duration_ns == stream[-1][2] - stream[0][2]
    assert reader.metadata_version == 9 and reader.ros_distro == 'jazzy'
    raw = list(reader.messages())
    assert [(t, ty, lt, pt) for t, ty, lt, pt, _ in raw] == [
        (t, ty, lt, lt) for t, ty, lt, _ in stream]
    assert [r[4] for r in raw] == [serialize(m) for *_, m in stream]
    assert all(len(serialize_message(m)) >= len(r[4]) for (*_, m), r in zip(stream, raw))
    decoded = list(reader.decoded())
    for (_, _, _, message), (*_, r_message) in zip(stream, decoded):
        assert_same_fields(message, r_message)
        assert r_message == message
    only = list(reader.messages(['/odom', '/clock']))
    assert [r[0] for r in only] == [s[0] for s in stream if s[0] in ('/odom', '/clock')]
    assert [r[0] for r in reader.messages('/odom')] == ['/odom'] * 12
    assert list(reader.messages(['/not_in_bag'])) == []


def test_info_and_compression(bag: Path, stream: list[tuple[str, str, int, Any]]) -> None:
    """info() reports what `cob-icm info` prints, including the chunk compression."""
    summary = info(bag)
    assert summary['message_count'] == len(stream)
    assert summary['compression'] == bag.parent.name.split('-')[1]
    assert summary['size'] == (bag / 'run_0.mcap').stat().st_size
    assert summary['duration_ns'] == stream[-1][2] - stream[0][2]
    assert {t['name']: (t['type'], t['count']) for t in summary['topics']} == {
        t: (ty, 12) for t, ty in TOPICS.items()}
    assert summary['recovered'] is False


def test_bare_mcap_and_directory_without_metadata(
        bag: Path, tmp_path: Path, stream: list[tuple[str, str, int, Any]]) -> None:
    """A bare .mcap file and a directory without metadata.yaml read the same."""
    bare = BagReader(bag / 'run_0.mcap')
    assert bare.metadata_version is None and bare.ros_distro == 'jazzy'  # from the record
    assert len(list(bare.messages())) == len(stream)
    copy = tmp_path / 'copy'
    copy.mkdir()
    (copy / 'copy_0.mcap').write_bytes((bag / 'run_0.mcap').read_bytes())
    assert BagReader(copy).topics() == BagReader(bag).topics()
    assert BagReader(bag / 'metadata.yaml').topics() == BagReader(bag).topics()


def test_out_of_order_messages_come_back_sorted(tmp_path: Path) -> None:
    """Messages written out of log-time order (across overlapping chunks) come back sorted."""
    rng = random.Random(7)
    times = list(range(1_000, 1_000 + 400 * 1000, 1000))
    rng.shuffle(times)
    with BagWriter(tmp_path / 'shuffled', chunk_size=1500) as writer:
        writer.add_topic('/cmd_vel', 'geometry_msgs/msg/Twist')
        writer.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
        for i, t in enumerate(times):
            topic = '/cmd_vel' if i % 3 else '/clock'
            type_name = TOPICS[topic]
            writer.write(topic, make_message(type_name, i), t, publish_time_ns=t + 7)
    reader = BagReader(tmp_path / 'shuffled')
    got = list(reader.messages())
    assert [g[2] for g in got] == sorted(times)
    assert all(g[3] == g[2] + 7 for g in got)
    assert reader.start_ns == min(times) and reader.end_ns == max(times)
    from rosbags.rosbag2 import Reader
    with Reader(tmp_path / 'shuffled') as other:
        assert [t for _, t, _ in other.messages()] == sorted(times)


def test_qos_profile_forms(tmp_path: Path) -> None:
    """Rclpy QoS profiles are stored in rosbag2's version-9 string form."""
    from rclpy.duration import Duration
    from rclpy.qos import (
        DurabilityPolicy,
        HistoryPolicy,
        LivelinessPolicy,
        QoSProfile,
        ReliabilityPolicy,
    )
    profile = QoSProfile(
        history=HistoryPolicy.KEEP_ALL, depth=1, reliability=ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL, deadline=Duration(seconds=1, nanoseconds=5),
        lifespan=Duration(nanoseconds=9_223_372_036_854_775_807),
        liveliness=LivelinessPolicy.MANUAL_BY_TOPIC)
    text = qos_list_string([qos_to_dict(profile)])
    assert text.startswith('- history: keep_all\n  depth: 1\n  reliability: best_effort\n'
                           '  durability: transient_local\n  deadline:\n    sec: 1\n'
                           '    nsec: 5\n  lifespan:\n    sec: 9223372036\n'
                           '    nsec: 854775807\n  liveliness: manual_by_topic\n')
    assert qos_list_string([qos_to_dict(QoSProfile(depth=10))]) == DEFAULT_QOS_STRING
    from rclpy.duration import Infinite
    discovered = QoSProfile(  # what graph discovery reports for a publisher
        history=HistoryPolicy.UNKNOWN, depth=0, deadline=Infinite, lifespan=Infinite,
        liveliness=LivelinessPolicy.AUTOMATIC, liveliness_lease_duration=Infinite)
    assert qos_list_string([qos_to_dict(discovered)]) == (
        '- history: unknown\n  depth: 0\n  reliability: reliable\n  durability: volatile\n'
        '  deadline:\n    sec: 9223372036\n    nsec: 854775807\n'
        '  lifespan:\n    sec: 9223372036\n    nsec: 854775807\n'
        '  liveliness: automatic\n'
        '  liveliness_lease_duration:\n    sec: 9223372036\n    nsec: 854775807\n'
        '  avoid_ros_namespace_conventions: false')
    assert qos_list_string([]) == '[]'
    with BagWriter(tmp_path / 'qos') as writer:
        writer.add_topic('/a', 'geometry_msgs/msg/Twist', profile)
        writer.add_topic('/b', 'geometry_msgs/msg/Twist', [profile, QoSProfile(depth=10)])
    infos = {t.name: t for t in BagReader(tmp_path / 'qos').topic_info()}
    assert infos['/a'].offered_qos_profiles == text
    assert yaml.safe_load(infos['/b'].offered_qos_profiles)[1]['depth'] == 10
    from rosbags.rosbag2 import Reader
    with Reader(tmp_path / 'qos') as other:
        qos = {c.topic: c.ext.offered_qos_profiles for c in other.connections}
    assert qos['/a'][0].reliability.name == 'BEST_EFFORT' and len(qos['/b']) == 2


def test_empty_bag_and_channels_without_messages(tmp_path: Path) -> None:
    """A bag with topics but no messages, and one with nothing at all, read back."""
    with BagWriter(tmp_path / 'empty') as writer:
        writer.add_topic('/cmd_vel', 'geometry_msgs/msg/Twist')
    reader = BagReader(tmp_path / 'empty')
    assert reader.topics() == [('/cmd_vel', 'geometry_msgs/msg/Twist', 0)]
    assert list(reader.messages()) == [] and reader.duration_ns == 0
    with BagWriter(tmp_path / 'nothing'):
        pass
    assert BagReader(tmp_path / 'nothing').topics() == []
    from rosbags.rosbag2 import Reader
    with Reader(tmp_path / 'empty') as other:
        assert [c.msgcount for c in other.connections] == [0]


def test_bytes_and_publish_time(tmp_path: Path) -> None:
    """Pre-serialized CDR bytes are stored verbatim with their publish time."""
    from rclpy.serialization import serialize_message
    data = serialize_message(make_message('geometry_msgs/msg/Twist', 3))
    with BagWriter(tmp_path / 'raw') as writer:
        writer.add_topic('/cmd_vel', 'geometry_msgs/Twist')
        writer.write('/cmd_vel', data, 5, publish_time_ns=4)
        writer.write('/cmd_vel', bytearray(data), 6)
    got = list(BagReader(tmp_path / 'raw').messages())
    assert got == [('/cmd_vel', 'geometry_msgs/msg/Twist', 5, 4, data),
                   ('/cmd_vel', 'geometry_msgs/msg/Twist', 6, 6, data)]


def test_writer_refuses_bad_use(tmp_path: Path) -> None:
    """Existing or uncreatable paths, unknown topics, wrong types: one-line BagErrors."""
    existing = tmp_path / 'exists'
    existing.mkdir()
    a_file = tmp_path / 'file'
    a_file.write_text('x')
    for path in (existing, a_file, a_file / 'below', tmp_path / '.'):
        with pytest.raises(BagError) as err:
            BagWriter(path)
        assert '\n' not in str(err.value)
    assert list(existing.iterdir()) == [] and a_file.read_text() == 'x'
    for kwargs in ({'compression': 'bz2'}, {'chunk_size': 0}, {'flush_interval_s': -1}):
        with pytest.raises(BagError):
            BagWriter(tmp_path / 'never', **kwargs)
    assert not (tmp_path / 'never').exists()
    with BagWriter(tmp_path / 'w') as writer:
        writer.add_topic('/cmd_vel', 'geometry_msgs/msg/Twist')
        writer.add_topic('/cmd_vel', 'geometry_msgs/Twist')  # same again: fine
        with pytest.raises(BagError, match='already recorded'):
            writer.add_topic('/cmd_vel', 'nav_msgs/msg/Odometry')
        with pytest.raises(BagError, match='no definition'):
            writer.add_topic('/x', 'no_such_pkg/msg/Thing')
        with pytest.raises(BagError, match='not added'):
            writer.write('/other', b'', 1)
        with pytest.raises(BagError, match='cannot be written'):
            writer.write('/cmd_vel', make_message('rosgraph_msgs/msg/Clock', 1), 1)
        with pytest.raises(BagError):
            writer.write('/cmd_vel', object(), 1)
        for bad_time in (-1, 2**64, 'soon', 1.5):
            with pytest.raises(BagError):
                writer.write('/cmd_vel', b'', bad_time)
    with pytest.raises(BagError, match='closed'):
        writer.write('/cmd_vel', b'', 1)
    writer.close()  # closing twice is harmless
    assert BagReader(tmp_path / 'w').topics() == [('/cmd_vel', 'geometry_msgs/msg/Twist', 0)]


@pytest.mark.parametrize('version', [8, 9])
@pytest.mark.parametrize('compressed', [False, True])
def test_bag_recorded_elsewhere_by_rosbags(
        tmp_path: Path, version: int, compressed: bool) -> None:
    """A bag written by rosbags' own writer (metadata v8 or v9) reads with BagReader."""
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    typestore = get_typestore(Stores.ROS2_JAZZY)
    Twist = typestore.types['geometry_msgs/msg/Twist']
    Vector3 = typestore.types['geometry_msgs/msg/Vector3']
    Time = typestore.types['builtin_interfaces/msg/Time']
    Clock = typestore.types['rosgraph_msgs/msg/Clock']
    path = tmp_path / 'elsewhere'
    writer = Writer(path, version=version, storage_plugin=StoragePlugin.MCAP)
    if compressed:
        writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    expected = []
    with writer:
        twist_conn = writer.add_connection('/cmd_vel', 'geometry_msgs/msg/Twist',
                                           typestore=typestore)
        clock_conn = writer.add_connection('/clock', 'rosgraph_msgs/msg/Clock',
                                           typestore=typestore)
        writer.add_connection('/unused', 'geometry_msgs/msg/Twist', typestore=typestore)
        for i in range(30):
            t = 10_000 + 1000 * ((i * 7) % 30)  # out of order on purpose
            twist = Twist(linear=Vector3(x=0.5 * i, y=-1.0, z=0.0),
                          angular=Vector3(x=0.0, y=0.0, z=0.1 * i))
            writer.write(twist_conn, t, typestore.serialize_cdr(twist, Twist.__msgtype__))
            writer.write(clock_conn, t + 1,
                         typestore.serialize_cdr(Clock(clock=Time(sec=i, nanosec=i)),
                                                 Clock.__msgtype__))
            expected.append((t, 0.5 * i, 0.1 * i))
    reader = BagReader(path)
    assert reader.metadata_version == version
    assert reader.topics() == [('/clock', 'rosgraph_msgs/msg/Clock', 30),
                               ('/cmd_vel', 'geometry_msgs/msg/Twist', 30),
                               ('/unused', 'geometry_msgs/msg/Twist', 0)]
    got = [(lt, m.linear.x, m.angular.z) for _, _, lt, _, m in reader.decoded(['/cmd_vel'])]
    assert got == sorted(expected)
    times = [m[2] for m in reader.messages()]
    assert times == sorted(times) and len(times) == 60
    assert reader.compression == ('zstd' if compressed else 'none')


def _plain_mcap(path: Path, *, chunked: bool, profile: str = 'ros2',
                type_name: str = 'geometry_msgs/msg/Twist') -> list[int]:
    """Write an MCAP with the mcap library only: no rosbag2 record, optional chunking."""
    from rclpy.serialization import serialize_message
    times = [5_000, 1_000, 3_000, 2_000, 4_000]
    with open(path, 'wb') as handle:
        writer = McapWriter(handle, use_chunking=chunked, compression=CompressionType.NONE)
        writer.start(profile=profile, library='test')
        schema = writer.register_schema(
            type_name, 'ros2msg', message_definition('geometry_msgs/msg/Twist').encode())
        channel = writer.register_channel('/cmd_vel', 'cdr', schema)
        writer.register_channel('/silent', 'cdr', schema)
        for i, t in enumerate(times):
            writer.add_message(channel, t, serialize_message(
                make_message('geometry_msgs/msg/Twist', i)), t)
        writer.finish()
    return times


@pytest.mark.parametrize('chunked', [True, False])
def test_foreign_mcap_without_rosbag2_record(tmp_path: Path, chunked: bool) -> None:
    """A plain ros2-profile MCAP (no rosbag2 record, chunked or not) reads, sorted."""
    path = tmp_path / 'plain.mcap'
    times = _plain_mcap(path, chunked=chunked)
    reader = BagReader(path)
    assert reader.topics() == [('/cmd_vel', 'geometry_msgs/msg/Twist', 5),
                               ('/silent', 'geometry_msgs/msg/Twist', 0)]
    assert [m[2] for m in reader.messages()] == sorted(times)
    assert [m.linear.x for *_, m in reader.decoded()] == [
        make_message('geometry_msgs/msg/Twist', times.index(t)).linear.x for t in sorted(times)]
    assert reader.ros_distro == ''


def test_v8_metadata_yaml_written_by_hand(tmp_path: Path) -> None:
    """A version-8 metadata.yaml (QoS as a string) beside an MCAP file is accepted."""
    bag = tmp_path / 'v8'
    bag.mkdir()
    _plain_mcap(bag / 'recorded.mcap', chunked=True)
    (bag / 'metadata.yaml').write_text(
        'rosbag2_bagfile_information:\n'
        '  version: 8\n'
        '  storage_identifier: mcap\n'
        '  duration:\n    nanoseconds: 4000\n'
        '  starting_time:\n    nanoseconds_since_epoch: 1000\n'
        '  message_count: 5\n'
        '  topics_with_message_count:\n'
        '    - topic_metadata:\n'
        '        name: /cmd_vel\n'
        '        type: geometry_msgs/msg/Twist\n'
        '        serialization_format: cdr\n'
        '        offered_qos_profiles: "- history: 3\\n  depth: 0\\n  reliability: 1\\n"\n'
        '        type_description_hash: RIHS01_x\n'
        '      message_count: 5\n'
        '  compression_format: ""\n'
        '  compression_mode: ""\n'
        '  relative_file_paths:\n    - recorded.mcap\n'
        '  files:\n    - path: recorded.mcap\n'
        '      starting_time:\n        nanoseconds_since_epoch: 1000\n'
        '      duration:\n        nanoseconds: 4000\n'
        '      message_count: 5\n'
        '  custom_data: ~\n'
        '  ros_distro: humble\n')
    reader = BagReader(bag)
    assert reader.metadata_version == 8 and reader.ros_distro == 'humble'
    assert reader.topics()[0] == ('/cmd_vel', 'geometry_msgs/msg/Twist', 5)
