"""``cycle_inputs``: what icm_controller's core and output guard took in, once per cycle.

Each cycle the node computes its command through :meth:`CycleLog.step`: the controller
core's step, then the output guard (:class:`~cob_icm_controller.core.guard.OutputGuard`),
and publishes a sensor_msgs/JointState (the closest standard type: a custom message would
need a rosidl build) holding the cycle's inputs:

* ``header.stamp``: the cycle's clock reading, the stamp of that cycle's wheel_commands;
* ``header.frame_id``: the cycle's event -- ``''``, ``'reseed'`` (the core was reset from the
  measured wheel states before this step: at start-up, after a feedback loss, a stall or a
  clock jump) or ``'rebuilt'`` (a parameter change replaced the core);
* ``name``: the steer joints, the drive joints, then :data:`EXTRA_NAMES`;
* ``position``: the measured joint positions the core and the guard were given, then

  - ``target_rho``, ``target_phi``, ``target_theta``: the target ICM after arbitration
    (m/s, rad, rad);
  - ``elapsed``: s since the previous cycle (NaN at the first);
  - ``guard_elapsed``: s since the previously published command, the guard's time step
    (NaN: none since the core was last re-seeded);
  - ``guard_measured``: 1 when the measurement was fresh and bounded the command, 0 when
    it was too old and only the previous command and the limits did;
  - ``guard_previous``: 1 when the guard held the previous command, 0 when it had none
    (start-up, after a re-seed that dropped it);
  - ``guard_period``, ``guard_lag``: the guard's control period and measurement lag (s);
  - ``guard_corrected``: 1 when the guard replaced some value of the core's command;

* ``velocity``: the measured joint velocities, then zeros.

From these ``replay --check`` re-runs the core and the guard cycle by cycle and compares the
result with the recorded wheel_commands, whatever the timing of the run was: the two inputs
that depend on the wall clock (how old the measurement was, the time between commands) are
recorded as the guard saw them.
"""

from __future__ import annotations

import math
import time
from typing import Any, Sequence

from sensor_msgs.msg import JointState

from ..core.base import WheelCommand, WheelState
from ..core.guard import OutputGuard
from .runtime import QOS

__all__ = ['CycleLog', 'EXTRA_NAMES', 'REBUILT', 'RESEED', 'TOPIC', 'guard_command']

TOPIC = 'cycle_inputs'
RESEED = 'reseed'
REBUILT = 'rebuilt'
#: names of the entries after the joints
EXTRA_NAMES = ('target_rho', 'target_phi', 'target_theta', 'elapsed', 'guard_elapsed',
               'guard_measured', 'guard_previous', 'guard_period', 'guard_lag',
               'guard_corrected')


def guard_command(guard: OutputGuard, raw: WheelCommand, feedback: Any, measured: WheelState,
                  now_ns: int, last_command_ns: int | None
                  ) -> tuple[WheelCommand, float | None, bool]:
    """Return ``guard.apply``'s command for the core's ``raw``, its time step and freshness.

    The time step is the time since the previously published command (``last_command_ns``;
    None: none since the core was re-seeded); ``measured`` (``feedback.state()``) bounds the
    command only while every joint was measured within the guard's period on the steady
    and the node clock (``feedback.fresh``) and the measurement is not in dispute (two
    sources of the joints disagree, ``feedback.disputed``).  Returns (command, time step in
    s or None, fresh).
    """
    elapsed = None if last_command_ns is None else (now_ns - last_command_ns) * 1e-9
    wall_ns = time.monotonic_ns()
    fresh = feedback.fresh(now_ns, wall_ns, guard.period) and not feedback.disputed(wall_ns)
    return guard.apply(raw, measured if fresh else None, elapsed), elapsed, fresh


class CycleLog:
    """Step a controller core and the output guard; publish what they took on ``cycle_inputs``."""

    def __init__(self, node: Any, steer_joints: Sequence[str],
                 drive_joints: Sequence[str]) -> None:
        """Create the publisher (relative name, in the node's namespace)."""
        self.publisher = node.create_publisher(JointState, TOPIC, QOS)
        self._msg = JointState()
        self._msg.name = [*steer_joints, *drive_joints, *EXTRA_NAMES]
        self._zeros = [0.0] * len(self._msg.name)
        self._controller: Any = None
        self._last: Any = None
        self._last_ns: int | None = None

    def step(self, controller: Any, guard: OutputGuard, target: Any, feedback: Any,
             now_ns: int, last_command_ns: int | None) -> WheelCommand:
        """Return the cycle's command: ``controller.step``, then ``guard.apply``; log both.

        ``feedback``: the node's joint feedback (its ``state()`` is the measurement, its
        ``wall_ns`` says when each joint was measured on the steady clock);
        ``last_command_ns``: the stamp of the previously published command (None: none
        since the core was re-seeded).  A reset shows as the core's last command no longer
        being the one this log saw it return; a rebuilt core as another core object.
        """
        if controller is not self._controller:
            event = RESEED if self._controller is None else REBUILT
        elif controller.last is not self._last:
            event = RESEED
        else:
            event = ''
        measured = feedback.state()
        raw = controller.step(target, measured)
        self._controller, self._last = controller, controller.last
        had_previous = guard.previous is not None
        corrected = guard.corrected
        command, guard_elapsed, fresh = guard_command(guard, raw, feedback, measured, now_ns,
                                                      last_command_ns)
        elapsed = math.nan if self._last_ns is None else (now_ns - self._last_ns) * 1e-9
        self._last_ns = now_ns
        if self.publisher.get_subscription_count():
            msg = self._msg
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(now_ns), 1_000_000_000)
            msg.header.frame_id = event
            msg.position = [
                *measured.steer_angle.tolist(), *measured.drive_angle.tolist(),
                float(target[0]), float(target[1]), float(target[2]), elapsed,
                math.nan if guard_elapsed is None else guard_elapsed, float(fresh),
                float(had_previous), guard.period, guard.lag,
                float(guard.corrected != corrected)]
            velocity = self._zeros[:]
            n = 2 * len(measured.steer_rate)
            velocity[:n] = [*measured.steer_rate.tolist(), *measured.drive_rate.tolist()]
            msg.velocity = velocity
            self.publisher.publish(msg)
        return command
