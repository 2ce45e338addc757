"""Messages <-> arrays at the nodes' edge: no control maths here, only packing and checking.

Joint-indexed messages are mapped by joint name, never by position, so a driver that orders
its joints differently still works.  Functions that read a message raise
:class:`MessageError` with the reason when the message cannot be used.
"""

from __future__ import annotations

import array
import functools
import math
import struct
from typing import Sequence

from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import Twist, Vector3Stamped
from nav_msgs.msg import Odometry
import numpy as np
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from ..cdr import HEADER_LE, CdrError, field_offsets, read_joint_state, serialize
from ..core.base import WheelCommand, WheelState
from ..errors import CobIcmError


class MessageError(CobIcmError, ValueError):
    """A message cannot be used; the text says why (one line)."""


# --------------------------------------------------------------------------- time
def time_msg(ns: int) -> Time:
    """Return a builtin_interfaces/Time for nanoseconds."""
    ns = int(ns)
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def stamp_ns(stamp: Time) -> int:
    """Return the nanoseconds of a builtin_interfaces/Time."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def clock_msg(ns: int) -> Clock:
    """Return a rosgraph_msgs/Clock for nanoseconds."""
    return Clock(clock=time_msg(ns))


# -------------------------------------------------------------------------- twists
def twist_array(msg: Twist) -> np.ndarray:
    """Return (v_x, v_y, omega) of a Twist; MessageError if any of its six fields is not finite.

    A planar base uses linear.x, linear.y and angular.z; the other three are checked too, so
    that a corrupt message is refused as a whole.
    """
    values = (msg.linear.x, msg.linear.y, msg.linear.z,
              msg.angular.x, msg.angular.y, msg.angular.z)
    if not all(math.isfinite(v) for v in values):
        raise MessageError(f'Twist with a non-finite field ({", ".join(map(repr, values))})')
    return np.array([msg.linear.x, msg.linear.y, msg.angular.z])


#: m/s or rad/s: a Twist with a larger component is scaled down to this before conversion
#: (no square of a later computation can overflow; far beyond any base's limits)
TWIST_BOUND = 1e6


def bounded_twist(twist: np.ndarray, bound: float = TWIST_BOUND) -> tuple[np.ndarray, bool]:
    """Return ``twist`` scaled by one positive factor so that no component exceeds ``bound``.

    The direction (and so the ICM's phi and theta) is kept; the flag says whether it was
    scaled.  Finite input stays finite: 1e308 becomes ``bound`` instead of overflowing into
    inf in the squares of eq 3.
    """
    largest = float(np.max(np.abs(twist)))
    if largest <= bound:
        return twist, False
    return twist * (bound / largest), True


def twist_msg(twist: Sequence[float]) -> Twist:
    """Return a Twist for (v_x, v_y, omega)."""
    msg = Twist()
    msg.linear.x, msg.linear.y, msg.angular.z = (float(v) for v in twist[:3])
    return msg


def vector3_array(msg: Vector3Stamped) -> np.ndarray:
    """Return (x, y, z) of a Vector3Stamped."""
    return np.array([msg.vector.x, msg.vector.y, msg.vector.z])


# ------------------------------------------------------------------ wheel commands
def _order(names: Sequence[str], steer_joints: Sequence[str],
           drive_joints: Sequence[str], what: str) -> np.ndarray:
    """Return the index into ``names`` of every expected joint (steer then drive).

    A driver sends the same names every time: the index of a set of names that worked is
    remembered (read-only; a refusal is worked out, and raised, again each time).
    """
    return _order_of(tuple(names), tuple(steer_joints), tuple(drive_joints), what)


@functools.lru_cache(maxsize=64)
def _order_of(names: tuple[str, ...], steer_joints: tuple[str, ...],
              drive_joints: tuple[str, ...], what: str) -> np.ndarray:
    expected = list(steer_joints) + list(drive_joints)
    position = {}
    for i, name in enumerate(names):
        if name in position:
            raise MessageError(f'{what}: joint {name!r} appears twice')
        position[name] = i
    missing = [n for n in expected if n not in position]
    if missing:
        raise MessageError(f'{what}: joint(s) {", ".join(missing)} missing '
                           f'(got {", ".join(names) or "none"})')
    index = np.array([position[n] for n in expected], dtype=int)
    index.setflags(write=False)
    return index


def _values(values: Sequence[float], count: int, field: str, what: str,
            required: bool = True) -> np.ndarray | None:
    """Return a field as an array of ``count`` finite values (None when empty and optional)."""
    if len(values) == 0 and not required:
        return None
    if len(values) != count:
        raise MessageError(f'{what}: {field} has {len(values)} values for {count} joints')
    array = np.asarray(values, dtype=float)
    if not np.isfinite(array).all():
        raise MessageError(f'{what}: {field} has a non-finite value')
    return array


def wheel_command(msg: JointTrajectory, steer_joints: Sequence[str],
                  drive_joints: Sequence[str]) -> WheelCommand:
    """Return the WheelCommand of a wheel_commands trajectory, by joint name.

    The first point is the command, the others (ascending in time_from_start) its ``later``
    points; ``with_accel`` tells whether every point gave accelerations.  Extra joints are
    ignored; missing or repeated joints, wrong lengths and non-finite values
    raise MessageError.  Accelerations may be left empty (taken as zero).
    """
    what = 'wheel_commands'
    if not msg.points:
        raise MessageError(f'{what}: trajectory has no point')
    names = list(msg.joint_names)
    index = _order(names, steer_joints, drive_joints, what)
    count = len(names)
    n = len(steer_joints)
    commands = []
    with_accel = True
    for point in msg.points:
        positions = _values(point.positions, count, 'positions', what)[index]
        velocities = _values(point.velocities, count, 'velocities', what)[index]
        accel = _values(point.accelerations, count, 'accelerations', what, required=False)
        with_accel = with_accel and accel is not None
        accel = np.zeros(len(index)) if accel is None else accel[index]
        tfs = point.time_from_start.sec + 1e-9 * point.time_from_start.nanosec
        if commands and not tfs > commands[-1].time_from_start:
            raise MessageError(f'{what}: points must ascend in time_from_start')
        commands.append(WheelCommand(steer_angle=positions[:n], steer_rate=velocities[:n],
                                     steer_accel=accel[:n], drive_angle=positions[n:],
                                     drive_rate=velocities[n:], drive_accel=accel[n:],
                                     time_from_start=tfs))
    first = commands[0]
    first.later, first.with_accel = tuple(commands[1:]), with_accel
    return first


def trajectory_points(cmd: WheelCommand) -> list:
    """Return a command and its ``later`` points as JointTrajectoryPoints (steer, then drive)."""
    points = []
    for c in (cmd, *cmd.later):
        sec = math.floor(c.time_from_start)
        points.append(JointTrajectoryPoint(
            positions=[*c.steer_angle.tolist(), *c.drive_angle.tolist()],
            velocities=[*c.steer_rate.tolist(), *c.drive_rate.tolist()],
            accelerations=([*c.steer_accel.tolist(), *c.drive_accel.tolist()]
                           if cmd.with_accel else []),
            time_from_start=Duration(sec=sec, nanosec=min(
                round((c.time_from_start - sec) * 1e9), 999_999_999))))
    return points


# -------------------------------------------------------------------- joint states
class TrajectoryTemplate:
    """wheel_commands as bytes: a one-point JointTrajectory serialized once, patched per command.

    The message is serialized once (:func:`~cob_icm_controller.cdr.serialize`: no trailing
    slack, padding zeroed); each command packs its stamp and 3 x n values into those bytes at
    the fields' offsets, what publishing the message object would send without rclpy's
    conversion of the message.
    """

    _STAMP = struct.Struct('<iI')        # builtin_interfaces/Time: int32 sec, uint32 nanosec

    def __init__(self, raw: bytes, stamp_at: int, n: int, values_at: tuple[int, ...]) -> None:
        """Keep the bytes, the stamp's offset and those of the three arrays of n doubles."""
        self._buf = bytearray(raw)
        self._stamp_at = stamp_at
        self._values = struct.Struct(f'<{n}d')
        self._at = values_at

    @classmethod
    def of(cls, traj: JointTrajectory,
           point: JointTrajectoryPoint) -> TrajectoryTemplate | None:
        """Return the template of ``traj`` with its single ``point`` (given n zeros here).

        None when there are no joints or the bytes are not little-endian plain CDR (the
        message object is then published).
        """
        n = len(traj.joint_names)
        point.positions = array.array('d', [0.0] * n)
        point.velocities = array.array('d', [0.0] * n)
        point.accelerations = array.array('d', [0.0] * n)
        raw = serialize(traj)
        if not n or raw[:4] != HEADER_LE:
            return None
        stamp, *values_at = field_offsets(traj, raw, [
            ('header', 'stamp', 'sec'), ('points', 0, 'positions'), ('points', 0, 'velocities'),
            ('points', 0, 'accelerations')])
        return cls(raw, stamp, n, tuple(values_at))

    def pack(self, cmd: WheelCommand, sec: int, nanosec: int) -> bytes:
        """Return the message's bytes with this stamp and the command's set points."""
        buf, at = self._buf, self._at
        self._STAMP.pack_into(buf, self._stamp_at, sec, nanosec)
        pack_into = self._values.pack_into
        pack_into(buf, at[0], *cmd.steer_angle.tolist(), *cmd.drive_angle.tolist())
        pack_into(buf, at[1], *cmd.steer_rate.tolist(), *cmd.drive_rate.tolist())
        pack_into(buf, at[2], *cmd.steer_accel.tolist(), *cmd.drive_accel.tolist())
        return bytes(buf)


def joint_state_msg(state: WheelState, steer_joints: Sequence[str],
                    drive_joints: Sequence[str], ns: int) -> JointState:
    """Return the JointState of wheel states: positions and velocities of all joints."""
    msg = JointState()
    msg.header.stamp = time_msg(ns)
    msg.name = list(steer_joints) + list(drive_joints)
    msg.position = np.concatenate([state.steer_angle, state.drive_angle]).tolist()
    msg.velocity = np.concatenate([state.steer_rate, state.drive_rate]).tolist()
    return msg


def joint_arrays(msg: JointState) -> tuple[tuple[str, ...], np.ndarray, np.ndarray]:
    """Return (names, positions, velocities) of a JointState (velocities 0 when not given).

    Raises MessageError when the position or velocity field does not match the names or
    holds a non-finite value (:func:`joint_values`).
    """
    names, positions, velocities = joint_values(_unique(tuple(msg.name)), msg.position,
                                                msg.velocity)
    return names, np.asarray(positions, dtype=float), np.asarray(velocities, dtype=float)


def joint_values(names: tuple[str, ...], position: Sequence[float],
                 velocity: Sequence[float]) -> tuple[tuple[str, ...], Sequence[float],
                                                     Sequence[float]]:
    """Check a JointState's fields; return them, velocities 0 when not given.

    MessageError when position (or a given velocity) does not have one value per name or
    holds a non-finite value.
    """
    what = 'joint_states'
    count = len(names)
    if len(position) != count:
        raise MessageError(f'{what}: position has {len(position)} values for {count} joints')
    if not all(map(_isfinite, position)):
        raise MessageError(f'{what}: position has a non-finite value')
    if not len(velocity):
        velocity = (0.0,) * count
    elif len(velocity) != count:
        raise MessageError(f'{what}: velocity has {len(velocity)} values for {count} joints')
    elif not all(map(_isfinite, velocity)):
        raise MessageError(f'{what}: velocity has a non-finite value')
    return names, position, velocity


_isfinite = math.isfinite


#: bytes: a serialized JointState longer than this is refused unread (a few hundred joints
#: with long names fit; 100 000 would cost the control loop its rate)
MAX_JOINT_STATE_BYTES = 65536


def _unique(names: tuple[str, ...]) -> tuple[str, ...]:
    """Return the names; MessageError naming the first one that appears twice."""
    if len(set(names)) != len(names):
        seen = set()
        for name in names:
            if name in seen:
                raise MessageError(f'joint_states: joint {name!r} appears twice')
            seen.add(name)
    return names


class JointStateReader:
    """Read serialized JointStates (a raw subscription's bytes) as :func:`joint_arrays` does.

    ``reader(raw)`` returns (names, positions, velocities), the values as plain sequences of
    floats (velocities 0 when not given), and raises MessageError as :func:`joint_arrays`
    does, and for bytes that are no JointState.  Little-endian plain CDR (XCDR1, what Fast
    DDS sends on this kind of machine) is read here without building the message object (a
    few us instead of the 30-60 of rclpy's deserializer and the message's field setters);
    anything else goes through ``rclpy.serialization.deserialize_message``.

    A driver sends the same joint names every time: the bytes of the last name list read
    at a given offset are kept with the names they hold, and a message whose bytes there are
    the same (byte for byte, padding included) takes those names without decoding them.
    """

    def __init__(self) -> None:
        """Start with no name list known."""
        self._names: dict[int, tuple[bytes, tuple[str, ...]]] = {}

    def __call__(self, raw: bytes) -> tuple[tuple[str, ...], Sequence[float], Sequence[float]]:
        """Return (names, positions, velocities) of one serialized JointState."""
        what = 'joint_states'
        if len(raw) > MAX_JOINT_STATE_BYTES:
            raise MessageError(f'{what}: a message of {len(raw)} bytes (more than '
                               f'{MAX_JOINT_STATE_BYTES}), not read')
        try:
            names, position, velocity = read_joint_state(raw, self._names)
            names = _unique(names)
        except CdrError:
            try:
                msg = deserialize_message(raw, JointState)
            except Exception as exc:      # noqa: BLE001 - rclpy raises plain exceptions here
                text = ' '.join(str(exc).split()) or type(exc).__name__
                raise MessageError(f'{what}: undecodable message ({len(raw)} bytes: '
                                   f'{text})') from None
            names, position, velocity = _unique(tuple(msg.name)), msg.position, msg.velocity
        return joint_values(names, position, velocity)


def wheel_state(msg: JointState, steer_joints: Sequence[str],
                drive_joints: Sequence[str]) -> WheelState:
    """Return the WheelState of a JointState holding every wheel joint (by name)."""
    index = _order(list(msg.name), steer_joints, drive_joints, 'joint_states')
    count = len(msg.name)
    position = _values(msg.position, count, 'position', 'joint_states')[index]
    velocity = _values(msg.velocity, count, 'velocity', 'joint_states', required=False)
    velocity = np.zeros(len(index)) if velocity is None else velocity[index]
    n = len(steer_joints)
    return WheelState(position[:n], velocity[:n], position[n:], velocity[n:])


# ------------------------------------------------------------------------ odometry
def yaw_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """Return the (x, y, z, w) quaternion of a rotation by ``yaw`` (rad) about z."""
    return 0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw)


def quaternion_yaw(x: float, y: float, z: float, w: float) -> float:
    """Return the yaw (rad) of a quaternion (the rotation about z)."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def odometry_msg(pose: Sequence[float], twist: Sequence[float], ns: int,
                 frame_id: str, child_frame_id: str) -> Odometry:
    """Return an Odometry for pose (x, y, yaw) in ``frame_id`` and body twist (v_x, v_y, omega)."""
    msg = Odometry()
    msg.header.stamp = time_msg(ns)
    msg.header.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    msg.pose.pose.position.x = float(pose[0])
    msg.pose.pose.position.y = float(pose[1])
    q = msg.pose.pose.orientation
    q.x, q.y, q.z, q.w = yaw_quaternion(float(pose[2]))
    msg.twist.twist = twist_msg(twist)
    return msg


def odometry_pose(msg: Odometry) -> np.ndarray:
    """Return (x, y, yaw) of an Odometry."""
    q = msg.pose.pose.orientation
    return np.array([msg.pose.pose.position.x, msg.pose.pose.position.y,
                     quaternion_yaw(q.x, q.y, q.z, q.w)])
