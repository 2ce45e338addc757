"""Several points per wheel_commands message: to CDR and back, into the plant."""

import numpy as np
from numpy.testing import assert_allclose
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from trajectory_msgs.msg import JointTrajectory

from cob_icm_controller.core.base import BaseConfig, WheelCommand
from cob_icm_controller.core.plant import PlantConfig, WheelModulePlant
from cob_icm_controller.ros import convert

BASE = BaseConfig()
NAMES = list(BASE.steer_joints) + list(BASE.drive_joints)


def _point(t, k):
    v = np.arange(4) * 0.01 + k * 0.1
    return WheelCommand(v, v + 1, v + 2, v + 3, v + 4, v + 5, time_from_start=t)


def _message(cmd):
    msg = JointTrajectory(joint_names=NAMES, points=convert.trajectory_points(cmd))
    return deserialize_message(serialize_message(msg), JointTrajectory)


def test_points_survive_the_message_in_order_and_by_joint_name():
    cmd = _point(0.0, 0)
    cmd.later = (_point(0.0125, 1), _point(0.025, 2))
    msg = _message(cmd)
    # another joint order in the message: the names decide
    order = [3, 0, 1, 2, 7, 4, 5, 6]
    msg.joint_names = [NAMES[i] for i in order]
    for p in msg.points:
        for field in ('positions', 'velocities', 'accelerations'):
            setattr(p, field, [getattr(p, field)[i] for i in order])
    back = convert.wheel_command(msg, BASE.steer_joints, BASE.drive_joints)
    assert back.with_accel and len(back.later) == 2
    for got, want in zip((back, *back.later), (cmd, *cmd.later)):
        assert got.time_from_start == pytest.approx(want.time_from_start, abs=1e-9)
        for field in ('steer_angle', 'steer_rate', 'steer_accel', 'drive_angle',
                      'drive_rate', 'drive_accel'):
            assert_allclose(getattr(got, field), getattr(want, field), rtol=0, atol=0)


def test_points_without_accelerations_are_cubic_and_must_ascend():
    cmd = _point(0.0, 0)
    cmd.later = (_point(0.02, 1),)
    cmd.with_accel = False
    back = convert.wheel_command(_message(cmd), BASE.steer_joints, BASE.drive_joints)
    assert not back.with_accel
    plant_msg, plant_core = (WheelModulePlant(BASE, PlantConfig()) for _ in range(2))
    plant_msg.command(back)
    plant_core.command(cmd)
    assert_allclose(plant_msg.advance(0.05).drive_rate, plant_core.advance(0.05).drive_rate,
                    rtol=0, atol=0)
    msg = _message(cmd)
    msg.points[1].time_from_start = msg.points[0].time_from_start
    with pytest.raises(convert.MessageError, match='ascend'):
        convert.wheel_command(msg, BASE.steer_joints, BASE.drive_joints)
