"""Joint feedback: the wheel joints' measured states, merged from partial JointStates by name."""

from __future__ import annotations

import math
import time
from typing import NamedTuple, Sequence

import numpy as np

from .base import WheelState
from .guard import fresh_within

#: s of motion at the limits a measurement may be ahead of its receive time: messages of one
#: source published over this long can arrive together (a late delivery, a stalled reader)
SLACK_S = 0.1
#: fraction of a joint's rate limit its measured rate may differ by beyond its acceleration
#: limit (measurement noise)
SLACK_RATE = 0.1
#: s after a refused message during which the measurement is in dispute
DISPUTE_S = 1.0
#: s a message's header stamp may be ahead of the node clock and still widen the bound (see
#: :meth:`JointFeedback.limit`): a reader stalled on simulated time lags the stamps by the
#: stall times the real-time factor; a source stamped on another clock (a
#: joint_state_publisher on the wall clock beside a base on simulated time) is years ahead
STAMP_LEAD_S = 10.0
#: a joint's source counts as gone once its last measurement is this many of its own
#: intervals old (and at least :data:`QUIET_MIN_S`): then messages that disagree with that
#: measurement but agree among themselves come from its replacement (a restarted base)
QUIET_INTERVALS = 3.0
QUIET_MIN_S = 0.1
_QUIET_MIN_NS = int(QUIET_MIN_S * 1e9)
#: how many messages in a row, each one reachable from the one before, make a replacement
REPLACEMENT_MESSAGES = 3
#: s for which a message taken between refused ones (two sources interleaved) keeps a joint's
#: source from counting as gone
MIXED_MEMORY_S = 10.0
_MIXED_MEMORY_NS = int(MIXED_MEMORY_S * 1e9)


_STAMP_LEAD_NS = int(STAMP_LEAD_S * 1e9)


class _Refused(NamedTuple):
    """A joint's value in the last refused message.

    ``run``: how many refused messages in a row, each reachable from the one before, end
    with it.
    """

    position: float
    velocity: float
    received_ns: int
    stamp_ns: int
    run: int


class JointFeedback:
    """The latest measured position and velocity of every wheel joint, merged by name.

    Kept in plain lists (a message's few values are set one by one, cheaper than numpy's
    item assignment); ``position``, ``velocity`` and ``received_ns`` give numpy copies.
    """

    def __init__(self, steer_joints: Sequence[str], drive_joints: Sequence[str]) -> None:
        """Start with nothing measured."""
        self.names = list(steer_joints) + list(drive_joints)
        self._index = {name: i for i, name in enumerate(self.names)}
        self._n = len(steer_joints)
        self._position = [math.nan] * len(self.names)
        self._velocity = [0.0] * len(self.names)
        self._received_ns = [-1] * len(self.names)
        #: when each joint was last measured on the steady clock (ns; -1: never)
        self.wall_ns = [-1] * len(self.names)
        self._complete = not self.names
        self._pairs: dict[tuple[str, ...], tuple[tuple[int, int], ...]] = {}
        #: per joint: the rate and acceleration limits (rad/s, rad/s^2) a measurement may
        #: move by between two messages; empty: every message is taken (see :meth:`limit`)
        self._rate: list[float] = []
        self._accel: list[float] = []
        self._hold_ns = 0
        self._stamp_ns = [-1] * len(self.names)     # header stamp of each joint's last one
        # per joint: the mean interval (ns, node clock) between its measurements (0: not
        # known yet); the last refused message's values, receive time, stamp and how many
        # refused messages in a row, each reachable from the one before, end with it; when
        # a message was last taken between refused ones (two sources interleaved)
        self._interval_ns = [0.0] * len(self.names)
        self._refused: list[_Refused | None] = [None] * len(self.names)
        self._mixed_ns = [-_MIXED_MEMORY_NS] * len(self.names)
        #: messages refused because they disagree with the joints' fresh measured state
        self.disagreeing = 0
        #: steady clock (ns) of the last two refusals (-1: none)
        self.disagreed_wall_ns = [-1, -1]
        #: messages taken that moved a joint further than its limits allow after its
        #: measurement had gone stale or its source quiet (a restarted or replaced source):
        #: the state jumped
        self.jumps = 0

    def limit(self, steer_rate: float, steer_accel: float, drive_rate: float,
              drive_accel: float, hold: float) -> None:
        """Refuse measurements no wheel can have moved to since the joint's last one.

        A message whose value for a wheel joint is further from that joint's measurement of
        less than ``hold`` s ago than the joint's limits allow in the time between (plus
        :data:`SLACK_S` of motion and :data:`SLACK_RATE` of the rate limit for noise) is
        refused whole: it comes from another source of the same joints (a second driver, a
        replayed bag, a joint_state_publisher's zeros), and taking it would make the state
        the commands are held against jump between two bases.  Once a joint's last
        measurement is ``hold`` s old it is stale and the next message is taken, whatever
        it says (a restarted base); such a jump is counted in :attr:`jumps`.  A restarted
        base can be back within ``hold``: once the joint's source has been quiet for
        :data:`QUIET_INTERVALS` of its own intervals (at least :data:`QUIET_MIN_S`), and
        none of its messages came between refused ones for :data:`MIXED_MEMORY_S` (a second
        source beside a living first), :data:`REPLACEMENT_MESSAGES` refused messages in a
        row, each reachable from the one before, are taken as such a jump.  While
        messages are refused again and again the measurement is in dispute
        (:meth:`disputed`).

        The time between is the node clock's, or the messages' own header stamps' when
        they are further apart: after a stall of the reader on simulated time the newest
        joint_states can be taken before the newest /clock, and the node clock lags the
        motion they carry.  A later stamp only ever widens the bound for the one source
        that sends it; a second source's messages, interleaved, are stamped close to the
        first's (or not at all) and still refused, and a stamp more than
        :data:`STAMP_LEAD_S` ahead of the node clock (another clock's) widens nothing.
        """
        n = self._n
        m = len(self.names) - n
        self._rate = [steer_rate] * n + [drive_rate] * m
        self._accel = [steer_accel] * n + [drive_accel] * m
        self._hold_ns = int(round(hold * 1e9))

    @property
    def position(self) -> np.ndarray:
        """Return the latest measured positions (rad; nan: never measured)."""
        return np.array(self._position, dtype=float)

    @property
    def velocity(self) -> np.ndarray:
        """Return the latest measured velocities (rad/s; 0: never measured)."""
        return np.array(self._velocity, dtype=float)

    @property
    def received_ns(self) -> np.ndarray:
        """Return when each joint was last measured (node clock, ns; -1: never)."""
        return np.array(self._received_ns, dtype=np.int64)

    def update_values(self, names: tuple[str, ...], position: Sequence[float],
                      velocity: Sequence[float], now_ns: int,
                      stamp_ns: int | None = None) -> bool:
        """Take a message's names and values (sequences of floats); as :meth:`update`.

        Which message entry goes to which wheel joint is worked out once per tuple of names
        (a repeated name: its last entry counts, as in a dict).  ``stamp_ns``: the
        message's header stamp (None or 0: none), see :meth:`limit`.
        """
        pairs = self._pairs.get(names)
        if pairs is None:
            found = {}
            for k, name in enumerate(names):
                i = self._index.get(name)
                if i is not None:
                    found[i] = k
            pairs = tuple(found.items())
            if len(self._pairs) < 16:
                self._pairs[names] = pairs
        if not pairs:
            return False
        pos, vel, rec, wall = self._position, self._velocity, self._received_ns, self.wall_ns
        wall_ns = time.monotonic_ns()
        jumped = False
        if self._rate:
            for i, k in pairs:
                if not self._plausible(i, position[k], velocity[k], now_ns, stamp_ns):
                    if 0 <= now_ns - rec[i] < self._hold_ns and \
                            not self._replaced(i, position[k], velocity[k], now_ns, stamp_ns):
                        self.disagreeing += 1
                        self.disagreed_wall_ns = [self.disagreed_wall_ns[1], wall_ns]
                        self._note_refused(pairs, position, velocity, now_ns, stamp_ns)
                        return False
                    jumped = True
            if jumped:
                # the refused messages were the new measurement's: no evidence of two
                # sources any more (a second one beside it is refused, and disputed, anew)
                self.jumps += 1
                self.disagreed_wall_ns = [-1, -1]
        stamps, interval, refused = self._stamp_ns, self._interval_ns, self._refused
        for i, k in pairs:
            last = rec[i]
            if 0 <= last < now_ns:
                step = now_ns - last
                interval[i] = step if interval[i] == 0.0 else interval[i] + 0.2 * (
                    step - interval[i])
            if refused[i] is not None:
                refused[i] = None
                if not jumped:          # the source's own message between refused ones
                    self._mixed_ns[i] = now_ns
            pos[i] = position[k]
            vel[i] = velocity[k]
            rec[i] = now_ns
            wall[i] = wall_ns
            stamps[i] = stamp_ns or -1
        if not self._complete:
            self._complete = min(rec) >= 0
        return True

    def _note_refused(self, pairs, position: Sequence[float], velocity: Sequence[float],
                      now_ns: int, stamp_ns: int | None) -> None:
        """Keep a refused message's values per joint, and how many agree in a row."""
        for j, k in pairs:
            before = self._refused[j]
            run = 1
            if before is not None and self._reachable(
                    j, before.position, before.velocity, before.received_ns, before.stamp_ns,
                    position[k], velocity[k], now_ns, stamp_ns):
                run = before.run + 1
            self._refused[j] = _Refused(position[k], velocity[k], now_ns, stamp_ns or -1, run)

    def _gone(self, i: int, at_ns: int) -> bool:
        """Return whether joint ``i``'s source counts as gone at ``at_ns`` (see :meth:`limit`).

        It does once its last measurement is quiet for :data:`QUIET_INTERVALS` of its own
        intervals (at least :data:`QUIET_MIN_S`), and no message of it was taken between
        refused ones for :data:`MIXED_MEMORY_S` (a second source beside a living first).
        """
        interval = self._interval_ns[i]
        return (interval != 0.0
                and at_ns - self._received_ns[i] >= max(_QUIET_MIN_NS, QUIET_INTERVALS * interval)
                and at_ns - self._mixed_ns[i] >= _MIXED_MEMORY_NS)

    def _replaced(self, i: int, position: float, velocity: float, now_ns: int,
                  stamp_ns: int | None) -> bool:
        """Return whether joint ``i``'s source is gone and these values come from another.

        It is when the source is gone and these values end :data:`REPLACEMENT_MESSAGES`
        refused messages in a row, each reachable from the one before.
        """
        refused = self._refused[i]
        if refused is None or refused.run < REPLACEMENT_MESSAGES - 1 \
                or not self._gone(i, now_ns):
            return False
        return self._reachable(i, refused.position, refused.velocity, refused.received_ns,
                               refused.stamp_ns, position, velocity, now_ns, stamp_ns)

    def replacing(self, now_ns: int) -> bool:
        """Return whether a joint's source is gone and a message unlike it just came.

        The message may be among the first of a restarted base (taken with the ones that
        agree with it) or a glitch: until that is known (at most :data:`QUIET_MIN_S` after
        the last such message) no command can be held against a measurement.
        """
        for i, refused in enumerate(self._refused):
            # (a joint measured longer ago than the hold is stale: its next message is taken)
            if refused is not None and 0 <= now_ns - refused.received_ns < _QUIET_MIN_NS \
                    and now_ns - self._received_ns[i] < self._hold_ns \
                    and self._gone(i, refused.received_ns):
                return True
        return False

    def fresh(self, now_ns: int, wall_now_ns: int, period: float) -> bool:
        """Return whether every joint was measured within two steps of ``period``.

        On both clocks: the steady one (``wall_now_ns``; a stalled simulated clock) and the
        node clock (``now_ns``; simulated time faster than real time, where 0.5 s of it may
        pass within 50 ms of wall time).
        """
        return (fresh_within(self.wall_ns, wall_now_ns, period)
                and fresh_within(self._received_ns, now_ns, period))

    def _plausible(self, i: int, position: float, velocity: float, now_ns: int,
                   stamp_ns: int | None) -> bool:
        """Return whether joint ``i`` can have moved to these values since its last ones."""
        last = self._received_ns[i]
        if last < 0:
            return True
        return self._reachable(i, self._position[i], self._velocity[i], last,
                               self._stamp_ns[i], position, velocity, now_ns, stamp_ns)

    def _reachable(self, i: int, was_position: float, was: float, last: int, before: int,
                   position: float, velocity: float, now_ns: int,
                   stamp_ns: int | None) -> bool:
        """Return whether joint ``i`` can move from one state to these values.

        The state was received at ``last`` and stamped ``before``; the values are received
        at ``now_ns`` and stamped ``stamp_ns``.
        """
        elapsed = max(now_ns - last, 0)
        if stamp_ns and before > 0 and before < stamp_ns <= now_ns + _STAMP_LEAD_NS:
            elapsed = max(elapsed, stamp_ns - before)
        dt = elapsed * 1e-9 + SLACK_S
        rate, accel = self._rate[i], self._accel[i]
        step = (position - was_position + math.pi) % (2.0 * math.pi) - math.pi
        # a joint measured faster than its rate limit (lowered at run time) moves at up to
        # that speed and brakes to the limit at the base's own deceleration, which the
        # lowered acceleration limit does not bound: from it, any rate down to the limit
        low = high = was
        if was > rate:
            low = rate
        elif was < -rate:
            high = -rate
        reach = accel * dt + SLACK_RATE * rate
        return (abs(step) <= max(rate, abs(was)) * dt
                and low - reach <= velocity <= high + reach)

    def disputed(self, wall_now_ns: int) -> bool:
        """Return whether the measurement is in dispute (steady clock ``wall_now_ns``).

        It is when two messages were refused within :data:`DISPUTE_S` of each other, the
        later one within :data:`DISPUTE_S` of now.
        Two sources of the same joints publish: which one is the base cannot be told, so
        the measurement is not to be trusted until the other one has been quiet that long.
        One refused message alone (a glitch) is only refused.
        """
        before, last = self.disagreed_wall_ns
        window = DISPUTE_S * 1e9
        return before >= 0 and last - before < window and wall_now_ns - last < window

    @property
    def complete(self) -> bool:
        """Return whether every wheel joint has been measured."""
        return self._complete

    def stale(self, now_ns: int, timeout: float) -> list[str]:
        """Return the joints not measured for ``timeout`` s or longer (or never)."""
        limit = now_ns - int(round(timeout * 1e9))
        return [name for name, t in zip(self.names, self._received_ns) if t < 0 or t <= limit]

    def age(self, now_ns: int) -> float:
        """Return how old (s) the oldest joint's measurement is (inf when one is missing)."""
        if not self._complete:
            return math.inf
        return (now_ns - min(self._received_ns)) * 1e-9

    def state(self) -> WheelState:
        """Return the measured wheel states."""
        n, pos, vel = self._n, self._position, self._velocity
        return WheelState(np.array(pos[:n]), np.array(vel[:n]),
                          np.array(pos[n:]), np.array(vel[n:]))
