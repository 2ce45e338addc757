"""In one process (lockstep on simulated time): a rate change while driving, gains the
discrete loop cannot take, JointStates that are too big, name a joint twice or stray.
"""

from __future__ import annotations

import numpy as np
import pytest
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from cob_icm_controller.core.base import BaseConfig, WheelCommand
from cob_icm_controller.core.feedback import JointFeedback
from cob_icm_controller.core.guard import DEFAULT_LAG, MAX_STEP, OutputGuard
from cob_icm_controller.ros import convert
from cob_icm_controller.ros.controller_node import IcmControllerNode
from cob_icm_controller.ros.cycle_log import guard_command
from cob_icm_controller.ros.params import ParameterError
from cob_icm_controller.ros.watch import SourceLock
from ros_testlib import cob3

BASE = cob3('icm_controller')
WATCH = {'wheel_commands': JointTrajectory, 'joint_states': JointState}
UNSTABLE = {'k_p': 10000.0, 'virtual_mass': 0.001, 'v_max': 1000.0}


def steps_from_measured(tap, since: int) -> float:
    """Return the largest |drive rate command - last measured drive rate| after ``since``."""
    js_t = np.array([convert.stamp_ns(m.header.stamp) for m in tap.got['joint_states']])
    worst = 0.0
    for msg in tap.got['wheel_commands'][since:]:
        t = convert.stamp_ns(msg.header.stamp)
        k = np.searchsorted(js_t, t, side='right') - 1
        measured = np.array(tap.got['joint_states'][k].velocity[4:])
        worst = max(worst, float(np.max(np.abs(np.array(msg.points[0].velocities[4:])
                                                - measured))))
    return worst


def test_a_slow_rate_set_while_driving_never_steps_the_braked_wheels(rig):
    r = rig(WATCH, controller={'controller': 'sphere'})
    def drive(t):
        r.tap.twist('cmd_vel', 0.6, 0.0, 0.0)

    r.run_for(2.0, each_step=drive)
    r.flush()
    n = len(r.tap.got['wheel_commands'])
    result = r.ctrl.set_parameters([Parameter('rate_hz', value=0.2)])
    assert result[0].successful, result[0].reason
    r.run_for(12.0, each_step=drive)
    r.flush()
    later = r.tap.got['wheel_commands'][n:]
    assert len(later) >= 2                                  # cycles 5 s apart
    worst = steps_from_measured(r.tap, n)
    print(f'{len(later)} commands at 0.2 Hz; largest step from the measured drive rates '
          f'{worst:.3f} rad/s')
    assert worst <= BASE['max_drive_accel'] * (MAX_STEP + DEFAULT_LAG) + 1e-9


def test_gains_the_discrete_loop_cannot_take_are_refused_with_the_reason(rig, context):
    with pytest.raises(ParameterError, match='k_nu'):
        IcmControllerNode(context=context, overrides={**BASE, **UNSTABLE})
    r = rig(WATCH)
    r.run_for(0.5, each_step=lambda t: r.tap.twist('cmd_vel', 0.3, 0.0, 0.0))
    result = r.ctrl.set_parameters([Parameter('virtual_mass', value=0.001)])
    assert not result[0].successful
    assert 'virtual_mass' in result[0].reason and 'cycle' in result[0].reason
    result = r.ctrl.set_parameters([Parameter('rate_hz', value=0.1)])
    assert not result[0].successful and 'k_nu' in result[0].reason
    assert r.ctrl.settings.rate_hz == 20.0


def test_a_joint_named_twice_is_refused_with_its_name(rig):
    r = rig(WATCH)
    r.run_for(0.3)
    before = r.ctrl.rejected_joint_states
    names = list(BASE['steer_joints']) + list(BASE['drive_joints'])
    twice = JointState(name=names + [names[0]], position=[0.0] * 8 + [1.0])
    r.tap.publish('joint_states', twice)
    r.run_for(0.1)
    assert r.ctrl.rejected_joint_states == before + 1
    assert r.ctrl.feedback.position[0] != 1.0


def test_the_joint_state_reader_refuses_oversized_and_doubled_messages_cheaply():
    read = convert.JointStateReader()
    big = JointState(name=[f'j{i}' for i in range(20_000)], position=[0.0] * 20_000)
    with pytest.raises(convert.MessageError, match='not read'):
        read(serialize_message(big))
    with pytest.raises(convert.MessageError, match="'a' appears twice"):
        read(serialize_message(JointState(name=['a', 'b', 'a'], position=[0.0] * 3)))
    names, position, _ = read(serialize_message(JointState(name=['a', 'b'],
                                                           position=[1.0, 2.0])))
    assert names == ('a', 'b') and list(position) == [1.0, 2.0]


def test_the_source_lock_follows_the_first_source_until_it_falls_silent():
    lock = SourceLock(timeout_ns=500_000_000)
    assert lock.accept('/a@h:1', 0)
    assert not lock.accept('/a@h:2', 50_000_000)             # same name, other process
    assert lock.accept('/a@h:1', 100_000_000)
    assert lock.refused == 1 and lock.refused_source == '/a@h:2'
    assert not lock.accept('/b@h:3', 600_000_000)            # 0.5 s after /a@h:1: still
    assert lock.accept('/b@h:3', 600_000_001)                # silent longer: let go
    assert lock.source == '/b@h:3' and not lock.accept('/a@h:1', 650_000_000)


@pytest.mark.parametrize('stamped', [False, True], ids=['unstamped', 'wall_clock_stamp'])
def test_one_stray_joint_state_is_refused_and_the_base_drives_on(rig, stamped):
    """A single JointState of the wheel joints far from their state (a driver's glitch):
    refused and counted, not taken as the measurement, and no stop for it.  Also when it is
    stamped on the wall clock, years ahead of the base's simulated time (a
    joint_state_publisher without use_sim_time): a later stamp widens the bound only within
    a few seconds of the node clock.
    """
    r = rig(WATCH)

    def drive(t):
        r.tap.twist('cmd_vel', 0.6, 0.0, 0.0)

    r.run_for(3.0, each_step=drive)
    r.flush()
    names = list(BASE['steer_joints']) + list(BASE['drive_joints'])
    n = len(r.tap.got['wheel_commands'])
    stray = JointState(name=names, position=[0.0] * 8)
    if stamped:
        stray.header.stamp = convert.time_msg(1_797_500_000 * 10**9)     # December 2026
    r.tap.publish('joint_states', stray)
    r.run_for(2.0, each_step=drive)
    r.flush()
    assert r.ctrl.feedback.disagreeing == 1 and r.ctrl.restarts == 0
    rates = [min(np.abs(m.points[0].velocities[4:])) for m in r.tap.got['wheel_commands'][n:]]
    assert len(rates) >= 35 and min(rates) > 7.0          # driving at 8 rad/s throughout


def test_drive_limits_lowered_while_driving_fast_are_no_dispute(rig):
    """A base publishing joint_states at 10 Hz drives at 12 rad/s; max_drive_rate and
    max_drive_accel are lowered at run time (a slow mode).  The wheels brake to the new
    rate limit at the base's own deceleration: the one base's states, none refused, no
    rest commanded, the base drives on at the new limit.
    """
    r = rig(WATCH, fake={'rate_hz': 10.0})

    def drive(t):
        r.tap.twist('cmd_vel', 0.9, 0.0, 0.0)

    r.run_for(2.0, each_step=drive)
    assert min(r.fake.plant.state.drive_rate) > 11.0
    result = r.ctrl.set_parameters([Parameter('max_drive_rate', value=4.0),
                                    Parameter('max_drive_accel', value=5.0)])
    assert result[0].successful, result[0].reason
    r.run_for(3.0, each_step=drive)
    r.flush()
    assert r.ctrl.feedback.disagreeing == 0 and r.ctrl.restarts == 0
    last = r.tap.got['wheel_commands'][-10:]
    assert min(min(np.abs(m.points[0].velocities[4:])) for m in last) > 3.9


def test_commands_of_several_points_name_the_controller_to_the_base(rig):
    """The tempo controller publishes several points a cycle, a rest command one point: both
    carry the controller's name in the header, so the base follows one source and takes
    the rest command too.
    """
    r = rig(WATCH, controller={'controller': 'tempo'})
    r.run_for(1.0, each_step=lambda t: r.tap.twist('cmd_vel', 0.6, 0.0, 0.0))
    assert r.ctrl.publish_rest()
    r.run_for(0.05)
    r.flush()
    got = r.tap.got['wheel_commands']
    assert {len(m.points) for m in got} >= {1, 6}
    assert {m.header.frame_id for m in got} == {r.ctrl.source_id}
    assert r.fake._source_lock.refused == 0


def test_a_measurement_old_on_the_node_clock_bounds_no_command_however_new_on_the_wall():
    """Simulated time ten times faster than the wall: 0.5 s of it pass in 50 ms of wall."""
    base = BaseConfig()
    n = base.n_wheels
    # the core asks for the drives at 3 rad/s still; the base had them at 3 rad/s
    raw = WheelCommand(np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n),
                       np.full(n, 3.0), np.zeros(n))
    for now_ns, fresh_expected in ((1_050_000_000, True), (1_500_000_000, False)):
        feedback = JointFeedback(base.steer_joints, base.drive_joints)
        feedback.update_values(tuple(feedback.names), [0.0] * 2 * n, [0.0] * n + [3.0] * n,
                               now_ns=1_000_000_000)       # on the wall clock: just now
        guard = OutputGuard(base, 0.05)
        _, _, fresh = guard_command(guard, raw, feedback, feedback.state(), now_ns, None)
        assert fresh == fresh_expected, now_ns
