"""Set points in ros2_control's forward_command_controller form: controller out, base in.

``output: forward`` makes icm_controller publish, once per cycle, std_msgs/Float64MultiArray
on ``steer_controller/commands`` (steering angles, rad, ``steer_joints`` order: a position
forward controller) and on ``drive_controller/commands`` (drive-motor rates, rad/s,
``drive_joints`` order, offset and coupling compensation included: a velocity forward
controller), steering first.  Each array's one layout dimension (size: the wheel count) is
labelled with the controller's source name (namespace, name, host and pid), what
forward_command_controller ignores and fake_base follows, as it follows a wheel_commands
header frame_id: one command source per base, in either form.

fake_base takes these as well as wheel_commands.  A forward command carries no rates for
the steering motors and no time: the steering rate fed forward is the difference of two
successive angle commands over the time between them (zero for the first, or after a gap of
more than :data:`GAP` s), and the drive angle is left to the plant (its drive motors track
rates only).  A command goes to the plant when its drive rates arrive, with the latest
steering angles; nothing goes before both have come once.  A message of the wrong length or
with a non-finite value is refused, with the reason logged.  A message whose source
(:func:`message_source`) the base does not follow is refused by ``accept`` before it is
read.
"""

from __future__ import annotations

import math
from typing import Callable

from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from ..core.base import ConfigError, WheelCommand

STEER_TOPIC = 'steer_controller/commands'
DRIVE_TOPIC = 'drive_controller/commands'
GAP = 0.5                   # s, longer between steering commands: no rate fed forward


def message_source(msg: Float64MultiArray) -> str:
    """Return the source a forward command names (its first dimension's label; '' none)."""
    dims = msg.layout.dim
    return dims[0].label if dims else ''


def output_mode(values: dict) -> str:
    """Return the validated ``output`` parameter: 'trajectory' or 'forward'."""
    mode = str(values['output'])
    if mode not in ('trajectory', 'forward'):
        raise ConfigError(f'parameter output = {mode!r} is not one of trajectory | forward')
    return mode


class ForwardOutput:
    """icm_controller's two forward-command publishers."""

    def __init__(self, node, qos, source: str = '', n_wheels: int = 0) -> None:
        """Create the publishers; each message's layout names ``source``."""
        self.steer_pub = node.create_publisher(Float64MultiArray, STEER_TOPIC, qos)
        self.drive_pub = node.create_publisher(Float64MultiArray, DRIVE_TOPIC, qos)
        self._steer, self._drive = Float64MultiArray(), Float64MultiArray()
        for msg in (self._steer, self._drive):
            msg.layout.dim = [MultiArrayDimension(label=source, size=n_wheels,
                                                  stride=n_wheels)]

    def publish(self, cmd: WheelCommand) -> None:
        """Publish one cycle's steering angles and drive rates."""
        self._steer.data = [float(v) for v in cmd.steer_angle]
        self._drive.data = [float(v) for v in cmd.drive_rate]
        self.steer_pub.publish(self._steer)
        self.drive_pub.publish(self._drive)


class ForwardInput:
    """fake_base's forward-command subscriptions, turned into plant commands."""

    def __init__(self, node, n_wheels: int, qos, command: Callable[[list, list, list], None],
                 now_ns: Callable[[], int], refuse: Callable[[str], None],
                 accept: Callable[[str, str], bool] = lambda source, topic: True) -> None:
        """Subscribe; ``command(steer_angle, steer_rate, drive_rate)`` gives one to the plant.

        ``accept(source, topic)`` says whether a message of that source is taken at all.
        """
        self.n = n_wheels
        self.command, self.now_ns, self.refuse = command, now_ns, refuse
        self.accept = accept
        self.steer_angle: list | None = None
        self.steer_rate = [0.0] * n_wheels
        self._steer_ns: int | None = None
        self.received = 0
        self.subs = [
            node.create_subscription(Float64MultiArray, STEER_TOPIC, self._on_steer, qos),
            node.create_subscription(Float64MultiArray, DRIVE_TOPIC, self._on_drive, qos)]

    def _values(self, msg: Float64MultiArray, topic: str) -> list | None:
        values = list(msg.data)
        if len(values) != self.n:
            self.refuse(f'{topic}: {len(values)} values, the base has {self.n} wheels')
            return None
        if not all(math.isfinite(v) for v in values):
            self.refuse(f'{topic}: a non-finite value')
            return None
        return values

    def _on_steer(self, msg: Float64MultiArray) -> None:
        if not self.accept(message_source(msg), STEER_TOPIC):
            return
        angles = self._values(msg, STEER_TOPIC)
        if angles is None:
            return
        now = self.now_ns()
        if self.steer_angle is not None and self._steer_ns is not None \
                and 0 < now - self._steer_ns <= GAP * 1e9:
            dt = (now - self._steer_ns) * 1e-9
            self.steer_rate = [(a - b) / dt for a, b in zip(angles, self.steer_angle)]
        else:
            self.steer_rate = [0.0] * self.n
        self.steer_angle, self._steer_ns = angles, now

    def _on_drive(self, msg: Float64MultiArray) -> None:
        if not self.accept(message_source(msg), DRIVE_TOPIC):
            return
        rates = self._values(msg, DRIVE_TOPIC)
        if rates is None or self.steer_angle is None:
            return
        self.received += 1
        self.command(self.steer_angle, self.steer_rate, rates)
