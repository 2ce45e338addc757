"""icm_controller on real topics, with fake_base in lockstep on simulated time."""

from __future__ import annotations

import math
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Twist, TwistStamped, Vector3Stamped
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from cob_icm_controller.core.base import BaseConfig, BaseModel
from cob_icm_controller.ros import convert
from cob_icm_controller.ros.controller_node import IcmControllerNode
from ros_testlib import Tap, cob3, wait_for

WATCH = {'wheel_commands': JointTrajectory, 'icm_state': Vector3Stamped,
         'icm_target': Vector3Stamped, 'cmd_vel_active': TwistStamped,
         'diagnostics': DiagnosticArray, 'fake_base/odom': Odometry}
BASE = BaseConfig()
JOINTS = list(BASE.steer_joints) + list(BASE.drive_joints)
MS50 = 50_000_000


def stamps(msgs) -> list[int]:
    return [convert.stamp_ns(m.header.stamp) for m in msgs]


def diag(msg: DiagnosticArray) -> tuple[int, str, dict]:
    status = msg.status[0]
    return status.level, status.message, {kv.key: kv.value for kv in status.values}


def every_cycle(tap: Tap, commands: dict):
    """Return an each_step hook publishing {topic: twist} once per 50 ms of simulated time."""
    def publish(t_ns: int) -> None:
        if t_ns % MS50 == 0:
            for topic, twist in list(commands.items()):
                tap.twist(topic, *twist)
    return publish


@pytest.mark.lockstep
@pytest.mark.parametrize('rate_hz', [20.0, 12.5])
def test_set_points_come_at_the_configured_rate_counted_on_simulated_time(rig, rate_hz):
    r = rig(WATCH, controller={'rate_hz': rate_hz})
    r.run_for(2.0)
    r.flush()
    period = round(1e9 / rate_hz)
    expected = [period * k for k in range(1, int(2.0 * rate_hz) + 1)]
    for topic in ('wheel_commands', 'icm_state', 'icm_target', 'cmd_vel_active', 'diagnostics'):
        assert stamps(r.tap.got[topic]) == expected, topic
    cmd = r.tap.got['wheel_commands'][0]
    assert list(cmd.joint_names) == JOINTS
    assert len(cmd.points) == 1
    point = cmd.points[0]
    assert len(point.positions) == len(point.velocities) == len(point.accelerations) == 8


@pytest.mark.lockstep
def test_rate_change_at_runtime_takes_effect_on_the_next_cycles(rig):
    r = rig(WATCH)
    r.run_for(0.5)
    assert r.ctrl.set_parameters([Parameter('rate_hz', value=10.0)])[0].successful
    r.run_for(1.0)
    r.flush()
    gaps = np.diff(stamps(r.tap.got['wheel_commands']))
    assert set(gaps[:9]) == {MS50}
    assert set(gaps[-9:]) == {2 * MS50}


def test_waits_for_joint_states_then_starts_from_them_without_a_jump(context, executor):
    """On the wall clock: no command before joint_states, the first one at the measured angles."""
    ctrl = IcmControllerNode(context=context, overrides=cob3('icm_controller'))
    tap = Tap(context, WATCH, use_sim_time=False)
    executor.add_node(ctrl)
    executor.add_node(tap)
    wait_for(executor, lambda: len(tap.got['diagnostics']) >= 3, what='three cycles')
    assert tap.got['wheel_commands'] == []
    level, message, _ = diag(tap.got['diagnostics'][-1])
    assert level == DiagnosticStatus.WARN and 'waiting for joint_states' in message

    model = BaseModel(BASE)
    u = model.axis_direction(1.2, 0.5)                  # wheels set for some ICM, one reversed
    steer = np.arctan2(u[:, 1], u[:, 0]) + np.array([0.0, np.pi, 0.0, 0.0])
    drive = np.array([3.0, -1.0, 0.5, 12.0])
    msg = JointState(name=JOINTS[::-1])                # any joint order
    msg.position = np.concatenate([steer, drive])[::-1].tolist()
    msg.velocity = [0.0] * 8
    tap.publish('joint_states', msg)
    wait_for(executor, lambda: len(tap.got['wheel_commands']) >= 5, what='five commands')
    for cmd in tap.got['wheel_commands']:
        point = cmd.points[0]
        np.testing.assert_allclose(point.positions[:4], steer, atol=1e-3)
        np.testing.assert_allclose(point.positions[4:], drive, atol=1e-9)
        assert np.max(np.abs(point.velocities)) < 0.05
    level, message, _ = diag(tap.got['diagnostics'][-1])
    assert level == DiagnosticStatus.OK


@pytest.mark.lockstep
def test_starts_from_non_zero_measured_angles_of_the_fake_base(rig):
    model = BaseModel(BASE)
    u = model.axis_direction(-2.0, -0.9)
    steer = np.arctan2(u[:, 1], u[:, 0])
    r = rig(WATCH, fake={'initial_steer_angles': steer.tolist()})
    commands = {}
    r.run_for(0.5, each_step=every_cycle(r.tap, commands))
    commands['cmd_vel'] = (0.2, 0.0, 0.0)
    r.run_for(1.5, each_step=every_cycle(r.tap, commands))
    r.flush()
    positions = np.array([c.points[0].positions[:4] for c in r.tap.got['wheel_commands']])
    rates = np.array([c.points[0].velocities[:4] for c in r.tap.got['wheel_commands']])
    np.testing.assert_allclose(positions[:10], np.tile(steer, (10, 1)), atol=1e-3)
    # no jump later either: never more per cycle than the steering rate limit allows
    assert np.max(np.abs(np.diff(positions, axis=0))) <= BASE.max_steer_rate * 0.05
    assert np.max(np.abs(rates)) <= BASE.max_steer_rate
    assert np.max(np.abs(positions[-1] - steer)) > 0.1       # and it did steer to the command


@pytest.mark.lockstep
def test_highest_priority_fresh_source_wins_and_each_times_out_in_turn(rig):
    r = rig(WATCH)
    twists = {'cmd_vel/joy': (0.1, 0.0, 0.0), 'cmd_vel/arm': (0.0, 0.1, 0.0),
              'cmd_vel/nav': (-0.1, 0.0, 0.0), 'cmd_vel': (0.0, -0.1, 0.2)}
    commands = dict(twists)
    stopped = {}
    for topic in twists:                         # joy, arm, nav, cmd_vel: stop one by one
        r.run_for(1.0, each_step=every_cycle(r.tap, commands))
        del commands[topic]
        stopped[topic] = r.driver.time_ns        # last message received at this time
    r.run_for(1.5, each_step=every_cycle(r.tap, commands))
    r.flush()
    active = [diag(m)[2]['active_source'] for m in r.tap.got['diagnostics']]
    cycle = stamps(r.tap.got['diagnostics'])
    timeout = int(0.5e9)
    for k, (topic, twist) in enumerate(twists.items()):
        begin = stopped[list(twists)[k - 1]] + timeout if k else 0
        window = [a for a, t in zip(active, cycle) if begin <= t < stopped[topic] + timeout]
        assert window and set(window) == {topic}, topic
        # the tracked command is that source's Twist
        tracked = [m.twist for m, t in zip(r.tap.got['cmd_vel_active'], cycle)
                   if begin <= t < stopped[topic] + timeout]
        np.testing.assert_allclose([tracked[-1].linear.x, tracked[-1].linear.y,
                                    tracked[-1].angular.z], twist, atol=1e-12)
    after = [a for a, t in zip(active, cycle) if t >= stopped['cmd_vel'] + timeout]
    assert after and set(after) == {''}
    last = r.tap.got['cmd_vel_active'][-1].twist
    assert (last.linear.x, last.linear.y, last.angular.z) == (0.0, 0.0, 0.0)


@pytest.mark.lockstep
def test_ramps_down_to_rest_within_limits_after_the_command_timeout(rig):
    r = rig(WATCH)
    commands = {'cmd_vel': (0.3, 0.3, 0.2)}      # diagonal and turning: phi, theta not 0
    rho_d = math.sqrt(0.3 ** 2 + 0.3 ** 2 + (0.2 * BASE.d_max) ** 2)      # eq 3
    r.run_for(2.5, each_step=every_cycle(r.tap, commands))
    commands.clear()
    t_stop = r.driver.time_ns
    r.run_for(2.0, each_step=every_cycle(r.tap, commands))
    r.flush()
    t = np.array(stamps(r.tap.got['icm_state']))
    rho = np.array([m.vector.x for m in r.tap.got['icm_state']])
    timeout = int(0.5e9)
    before = (t >= t_stop - int(0.5e9)) & (t < t_stop + timeout)
    np.testing.assert_allclose(rho[before], rho_d, atol=1e-4)  # still driving until the timeout
    # the first cycle after the timeout starts the ramp, none before
    first = int(np.argmax((rho < rho_d - 1e-3) & (t > t_stop)))
    assert t_stop + timeout <= t[first] <= t_stop + timeout + MS50
    # then the rho loop's law, by hand: rho -= min(rho_accel_max, rho_gain * rho) * dt,
    # i.e. linear at 1 m/s^2 (the limit) down to 0.125 m/s, then a proportional tail
    expected = [rho[first - 1]]
    for _ in range(first, len(rho)):
        new = expected[-1] - min(1.0, 8.0 * expected[-1]) * 0.05
        expected.append(0.0 if new <= 0.005 else new)     # the last 5 mm/s in one step
    np.testing.assert_allclose(rho[first:], expected[1:], rtol=1e-9, atol=1e-9)
    assert rho[-1] == 0.0                                       # at rest, not creeping
    assert np.min(np.diff(rho[first:])) >= -0.05 * (1 + 1e-9)   # within rho_accel_max
    cmds = [c for c in r.tap.got['wheel_commands'] if convert.stamp_ns(c.header.stamp) > t_stop]
    steer = np.array([c.points[0].positions[:4] for c in cmds])
    accel = np.array([c.points[0].accelerations[4:] for c in cmds])
    # the wheels keep their angles (the ICM only closes the last of its error to the held
    # phi, theta; stopping along (0, 0) instead would swing them by half a radian)
    np.testing.assert_allclose(steer, np.tile(steer[0], (len(steer), 1)), atol=0.01)
    assert np.max(np.abs(accel)) <= BASE.max_drive_accel
    assert np.max(np.abs(cmds[-1].points[0].velocities)) < 1e-4
    odom = r.tap.got['fake_base/odom'][-1].twist.twist
    assert math.hypot(odom.linear.x, odom.linear.y) < 1e-5


@pytest.mark.parametrize('twist, direction', [
    ((0.3, 0.0, 0.0), 'forward'), ((0.0, 0.3, 0.0), 'strafe left'),
    ((0.0, 0.0, 0.6), 'rotate in place'), ((-0.2, -0.2, 0.0), 'diagonal back right')])
@pytest.mark.lockstep
def test_odometry_moves_the_way_the_command_says(rig, twist, direction):
    r = rig(WATCH)
    commands = {'cmd_vel/nav': twist}
    r.run_for(1.5, each_step=every_cycle(r.tap, commands))     # wheels steer, rho ramps up
    r.flush()
    start = convert.odometry_pose(r.tap.got['fake_base/odom'][-1])
    r.run_for(1.5, each_step=every_cycle(r.tap, commands))
    r.flush()
    end = convert.odometry_pose(r.tap.got['fake_base/odom'][-1])
    yaw = start[2]
    c, s = math.cos(yaw), math.sin(yaw)
    moved = end - start
    along = np.array([c * moved[0] + s * moved[1], -s * moved[0] + c * moved[1]])  # body frame
    # within a few per cent: the ICM is still closing the last of its error
    if twist[2] == 0.0:
        np.testing.assert_allclose(along, np.array(twist[:2]) * 1.5, atol=0.02)
        assert abs(moved[2]) < 1e-3
    else:
        assert np.hypot(*moved[:2]) < 0.02                     # in place
        assert moved[2] == pytest.approx(twist[2] * 1.5, abs=0.02)
    body = r.tap.got['fake_base/odom'][-1].twist.twist
    np.testing.assert_allclose([body.linear.x, body.linear.y, body.angular.z], twist,
                               atol=5e-3)


def test_non_finite_twist_is_refused_whole_counted_and_logged_at_most_once_a_second(rig,
                                                                                    capfd):
    r = rig(WATCH)
    bad = Twist()
    bad.linear.x, bad.angular.x = 0.4, math.nan           # an unused field, still refused

    def each(t_ns):
        if t_ns % MS50 == 0:
            r.tap.twist('cmd_vel', 0.2, 0.0, 0.0)
            r.tap.publish('cmd_vel/joy', bad)
    wall = time.monotonic()
    r.run_for(2.0, each_step=each)
    wall = time.monotonic() - wall
    r.flush()
    _, _, values = diag(r.tap.got['diagnostics'][-1])
    assert values['active_source'] == 'cmd_vel'
    assert int(values['rejected_twists']) == 40
    assert r.tap.got['cmd_vel_active'][-1].twist.linear.x == pytest.approx(0.2)
    logged = capfd.readouterr().err.count('cmd_vel/joy: refused Twist with a non-finite field')
    assert 1 <= logged <= 1 + math.ceil(wall)


@pytest.mark.lockstep
def test_stale_joint_states_are_reported_in_diagnostics(rig):
    # the controller listens on a relay the test feeds from the fake base, then cuts
    r = rig({**WATCH, 'joint_states': JointState},
            controller={'feedback_timeout': 0.3},
            controller_options={'cli_args': ['--ros-args', '-r',
                                             'joint_states:=joint_states_relay']})
    relay = {'on': True}

    def each(t_ns):
        got = r.tap.got['joint_states']
        if relay['on'] and got:
            r.tap.publish('joint_states_relay', got[-1])
    r.run_for(1.0, each_step=each)
    relay['on'] = False
    t_cut = r.driver.time_ns
    r.run_for(1.0, each_step=each)
    relay['on'] = True
    t_back = r.driver.time_ns
    r.run_for(0.5, each_step=each)
    r.flush()
    for msg, t in zip(r.tap.got['diagnostics'], stamps(r.tap.got['diagnostics'])):
        level, message, values = diag(msg)
        age = float(values['feedback_age'])
        if 0.1e9 < t < t_cut:
            assert level == DiagnosticStatus.OK and age <= 0.05, (t, message)
        elif t_cut + 0.35e9 < t <= t_back:
            assert level == DiagnosticStatus.ERROR and 'joint_states stale' in message, t
            assert age > 0.3
        elif t > t_back + 0.1e9:
            assert level == DiagnosticStatus.OK, (t, message)


def test_close_ramps_the_base_to_rest_within_limits(rig):
    r = rig(WATCH)
    r.run_for(1.0, each_step=every_cycle(r.tap, {'cmd_vel': (0.3, 0.1, 0.2)}))
    r.flush()
    n = len(r.tap.got['wheel_commands'])
    moving = r.tap.got['wheel_commands'][-1].points[0]
    assert np.max(np.abs(moving.velocities[4:])) > 1.0
    # on the system clock (a real base) close() ramps at rate_hz on the wall clock; the tap
    # takes the ramp meanwhile (on simulated time only the rest command goes out)
    assert r.ctrl.set_parameters([Parameter('use_sim_time', value=False)])[0].successful
    import threading
    closing = threading.Thread(target=r.ctrl.close)
    closing.start()
    deadline = time.monotonic() + 10.0
    while closing.is_alive():
        assert time.monotonic() < deadline, 'close() did not return'
        r.tap_executor.spin_once(timeout_sec=0.01)
    closing.join()
    r.flush()
    points = [m.points[0] for m in r.tap.got['wheel_commands'][n - 1:]]
    rest = points[-1]
    assert list(rest.velocities) == [0.0] * 8
    assert list(rest.accelerations) == [0.0] * 8
    assert len(points) > 3                              # a ramp, not a single step
    vel = np.array([p.velocities for p in points])
    steps = np.abs(np.diff(vel, axis=0))
    assert steps[:, 4:].max() <= BASE.max_drive_accel * 0.05 * (1 + 1e-6)
    assert steps[:, :4].max() <= BASE.max_steer_accel * 0.05 * (1 + 1e-6)
    # the steering finishes its turn smoothly: angles move by what the rates say
    pos = np.array([p.positions for p in points])[:, :4]
    rate = np.maximum(np.abs(vel[:-1, :4]), np.abs(vel[1:, :4]))
    assert np.all(np.abs(np.diff(pos, axis=0)) <= rate * 0.05 * 1.05 + 1e-6)


@pytest.mark.lockstep
def test_a_second_call_of_the_same_cycle_is_refused_and_counted(rig):
    """An executor's late call of a cycle already run (EventsExecutor + TimerKeeper under a
    flood) must not step the core twice: no second command, counted in diagnostics.
    """
    r = rig(WATCH)
    r.tap.twist('cmd_vel', 0.5, 0.0, 0.0)
    r.run_for(0.5)
    r.flush()
    before = len(r.tap.got['wheel_commands'])
    r.ctrl._on_cycle()                  # the timer's callback once more, at the same time
    r.flush()
    assert len(r.tap.got['wheel_commands']) == before
    assert r.ctrl.early_cycles == 1
    r.run_for(0.2)                      # and the next cycles come as before
    r.flush()
    got = stamps(r.tap.got['wheel_commands'])
    assert len(got) == before + 4 and set(np.diff(got)) == {MS50}
    assert diag(r.tap.got['diagnostics'][-1])[2]['early_cycles'] == '1'
