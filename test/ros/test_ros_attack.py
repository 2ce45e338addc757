"""Attacks from outside on the one-controller-per-base rule in ros2_control's forward form:
two icm_controller processes writing forward commands to one fake_base, and a trajectory
and a forward controller at once; signals during foxglove_view's start-up.  Own
ROS_DOMAIN_ID, discovery on localhost only.
"""

from __future__ import annotations

import signal
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import numpy as np
import pytest
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from ros_testlib import CONFIG, domain_tap, output, wait_for

pytestmark = pytest.mark.multiprocess
ERROR = DiagnosticStatus.ERROR
PARAMS = ('--ros-args', '--params-file', str(CONFIG))
FORWARD = ('-p', 'output:=forward')


@pytest.fixture
def watch(domain):
    """Yield (executor, tap) watching forward commands, joint states and diagnostics."""
    topics = {'drive_controller/commands': Float64MultiArray, 'joint_states': JointState,
              'diagnostics': DiagnosticArray, 'fake_base/diagnostics': DiagnosticArray}
    with domain_tap(domain, topics) as (_, executor, tap):
        yield executor, tap


def statuses(tap, topic: str, name: str):
    """Return (level, message, values) of every status called ``name`` on ``topic``."""
    return [(s.level, s.message, {kv.key: kv.value for kv in s.values})
            for msg in tap.got[topic] for s in msg.status if s.name == name]


def base_errors(tap):
    return [(m, v) for level, m, v in statuses(tap, 'fake_base/diagnostics',
                                               '/fake_base: wheel modules') if level == ERROR]


def start_driving(executor, tap, processes, *controller_args):  # noqa: F811
    """Start fake_base and a forward controller driving straight ahead at 0.5 m/s."""
    processes('icm_controller', *PARAMS, *FORWARD, *controller_args)
    processes('fake_base', *PARAMS)
    tap.create_timer(0.05, lambda: tap.twist('cmd_vel/nav', 0.5, 0.0, 0.0))
    wait_for(executor, lambda: tap.got['joint_states']
             and tap.got['joint_states'][-1].velocity[4] > 5.0, timeout=30.0,
             what='the base driving')


def test_a_second_forward_controller_is_refused_by_the_base(watch, processes):  # noqa: F811
    executor, tap = watch
    start_driving(executor, tap, processes)
    n = len(tap.got['joint_states'])
    # a second controller in forward mode, told to go backwards
    second = processes('icm_controller', *PARAMS, *FORWARD, '-r', '__node:=icm_b',
                       '-r', 'cmd_vel/nav:=cmd_vel/back')
    tap.create_timer(0.05, lambda: tap.twist('cmd_vel/back', -0.5, 0.0, 0.0))
    wait_for(executor, lambda: base_errors(tap), timeout=20.0, what='fake_base at ERROR')
    message, values = base_errors(tap)[0]
    print(f'fake_base: {message}')
    assert 'steer_controller/commands' in message or 'drive_controller/commands' in message
    assert '/icm_b@' in message and '/icm_controller@' in message
    assert int(values['second_source_refused']) > 0
    wait_for(executor, lambda: len(tap.got['joint_states']) > n + 300, timeout=20.0,
             what='3 s of joint_states with both controllers')
    # the base kept following the first: straight ahead, never swept round by the other
    steer = np.array([m.position[:4] for m in tap.got['joint_states'][n:]])
    drive = np.array([m.velocity[4:] for m in tap.got['joint_states'][n:]])
    print(f'with two forward controllers: steering {steer.min():.3f}..{steer.max():.3f} '
          f'rad, drive {drive.min():.2f}..{drive.max():.2f} rad/s')
    assert np.max(np.abs(steer)) < 0.05
    # never backwards (the second one's wish); how fast depends on the machine's load
    # (a stalled controller lets the base's watchdog brake)
    assert drive.min() >= 0.0
    assert 'Traceback' not in output(second)


def test_a_trajectory_controller_beside_a_forward_one_is_an_error_for_both(
        watch, processes):  # noqa: F811
    executor, tap = watch
    start_driving(executor, tap, processes)
    processes('icm_controller', *PARAMS, '-r', '__node:=icm_traj')
    wait_for(executor, lambda: any(
        level == ERROR and 'steer_controller/commands' in message for level, message, _ in
        statuses(tap, 'diagnostics', '/icm_traj: ICM control')), timeout=20.0,
        what='the trajectory controller at ERROR about the forward commands')
    wait_for(executor, lambda: any('wheel_commands of a second source' in m
                                   for m, _ in base_errors(tap)), timeout=10.0,
             what="fake_base refusing the trajectory controller's wheel_commands")
    # the forward controller says it too (each watches its own outputs, once a second)
    wait_for(executor, lambda: any(
        level == ERROR and 'another controller' in message for level, message, _ in
        statuses(tap, 'diagnostics', '/icm_controller: ICM control')), timeout=10.0,
        what='the forward controller at ERROR about the other one')


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_foxglove_view_ends_on_a_signal_during_start_up_without_a_traceback(
        domain, processes, sig):  # noqa: F811
    # the moment of the signal (while rclpy and the Foxglove SDK are still importing) is
    # what the test is about: a fixed delay, not a condition to wait for
    proc = processes('foxglove_view', *PARAMS, '-p', 'port:=0')
    time.sleep(0.6)
    proc.send_signal(sig)
    proc.wait(timeout=20.0)
    text = output(proc)
    assert 'Traceback' not in text and 'KeyboardInterrupt' not in text, text
    assert proc.returncode == 0, text
