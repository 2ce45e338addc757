"""teleop_joy: sensor_msgs/Joy (from any ROS joy driver) to geometry_msgs/Twist.

Subscribes ``joy``, publishes ``cmd_vel/joy`` (the controller's highest-priority source).
Parameters follow teleop_twist_joy: ``axis_linear.x``, ``axis_linear.y``,
``axis_angular.yaw`` pick the axes (-1 = unused), ``scale_*`` their full-deflection speeds,
``scale_*_turbo`` the speeds while ``enable_turbo_button`` is held.  With
``require_enable_button`` the base moves only while ``enable_button`` (the dead-man) or the
turbo button is held; on release one zero Twist is sent.  A Joy message with fewer axes or
buttons than configured, or a non-finite axis, is refused with a reason logged at most once a
second and counted in diagnostic_msgs/DiagnosticArray on ``~/diagnostics``
(``teleop_joy/diagnostics``, once a second: ``joy_received``, ``joy_refused``,
``last_refusal``).  A refused message publishes nothing: a Twist already sent times out in
the controller.
"""

from __future__ import annotations

import math

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Twist
from rclpy.duration import Duration
from rclpy.node import Node
from sensor_msgs.msg import Joy

from . import convert
from .diagnostics import NodeDiagnostics
from .params import TELEOP_JOY, declare
from .runtime import QOS, LogThrottle, parameter_list, run_main

NODE_NAME = 'teleop_joy'
AXES = ('linear.x', 'linear.y', 'angular.yaw')
#: the keys of teleop_joy's diagnostic status, in the order they are published
DIAGNOSTIC_KEYS = ('joy_received', 'joy_refused', 'last_refusal')


class JoyTeleopNode(Node):
    """Turns gamepad axes into a Twist while the dead-man button is held."""

    def __init__(self, node_name: str = NODE_NAME, *, context=None, namespace: str | None = None,
                 overrides: dict | None = None, **node_options) -> None:
        """Declare the parameters and wire joy -> cmd_vel/joy."""
        super().__init__(node_name, context=context, namespace=namespace,
                         parameter_overrides=parameter_list(overrides, context),
                         **node_options)
        #: one message per key and second (rclpy's throttle_duration_sec is costly even
        #: when it suppresses)
        self._throttle = LogThrottle(1.0)
        self._values = declare(self, TELEOP_JOY)
        self._apply(self._values)
        # runtime changes (ros2 param set): the descriptors' ranges are checked by rclpy,
        # then all of the change is applied at once
        self.add_on_set_parameters_callback(self._on_set)
        self.refused = 0
        self.received = 0
        self.last_refusal = ''
        self._reported = 0
        self._moving = False
        self.publisher = self.create_publisher(Twist, 'cmd_vel/joy', QOS)
        self._sub = self.create_subscription(Joy, 'joy', self._on_joy, QOS)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, '~/diagnostics', QOS)
        self._diagnostics = NodeDiagnostics(self, 'Joy to Twist', DIAGNOSTIC_KEYS)
        self._diag_timer = self.create_timer(1.0, self.publish_diagnostics)

    def _apply(self, v: dict) -> None:
        """Take the parameter values into use."""
        self.axes = [int(v[f'axis_{a}']) for a in AXES]
        self.scale = [float(v[f'scale_{a}']) for a in AXES]
        self.scale_turbo = [float(v[f'scale_{a.split(".")[0]}_turbo.{a.split(".")[1]}'])
                            for a in AXES]
        self.enable_button = int(v['enable_button'])
        self.turbo_button = int(v['enable_turbo_button'])
        self.require_enable = bool(v['require_enable_button'])
        self.deadzone = float(v['deadzone'])

    def _on_set(self, params):
        """Apply a validated runtime change as a whole."""
        from rcl_interfaces.msg import SetParametersResult
        values = dict(self._values)
        for p in params:
            if p.name in values:
                values[p.name] = p.value
        try:
            self._apply(values)
        except (TypeError, ValueError) as exc:
            self._apply(self._values)
            return SetParametersResult(successful=False, reason=str(exc))
        self._values = values
        return SetParametersResult(successful=True)

    def publish_diagnostics(self) -> None:
        """Publish the Joy counts; WARN when messages were refused since the last report."""
        new, self._reported = self.refused - self._reported, self.refused
        level, message = ((DiagnosticStatus.WARN, f'{new} Joy refused, last: '
                           f'{self.last_refusal}') if new else (DiagnosticStatus.OK, 'running'))
        self._diagnostics.publish(self.diagnostics_pub, self.get_clock().now().nanoseconds,
                                  level, message,
                                  (self.received, self.refused, self.last_refusal))

    def _check(self, msg: Joy) -> str | None:
        """Return why a Joy message cannot be used, or None."""
        need_axes = max(self.axes) + 1
        if len(msg.axes) < need_axes:
            return (f'Joy has {len(msg.axes)} axes, the configured axes need {need_axes} '
                    f'(axis_linear.x/axis_linear.y/axis_angular.yaw = {self.axes})')
        buttons = [self.enable_button if self.require_enable else -1, self.turbo_button]
        need_buttons = max(buttons) + 1
        if len(msg.buttons) < need_buttons:
            return (f'Joy has {len(msg.buttons)} buttons, enable_button/enable_turbo_button '
                    f'need {need_buttons}')
        if not all(math.isfinite(msg.axes[i]) for i in self.axes if i >= 0):
            return 'Joy has a non-finite axis value'
        return None

    def _on_joy(self, msg: Joy) -> None:
        self.received += 1
        reason = self._check(msg)
        if reason is not None:
            self.refused += 1
            self.last_refusal = reason
            if self._throttle('joy refused'):
                self.get_logger().warning(f'refused: {reason} ({self.refused} refused so far)')
            return
        turbo = self.turbo_button >= 0 and msg.buttons[self.turbo_button] == 1
        enabled = (not self.require_enable) or msg.buttons[self.enable_button] == 1
        if turbo or enabled:
            scale = self.scale_turbo if turbo else self.scale
            values = []
            for axis, k in zip(self.axes, scale):
                value = msg.axes[axis] if axis >= 0 else 0.0
                values.append(k * value if abs(value) > self.deadzone else 0.0)
            self.publisher.publish(convert.twist_msg(values))
            self._moving = True
        elif self._moving:                  # dead-man released: stop once, then stay quiet
            self.publisher.publish(Twist())
            self._moving = False

    def close(self) -> None:
        """Publish a zero Twist if the base was being driven."""
        if self._moving:
            self.publisher.publish(Twist())
            self.publisher.wait_for_all_acked(Duration(seconds=0.5))


def main(args=None) -> int:
    """Run teleop_joy (``teleop_joy --ros-args -p enable_button:=4``)."""
    return run_main(NODE_NAME, args, lambda context: [JoyTeleopNode(context=context)])


if __name__ == '__main__':
    raise SystemExit(main())
