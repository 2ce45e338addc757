"""Source arbitration: which Twist input the controller follows this cycle.

Each input keeps its latest accepted command and when it arrived on the node clock.  The
target is the freshest command of the highest-priority source whose age is at least zero and
below the command timeout; a source that never sent anything, or whose command is older
(or stamped in the future), takes no part.  With no such source there is no target.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np


@dataclass
class Source:
    """One Twist input: its latest accepted command and when it arrived (node clock)."""

    topic: str
    priority: int
    twist: np.ndarray | None = None
    received_ns: int | None = None
    received: int = 0
    rejected: int = 0
    limited: int = 0            # accepted Twists tracked beyond the limits (scaled down)
    unchecked: bool = False     # the latest Twist has not been compared with the limits yet


def select_source(sources: Sequence[Source], now_ns: int, timeout_ns: int) -> Source | None:
    """Return the freshest source of the highest priority younger than the timeout, or None."""
    best = None
    for source in sources:
        if source.received_ns is None:
            continue
        age = now_ns - source.received_ns
        if not 0 <= age < timeout_ns:
            continue
        if best is None or (source.priority, source.received_ns) > (best.priority,
                                                                    best.received_ns):
            best = source
    return best
