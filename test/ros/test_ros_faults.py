"""Faults: a node dies or restarts, messages are lost or late; the base stays within its
limits, the controller says so in diagnostics, wheel_slip tells what the wheels really do.
"""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from trajectory_msgs.msg import JointTrajectory

from cob_icm_controller.core.base import BaseConfig, BaseModel
from cob_icm_controller.ros import convert
from cob_icm_controller.ros.controller_node import IcmControllerNode
from cob_icm_controller.ros.fake_base_node import FakeBaseNode
from cob_icm_controller.ros.lockstep import (
    LockstepDriver,
    controller_settled,
    spin_until,
    spin_until_idle,
)
from ros_testlib import cob3

pytestmark = pytest.mark.lockstep            # simulated time only: beside the wall_clock group

BASE = BaseConfig()
MODEL = BaseModel(BASE)
WATCH = {'wheel_commands': JointTrajectory, 'diagnostics': DiagnosticArray,
         'joint_states': JointState, 'wheel_slip': Float64, 'fake_base/odom': Odometry,
         'fake_base/diagnostics': DiagnosticArray}
MS10, MS50 = 10_000_000, 50_000_000


def diag(msg: DiagnosticArray) -> tuple[int, str, dict]:
    status = msg.status[0]
    return status.level, status.message, {kv.key: kv.value for kv in status.values}


def stamp(msg) -> int:
    return convert.stamp_ns(msg.header.stamp)


def drive(r, twist):
    """Return an each_step hook publishing ``twist`` on cmd_vel once per 50 ms."""
    def each(t_ns):
        if t_ns % MS50 == 0:
            r.tap.twist('cmd_vel', *twist)
    return each


def measured(tap, since_ns: int = -1):
    """Return (t s, WheelStates) of the joint_states stamped after ``since_ns``."""
    msgs = [m for m in tap.got['joint_states'] if stamp(m) > since_ns]
    return (np.array([stamp(m) for m in msgs]) * 1e-9,
            [convert.wheel_state(m, BASE.steer_joints, BASE.drive_joints) for m in msgs])


def assert_states_within_limits(t, states) -> None:
    steer = np.array([s.steer_rate for s in states])
    drive_rate = np.array([s.drive_rate for s in states])
    assert np.max(np.abs(steer)) <= BASE.max_steer_rate * (1 + 1e-9)
    assert np.max(np.abs(drive_rate)) <= BASE.max_drive_rate * (1 + 1e-9)
    dt = np.diff(t)[:, None]
    assert np.max(np.abs(np.diff(steer, axis=0) / dt)) <= BASE.max_steer_accel * (1 + 1e-6)
    assert np.max(np.abs(np.diff(drive_rate, axis=0) / dt)) <= BASE.max_drive_accel * (1 + 1e-6)


# -------------------------------------------------------------------- a node dies
def test_fake_base_dies_the_controller_reports_error_and_commands_rest(rig):
    r = rig(WATCH)
    r.run_for(1.5, each_step=drive(r, (0.3, 0.0, 0.1)))
    r.flush()
    t_dead = stamp(r.tap.got['joint_states'][-1])          # the last joint_states
    r.executor.remove_node(r.fake)
    r.fake.destroy_node()
    # the clock goes on (as the wall clock would): the tap publishes /clock from now on
    t = r.driver.time_ns
    each = drive(r, (0.3, 0.0, 0.1))                       # the command keeps coming
    while t < t_dead + int(1.5e9):
        each(t)
        t += MS10
        r.tap.publish('/clock', convert.clock_msg(t))
        spin_until(r.executor, lambda: r.ctrl.settled(t), 5.0, f'controller at {t}')
        spin_until_idle(r.tap_executor, 5.0)
    info = [(stamp(m), *diag(m)) for m in r.tap.got['diagnostics']]
    first_error = next(ts for ts, level, _, _ in info if level == DiagnosticStatus.ERROR)
    delay = (first_error - t_dead) * 1e-9
    print(f'base died at {t_dead * 1e-9:.3f} s; ERROR after {delay:.3f} s')
    assert 0.5 - 1e-9 <= delay <= 0.5 + 0.05 + 1e-9          # feedback_timeout (+ a cycle)
    assert all(level == DiagnosticStatus.ERROR for ts, level, _, _ in info if ts >= first_error)
    assert all(level == DiagnosticStatus.OK for ts, level, _, _ in info
               if 0.1e9 < ts < t_dead + 0.5e9)
    _, message, values = info[-1][1:]
    assert 'joint_states stale' in message and 'commanding rest' in message
    assert values['feedback_losses'] == '1'
    assert len(values['stale_joints'].split()) == 8
    # rest: the commanded rates ramp down within the limits, the steering is held
    cmds = [m.points[0] for m in r.tap.got['wheel_commands'] if stamp(m) >= first_error]
    assert len(cmds) >= 15                                   # still commanding every cycle
    steer = np.array([p.positions[:4] for p in cmds])
    rate = np.array([p.velocities[4:] for p in cmds])
    before = r.tap.got['wheel_commands'][-len(cmds) - 1].points[0]
    assert np.max(np.abs(before.velocities[4:])) > 2.0       # it was moving
    np.testing.assert_allclose(steer, np.tile(before.positions[:4], (len(cmds), 1)),
                               atol=0.02)
    all_rates = np.array([before.velocities[4:]] + [p.velocities[4:] for p in cmds])
    assert np.max(np.abs(np.diff(all_rates, axis=0))) <= BASE.max_drive_accel * 0.05 + 1e-9
    assert np.max(np.abs(rate[-1])) < 1e-3


def test_controller_dies_the_base_brakes_to_rest_within_its_limits(rig):
    r = rig(WATCH)
    r.run_for(1.5, each_step=drive(r, (0.4, 0.0, 0.0)))
    r.flush()
    t_last = stamp(r.tap.got['wheel_commands'][-1])          # the last command
    r.executor.remove_node(r.ctrl)
    r.ctrl.destroy_node()                                    # killed: no rest command
    r.driver = LockstepDriver(r.fake, [], drain=[r.executor, r.tap_executor])
    r.run_for(1.5)
    r.flush()
    t, states = measured(r.tap, since_ns=t_last - int(0.5e9))
    assert_states_within_limits(t, states)
    rate = np.array([s.drive_rate for s in states])
    speed = np.max(np.abs(rate[0]))
    assert speed > 4.0
    holding = t <= t_last * 1e-9 + 0.5                       # the base's command_timeout
    np.testing.assert_allclose(rate[holding], np.tile(rate[0], (holding.sum(), 1)), atol=1e-6)
    at_rest = t[np.argmax(np.all(np.abs(rate) < 1e-9, axis=1))]
    braking = at_rest - (t_last * 1e-9 + 0.5)
    print(f'controller died at {t_last * 1e-9:.3f} s at {speed:.2f} rad/s: rest '
          f'{at_rest - t_last * 1e-9:.3f} s later')
    assert braking == pytest.approx(speed / BASE.max_drive_accel, abs=0.021)
    assert np.all(np.abs(rate[t >= at_rest]) < 1e-9)


def test_controller_restarts_while_the_base_rolls_from_the_measured_state(rig, context):
    r = rig(WATCH)
    each = drive(r, (0.4, 0.1, 0.2))
    r.run_for(1.5, each_step=each)
    r.flush()
    r.executor.remove_node(r.ctrl)
    r.ctrl.destroy_node()
    r.driver = LockstepDriver(r.fake, [], drain=[r.executor, r.tap_executor])
    r.run_for(0.2)                                     # base rolls on its last command
    r.flush()
    t_restart = r.driver.time_ns
    ctrl = IcmControllerNode(context=context, overrides={**cob3('icm_controller'),
                                                         'use_sim_time': True})
    r.executor.add_node(ctrl)
    r.driver = LockstepDriver(r.fake, [(r.executor, controller_settled(ctrl, r.fake))],
                              drain=[r.tap_executor])
    r.driver.time_ns = t_restart
    r.ctrl = ctrl
    r.run_for(1.0, each_step=each)
    r.flush()
    new = [m for m in r.tap.got['wheel_commands'] if stamp(m) > t_restart]
    first = new[0]
    # what the new controller had measured: the joint_states just before its first cycle
    js = [m for m in r.tap.got['joint_states'] if stamp(m) <= stamp(first)][-1]
    state = convert.wheel_state(js, BASE.steer_joints, BASE.drive_joints)
    p = first.points[0]
    dt = 0.05
    steer_step = np.abs(np.array(p.positions[:4]) - state.steer_angle)
    drive_step = np.abs(np.array(p.positions[4:]) - state.drive_angle - state.drive_rate * dt)
    steer_jump = np.abs(np.array(p.velocities[:4]) - state.steer_rate)
    drive_jump = np.abs(np.array(p.velocities[4:]) - state.drive_rate)
    print(f'restart: |steer angle - measured| {steer_step.max():.2e} rad, |drive angle - '
          f'measured - rate dt| {drive_step.max():.2e} rad, rate steps {steer_jump.max():.3f} '
          f'/ {drive_jump.max():.3f} rad/s (limits {BASE.max_steer_accel * dt:g} / '
          f'{BASE.max_drive_accel * dt:g})')
    assert np.max(np.abs(state.drive_rate)) > 3.0             # it really was rolling
    assert steer_step.max() <= BASE.max_steer_accel * dt * dt + 1e-6
    assert drive_step.max() <= BASE.max_drive_accel * dt * dt + 1e-6
    assert steer_jump.max() <= BASE.max_steer_accel * dt * (1 + 1e-9)
    assert drive_jump.max() <= BASE.max_drive_accel * dt * (1 + 1e-9)
    t, states = measured(r.tap, since_ns=t_restart)
    assert_states_within_limits(t, states)
    assert {diag(m)[0] for m in r.tap.got['diagnostics'] if stamp(m) > t_restart + MS50} == {
        DiagnosticStatus.OK}


# ------------------------------------------------------------- lost and late messages
@pytest.mark.parametrize('drop, extra', [(0.3, 0.0), (0.1, 0.05), (0.0, 0.12)])
def test_lost_and_late_messages_keep_the_limits_and_slip_is_reported_honestly(
        rig, drop, extra):
    r = rig(WATCH, fake={'drop_probability': drop, 'drop_seed': 11, 'extra_delay': extra})
    truth = {}                                          # time -> the plant's real state

    def each(twist):
        hook = drive(r, twist)

        def record(t_ns):
            truth[t_ns] = r.fake.plant.state
            hook(t_ns)
        return record
    r.run_for(1.0, each_step=each((0.3, 0.0, 0.0)))
    r.run_for(1.5, each_step=each((0.0, 0.3, 0.4)))
    r.flush()
    truth[r.driver.time_ns] = r.fake.plant.state
    # the real wheels: within the limits
    times = sorted(truth)
    states = [truth[k] for k in times]
    assert_states_within_limits(np.array(times) * 1e-9, states)
    # wheel_slip and odom: what the real wheels do, every step, never lost or late
    slips = {stamp(o): s.data
             for o, s in zip(r.tap.got['fake_base/odom'], r.tap.got['wheel_slip'])}
    assert len(slips) == len(truth)
    for t_ns in times:
        s = truth[t_ns]
        _, want = MODEL.forward(s.steer_angle, s.steer_rate, s.drive_rate)
        assert slips[t_ns] == pytest.approx(float(want), abs=1e-12), t_ns
    # joint_states: the state of extra_delay ago, stamped then, some lost
    extra_ns = int(round(extra * 1e9))
    got = r.tap.got['joint_states']
    for m in got:
        s = convert.wheel_state(m, BASE.steer_joints, BASE.drive_joints)
        np.testing.assert_array_equal(s.drive_rate, truth[stamp(m)].drive_rate)
    arrived = np.array([r.tap.log_ns['joint_states'][k] - stamp(m) for k, m in enumerate(got)])
    assert set(arrived[5:]) == {extra_ns}
    fake = diag([m for m in r.tap.got['fake_base/diagnostics']][-1])[2]
    commands = r.fake.commands_received + r.fake.commands_dropped
    print(f'drop {drop}, extra_delay {extra}: {r.fake.commands_dropped}/{commands} commands '
          f'and {r.fake.joint_states_dropped}/{r.fake.steps} joint_states lost; max slip '
          f'{max(slips.values()):.4f} m/s')
    if drop:
        assert 0 < r.fake.commands_dropped / commands < 2.0 * drop      # 50 draws only
        assert 0.6 * drop < r.fake.joint_states_dropped / r.fake.steps < 1.5 * drop
        assert int(fake['commands_dropped']) > 0 and int(fake['joint_states_dropped']) > 0
    else:
        assert r.fake.commands_dropped == r.fake.joint_states_dropped == 0
    # the controller kept its feedback and the base follows the command
    assert {diag(m)[0] for m in r.tap.got['diagnostics'][5:]} == {DiagnosticStatus.OK}
    body = r.tap.got['fake_base/odom'][-1].twist.twist
    np.testing.assert_allclose([body.linear.x, body.linear.y, body.angular.z],
                               [0.0, 0.3, 0.4], atol=0.05)


def test_loss_switched_on_at_run_time_leaves_the_rolling_plant_alone(rig):
    r = rig(WATCH)
    r.run_for(1.0, each_step=drive(r, (0.3, 0.0, 0.0)))
    plant = r.fake.plant
    result = r.fake.set_parameters([Parameter('drop_probability', value=0.5)])[0]
    assert result.successful, result.reason
    assert r.fake.plant is plant                  # pending commands and motion kept
    r.run_for(1.0, each_step=drive(r, (0.3, 0.0, 0.0)))
    r.flush()
    assert 20 < r.fake.joint_states_dropped < 80 and r.fake.commands_dropped > 0
    t, states = measured(r.tap)
    assert_states_within_limits(t, states)
    rate = np.array([s.drive_rate for s in states])
    assert np.min(np.abs(rate[t > 0.8])) > 0.95 * np.max(np.abs(rate[-1]))   # no braking


def test_message_loss_is_the_same_for_the_same_seed(context):
    def losses(seed):
        fake = FakeBaseNode(context=context, external_stepping=True, overrides={
            **cob3('fake_base'), 'publish_clock': True, 'real_time_factor': 0.0,
            'drop_probability': 0.5, 'drop_seed': seed})
        out = []
        for _ in range(100):
            fake.step()
            out.append(fake.joint_states_dropped)
        fake.destroy_node()
        return out
    a, b, c = losses(3), losses(3), losses(4)
    assert a == b and a != c
    assert 30 < a[-1] < 70
