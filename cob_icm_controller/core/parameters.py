"""Every parameter of the package's nodes, declared once: name, default, unit, range, meaning.

This table is the one source of each parameter's facts.  The ROS nodes build their
parameter descriptors and start-up checks from it (``ros/params.py``), the core's config
objects take their defaults and ranges from it (:func:`default`, :func:`bounds`), the
executables' ``--help`` lists it, and ``docs/parameters.md`` is generated from it
(:func:`markdown`).  Plain Python: no rclpy, nothing from the package's other modules, so
that every layer may read it.

A :class:`Param`'s default fixes its ROS type (float, int, bool, str or a list of one of
them).  ``read_only`` parameters are read once at start; the others may be changed at run
time (``ros2 param set``), each change checked as a whole before it is applied.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any

__all__ = ['NODES', 'Param', 'bounds', 'default', 'markdown', 'node_params', 'spec']


@dataclass(frozen=True)
class Param:
    """One parameter: name, default (its type is the ROS type), meaning, unit and range.

    ``low``/``high`` bound a number or every element of a number array; ``low_open``
    excludes ``low`` itself.  ``constraint`` says in words what a string or array must be.
    """

    name: str
    default: Any
    description: str
    unit: str = ''
    low: float | None = None
    high: float | None = None
    read_only: bool = False
    constraint: str = ''
    low_open: bool = False

    def bounds_text(self) -> str:
        """Return the accepted range without the unit ('[0.1, 1000.0]', 'paper | sphere')."""
        if self.low is not None:
            return f'{"(" if self.low_open else "["}{self.low!r}, {self.high!r}]'
        return self.constraint

    def range_text(self) -> str:
        """Return the accepted range in words ('[0.1, 1000.0] Hz', '(0.0, 10.0] m')."""
        text = self.bounds_text()
        return f'{text} {self.unit}'.strip() if text else self.unit

    @property
    def type_name(self) -> str:
        """Return the ROS type in words: double, integer, bool, string, double[] ..."""
        def word(value: Any) -> str:
            if isinstance(value, bool):
                return 'bool'
            if isinstance(value, int):
                return 'integer'
            if isinstance(value, float):
                return 'double'
            return 'string'
        if isinstance(self.default, (list, tuple)):
            return f'{word(self.default[0]) if self.default else "double"}[]'
        return word(self.default)

    def default_text(self) -> str:
        """Return the default as it is written in a parameter file."""
        def one(value: Any) -> str:
            if isinstance(value, bool):
                return 'true' if value else 'false'
            return repr(value) if isinstance(value, float) else str(value)
        if isinstance(self.default, (list, tuple)):
            return '[' + ', '.join(one(v) for v in self.default) + ']'
        return one(self.default)


COB3_AXES = ((0.235, 0.185), (-0.235, 0.185), (-0.235, -0.185), (0.235, -0.185))
COB3_STEER_JOINTS = ('fl_caster_rotation_joint', 'bl_caster_rotation_joint',
                     'br_caster_rotation_joint', 'fr_caster_rotation_joint')
COB3_DRIVE_JOINTS = ('fl_caster_r_wheel_joint', 'bl_caster_r_wheel_joint',
                     'br_caster_r_wheel_joint', 'fr_caster_r_wheel_joint')

#: the base's geometry and limits: the ``/**`` section of a parameter file, every base node
BASE = (
    Param('axes_x', [a[0] for a in COB3_AXES], 'steering-axis x positions, front-left first, '
          'counter-clockwise', 'm', -100.0, 100.0, read_only=True),
    Param('axes_y', [a[1] for a in COB3_AXES], 'steering-axis y positions, same order as '
          'axes_x', 'm', -100.0, 100.0, read_only=True),
    Param('wheel_radius', 0.075, 'wheel radius', 'm', 0.0, 10.0, low_open=True),
    Param('wheel_offset', 0.022, 'contact point left of the steering axis', 'm', -1.0, 1.0),
    Param('steer_drive_coupling', 0.5, 'wheel rad per steering rad through the gear', '',
          -10.0, 10.0),
    Param('d_max', 1.0, 'scales omega into a speed in the ICM representation (eq 3-8)', 'm',
          0.0, 100.0, low_open=True),
    Param('max_steer_rate', 24.4, 'steering-motor rate limit', 'rad/s', 0.0, 1e4,
          low_open=True),
    Param('max_steer_accel', 100.0, 'steering-motor acceleration limit', 'rad/s^2', 0.0, 1e4,
          low_open=True),
    Param('max_drive_rate', 12.267, 'drive-motor rate limit', 'rad/s', 0.0, 1e4,
          low_open=True),
    Param('max_drive_accel', 20.0, 'drive-motor acceleration limit', 'rad/s^2', 0.0, 1e4,
          low_open=True),
    Param('steer_joints', list(COB3_STEER_JOINTS), 'steering joint names, axes order', '',
          read_only=True, constraint='one unique name per steering axis'),
    Param('drive_joints', list(COB3_DRIVE_JOINTS), 'drive joint names, axes order', '',
          read_only=True, constraint='one unique name per steering axis'),
)

#: icm_controller's own parameters (section ``icm_controller``)
CONTROLLER = BASE + (
    Param('rate_hz', 20.0, 'control rate: wheel_commands, icm_state, icm_target, '
          'cmd_vel_active and diagnostics are published once per cycle', 'Hz', 0.1, 1000.0),
    Param('controller', 'paper', 'controller core', '',
          constraint='direct | paper | sphere | tempo'),
    Param('command_timeout', 0.5, 'a source is fresh while its last Twist is younger than '
          'this; with no fresh source the base ramps down to rest', 's', 0.001, 60.0),
    Param('feedback_timeout', 0.5, 'joint_states older than this: diagnostics ERROR and '
          'the base is brought to rest', 's', 0.001, 60.0),
    Param('sources', ['cmd_vel/joy', 'cmd_vel/arm', 'cmd_vel/nav', 'cmd_vel'],
          'velocity command input topics (geometry_msgs/Twist or TwistStamped)', '',
          read_only=True, constraint='unique topic names, as many as priorities'),
    Param('priorities', [100, 50, 10, 0], 'priority of each source, higher wins', '',
          read_only=True, constraint='one integer per source'),
    Param('source_types', ['auto', 'auto', 'auto', 'auto'], 'message type of each source: '
          'auto follows its publishers (geometry_msgs/Twist or TwistStamped)', '',
          read_only=True, constraint='auto | Twist | TwistStamped, one per source'),
    Param('output', 'trajectory', 'set points as JointTrajectory on wheel_commands, or as '
          'Float64MultiArray on steer_controller/commands and drive_controller/commands', '',
          read_only=True, constraint='trajectory | forward'),
    Param('k_p', 6.0, 'attraction gain of the potential field (eq 19-20)', '', 0.0, 1e4,
          low_open=True),
    Param('eta', 8.0, 'repulsion strength (eq 16)', '', 0.0, 1e4),
    Param('r_0', 1.4, 'repulsion influence radius in ellipse units (eq 16)', '', 0.0, 100.0,
          low_open=True),
    Param('a', 0.5, 'ellipse semi-axis along phi (eq 17)', 'rad', 0.0, 10.0, low_open=True),
    Param('b', 0.15, 'ellipse semi-axis along theta (eq 17)', 'rad', 0.0, 10.0,
          low_open=True),
    Param('k_nu', 4.0, 'friction of the ICM motion (eq 19)', '1/s', 0.0, 1e4, low_open=True),
    Param('v_max', 1.5 * math.pi, 'ICM speed cap in the (phi, theta) plane (eq 21)', 'rad/s',
          0.0, 1e3, low_open=True),
    Param('virtual_mass', 1.0, 'mass of the ICM point (the paper integrates with 1)', '',
          0.0, 1e3, low_open=True),
    Param('rho_gain', 8.0, 'proportional gain of the rho loop', '1/s', 0.0, 1e3,
          low_open=True),
    Param('rho_accel_max', 1.0, 'acceleration limit of rho (also the ramp-down rate)',
          'm/s^2', 0.0, 1e3, low_open=True),
    # the sphere controller (controller: sphere)
    Param('sphere_k_att', 10.0, 'sphere controller: geodesic attraction towards the target',
          '1/s', 0.0, 1e3, low_open=True),
    Param('sphere_v_max', 3.0 * math.pi, 'sphere controller: ICM speed cap on the unit '
          'sphere', 'rad/s', 0.0, 1e3, low_open=True),
    Param('sphere_clearance', 0.12, 'sphere controller: keep-out radius round each singular '
          'point', 'rad', 0.0, 1.0),
    Param('sphere_influence', 0.35, 'sphere controller: radius where a singular point starts '
          'to bend the path (more than sphere_clearance)', 'rad', 0.0, 1.5, low_open=True),
    Param('sphere_push', 20.0, 'sphere controller: push back out from inside the keep-out '
          'radius', '1/s', 0.0, 1e3),
    Param('sphere_margin', 0.995, 'sphere controller: fraction of each motor limit the '
          'planner uses', '', 0.5, 1.0),
    Param('sphere_k_near', 3.0, 'sphere controller: ICM speed cap per rad of distance to a '
          'singular point', '1/s', 0.0, 1e3, low_open=True),
    Param('sphere_headroom', 0.9, 'sphere controller: fraction of the drive-rate limit rho '
          'may use while turning', '', 0.1, 1.0),
    Param('sphere_turn_share', 0.5, 'sphere controller: fraction of the drive acceleration '
          'the ICM motion may use', '', 0.05, 0.95),
    Param('sphere_flip_margin', 0.3, 'sphere controller: steering a drive reversal must save',
          'rad', 0.0, math.pi),
    Param('sphere_flip_reach', 0.5, 'sphere controller: at speed, reverse the drives only '
          'for a reversal nearer than this', 'rad', 0.0, math.pi),
    Param('sphere_flip_speed', 0.2, 'sphere controller: below this speed a drive reversal '
          'is always allowed', 'm/s', 0.0, 100.0),
    Param('sphere_points', 1, 'sphere controller: trajectory points per command (1: one '
          'constant-acceleration segment per cycle; more: the twist path sampled, so the '
          'wheels agree while the ICM moves)', '', 1, 50),
)

#: fake_base's own parameters (section ``fake_base``)
FAKE_BASE = BASE + (
    Param('rate_hz', 100.0, 'integration step rate; joint_states, odom, wheel_slip (and '
          '/clock) are published once per step', 'Hz', 1.0, 10000.0, read_only=True),
    Param('delay', 0.01, 'command delay of the wheel modules', 's', 0.0, 10.0),
    Param('steer_position_gain', 10.0, 'steering motors track the commanded angle with this '
          'feedback', '1/s', 0.0, 1e3),
    Param('command_timeout', 0.5, 'without wheel_commands for this long the wheels brake to '
          'rest within their limits', 's', 0.001, 1e3),
    Param('publish_clock', False, 'be the time master: publish /clock, advance simulated '
          'time in steps of 1/rate_hz', '', read_only=True),
    Param('real_time_factor', 1.0, 'with publish_clock: simulated seconds per wall second, '
          '0 = as fast as possible', '', 0.0, 1000.0, read_only=True),
    Param('initial_steer_angles', [0.0], 'steering angles at start, one per axis in axes '
          'order (all zeros, of any length: every wheel at 0)', 'rad', -100.0, 100.0,
          read_only=True),
    Param('odom_frame', 'odom', 'frame of the odometry pose', '', read_only=True),
    Param('base_frame', 'base_link', 'child frame of the odometry', '', read_only=True),
    # fault injection (tests): lost and late messages; odom and wheel_slip stay the truth
    Param('drop_probability', 0.0, 'each wheel_commands message taken and each joint_states '
          'message to publish is lost with this probability (fault injection)', '', 0.0, 1.0),
    Param('drop_seed', 0, 'seed of the message-loss draws (same seed, same losses)', '',
          0, 2**31 - 1, read_only=True),
    Param('extra_delay', 0.0, 'extra lag of both links: wheel_commands act this much later '
          '(on top of delay), joint_states are published this much late (fault injection)',
          's', 0.0, 1.0),
)

#: scenario_player's parameters
SCENARIO_PLAYER = (
    Param('d_max', 1.0, 'the ICM representation scale used to turn (rho, phi, theta) into '
          'a Twist (eq 6-8); must match icm_controller', 'm', 0.0, 100.0, low_open=True),
    Param('scenario', 'fig8', 'scenario name', '', read_only=True,
          constraint='behind | fig8 | random | random_slow | reversal | rotation | stop_go'),
    Param('duration', 0.0, 'scenario length, 0 = the scenario default', 's', 0.0, 1e6,
          read_only=True),
    Param('seed', -1, 'seed of random scenarios, -1 = the scenario default', '', -1,
          2**31 - 1, read_only=True),
    Param('rate_hz', 20.0, 'publishing rate', 'Hz', 0.1, 1000.0, read_only=True),
    Param('topic', 'cmd_vel', 'geometry_msgs/Twist topic to publish on', '', read_only=True),
    Param('loop', False, 'start over at the end instead of stopping', '', read_only=True),
)

#: teleop_joy's parameters (names as in teleop_twist_joy)
TELEOP_JOY = (
    Param('axis_linear.x', 1, 'Joy axis for forward speed', '', -1, 64),
    Param('axis_linear.y', 0, 'Joy axis for sideways speed (-1 = none)', '', -1, 64),
    Param('axis_angular.yaw', 3, 'Joy axis for the turn rate (-1 = none)', '', -1, 64),
    Param('scale_linear.x', 0.5, 'forward speed at full deflection', 'm/s', -10.0, 10.0),
    Param('scale_linear.y', 0.5, 'sideways speed at full deflection', 'm/s', -10.0, 10.0),
    Param('scale_angular.yaw', 1.0, 'turn rate at full deflection', 'rad/s', -20.0, 20.0),
    Param('scale_linear_turbo.x', 0.9, 'forward speed with the turbo button', 'm/s',
          -10.0, 10.0),
    Param('scale_linear_turbo.y', 0.9, 'sideways speed with the turbo button', 'm/s',
          -10.0, 10.0),
    Param('scale_angular_turbo.yaw', 2.0, 'turn rate with the turbo button', 'rad/s',
          -20.0, 20.0),
    Param('enable_button', 4, 'dead-man button, held to move', '', 0, 64),
    Param('enable_turbo_button', 5, 'held instead of enable_button: turbo scales '
          '(-1 = none)', '', -1, 64),
    Param('require_enable_button', True, 'move only while a dead-man button is held', ''),
    Param('deadzone', 0.05, 'axis values below this count as zero', '', 0.0, 1.0),
)

#: teleop_keyboard's parameters
TELEOP_KEYBOARD = (
    Param('speed', 0.3, 'linear speed at start', 'm/s', 0.0, 10.0),
    Param('turn', 0.8, 'turn rate at start', 'rad/s', 0.0, 20.0),
    Param('speed_step', 1.1, 'factor of one speed step (q/z, w/x, e/c)', '', 1.0, 10.0),
    Param('max_speed', 1.0, 'linear speed cap', 'm/s', 0.0, 10.0),
    Param('max_turn', 2.5, 'turn rate cap', 'rad/s', 0.0, 20.0),
    Param('repeat_rate', 10.0, 'a moving command is republished at this rate (the '
          'controller drops a source after its command_timeout); stopped, one zero Twist '
          'and then silence', 'Hz', 0.1, 1000.0),
    Param('key_timeout', 0.0, 'stop when no key came for this long, 0 = keep the motion '
          'until a stop key', 's', 0.0, 60.0),
)

#: foxglove_view's parameters: the base, the keep-out ellipses it draws, its port.
FOXGLOVE_VIEW = BASE + tuple(p for p in CONTROLLER if p.name in ('a', 'b')) + (
    Param('port', 8765, 'WebSocket port on 127.0.0.1 (0: any free port)', '', 0, 65535,
          read_only=True),
)

#: node name -> its parameters, in the order they are declared
NODES = {
    'icm_controller': CONTROLLER,
    'fake_base': FAKE_BASE,
    'scenario_player': SCENARIO_PLAYER,
    'teleop_joy': TELEOP_JOY,
    'teleop_keyboard': TELEOP_KEYBOARD,
    'foxglove_view': FOXGLOVE_VIEW,
}

#: the names in the ``/**`` section of a parameter file (shared by icm_controller, fake_base)
SHARED = tuple(p.name for p in BASE)


def node_params(node: str) -> tuple[Param, ...]:
    """Return the parameters of ``node`` (KeyError naming the nodes for another name)."""
    try:
        return NODES[node]
    except KeyError:
        raise KeyError(f'no node {node!r}; the nodes are {", ".join(NODES)}') from None


def spec(name: str, node: str = 'icm_controller') -> Param:
    """Return parameter ``name`` of ``node``."""
    for param in node_params(node):
        if param.name == name:
            return param
    raise KeyError(f'{node} has no parameter {name!r}')


def default(name: str, node: str = 'icm_controller') -> Any:
    """Return the default of ``name`` (a tuple for arrays, so that it can be a field default)."""
    value = spec(name, node).default
    return tuple(value) if isinstance(value, list) else value


def bounds(name: str, node: str = 'icm_controller') -> tuple[float, float, bool]:
    """Return (low, high, low_open) of a number parameter, as core ``_check_range`` takes them."""
    param = spec(name, node)
    if param.low is None:
        raise KeyError(f'parameter {name} of {node} has no numeric range')
    return param.low, param.high, param.low_open


# ------------------------------------------------------------------------ documentation
def _cell(text: str) -> str:
    return text.replace('|', '\\|')


def markdown() -> str:
    """Return docs/parameters.md: one table per node, generated from this module."""
    lines = [
        '# Parameters',
        '',
        '<!-- generated from cob_icm_controller/core/parameters.py by '
        '`cob-icm docs --write docs`; do not edit by hand -->',
        '',
        'Every parameter of the nodes, with its ROS type, default, accepted range and unit.',
        'Values come from a ROS 2 parameter file (`--ros-args --params-file '
        'config/cob3.yaml`) or from `-p name:=value`; an unscoped `-p` on the command line '
        'wins over the file. The shared base parameters belong in the file\'s `/**` '
        'section, the others in the node\'s own section.',
        '',
        '"Run time: yes" means the parameter may be changed while the node runs '
        '(`ros2 param set`); each change is checked together with the other values '
        'and refused as a whole with the reason when the result would be unusable. '
        '"no" parameters are read once at start.',
        '',
        'A parameter a node does not declare is reported at start with the nearest '
        'declared name.',
    ]
    sections = [('Base geometry and limits (`/**`: icm_controller and fake_base)', BASE)]
    for node, params in NODES.items():
        own = tuple(p for p in params if p not in BASE)
        note = ' (and the base parameters above)' if any(p in BASE for p in params) else ''
        sections.append((f'{node}{note}', own))
    for title, params in sections:
        lines += ['', f'## {title}', '',
                  '| name | type | default | unit | range | run time | description |',
                  '|---|---|---|---|---|---|---|']
        for p in params:
            lines.append(f'| `{p.name}` | {p.type_name} | `{_cell(p.default_text())}` | '
                         f'{p.unit or "-"} | {_cell(p.bounds_text()) or "-"} | '
                         f'{"no" if p.read_only else "yes"} | {_cell(p.description)} |')
    return '\n'.join(lines) + '\n'
