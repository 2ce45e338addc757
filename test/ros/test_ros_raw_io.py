"""icm_controller reads joint_states as serialized bytes and writes wheel_commands as bytes.

What the node did with message objects it must still do: the CDR reader gives what rclpy's
deserializer and convert.joint_arrays give (or refuses the same messages, with the same
reason), the wheel_commands bytes are the message the object path would publish, several
partial JointStates between two cycles are all merged by name (a malformed one among them
refused and counted), and the node clock read cheaply is the node clock, simulated or not.
"""

from __future__ import annotations

import array
import math
import random

import numpy as np
import pytest
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.typesys import Stores, get_typestore
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from cob_icm_controller import cdr
from cob_icm_controller.core.base import WheelCommand
from cob_icm_controller.ros import convert
from cob_icm_controller.ros.controller_node import IcmControllerNode
from cob_icm_controller.ros.runtime import QOS
from ros_testlib import Tap, cob3, wait_for

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
NAMES = ['fl_caster_rotation_joint', 'bl_caster_rotation_joint', 'a', 'bc', 'def', 'x' * 17,
         'ü', '関節', '']


def _random_joint_state(rng: random.Random) -> JointState:
    n = rng.randint(0, 9)

    def value():
        r = rng.random()
        return math.nan if r < 0.02 else -math.inf if r < 0.03 else rng.uniform(-1e3, 1e3)

    def values():
        m = n if rng.random() < 0.8 else rng.randint(0, 10)
        return [value() for _ in range(m)]

    msg = JointState(name=[rng.choice(NAMES) for _ in range(n)], position=values(),
                     velocity=values() if rng.random() < 0.7 else [],
                     effort=values() if rng.random() < 0.5 else [])
    msg.header.frame_id = rng.choice(['', 'b', 'ab', 'xyz', 'base_link'])
    msg.header.stamp.sec = rng.randint(0, 2**31 - 1)
    msg.header.stamp.nanosec = rng.randint(0, 999_999_999)
    return msg


def _reference(raw: bytes):
    """What the node did before: rclpy's deserializer, then convert.joint_arrays."""
    try:
        msg = deserialize_message(raw, JointState)
    except Exception:      # noqa: BLE001
        return 'undecodable'
    try:
        return convert.joint_arrays(msg)
    except convert.MessageError as exc:
        return str(exc)


def test_joint_state_reader_matches_rclpy_deserializer_and_joint_arrays():
    rng = random.Random(7)
    reader = convert.JointStateReader()          # one reader: its name cache is exercised
    fast = taken = 0
    for k in range(3000):
        msg = _random_joint_state(rng)
        raws = [serialize_message(msg)]
        if k % 3 == 0:                 # the same names again, other values: the cached names
            again = _random_joint_state(rng)
            again.name, again.header = msg.name, msg.header
            raws.append(serialize_message(again))
        for raw in raws:
            ref = _reference(raw)
            try:
                got = reader(raw)
            except convert.MessageError as exc:
                assert str(exc) == ref, msg
                continue
            assert not isinstance(ref, str), (ref, msg)
            assert got[0] == ref[0]
            np.testing.assert_array_equal(np.asarray(got[1], float), ref[1])
            np.testing.assert_array_equal(np.asarray(got[2], float), ref[2])
            taken += 1
            try:
                cdr.read_joint_state(raw, {})
                fast += 1
            except cdr.CdrError:
                pass
    # (a name drawn twice is refused by both; the rest is read by the fast path)
    assert taken > 500 and fast == taken         # Fast DDS's CDR: read without rclpy


def test_joint_state_reader_refuses_truncated_and_foreign_bytes():
    rng = random.Random(8)
    reader = convert.JointStateReader()
    for _ in range(300):
        raw = serialize_message(_random_joint_state(rng))
        cut = raw[:rng.randint(0, len(raw) - 1)]
        ref = _reference(cut)
        if ref == 'undecodable':
            with pytest.raises(convert.MessageError):
                reader(cut)
        elif isinstance(ref, str):
            with pytest.raises(convert.MessageError, match='joint_states'):
                reader(cut)
        else:
            assert reader(cut)[0] == ref[0]
    with pytest.raises(convert.MessageError, match='undecodable'):
        reader(b'\x00\x01\x00\x00\xff\xff\xff\xff')
    big = bytearray(serialize_message(JointState(name=['a'], position=[1.0])))
    big[1] = 0                                   # big-endian header: rclpy's deserializer
    with pytest.raises(cdr.CdrError):
        cdr.read_joint_state(bytes(big), {})


def _command(rng: random.Random, n: int) -> WheelCommand:
    def v():
        return np.array([rng.uniform(-10, 10) for _ in range(n)])
    return WheelCommand(steer_angle=v(), steer_rate=v(), steer_accel=v(), drive_angle=v(),
                        drive_rate=v(), drive_accel=v())


def test_wheel_commands_bytes_are_the_message(context):
    ctrl = IcmControllerNode(context=context, overrides=cob3('icm_controller'))
    try:
        assert ctrl._trajectory_layout is not None       # the bytes path is the one taken
        sent = []
        ctrl.wheel_commands_pub.publish = sent.append
        rng = random.Random(9)
        n = len(ctrl.settings.base.steer_joints)
        for stamp_ns in (0, 1, 999_999_999, 1_797_090_651_484_230_132, 2**31 * 10**9 - 1):
            cmd = _command(rng, n)
            ctrl._publish_command(cmd, stamp_ns)
            got = deserialize_message(sent[-1], JointTrajectory)
            # a strict reader (rosbags: the message's exact size) takes the bytes too
            strict = TYPESTORE.deserialize_cdr(sent[-1], 'trajectory_msgs/msg/JointTrajectory')
            assert list(strict.points[0].positions) == list(got.points[0].positions)
            assert got.joint_names == (list(ctrl.settings.base.steer_joints)
                                       + list(ctrl.settings.base.drive_joints))
            assert (got.header.stamp.sec, got.header.stamp.nanosec) == divmod(stamp_ns, 10**9)
            assert got.header.frame_id == ctrl.source_id
            (point,) = got.points
            assert point.positions == array.array(
                'd', [*cmd.steer_angle, *cmd.drive_angle])
            assert point.velocities == array.array('d', [*cmd.steer_rate, *cmd.drive_rate])
            assert point.accelerations == array.array(
                'd', [*cmd.steer_accel, *cmd.drive_accel])
            assert len(point.effort) == 0
            assert (point.time_from_start.sec, point.time_from_start.nanosec) == (0, 0)
        # a stamp beyond int32 seconds: the message object, as before
        ctrl._publish_command(_command(rng, n), 2**31 * 10**9)
        assert isinstance(sent[-1], JointTrajectory)
    finally:
        ctrl.destroy_node()


def test_partial_joint_states_between_two_cycles_are_all_merged(context, executor):
    """Several partial messages (any order, extra joints), one malformed among them."""
    ctrl = IcmControllerNode(context=context, overrides={**cob3('icm_controller'),
                                                         'controller': 'direct',
                                                         'rate_hz': 0.5})
    tap = Tap(context, {}, use_sim_time=False)
    for node in (ctrl, tap):
        executor.add_node(node)
    try:
        names = ctrl.feedback.names
        n = len(names) // 2
        steer, drive = names[:n], names[n:]
        pub = tap.create_publisher(JointState, 'joint_states', QOS)
        wait_for(executor, lambda: pub.get_subscription_count() >= 1, what='discovery')
        ctrl.timer.cancel()                           # no cycle runs between the messages
        cycles = ctrl.cycles
        msgs = [
            JointState(name=['elbow', *steer[::-1]], position=[9.0, *range(n)[::-1]],
                       velocity=[8.0, *[0.5] * n]),
            JointState(name=drive[:1], position=[math.nan]),             # refused
            JointState(name=drive[::-1], position=[10.0 + k for k in range(n)]),
            # the last of a joint counts (a step its limits allow: see test_feedback.py)
            JointState(name=drive[:1], position=[13.5], velocity=[-1.0]),
        ]
        for msg in msgs:
            pub.publish(msg)
        wait_for(executor, lambda: ctrl.rejected_joint_states == 1
                 and ctrl.feedback.position[n] == 13.5, timeout=5.0, what='the messages')
        assert ctrl.cycles == cycles
        assert ctrl.feedback.complete
        expect_pos = [*range(n), 13.5, *[10.0 + n - 1 - j for j in range(1, n)]]
        np.testing.assert_array_equal(ctrl.feedback.position, expect_pos)
        np.testing.assert_array_equal(ctrl.feedback.velocity,
                                      [0.5] * n + [-1.0] + [0.0] * (n - 1))
        received = ctrl.feedback.received_ns
        now = ctrl.get_clock().now().nanoseconds
        assert (received > 0).all() and (received <= now).all()
        assert ctrl.feedback.stale(now, 5.0) == []
    finally:
        for node in (ctrl, tap):
            executor.remove_node(node)
            node.destroy_node()


def test_cheap_clock_is_the_node_clock_simulated_or_not(context, executor):
    ctrl = IcmControllerNode(context=context, overrides=cob3('icm_controller'))
    tap = Tap(context, {}, use_sim_time=False)
    for node in (ctrl, tap):
        executor.add_node(node)
    try:
        before = ctrl.get_clock().now().nanoseconds
        got = ctrl._now_ns()
        after = ctrl.get_clock().now().nanoseconds
        assert before <= got <= after
        ctrl.set_parameters([Parameter('use_sim_time', value=True)])
        assert ctrl._sim_time
        clock = Clock()
        clock.clock.sec, clock.clock.nanosec = 12, 345

        def clock_seen():
            tap.publish('/clock', clock)
            return ctrl._now_ns() == 12_000_000_345
        wait_for(executor, clock_seen, what='/clock')
        assert ctrl._now_ns() == ctrl.get_clock().now().nanoseconds
        ctrl.set_parameters([Parameter('use_sim_time', value=False)])
        assert not ctrl._sim_time
        before = ctrl.get_clock().now().nanoseconds
        assert before <= ctrl._now_ns() <= ctrl.get_clock().now().nanoseconds
    finally:
        for node in (ctrl, tap):
            executor.remove_node(node)
            node.destroy_node()


def test_joint_states_before_the_first_clock_are_not_taken_for_old(context, executor):
    """On simulated time a JointState before any /clock has no receive time; stamped 0 it
    read as half a second old at the first cycle: a spurious "joint_states lost".
    """
    ctrl = IcmControllerNode(context=context, overrides={**cob3('icm_controller'),
                                                         'use_sim_time': True})
    tap = Tap(context, {}, use_sim_time=False)
    for node in (ctrl, tap):
        executor.add_node(node)
    try:
        names = ctrl.feedback.names
        state = JointState(name=names, position=[0.0] * len(names),
                           velocity=[0.0] * len(names))
        pub = tap.create_publisher(JointState, 'joint_states', QOS)
        wait_for(executor, lambda: pub.get_subscription_count() >= 1, what='discovery')
        pub.publish(state)
        for _ in range(20):                       # let it be delivered (no clock yet)
            executor.spin_once(timeout_sec=0.01)
        clock = Clock()
        for t_ns in range(1_000_000_000, 1_500_000_001, 10_000_000):   # 1 s .. 1.5 s
            clock.clock.sec, clock.clock.nanosec = divmod(t_ns, 1_000_000_000)
            tap.publish('/clock', clock)
            pub.publish(state)
            wait_for(executor, lambda: ctrl.get_clock().now().nanoseconds >= t_ns,
                     what='/clock')
            for _ in range(3):
                executor.spin_once(timeout_sec=0.0)
        wait_for(executor, lambda: ctrl.started, what='the controller started')
        assert ctrl.feedback_losses == 0
        assert not ctrl.feedback_lost
    finally:
        for node in (ctrl, tap):
            executor.remove_node(node)
            node.destroy_node()
