"""Command inputs that take geometry_msgs/Twist or TwistStamped, whichever their publishers send.

Fast DDS keeps one message type per topic name within a process, so one subscription
cannot take both types.  Each source topic therefore holds one subscription of one type and
follows the publishers the ROS graph shows on it (checked every :data:`GRAPH_PERIOD` s of
steady time):
while every publisher sends TwistStamped it takes TwistStamped, while every one sends Twist
it takes Twist, and it switches when that changes.  ``source_types`` pins a source to one
type (``Twist`` or ``TwistStamped``) instead of ``auto``.

Age.  A Twist is as old as its arrival.  A TwistStamped is as old as its header stamp says;
a zero stamp counts from its arrival.  A stamp more than :data:`FUTURE_TOLERANCE` s ahead of
the node clock, or more than :data:`PAST_LIMIT` s behind it, is a clock problem of the
sender: the message is taken at its stamp all the same (so it never wins while too old or in
the future), and the source warns and counts it (``bad_stamps``).

Conflicts.  A publisher of another type (one the source cannot take, or the other type
while the source is pinned) and publishers of both types at once are warned about at the
graph check that sees them (``type_conflicts`` counts the warnings); the source keeps the
type it has.
"""

from __future__ import annotations

from typing import Callable, Sequence

from geometry_msgs.msg import Twist, TwistStamped
from rclpy.clock import Clock, ClockType

from ..core.base import ConfigError

GRAPH_PERIOD = 0.5          # s, how often the publishers' types are looked up
FUTURE_TOLERANCE = 0.05     # s, a stamp this far ahead of the node clock is still fine
PAST_LIMIT = 10.0           # s, a stamp older than this is warned about

TYPES = {'Twist': Twist, 'TwistStamped': TwistStamped}
TYPE_NAMES = {'geometry_msgs/msg/Twist': 'Twist', 'geometry_msgs/msg/TwistStamped':
              'TwistStamped'}


def source_types(values: Sequence[str], n_sources: int) -> tuple[str, ...]:
    """Return the validated per-source type setting ('auto', 'Twist' or 'TwistStamped').

    A single ``auto`` (or the default of four) applies to every source.
    """
    values = tuple(str(v) for v in values)
    if all(v == 'auto' for v in values) and values:
        return ('auto',) * n_sources
    if len(values) != n_sources:
        raise ConfigError(f'parameter source_types needs one entry per source ({n_sources}), '
                          f'got {len(values)}')
    for value in values:
        if value not in ('auto', *TYPES):
            raise ConfigError(f'parameter source_types: {value!r} is not one of auto | Twist '
                              f'| TwistStamped')
    return values


def stamp_time_ns(sec: int, nanosec: int) -> int | None:
    """Return the time (ns) a header stamp says, or None for a zero stamp."""
    if sec == 0 and nanosec == 0:
        return None
    return sec * 1_000_000_000 + nanosec


class CommandInputs:
    """The subscriptions of a node's command sources, each following its publishers' type.

    ``accept(source, twist_msg, received_ns)`` gets every message (a Twist; the twist of a
    TwistStamped) with the time it counts from.  ``source`` objects need a ``topic``
    attribute; the counts here are per source, in the dicts ``type_conflicts``,
    ``bad_stamps`` and the current type in ``types``.
    """

    def __init__(self, node, sources: Sequence, pinned: Sequence[str], qos,
                 accept: Callable, now_ns: Callable[[], int], throttle) -> None:
        """Subscribe each source with its pinned type (Twist for auto until publishers show)."""
        self.node = node
        self.sources = list(sources)
        self.pinned = tuple(pinned)
        self.qos = qos
        self.accept = accept
        self.now_ns = now_ns
        self._throttle = throttle
        self.types = {s.topic: ('Twist' if p == 'auto' else p)
                      for s, p in zip(self.sources, self.pinned)}
        self.type_conflicts = {s.topic: 0 for s in self.sources}
        self.bad_stamps = {s.topic: 0 for s in self.sources}
        self.switches = 0
        self._conflict: dict[str, str] = {}        # topic -> the conflict last warned about
        self._subs = {s.topic: self._subscribe(s, self.types[s.topic]) for s in self.sources}
        self.check_graph()
        # on the steady clock: the check runs while simulated time stands still, too
        self.timer = node.create_timer(GRAPH_PERIOD, self.check_graph,
                                       clock=Clock(clock_type=ClockType.STEADY_TIME))

    # -------------------------------------------------------------- subscriptions
    def _subscribe(self, source, type_name: str):
        if type_name == 'TwistStamped':
            return self.node.create_subscription(
                TwistStamped, source.topic, lambda msg, s=source: self._on_stamped(s, msg),
                self.qos)
        return self.node.create_subscription(
            Twist, source.topic, lambda msg, s=source: self.accept(s, msg, self.now_ns()),
            self.qos)

    def _on_stamped(self, source, msg: TwistStamped) -> None:
        now = self.now_ns()
        stamp = msg.header.stamp
        at = stamp_time_ns(stamp.sec, stamp.nanosec)
        if at is None:
            at = now
        elif at > now + FUTURE_TOLERANCE * 1e9 or at < now - PAST_LIMIT * 1e9:
            self.bad_stamps[source.topic] += 1
            if self._throttle(f'stamp {source.topic}'):
                ahead = (at - now) * 1e-9
                self.node.get_logger().warning(
                    f'{source.topic}: TwistStamped stamped {abs(ahead):.3g} s '
                    f'{"ahead of" if ahead > 0 else "behind"} this node\'s clock (sender\'s '
                    f'clock off?); taken at its stamp ({self.bad_stamps[source.topic]} so far)')
        self.accept(source, msg.twist, at)

    # -------------------------------------------------------------------- graph
    def publisher_types(self, source) -> list[str]:
        """Return the type names of the publishers on a source's (resolved) topic."""
        topic = self._subs[source.topic].topic_name
        return [info.topic_type for info in self.node.get_publishers_info_by_topic(topic)]

    def check_graph(self) -> None:
        """Follow each auto source's publishers; warn about types no source can take."""
        for source, pinned in zip(self.sources, self.pinned):
            try:
                found = self.publisher_types(source)
            except Exception:       # noqa: BLE001 - the context is going away
                return
            kinds = {TYPE_NAMES.get(t, t) for t in found}
            usable = kinds & set(TYPES)
            other = sorted(kinds - set(TYPES))
            current = self.types[source.topic]
            conflict = ''
            if pinned != 'auto':
                wrong = sorted(kinds - {pinned})
                if wrong:
                    conflict = (f'publishers of {", ".join(wrong)} on a source pinned to '
                                f'{pinned} (source_types): their messages are not taken')
            else:
                if len(usable) == 1 and current not in usable:
                    self._switch(source, usable.pop())
                    current = self.types[source.topic]
                if len(usable) == 2:
                    conflict = (f'publishers of both Twist and TwistStamped: only {current} '
                                f'is taken (pin one with source_types)')
                elif other:
                    conflict = (f'publishers of {", ".join(other)}: a source takes '
                                f'geometry_msgs/Twist or TwistStamped only')
            if conflict and self._conflict.get(source.topic) != conflict:
                self.type_conflicts[source.topic] += 1
                self.node.get_logger().warning(f'{source.topic}: {conflict}')
            self._conflict[source.topic] = conflict

    def _switch(self, source, type_name: str) -> None:
        self.node.destroy_subscription(self._subs[source.topic])
        self._subs[source.topic] = self._subscribe(source, type_name)
        self.types[source.topic] = type_name
        self.switches += 1
        self.node.get_logger().info(f'{source.topic}: publishers send {type_name}, '
                                    f'subscribed as {type_name}')

    def destroy(self) -> None:
        """Drop the subscriptions and the graph timer."""
        self.node.destroy_timer(self.timer)
        for sub in self._subs.values():
            self.node.destroy_subscription(sub)
        self._subs.clear()
