"""The ``--help`` text of every node executable: what it does, its topics, its parameters.

The parameters (default, unit, range, whether they may change at run time) come from
``core/parameters.py``; the summaries and topics are written here, one entry per node.
Plain text, no rclpy: ``--help`` answers without starting ROS.
"""

from __future__ import annotations

from dataclasses import dataclass
import textwrap

from ..core.parameters import NODES, SHARED, Param


@dataclass(frozen=True)
class NodeUsage:
    """What one executable is for and which topics it uses (relative names)."""

    summary: str
    subscribes: tuple[tuple[str, str], ...] = ()      # (topic, type)
    publishes: tuple[tuple[str, str], ...] = ()
    notes: str = ''


USAGE = {
    'icm_controller': NodeUsage(
        'The ICM controller: takes geometry_msgs/Twist commands from several prioritised '
        'sources and the measured wheel states, moves the base\'s Instantaneous Centre of '
        'Motion round the singular configurations with a potential-field controller and '
        'publishes the wheel-module set points once per cycle at rate_hz.',
        subscribes=(('cmd_vel/joy, cmd_vel/arm, cmd_vel/nav, cmd_vel (parameter sources)',
                     'geometry_msgs/Twist'),
                    ('joint_states', 'sensor_msgs/JointState')),
        publishes=(('wheel_commands', 'trajectory_msgs/JointTrajectory'),
                   ('icm_state, icm_target (x = rho, y = phi, z = theta)',
                    'geometry_msgs/Vector3Stamped'),
                   ('cmd_vel_active', 'geometry_msgs/TwistStamped'),
                   ('diagnostics', 'diagnostic_msgs/DiagnosticArray')),
        notes='With no fresh source (command_timeout) the base ramps down to rest.'),
    'fake_base': NodeUsage(
        'Simulated wheel modules: follows wheel_commands within the motors\' rate and '
        'acceleration limits, with the command delay, and publishes the wheel states, the '
        'odometry and the wheel slip once per integration step; with publish_clock it is '
        'the time master (/clock).',
        subscribes=(('wheel_commands', 'trajectory_msgs/JointTrajectory'),),
        publishes=(('joint_states', 'sensor_msgs/JointState'),
                   ('odom', 'nav_msgs/Odometry'),
                   ('wheel_slip', 'std_msgs/Float64'),
                   ('~/diagnostics', 'diagnostic_msgs/DiagnosticArray'),
                   ('/clock (with publish_clock)', 'rosgraph_msgs/Clock'))),
    'scenario_player': NodeUsage(
        'Publishes a scenario (a sequence of ICM targets) as geometry_msgs/Twist at rate_hz, '
        'then one zero Twist, and exits (or starts over with loop).',
        publishes=(('cmd_vel (parameter topic)', 'geometry_msgs/Twist'),)),
    'teleop_joy': NodeUsage(
        'Joystick teleoperation: turns sensor_msgs/Joy from any ROS joy driver into '
        'geometry_msgs/Twist, moving only while the dead-man button is held (parameters as '
        'in teleop_twist_joy).',
        subscribes=(('joy', 'sensor_msgs/Joy'),),
        publishes=(('cmd_vel/joy', 'geometry_msgs/Twist'),
                   ('~/diagnostics', 'diagnostic_msgs/DiagnosticArray'))),
    'teleop_keyboard': NodeUsage(
        'Keyboard teleoperation in a terminal (the keys of teleop_twist_keyboard: i , j l '
        'u o m . to move, Shift to strafe, k or space to stop, Ctrl-C to quit); needs a '
        'terminal on stdin.',
        publishes=(('cmd_vel/joy', 'geometry_msgs/Twist'),)),
    'foxglove_view': NodeUsage(
        'Serves the running system live to the Foxglove app through a Foxglove SDK '
        'WebSocket server on 127.0.0.1 (no ROS install needed on the viewing side): frame '
        'transforms, the base, its wheels, the ICM and the singular regions, odometry and '
        'the metrics over time. Layout: foxglove/cob3_layout.json in the package.',
        subscribes=(('joint_states', 'sensor_msgs/JointState'), ('odom', 'nav_msgs/Odometry'),
                    ('icm_state', 'geometry_msgs/Vector3Stamped'),
                    ('icm_target', 'geometry_msgs/Vector3Stamped'),
                    ('wheel_slip', 'std_msgs/Float64'))),
}


def _param_line(p: Param) -> list[str]:
    head = f'  {p.name} ({p.type_name}, default {p.default_text()}'
    head += f', {p.range_text()}' if p.range_text() else ''
    head += ', fixed at start)' if p.read_only else ')'
    return [head] + textwrap.wrap(p.description, 88, initial_indent=' ' * 6,
                                  subsequent_indent=' ' * 6)


def help_text(prog: str) -> str:
    """Return the ``--help`` text of executable ``prog`` (a generic one for another name)."""
    lines = [f'usage: {prog} [-h] [--ros-args [-p NAME:=VALUE] [--params-file FILE] '
             '[-r FROM:=TO] [--log-level LEVEL] ...]', '']
    usage = USAGE.get(prog)
    params = NODES.get(prog, ())
    if usage is not None:
        lines += textwrap.wrap(usage.summary, 92) + ['']
    for title, topics in (('subscribes', usage.subscribes if usage else ()),
                          ('publishes', usage.publishes if usage else ())):
        if topics:
            lines.append(f'{title}:')
            lines += [f'  {topic}  [{type_}]' for topic, type_ in topics]
            lines.append('')
    if usage is not None and usage.notes:
        lines += textwrap.wrap(usage.notes, 92) + ['']
    if params:
        shared = [p for p in params if p.name in SHARED and prog in ('icm_controller',
                                                                     'fake_base')]
        lines.append(f'parameters (-p NAME:=VALUE, or in a --params-file under {prog}'
                     f'{" or /**" if shared else ""};\n'
                     '  the ones not fixed at start may be changed at run time):')
        for p in params:
            lines += _param_line(p)
        lines += ['  use_sim_time (bool, default false)',
                  '      take the time from /clock (every ROS node has it)', '']
    lines += ['options:', '  -h, --help  show this help and exit', '',
              'ROS arguments follow --ros-args (rcl\'s own syntax), for example:',
              f'  {prog} --ros-args --params-file config/cob3.yaml -p use_sim_time:=true']
    return '\n'.join(lines) + '\n'
