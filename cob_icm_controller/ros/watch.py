"""What a node watches on the wall clock: the ROS graph and the node clock.

:class:`GraphClockWatch` runs from a steady-clock timer (it keeps running when simulated
time stands still) and reports, each as a log line at the change and as a list of problems
the node puts in its diagnostics:

* another publisher on a topic the node must be the only writer of (``wheel_commands``:
  two controllers would fight over one base), or any on a topic of the same base the node
  does not write (the forward-command topics of a trajectory controller);
* more than one publisher on ``/clock`` while the node runs on simulated time;
* no ``/clock`` advancing for ``clock_timeout`` s of wall time on simulated time (the
  controller's cycle timer, on that clock, then never fires);
* the node clock going back (a restarted simulation, a foreign ``/clock``), noted by the
  node's clock-jump callback (:meth:`note_back`).
"""

from __future__ import annotations

import os
import socket
import time
from typing import Callable

from rclpy.clock import Clock, ClockType
from rclpy.node import Node


class GraphClockWatch:
    """Watch the publishers of some topics and the node clock, once per ``period`` s."""

    def __init__(self, node: Node, own_topics: tuple[str, ...], *, period: float = 0.25,
                 clock_timeout: float = 1.0, others: tuple[str, ...] = (),
                 on_change: Callable[[bool], None] | None = None) -> None:
        """Start the steady-clock timer.

        ``own_topics``: topics the node writes, one other publisher there is a problem;
        ``others``: topics the node does not write, any publisher there is one.

        ``on_change(changed)`` is called at each look while there are problems and when they
        change (``changed`` True then), so that a node whose cycle stands still can still
        publish them.
        """
        self.node = node
        self.own_topics = own_topics
        self.others = others
        self.clock_timeout = clock_timeout
        self.on_change = on_change
        self.problems: list[str] = []
        self.clock_jumps_back = 0
        self._last_clock_ns: int | None = None
        self._clock_moved_wall = time.monotonic()
        self._back_until = -1.0
        self._last_back = 0.0
        self._back_logged = -1.0
        self.timer = node.create_timer(period, self.check,
                                       clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _topic(self, name: str) -> str:
        return self.node.resolve_topic_name(name)

    def note_back(self, seconds: float) -> None:
        """Note the node clock going back by ``seconds`` (a clock jump callback's)."""
        self.clock_jumps_back += 1
        self._last_back = seconds
        wall = time.monotonic()
        self._back_until = wall + 2.0                 # in the diagnostics for two seconds
        if wall - self._back_logged >= 1.0:
            self._back_logged = wall
            node = self.node
            clocks = node.count_publishers('/clock')
            node.get_logger().error(
                f'the node clock went back by {seconds:.3f} s ({self.clock_jumps_back} '
                f'time(s) so far; {clocks} publisher(s) on /clock): restarting from the '
                f'measured wheel states')

    def check(self) -> None:
        """Look once; log what appeared or went away."""
        node = self.node
        problems = []
        for name, own in [(name, 1) for name in self.own_topics] + [(name, 0) for name in
                                                                    self.others]:
            count = node.count_publishers(self._topic(name))
            if count > own:
                problems.append(f'{count - own} other publisher(s) on {self._topic(name)}: '
                                f'another controller drives this base')
        sim_time = node.get_clock().ros_time_is_active
        now = node.get_clock().now().nanoseconds
        wall = time.monotonic()
        if self._last_clock_ns is None or now != self._last_clock_ns:
            self._last_clock_ns = now
            self._clock_moved_wall = wall
        if wall < self._back_until:
            problems.append(f'the node clock went back {self.clock_jumps_back} time(s), '
                            f'the last by {self._last_back:.3f} s')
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
                self.on_change(True)
        else:
            self.problems = problems
            if problems and self.on_change is not None:
                self.on_change(False)



def source_id(node: Node) -> str:
    """Return what names a command source: the node's namespace and name, host and pid.

    icm_controller writes it into each wheel_commands header's frame_id, so that a base
    can tell two controllers apart even when both were started under the same name.
    """
    return f'{node.get_fully_qualified_name()}@{socket.gethostname()}:{os.getpid()}'


class SourceLock:
    """Follow one command source, named by the header frame_id of its messages.

    The first source heard is followed; messages of any other are refused (counted, the
    last one named) until the followed source has been silent for ``timeout_ns`` (it
    stopped or restarted): then the next message's source is followed.
    """

    def __init__(self, timeout_ns: int) -> None:
        """Start following nobody."""
        self.timeout_ns = timeout_ns
        self.source: str | None = None
        self.taken_ns: int | None = None
        self.refused = 0
        self.refused_source = ''

    def accept(self, source: str, now_ns: int) -> bool:
        """Return whether to take a message of ``source`` arriving at ``now_ns``."""
        taken = self.taken_ns
        if self.source is None or source == self.source or taken is None \
                or not 0 <= now_ns - taken <= self.timeout_ns:
            self.source, self.taken_ns = source, now_ns
            return True
        self.refused += 1
        self.refused_source = source
        return False
