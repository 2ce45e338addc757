"""The diagnostics helper every node reports with: one named status, its keys in order."""

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import pytest
from rclpy.node import Node

from cob_icm_controller.ros.diagnostics import NodeDiagnostics
from cob_icm_controller.ros.runtime import QOS
from ros_testlib import Tap, wait_for


def test_a_report_carries_the_node_name_the_level_the_message_and_the_values(context, executor):
    node = Node('reporter', namespace='/robot', context=context,
                start_parameter_services=False)
    tap = Tap(context, {'/robot/diagnostics': DiagnosticArray}, use_sim_time=False)
    for n in (node, tap):
        executor.add_node(n)
    try:
        pub = node.create_publisher(DiagnosticArray, 'diagnostics', QOS)
        diagnostics = NodeDiagnostics(node, 'doing things', ('count', 'last', 'ratio'))
        wait_for(executor, lambda: pub.get_subscription_count() > 0, what='a subscriber')
        diagnostics.publish(pub, 3_250_000_000, DiagnosticStatus.WARN, 'two refused',
                            (7, 'bad stamp', '0.5'))
        diagnostics.publish(pub, 4_000_000_001, DiagnosticStatus.OK, 'running', (8, '', 1))
        got = tap.got['/robot/diagnostics']
        wait_for(executor, lambda: len(got) >= 2, what='two reports')
        first, second = got[0], got[1]
        assert (first.header.stamp.sec, first.header.stamp.nanosec) == (3, 250_000_000)
        assert (second.header.stamp.sec, second.header.stamp.nanosec) == (4, 1)
        [status] = first.status
        assert status.name == '/robot/reporter: doing things'
        assert status.hardware_id == 'cob_icm_controller'
        assert status.level == DiagnosticStatus.WARN and status.message == 'two refused'
        assert [(kv.key, kv.value) for kv in status.values] == [
            ('count', '7'), ('last', 'bad stamp'), ('ratio', '0.5')]
        [status] = second.status
        assert status.level == DiagnosticStatus.OK and status.message == 'running'
        assert [kv.value for kv in status.values] == ['8', '', '1']
        with pytest.raises(ValueError, match='2 diagnostic values for 3 keys'):
            diagnostics.publish(pub, 0, DiagnosticStatus.OK, 'running', (1, 2))
    finally:
        for n in (node, tap):
            executor.remove_node(n)
            n.destroy_node()
