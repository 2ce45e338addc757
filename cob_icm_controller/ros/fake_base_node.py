"""fake_base: the wheel-module plant of the core behind topics, optionally the time master.

Topics (relative names; QoS reliable, volatile, depth 10):

* subscribes trajectory_msgs/JointTrajectory on ``wheel_commands`` (mapped by joint name;
  wrong names or lengths are refused with a logged reason).  One command source is
  followed, named by the header frame_id (icm_controller writes its name, host and pid
  there): the first heard, until it has been silent for ``command_timeout``; commands of
  any other are refused, counted (``second_source_refused``) and named in the diagnostics
  at ERROR.  It also takes std_msgs/Float64MultiArray on ``steer_controller/commands`` and
  ``drive_controller/commands`` (:mod:`.forward`), their source named by the layout's
  label: one source is followed over both forms (a trajectory and a forward controller at
  once is a second source too);
* publishes sensor_msgs/JointState on ``joint_states`` (eight joints, position and
  velocity), nav_msgs/Odometry on ``fake_base/odom`` (its ground truth; ``odom_frame`` ->
  ``base_frame``, pose integrated from the forward-kinematics twist) and std_msgs/Float64
  on ``wheel_slip``, once per integration step of 1/``rate_hz``;
* with ``publish_clock``: rosgraph_msgs/Clock on ``/clock``;
* diagnostic_msgs/DiagnosticArray on ``~/diagnostics`` (``fake_base/diagnostics``; remap it
  to ``diagnostics`` to merge it with the controller's) once per second of its time: the
  counts of commands taken, refused (with the last reason), dropped, and of joint_states
  dropped.

Fault injection: ``drop_probability`` loses each wheel_commands message taken and each
joint_states message to publish with that probability (draws seeded by ``drop_seed``);
``extra_delay`` makes commands act that much later (on top of ``delay``) and publishes
joint_states that much late (the state and stamp of then).  odom and wheel_slip always tell
what the wheels really do.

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

Each step fills message objects built once (joint names and frame ids are set at start-up
and when a parameter change rebuilds the plant); odom and wheel_slip are only filled and
published while something subscribes to them (a message without a subscriber is delivered
to nobody).  joint_states, /clock and diagnostics are published every time.
"""

from __future__ import annotations

import array
from collections import deque
import math

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from nav_msgs.msg import Odometry
import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from trajectory_msgs.msg import JointTrajectory

from ..core.base import BaseModel, ConfigError, WheelState
from ..core.config import base_config, plant_config
from ..core.odometry import integrate_pose
from ..core.plant import WheelModulePlant
from . import convert
from .diagnostics import NodeDiagnostics
from .forward import ForwardInput
from .params import FAKE_BASE, ParameterGuard, declared_settings
from .runtime import QOS, LogThrottle, parameter_list, run_main
from .watch import SourceLock

NODE_NAME = 'fake_base'
#: the keys of fake_base's diagnostic status, in the order they are published
DIAGNOSTIC_KEYS = ('commands_received', 'commands_refused', 'last_refusal', 'commands_dropped',
                   'second_source_refused', 'joint_states_dropped', 'plant_steps',
                   'clipped_steps', 'wheel_slip')
MAX_REALTIME_STEP = 0.1     # s: a stalled wall-clock tick is not integrated beyond this


class FakeBaseSettings:
    """The fake base's validated settings."""

    def __init__(self, values: dict) -> None:
        """Build the core configs (raises ConfigError for unusable values)."""
        self.base = base_config(values)
        delay, extra = float(values['delay']), float(values['extra_delay'])
        if delay + extra > 10.0:
            raise ConfigError(f'parameters delay + extra_delay = {delay + extra!r} s must not '
                              f'exceed 10.0 s')
        self.plant = plant_config({**values, 'delay': delay + extra})
        self.extra_delay = extra
        self.extra_delay_ns = int(round(extra * 1e9))
        self.drop_probability = float(values['drop_probability'])
        self.drop_seed = int(values['drop_seed'])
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
                         parameter_overrides=parameter_list(overrides, context),
                         **node_options)
        #: one message per key and second (rclpy's throttle_duration_sec is costly even
        #: when it suppresses)
        self._throttle = LogThrottle(1.0)
        _, self.settings = declared_settings(self, FAKE_BASE, FakeBaseSettings)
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
        self.commands_dropped = 0
        self.joint_states_dropped = 0
        self.last_refusal = ''
        self.last_command_stamp_ns: int | None = None   # also of dropped ones (lockstep)
        self._last_tick_ns: int | None = None
        self._rng = np.random.default_rng(s.drop_seed)
        self._late = self._late_buffer(s, ())           # (ns, state) for extra_delay
        self._reported = (0, 0, 0, 0)          # refused, dropped, second-source counts
        self._next_report_ns: int | None = None

        #: one command source: a second writer's commands are refused (SourceLock)
        self._source_lock = SourceLock(int(s.plant.command_timeout * 1e9))
        self._command_sub = self.create_subscription(JointTrajectory, 'wheel_commands',
                                                     self._on_command, QOS)
        # ros2_control's forward-command form: steer_controller/ and drive_controller/commands
        self._forward = ForwardInput(self, n, QOS, self._on_forward_command, self._forward_now,
                                     self._refuse_command, self._accept_source)
        self.joint_states_pub = self.create_publisher(JointState, 'joint_states', QOS)
        self.odom_pub = self.create_publisher(Odometry, 'fake_base/odom', QOS)
        self.slip_pub = self.create_publisher(Float64, 'wheel_slip', QOS)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, '~/diagnostics', QOS)
        self._diagnostics = NodeDiagnostics(self, 'wheel modules', DIAGNOSTIC_KEYS)
        self.clock_pub = (self.create_publisher(ClockMsg, '/clock', QOS)
                          if s.publish_clock else None)
        self._build_messages()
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
    def _accept_source(self, source: str, topic: str) -> bool:
        """Return whether to take a command of ``source`` (one source over all forms)."""
        lock = self._source_lock
        if lock.accept(source, self.get_clock().now().nanoseconds):
            return True
        # the graph is looked up at most once a second: a flood of refused commands
        # must not cost a graph query each
        if self._throttle('second source'):
            self.last_refusal = (f'{topic} of a second source {lock.refused_source!r}'
                                 f' (following {lock.source!r}; publishers: '
                                 f'{self._command_writers()})')
            self.get_logger().error(f'refused {self.last_refusal} '
                                    f'({lock.refused} refused so far)')
        return False

    def _on_command(self, msg: JointTrajectory) -> None:
        if not self._accept_source(msg.header.frame_id, 'wheel_commands'):
            return
        base = self.settings.base
        try:
            cmd = convert.wheel_command(msg, base.steer_joints, base.drive_joints)
        except convert.MessageError as exc:
            self.commands_refused += 1
            self.last_refusal = str(exc)
            if self._throttle('command refused'):
                self.get_logger().warning(f'refused {exc} ({self.commands_refused} refused '
                                          f'so far)')
            return
        self.last_command_stamp_ns = convert.stamp_ns(msg.header.stamp)
        if self._lost():
            self.commands_dropped += 1
            return
        self.plant.command(cmd)
        self.commands_received += 1

    def _forward_now(self) -> int:
        """Return the time (ns) a forward command arrives: simulated time when stepping it."""
        if self.settings.publish_clock:
            return self.sim_time_ns
        return self.get_clock().now().nanoseconds

    def _on_forward_command(self, steer_angle, steer_rate, drive_rate) -> None:
        """Give the plant a forward command (steering angles and their rates, drive rates)."""
        self.last_command_stamp_ns = self._forward_now()
        if self._lost():
            self.commands_dropped += 1
            return
        zeros = [0.0] * len(steer_angle)
        self.plant.command_values(steer_angle, steer_rate, zeros, zeros, drive_rate, zeros)
        self.commands_received += 1

    def _refuse_command(self, reason: str) -> None:
        self.commands_refused += 1
        self.last_refusal = reason
        if self._throttle('command refused'):
            self.get_logger().warning(f'refused {reason} ({self.commands_refused} refused '
                                      f'so far)')

    def _command_writers(self) -> str:
        """Return the nodes publishing commands (either form), by namespace and name."""
        topics = [self._command_sub.topic_name] + [sub.topic_name for sub in self._forward.subs]
        infos = [i for topic in topics for i in self.get_publishers_info_by_topic(topic)]
        return ', '.join(sorted({f'{i.node_namespace.rstrip("/")}/{i.node_name}'
                                 for i in infos})) or 'none'

    def _lost(self) -> bool:
        """Draw whether the next message is lost (drop_probability)."""
        p = self.settings.drop_probability
        return p > 0.0 and bool(self._rng.random() < p)

    @staticmethod
    def _late_buffer(settings: FakeBaseSettings, items) -> deque:
        """Return a buffer holding just enough (ns, state) for extra_delay."""
        size = int(math.ceil(settings.extra_delay * settings.rate_hz)) + 2
        return deque(items, maxlen=size)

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
        self.pose = np.array(integrate_pose(self.pose, 0.5 * (twist_before + twist), dt))

    def _build_messages(self) -> None:
        """Build the message objects every step fills (publishing serializes at once)."""
        s = self.settings
        self._joint_state_msg = JointState()
        self._joint_state_msg.name = list(s.base.steer_joints) + list(s.base.drive_joints)
        odom = Odometry()
        odom.header.frame_id = s.odom_frame
        odom.child_frame_id = s.base_frame
        self._odom_msg = odom
        self._slip_msg = Float64()

    def _publish(self, ns: int) -> None:
        self._publish_joint_states(ns)
        if self.odom_pub.get_subscription_count():
            msg = self._odom_msg
            stamp = msg.header.stamp
            stamp.sec, stamp.nanosec = divmod(int(ns), 1_000_000_000)
            pose, twist = self.pose, self.twist
            position = msg.pose.pose.position
            position.x, position.y = float(pose[0]), float(pose[1])
            q = msg.pose.pose.orientation
            q.x, q.y, q.z, q.w = convert.yaw_quaternion(float(pose[2]))
            body = msg.twist.twist
            body.linear.x, body.linear.y = float(twist[0]), float(twist[1])
            body.angular.z = float(twist[2])
            self.odom_pub.publish(msg)
        if self.slip_pub.get_subscription_count():
            msg = self._slip_msg
            msg.data = self.slip
            self.slip_pub.publish(msg)
        if self._next_report_ns is None or ns >= self._next_report_ns or ns < (
                self._next_report_ns - 1_000_000_000):
            self._next_report_ns = ns + 1_000_000_000
            self._publish_diagnostics(ns)

    def _publish_joint_states(self, ns: int) -> None:
        """Publish the wheel states of extra_delay ago (or none, when this one is lost)."""
        s = self.settings
        late = self._late
        late.append((ns, self.plant.state))
        due = ns - s.extra_delay_ns
        if late[0][0] > due:                 # nothing old enough yet
            return
        while len(late) > 1 and late[1][0] <= due:
            late.popleft()
        stamp, state = late[0]
        if self._lost():
            self.joint_states_dropped += 1
            return
        msg = self._joint_state_msg
        header_stamp = msg.header.stamp
        header_stamp.sec, header_stamp.nanosec = divmod(int(stamp), 1_000_000_000)
        msg.position = array.array('d', state.steer_angle.tolist()
                                   + state.drive_angle.tolist())
        msg.velocity = array.array('d', state.steer_rate.tolist() + state.drive_rate.tolist())
        self.joint_states_pub.publish(msg)

    def _publish_diagnostics(self, ns: int) -> None:
        counts = (self.commands_refused, self.commands_dropped, self.joint_states_dropped,
                  self._source_lock.refused)
        new = [now - before for now, before in zip(counts, self._reported)]
        self._reported = counts
        if new[3]:
            level, message = (DiagnosticStatus.ERROR,
                              f'{new[3]} commands refused: {self.last_refusal}')
        elif new[0]:
            level, message = (DiagnosticStatus.WARN,
                              f'{new[0]} wheel_commands refused, last: {self.last_refusal}')
        elif new[1] or new[2]:
            level, message = (DiagnosticStatus.OK,
                              f'injected loss: {new[1]} wheel_commands, {new[2]} joint_states')
        else:
            level, message = DiagnosticStatus.OK, 'running'
        values = (                                      # in the order of DIAGNOSTIC_KEYS
            self.commands_received,
            self.commands_refused,
            self.last_refusal,
            self.commands_dropped,
            self._source_lock.refused,
            self.joint_states_dropped,
            self.plant.steps,
            self.plant.clipped_steps,
            f'{self.slip:.6g}',
        )
        self._diagnostics.publish(self.diagnostics_pub, ns, level, message, values)

    # ------------------------------------------------------------- runtime changes
    def _apply_settings(self, settings: FakeBaseSettings) -> None:
        """Take new limits, delay, gains and timeout; the wheels keep their motion."""
        if (settings.base, settings.plant) != (self.settings.base, self.settings.plant):
            self.plant = self.plant.with_config(settings.base, settings.plant)
            self.model = BaseModel(settings.base)
        # else only fault injection changed: the plant keeps its pending commands
        self._late = self._late_buffer(settings, self._late)
        rebuilt = self.plant.config is settings.plant
        self.settings = settings
        self._build_messages()
        self.get_logger().info('parameters changed' + (': plant rebuilt' if rebuilt else ''))


def main(args=None) -> int:
    """Run fake_base (``fake_base --ros-args --params-file config/cob3.yaml``)."""
    return run_main(NODE_NAME, args, lambda context: [FakeBaseNode(context=context)])


if __name__ == '__main__':
    raise SystemExit(main())
