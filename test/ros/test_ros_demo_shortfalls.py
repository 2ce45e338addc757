"""The demo loses no message its recorder was given, and says every shortfall of a run."""

from __future__ import annotations

from geometry_msgs.msg import Twist
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from cob_icm_controller.core.base import COB3_DRIVE_JOINTS, COB3_STEER_JOINTS
from cob_icm_controller.ros import demo
from cob_icm_controller.ros.runtime import QOS


def test_the_recorder_is_drained_of_every_message_already_published(context):
    recorder = demo.RecorderNode([('/cmd_vel', Twist)], command_topic='/cmd_vel',
                                 steer_joints=COB3_STEER_JOINTS,
                                 drive_joints=COB3_DRIVE_JOINTS, context=context)
    source = Node('source', context=context)
    executor = SingleThreadedExecutor(context=context)
    try:
        executor.add_node(recorder)
        publisher = source.create_publisher(Twist, '/cmd_vel', QOS)
        published = demo.count_publications([source], ['/cmd_vel'])
        demo.spin_until(executor, lambda: publisher.get_subscription_count() > 0, 5.0,
                        'matching')
        for _ in range(50):                 # published, nobody has spun the recorder yet
            publisher.publish(Twist())
        assert published['/cmd_vel'] == 50
        assert recorder.data.counts['/cmd_vel'] < 50
        demo.drain_recorder(executor, recorder, published)
        assert recorder.data.counts['/cmd_vel'] == 50
    finally:
        executor.shutdown(timeout_sec=0.1)
        source.destroy_node()
        recorder.destroy_node()
        recorder.data.close()


def test_shortfalls_name_the_lost_messages_and_the_cycles_not_run():
    period_ns = 50_000_000
    lines = demo.describe_shortfalls({'/odom': 2131, '/wheel_slip': 2131, '/joint_states': 9},
                                     {'/odom': 2130, '/wheel_slip': 2130, '/joint_states': 9},
                                     193, 200, period_ns)
    assert len(lines) == 2
    assert lines[0].startswith('recorded 4260 of 4262 messages published on /odom, '
                               '/wheel_slip') and '2 lost' in lines[0]
    assert lines[1].startswith('ran 193 of 200 planned control cycles (9.65 of 10 s')
    assert demo.describe_shortfalls({'/odom': 5}, {'/odom': 5}, 200, 200, period_ns) == []


def test_a_result_with_lost_messages_says_how_many():
    result = demo.DemoResult({}, None, None, 0, published={'/odom': 10, '/a': 3},
                             recorded={'/odom': 8, '/a': 3})
    assert result.lost == 2
    assert demo.DemoResult({}, None, None, 0, published={'/a': 3},
                           recorded={'/a': 3}).lost == 0
