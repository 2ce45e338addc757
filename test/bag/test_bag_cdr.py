"""The writer's CDR clean-up: exact length and zeroed padding, checked against rosbags."""

from __future__ import annotations

import math

from hypothesis import given, settings, strategies as st

from bag_testlib import TOPICS, make_message
from cob_icm_controller.cdr import serialize, walk

_floats = st.floats(allow_nan=False, width=64)
# ROS strings are C strings: no NUL inside
_text = st.text(st.characters(blacklist_characters='\x00', blacklist_categories=['Cs']),
                max_size=12)


def _rosbags_length(type_name: str, data: bytes) -> int:
    """Return how many bytes rosbags' deserializer consumes (plus the 4-byte header)."""
    from rosbags.typesys import Stores, get_typestore
    store = _rosbags_length.store  # type: ignore[attr-defined]
    if store is None:
        store = _rosbags_length.store = get_typestore(Stores.ROS2_JAZZY)  # type: ignore
    msgdef = store.get_msgdef(type_name)
    _, pos = msgdef.deserialize_cdr_le(data[4:], 0, msgdef.cls, store)
    return pos + 4


_rosbags_length.store = None  # type: ignore[attr-defined]


def _check(message: object, type_name: str) -> None:
    """serialize() is exact, deterministic, and rclpy and rosbags both read it back."""
    from rclpy.serialization import deserialize_message, serialize_message
    raw = serialize_message(message)
    clean = serialize(message)
    assert len(clean) == walk(type(message), raw).end == _rosbags_length(type_name, clean)
    assert len(clean) <= len(raw)
    assert serialize(message) == clean  # padding is zeroed, so the bytes repeat
    assert deserialize_message(clean, type(message)) == message


def test_sample_messages() -> None:
    """Every recorded type, several values each."""
    for type_name in TOPICS.values():
        for i in range(6):
            _check(make_message(type_name, i), type_name)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(names=st.lists(_text, max_size=4), position=st.lists(_floats, max_size=5),
       velocity=st.lists(_floats, max_size=3), effort=st.lists(_floats, max_size=2),
       frame=_text)
def test_joint_state(names: list[str], position: list[float], velocity: list[float],
                     effort: list[float], frame: str) -> None:
    """Empty and odd-length sequences between 8-byte-aligned fields."""
    from sensor_msgs.msg import JointState
    message = JointState(name=names, position=position, velocity=velocity, effort=effort)
    message.header.frame_id = frame
    _check(message, 'sensor_msgs/msg/JointState')


@settings(max_examples=60, deadline=None, derandomize=True)
@given(points=st.lists(st.tuples(st.lists(_floats, max_size=3), st.lists(_floats, max_size=2),
                                 st.integers(0, 2**31 - 1), st.integers(0, 999_999_999)),
                       max_size=3),
       names=st.lists(_text, max_size=3))
def test_joint_trajectory(points: list[tuple[list[float], list[float], int, int]],
                          names: list[str]) -> None:
    """Sequences of nested messages holding sequences and a Duration."""
    from builtin_interfaces.msg import Duration
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
    message = JointTrajectory(joint_names=names, points=[
        JointTrajectoryPoint(positions=p, accelerations=a,
                             time_from_start=Duration(sec=s, nanosec=n))
        for p, a, s, n in points])
    _check(message, 'trajectory_msgs/msg/JointTrajectory')


@settings(max_examples=40, deadline=None, derandomize=True)
@given(statuses=st.lists(st.tuples(st.integers(0, 3), _text, _text,
                                   st.lists(st.tuples(_text, _text), max_size=2)),
                         max_size=3))
def test_diagnostic_array(statuses: list[tuple[int, str, str, list[tuple[str, str]]]]) -> None:
    """Bytes, strings (UTF-8 lengths) and nested sequences."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    message = DiagnosticArray(status=[
        DiagnosticStatus(level=bytes([level]), name=name, message=text,
                         values=[KeyValue(key=k, value=v) for k, v in values])
        for level, name, text, values in statuses])
    _check(message, 'diagnostic_msgs/msg/DiagnosticArray')


def test_empty_message_and_fallback() -> None:
    """std_msgs/Empty has a one-byte placeholder; float fields keep their bits."""
    from std_msgs.msg import Empty, Float64
    _check(Empty(), 'std_msgs/msg/Empty')
    _check(Float64(data=-0.0), 'std_msgs/msg/Float64')
    _check(Float64(data=math.inf), 'std_msgs/msg/Float64')
