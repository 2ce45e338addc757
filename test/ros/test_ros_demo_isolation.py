"""cob-icm demo keeps to itself: other ROS traffic on the machine does not reach its nodes.

A process of this test publishes joystick Twists (the controller's highest priority) on the
demo's ROS_DOMAIN_ID (one of the test's own), with ROS's default discovery.  The demo,
started as a console script with no discovery setting of its own, must give the metrics of
`cob-icm sim`; told to discover on the subnet, it must pick the joystick up (so the
interference is real).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
import random
import subprocess
import sys
import threading
import time

from geometry_msgs.msg import Twist
import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

from cob_icm_controller.core.scenarios import make_scenario
from cob_icm_controller.core.sim import simulate
from cob_icm_controller.ros.runtime import QOS

pytestmark = pytest.mark.multiprocess
BIN = Path(sys.executable).parent


@pytest.fixture
def joystick():
    """Publish a sideways Twist on cmd_vel/joy at 50 Hz on a domain of this test's own."""
    domain_id = random.Random(os.getpid() ^ time.monotonic_ns()).randint(120, 220)
    old = os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE')
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'SUBNET'
    ctx = Context()
    try:
        rclpy.init(args=[], context=ctx, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
    finally:
        if old is None:
            del os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE']
        else:
            os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = old
    node = rclpy.create_node('foreign_joystick', context=ctx)
    pub = node.create_publisher(Twist, 'cmd_vel/joy', QOS)
    msg = Twist()
    msg.linear.y = 0.3
    node.create_timer(0.02, lambda: pub.publish(msg))
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    stop = threading.Event()

    def spin():
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.05)
    thread = threading.Thread(target=spin, daemon=True)
    thread.start()
    try:
        yield domain_id
    finally:
        stop.set()
        thread.join(timeout=5.0)
        executor.shutdown(timeout_sec=0.1)
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def _demo(tmp_path, domain_id: int, discovery: str | None) -> dict:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id), ROS_LOG_DIR=str(tmp_path / 'log'))
    env.pop('ROS_AUTOMATIC_DISCOVERY_RANGE', None)
    if discovery is not None:
        env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = discovery
    proc = subprocess.run([str(BIN / 'cob-icm'), 'demo', '--fast', '--scenario', 'fig8',
                           '--json', '--out', str(tmp_path / (discovery or 'default'))],
                          env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_demo_is_not_reached_by_other_ros_traffic_unless_asked(tmp_path, joystick):
    reference = simulate(make_scenario('fig8'), 'paper').metrics
    isolated = _demo(tmp_path, joystick, None)
    assert isolated['rms_twist_error'] == pytest.approx(reference['rms_twist_error'],
                                                        rel=1e-9)
    assert isolated['min_icm_wheel_distance'] == pytest.approx(
        reference['min_icm_wheel_distance'], rel=1e-9)
    # the same run open to the machine's traffic follows the foreign joystick instead
    exposed = _demo(tmp_path, joystick, 'SUBNET')
    assert abs(exposed['rms_twist_error'] - reference['rms_twist_error']) \
        > 0.2 * reference['rms_twist_error']
