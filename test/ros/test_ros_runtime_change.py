"""A parameter change while the base moves: the rebuilt core carries the motion over."""

from __future__ import annotations

import numpy as np
import pytest
from rclpy.parameter import Parameter
from trajectory_msgs.msg import JointTrajectory

from ros_testlib import cob3

BASE = cob3('icm_controller')
STEER_STEP = BASE['max_steer_accel'] * 0.05          # one cycle of acceleration
DRIVE_STEP = BASE['max_drive_accel'] * 0.05


@pytest.mark.parametrize('controller, change', [
    ('sphere', Parameter('eta', value=7.0)),
    ('sphere', Parameter('sphere_k_att', value=8.0)),
    ('paper', Parameter('controller', value='sphere')),
    ('sphere', Parameter('controller', value='paper')),
    ('paper', Parameter('d_max', value=0.8)),
])
def test_change_while_moving_keeps_every_set_point_continuous(rig, controller, change):
    r = rig({'wheel_commands': JointTrajectory}, controller={'controller': controller})
    r.run_for(2.0, each_step=lambda t: r.tap.twist('cmd_vel', 0.3, 0.1, 0.4))
    before = len(r.tap.got['wheel_commands'])
    result = r.ctrl.set_parameters([change])
    assert result[0].successful, result[0].reason
    r.run_for(1.0, each_step=lambda t: r.tap.twist('cmd_vel', 0.3, 0.1, 0.4))
    r.flush()
    points = [m.points[0] for m in r.tap.got['wheel_commands'][before - 5:]]
    vel = np.array([p.velocities for p in points])
    pos = np.array([p.positions for p in points])
    steps = np.abs(np.diff(vel, axis=0))
    assert steps[:, :4].max() <= STEER_STEP * (1 + 1e-6)
    assert steps[:, 4:].max() <= DRIVE_STEP * 1.01
    # the steering angles move by what the rates say, never jump
    moved = np.abs(np.diff(pos[:, :4], axis=0))
    assert moved.max() <= 0.05 * np.abs(vel[:, :4]).max() * 1.5 + 0.05
