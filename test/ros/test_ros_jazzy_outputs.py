"""icm_controller's odometry, robot description, markers and forward-command output."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray, String
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import Marker, MarkerArray

from cob_icm_controller.core.base import BaseConfig
from cob_icm_controller.core.icm import icm_to_twist
from cob_icm_controller.core.scenarios import make_scenario
from cob_icm_controller.ros import convert
from ros_testlib import wait_for

BASE = BaseConfig()
MS50 = 50_000_000


def fig8_driver(tap, topic: str = 'cmd_vel'):
    """Return an each_step hook publishing the fig8 sequence as Twists every 50 ms."""
    scene = make_scenario('fig8')

    def publish(t_ns: int) -> None:
        if t_ns % MS50 == 0:
            rho, phi, theta = scene.target(t_ns * 1e-9)
            tap.twist(topic, *icm_to_twist(rho, phi, theta, BASE.d_max).tolist())
    return publish


def test_controller_odometry_agrees_with_the_fake_base_over_fig8(rig):
    r = rig({'odom': Odometry, 'fake_base/odom': Odometry})
    r.run_for(10.0, fig8_driver(r.tap))
    r.flush()
    truth = {convert.stamp_ns(m.header.stamp): m for m in r.tap.got['fake_base/odom']}
    odom = r.tap.got['odom']
    assert len(odom) >= 190                        # one per cycle, 20 Hz
    worst = worst_yaw = 0.0
    for msg in odom:
        assert (msg.header.frame_id, msg.child_frame_id) == ('odom', 'base_link')
        ref = truth[convert.stamp_ns(msg.header.stamp)]
        a, b = convert.odometry_pose(msg), convert.odometry_pose(ref)
        worst = max(worst, math.hypot(a[0] - b[0], a[1] - b[1]))
        worst_yaw = max(worst_yaw, abs(math.remainder(a[2] - b[2], math.tau)))
    path = np.array([convert.odometry_pose(m)[:2] for m in odom])
    assert np.linalg.norm(np.diff(path, axis=0), axis=1).sum() > 3.0    # the way travelled
    assert worst < 1e-3 and worst_yaw < 1e-3, (worst, worst_yaw)
    # the covariances: the pose's grows with the way travelled, the twist's is positive
    cov = odom[-1].pose.covariance
    assert cov[0] > odom[5].pose.covariance[0] > 0.0
    assert odom[-1].twist.covariance[35] > 0.0


def test_robot_description_is_latched_and_names_the_joints(rig, executor, context):
    rig({})
    from rclpy.node import Node
    late = Node('late_listener', context=context)       # subscribes after publication
    got = []
    qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
    late.create_subscription(String, 'robot_description', got.append, qos)
    executor.add_node(late)
    wait_for(executor, lambda: got, 5.0, 'robot_description')
    robot = ET.fromstring(got[0].data)
    joints = {j.get('name') for j in robot.iter('joint')}
    assert set(BASE.steer_joints) | set(BASE.drive_joints) <= joints
    late.destroy_node()


def test_markers_show_icm_wheels_keep_out_and_command(rig):
    from geometry_msgs.msg import Vector3Stamped
    r = rig({'icm_markers': MarkerArray, 'icm_state': Vector3Stamped})
    r.run_for(1.5, lambda t: r.tap.twist('cmd_vel', 0.3, 0.0, 0.5) if t % MS50 == 0 else None)
    r.flush()
    arrays = r.tap.got['icm_markers']
    last = arrays[-1]
    fixed = [k for k, a in enumerate(arrays) if any(m.ns == 'keep_out' for m in a.markers)]
    assert fixed == list(range(0, len(arrays), 20))    # the fixed markers once a second
    by_ns: dict = {}
    for m in last.markers + arrays[fixed[-1]].markers:
        by_ns.setdefault(m.ns, []).append(m)
        assert m.header.frame_id == 'base_link'
    assert len(by_ns['contact_velocity']) == 8           # last + the last fixed one's
    assert len(by_ns['keep_out']) == 8 and len(by_ns['singular_points']) == 4
    icm = by_ns['icm'][0]
    assert icm.action == Marker.ADD
    # the controlled ICM of the same cycle: rho, phi, theta -> the point d_max / tan(theta)
    # to the left of the direction of travel (turning left at 0.5 rad/s with 0.3 m/s
    # forward puts it near 0.6 m to the left)
    state = {convert.stamp_ns(m.header.stamp): m.vector for m in r.tap.got['icm_state']}
    v = state[convert.stamp_ns(last.markers[0].header.stamp)]
    distance = BASE.d_max / math.tan(v.z)
    np.testing.assert_allclose([icm.pose.position.x, icm.pose.position.y],
                               [-distance * math.sin(v.y), distance * math.cos(v.y)], atol=1e-9)
    assert icm.pose.position.y == pytest.approx(0.6, abs=0.1)
    cmd = by_ns['command'][0]
    twist = icm_to_twist(v.x, v.y, v.z, BASE.d_max)
    assert cmd.points[1].x == pytest.approx(0.5 * twist[0], abs=1e-9)
    # a wheel's contact velocity is perpendicular to the line from the ICM to its contact point
    for arrow in by_ns['contact_velocity'][:4]:
        p, q = arrow.points
        v = np.array([q.x - p.x, q.y - p.y])
        lever = np.array([p.x - icm.pose.position.x, p.y - icm.pose.position.y])
        assert abs(v @ lever) < 0.01 * np.linalg.norm(v) * np.linalg.norm(lever)


def test_forward_output_closes_the_loop(rig):
    r = rig({'steer_controller/commands': Float64MultiArray,
             'drive_controller/commands': Float64MultiArray,
             'wheel_commands': JointTrajectory, 'fake_base/odom': Odometry},
            controller={'output': 'forward'})
    r.run_for(3.0, lambda t: r.tap.twist('cmd_vel', 0.0, 0.3, 0.0) if t % MS50 == 0 else None)
    r.flush()
    assert not r.tap.got['wheel_commands']
    steer = r.tap.got['steer_controller/commands']
    drive = r.tap.got['drive_controller/commands']
    assert len(steer) == len(drive) >= 55
    np.testing.assert_allclose(steer[-1].data, [math.pi / 2] * 4, atol=0.02)   # sideways
    np.testing.assert_allclose(drive[-1].data, [0.3 / BASE.wheel_radius] * 4, rtol=0.02)
    body = r.tap.got['fake_base/odom'][-1].twist.twist
    assert body.linear.y == pytest.approx(0.3, abs=0.01)
    assert abs(body.linear.x) < 0.01 and abs(body.angular.z) < 0.01
    assert r.fake.commands_received >= 55 and r.fake.commands_refused == 0


def test_forward_commands_of_the_wrong_length_are_refused(rig):
    r = rig({}, with_controller=False)
    r.tap.publish('steer_controller/commands', Float64MultiArray(data=[0.0, 0.0]))
    r.tap.publish('drive_controller/commands', Float64MultiArray(data=[1.0, 1.0, 1.0, 1.0]))
    r.tap.publish('drive_controller/commands', Float64MultiArray(data=[1.0, math.nan, 1.0, 1.0]))
    for _ in range(10):
        r.step()
    assert r.fake.commands_refused == 2
    assert 'non-finite' in r.fake.last_refusal
    assert r.fake.commands_received == 0        # no steering angles yet: nothing commanded


def test_unknown_output_stops_the_node_with_one_line(context):
    from cob_icm_controller.ros.controller_node import IcmControllerNode
    from cob_icm_controller.ros.params import ParameterError
    with pytest.raises(ParameterError, match='output'):
        IcmControllerNode(context=context, overrides={'output': 'effort'})
