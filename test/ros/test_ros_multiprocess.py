"""Separate processes: icm_controller and fake_base from their console scripts, driven by
Twist from this test's process; teleop_keyboard on a pseudo-terminal.  Own ROS_DOMAIN_ID,
discovery on localhost only.
"""

from __future__ import annotations

import fcntl
import os
from pathlib import Path
import pty
import select
import signal
import sys
import termios
import time

from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
import pytest
from trajectory_msgs.msg import JointTrajectory

from cob_icm_controller.ros import convert
from ros_testlib import CONFIG, domain_tap, output, wait_for

pytestmark = pytest.mark.multiprocess
BIN = Path(sys.executable).parent


@pytest.fixture
def local(domain):
    """Yield (context, executor, tap) of this process on the test's domain."""
    with domain_tap(domain, {'fake_base/odom': Odometry, 'wheel_commands': JointTrajectory,
                             'cmd_vel/joy': Twist}) as (ctx, executor, tap):
        yield ctx, executor, tap


def stop(proc, executor, timeout: float = 10.0) -> int:
    """Send SIGINT (Ctrl-C) and spin until the process is gone; return its exit status."""
    proc.send_signal(signal.SIGINT)
    wait_for(executor, lambda: proc.poll() is not None, timeout, f'{proc.args[0]} to exit')
    return proc.returncode


def test_controller_and_fake_base_processes_follow_twist_from_a_third(local, processes):
    ctx, executor, tap = local
    controller = processes('icm_controller', '--ros-args', '--params-file', str(CONFIG))
    fake = processes('fake_base', '--ros-args', '--params-file', str(CONFIG))
    drive = tap.create_timer(0.05, lambda: tap.twist('cmd_vel/nav', 0.3, 0.0, 0.0))
    wait_for(executor, lambda: tap.got['fake_base/odom']
             and convert.odometry_pose(tap.got['fake_base/odom'][-1])[0] > 0.3, timeout=30.0,
             what='odom x > 0.3 m')
    x, y, yaw = convert.odometry_pose(tap.got['fake_base/odom'][-1])
    assert abs(y) < 0.01 and abs(yaw) < 0.01                # straight ahead, as commanded
    body = tap.got['fake_base/odom'][-1].twist.twist
    assert body.linear.x > 0.15 and abs(body.linear.y) < 0.01
    assert tap.got['fake_base/odom'][-1].header.frame_id == 'odom'
    assert tap.got['fake_base/odom'][-1].child_frame_id == 'base_link'

    tap.destroy_timer(drive)
    n = len(tap.got['wheel_commands'])
    status = stop(controller, executor)                     # Ctrl-C: rest, then exit
    assert status == 0, output(controller)
    last = tap.got['wheel_commands'][n:][-1].points[0]
    assert list(last.velocities) == [0.0] * 8
    assert stop(fake, executor) == 0
    for proc in (controller, fake):
        assert 'Traceback' not in output(proc)


def _controlling_terminal() -> None:
    """In the child, after setsid: make its stdin (the pty) its controlling terminal."""
    fcntl.ioctl(0, termios.TIOCSCTTY, 0)


@pytest.mark.parametrize('ending', ['ctrl-c', 'hangup'])
def test_keyboard_teleop_on_a_terminal_publishes_keys_and_zero_on_exit(local, processes,
                                                                       ending):
    """Keys drive; Ctrl-C, or the terminal closing (SIGHUP, then EIO), ends it with a zero
    Twist, exit 0 and no traceback.
    """
    ctx, executor, tap = local
    master, slave = pty.openpty()
    try:
        teleop = processes('teleop_keyboard', stdin=slave, stdout=slave,
                           start_new_session=True, preexec_fn=_controlling_terminal)
        os.close(slave)
        seen = b''
        deadline = time.monotonic() + 20.0
        while b'Ctrl-C' not in seen:                        # the key help is printed
            assert time.monotonic() < deadline, seen
            if select.select([master], [], [], 0.1)[0]:
                seen += os.read(master, 4096)
        got = tap.got['cmd_vel/joy']
        # an idle keyboard is silent: wait until it is discovered, then drive (a moving
        # command is repeated, so it arrives even if the first message beat discovery)
        wait_for(executor, lambda: tap.count_publishers('cmd_vel/joy') > 0, timeout=20.0,
                 what='the keyboard on the graph')
        assert got == []
        os.write(master, b'i')
        wait_for(executor, lambda: bool(got) and (got[-1].linear.x, got[-1].angular.z)
                 == (0.3, 0.0), what='forward Twist')
        if ending == 'ctrl-c':
            assert stop(teleop, executor) == 0
        else:
            os.close(master)                                # the terminal goes away
            master = None
            wait_for(executor, lambda: teleop.poll() is not None, 10.0, 'teleop to exit')
            assert teleop.returncode == 0, output(teleop)
        wait_for(executor, lambda: (got[-1].linear.x, got[-1].linear.y, got[-1].angular.z)
                 == (0.0, 0.0, 0.0), 2.0, 'the zero Twist')
        assert 'Traceback' not in output(teleop)
    finally:
        if master is not None:
            os.close(master)
