"""fake_base: commands mapped by joint name, limits, command timeout, odometry, /clock."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from cob_icm_controller.core.base import BaseConfig
from cob_icm_controller.ros import convert
from cob_icm_controller.ros.fake_base_node import FakeBaseNode, integrate_pose
from ros_testlib import Tap, cob3, wait_for

BASE = BaseConfig()
JOINTS = list(BASE.steer_joints) + list(BASE.drive_joints)
WATCH = {'joint_states': JointState, 'wheel_slip': Float64}


def trajectory(names, positions, velocities, accelerations=()) -> JointTrajectory:
    msg = JointTrajectory(joint_names=list(names))
    msg.points = [JointTrajectoryPoint(positions=list(map(float, positions)),
                                       velocities=list(map(float, velocities)),
                                       accelerations=list(map(float, accelerations)))]
    return msg


def states(tap: Tap):
    return [convert.wheel_state(m, BASE.steer_joints, BASE.drive_joints)
            for m in tap.got['joint_states']]


def test_integrate_pose_follows_the_arc_of_a_constant_twist():
    # quarter circle of radius 2/pi: v = 1 m/s, omega = pi/2 rad/s for 1 s, by hand
    np.testing.assert_allclose(integrate_pose(np.zeros(3), np.array([1.0, 0.0, math.pi / 2]),
                                              1.0), [2 / math.pi, 2 / math.pi, math.pi / 2])
    # sideways in a frame turned by 90 degrees moves along -x
    np.testing.assert_allclose(integrate_pose(np.array([1.0, 2.0, math.pi / 2]),
                                              np.array([0.0, 0.5, 0.0]), 2.0),
                               [0.0, 2.0, math.pi / 2], atol=1e-12)
    # a full circle in many small steps comes back
    pose = np.zeros(3)
    for _ in range(1000):
        pose = integrate_pose(pose, np.array([0.3, 0.1, 2 * math.pi / 10.0]), 0.01)
    np.testing.assert_allclose(pose, [0.0, 0.0, 0.0], atol=1e-9)


@pytest.mark.lockstep
def test_commands_are_mapped_by_joint_name_and_bad_ones_refused(rig):
    r = rig(WATCH, with_controller=False)
    drive = np.array([1.0, 2.0, 3.0, 4.0])
    names = JOINTS[::-1]                                 # drive joints first, reversed
    positions = np.concatenate([np.zeros(4), np.zeros(4)])[::-1]
    velocities = np.concatenate([np.zeros(4), drive])[::-1]
    bad = [trajectory(JOINTS[:7], [0.0] * 7, [9.0] * 7),                   # joint missing
           trajectory(JOINTS, [0.0] * 8, [9.0] * 7),                       # wrong length
           trajectory(JOINTS + JOINTS[:1], [0.0] * 9, [9.0] * 9),          # joint twice
           JointTrajectory(joint_names=JOINTS),                             # no point
           trajectory(JOINTS, [0.0] * 8, [math.inf] + [0.0] * 7)]           # not finite

    def each(t_ns):
        r.tap.publish('wheel_commands', trajectory(names, positions, velocities))
        if t_ns == 0:
            for msg in bad:
                r.tap.publish('wheel_commands', msg)
    r.run_for(0.5, each_step=each)
    r.flush()
    assert r.fake.commands_refused == len(bad)
    final = states(r.tap)[-1]
    np.testing.assert_allclose(final.drive_rate, drive)       # each rate on its own joint
    np.testing.assert_allclose(final.steer_rate, 0.0)


@pytest.mark.lockstep
def test_wheels_stop_within_limits_when_commands_stop(rig):
    r = rig(WATCH, with_controller=False)
    cmd = trajectory(JOINTS, [0.0] * 8, [0.0] * 4 + [10.0] * 4)
    r.run_for(1.0, each_step=lambda t: r.tap.publish('wheel_commands', cmd))
    t_last = r.driver.time_ns - 10_000_000               # the last command was given here
    r.run_for(1.5)
    r.flush()
    t = np.array([convert.stamp_ns(m.header.stamp) for m in r.tap.got['joint_states']]) * 1e-9
    rate = np.array([s.drive_rate for s in states(r.tap)])
    accel = np.diff(rate, axis=0) / np.diff(t)[:, None]
    assert np.max(np.abs(accel)) <= BASE.max_drive_accel * (1 + 1e-9)       # 20 rad/s^2
    timeout = 0.5
    holding = (t > 0.6) & (t <= t_last * 1e-9 + timeout)
    np.testing.assert_allclose(rate[holding], 10.0)
    # brakes at the limit: 10 rad/s at 20 rad/s^2 takes 0.5 s after the timeout
    after = t > t_last * 1e-9
    stopped = t[after][np.argmax(np.all(np.abs(rate[after]) < 1e-9, axis=1))]
    assert stopped == pytest.approx(t_last * 1e-9 + timeout + 0.5, abs=0.021)


@pytest.mark.lockstep
def test_rate_limits_are_enforced(rig):
    r = rig(WATCH, with_controller=False)

    def each(t_ns):                  # a consistent trajectory far beyond the limits
        angle = 100.0 * t_ns * 1e-9
        r.tap.publish('wheel_commands', trajectory(JOINTS, [angle] * 4 + [-angle] * 4,
                                                   [100.0] * 4 + [-100.0] * 4))
    r.run_for(2.0, each_step=each)
    r.flush()
    final = states(r.tap)[-1]
    np.testing.assert_allclose(final.steer_rate, BASE.max_steer_rate)
    np.testing.assert_allclose(final.drive_rate, -BASE.max_drive_rate)


@pytest.mark.parametrize('factor', [0.5, 4.0])
def test_publishes_clock_paced_by_the_real_time_factor(context, executor, factor):
    fake = FakeBaseNode(context=context, overrides={**cob3('fake_base'), 'publish_clock': True,
                                                    'real_time_factor': factor})
    tap = Tap(context, {'/clock': Clock, 'joint_states': JointState}, use_sim_time=False)
    executor.add_node(fake)
    executor.add_node(tap)
    wait_for(executor, lambda: len(tap.got['/clock']) >= 1, what='first /clock')
    wall0, sim0 = time.monotonic(), fake.sim_time_ns
    sim_s = 2.0 if factor > 1.0 else 1.0
    wait_for(executor, lambda: fake.sim_time_ns - sim0 >= sim_s * 1e9, timeout=10.0,
             what=f'{sim_s} s of simulated time')
    ratio = (fake.sim_time_ns - sim0) * 1e-9 / (time.monotonic() - wall0)
    # never ahead of the factor; at half real time (50 steps a second) it keeps up on any
    # machine, at four times a loaded one may fall behind
    assert ratio < 1.1 * factor
    if factor < 1.0:
        assert ratio > 0.8 * factor
    clocks = np.array([convert.stamp_ns(m.clock) for m in tap.got['/clock']])
    assert set(np.diff(clocks)) == {10_000_000}               # steps of 1 / rate_hz
    js = [convert.stamp_ns(m.header.stamp) for m in tap.got['joint_states']]
    assert js[:len(clocks)] == clocks[:len(js)].tolist()      # states stamped on the clock


def test_as_fast_as_possible_without_a_real_time_factor(context, executor):
    fake = FakeBaseNode(context=context, overrides={**cob3('fake_base'), 'publish_clock': True,
                                                    'real_time_factor': 0.0})
    executor.add_node(fake)
    wall0 = time.monotonic()
    wait_for(executor, lambda: fake.sim_time_ns >= 2_000_000_000, timeout=10.0,
             what='2 s of simulated time')
    assert time.monotonic() - wall0 < 2.0
