"""Bring up the Care-O-bot 3 base: fake_base, icm_controller, a recorder, optional teleop_joy.

    ros2 launch cob_icm_controller cob3.launch.py
    ros2 launch cob_icm_controller cob3.launch.py teleop_joy:=true bag:=runs/my_run
    ros2 launch cob_icm_controller cob3.launch.py record:=false foxglove:=true

Every node reads config/cob3.yaml.  The recorder is ``cob-icm record`` (rosbag2 MCAP); it
stops, and finishes its bag, with the launch.  teleop_joy needs a joy driver publishing
sensor_msgs/Joy on ``joy`` (``ros2 run joy joy_node``).
"""

from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

from launch import LaunchDescription

PACKAGE = 'cob_icm_controller'

#: what the recorder takes: commands, set points, wheel states, odometry and the scene
RECORDED = ['cmd_vel', 'cmd_vel/joy', 'cmd_vel/nav', 'cmd_vel_active', 'wheel_commands',
            'joint_states', 'odom', 'fake_base/odom', 'icm_state', 'icm_target',
            'icm_markers', 'robot_description', 'wheel_slip', 'diagnostics']


def generate_launch_description():
    """Return the launch description (the nodes and their switches)."""
    params = PathJoinSubstitution([FindPackageShare(PACKAGE), 'config', 'cob3.yaml'])
    return LaunchDescription([
        DeclareLaunchArgument('teleop_joy', default_value='false',
                              description='start teleop_joy (gamepad on joy -> cmd_vel/joy)'),
        DeclareLaunchArgument('record', default_value='true',
                              description='record the run with cob-icm record'),
        DeclareLaunchArgument('bag', default_value='cob3_run',
                              description='bag directory of the recording (must not exist)'),
        DeclareLaunchArgument('foxglove', default_value='false',
                              description='serve the run to the Foxglove app (127.0.0.1:8765)'),
        Node(package=PACKAGE, executable='fake_base', name='fake_base', parameters=[params],
             remappings=[('~/diagnostics', 'diagnostics')], output='screen'),
        Node(package=PACKAGE, executable='icm_controller', name='icm_controller',
             parameters=[params], output='screen'),
        Node(package=PACKAGE, executable='teleop_joy', name='teleop_joy', parameters=[params],
             condition=IfCondition(LaunchConfiguration('teleop_joy')), output='screen'),
        Node(package=PACKAGE, executable='foxglove_view', name='foxglove_view',
             parameters=[params], condition=IfCondition(LaunchConfiguration('foxglove')),
             output='screen'),
        Node(package=PACKAGE, executable='cob-icm', name='recorder',
             arguments=['record', '-o', LaunchConfiguration('bag'), *RECORDED],
             condition=IfCondition(LaunchConfiguration('record')), output='screen'),
    ])
