"""Record live ROS topics into a rosbag2 bag (MCAP storage), as ``ros2 bag record`` does.

:class:`Recorder` subscribes to each topic with ``raw=True`` and writes the CDR bytes it
receives unchanged into a :class:`~cob_icm_controller.bag.writer.BagWriter`:

* the type of a topic comes from the ROS graph (``Node.get_topic_names_and_types``); topics
  not yet published are looked for again every ``discovery_period`` seconds (wall time), and
  with ``topics=None`` every new topic is picked up that way;
* the subscription's QoS is adapted to what the publishers offer, as rosbag2 does: reliable
  only when every publisher offers reliable, transient-local only when every publisher does
  (otherwise best effort / volatile, which match any publisher); the offered profiles go into
  the channel's ``offered_qos_profiles`` metadata;
* the log time of a message is the recorder node's clock when the message is taken (the
  simulated time of ``/clock`` when the node has ``use_sim_time``); the publish time is the
  middleware's ``source_timestamp`` (rclpy 7.1.6 hands it to a two-argument callback; it is
  always the publisher's system time, so with simulated time the two clocks differ, as in
  rosbag2), or the log time when the middleware gives none;
* a wall-clock timer closes the chunk in progress every ``flush_period`` seconds, so a
  killed recording keeps everything but the last second;
* topics known in advance are declared with :meth:`Recorder.add_topic` (type and QoS
  given), which subscribes at once: nothing published after it is missed, even before the
  graph shows the publisher.

The recorder never spins by itself: add :attr:`Recorder.node` to an executor.
"""

from __future__ import annotations

from contextlib import suppress
import os
from pathlib import Path
import threading
from typing import Any, Callable, Iterable

from .schema import BagError, canonical_type_name, message_class, type_name_of
from .writer import BagWriter, qos_to_dict

__all__ = ['Recorder', 'adapt_qos', 'DEFAULT_DEPTH']

#: history depth of the recorder's subscriptions (keep last): room for bursts
DEFAULT_DEPTH = 100


def _is_hidden(name: str) -> bool:
    """Return whether a topic name has a hidden component (a leading underscore)."""
    return any(part.startswith('_') for part in name.split('/') if part)


def adapt_qos(offered: Iterable[Any], depth: int = DEFAULT_DEPTH) -> Any:
    """Return a subscription QoS compatible with every offered profile (rosbag2's rule).

    Reliable only if every publisher offers reliable, transient local only if every
    publisher offers it; keep last ``depth``.  With no publisher: reliable, volatile.
    """
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    profiles = list(offered)
    reliable = all(p.reliability == ReliabilityPolicy.RELIABLE for p in profiles)
    transient = bool(profiles) and all(
        p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in profiles)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=int(depth),
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if transient
                    else DurabilityPolicy.VOLATILE))


def _qos_profile(qos: Any, depth: int) -> Any:
    """Return a QoSProfile for add_topic's ``qos``: None, a QoSProfile, an int depth."""
    from rclpy.qos import QoSProfile
    if qos is None:
        return adapt_qos([], depth)
    if isinstance(qos, QoSProfile):
        return qos
    if isinstance(qos, int) and not isinstance(qos, bool):
        return QoSProfile(depth=qos)
    raise BagError(f'qos must be a QoSProfile, a depth or None, not {type(qos).__name__}')


class Recorder:
    """Record topics of a running ROS graph into a new rosbag2 bag directory.

    Parameters
    ----------
    node : rclpy Node, rclpy Context or None
        The node to record with (its clock gives the log times), or the context in which
        the recorder creates its own node ``node_name`` (None: the default context).
    bag_dir : path
        The bag directory to create; it must not exist.
    topics : iterable of str or None
        Topic names (relative names resolve in the node's namespace).  None records every
        topic the graph shows, now or later (hidden topics excepted).
    compression : {'none', 'zstd', 'lz4'}
        MCAP chunk compression.
    use_sim_time : bool
        Only for a node the recorder creates: log times from ``/clock``.
    depth : int
        History depth of the subscriptions.
    discovery_period, flush_period : float
        Seconds (wall clock) between graph look-ups and between chunk flushes.
    on_message : callable or None
        Called as ``on_message(topic, cdr_bytes, log_time_ns)`` after each message is
        written (the demo keeps what its metrics need this way, without a second
        subscription).  Exceptions it raises propagate to the executor.

    Raises
    ------
    BagError
        The output path exists or cannot be created, or an option is invalid.
    """

    def __init__(self, node: Any, bag_dir: str | os.PathLike[str],
                 topics: Iterable[str] | None = None, *, compression: str = 'none',
                 node_name: str = 'cob_icm_recorder', use_sim_time: bool = False,
                 depth: int = DEFAULT_DEPTH, discovery_period: float = 0.1,
                 flush_period: float = 1.0,
                 on_message: Callable[[str, bytes, int], None] | None = None) -> None:
        """Create the bag (and the node, when given a context); subscribe on start()."""
        if isinstance(depth, bool) or not isinstance(depth, int) or depth <= 0:
            raise BagError(f'depth must be a positive integer, not {depth!r}')
        for name, value in (('discovery_period', discovery_period),
                            ('flush_period', flush_period)):
            if not (isinstance(value, (int, float)) and value > 0):
                raise BagError(f'{name} must be a positive number of seconds, not {value!r}')
        if on_message is not None and not callable(on_message):
            raise BagError('on_message must be callable')
        self._on_message = on_message
        self._depth = depth
        self._discovery_period = float(discovery_period)
        self._flush_period = float(flush_period)
        self._wanted_all = topics is None
        wanted = [] if topics is None else list(topics)
        for name in wanted:
            if not isinstance(name, str) or not name:
                raise BagError(f'topic names must be non-empty strings, not {name!r}')
        self._lock = threading.Lock()
        self._owns_node = False
        from rclpy.node import Node
        if isinstance(node, Node):
            self._node = node
        else:
            from rclpy.parameter import Parameter
            self._node = Node(node_name, context=node, parameter_overrides=[
                Parameter('use_sim_time', value=bool(use_sim_time))])
            self._owns_node = True
        try:
            # names first, then the bag: a bad name leaves no empty bag behind
            self._wanted = [self._resolve(name) for name in wanted]
            self._writer = BagWriter(bag_dir, compression=compression,
                                     flush_interval_s=self._flush_period)
        except BaseException:
            if self._owns_node:
                self._node.destroy_node()
            raise
        self._types: dict[str, str] = {}        # topic -> canonical type, once subscribed
        self._subscriptions: dict[str, Any] = {}
        self._counts: dict[str, int] = {}
        self._warned: set[str] = set()
        self._failed: set[str] = set()          # topics whose type cannot be recorded
        self._discovery_timer: Any = None
        self._flush_timer: Any = None
        self._started = False
        self._closed = False
        self.error: str | None = None           # first write failure (recording stopped)

    # -------------------------------------------------------------------- properties
    @property
    def node(self) -> Any:
        """Return the node the recorder subscribes with (add it to an executor)."""
        return self._node

    @property
    def path(self) -> Path:
        """Return the bag directory."""
        return self._writer.path

    @property
    def counts(self) -> dict[str, int]:
        """Return {topic: messages written} for every subscribed topic."""
        with self._lock:
            return dict(self._counts)

    @property
    def message_count(self) -> int:
        """Return the number of messages written."""
        with self._lock:
            return sum(self._counts.values())

    @property
    def topics(self) -> dict[str, str]:
        """Return {topic: type} of the subscribed topics."""
        return dict(self._types)

    @property
    def missing(self) -> list[str]:
        """Return the requested topics not subscribed yet (not seen in the graph)."""
        return [name for name in self._wanted
                if name not in self._types and name not in self._failed]

    @property
    def unrecordable(self) -> list[str]:
        """Return the topics seen but not recordable (their type could not be loaded)."""
        return sorted(self._failed)

    @property
    def closed(self) -> bool:
        """Return True once close() ran."""
        return self._closed

    # ----------------------------------------------------------------------- control
    def start(self) -> 'Recorder':
        """Subscribe to what the graph shows now and start the discovery and flush timers."""
        if self._closed:
            raise BagError(f"recorder of '{self.path}' is closed")
        if self._started:
            return self
        from rclpy.clock import Clock, ClockType
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._started = True
        self.discover()
        self._flush_timer = self._node.create_timer(self._flush_period, self.flush, clock=steady)
        if self._wanted_all or self.missing:
            self._discovery_timer = self._node.create_timer(
                self._discovery_period, self._on_discovery, clock=steady)
        return self

    def add_topic(self, name: str, type_name: Any, qos: Any = None) -> None:
        """Record ``name`` of ``type_name`` from now on, with subscription QoS ``qos``.

        ``type_name`` is 'pkg/msg/Type', 'pkg/Type' or the message class.  ``qos`` is a
        QoSProfile, a depth, or None (reliable, volatile, keep last ``depth``);
        it is also what the bag's ``offered_qos_profiles`` says, the publishers being
        unknown yet.  Raises BagError for an unknown type or a topic of another type.
        """
        if self._closed:
            raise BagError(f"recorder of '{self.path}' is closed")
        topic = self._resolve(name)
        profile = _qos_profile(qos, self._depth)
        if not isinstance(type_name, str):
            type_name = type_name_of(type_name)
        self._subscribe(topic, canonical_type_name(type_name), profile, [profile])
        if topic not in self._wanted:
            self._wanted.append(topic)

    def discover(self) -> None:
        """Subscribe to every wanted topic the graph shows and that is not subscribed yet."""
        if self._closed:
            return
        try:
            graph = self._node.get_topic_names_and_types()
        except Exception:       # noqa: BLE001 - a context shutting down: try again later
            return
        for name, types in graph:
            if name in self._types or name in self._failed:
                continue
            if self._wanted_all:
                if _is_hidden(name):
                    continue
            elif name not in self._wanted:
                continue
            if not types:
                continue
            if len(types) > 1 and name not in self._warned:
                self._warned.add(name)
                self._node.get_logger().warning(
                    f"topic '{name}' has several types ({', '.join(types)}): recording "
                    f'{types[0]}')
            try:
                offered = [info.qos_profile
                           for info in self._node.get_publishers_info_by_topic(name)
                           if info.topic_type == types[0]]
                self._subscribe(name, canonical_type_name(types[0]),
                                adapt_qos(offered, self._depth), offered)
            except BagError as err:
                self._failed.add(name)
                self._node.get_logger().error(f"cannot record '{name}': {err}")

    def flush(self) -> None:
        """Hand everything written so far to the operating system (a complete chunk)."""
        if self._closed or self.error is not None:
            return
        writer = self._writer
        if writer.durable_message_count < writer.message_count:
            try:
                writer.flush()
            except BagError as err:
                self._fail(err)

    def close(self) -> None:
        """Stop recording and finish the bag (summary, indexes, metadata.yaml)."""
        if self._closed:
            return
        self._closed = True
        node = self._node
        for timer in (self._discovery_timer, self._flush_timer):
            if timer is not None:
                with suppress(Exception):       # the node may be gone already
                    node.destroy_timer(timer)
        self._discovery_timer = self._flush_timer = None
        for sub in self._subscriptions.values():
            with suppress(Exception):
                node.destroy_subscription(sub)
        self._subscriptions.clear()
        try:
            self._writer.close()
        finally:
            if self._owns_node:
                with suppress(Exception):
                    node.destroy_node()

    def __enter__(self) -> 'Recorder':
        """Start and return the recorder."""
        return self.start()

    def __exit__(self, *exc_info: object) -> None:
        """Finish the bag."""
        self.close()

    # ----------------------------------------------------------------------- helpers
    def _resolve(self, name: str) -> str:
        """Return the fully qualified name of a topic for this node."""
        try:
            return self._node.resolve_topic_name(name)
        except Exception as err:    # noqa: BLE001 - rclpy's name validation errors
            reason = str(err).split(', at ')[0].removeprefix('failed to resolve name: ')
            raise BagError(f"invalid topic name '{name}': {reason}") from None

    def _on_discovery(self) -> None:
        """Timer: look for wanted topics; stop looking once every named one is there."""
        self.discover()
        if not self._wanted_all and not self.missing and self._discovery_timer is not None:
            self._node.destroy_timer(self._discovery_timer)
            self._discovery_timer = None

    def _subscribe(self, topic: str, type_name: str, profile: Any, offered: list[Any]) -> None:
        """Add the topic to the bag and subscribe to it raw."""
        known = self._types.get(topic)
        if known is not None:
            if known != type_name:
                raise BagError(f"topic '{topic}' is recorded as {known}, not {type_name}")
            return
        cls = message_class(type_name)
        self._writer.add_topic(topic, type_name, [qos_to_dict(p) for p in offered])
        with self._lock:
            self._counts[topic] = 0
        self._types[topic] = type_name
        self._subscriptions[topic] = self._node.create_subscription(
            cls, topic, self._callback(topic), profile, raw=True)

    def _callback(self, topic: str) -> Any:
        """Return the subscription callback writing raw messages of ``topic``."""
        clock = self._node.get_clock()
        writer = self._writer
        listener = self._on_message

        def on_message(data: bytes, info: dict) -> None:
            if self._closed or self.error is not None:
                return
            log_ns = clock.now().nanoseconds
            source_ns = info.get('source_timestamp') if isinstance(info, dict) else None
            publish_ns = source_ns if isinstance(source_ns, int) and source_ns > 0 else log_ns
            try:
                writer.write(topic, data, log_ns, publish_ns)
            except BagError as err:
                self._fail(err)
                return
            with self._lock:
                self._counts[topic] += 1
            if listener is not None:
                listener(topic, data, log_ns)

        return on_message

    def _fail(self, err: Exception) -> None:
        """Remember the first write failure and stop writing."""
        if self.error is None:
            self.error = str(err)
            self._node.get_logger().error(f'recording stopped: {err}')
