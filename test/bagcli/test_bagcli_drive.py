"""A bag recorded elsewhere, with TwistStamped commands, replayed onto the controller."""

from __future__ import annotations

import math
import time

import pytest

pytest.importorskip('cob_icm_controller.ros.controller_node')

from cob_icm_controller.bag.player import Player  # noqa: E402
from cob_icm_controller.core.config import load_params  # noqa: E402

SEC = 1_000_000_000


def _elsewhere_bag(path, vx: float, vy: float, seconds: float):
    """Write a bag with the independent rosbags writer: TwistStamped at 20 Hz."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore
    ts = get_typestore(Stores.ROS2_JAZZY)
    types = ts.types
    stamped = 'geometry_msgs/msg/TwistStamped'
    start = 1_700_000_000 * SEC
    with Writer(path, version=8, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection('/teleop/cmd_vel_stamped', stamped, typestore=ts)
        for k in range(int(seconds * 20)):
            t = start + k * SEC // 20
            msg = types[stamped](
                header=types['std_msgs/msg/Header'](
                    stamp=types['builtin_interfaces/msg/Time'](sec=t // SEC, nanosec=t % SEC),
                    frame_id='base_link'),
                twist=types['geometry_msgs/msg/Twist'](
                    linear=types['geometry_msgs/msg/Vector3'](x=vx, y=vy, z=0.0),
                    angular=types['geometry_msgs/msg/Vector3'](x=0.0, y=0.0, z=0.0)))
            writer.write(conn, t, ts.serialize_cdr(msg, stamped))
    return path


@pytest.mark.parametrize('vx, vy', [(0.3, 0.0), (0.0, -0.3)])
def test_replayed_teleop_bag_drives_the_base(context, executor, tmp_path, vx, vy):
    from nav_msgs.msg import Odometry
    from rclpy.node import Node

    from cob_icm_controller.ros.controller_node import IcmControllerNode
    from cob_icm_controller.ros.fake_base_node import FakeBaseNode
    bag = _elsewhere_bag(tmp_path / 'teleop', vx, vy, 2.0)
    fake = FakeBaseNode(context=context, overrides=load_params(None, 'fake_base'))
    ctrl = IcmControllerNode(context=context, overrides=load_params(None, 'icm_controller'))
    probe = Node('probe', context=context)
    poses = []
    probe.create_subscription(Odometry, 'fake_base/odom',
                              lambda m: poses.append(m.pose.pose.position), 10)
    for n in (fake, ctrl, probe):
        executor.add_node(n)
    player = Player(context, bag, remaps={'/teleop/cmd_vel_stamped': 'cmd_vel/joy'})
    executor.add_node(player.node)
    deadline = time.monotonic() + 15.0
    while not player.done:
        assert time.monotonic() < deadline, 'replay did not finish'
        wait = player.step()
        executor.spin_once(timeout_sec=0.02 if wait is None else min(wait, 0.02))

    def moved() -> float:
        return math.hypot(poses[-1].x, poses[-1].y) if poses else 0.0
    while time.monotonic() < deadline and moved() < 0.2:
        executor.spin_once(timeout_sec=0.02)
    player.close()
    assert poses, 'no odometry'
    end = poses[-1]
    moved = math.hypot(end.x, end.y)
    assert moved > 0.2                           # 2 s of 0.3 m/s, minus start-up and ramps
    # in the commanded direction once the wheels have turned (the paper's controller
    # drives rho up while the ICM is still on its way, so a strafe from rest starts with a
    # short forward arc): the second half of the path
    mid = poses[len(poses) // 2]
    dx, dy = end.x - mid.x, end.y - mid.y
    assert math.hypot(dx, dy) > 0.1
    assert (dx * vx + dy * vy) / (math.hypot(dx, dy) * math.hypot(vx, vy)) > 0.98
