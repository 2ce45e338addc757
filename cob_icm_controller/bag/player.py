"""Republish a bag's messages with their recorded timing, as ``ros2 bag play`` does.

:class:`Player` reads a bag (:class:`~cob_icm_controller.bag.reader.BagReader`) in log-time
order and publishes each message when its time comes: message ``i`` at wall time
``start + delay + (log_time_i - bag_start) / rate``.  The player never publishes early; when
it falls behind it publishes at once, keeping the order.

Publishers use the recorded message types (the class is imported from the type name) and
publish the recorded CDR bytes unchanged (rclpy 7.1.6's ``Publisher.publish`` takes bytes).
Their QoS comes from the recorded ``offered_qos_profiles``: reliable if any recorded
publisher offered reliable (a reliable publisher also serves best-effort subscribers),
transient local likewise, keep last with the largest recorded depth (at least 10).  Deadline,
lifespan and liveliness are not replayed.

``/clock`` is not replayed unless named in ``topics``: a recorded clock would fight the
clock of whatever runs now.

Remapping and the controller's inputs.  ``remaps`` maps a recorded topic SRC to a
destination DST (``--remap SRC:=DST``).  icm_controller subscribes ``geometry_msgs/Twist`` on
its inputs, and a TwistStamped on one of them would not match.  So a recorded
``geometry_msgs/TwistStamped`` whose destination is a controller input -- a name that is, or
ends at a ``/`` in, ``cmd_vel``, ``cmd_vel/joy``, ``cmd_vel/arm`` or ``cmd_vel/nav`` -- or a
destination listed in ``twist_topics`` is published as the ``Twist`` it carries (the header is
dropped).  Any other topic keeps its recorded type.  Relative destinations resolve in the
player node's namespace, so ``--ros-args -r __ns:=/robot`` works as for any node; recorded
names are absolute and are published as recorded.
"""

from __future__ import annotations

from contextlib import suppress
from dataclasses import dataclass
import math
import time
from typing import Any, Callable, Iterable, Iterator, Mapping

from .reader import BagReader
from .schema import BagError, canonical_type_name, message_class

__all__ = [
    'CONTROLLER_INPUTS',
    'Player',
    'is_controller_input',
    'parse_remap',
    'qos_from_offered',
]

#: icm_controller's default Twist inputs
CONTROLLER_INPUTS = ('cmd_vel/joy', 'cmd_vel/arm', 'cmd_vel/nav', 'cmd_vel')
TWIST = 'geometry_msgs/msg/Twist'
TWIST_STAMPED = 'geometry_msgs/msg/TwistStamped'
CLOCK_TOPIC = '/clock'


def is_controller_input(name: str, extra: Iterable[str] = ()) -> bool:
    """Return whether a destination name is one of the controller's Twist inputs."""
    bare = name.strip('/')
    if any(bare == x.strip('/') for x in extra):
        return True
    return any(bare == x or bare.endswith('/' + x) for x in CONTROLLER_INPUTS)


def parse_remap(text: str) -> tuple[str, str]:
    """Return (SRC, DST) of a ``SRC:=DST`` remap rule; BagError when malformed."""
    src, sep, dst = str(text).partition(':=')
    if not sep or not src.strip() or not dst.strip() or ':=' in dst:
        raise BagError(f"remap '{text}' is not of the form SRC:=DST")
    return src.strip(), dst.strip()


def _importable(type_name: str) -> bool:
    """Return whether the Python class of a message type can be imported here."""
    try:
        message_class(canonical_type_name(type_name))
    except BagError:
        return False
    return True


def _absolute(name: str) -> str:
    """Return a recorded-topic name in the absolute form the bag stores."""
    return name if name.startswith('/') else '/' + name


def qos_from_offered(text: str, minimum_depth: int = 10) -> Any:
    """Return a publisher QoSProfile serving every profile of an offered_qos_profiles string."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    profiles: list[Any] = []
    if text:
        try:
            import yaml
            loaded = yaml.safe_load(text)
            if isinstance(loaded, list):
                profiles = [p for p in loaded if isinstance(p, dict)]
        except Exception:       # noqa: BLE001 - unreadable metadata: use the defaults
            profiles = []
    reliability = ReliabilityPolicy.RELIABLE
    durability = DurabilityPolicy.VOLATILE
    depth = minimum_depth
    if profiles:
        values = [str(p.get('reliability', '')).lower() for p in profiles]
        if all(v == 'best_effort' for v in values):
            reliability = ReliabilityPolicy.BEST_EFFORT
        if any(str(p.get('durability', '')).lower() == 'transient_local' for p in profiles):
            durability = DurabilityPolicy.TRANSIENT_LOCAL
        for p in profiles:
            d = p.get('depth')
            if isinstance(d, int) and not isinstance(d, bool) and 0 < d <= 100000:
                depth = max(depth, d)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=reliability,
                      durability=durability)


@dataclass
class _Route:
    """How one recorded topic is republished."""

    source: str
    destination: str
    type_name: str          # recorded type
    publish_type: str       # published type
    publisher: Any = None
    count: int = 0


class Player:
    """Publish a bag's messages on their topics with the recorded timing scaled by ``rate``.

    Parameters
    ----------
    node : rclpy Node, rclpy Context or None
        The node to publish with, or the context in which the player creates its own node
        ``node_name`` (None: the default context).
    bag : path
        A bag directory or an .mcap file.
    rate : float
        Playback speed: 2 plays twice as fast.
    loop : bool
        Start over after the last message, forever (until :meth:`stop` or close()).
    remaps : mapping or iterable of (SRC, DST)
        Publish recorded topic SRC under DST.
    topics : iterable of str or None
        Recorded topics to play (None: all but ``/clock``).  Remap sources are played too.
    twist_topics : iterable of str
        Further destinations on which a TwistStamped is published as Twist.
    start_delay : float
        Seconds between the first :meth:`step` and the first message's due time.
    clock : callable
        Monotonic seconds (tests may pass their own).

    Raises
    ------
    BagError
        An unreadable bag, an unknown topic or message type, a bad name or option.
    """

    def __init__(self, node: Any, bag: Any, *, rate: float = 1.0, loop: bool = False,
                 remaps: Mapping[str, str] | Iterable[tuple[str, str]] | None = None,
                 topics: Iterable[str] | None = None, twist_topics: Iterable[str] = (),
                 start_delay: float = 0.0, node_name: str = 'cob_icm_player',
                 clock: Callable[[], float] = time.monotonic) -> None:
        """Open the bag, work out the routes and create the publishers."""
        if not (isinstance(rate, (int, float)) and math.isfinite(rate) and rate > 0):
            raise BagError(f'rate must be a positive number, not {rate!r}')
        if not (isinstance(start_delay, (int, float)) and start_delay >= 0):
            raise BagError(f'start_delay must be >= 0 s, not {start_delay!r}')
        self._rate = float(rate)
        self._loop = bool(loop)
        self._start_delay = float(start_delay)
        self._clock = clock
        self._reader = BagReader(bag)
        self._routes = self._plan(remaps, topics, tuple(twist_topics))
        self._owns_node = False
        from rclpy.node import Node
        if isinstance(node, Node):
            self._node = node
        else:
            self._node = Node(node_name, context=node)
            self._owns_node = True
        try:
            self._create_publishers()
        except BaseException:
            self.close()
            raise
        self._start_ns = self._reader.start_ns
        self._period_s = max(self._reader.duration_ns, 1_000_000) * 1e-9 / self._rate
        self._origin: float | None = None      # wall time of bag_start in this pass
        self._iterator: Iterator[tuple[str, str, int, int, bytes]] | None = None
        self._pending: tuple[str, str, int, int, bytes] | None = None
        self._passes = 0
        self._done = False
        self._closed = False
        self._twist_cls: Any = None
        self._stamped_cls: Any = None

    # ----------------------------------------------------------------- planning
    def _plan(self, remaps: Any, topics: Iterable[str] | None,
              twist_topics: tuple[str, ...]) -> dict[str, _Route]:
        """Return {recorded topic: route} for the topics to play."""
        info = self._reader.topic_info()
        types: dict[str, str] = {}
        for t in info:
            if t.name in types and types[t.name] != t.type:
                raise BagError(f"topic '{t.name}' has several types in the bag "
                               f'({types[t.name]}, {t.type}); cannot replay it')
            types[t.name] = t.type
        rules: dict[str, str] = {}
        items = remaps.items() if isinstance(remaps, Mapping) else (remaps or [])
        for src, dst in items:
            rules[_absolute(str(src))] = str(dst)

        def known(name: str, what: str) -> str:
            if name not in types:
                listing = ', '.join(sorted(types)) or 'no topics'
                raise BagError(f"{what} '{name}' is not in the bag (it has {listing})")
            return name

        if topics is None:
            selected = [name for name in sorted(types) if name != CLOCK_TOPIC]
            # all topics: those whose type this install lacks (tf2_msgs from the PyPI
            # wheels) are left out and named in `unplayable`, not a reason to refuse the bag
            self.unplayable = [name for name in selected if not _importable(types[name])]
            selected = [name for name in selected if name not in self.unplayable]
            if self.unplayable and not selected:       # nothing left to play: say why
                try:
                    message_class(canonical_type_name(types[self.unplayable[0]]))
                except BagError as err:
                    raise BagError(f"cannot replay '{self.unplayable[0]}': {err}") from None
        else:
            selected = [known(_absolute(str(t)), 'topic') for t in topics]
        for src in rules:
            known(src, 'remap source')
            if src not in selected:
                selected.append(src)
        routes: dict[str, _Route] = {}
        for name in selected:
            type_name = canonical_type_name(types[name]) if types[name] else ''
            if not type_name:
                raise BagError(f"topic '{name}' has no message type in the bag")
            destination = rules.get(name, name)
            publish_type = type_name
            if type_name == TWIST_STAMPED and is_controller_input(destination, twist_topics):
                publish_type = TWIST
            routes[name] = _Route(name, destination, type_name, publish_type)
        by_destination: dict[str, str] = {}
        for route in routes.values():
            other = by_destination.setdefault(route.destination, route.publish_type)
            if other != route.publish_type:
                raise BagError(f"topics of types {other} and {route.publish_type} cannot both "
                               f"be published on '{route.destination}'")
        return routes

    #: topics of the bag left out because their message type is not importable here
    unplayable: list = []

    def _create_publishers(self) -> None:
        """Create one publisher per destination, with the recorded QoS."""
        offered = {t.name: t.offered_qos_profiles for t in self._reader.topic_info()}
        publishers: dict[str, Any] = {}
        for route in self._routes.values():
            if route.destination in publishers:
                route.publisher = publishers[route.destination]
                continue
            try:
                cls = message_class(route.publish_type)
            except BagError as err:
                raise BagError(f"cannot replay '{route.source}': {err} "
                               '(leave it out with --topics)') from None
            if route.type_name != route.publish_type:
                message_class(route.type_name)
            try:
                publisher = self._node.create_publisher(
                    cls, route.destination, qos_from_offered(offered.get(route.source, '')))
            except Exception as err:    # noqa: BLE001 - rclpy's name validation errors
                text = ' '.join(str(err).split())
                raise BagError(f"cannot publish on '{route.destination}': {text}") from None
            publishers[route.destination] = route.publisher = publisher

    # ---------------------------------------------------------------- properties
    @property
    def node(self) -> Any:
        """Return the publishing node (add it to an executor for graph events)."""
        return self._node

    @property
    def routes(self) -> dict[str, tuple[str, str]]:
        """Return {recorded topic: (destination, published type)}."""
        return {r.source: (r.destination, r.publish_type) for r in self._routes.values()}

    @property
    def publishers(self) -> dict[str, Any]:
        """Return {destination: rclpy Publisher}."""
        return {r.destination: r.publisher for r in self._routes.values()}

    @property
    def counts(self) -> dict[str, int]:
        """Return {recorded topic: messages published}."""
        return {r.source: r.count for r in self._routes.values()}

    @property
    def message_count(self) -> int:
        """Return the number of messages published."""
        return sum(r.count for r in self._routes.values())

    @property
    def passes(self) -> int:
        """Return how many passes over the bag were completed."""
        return self._passes

    @property
    def done(self) -> bool:
        """Return True once the last message was published (never with loop)."""
        return self._done

    # ------------------------------------------------------------------- playing
    def _next(self) -> tuple[str, str, int, int, bytes] | None:
        """Return the next message of this pass, starting passes as needed."""
        if self._pending is not None:
            return self._pending
        while True:
            if self._iterator is None:
                self._iterator = self._reader.messages(list(self._routes))
            try:
                self._pending = next(self._iterator)
                return self._pending
            except StopIteration:
                self._iterator = None
                self._passes += 1
                if not self._loop:
                    self._done = True
                    return None
                self._origin = (self._origin or self._clock()) + self._period_s
                if self.message_count == 0:     # nothing to play in any pass
                    self._done = True
                    return None

    def step(self) -> float | None:
        """Publish every message that is due; return seconds until the next one (None: done)."""
        if self._closed or self._done:
            return None
        now = self._clock()
        if self._origin is None:
            self._origin = now + self._start_delay
        while True:
            message = self._next()
            if message is None:
                return None
            topic, _, log_ns, _, data = message
            due = self._origin + (log_ns - self._start_ns) * 1e-9 / self._rate
            if due > now:
                return due - now
            self._publish(self._routes[topic], data)
            self._pending = None
            now = self._clock()

    def _publish(self, route: _Route, data: bytes) -> None:
        """Publish one recorded message on its route."""
        if route.publish_type == route.type_name:
            route.publisher.publish(data)
        else:       # TwistStamped -> Twist for a controller input
            from rclpy.serialization import deserialize_message
            if self._stamped_cls is None:
                self._stamped_cls = message_class(TWIST_STAMPED)
            try:
                stamped = deserialize_message(data, self._stamped_cls)
            except Exception as err:    # noqa: BLE001 - a damaged message: one line
                raise BagError(f"cannot decode a TwistStamped on '{route.source}': "
                               f'{type(err).__name__}') from None
            route.publisher.publish(stamped.twist)
        route.count += 1

    def play(self, executor: Any = None, *, should_stop: Callable[[], bool] | None = None,
             max_wait: float = 0.1) -> int:
        """Play to the end (forever with loop) and return the number of messages published.

        Between messages ``executor`` (if given) is spun, else the player just waits;
        ``should_stop()`` ends playing early.
        """
        while not (should_stop is not None and should_stop()):
            wait = self.step()
            if wait is None:
                break
            wait = min(max(wait, 0.0), max_wait)
            if executor is not None:
                executor.spin_once(timeout_sec=wait)
            else:
                time.sleep(wait)
        return self.message_count

    def wait_for_subscribers(self, executor: Any = None, timeout: float = 5.0) -> bool:
        """Wait until every destination has a subscriber (at most ``timeout`` s wall).

        Returns whether they all have one.  Spins ``executor`` meanwhile if given.
        """
        deadline = time.monotonic() + timeout
        publishers = list(self.publishers.values())
        while not all(p.get_subscription_count() > 0 for p in publishers):
            left = deadline - time.monotonic()
            if left <= 0:
                return False
            if executor is not None:
                executor.spin_once(timeout_sec=min(left, 0.05))
            else:
                time.sleep(min(left, 0.01))
        return True

    def wait_for_acks(self, timeout: float = 1.0) -> bool:
        """Wait until reliable subscribers acknowledged what was published (at most timeout s)."""
        from rclpy.duration import Duration
        deadline = time.monotonic() + timeout
        ok = True
        for publisher in self.publishers.values():
            left = max(0.0, deadline - time.monotonic())
            try:
                ok = publisher.wait_for_all_acked(Duration(seconds=left)) and ok
            except Exception:       # noqa: BLE001 - best effort publishers, a context gone
                pass
        return ok

    def close(self) -> None:
        """Stop playing and release the publishers (and the node the player created)."""
        if getattr(self, '_closed', False):
            return
        self._closed = True
        self._iterator = None
        node = getattr(self, '_node', None)
        if node is None:
            return
        seen: set[int] = set()
        for route in self._routes.values():
            if route.publisher is not None and id(route.publisher) not in seen:
                seen.add(id(route.publisher))
                with suppress(Exception):       # the node may be gone
                    node.destroy_publisher(route.publisher)
        if self._owns_node:
            with suppress(Exception):
                node.destroy_node()

    def __enter__(self) -> 'Player':
        """Return the player."""
        return self

    def __exit__(self, *exc_info: object) -> None:
        """Close the player."""
        self.close()
