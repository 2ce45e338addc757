"""Twist and TwistStamped on the controller's sources, published from other contexts.

Fast DDS keeps one type per topic name in a participant, so the publishers live in contexts
of their own; the contexts talk over loopback on a domain of this test's own.
"""

from __future__ import annotations

import os
import time

from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
import pytest
import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import String

from cob_icm_controller.ros.runtime import QOS
from ros_testlib import Rig

pytestmark = pytest.mark.lockstep            # simulated time only: beside the wall_clock group

MS50 = 50_000_000


@pytest.fixture
def contexts(ros_domain_id):
    """Yield three contexts on one loopback domain of this test's own (the rig's first)."""
    domain = ros_domain_id
    kept = os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE')
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    made = []
    try:
        for _ in range(3):
            ctx = Context()
            rclpy.init(args=[], context=ctx, domain_id=domain,
                       signal_handler_options=SignalHandlerOptions.NO)
            made.append(ctx)
    finally:
        if kept is None:
            os.environ.pop('ROS_AUTOMATIC_DISCOVERY_RANGE', None)
        else:
            os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = kept
    rigs = []
    try:
        yield made, rigs
    finally:
        for r in rigs:
            r.close()
        for ctx in made:
            rclpy.try_shutdown(context=ctx)


def rig_on(contexts, **kwargs) -> Rig:
    made, rigs = contexts
    r = Rig(made[0], {'fake_base/odom': Odometry}, **kwargs)
    rigs.append(r)
    return r


def sender(ctx, name: str) -> Node:
    return Node(name, context=ctx, start_parameter_services=False)


def stamped(t_ns: int, vy: float = 0.3) -> TwistStamped:
    msg = TwistStamped()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(max(t_ns, 0), 1_000_000_000)
    msg.header.frame_id = 'base_link'
    msg.twist.linear.y = vy
    return msg


def run_until(r: Rig, condition, each_step, timeout: float = 20.0, what: str = '') -> None:
    """Step the rig until ``condition()`` holds (monotonic deadline)."""
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, f'{what} not reached within {timeout} s'
        each_step(r.driver.time_ns)
        r.step()


def sideways(r: Rig) -> float:
    odom = r.tap.got['fake_base/odom']
    return odom[-1].twist.twist.linear.y if odom else 0.0


def test_stamped_commands_drive_the_base_and_the_source_follows_back_to_twist(contexts):
    r = rig_on(contexts)
    node = sender(contexts[0][1], 'nav_stamped')
    pub = node.create_publisher(TwistStamped, 'cmd_vel/nav', QOS)
    run_until(r, lambda: sideways(r) > 0.25,
              lambda t: pub.publish(stamped(t)) if t % MS50 == 0 else None,
              what='sideways motion from TwistStamped')
    inputs = r.ctrl.inputs
    assert inputs.types['cmd_vel/nav'] == 'TwistStamped'
    assert sum(inputs.type_conflicts.values()) == 0 and sum(inputs.bad_stamps.values()) == 0
    # the stamped publisher goes, a plain one comes: the source switches back
    node.destroy_publisher(pub)
    plain = node.create_publisher(Twist, 'cmd_vel/nav', QOS)
    msg = Twist()
    msg.linear.x = 0.2
    body = lambda: r.tap.got['fake_base/odom'][-1].twist.twist.linear     # noqa: E731
    run_until(r, lambda: inputs.types['cmd_vel/nav'] == 'Twist' and body().x > 0.19
              and abs(body().y) < 0.01,
              lambda t: plain.publish(msg) if t % MS50 == 0 else None,
              what='forward motion from Twist after the switch')
    assert inputs.switches == 2


def test_a_stamp_older_than_the_timeout_does_not_drive_a_zero_stamp_does(contexts):
    r = rig_on(contexts)
    node = sender(contexts[0][1], 'nav_stamped')
    pub = node.create_publisher(TwistStamped, 'cmd_vel/nav', QOS)
    # 0.6 s older than the controller's own clock says now (the rig's time can be ahead of
    # it by some steps on a loaded machine, and would make the stamp look younger); none
    # before that clock passes 0.6 s, whose stamp would be 0, which means "now"
    ctrl_ns = lambda: r.ctrl.get_clock().now().nanoseconds                           # noqa

    def old(t):
        if t % MS50 == 0 and ctrl_ns() > 700_000_000:
            pub.publish(stamped(ctrl_ns() - 600_000_000))
    run_until(r, lambda: r.ctrl.inputs.types['cmd_vel/nav'] == 'TwistStamped'
              and r.ctrl.sources[2].received > 20, old, what='stamped messages taken')
    assert r.ctrl.active is None                     # 0.6 s old: never fresh
    assert abs(sideways(r)) < 1e-6
    run_until(r, lambda: sideways(r) > 0.25,
              lambda t: pub.publish(stamped(0)) if t % MS50 == 0 else None,
              what='motion from zero-stamped messages')
    assert sum(r.ctrl.inputs.bad_stamps.values()) == 0


def test_a_stamp_from_the_future_is_warned_counted_and_never_wins(contexts):
    r = rig_on(contexts)
    node = sender(contexts[0][1], 'nav_stamped')
    pub = node.create_publisher(TwistStamped, 'cmd_vel/nav', QOS)
    run_until(r, lambda: r.ctrl.inputs.bad_stamps['cmd_vel/nav'] >= 5,
              lambda t: pub.publish(stamped(t + 5_000_000_000)) if t % MS50 == 0 else None,
              what='future stamps counted')
    assert r.ctrl.active is None and abs(sideways(r)) < 1e-6


def test_both_types_at_once_and_a_foreign_type_are_warned_and_counted(contexts):
    r = rig_on(contexts)
    a = sender(contexts[0][1], 'plain')
    b = sender(contexts[0][2], 'stamped')
    plain = a.create_publisher(Twist, 'cmd_vel', QOS)
    b.create_publisher(TwistStamped, 'cmd_vel', QOS)
    msg = Twist()
    msg.linear.y = 0.3
    inputs = r.ctrl.inputs
    run_until(r, lambda: inputs.type_conflicts['cmd_vel'] >= 1,
              lambda t: plain.publish(msg) if t % MS50 == 0 else None,
              what='both types warned')
    assert inputs.types['cmd_vel'] == 'Twist'          # kept what it had
    a.create_publisher(String, 'cmd_vel/joy', QOS)
    run_until(r, lambda: inputs.type_conflicts['cmd_vel/joy'] >= 1, lambda t: None,
              what='foreign type warned')
    assert inputs.types['cmd_vel/joy'] == 'Twist'


def test_a_pinned_source_keeps_its_type_and_warns_about_the_other(contexts):
    r = rig_on(contexts, controller={'source_types': ['auto', 'auto', 'TwistStamped', 'auto']})
    node = sender(contexts[0][1], 'nav_plain')
    pub = node.create_publisher(Twist, 'cmd_vel/nav', QOS)
    inputs = r.ctrl.inputs
    assert inputs.types['cmd_vel/nav'] == 'TwistStamped'
    run_until(r, lambda: inputs.type_conflicts['cmd_vel/nav'] >= 1,
              lambda t: pub.publish(Twist()) if t % MS50 == 0 else None,
              what='pinned conflict warned')
    assert inputs.types['cmd_vel/nav'] == 'TwistStamped' and inputs.switches == 0


def test_source_types_must_name_a_known_type(context):
    from cob_icm_controller.ros.controller_node import IcmControllerNode
    from cob_icm_controller.ros.params import ParameterError
    with pytest.raises(ParameterError, match='source_types'):
        IcmControllerNode(context=context, overrides={
            'source_types': ['auto', 'Twist', 'Wrench', 'auto']})
