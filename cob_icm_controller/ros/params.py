"""ROS parameters of the nodes: declared with descriptors and ranges, turned into core configs.

Every parameter is declared with a :class:`ParameterDescriptor` carrying its description,
unit and accepted range (``FloatingPointRange`` / ``IntegerRange`` for scalars, the
constraint in words for arrays).  Values come from ``config/cob3.yaml``
(``--ros-args --params-file``) or ``-p name:=value``.

Start-up: :func:`declare` declares a node's parameters one by one and turns rclpy's
``InvalidParameterValueException`` / ``InvalidParameterTypeException`` and the core's
``ConfigError`` into one :class:`ParameterError` line naming the parameter and its range.

Runtime changes: :class:`ParameterGuard` validates a proposed change by building the node's
complete settings from the current values with the proposal applied; a failure refuses the
whole change with the reason, a success is applied in one piece after rclpy stored it.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import re
from typing import Any, Callable, Sequence

from rcl_interfaces.msg import (
    FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult)
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node
from rclpy.parameter import Parameter

from ..core.base import COB3_AXES, COB3_DRIVE_JOINTS, COB3_STEER_JOINTS, ConfigError
from ..core.controllers import CONTROLLERS
from ..core.scenarios import SCENARIOS
from .runtime import StartupError


class ParameterError(StartupError, ValueError):
    """A parameter value is unusable; the message is one line naming it and its range."""


@dataclass(frozen=True)
class Spec:
    """One ROS parameter: name, default (its type fixes the ROS type), meaning and range."""

    name: str
    default: Any
    description: str
    unit: str = ''
    low: float | None = None
    high: float | None = None
    read_only: bool = False
    constraint: str = ''          # words, for arrays and strings
    low_open: bool = False        # the low end itself is refused (by the core's check)

    def range_text(self) -> str:
        """Return the accepted range in words ('[0.1, 1000.0] Hz', '(0.0, 10.0] m')."""
        if self.low is not None:
            text = f'{"(" if self.low_open else "["}{self.low!r}, {self.high!r}]'
        else:
            text = self.constraint
        return f'{text} {self.unit}'.strip() if text else self.unit

    def descriptor(self) -> ParameterDescriptor:
        """Return the rclpy ParameterDescriptor: description, range, read-only flag."""
        description = self.description + (f' [{self.unit}]' if self.unit else '')
        d = ParameterDescriptor(description=description, read_only=self.read_only)
        if self.constraint:
            d.additional_constraints = self.constraint
        if self.low is not None:
            if isinstance(self.default, bool):
                pass
            elif isinstance(self.default, int):
                d.integer_range = [IntegerRange(from_value=int(self.low),
                                                to_value=int(self.high), step=0)]
            elif isinstance(self.default, float):
                d.floating_point_range = [FloatingPointRange(from_value=float(self.low),
                                                             to_value=float(self.high),
                                                             step=0.0)]
            else:
                d.additional_constraints = f'each element in {self.range_text()}'
        return d


# ------------------------------------------------------------------------- the specs
#: The base's geometry and limits: the ``/**`` section of config/cob3.yaml, both nodes.
BASE = (
    Spec('axes_x', [a[0] for a in COB3_AXES], 'steering-axis x positions, front-left first, '
         'counter-clockwise', 'm', -100.0, 100.0, read_only=True),
    Spec('axes_y', [a[1] for a in COB3_AXES], 'steering-axis y positions, same order as axes_x',
         'm', -100.0, 100.0, read_only=True),
    Spec('wheel_radius', 0.075, 'wheel radius', 'm', 0.0, 10.0, low_open=True),
    Spec('wheel_offset', 0.022, 'contact point left of the steering axis', 'm', -1.0, 1.0),
    Spec('steer_drive_coupling', 0.5, 'wheel rad per steering rad through the gear', '',
         -10.0, 10.0),
    Spec('d_max', 1.0, 'scales omega into a speed in the ICM representation (eq 3-8)', 'm',
         0.0, 100.0, low_open=True),
    Spec('max_steer_rate', 24.4, 'steering-motor rate limit', 'rad/s', 0.0, 1e4, low_open=True),
    Spec('max_steer_accel', 100.0, 'steering-motor acceleration limit', 'rad/s^2', 0.0, 1e4,
         low_open=True),
    Spec('max_drive_rate', 12.267, 'drive-motor rate limit', 'rad/s', 0.0, 1e4, low_open=True),
    Spec('max_drive_accel', 20.0, 'drive-motor acceleration limit', 'rad/s^2', 0.0, 1e4,
         low_open=True),
    Spec('steer_joints', list(COB3_STEER_JOINTS), 'steering joint names, axes order', '',
         read_only=True, constraint='one unique name per steering axis'),
    Spec('drive_joints', list(COB3_DRIVE_JOINTS), 'drive joint names, axes order', '',
         read_only=True, constraint='one unique name per steering axis'),
)

#: icm_controller's own parameters (section ``icm_controller``).
CONTROLLER = BASE + (
    Spec('rate_hz', 20.0, 'control rate: wheel_commands, icm_state, icm_target, '
         'cmd_vel_active and diagnostics are published once per cycle', 'Hz', 0.1, 1000.0),
    Spec('controller', 'paper', 'controller core', '',
         constraint=' | '.join(sorted(CONTROLLERS))),
    Spec('command_timeout', 0.5, 'a source is fresh while its last Twist is younger than this; '
         'with no fresh source the base ramps down to rest', 's', 0.001, 60.0),
    Spec('feedback_timeout', 0.5, 'joint_states older than this: diagnostics ERROR and '
         'the base is brought to rest', 's', 0.001, 60.0),
    Spec('sources', ['cmd_vel/joy', 'cmd_vel/arm', 'cmd_vel/nav', 'cmd_vel'],
         'geometry_msgs/Twist input topics', '', read_only=True,
         constraint='unique topic names, as many as priorities'),
    Spec('priorities', [100, 50, 10, 0], 'priority of each source, higher wins', '',
         read_only=True, constraint='one integer per source'),
    Spec('source_types', ['auto', 'auto', 'auto', 'auto'], 'message type of each source: '
         'auto follows its publishers (geometry_msgs/Twist or TwistStamped)', '',
         read_only=True, constraint='auto | Twist | TwistStamped, one per source'),
    Spec('output', 'trajectory', 'set points as JointTrajectory on wheel_commands, or as '
         'Float64MultiArray on steer_controller/commands and drive_controller/commands', '',
         read_only=True, constraint='trajectory | forward'),
    Spec('k_p', 6.0, 'attraction gain of the potential field (eq 19-20)', '', 0.0, 1e4,
         low_open=True),
    Spec('eta', 8.0, 'repulsion strength (eq 16)', '', 0.0, 1e4),
    Spec('r_0', 1.4, 'repulsion influence radius in ellipse units (eq 16)', '', 0.0, 100.0,
         low_open=True),
    Spec('a', 0.5, 'ellipse semi-axis along phi (eq 17)', 'rad', 0.0, 10.0, low_open=True),
    Spec('b', 0.15, 'ellipse semi-axis along theta (eq 17)', 'rad', 0.0, 10.0, low_open=True),
    Spec('k_nu', 4.0, 'friction of the ICM motion (eq 19)', '1/s', 0.0, 1e4, low_open=True),
    Spec('v_max', 1.5 * math.pi, 'ICM speed cap in the (phi, theta) plane (eq 21)', 'rad/s',
         0.0, 1e3, low_open=True),
    Spec('virtual_mass', 1.0, 'mass of the ICM point (the paper integrates with 1)', '',
         0.0, 1e3, low_open=True),
    Spec('rho_gain', 8.0, 'proportional gain of the rho loop', '1/s', 0.0, 1e3, low_open=True),
    Spec('rho_accel_max', 1.0, 'acceleration limit of rho (also the ramp-down rate)',
         'm/s^2', 0.0, 1e3, low_open=True),
    # the sphere controller (controller: sphere); ranges as core.controllers.sphere checks
    Spec('sphere_k_att', 10.0, 'geodesic attraction towards the target', '1/s', 0.0, 1e3,
         low_open=True),
    Spec('sphere_v_max', 3.0 * math.pi, 'ICM speed cap on the unit sphere', 'rad/s', 0.0, 1e3,
         low_open=True),
    Spec('sphere_clearance', 0.12, 'keep-out radius round each singular point', 'rad',
         0.0, 1.0),
    Spec('sphere_influence', 0.35, 'radius where a singular point starts to bend the path',
         'rad', 0.0, 1.5, low_open=True),
    Spec('sphere_push', 20.0, 'push back out from inside the keep-out radius', '1/s',
         0.0, 1e3),
    Spec('sphere_margin', 0.995, 'fraction of each motor limit the planner uses', '',
         0.5, 1.0),
    Spec('sphere_k_near', 3.0, 'ICM speed cap per rad of distance to a singular point',
         '1/s', 0.0, 1e3, low_open=True),
    Spec('sphere_headroom', 0.9, 'fraction of the drive-rate limit rho may use while turning',
         '', 0.1, 1.0),
    Spec('sphere_turn_share', 0.5, 'fraction of the drive acceleration the ICM motion may use',
         '', 0.05, 0.95),
    Spec('sphere_flip_margin', 0.3, 'steering a drive reversal must save', 'rad', 0.0, math.pi),
    Spec('sphere_flip_reach', 0.5, 'at speed, reverse the drives only for a near reversal',
         'rad', 0.0, math.pi),
    Spec('sphere_flip_speed', 0.2, 'below this speed a drive reversal is always allowed',
         'm/s', 0.0, 100.0),
)

#: fake_base's own parameters (section ``fake_base``).
FAKE_BASE = BASE + (
    Spec('rate_hz', 100.0, 'integration step rate; joint_states, odom, wheel_slip (and '
         '/clock) are published once per step', 'Hz', 1.0, 10000.0, read_only=True),
    Spec('delay', 0.01, 'command delay of the wheel modules', 's', 0.0, 10.0),
    Spec('steer_position_gain', 10.0, 'steering motors track the commanded angle with this '
         'feedback', '1/s', 0.0, 1e3),
    Spec('command_timeout', 0.5, 'without wheel_commands for this long the wheels brake to '
         'rest within their limits', 's', 0.001, 1e3),
    Spec('publish_clock', False, 'be the time master: publish /clock, advance simulated time '
         'in steps of 1/rate_hz', '', read_only=True),
    Spec('real_time_factor', 1.0, 'with publish_clock: simulated seconds per wall second, '
         '0 = as fast as possible', '', 0.0, 1000.0, read_only=True),
    Spec('initial_steer_angles', [0.0], 'steering angles at start, one per axis in axes '
         'order (all zeros, of any length: every wheel at 0)', 'rad', -100.0, 100.0,
         read_only=True),
    Spec('odom_frame', 'odom', 'frame of the odometry pose', '', read_only=True),
    Spec('base_frame', 'base_link', 'child frame of the odometry', '', read_only=True),
    # fault injection (tests): lost and late messages; odom and wheel_slip stay the truth
    Spec('drop_probability', 0.0, 'each wheel_commands message taken and each joint_states '
         'message to publish is lost with this probability', '', 0.0, 1.0),
    Spec('drop_seed', 0, 'seed of the message-loss draws (same seed, same losses)', '',
         0, 2**31 - 1, read_only=True),
    Spec('extra_delay', 0.0, 'extra lag of both links: wheel_commands act this much later '
         '(on top of delay), joint_states are published this much late', 's', 0.0, 1.0),
)

#: scenario_player's parameters.
SCENARIO_PLAYER = (
    Spec('d_max', 1.0, 'the ICM representation scale used to turn (rho, phi, theta) into a '
         'Twist (eq 6-8); must match icm_controller', 'm', 0.0, 100.0, low_open=True),
    Spec('scenario', 'fig8', 'scenario name (CONTRACT section 4)', '', read_only=True,
         constraint=' | '.join(sorted(SCENARIOS))),
    Spec('duration', 0.0, 'scenario length, 0 = the scenario default', 's', 0.0, 1e6,
         read_only=True),
    Spec('seed', -1, 'seed of random scenarios, -1 = the scenario default', '', -1, 2**31 - 1,
         read_only=True),
    Spec('rate_hz', 20.0, 'publishing rate', 'Hz', 0.1, 1000.0, read_only=True),
    Spec('topic', 'cmd_vel', 'geometry_msgs/Twist topic to publish on', '', read_only=True),
    Spec('loop', False, 'start over at the end instead of stopping', '', read_only=True),
)

#: teleop_joy's parameters (names as in teleop_twist_joy).
TELEOP_JOY = (
    Spec('axis_linear.x', 1, 'Joy axis for forward speed', '', -1, 64),
    Spec('axis_linear.y', 0, 'Joy axis for sideways speed (-1 = none)', '', -1, 64),
    Spec('axis_angular.yaw', 3, 'Joy axis for the turn rate (-1 = none)', '', -1, 64),
    Spec('scale_linear.x', 0.5, 'forward speed at full deflection', 'm/s', -10.0, 10.0),
    Spec('scale_linear.y', 0.5, 'sideways speed at full deflection', 'm/s', -10.0, 10.0),
    Spec('scale_angular.yaw', 1.0, 'turn rate at full deflection', 'rad/s', -20.0, 20.0),
    Spec('scale_linear_turbo.x', 0.9, 'forward speed with the turbo button', 'm/s',
         -10.0, 10.0),
    Spec('scale_linear_turbo.y', 0.9, 'sideways speed with the turbo button', 'm/s',
         -10.0, 10.0),
    Spec('scale_angular_turbo.yaw', 2.0, 'turn rate with the turbo button', 'rad/s',
         -20.0, 20.0),
    Spec('enable_button', 4, 'dead-man button, held to move', '', 0, 64),
    Spec('enable_turbo_button', 5, 'held instead of enable_button: turbo scales (-1 = none)',
         '', -1, 64),
    Spec('require_enable_button', True, 'move only while a dead-man button is held', ''),
    Spec('deadzone', 0.05, 'axis values below this count as zero', '', 0.0, 1.0),
)

#: teleop_keyboard's parameters.
TELEOP_KEYBOARD = (
    Spec('speed', 0.3, 'linear speed at start', 'm/s', 0.0, 10.0),
    Spec('turn', 0.8, 'turn rate at start', 'rad/s', 0.0, 20.0),
    Spec('speed_step', 1.1, 'factor of one speed step (q/z, w/x, e/c)', '', 1.0, 10.0),
    Spec('max_speed', 1.0, 'linear speed cap', 'm/s', 0.0, 10.0),
    Spec('max_turn', 2.5, 'turn rate cap', 'rad/s', 0.0, 20.0),
    Spec('repeat_rate', 10.0, 'a moving command is republished at this rate (the '
         'controller drops a source after its command_timeout); stopped, one zero Twist '
         'and then silence', 'Hz', 0.1, 1000.0),
    Spec('key_timeout', 0.0, 'stop when no key came for this long, 0 = keep the motion until '
         'a stop key', 's', 0.0, 60.0),
)


# ---------------------------------------------------------------------- declaration
_TYPE_WORDS = {
    Parameter.Type.BOOL: 'a boolean', Parameter.Type.INTEGER: 'an integer',
    Parameter.Type.DOUBLE: 'a floating-point number', Parameter.Type.STRING: 'a string',
    Parameter.Type.BYTE_ARRAY: 'a byte array', Parameter.Type.BOOL_ARRAY: 'a boolean array',
    Parameter.Type.INTEGER_ARRAY: 'an integer array',
    Parameter.Type.DOUBLE_ARRAY: 'an array of floating-point numbers',
    Parameter.Type.STRING_ARRAY: 'a string array', Parameter.Type.NOT_SET: 'not set',
}


def _ros_type(value: Any) -> Parameter.Type:
    return Parameter.Type.from_parameter_value(value)


def plain(value: Any) -> Any:
    """Return a parameter value with arrays (list, tuple, array.array) as lists."""
    if isinstance(value, (str, bytes)) or not hasattr(value, '__len__'):
        return value
    return list(value)


def _given(node: Node, name: str):
    """Return the override given for ``name`` (params file or -p), or None."""
    overrides = getattr(node, '_parameter_overrides', {}) or {}
    given = overrides.get(name)
    return None if given is None else given.value


def _type_error(spec: Spec, given: Any) -> ParameterError:
    want = _TYPE_WORDS.get(_ros_type(spec.default), 'another type')
    got = (f'{_TYPE_WORDS.get(_ros_type(given), "another type")} {given!r}'
           if given is not None else 'another type')
    hint = ''
    if isinstance(spec.default, float) and isinstance(given, int) and not isinstance(given, bool):
        hint = f' (write {float(given)!r})'
    elif (isinstance(spec.default, list) and spec.default
          and isinstance(spec.default[0], float) and isinstance(given, list)):
        hint = ' (write every element with a decimal point)'
    return ParameterError(f'parameter {spec.name} must be {want}{hint}, got {got}'
                          f'; accepted: {spec.range_text() or want}')


def _range_error(spec: Spec, value: Any) -> ParameterError:
    return ParameterError(f'parameter {spec.name} = {value!r} is out of range '
                          f'{spec.range_text()}')


def check_value(spec: Spec, value: Any) -> None:
    """Raise ParameterError when an array element is outside the spec's range."""
    if spec.low is None or not isinstance(value, (list, tuple)):
        return
    for element in value:
        if not (isinstance(element, (int, float)) and math.isfinite(element)
                and spec.low <= element <= spec.high):
            raise ParameterError(f'parameter {spec.name}: element {element!r} is out of range '
                                 f'{spec.range_text()}')


def declare(node: Node, specs: Sequence[Spec]) -> dict:
    """Declare every spec on ``node`` and return {name: value}.

    Raises :class:`ParameterError` (one line: the parameter and its accepted range) for the
    first value rclpy refuses (out of range, wrong type).
    """
    values = {}
    for spec in specs:
        try:
            param = node.declare_parameter(spec.name, spec.default, spec.descriptor())
        except InvalidParameterTypeException:
            raise _type_error(spec, _given(node, spec.name)) from None
        except InvalidParameterValueException as exc:
            given = _given(node, spec.name)
            if given is None:
                match = re.search(r'Invalid parameter value \((.*)\) for parameter', str(exc))
                given = match.group(1) if match else '?'
            raise _range_error(spec, given) from None
        value = plain(param.value)
        check_value(spec, value)
        values[spec.name] = value
    return values


def current_values(node: Node, specs: Sequence[Spec]) -> dict:
    """Return {name: value} of the declared specs as the node holds them now."""
    out = {}
    for spec in specs:
        out[spec.name] = plain(node.get_parameter(spec.name).value)
    return out


def build_or_raise(build: Callable[[dict], Any], values: dict) -> Any:
    """Call ``build(values)``; turn the core's ConfigError / ValueError into ParameterError."""
    try:
        return build(values)
    except ParameterError:
        raise
    except (ConfigError, ValueError, TypeError) as exc:
        raise ParameterError(' '.join(str(exc).split())) from None


class ParameterGuard:
    """Validate runtime changes by building the complete settings; apply them in one piece.

    ``build(values) -> settings`` must raise ConfigError/ValueError for an unusable set of
    values; ``apply(settings)`` swaps them in.  A refused change is reported through
    SetParametersResult's reason and nothing of it is applied.
    """

    def __init__(self, node: Node, specs: Sequence[Spec], build: Callable[[dict], Any],
                 apply: Callable[[Any], None]) -> None:
        """Register the on-set (validate) and post-set (apply) callbacks on ``node``."""
        self._node = node
        self._specs = {s.name: s for s in specs}
        self._build = build
        self._apply = apply
        self._pending = None
        node.add_on_set_parameters_callback(self._validate)
        node.add_post_set_parameters_callback(self._commit)

    def _validate(self, params: list[Parameter]) -> SetParametersResult:
        ours = [p for p in params if p.name in self._specs]
        if not ours:
            return SetParametersResult(successful=True)
        values = current_values(self._node, self._specs.values())
        for p in ours:
            values[p.name] = plain(p.value)
        try:
            for p in ours:
                check_value(self._specs[p.name], values[p.name])
            settings = build_or_raise(self._build, values)
        except ParameterError as exc:
            self._pending = None
            return SetParametersResult(successful=False, reason=str(exc))
        self._pending = settings
        return SetParametersResult(successful=True)

    def _commit(self, params: list[Parameter]) -> None:
        if self._pending is not None and any(p.name in self._specs for p in params):
            settings, self._pending = self._pending, None
            self._apply(settings)
