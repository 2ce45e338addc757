"""What a node watches on the wall clock: the ROS graph and the node clock.

:class:`GraphClockWatch` runs from a steady-clock timer (it keeps running when simulated
time stands still) and reports, each as a log line at the change and as a list of problems
the node puts in its diagnostics:

* another publisher on a topic the node must be the only writer of (``wheel_commands``:
  two controllers would fight over one base);
* more than one publisher on ``/clock`` while the node runs on simulated time;
* no ``/clock`` advancing for ``clock_timeout`` s of wall time on simulated time (the
  controller's cycle timer, on that clock, then never fires);
* the node clock going back (a restarted simulation, a foreign ``/clock``).
"""

from __future__ import annotations

import time
from typing import Callable

from rclpy.clock import Clock, ClockType
from rclpy.node import Node


class GraphClockWatch:
    """Watch the publishers of some topics and the node clock, once per ``period`` s."""

    def __init__(self, node: Node, own_topics: tuple[str, ...], *, period: float = 0.25,
                 clock_timeout: float = 1.0,
                 on_change: Callable[[], None] | None = None) -> None:
        """Start the steady-clock timer; ``on_change()`` is called when the problems change."""
        self.node = node
        self.own_topics = own_topics
        self.clock_timeout = clock_timeout
        self.on_change = on_change
        self.problems: list[str] = []
        self.clock_jumps_back = 0
        self._last_clock_ns: int | None = None
        self._clock_moved_wall = time.monotonic()
        self.timer = node.create_timer(period, self.check,
                                       clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _topic(self, name: str) -> str:
        return self.node.resolve_topic_name(name)

    def check(self) -> None:
        """Look once; log what appeared or went away."""
        node = self.node
        problems = []
        for name in self.own_topics:
            count = node.count_publishers(self._topic(name))
            if count > 1:
                problems.append(f'{count - 1} other publisher(s) on {self._topic(name)}: '
                                f'another controller drives this base')
        sim_time = node.get_clock().ros_time_is_active
        now = node.get_clock().now().nanoseconds
        wall = time.monotonic()
        if self._last_clock_ns is None or now != self._last_clock_ns:
            if self._last_clock_ns is not None and now < self._last_clock_ns:
                self.clock_jumps_back += 1
                node.get_logger().error(
                    f'the node clock went back by {(self._last_clock_ns - now) * 1e-9:.3f} s '
                    f'({self.clock_jumps_back} times so far)'
                    + (f'; /clock has {node.count_publishers("/clock")} publisher(s)'
                       if sim_time else ''))
            self._last_clock_ns = now
            self._clock_moved_wall = wall
        if sim_time:
            clocks = node.count_publishers('/clock')
            if clocks > 1:
                problems.append(f'{clocks} publishers on /clock: simulated time is not one '
                                f'clock')
            still = wall - self._clock_moved_wall
            if still >= self.clock_timeout:
                problems.append(f'use_sim_time is set and /clock has not advanced for '
                                f'{still:.1f} s ({clocks} publisher(s) on /clock)')
        if [p.split(' for ')[0] for p in problems] != \
                [p.split(' for ')[0] for p in self.problems]:
            for p in problems:
                if p.split(' for ')[0] not in [q.split(' for ')[0] for q in self.problems]:
                    node.get_logger().error(p)
            for q in self.problems:
                if q.split(' for ')[0] not in [p.split(' for ')[0] for p in problems]:
                    node.get_logger().info(f'cleared: {q}')
            self.problems = problems
            if self.on_change is not None:
                self.on_change()
        else:
            self.problems = problems
