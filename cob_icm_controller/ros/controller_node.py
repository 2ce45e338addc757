"""icm_controller: Twist sources in, wheel-module set points out, once per cycle at rate_hz.

Topics (relative names; QoS reliable, volatile, depth 10):

* subscribes geometry_msgs/Twist or TwistStamped (whichever the publishers send, see
  :mod:`.sources`) on each of ``sources`` (default ``cmd_vel/joy`` 100, ``cmd_vel/arm`` 50,
  ``cmd_vel/nav`` 10, ``cmd_vel`` 0) and sensor_msgs/JointState on ``joint_states``;
* publishes the odometry (:mod:`.odometry`), ``robot_description`` and ``icm_markers``
  (:mod:`.scene`); with ``output: forward`` the set points as ros2_control forward
  commands (:mod:`.forward`) instead of wheel_commands;
* publishes trajectory_msgs/JointTrajectory on ``wheel_commands`` (header frame_id: the
  controller's name, host and pid, which fake_base follows), geometry_msgs/
  Vector3Stamped on ``icm_state`` and ``icm_target`` (x = rho, y = phi, z = theta),
  geometry_msgs/TwistStamped on ``cmd_vel_active`` and diagnostic_msgs/DiagnosticArray on
  ``diagnostics``, all five once per cycle with the same stamp.

Each cycle fills message objects built once (joint names, frame ids and the diagnostic
keys are set at start-up and when a parameter change rebuilds the core); icm_state,
icm_target, cmd_vel_active and diagnostics are only filled and published while something
subscribes to them (a message without a subscriber is delivered to nobody; counted by the
middleware's matched subscriptions).  wheel_commands is published every cycle, as the CDR
bytes of that message serialized once, with the cycle's stamp and set points packed in
(:class:`~cob_icm_controller.ros.convert.TrajectoryTemplate`); joint_states are taken as
bytes too (a raw subscription) and read by
:class:`~cob_icm_controller.ros.convert.JointStateReader`, no message object built: the
same messages on the wire, a fraction of the CPU time.

Arbitration: the freshest Twist of the highest-priority source younger than
``command_timeout`` is the target.  With no fresh source the target is rho = 0 with the last
phi and theta: the controller core's rho loop brings the base to rest within its
acceleration limit and the wheels keep their steering angles.

Bad input: a Twist with a non-finite field is refused whole (``rejected_twists``); a finite
one with a component beyond 1e6 is first scaled down along its own direction (so that no
square overflows), and a target beyond the base's limits is scaled down along its (phi,
theta) by the core (``limited_twists``, once per message tracked).  JointStates are merged
by joint name (any order, any subset); malformed ones are refused (``rejected_joint_states``).
Every refusal is logged at most once a second.

Feedback loss: when some wheel joint has not been measured for ``feedback_timeout``
(checked every cycle), diagnostics go to ERROR (naming the joints in ``stale_joints``) and
the target becomes rest (rho ramps down within its limit, steering angles held); when
joint_states come back the core is reset to the measured state, as at start-up.
A second source of the wheel joints: messages that disagree with the fresh measurement
beyond the wheels' limits are refused (``disagreeing_joint_states``); while they come
again and again and for a second after, diagnostics are at ERROR, the target is rest and
the guard holds each command to the previous one (JointFeedback.limit); then the core
restarts from the measured state.

Start-up: nothing is commanded until every wheel joint has been seen on ``joint_states``;
then the controller core is reset to the measured state (no jump in any set point).  Until
then only diagnostics are published (level WARN, "waiting for joint_states").

Output guard: every command passes :class:`~cob_icm_controller.core.guard.OutputGuard`
(within every motor's rate and acceleration limits relative to the previous command, the
time elapsed since it and the measured wheel states; corrected cycles counted in
``guard_corrected_cycles``).  Gains that make the paper core's discrete loop unstable at
``rate_hz`` are refused with the reason.  A cycle more than two periods late, the clock
going back or a change of clock re-seeds the core from joint_states received after it
(``restarts``; the cycles before publish nothing, ``held_cycles``).
:class:`~cob_icm_controller.ros.watch.GraphClockWatch` reports another publisher on
``wheel_commands``, several ``/clock`` publishers and a ``/clock`` standing still (ERROR,
listed in ``problems``), on the wall clock.

Shutdown (``close()``, called by main() on Ctrl-C / SIGTERM): a rest command (rates zero,
steering angles held) is published and its delivery awaited briefly.
"""

from __future__ import annotations

import array
import math
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Twist, TwistStamped, Vector3Stamped
import numpy as np
from rclpy.clock import ClockChange, JumpThreshold
from rclpy.duration import Duration
from rclpy.node import Node
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from ..core.arbitration import Source, select_source
from ..core.base import WheelCommand
from ..core.feedback import JointFeedback
from ..core.guard import OutputGuard, continuity_break
from ..core.icm import icm_to_twist, twist_to_icm
from . import convert
from .controller_settings import ControllerSettings, build_settings
from .cycle_log import CycleLog, guard_command
from .diagnostics import NodeDiagnostics
from .forward import DRIVE_TOPIC, STEER_TOPIC, ForwardOutput, output_mode
from .odometry import OdometryOutput, header_stamp_ns
from .params import CONTROLLER, ParameterGuard, build_or_raise, declared_settings
from .runtime import QOS, LogThrottle, parameter_list, run_main
from .scene import SceneOutput
from .sources import CommandInputs, source_types
from .watch import GraphClockWatch, source_id

NODE_NAME = 'icm_controller'

#: the keys of the controller's diagnostic status, in the order they are published
DIAGNOSTIC_KEYS = (
    'controller', 'rate_hz', 'active_source', 'target_rho', 'target_phi', 'target_theta',
    'icm_rho', 'icm_phi', 'icm_theta', 'max_steer_rate_cmd', 'feedback_age',
    'rejected_twists', 'limited_twists', 'rejected_joint_states', 'disagreeing_joint_states',
    'stale_joints', 'feedback_losses', 'cycles', 'early_cycles', 'guard_corrected_cycles',
    'guard_last', 'restarts', 'held_cycles', 'problems')


# ------------------------------------------------------------------------ the node
def _fill_vector3(msg: Vector3Stamped, xyz, sec: int, nanosec: int) -> None:
    """Set a Vector3Stamped's stamp and its three values (rho, phi, theta for an ICM)."""
    stamp = msg.header.stamp
    stamp.sec, stamp.nanosec = sec, nanosec
    vector = msg.vector
    vector.x, vector.y, vector.z = float(xyz[0]), float(xyz[1]), float(xyz[2])


class IcmControllerNode(Node):
    """The controller node: parameters -> controller core; Twist sources -> wheel set points."""

    def __init__(self, node_name: str = NODE_NAME, *, context=None, namespace: str | None = None,
                 overrides: dict | None = None, **node_options) -> None:
        """Declare the parameters, build the core, wire the topics and the cycle timer.

        ``overrides`` ({name: value}) take precedence over --params-file and -p values; tests
        pass ``use_sim_time`` and the values of config/cob3.yaml this way.
        Raises :class:`~cob_icm_controller.ros.params.ParameterError` (one line) for an
        unusable parameter.
        """
        super().__init__(node_name, context=context, namespace=namespace,
                         parameter_overrides=parameter_list(overrides, context),
                         **node_options)
        #: one message per key and second (rclpy's throttle_duration_sec is costly even
        #: when it suppresses)
        self._throttle = LogThrottle(1.0)
        # parameters: declared with their descriptors, validated by the core
        values, self.settings = declared_settings(self, CONTROLLER, build_settings)
        s = self.settings
        # the node clock, read as the system clock (time.time_ns, the CLOCK_REALTIME rcl's
        # ROS time reads) while no simulated time overrides it: rclpy's Clock.now() costs
        # some us, at 100 joint_states a second; a clock change (use_sim_time set or unset)
        # is noted by a jump callback, called as rclpy switches the override
        self._node_clock = self.get_clock()
        self._sim_time = self._node_clock.ros_time_is_active
        self._clock_jumps = self._node_clock.create_jump_callback(
            JumpThreshold(min_forward=None, min_backward=Duration(nanoseconds=-1),
                          on_clock_change=True),
            post_callback=self._on_clock_change)
        # core objects: the controller, the measured joints, the Twist sources, the guard
        self.controller = s.make_controller()
        self.feedback = JointFeedback(s.base.steer_joints, s.base.drive_joints)
        self._limit_feedback(s)
        self._jumps_seen = 0
        self.sources = [Source(topic, prio) for topic, prio in zip(s.sources, s.priorities)]
        self.output_guard = OutputGuard(s.base, 1.0 / s.rate_hz)
        # the cycle's state and counts (in the diagnostics)
        self.started = False                      # reset from joint_states done
        self.target = np.zeros(3)                 # (rho, phi, theta) of the last cycle
        self.active: Source | None = None
        self.cycles = 0
        #: timer calls refused because they came less than half a period after the last
        #: cycle (an executor's late call for a cycle already run, see _on_cycle)
        self.early_cycles = 0
        self.commands_published = 0
        self.rejected_joint_states = 0
        self.feedback_lost = False                # joint_states older than feedback_timeout
        self.disputed = False                     # two sources of joint_states disagree
        self.feedback_losses = 0
        self.stale_joints: list[str] = []
        self.last_cycle_ns: int | None = None
        self.last_command_stamp_ns: int | None = None
        self.last_command: WheelCommand | None = None
        self.restarts = 0                 # re-seeds from the measured state (stall, clock)
        self.held_cycles = 0              # cycles waiting for fresh joint_states to re-seed
        self._cycle_wall = -math.inf      # steady clock of the last cycle (s)
        self._reseed_after_ns: int | None = None    # steady clock: re-seed from newer ones

        # topics: the inputs, then the outputs; the cycle timer; parameter changes
        # each source takes Twist or TwistStamped, following its publishers (source_types)
        self.inputs = CommandInputs(
            self, self.sources,
            build_or_raise(lambda v: source_types(v['source_types'], len(s.sources)), values),
            QOS, self._on_twist, self._now_ns, self._throttle)
        # joint_states arrive as serialized bytes (raw): read by convert.JointStateReader,
        # no message object built (the most of this node's own CPU time at 100 Hz)
        self._read_joint_state = convert.JointStateReader()
        self._joint_sub = self.create_subscription(JointState, 'joint_states',
                                                   self._on_joint_states, QOS, raw=True)
        self.wheel_commands_pub = self.create_publisher(JointTrajectory, 'wheel_commands', QOS)
        self.icm_state_pub = self.create_publisher(Vector3Stamped, 'icm_state', QOS)
        self.icm_target_pub = self.create_publisher(Vector3Stamped, 'icm_target', QOS)
        self.cmd_vel_active_pub = self.create_publisher(TwistStamped, 'cmd_vel_active', QOS)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, 'diagnostics', QOS)
        self.cycle_log = CycleLog(self, s.base.steer_joints, s.base.drive_joints)
        # output: forward publishes forward_command_controller arrays instead of wheel_commands
        self.source_id = source_id(self)
        self.forward_output = (ForwardOutput(self, QOS, self.source_id, s.base.n_wheels)
                               if build_or_raise(output_mode, values) == 'forward' else None)
        self.odometry_output = OdometryOutput(self, s.base, s.model, QOS)
        self.scene_output = SceneOutput(self, s.base, s.model, QOS, float(values['a']),
                                        float(values['b']))
        self._build_messages()
        self.timer = self.create_timer(1.0 / s.rate_hz, self._on_cycle)
        # the base's command topics: this node writes wheel_commands (both modes) and, with
        # output: forward, the forward topics; any other writer is another controller
        forward = (STEER_TOPIC, DRIVE_TOPIC)
        self.watch = GraphClockWatch(
            self, ('wheel_commands', *(forward if self.forward_output else ())),
            others=() if self.forward_output else forward, on_change=self._on_watch_change)
        self._guard = ParameterGuard(self, CONTROLLER, build_settings, self._apply_settings)
        self.get_logger().info(
            f'{s.controller} controller at {s.rate_hz:g} Hz; sources '
            + ', '.join(f'{t} ({p})' for t, p in zip(s.sources, s.priorities)))

    # ----------------------------------------------------------------- callbacks
    def _on_clock_change(self, jump) -> None:
        """Note a clock change (use_sim_time set or unset) or the clock going back."""
        if jump.clock_change not in (ClockChange.ROS_TIME_ACTIVATED,
                                     ClockChange.ROS_TIME_DEACTIVATED):
            self.watch.note_back(-jump.delta.nanoseconds * 1e-9)
            self._break_continuity()
            return
        self._sim_time = self._node_clock.ros_time_is_active
        self.get_logger().warning(
            'the node clock is now ' + ('simulated time (/clock)' if self._sim_time
                                        else 'the system clock')
            + ': restarting from the measured wheel states at the next cycle')
        self._break_continuity()

    def _break_continuity(self) -> None:
        """Re-seed the core from joint_states received from now on (hold until then)."""
        if self.started and self._reseed_after_ns is None:
            self._reseed_after_ns = time.monotonic_ns()

    def _on_watch_change(self, changed: bool) -> None:
        """Publish the diagnostics when a graph or clock problem appears or goes.

        Also while one lasts with no cycle running (no /clock) to publish them.
        """
        if changed or time.monotonic() - self._cycle_wall > 0.5:
            self._publish_diagnostics(self._now_ns(), None)

    def _now_ns(self) -> int:
        """Return the node clock's time (ns): the same as ``get_clock().now().nanoseconds``."""
        if self._sim_time:
            return self._node_clock.now().nanoseconds
        return time.time_ns()

    def _on_twist(self, source: Source, msg: Twist, received_ns: int | None = None) -> None:
        """Take a source's Twist, as old as ``received_ns`` (default: now)."""
        try:
            twist, _ = convert.bounded_twist(convert.twist_array(msg))
        except convert.MessageError as exc:
            source.rejected += 1
            if self._throttle('twist refused'):
                self.get_logger().warning(f'{source.topic}: refused {exc} '
                                          f'({source.rejected} refused so far)')
            return
        source.twist = twist
        source.received_ns = self._now_ns() if received_ns is None else received_ns
        source.received += 1
        source.unchecked = True

    def _on_joint_states(self, raw: bytes) -> None:
        """Merge one JointState, serialized (the subscription is raw)."""
        try:
            names, position, velocity = self._read_joint_state(raw)
        except convert.MessageError as exc:
            self.rejected_joint_states += 1
            if self._throttle('joint_states refused'):
                self.get_logger().warning(f'refused {exc}')
            return
        now_ns = self._now_ns()
        if now_ns == 0 and self._sim_time:
            # simulated time before the first /clock (fake_base publishes a step's
            # joint_states before its /clock): the receive time is unknown, and stamped 0
            # it would read as half a second old at the first cycle (a spurious "lost")
            return
        stamp = header_stamp_ns(raw)
        refused = self.feedback.disagreeing
        self.feedback.update_values(names, position, velocity, now_ns, stamp)
        if self.feedback.disagreeing == refused:     # (a refused one moves no odometry)
            self.odometry_output.measure(stamp, self.feedback, now_ns)

    def _on_cycle(self) -> None:
        now_ns = self._now_ns()
        last = self.last_cycle_ns
        if last is not None and 0 <= now_ns - last < 0.5e9 / self.settings.rate_hz:
            # never two cycles within half a period: under a message flood the executor's
            # own, late call of a timer the TimerKeeper already ran would step the core
            # twice and publish two commands microseconds apart (a cycle ahead, then a gap)
            self.early_cycles += 1
            return
        self.last_cycle_ns = now_ns
        self._cycle_wall = time.monotonic()
        self.cycles += 1
        if not self.started:
            if not self.feedback.complete:
                self._publish_diagnostics(now_ns, None)
                return
            self.controller.reset(self.feedback.state())
            self.target = np.array([0.0, self.controller.phi, self.controller.theta])
            self.started = True
            self.get_logger().info('started from the measured wheel states')
        s = self.settings
        self._watch_feedback(now_ns)
        if not self._continuous(now_ns):
            self._publish_diagnostics(now_ns, None)
            return
        source = select_source(self.sources, now_ns, int(s.command_timeout * 1e9))
        if source is not self.active:
            self.get_logger().info(f'active source: {source.topic if source else "none"}')
            self.active = source
        if source is None or self.feedback_lost or self.disputed:   # ramp down to rest
            target = np.array([0.0, self.target[1], self.target[2]])
        else:
            icm = twist_to_icm(source.twist, s.model.d_max, self.target[1], self.target[2])
            target = np.array([float(icm.rho), float(icm.phi), float(icm.theta)])
        self.target = target
        cmd = self.cycle_log.step(self.controller, self.output_guard, target, self.feedback,
                                  now_ns, self.last_command_stamp_ns)
        limited = self.controller.limited_target(target)
        if source is not None and source.unchecked:
            source.unchecked = False
            if limited[0] < target[0]:
                source.limited += 1
                if source.limited == 1:     # a steady condition: said once, then counted
                    self.get_logger().warning(
                        f'{source.topic}: Twist beyond the base\'s limits '
                        f'(rho {target[0]:.3g} m/s), scaled down along its direction to rho '
                        f'{limited[0]:.3g} m/s; further ones are counted in diagnostics '
                        '(limited_twists)')
        self._publish_command(cmd, now_ns)
        self.odometry_output.publish()
        self.scene_output.publish(self.controller.icm, cmd.steer_angle, now_ns)
        sec, nanosec = divmod(now_ns, 1_000_000_000)
        if self.icm_state_pub.get_subscription_count():
            msg = self._icm_state_msg
            _fill_vector3(msg, self.controller.icm, sec, nanosec)
            self.icm_state_pub.publish(msg)
        if self.icm_target_pub.get_subscription_count():
            msg = self._icm_target_msg
            _fill_vector3(msg, limited, sec, nanosec)
            self.icm_target_pub.publish(msg)
        if self.cmd_vel_active_pub.get_subscription_count():
            active_twist = icm_to_twist(limited[0], limited[1], limited[2], s.model.d_max)
            msg = self._cmd_vel_active_msg
            stamp = msg.header.stamp
            stamp.sec, stamp.nanosec = sec, nanosec
            twist = msg.twist
            twist.linear.x = float(active_twist[0])
            twist.linear.y = float(active_twist[1])
            twist.angular.z = float(active_twist[2])
            self.cmd_vel_active_pub.publish(msg)
        self._publish_diagnostics(now_ns, cmd)

    def _limit_feedback(self, s: ControllerSettings) -> None:
        """Have the joint feedback refuse states the wheels cannot have moved to."""
        base = s.base
        self.feedback.limit(base.max_steer_rate, base.max_steer_accel, base.max_drive_rate,
                            base.max_drive_accel, s.feedback_timeout)

    def _joint_state_publishers(self) -> str:
        """Name the nodes publishing on joint_states (for the refusal's message)."""
        try:
            infos = self.get_publishers_info_by_topic(self._joint_sub.topic_name)
        except Exception:          # noqa: BLE001 - a graph query during shutdown
            return 'publishers unknown'
        names = sorted({f'{i.node_namespace.rstrip("/")}/{i.node_name}' for i in infos})
        plural = '' if len(infos) == 1 else 's'
        return f'{len(infos)} publisher{plural} on joint_states: {", ".join(names)}'

    # ------------------------------------------------------------ the cycle's steps
    def _continuous(self, now_ns: int) -> bool:
        """Return whether the core may go on from its belief; re-seed it when not.

        After a stall, a clock jump or a clock change the wheels did something the core
        does not know (the base's watchdog braked them): the core restarts from the first
        joint_states received after the break; cycles before those arrive publish nothing.
        """
        if self.feedback.jumps != self._jumps_seen:
            self._jumps_seen = self.feedback.jumps
            self.get_logger().warning('joint_states jumped after their source had gone '
                                      'quiet (a restarted base?): restarting from them')
            self._break_continuity()
        last = self.last_command_stamp_ns
        if last is not None and self._reseed_after_ns is None:
            reason = continuity_break((now_ns - last) * 1e-9, 1.0 / self.settings.rate_hz)
            if reason is not None:
                self.get_logger().warning(f'{reason}: restarting from the measured wheel '
                                          f'states')
                self._break_continuity()
        if self.feedback.replacing(now_ns):
            # the base's joint_states went quiet and ones unlike them came: a restarted base
            # (taken once three agree) or a glitch; no command until it is known
            self.held_cycles += 1
            return False
        after = self._reseed_after_ns
        if after is None:
            return True
        if min(self.feedback.wall_ns) <= after:
            self.held_cycles += 1
            return False
        self._reseed_after_ns = None
        self.restarts += 1
        self.controller.reset(self.feedback.state())
        if not self.disputed:
            # (in a dispute the measurement may be the other source's: the guard goes on
            # holding each command to the previous one, a ramp rather than a step to it)
            self.output_guard.forget()
        self.target = np.array([0.0, self.controller.phi, self.controller.theta])
        self.last_command_stamp_ns = None
        return True

    def _watch_feedback(self, now_ns: int) -> None:
        """Note a loss of joint_states (command rest) and a return (restart from them).

        Also a dispute (two sources of the wheel joints, see JointFeedback.limit): rest is
        commanded, the guard holds each command to the previous one instead of a
        measurement that may be the other source's, and when the dispute is over the core
        restarts from the measured state.
        """
        disputed = self.feedback.disputed(time.monotonic_ns())
        if disputed and not self.disputed:
            self.get_logger().error(
                'joint_states jump beyond what the wheels can do from their measured state '
                f'(a second source of the wheel joints? {self._joint_state_publishers()}): '
                'refused; commanding rest until they agree for a second')
        elif self.disputed and not disputed:
            self.get_logger().info('joint_states agree again: restarting from them')
            self._break_continuity()
        self.disputed = disputed
        timeout = self.settings.feedback_timeout
        stale_joints = self.feedback.stale(now_ns, timeout)
        self.stale_joints = stale_joints         # for this cycle's diagnostics
        stale = bool(stale_joints)
        if stale and not self.feedback_lost:
            self.feedback_lost = True
            self.feedback_losses += 1
            if self._throttle('feedback lost'):
                self.get_logger().error(
                    f'joint_states lost (none for {timeout:g} s from '
                    f'{", ".join(stale_joints)}): commanding rest')
        elif not stale and self.feedback_lost:
            self.feedback_lost = False
            self._jumps_seen = self.feedback.jumps     # this reset takes the jump in too
            self.controller.reset(self.feedback.state())
            self.target = np.array([0.0, self.controller.phi, self.controller.theta])
            self.get_logger().info('joint_states back: restarted from the measured wheel '
                                   'states')

    # ------------------------------------------------------------------- outputs
    def _build_messages(self) -> None:
        """Build the message objects every cycle fills (again after a parameter change).

        Publishing serializes a message at once, so one object per topic serves every cycle.
        """
        base = self.settings.base
        traj = JointTrajectory()
        traj.header.frame_id = self.source_id     # names this controller to the base
        traj.joint_names = list(base.steer_joints) + list(base.drive_joints)
        point = JointTrajectoryPoint()
        traj.points = [point]
        self._trajectory_msg, self._trajectory_point = traj, point
        self._trajectory_layout = convert.TrajectoryTemplate.of(traj, point)
        self._icm_state_msg = Vector3Stamped()
        self._icm_target_msg = Vector3Stamped()
        self._cmd_vel_active_msg = TwistStamped()
        self._cmd_vel_active_msg.header.frame_id = 'base_link'
        self._diagnostics = NodeDiagnostics(self, 'ICM control', DIAGNOSTIC_KEYS)

    def _publish_command(self, cmd: WheelCommand, now_ns: int) -> None:
        layout = self._trajectory_layout
        sec, nanosec = divmod(int(now_ns), 1_000_000_000)
        if self.forward_output is not None:
            self.forward_output.publish(cmd)
        elif cmd.later:                   # several points: a message of its own
            msg = JointTrajectory(joint_names=self._trajectory_msg.joint_names,
                                  points=convert.trajectory_points(cmd))
            msg.header.frame_id = self.source_id      # names this controller to the base
            msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
            self.wheel_commands_pub.publish(msg)
        elif layout is not None and -2**31 <= sec < 2**31:
            self.wheel_commands_pub.publish(layout.pack(cmd, sec, nanosec))
        else:
            msg, point = self._trajectory_msg, self._trajectory_point
            stamp = msg.header.stamp
            stamp.sec, stamp.nanosec = sec, nanosec
            point.positions = array.array('d', cmd.steer_angle.tolist()
                                          + cmd.drive_angle.tolist())
            point.velocities = array.array('d', cmd.steer_rate.tolist()
                                           + cmd.drive_rate.tolist())
            point.accelerations = array.array('d', cmd.steer_accel.tolist()
                                              + cmd.drive_accel.tolist())
            self.wheel_commands_pub.publish(msg)
        self.last_command = cmd
        self.last_command_stamp_ns = now_ns
        self.commands_published += 1

    def _publish_diagnostics(self, now_ns: int, cmd: WheelCommand | None) -> None:
        if not self.diagnostics_pub.get_subscription_count():
            return
        s = self.settings
        age = self.feedback.age(now_ns)
        if not self.started:
            level, message = DiagnosticStatus.WARN, 'waiting for joint_states (no command yet)'
        else:
            if self.active is not None:
                level, message = DiagnosticStatus.OK, f'tracking {self.active.topic}'
            elif self.controller.icm[0] > 0.0:
                level, message = DiagnosticStatus.OK, 'no fresh command: ramping down to rest'
            else:
                level, message = DiagnosticStatus.OK, 'no fresh command: at rest'
            if self.feedback_lost:
                level = DiagnosticStatus.ERROR
                message = (f'joint_states stale: {age:.3g} s old (feedback_timeout '
                           f'{s.feedback_timeout:g} s); commanding rest')
            elif self._reseed_after_ns is not None:
                level = DiagnosticStatus.WARN
                message = 'waiting for fresh joint_states to restart from (stall or clock jump)'
            if self.disputed:
                level = DiagnosticStatus.ERROR
                message = ('joint_states jump beyond the wheels\' limits (a second source of '
                           'the wheel joints?): refused, commanding rest')
        if self.watch.problems:
            level = DiagnosticStatus.ERROR
            message = '; '.join(self.watch.problems)
        icm = self.controller.icm
        target = self.target
        values = (                                      # in the order of DIAGNOSTIC_KEYS
            s.controller,
            f'{s.rate_hz:g}',
            self.active.topic if self.active else '',
            f'{target[0]:.6g}', f'{target[1]:.6g}', f'{target[2]:.6g}',
            f'{icm[0]:.6g}', f'{icm[1]:.6g}', f'{icm[2]:.6g}',
            f'{float(np.max(np.abs(cmd.steer_rate))):.6g}' if cmd is not None else '',
            f'{age:.6g}',
            str(sum(src.rejected for src in self.sources)),
            str(sum(src.limited for src in self.sources)),
            str(self.rejected_joint_states),
            str(self.feedback.disagreeing),
            ' '.join(self.stale_joints) if self.started else '',
            str(self.feedback_losses),
            str(self.cycles),
            str(self.early_cycles),
            str(self.output_guard.corrected),
            self.output_guard.last_correction,
            str(self.restarts),
            str(self.held_cycles),
            '; '.join(self.watch.problems),
        )
        self._diagnostics.publish(self.diagnostics_pub, now_ns, level, message, values)

    # ------------------------------------------------------------- runtime changes
    def _apply_settings(self, settings: ControllerSettings) -> None:
        old = self.settings
        self.settings = settings
        controller = settings.make_controller()
        controller.continue_from(self.controller)
        self.controller = controller
        self.odometry_output.odometry.model = settings.model
        self._limit_feedback(settings)
        guard = OutputGuard(settings.base, 1.0 / settings.rate_hz)
        guard.previous, guard.corrected = self.output_guard.previous, self.output_guard.corrected
        self.output_guard = guard
        self._build_messages()
        if settings.rate_hz != old.rate_hz:
            self.destroy_timer(self.timer)
            self.timer = self.create_timer(1.0 / settings.rate_hz, self._on_cycle)
        self.get_logger().info('parameters changed: controller rebuilt')

    # ------------------------------------------------------------------ sim time
    def cycle_due(self) -> bool:
        """Return whether the cycle timer is ready and has not run yet (lockstep drivers)."""
        remaining = self.timer.time_until_next_call()
        return remaining is not None and remaining <= 0

    def settled(self, t_ns: int) -> bool:
        """Return whether the node's clock reached ``t_ns`` and no cycle is pending."""
        return self.get_clock().now().nanoseconds >= t_ns and not self.cycle_due()

    # ------------------------------------------------------------------ shutdown
    def publish_rest(self) -> bool:
        """Command rest (rates zero, steering angles held); False if nothing was started."""
        if not self.started or self.last_command is None:
            return False
        last = self.last_command
        self._publish_command(WheelCommand.rest(last.steer_angle, last.drive_angle),
                              self.get_clock().now().nanoseconds)
        return True

    def close(self, ramp_limit: float = 2.0) -> None:
        """Bring the base to rest within its limits before the node goes.

        The core's own ramp-down (target rho 0, steering angles kept: what a command
        timeout does) runs at ``rate_hz`` on the wall clock, each cycle published, for at
        most ``ramp_limit`` s; then rest is commanded and its delivery awaited briefly.  A
        rest command from full speed would have every wheel brake at its own limit, and
        the wheels would disagree (0.09 m/s of slip against 0.006 for the ramp).  On
        simulated time there is no ramp: when the run that drives the clock has ended,
        time stands still, and the rest command is all that is sent.
        """
        if not self.started or self.last_command is None:
            return
        if self.get_parameter('use_sim_time').value:
            ramp_limit = 0.0
        period = 1.0 / self.settings.rate_hz
        target = np.array([0.0, self.target[1], self.target[2]])
        stamp = self.get_clock().now().nanoseconds
        deadline = time.monotonic() + ramp_limit
        while time.monotonic() < deadline and not self._commanded_rest():
            stamp += int(round(period * 1e9))
            measured = self.feedback.state()
            cmd, _, _ = guard_command(self.output_guard, self.controller.step(target, measured),
                                      self.feedback, measured, stamp, self.last_command_stamp_ns)
            self._publish_command(cmd, stamp)
            time.sleep(period)
        if self.publish_rest():
            self.wheel_commands_pub.wait_for_all_acked(Duration(seconds=0.5))

    def _commanded_rest(self) -> bool:
        """Return whether the last command has every wheel at rest (within 1e-6 rad/s)."""
        last = self.last_command
        return bool(np.all(np.abs(last.steer_rate) < 1e-6)
                    and np.all(np.abs(last.drive_rate) < 1e-6))


def main(args=None) -> int:
    """Run icm_controller (``icm_controller --ros-args --params-file config/cob3.yaml``)."""
    return run_main(NODE_NAME, args, lambda context: [IcmControllerNode(context=context)])


if __name__ == '__main__':
    raise SystemExit(main())
