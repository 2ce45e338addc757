"""Helpers for the bag tests: sample messages, a field-by-field comparison, a writer."""

from __future__ import annotations

import array
import math
from pathlib import Path
from typing import Any

REPO_ROOT = Path(__file__).resolve().parents[2]

# One topic per message type the package records, with the type's canonical name.
TOPICS: dict[str, str] = {
    '/cmd_vel': 'geometry_msgs/msg/Twist',
    '/cmd_vel_active': 'geometry_msgs/msg/TwistStamped',
    '/odom': 'nav_msgs/msg/Odometry',
    '/joint_states': 'sensor_msgs/msg/JointState',
    '/wheel_commands': 'trajectory_msgs/msg/JointTrajectory',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
    '/clock': 'rosgraph_msgs/msg/Clock',
}

STEER = ['fl_caster_rotation_joint', 'bl_caster_rotation_joint', 'br_caster_rotation_joint',
         'fr_caster_rotation_joint']
DRIVE = ['fl_caster_r_wheel_joint', 'bl_caster_r_wheel_joint', 'br_caster_r_wheel_joint',
         'fr_caster_r_wheel_joint']


def _stamp(msg_stamp: Any, i: int) -> None:
    """Fill a builtin_interfaces/Time with a value depending on i."""
    msg_stamp.sec = 1_700_000_000 + i
    msg_stamp.nanosec = (123_456_789 * (i + 1)) % 1_000_000_000


def make_message(type_name: str, i: int) -> Any:
    """Return a message of the given type with non-trivial field values depending on i."""
    from builtin_interfaces.msg import Duration
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from geometry_msgs.msg import Twist, TwistStamped
    from nav_msgs.msg import Odometry
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    x = 0.25 * i - 1.5
    if type_name == 'geometry_msgs/msg/Twist':
        m = Twist()
        m.linear.x, m.linear.y, m.linear.z = x, -2.0 * x, 1e-300 * (i + 1)
        m.angular.x, m.angular.y, m.angular.z = 0.0, -0.0, math.pi * x
        return m
    if type_name == 'geometry_msgs/msg/TwistStamped':
        m = TwistStamped()
        _stamp(m.header.stamp, i)
        m.header.frame_id = 'base_link'
        m.twist.linear.x, m.twist.angular.z = x, 0.5 * x
        return m
    if type_name == 'nav_msgs/msg/Odometry':
        m = Odometry()
        _stamp(m.header.stamp, i)
        m.header.frame_id = 'odom'
        m.child_frame_id = 'base_link'
        m.pose.pose.position.x, m.pose.pose.position.y = x, x * x
        half = 0.1 * i
        m.pose.pose.orientation.z, m.pose.pose.orientation.w = math.sin(half), math.cos(half)
        m.pose.covariance = [0.01 * (k + i) for k in range(36)]
        m.twist.twist.linear.x, m.twist.twist.angular.z = x, -x
        m.twist.covariance = [-0.5 * k for k in range(36)]
        return m
    if type_name == 'sensor_msgs/msg/JointState':
        m = JointState()
        _stamp(m.header.stamp, i)
        m.name = STEER + DRIVE
        m.position = [0.1 * k + x for k in range(8)]
        m.velocity = [-0.2 * k * x for k in range(8)]
        m.effort = [] if i % 2 else [1.0, 2.0]
        return m
    if type_name == 'trajectory_msgs/msg/JointTrajectory':
        m = JointTrajectory()
        _stamp(m.header.stamp, i)
        m.header.frame_id = 'base_link'
        m.joint_names = STEER + DRIVE
        points = []
        for p in range(1 + i % 3):
            point = JointTrajectoryPoint()
            point.positions = [x + 0.01 * k + p for k in range(8)]
            point.velocities = [24.4 * math.sin(k + x) for k in range(8)]
            point.accelerations = [0.5 * k for k in range(8)]
            point.time_from_start = Duration(sec=p, nanosec=50_000_000)
            points.append(point)
        m.points = points
        return m
    if type_name == 'diagnostic_msgs/msg/DiagnosticArray':
        m = DiagnosticArray()
        _stamp(m.header.stamp, i)
        statuses = []
        for level in (DiagnosticStatus.OK, DiagnosticStatus.WARN):
            status = DiagnosticStatus()
            status.level = level
            status.name = f'icm_controller: status {i}'
            status.message = 'ρ = 0.5 m/s, θ → singular ✓' if level else 'ok'
            status.hardware_id = 'cob3'
            status.values = [KeyValue(key='rate_hz', value='20.0'),
                             KeyValue(key='seq', value=str(i))]
            statuses.append(status)
        m.status = statuses
        return m
    if type_name == 'rosgraph_msgs/msg/Clock':
        m = Clock()
        _stamp(m.clock, i)
        return m
    raise KeyError(type_name)


def sample_stream(per_topic: int = 12) -> list[tuple[str, str, int, Any]]:
    """Return (topic, type, log_time_ns, message) tuples, interleaved, in log-time order."""
    out = []
    for i in range(per_topic):
        for k, (topic, type_name) in enumerate(TOPICS.items()):
            out.append((topic, type_name, 1_700_000_000_000_000_000 + i * 50_000_000 + k * 1000,
                        make_message(type_name, i)))
    return out


def _normalize(value: Any) -> Any:
    """Turn arrays, bytes and numpy values into plain Python lists and scalars."""
    if isinstance(value, (bytes, bytearray)):
        return list(value) if len(value) != 1 else value[0]
    if isinstance(value, (list, tuple, array.array)) or type(value).__name__ == 'ndarray':
        return [_normalize(v) for v in value]
    if hasattr(value, 'item') and callable(value.item) and not hasattr(value, '__dict__'):
        return value.item()  # numpy scalar
    return value


def assert_same_fields(expected: Any, actual: Any, path: str = 'msg') -> None:
    """Assert that actual (any reader's message object) has every field value of expected."""
    fields = getattr(expected, 'get_fields_and_field_types', None)
    if fields is not None:
        for name in fields():
            assert hasattr(actual, name), f'{path}.{name} missing'
            assert_same_fields(getattr(expected, name), getattr(actual, name), f'{path}.{name}')
        return
    if isinstance(expected, (list, tuple, array.array)) or type(expected).__name__ == 'ndarray':
        exp_items = list(expected)
        act_items = list(actual)
        assert len(exp_items) == len(act_items), (
            f'{path}: length {len(act_items)} != {len(exp_items)}')
        for k, (e, a) in enumerate(zip(exp_items, act_items)):
            assert_same_fields(e, a, f'{path}[{k}]')
        return
    exp, act = _normalize(expected), _normalize(actual)
    if isinstance(exp, list):
        act_list = act if isinstance(act, list) else _normalize(list(actual))
        assert len(exp) == len(act_list), f'{path}: length {len(act_list)} != {len(exp)}'
        for k, (e, a) in enumerate(zip(exp, act_list)):
            assert_same_fields(e, a, f'{path}[{k}]')
        return
    if isinstance(exp, float):
        assert isinstance(act, float), f'{path}: {act!r} is not a float'
        assert math.copysign(1.0, exp) == math.copysign(1.0, act) and (
            exp == act or (math.isnan(exp) and math.isnan(act))), f'{path}: {act!r} != {exp!r}'
        return
    assert exp == act, f'{path}: {act!r} != {exp!r}'


def write_bag(path: Path, stream: list[tuple[str, str, int, Any]], **options: Any) -> None:
    """Write a bag with our writer from (topic, type, time, message) tuples."""
    from cob_icm_controller.bag import BagWriter
    with BagWriter(path, **options) as writer:
        for topic, type_name in TOPICS.items():
            writer.add_topic(topic, type_name)
        for topic, _, log_time, message in stream:
            writer.write(topic, message, log_time)
