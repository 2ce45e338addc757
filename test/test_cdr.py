"""The CDR module against rclpy's serializer and rosbags: read, write, patch, TFMessage."""

from __future__ import annotations

import json
import math
from pathlib import Path
import struct

from hypothesis import given, settings, strategies as st
import pytest

from cob_icm_controller import cdr

_floats = st.floats(allow_nan=False, width=64)
_text = st.text(st.characters(blacklist_characters='\x00', blacklist_categories=['Cs']),
                max_size=12)

#: tf2_msgs/msg/TFMessage's RIHS01 hash as rosidl computes it for Jazzy (a value published
#: beside a Rust port of the message; geometry2's json is not installed from PyPI)
TF_MESSAGE_HASH = 'RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087'


def _rclpy_bytes(message: object) -> bytes:
    """Return rclpy's serialization of a message."""
    from rclpy.serialization import serialize_message
    return bytes(serialize_message(message))


def test_padding_counts_from_the_end_of_the_header() -> None:
    """Offset 4 is aligned for every size; 5 needs 3 to a uint32 and 7 to a double."""
    assert [cdr.padding(4, s) for s in (1, 2, 4, 8)] == [0, 0, 0, 0]
    assert [cdr.padding(5, s) for s in (1, 2, 4, 8)] == [0, 1, 3, 7]
    assert cdr.padding(12, 8) == 0 and cdr.padding(8, 8) == 4


@settings(max_examples=40, deadline=None, derandomize=True)
@given(names=st.lists(_text, max_size=4), position=st.lists(_floats, max_size=5),
       velocity=st.lists(_floats, max_size=3), frame=_text, sec=st.integers(-2**31, 2**31 - 1))
def test_joint_state_read_write(names, position, velocity, frame, sec) -> None:
    """decode/encode/read_joint_state agree with rclpy, and encode gives rclpy's bytes."""
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState
    msg = JointState(name=names, position=position, velocity=velocity)
    msg.header.frame_id = frame
    msg.header.stamp.sec = sec
    raw = _rclpy_bytes(msg)
    values = cdr.decode('sensor_msgs/msg/JointState', raw)
    assert values['name'] == names and values['header']['frame_id'] == frame
    assert values['position'] == position and values['velocity'] == velocity
    assert values['header']['stamp']['sec'] == sec and values['effort'] == []
    written = cdr.encode('sensor_msgs/msg/JointState', values)
    assert written == cdr.clean(JointState, raw)
    assert deserialize_message(written, JointState) == msg
    cache: dict = {}
    for _ in range(2):                              # the second read takes cached names
        got = cdr.read_joint_state(raw, cache)
        assert got == (tuple(names), tuple(position), tuple(velocity))


@settings(max_examples=30, deadline=None, derandomize=True)
@given(points=st.lists(st.tuples(st.lists(_floats, max_size=3), st.integers(0, 2**31 - 1)),
                       max_size=3), names=st.lists(_text, max_size=3))
def test_trajectory_encode_equals_rclpy(points, names) -> None:
    """Nested sequences of messages: the written bytes are rclpy's, cleaned."""
    from builtin_interfaces.msg import Duration
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
    msg = JointTrajectory(joint_names=names, points=[
        JointTrajectoryPoint(positions=p, time_from_start=Duration(sec=s)) for p, s in points])
    raw = _rclpy_bytes(msg)
    values = cdr.decode(JointTrajectory, raw)
    assert cdr.encode(JointTrajectory, values) == cdr.clean(JointTrajectory, raw)
    assert [p['positions'] for p in values['points']] == [p for p, _ in points]


def test_decode_refuses_bytes_that_are_no_message() -> None:
    """Short, headerless or cut bytes: CdrError (one line), never an IndexError."""
    from sensor_msgs.msg import JointState
    raw = _rclpy_bytes(JointState(name=['a', 'b'], position=[1.0, 2.0]))
    for bad in (b'', b'\x01\x02', b'\x00\x03\x00\x00' + raw[4:], raw[:len(raw) // 2]):
        with pytest.raises(cdr.CdrError):
            cdr.decode(JointState, bad)
    with pytest.raises(cdr.CdrError):
        cdr.read_joint_state(raw[:20], {})
    with pytest.raises(cdr.CdrError, match='needs 36 values'):
        cdr.encode('nav_msgs/msg/Odometry', {'pose': {'covariance': [0.0]}})


def test_patch_in_place_at_field_offsets() -> None:
    """Values packed at the offsets field_offsets gives read back in rclpy as packed."""
    from rclpy.serialization import deserialize_message
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
    n = 8
    msg = JointTrajectory(joint_names=[f'j{i}' for i in range(n)],
                          points=[JointTrajectoryPoint(positions=[0.0] * n,
                                                       velocities=[0.0] * n)])
    buf = bytearray(cdr.clean(msg, _rclpy_bytes(msg)))
    stamp, positions, velocities = cdr.field_offsets(msg, buf, [
        ('header', 'stamp', 'sec'), ('points', 0, 'positions'), ('points', 0, 'velocities')])
    struct.pack_into('<iI', buf, stamp, 1_700_000_000, 123)
    struct.pack_into(f'<{n}d', buf, positions, *[0.5 * i for i in range(n)])
    struct.pack_into(f'<{n}d', buf, velocities, *[-float(i) for i in range(n)])
    back = deserialize_message(bytes(buf), JointTrajectory)
    assert (back.header.stamp.sec, back.header.stamp.nanosec) == (1_700_000_000, 123)
    assert list(back.points[0].positions) == [0.5 * i for i in range(n)]
    assert list(back.points[0].velocities) == [-float(i) for i in range(n)]


@pytest.mark.parametrize('type_name', [
    'geometry_msgs/msg/TransformStamped', 'nav_msgs/msg/Odometry', 'std_msgs/msg/Empty',
    'sensor_msgs/msg/JointState', 'diagnostic_msgs/msg/DiagnosticArray'])
def test_type_hash_equals_the_installed_one(type_name: str) -> None:
    """The hash computed from the description is rosidl's, as installed beside the .msg."""
    package, _, name = type_name.split('/')
    share = cdr.package_share_directory(package)
    assert share is not None
    installed = json.loads((share / 'msg' / f'{name}.json').read_text())['type_hashes'][0]
    assert installed['type_name'] == type_name
    assert cdr.type_hash(type_name) == installed['hash_string']


def test_tf_message_description_and_hash() -> None:
    """TFMessage: one field, its five referenced types sorted, rosidl's known hash."""
    description = cdr.type_description('tf2_msgs/msg/TFMessage')
    assert [f['name'] for f in description['type_description']['fields']] == ['transforms']
    assert description['type_description']['fields'][0]['type'] == {
        'type_id': 145, 'capacity': 0, 'string_capacity': 0,
        'nested_type_name': 'geometry_msgs/msg/TransformStamped'}
    assert [d['type_name'] for d in description['referenced_type_descriptions']] == [
        'builtin_interfaces/msg/Time', 'geometry_msgs/msg/Quaternion',
        'geometry_msgs/msg/Transform', 'geometry_msgs/msg/TransformStamped',
        'geometry_msgs/msg/Vector3', 'std_msgs/msg/Header']
    assert cdr.type_hash('tf2_msgs/msg/TFMessage') == TF_MESSAGE_HASH


def _transform(i: int) -> dict:
    """Return one TransformStamped as nested values."""
    return {'header': {'stamp': {'sec': 100 + i, 'nanosec': 7 * i}, 'frame_id': 'odom'},
            'child_frame_id': f'link_{i}',
            'transform': {'translation': {'x': 0.1 * i, 'y': -0.2 * i, 'z': 0.0},
                          'rotation': {'x': 0.0, 'y': 0.0, 'z': math.sin(0.1 * i),
                                       'w': math.cos(0.1 * i)}}}


def test_tf_bag_reads_in_rosbags(tmp_path: Path) -> None:
    """A bag with /tf written from values: rosbags finds the type and decodes the transforms."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    from cob_icm_controller.bag import BagReader, BagWriter, message_definition, type_hash
    bag = tmp_path / 'tf'
    with BagWriter(bag) as writer:
        writer.add_topic('/tf', 'tf2_msgs/msg/TFMessage')
        for k in range(3):
            data = cdr.encode('tf2_msgs/msg/TFMessage',
                              {'transforms': [_transform(k), _transform(k + 10)]})
            writer.write('/tf', data, 1_000 + k)
    text = message_definition('tf2_msgs/msg/TFMessage')
    assert text.startswith('geometry_msgs/TransformStamped[] transforms\n\n' + '=' * 80
                           + '\nMSG: geometry_msgs/TransformStamped\n')
    for dep in ('std_msgs/Header', 'builtin_interfaces/Time', 'geometry_msgs/Transform',
                'geometry_msgs/Vector3', 'geometry_msgs/Quaternion'):
        assert f'\nMSG: {dep}\n' in text
    assert type_hash('tf2_msgs/msg/TFMessage') == TF_MESSAGE_HASH
    info = BagReader(bag).topic_info()
    assert [(t.name, t.type, t.count, t.type_hash) for t in info] == [
        ('/tf', 'tf2_msgs/msg/TFMessage', 3, TF_MESSAGE_HASH)]
    store = get_typestore(Stores.ROS2_JAZZY)
    with Reader(bag) as reader:
        got = [store.deserialize_cdr(raw, conn.msgtype)
               for conn, _, raw in reader.messages()]
        assert [c.digest for c in reader.connections] == [TF_MESSAGE_HASH]
    assert len(got) == 3
    for k, message in enumerate(got):
        first, second = message.transforms
        assert first.child_frame_id == f'link_{k}' and second.child_frame_id == f'link_{k + 10}'
        assert first.header.stamp.sec == 100 + k and first.header.frame_id == 'odom'
        assert first.transform.translation.x == pytest.approx(0.1 * k)
        assert second.transform.rotation.w == pytest.approx(math.cos(0.1 * (k + 10)))
        assert cdr.decode('tf2_msgs/msg/TFMessage', store.serialize_cdr(
            message, 'tf2_msgs/msg/TFMessage'))['transforms'][0]['child_frame_id'] == f'link_{k}'


def test_read_stamp_of_a_stamped_message() -> None:
    """header.stamp straight after the encapsulation: rclpy's bytes; other bytes give None."""
    from geometry_msgs.msg import Vector3Stamped
    msg = Vector3Stamped()
    msg.header.stamp.sec, msg.header.stamp.nanosec = 1_700_000_000, 999_999_999
    msg.header.frame_id = 'odom'
    raw = _rclpy_bytes(msg)
    assert cdr.read_stamp(raw) == 1_700_000_000 * 10**9 + 999_999_999
    assert cdr.read_stamp(raw[:11]) is None
    padded = raw[:2] + b'\x00\x03' + raw[4:] + b'\x00' * 3      # options: 3 bytes appended
    assert cdr.read_stamp(padded) == 1_700_000_000 * 10**9 + 999_999_999
    assert cdr.read_stamp(b'\x00\x00\x00\x00' + raw[4:]) is None     # big-endian header
