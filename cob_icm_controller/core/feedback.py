"""Joint feedback: the wheel joints' measured states, merged from partial JointStates by name."""

from __future__ import annotations

import math
import time
from typing import Sequence

import numpy as np

from .base import WheelState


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
                      velocity: Sequence[float], now_ns: int) -> bool:
        """Take a message's names and values (sequences of floats); as :meth:`update`.

        Which message entry goes to which wheel joint is worked out once per tuple of names
        (a repeated name: its last entry counts, as in a dict).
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
        for i, k in pairs:
            pos[i] = position[k]
            vel[i] = velocity[k]
            rec[i] = now_ns
            wall[i] = wall_ns
        if not self._complete:
            self._complete = min(rec) >= 0
        return True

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
