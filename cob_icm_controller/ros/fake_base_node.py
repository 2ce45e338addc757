"""fake_base: the wheel-module plant of the core behind topics, optionally the time master.

Topics (relative names; QoS reliable, volatile, depth 10):

* subscribes trajectory_msgs/JointTrajectory on ``wheel_commands`` (mapped by joint name;
  wrong names or lengths are refused with a logged reason);
* publishes sensor_msgs/JointState on ``joint_states`` (eight joints, position and
  velocity), nav_msgs/Odometry on ``odom`` (``odom_frame`` -> ``base_frame``, pose
  integrated from the forward-kinematics twist) and std_msgs/Float64 on ``wheel_slip``, once
  per integration step of 1/``rate_hz``;
* with ``publish_clock``: rosgraph_msgs/Clock on ``/clock``.

The plant (core.plant.WheelModulePlant) enforces the steer/drive rate and acceleration
limits, delays commands by ``delay`` and brakes the wheels to rest within their limits when
no command came for ``command_timeout``.

Time.  Without ``publish_clock`` a timer on the node clock (wall time, or /clock with
use_sim_time) advances the plant by the time elapsed since the last tick.  With
``publish_clock`` the node is the time master: :meth:`FakeBaseNode.step` advances the plant
by exactly one step of 1/rate_hz, publishes the wheel states stamped with the new simulated
time and then /clock.  ``real_time_factor`` > 0 calls step() from a wall-clock timer
(simulated seconds per wall second); 0 calls it as fast as the executor goes.  A lockstep
driver (``ros.lockstep``, used by ``cob-icm demo --fast`` and the tests) builds the node with
``external_stepping=True`` and calls step() itself, letting the other nodes react between
steps.
"""

from __future__ import annotations

import math

import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from nav_msgs.msg import Odometry
from trajectory_msgs.msg import JointTrajectory

from ..core.base import BaseModel, ConfigError, WheelState
from ..core.config import base_config, plant_config
from ..core.plant import WheelModulePlant
from . import convert
from .params import FAKE_BASE, ParameterGuard, build_or_raise, declare
from .runtime import QOS, parameter_list, run_main

NODE_NAME = 'fake_base'
MAX_REALTIME_STEP = 0.1     # s: a stalled wall-clock tick is not integrated beyond this


def integrate_pose(pose: np.ndarray, twist: np.ndarray, dt: float) -> np.ndarray:
    """Return the pose (x, y, yaw) after moving with body twist (v_x, v_y, omega) for dt s.

    Exact for a constant twist: the base follows a circular arc (a line when omega = 0).
    """
    x, y, yaw = pose
    vx, vy, w = twist
    turn = w * dt
    if abs(turn) < 1e-9:
        sin_term, cos_term = dt, 0.5 * turn * dt      # sin(wt)/w, (1 - cos(wt))/w
    else:
        sin_term, cos_term = math.sin(turn) / w, (1.0 - math.cos(turn)) / w
    dx = sin_term * vx - cos_term * vy                 # in the start frame
    dy = cos_term * vx + sin_term * vy
    c, s = math.cos(yaw), math.sin(yaw)
    yaw_new = math.atan2(math.sin(yaw + turn), math.cos(yaw + turn))
    return np.array([x + c * dx - s * dy, y + s * dx + c * dy, yaw_new])


class FakeBaseSettings:
    """The fake base's validated settings."""

    def __init__(self, values: dict) -> None:
        """Build the core configs (raises ConfigError for unusable values)."""
        self.base = base_config(values)
        self.plant = plant_config(values)
        self.rate_hz = float(values['rate_hz'])
        self.step_ns = int(round(1e9 / self.rate_hz))
        self.publish_clock = bool(values['publish_clock'])
        self.real_time_factor = float(values['real_time_factor'])
        angles = [float(a) for a in values['initial_steer_angles']]
        n = self.base.n_wheels
        if not any(angles):                              # the default: every wheel at 0
            angles = [0.0] * n
        if len(angles) != n:
            raise ConfigError(f'parameter initial_steer_angles needs {n} values (one per '
                              f'steering axis), got {len(angles)}')
        self.initial_steer_angles = np.array(angles)
        self.odom_frame = str(values['odom_frame'])
        self.base_frame = str(values['base_frame'])


class FakeBaseNode(Node):
    """Four simulated wheel modules with limits, delay and command timeout."""

    def __init__(self, node_name: str = NODE_NAME, *, context=None, namespace: str | None = None,
                 overrides: dict | None = None, external_stepping: bool = False,
                 **node_options) -> None:
        """Declare the parameters, build the plant, wire the topics and the stepping timer.

        ``external_stepping`` (with publish_clock) creates no stepping timer: the caller
        drives simulated time through :meth:`step`.
        """
        super().__init__(node_name, context=context, namespace=namespace,
                         parameter_overrides=parameter_list(overrides),
                         **node_options)
        values = declare(self, FAKE_BASE)
        self.settings = build_or_raise(FakeBaseSettings, values)
        s = self.settings
        self.model = BaseModel(s.base)
        n = s.base.n_wheels
        initial = WheelState(s.initial_steer_angles.copy(), np.zeros(n), np.zeros(n),
                             np.zeros(n))
        self.plant = WheelModulePlant(s.base, s.plant, initial)
        self.pose = np.zeros(3)                       # x, y, yaw in odom_frame
        self.twist = np.zeros(3)                      # body twist from the wheels
        self.slip = 0.0
        self.sim_time_ns = 0                          # with publish_clock
        self.steps = 0
        self.commands_received = 0
        self.commands_refused = 0
        self.last_command_stamp_ns: int | None = None
        self._last_tick_ns: int | None = None

        self._command_sub = self.create_subscription(JointTrajectory, 'wheel_commands',
                                                     self._on_command, QOS)
        self.joint_states_pub = self.create_publisher(JointState, 'joint_states', QOS)
        self.odom_pub = self.create_publisher(Odometry, 'odom', QOS)
        self.slip_pub = self.create_publisher(Float64, 'wheel_slip', QOS)
        self.clock_pub = (self.create_publisher(ClockMsg, '/clock', QOS)
                          if s.publish_clock else None)
        self.timer = None
        if s.publish_clock:
            if not external_stepping:
                period = (1.0 / (s.rate_hz * s.real_time_factor)
                          if s.real_time_factor > 0.0 else 0.0)
                self.timer = self.create_timer(period, self.step,
                                               clock=Clock(clock_type=ClockType.STEADY_TIME))
        else:
            self.timer = self.create_timer(1.0 / s.rate_hz, self._on_tick)
        self._guard = ParameterGuard(self, FAKE_BASE, FakeBaseSettings, self._apply_settings)
        mode = ('simulated time, stepped externally' if s.publish_clock and external_stepping
                else f'simulated time, real_time_factor {s.real_time_factor:g}'
                if s.publish_clock else 'node clock')
        self.get_logger().info(f'{n} wheel modules at {s.rate_hz:g} Hz ({mode})')

    # ----------------------------------------------------------------- callbacks
    def _on_command(self, msg: JointTrajectory) -> None:
        base = self.settings.base
        try:
            cmd = convert.wheel_command(msg, base.steer_joints, base.drive_joints)
        except convert.MessageError as exc:
            self.commands_refused += 1
            self.get_logger().warning(f'refused {exc}', throttle_duration_sec=1.0)
            return
        self.plant.command(cmd)
        self.commands_received += 1
        self.last_command_stamp_ns = convert.stamp_ns(msg.header.stamp)

    def _on_tick(self) -> None:
        """Advance by the node-clock time since the last tick and publish."""
        now_ns = self.get_clock().now().nanoseconds
        if self._last_tick_ns is None or now_ns < self._last_tick_ns:
            self._last_tick_ns = now_ns              # first tick, or time jumped back
            self._publish(now_ns)
            return
        dt = min((now_ns - self._last_tick_ns) * 1e-9, MAX_REALTIME_STEP)
        self._last_tick_ns = now_ns
        if dt > 0.0:
            self._advance(dt)
        self._publish(now_ns)

    # ------------------------------------------------------------------ stepping
    def step(self) -> int:
        """Advance simulated time by one step of 1/rate_hz, publish states and /clock.

        The first call publishes the initial state at simulated time 0 without advancing.
        Returns the simulated time (ns) just published.
        """
        if self.steps > 0:
            self._advance(self.settings.step_ns * 1e-9)
            self.sim_time_ns += self.settings.step_ns
        self.steps += 1
        self._publish(self.sim_time_ns)
        if self.clock_pub is not None:
            self.clock_pub.publish(convert.clock_msg(self.sim_time_ns))
        return self.sim_time_ns

    def _advance(self, dt: float) -> None:
        twist_before = self.twist
        state = self.plant.advance(dt)
        twist, slip = self.model.forward(state.steer_angle, state.steer_rate, state.drive_rate)
        self.twist = twist
        self.slip = float(slip)
        # trapezoid on the twist, exact arc for the mean
        self.pose = integrate_pose(self.pose, 0.5 * (twist_before + twist), dt)

    def _publish(self, ns: int) -> None:
        s = self.settings
        self.joint_states_pub.publish(convert.joint_state_msg(
            self.plant.state, s.base.steer_joints, s.base.drive_joints, ns))
        self.odom_pub.publish(convert.odometry_msg(self.pose, self.twist, ns, s.odom_frame,
                                                   s.base_frame))
        self.slip_pub.publish(Float64(data=self.slip))

    # ------------------------------------------------------------- runtime changes
    def _apply_settings(self, settings: FakeBaseSettings) -> None:
        """Take new limits, delay, gains and timeout; the wheels keep their motion."""
        state = self.plant.state
        plant = WheelModulePlant(settings.base, settings.plant, state)
        plant.time = self.plant.time
        self.plant = plant
        self.model = BaseModel(settings.base)
        self.settings = settings
        self.get_logger().info('parameters changed: plant rebuilt')


def main(args=None) -> int:
    """Run fake_base (``fake_base --ros-args --params-file config/cob3.yaml``)."""
    return run_main(NODE_NAME, args, lambda context: [FakeBaseNode(context=context)])


if __name__ == '__main__':
    raise SystemExit(main())
