"""A recorded controller run as arrays: the controller's topics read from a bag.

The controller's outputs (``icm_state``, ``icm_target``, ``wheel_commands``), the base's
``joint_states`` and the Twist inputs (``cmd_vel``, ``cmd_vel/joy``, ...) are found by name
under one namespace: the namespace given, or the one namespace under which the bag holds
them (``/wheel_commands``, ``/robot/wheel_commands``, ...).  Joint-indexed messages are
mapped by joint name onto the base's steer then drive joints.  Times are header stamps
(the log times for a topic whose stamps are all zero).

The paper's figures of such a run are drawn by :func:`cob_icm_controller.plots.bag.plot_bag`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
import os
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .reader import BagReader
from .schema import BagError

__all__ = ['JointSeries', 'RecordedRun', 'Series', 'hold', 'load_run']

VECTOR3_STAMPED = 'geometry_msgs/msg/Vector3Stamped'
JOINT_TRAJECTORY = 'trajectory_msgs/msg/JointTrajectory'
JOINT_STATE = 'sensor_msgs/msg/JointState'
TWIST = 'geometry_msgs/msg/Twist'
TWIST_STAMPED = 'geometry_msgs/msg/TwistStamped'

#: topic (relative name) -> accepted types
OUTPUTS = {
    'icm_state': (VECTOR3_STAMPED,),
    'icm_target': (VECTOR3_STAMPED,),
    'wheel_commands': (JOINT_TRAJECTORY,),
    'joint_states': (JOINT_STATE,),
}
DEFAULT_SOURCES = ('cmd_vel/joy', 'cmd_vel/arm', 'cmd_vel/nav', 'cmd_vel')


@dataclass
class Series:
    """Stamped vectors of one topic: ``values`` (K, M) at ``stamp_ns`` (K,)."""

    topic: str
    stamp_ns: np.ndarray
    log_ns: np.ndarray
    values: np.ndarray


@dataclass
class JointSeries:
    """Joint values (K, 2N) of one topic in the base's joint order (steer, then drive)."""

    topic: str
    stamp_ns: np.ndarray
    log_ns: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray | None      # wheel_commands only, None when never given


@dataclass
class RecordedRun:
    """What a bag holds of one controller run (None: topic not in the bag)."""

    path: Path
    namespace: str
    icm_state: Series | None = None
    icm_target: Series | None = None
    wheel_commands: JointSeries | None = None
    joint_states: JointSeries | None = None
    #: (log_ns, source index, twist (v_x, v_y, omega)) in log-time order
    inputs: list[tuple[int, int, np.ndarray]] = field(default_factory=list)
    input_topics: dict[str, str] = field(default_factory=dict)    # source -> bag topic


def _stamp(msg: Any) -> int:
    """Return a message's header stamp in ns."""
    stamp = msg.header.stamp
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _times(rows: list[Any]) -> tuple[np.ndarray, np.ndarray]:
    """Return (stamps, log times) of rows; stamps are the log times if all stamps are zero."""
    stamps = np.array([r[0] for r in rows], dtype=np.int64)
    logs = np.array([r[1] for r in rows], dtype=np.int64)
    if len(stamps) and not stamps.any():
        stamps = logs.copy()
    return stamps, logs


def _namespace_of(topic: str, name: str) -> str:
    """Return the namespace prefix of ``topic`` ending in ``/name`` ('' for the root)."""
    return topic[:-(len(name) + 1)]


def _choose_namespace(topics: dict[str, str], names: Sequence[str],
                      namespace: str | None) -> str:
    """Return the namespace under which the bag holds the run's topics."""
    if namespace is not None:
        ns = '/' + namespace.strip('/') if namespace.strip('/') else ''
        return ns
    found: set[str] = set()
    for name in names:
        for topic, type_name in topics.items():
            if (topic == '/' + name or topic.endswith('/' + name)) \
                    and type_name in OUTPUTS.get(name, ()):
                found.add(_namespace_of(topic, name))
    if len(found) > 1:
        listing = ', '.join(repr(ns or '/') for ns in sorted(found))
        raise BagError(f'the bag holds runs under several namespaces ({listing}); '
                       'choose one with --namespace')
    return found.pop() if found else ''


def _joint_index(names: Sequence[str], expected: Sequence[str], what: str) -> np.ndarray:
    """Return the index into ``names`` of every expected joint."""
    position = {n: i for i, n in enumerate(names)}
    missing = [n for n in expected if n not in position]
    if missing:
        raise BagError(f"{what}: joint(s) {', '.join(missing)} missing "
                       f"(the message has {', '.join(names) or 'none'})")
    return np.array([position[n] for n in expected], dtype=int)


def _values(values: Sequence[float], count: int, field_name: str, what: str,
            required: bool) -> np.ndarray | None:
    """Return a field as an array of ``count`` values (None when empty and optional)."""
    if len(values) == 0 and not required:
        return None
    if len(values) != count:
        raise BagError(f'{what}: {field_name} has {len(values)} values for {count} joints')
    return np.asarray(values, dtype=float)


def load_run(path: str | os.PathLike[str], joints: Sequence[str], *,
             sources: Sequence[str] = DEFAULT_SOURCES, namespace: str | None = None,
             want: Sequence[str] = ('icm_state', 'icm_target', 'wheel_commands',
                                    'joint_states', 'inputs')) -> RecordedRun:
    """Read a recorded run's topics into arrays.

    ``joints`` are the base's joint names, steer joints then drive joints; ``sources`` the
    controller's Twist inputs (relative names); ``want`` the parts to read.  Raises BagError
    (one line) for an unreadable bag or unusable messages.
    """
    reader = BagReader(path)
    topics = {t.name: t.type for t in reader.topic_info()}
    outputs = [name for name in OUTPUTS if name in want]
    ns = _choose_namespace(topics, outputs, namespace)
    run = RecordedRun(Path(os.fspath(path)), ns)
    wanted: dict[str, str] = {}           # bag topic -> part
    for name in outputs:
        topic = f'{ns}/{name}'
        if topics.get(topic) in OUTPUTS[name]:
            wanted[topic] = name
    if 'inputs' in want:
        for index, source in enumerate(sources):
            topic = f'{ns}/{source.strip("/")}'
            if topics.get(topic) in (TWIST, TWIST_STAMPED):
                wanted[topic] = f'input:{index}'
                run.input_topics[source] = topic
    joints = list(joints)
    count = len(joints)
    rows: dict[str, list[Any]] = {name: [] for name in OUTPUTS}
    index_cache: dict[tuple[str, tuple[str, ...]], np.ndarray] = {}
    for topic, _, log_ns, _, msg in reader.decoded(list(wanted)):
        part = wanted[topic]
        if part.startswith('input:'):
            twist = msg.twist if hasattr(msg, 'twist') else msg
            values = (twist.linear.x, twist.linear.y, twist.linear.z,
                      twist.angular.x, twist.angular.y, twist.angular.z)
            if all(math.isfinite(v) for v in values):   # the controller refuses the rest
                run.inputs.append((int(log_ns), int(part[6:]),
                                   np.array([twist.linear.x, twist.linear.y, twist.angular.z])))
        elif part in ('icm_state', 'icm_target'):
            rows[part].append((_stamp(msg), log_ns,
                               (msg.vector.x, msg.vector.y, msg.vector.z)))
        elif part == 'wheel_commands':
            if not msg.points:
                raise BagError(f'{topic}: a trajectory without points at {log_ns} ns')
            names = tuple(msg.joint_names)
            key = (part, names)
            if key not in index_cache:
                index_cache[key] = _joint_index(names, joints, topic)
            index = index_cache[key]
            point = msg.points[0]
            n = len(names)
            pos = _values(point.positions, n, 'positions', topic, True)
            vel = _values(point.velocities, n, 'velocities', topic, True)
            acc = _values(point.accelerations, n, 'accelerations', topic, False)
            rows[part].append((_stamp(msg), log_ns, pos[index], vel[index],
                               None if acc is None else acc[index]))
        else:   # joint_states
            names = tuple(msg.name)
            key = (part, names)
            if key not in index_cache:
                index_cache[key] = _joint_index(names, joints, topic)
            index = index_cache[key]
            n = len(names)
            pos = _values(msg.position, n, 'position', topic, True)
            vel = _values(msg.velocity, n, 'velocity', topic, False)
            rows[part].append((_stamp(msg), log_ns, pos[index],
                               np.zeros(count) if vel is None else vel[index], None))
    topic_of = {part: topic for topic, part in wanted.items()}
    for name in ('icm_state', 'icm_target'):
        if name in topic_of:
            data = rows[name]
            setattr(run, name, Series(
                topic_of[name], *_times(data),
                np.array([r[2] for r in data], dtype=float).reshape(-1, 3)))
    for name in ('wheel_commands', 'joint_states'):
        if name in topic_of:
            data = rows[name]
            accels = [r[4] for r in data]
            acceleration = None
            if data and all(a is not None for a in accels):
                acceleration = np.array(accels, dtype=float).reshape(-1, count)
            setattr(run, name, JointSeries(
                topic_of[name], *_times(data),
                np.array([r[2] for r in data], dtype=float).reshape(-1, count),
                np.array([r[3] for r in data], dtype=float).reshape(-1, count),
                acceleration))
    return run


def hold(stamps: np.ndarray, values: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Return the latest value at or before each time of ``t`` (the first one before it)."""
    order = np.argsort(stamps, kind='stable')
    stamps, values = stamps[order], values[order]
    index = np.searchsorted(stamps, t, side='right') - 1
    return values[np.clip(index, 0, len(stamps) - 1)]
