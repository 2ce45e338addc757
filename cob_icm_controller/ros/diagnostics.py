"""Each node's report on ``diagnostics``: one DiagnosticStatus in a DiagnosticArray.

Every node of the package reports the same way: one status named after the node's fully
qualified name and what it does (``/icm_controller: ICM control``), hardware_id
``cob_icm_controller``, a level, a message, and the node's values under keys fixed at
start-up, always in the same order.  The message objects are built once and filled for each
report: publishing serializes a message at once, so one object serves every report.
"""

from __future__ import annotations

from typing import Sequence

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

HARDWARE_ID = 'cob_icm_controller'


class NodeDiagnostics:
    """A node's diagnostic status: ``<node name>: <title>``, its keys in a fixed order."""

    def __init__(self, node, title: str, keys: Sequence[str]) -> None:
        """Build the status of ``node`` (an rclpy Node) with empty values under ``keys``."""
        self.keys = tuple(keys)
        self._values = [KeyValue(key=key) for key in self.keys]
        self.status = DiagnosticStatus(name=f'{node.get_fully_qualified_name()}: {title}',
                                       hardware_id=HARDWARE_ID, values=self._values)
        self.array = DiagnosticArray(status=[self.status])

    def publish(self, publisher, stamp_ns: int, level: bytes, message: str,
                values: Sequence) -> None:
        """Publish one report: ``values`` in the order of :attr:`keys`, each as ``str()``."""
        if len(values) != len(self._values):
            raise ValueError(f'{len(values)} diagnostic values for {len(self._values)} keys')
        for item, value in zip(self._values, values):
            item.value = str(value)
        status = self.status
        status.level = level
        status.message = message
        array = self.array
        stamp = array.header.stamp
        stamp.sec, stamp.nanosec = divmod(int(stamp_ns), 1_000_000_000)
        publisher.publish(array)
