"""TFMessage in bags without tf2_msgs: CDR, schema text and hash, read back by rosbags."""

import copy
import hashlib
import json
from pathlib import Path
import sys

import numpy as np
import pytest

from cob_icm_controller import cdr
from cob_icm_controller.bag.schema import definition_and_encoding, type_hash
from cob_icm_controller.bag.tf import TF_TYPE, TfRecorder, tf_message_cdr
from cob_icm_controller.bag.writer import BagWriter
from cob_icm_controller.core.base import BaseConfig
from cob_icm_controller.core.frames import joint_transforms

SHARE = Path(sys.prefix) / 'share'
#: tf2_msgs/msg/TFMessage's RIHS01 hash, as rosidl computes it for the Jazzy package
TF_MESSAGE_HASH = 'RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087'
#: tf2_msgs/msg/TFMessage.msg as Jazzy ships it
TF_MESSAGE_MSG = 'geometry_msgs/TransformStamped[] transforms\n'


def rihs01(description: dict) -> str:
    """Hash a type description as rosidl does (default values dropped, JSON, sha256)."""
    d = copy.deepcopy(description)
    for td in [d['type_description']] + d['referenced_type_descriptions']:
        for f in td['fields']:
            f.pop('default_value', None)
    text = json.dumps(d, separators=(', ', ': '), sort_keys=False)
    return 'RIHS01_' + hashlib.sha256(text.encode()).hexdigest()


def test_the_hash_method_reproduces_a_shipped_sequence_type() -> None:
    data = json.loads((SHARE / 'visualization_msgs/msg/MarkerArray.json').read_text())
    assert rihs01(data['type_description_msg']) == data['type_hashes'][0]['hash_string']


def test_tf_message_hash_is_derived_from_transform_stamped() -> None:
    ts = json.loads((SHARE / 'geometry_msgs/msg/TransformStamped.json').read_text())
    desc = ts['type_description_msg']
    refs = sorted([desc['type_description']] + desc['referenced_type_descriptions'],
                  key=lambda t: t['type_name'])
    tf = {'type_description': {'type_name': TF_TYPE, 'fields': [{
        'name': 'transforms', 'type': {
            'type_id': 145, 'capacity': 0, 'string_capacity': 0,   # unbounded sequence
            'nested_type_name': 'geometry_msgs/msg/TransformStamped'},
        'default_value': ''}]}, 'referenced_type_descriptions': refs}
    assert rihs01(tf) == TF_MESSAGE_HASH == type_hash(TF_TYPE) == cdr.type_hash(TF_TYPE)


def test_schema_text_is_built_like_any_other() -> None:
    text, encoding = definition_and_encoding(TF_TYPE)
    assert encoding == 'ros2msg'
    assert cdr.EMBEDDED_MSG[TF_TYPE] == TF_MESSAGE_MSG
    assert text.startswith(TF_MESSAGE_MSG + '\n' + '=' * 80
                           + '\nMSG: geometry_msgs/TransformStamped\n')
    ts, _ = definition_and_encoding('geometry_msgs/msg/TransformStamped')
    assert text.endswith(ts)
    assert 'MSG: geometry_msgs/Quaternion' in text


def test_bag_with_tf_reads_back_with_rosbags(tmp_path) -> None:
    from nav_msgs.msg import Odometry
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    from sensor_msgs.msg import JointState

    base = BaseConfig()
    with BagWriter(tmp_path / 'bag') as bag:
        tf = TfRecorder(bag, base)
        odom = Odometry()
        odom.header.frame_id, odom.child_frame_id = 'odom', 'base_link'
        odom.header.stamp.sec, odom.header.stamp.nanosec = 3, 250
        odom.pose.pose.position.x, odom.pose.pose.position.y = 1.5, -0.25
        odom.pose.pose.orientation.z, odom.pose.pose.orientation.w = 0.6, 0.8
        tf.record('/odom', odom, 3_000_000_250)                 # no joints yet: base only
        js = JointState()
        js.header.stamp.sec = 4
        js.name = list(base.steer_joints) + list(base.drive_joints)
        js.position = [0.1, 0.2, 0.3, 0.4, 1.0, 2.0, 3.0, 4.0]
        tf.record('/joint_states', js, 4_000_000_000)
        partial = JointState(name=js.name[:3], position=js.position[:3])
        tf.record('/joint_states', partial, 4_050_000_000)       # partial: links kept
        tf.record('/odom', odom, 4_100_000_000)
    store = get_typestore(Stores.ROS2_JAZZY)
    with AnyReader([tmp_path / 'bag'], default_typestore=store) as reader:
        got = [(c.topic, reader.deserialize(raw, c.msgtype))
               for c, _, raw in reader.messages()]
        conns = {c.topic: c for c in reader.connections}
    assert conns['/tf'].msgtype == TF_TYPE
    assert [t for t, _ in got] == ['/tf_static', '/tf', '/tf']
    first = got[1][1].transforms[0]
    assert (first.header.frame_id, first.child_frame_id) == ('odom', 'base_link')
    assert (first.header.stamp.sec, first.header.stamp.nanosec) == (3, 250)
    assert (first.transform.translation.x, first.transform.translation.y) == (1.5, -0.25)
    assert (first.transform.rotation.z, first.transform.rotation.w) == (0.6, 0.8)
    assert len(got[1][1].transforms) == 1
    links = got[2][1].transforms[1:]
    assert got[2][1].transforms[0].child_frame_id == 'base_link'
    want = joint_transforms(base, [0.1, 0.2, 0.3, 0.4], [1.0, 2.0, 3.0, 4.0])
    assert [(t.header.frame_id, t.child_frame_id) for t in links] == [w[:2] for w in want]
    for t, w in zip(links, want):
        r = t.transform.rotation
        np.testing.assert_allclose([r.x, r.y, r.z, r.w], w[3])
        v = t.transform.translation
        np.testing.assert_allclose([v.x, v.y, v.z], w[2])
    assert got[0][1].transforms[0].child_frame_id == 'base_body_link'


@pytest.mark.parametrize('frames', [('a', 'bc'), ('odom', 'base_link'), ('', 'xyz1234')])
def test_cdr_alignment_for_any_frame_name_lengths(frames) -> None:
    """Several transforms with odd-length names: rosbags decodes each exactly."""
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    transforms = [(frames[0], frames[1] * (k + 1), (k, 2.0, 3.0), (0.0, 0.0, 0.0, 1.0))
                  for k in range(3)]
    msg = store.deserialize_cdr(tf_message_cdr(7_000_000_001, transforms), TF_TYPE)
    assert [t.child_frame_id for t in msg.transforms] == [frames[1] * (k + 1) for k in range(3)]
    assert [t.transform.translation.x for t in msg.transforms] == [0.0, 1.0, 2.0]
    assert msg.transforms[2].header.stamp.nanosec == 1


@pytest.mark.parametrize('frames', [('a', 'bc'), ('odom', 'base_link'), ('', 'xyz1234')])
def test_tf_bytes_are_the_bytes_rosbags_writes(frames) -> None:
    """The same message serialized by rosbags: the same bytes, padding and length."""
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    types = store.types
    transforms = [(frames[0], frames[1] * (k + 1), (k, 2.5, -3.0), (0.1, 0.2, 0.3, 0.9))
                  for k in range(3)]
    sec, nanosec = 7, 1
    msg = types[TF_TYPE](transforms=[types['geometry_msgs/msg/TransformStamped'](
        header=types['std_msgs/msg/Header'](
            stamp=types['builtin_interfaces/msg/Time'](sec=sec, nanosec=nanosec),
            frame_id=parent),
        child_frame_id=child,
        transform=types['geometry_msgs/msg/Transform'](
            translation=types['geometry_msgs/msg/Vector3'](*map(float, xyz)),
            rotation=types['geometry_msgs/msg/Quaternion'](*quat)))
        for parent, child, xyz, quat in transforms])
    assert tf_message_cdr(7_000_000_001, transforms) == bytes(store.serialize_cdr(msg, TF_TYPE))


def test_tf_message_hash_agrees_with_rosbags() -> None:
    from rosbags.typesys import Stores, get_typestore
    assert get_typestore(Stores.ROS2_JAZZY).hash_rihs01(TF_TYPE) == TF_MESSAGE_HASH


def test_live_recorder_writes_tf_from_odom_and_joint_states(tmp_path) -> None:
    """The live Recorder with the LiveTf hook: /tf in the bag, decoded by rosbags."""
    import time

    from nav_msgs.msg import Odometry
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    from sensor_msgs.msg import JointState

    from cob_icm_controller.bag.recorder import Recorder
    from cob_icm_controller.bag.tf import LiveTf

    ctx = Context()
    rclpy.init(args=[], context=ctx)
    try:
        base = BaseConfig()
        live = LiveTf(base)
        recorder = Recorder(ctx, tmp_path / 'live', ['odom', 'joint_states'], on_message=live)
        assert live.attach(recorder._writer)
        node = Node('publisher', context=ctx)
        odom_pub = node.create_publisher(Odometry, 'odom', 10)
        joint_pub = node.create_publisher(JointState, 'joint_states', 10)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        ex.add_node(recorder.node)
        recorder.start()
        js = JointState(name=list(base.steer_joints) + list(base.drive_joints),
                        position=[0.5] * 8)
        odom = Odometry()
        odom.header.frame_id, odom.child_frame_id = 'odom', 'base_link'
        odom.pose.pose.position.x = 2.0
        deadline = time.monotonic() + 10.0
        while live.tf.written < 3:
            assert time.monotonic() < deadline, 'no /tf written'
            joint_pub.publish(js)
            odom_pub.publish(odom)
            ex.spin_once(timeout_sec=0.05)
        recorder.close()
        ex.shutdown(timeout_sec=0.1)
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
    store = get_typestore(Stores.ROS2_JAZZY)
    with AnyReader([tmp_path / 'live'], default_typestore=store) as reader:
        tf = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages()
              if c.topic == '/tf']
    assert len(tf) >= 3
    assert tf[-1].transforms[0].transform.translation.x == 2.0
    assert len(tf[-1].transforms) == 9          # base_link and the eight links
