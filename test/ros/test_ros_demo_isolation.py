"""cob-icm demo keeps to itself: other ROS traffic on the machine does not reach its nodes.

A process of this test publishes joystick Twists (the controller's highest priority) on the
demo's ROS_DOMAIN_ID (one of the test's own), with ROS's default discovery.  The demo,
started as a console script with no discovery setting of its own, must give the metrics of
`cob-icm sim`; told to discover on the subnet, it must pick the joystick up (so the
interference is real).

The same with a foreign ``/clock`` (another simulation starting at time 0 on the same
domain): two of the three 2-hour soaks that stalled had such a message in their bag just
before the stall.  Isolated, the demo never sees it; exposed, the foreign time pulls a
node's clock back behind its lockstep step, and the demo's /clock resend gets it going.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
import subprocess
import sys
import threading

from geometry_msgs.msg import Twist
import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock

from cob_icm_controller.core.scenarios import make_scenario
from cob_icm_controller.core.sim import simulate
from cob_icm_controller.ros.runtime import QOS

pytestmark = pytest.mark.multiprocess
#: s of fig8 for the isolated runs (the exposed ones run longer, to give discovery its time)
ISOLATED_S = 4.0
BIN = Path(sys.executable).parent


def _foreign(domain_id: int, node_name: str, make_publisher):
    """Run a node on a domain of this test's own with the default discovery; yield the id.

    ``make_publisher(node)`` creates its publisher and timer.
    """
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
    node = rclpy.create_node(node_name, context=ctx)
    make_publisher(node)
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


@pytest.fixture
def joystick(ros_domain_id):
    """Publish a sideways Twist on cmd_vel/joy at 50 Hz on a domain of this test's own."""
    def make(node):
        pub = node.create_publisher(Twist, 'cmd_vel/joy', QOS)
        msg = Twist()
        msg.linear.y = 0.3
        node.create_timer(0.02, lambda: pub.publish(msg))
    yield from _foreign(ros_domain_id, 'foreign_joystick', make)


@pytest.fixture
def foreign_clock(ros_domain_id):
    """Publish /clock = 0 (a simulation just starting) at 10 Hz on a domain of this test's own."""
    def make(node):
        pub = node.create_publisher(Clock, '/clock', QOS)
        node.create_timer(0.1, lambda: pub.publish(Clock()))
    yield from _foreign(ros_domain_id, 'foreign_sim', make)


def _demo(tmp_path, domain_id: int, discovery: str | None, duration: float = 10.0) -> dict:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id), ROS_LOG_DIR=str(tmp_path / 'log'))
    env.pop('ROS_AUTOMATIC_DISCOVERY_RANGE', None)
    if discovery is not None:
        env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = discovery
    proc = subprocess.run([str(BIN / 'cob-icm'), 'demo', '--fast', '--scenario', 'fig8',
                           '--duration', str(duration),
                           '--json', '--no-figures', '--out',
                           str(tmp_path / (discovery or 'default'))],
                          env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _exposed(tmp_path, domain_id: int, reached, durations) -> tuple:
    """Run the demo open to the subnet until ``reached(metrics, duration)``, once per duration.

    Discovery takes its time on a loaded machine, and a 10 s fig8 demo runs in a second or
    two of wall time: such a run often ended before the foreign node was found (the first
    of three did in four whole-suite runs).
    """
    for attempt, duration in enumerate(durations):
        run_dir = tmp_path / f'exposed{attempt}'
        run_dir.mkdir()
        metrics = _demo(run_dir, domain_id, 'SUBNET', duration)
        if reached(metrics, duration):
            break
    return metrics, duration


def test_demo_is_not_reached_by_other_ros_traffic_unless_asked(tmp_path, joystick):
    reference = simulate(make_scenario('fig8', ISOLATED_S), 'paper', guard=True).metrics
    isolated = _demo(tmp_path, joystick, None, ISOLATED_S)
    assert isolated['rms_twist_error'] == pytest.approx(reference['rms_twist_error'],
                                                        rel=1e-9)
    assert isolated['min_icm_wheel_distance'] == pytest.approx(
        reference['min_icm_wheel_distance'], rel=1e-9)
    # open to the machine's traffic the run follows the foreign joystick instead
    def whole(duration):
        return simulate(make_scenario('fig8', duration), 'paper',
                        guard=True).metrics['rms_twist_error']

    def reached(metrics, duration):
        return abs(metrics['rms_twist_error'] - whole(duration)) > 0.2 * whole(duration)
    # (fig8's own 10 s each time: longer, the run rests after the figure and following the
    # joystick changes its error less)
    exposed, duration = _exposed(tmp_path, joystick, reached, durations=(10.0,) * 4)
    assert reached(exposed, duration)


def test_a_foreign_clock_neither_reaches_the_demo_nor_stalls_it(tmp_path, foreign_clock):
    reference = simulate(make_scenario('fig8', ISOLATED_S), 'paper', guard=True).metrics
    isolated = _demo(tmp_path, foreign_clock, None, ISOLATED_S)
    # (clock_resends is not asserted 0 here: on a loaded machine a node can lag a step by
    # the 1 s that triggers a resend without any foreign clock)
    assert isolated['rms_twist_error'] == pytest.approx(reference['rms_twist_error'],
                                                        rel=1e-9)
    # open to the machine's traffic the foreign time pulls the nodes' clocks back; the
    # lockstep would wait for ever without the resend
    exposed, _ = _exposed(tmp_path, foreign_clock, lambda m, _: m['clock_resends'] >= 1,
                          durations=(10.0, 20.0, 40.0))
    assert exposed['clock_resends'] >= 1
    assert exposed['steer_rate_violations'] == 0 and exposed['drive_rate_violations'] == 0
