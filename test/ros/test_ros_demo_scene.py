"""A demo bag carries what a viewer needs: /tf, /tf_static, robot_description, icm_markers."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from cob_icm_controller.ros.demo import run_demo


def test_demo_bag_has_tf_robot_description_and_markers_rosbags_decodes(tmp_path):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    result = run_demo('fig8', duration=3.0, out=tmp_path, fast=True, record=True)
    assert result.metrics['count_mismatch_topics'] == []
    store = get_typestore(Stores.ROS2_JAZZY)
    got: dict = {}
    with AnyReader([result.bag], default_typestore=store) as reader:
        wanted = [c for c in reader.connections if c.topic in (
            '/tf', '/tf_static', '/robot_description', '/icm_markers', '/odom')]
        for conn, _, raw in reader.messages(connections=wanted):
            got.setdefault(conn.topic, []).append(reader.deserialize(raw, conn.msgtype))
    urdf = ET.fromstring(got['/robot_description'][0].data)
    assert 'fl_caster_rotation_joint' in {j.get('name') for j in urdf.iter('joint')}
    assert len(got['/tf_static']) == 1
    tf = got['/tf']
    assert len(tf) == len(got['/odom'])                   # one per odometry message
    children = [t.child_frame_id for t in tf[-1].transforms]
    assert children[0] == 'base_link' and len(children) == 9
    # odom -> base_link in /tf is the controller's odometry of the same stamp
    odom = got['/odom'][-1]
    base = tf[-1].transforms[0]
    assert (base.header.stamp.sec, base.header.stamp.nanosec) == (
        odom.header.stamp.sec, odom.header.stamp.nanosec)
    assert base.transform.translation.x == odom.pose.pose.position.x
    assert math.hypot(base.transform.translation.x, base.transform.translation.y) > 0.3
    # the steering links turn: their yaw at the end is not the start's
    yaw = [2 * math.atan2(t.transform.rotation.z, t.transform.rotation.w)
           for t in tf[-1].transforms[1::2]]
    assert np.max(np.abs(yaw)) > 0.1
    assert got['/icm_markers'] and any(m.ns == 'keep_out' for m in got['/icm_markers'][0].markers)


def test_scene_figure_renders_a_demo_bag_and_reads_the_urdf(tmp_path):
    from cob_icm_controller.core.base import BaseConfig
    from cob_icm_controller.core.description import urdf_text
    from cob_icm_controller.scene_figure import base_from_urdf, main
    wide = BaseConfig(axes=((0.4, 0.3), (-0.4, 0.3), (-0.4, -0.3), (0.4, -0.3)),
                      wheel_offset=0.03)
    got = base_from_urdf(urdf_text(wide), BaseConfig())
    assert got.axes == wide.axes and got.wheel_offset == 0.03
    result = run_demo('fig8', duration=2.0, out=tmp_path, fast=True, record=True)
    out = tmp_path / 'scene.png'
    assert main([str(result.bag), '-o', str(out), '--at', '1.5']) == 0
    assert out.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' and out.stat().st_size > 10_000
    assert main([str(tmp_path / 'missing'), '-o', str(out)]) == 1


def test_replay_of_a_demo_bag_leaves_out_what_it_cannot_publish(tmp_path, context):
    """/tf without tf2_msgs: left out and named, the rest of the bag plays."""
    from cob_icm_controller.bag.player import Player
    pytest.importorskip('cob_icm_controller.bag.tf')
    result = run_demo('fig8', duration=1.0, out=tmp_path, fast=True, record=True)
    player = Player(context, result.bag)
    try:
        try:
            import tf2_msgs.msg  # noqa: F401
            assert player.unplayable == []
        except ImportError:
            assert player.unplayable == ['/tf', '/tf_static']
        assert {'/odom', '/robot_description', '/icm_markers'} <= set(player.routes)
    finally:
        player.close()
