"""``cycle_inputs``: what icm_controller's core took in, once per cycle, for ``replay --check``.

Each cycle the node steps its controller core through :meth:`CycleLog.step`, which
publishes a sensor_msgs/JointState (the closest standard type: a custom message would need a
rosidl build) holding the cycle's inputs:

* ``header.stamp``: the cycle's clock reading, the stamp of that cycle's wheel_commands;
* ``header.frame_id``: the cycle's event -- ``''``, ``'reseed'`` (the core was reset from the
  measured wheel states before this step: at start-up, after a feedback loss) or
  ``'rebuilt'`` (a parameter change replaced the core);
* ``name``: the steer joints, the drive joints, then ``target_rho``, ``target_phi``,
  ``target_theta``, ``elapsed``;
* ``position``: the measured joint positions the core was given, then the target ICM
  (m/s, rad, rad) after arbitration, then the time since the previous cycle (s; NaN at the
  first);
* ``velocity``: the measured joint velocities, then four zeros.

From these ``replay --check`` re-runs the core cycle by cycle and compares its commands with
the recorded wheel_commands, whatever the timing of the run was.
"""

from __future__ import annotations

import math
from typing import Any, Sequence

from sensor_msgs.msg import JointState

from ..core.base import WheelCommand, WheelState
from .runtime import QOS

__all__ = ['CycleLog', 'EXTRA_NAMES', 'REBUILT', 'RESEED', 'TOPIC']

TOPIC = 'cycle_inputs'
RESEED = 'reseed'
REBUILT = 'rebuilt'
#: names of the entries after the joints
EXTRA_NAMES = ('target_rho', 'target_phi', 'target_theta', 'elapsed')


class CycleLog:
    """Step a controller core and publish what it was given on ``cycle_inputs``."""

    def __init__(self, node: Any, steer_joints: Sequence[str],
                 drive_joints: Sequence[str]) -> None:
        """Create the publisher (relative name, in the node's namespace)."""
        self.publisher = node.create_publisher(JointState, TOPIC, QOS)
        self._msg = JointState()
        self._msg.name = [*steer_joints, *drive_joints, *EXTRA_NAMES]
        self._controller: Any = None
        self._last: Any = None
        self._last_ns: int | None = None

    def step(self, controller: Any, target: Any, measured: WheelState,
             now_ns: int) -> WheelCommand:
        """Return ``controller.step(target, measured)``; publish the cycle's inputs.

        A reset shows as the core's last command no longer being the one this log saw it
        return; a rebuilt core as another core object.
        """
        if controller is not self._controller:
            event = RESEED if self._controller is None else REBUILT
        elif controller.last is not self._last:
            event = RESEED
        else:
            event = ''
        command = controller.step(target, measured)
        self._controller, self._last = controller, controller.last
        elapsed = math.nan if self._last_ns is None else (now_ns - self._last_ns) * 1e-9
        self._last_ns = now_ns
        if self.publisher.get_subscription_count():
            msg = self._msg
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(now_ns), 1_000_000_000)
            msg.header.frame_id = event
            msg.position = [*measured.steer_angle.tolist(), *measured.drive_angle.tolist(),
                            float(target[0]), float(target[1]), float(target[2]), elapsed]
            msg.velocity = [*measured.steer_rate.tolist(), *measured.drive_rate.tolist(),
                            0.0, 0.0, 0.0, 0.0]
            self.publisher.publish(msg)
        return command
