"""Source arbitration: the freshest command of the highest priority within the timeout."""

import numpy as np

from cob_icm_controller.core.arbitration import Source, select_source

TIMEOUT = 500_000_000       # ns


def _sources(*received):
    """Return sources of priorities 100, 50, 10, 0 received at these times (None: never)."""
    sources = [Source(topic, prio) for topic, prio in
               (('joy', 100), ('arm', 50), ('nav', 10), ('cmd_vel', 0))]
    for source, at in zip(sources, received):
        if at is not None:
            source.twist = np.array([0.1, 0.0, 0.0])
            source.received_ns = at
    return sources


def test_nothing_received_selects_nothing():
    assert select_source(_sources(None, None, None, None), 10**9, TIMEOUT) is None
    assert select_source([], 10**9, TIMEOUT) is None


def test_the_highest_priority_among_the_fresh_ones_wins():
    sources = _sources(None, 900_000_000, 950_000_000, 990_000_000)
    assert select_source(sources, 10**9, TIMEOUT).topic == 'arm'
    sources = _sources(800_000_000, 900_000_000, None, None)
    assert select_source(sources, 10**9, TIMEOUT).topic == 'joy'


def test_a_stale_source_gives_way_to_a_fresh_lower_one():
    sources = _sources(10**9 - TIMEOUT, None, None, 10**9 - 1)
    assert select_source(sources, 10**9, TIMEOUT).topic == 'cmd_vel'     # age == timeout
    assert select_source(sources, 10**9 - 1, TIMEOUT).topic == 'joy'     # one ns younger


def test_a_command_from_the_future_takes_no_part():
    sources = _sources(10**9 + 1, None, 10**9, None)
    assert select_source(sources, 10**9, TIMEOUT).topic == 'nav'         # age 0 counts


def test_of_equal_priorities_the_freshest_wins():
    a, b = Source('a', 5), Source('b', 5)
    a.received_ns, b.received_ns = 900, 950
    assert select_source([a, b], 1000, TIMEOUT) is b
    a.received_ns = 960
    assert select_source([a, b], 1000, TIMEOUT) is a


def test_every_fresh_source_expires_to_none():
    sources = _sources(100, 200, 300, 400)
    assert select_source(sources, 400 + TIMEOUT, TIMEOUT) is None
    assert select_source(sources, 399 + TIMEOUT, TIMEOUT).topic == 'cmd_vel'
