"""Shared test settings: hypothesis profile; ROS isolation is set by ./run and checked here."""

import os
from pathlib import Path
import signal
import tempfile

from hypothesis import HealthCheck, settings
import pytest
from ros_domains import held_domain_id
from worker_groups import LOCKSTEP_ONLY, WALL_CLOCK_GROUPS, timed_groups

# derandomize: every run tries the same examples, so that the suite is deterministic
settings.register_profile('ci', max_examples=60, deadline=None, derandomize=True,
                          suppress_health_check=[HealthCheck.too_slow])
settings.load_profile('ci')

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'OFF')
os.environ.setdefault('ROS_LOG_DIR', tempfile.mkdtemp(prefix='cob_icm_test_roslog_'))


#: the signals caught here instead of ignored, with what they were
_CAUGHT: list = []


def _dropped(signum, frame) -> None:
    """Do nothing: the signal stays without effect on the test process, as asked."""


def pytest_configure(config):
    """Catch, and drop, the stop signals that were ignored where the run began.

    The tests signal the processes they start and expect them to stop as on a terminal:
    Ctrl-C a KeyboardInterrupt, a hangup a stop.  A run started in the background by a
    script ignores SIGINT, one under nohup SIGHUP, and an ignored signal stays ignored in
    every child (Python keeps an ignored SIGINT, the nodes an ignored SIGHUP, as nohup
    asks): such a test would wait for its child to the end of its time, or for ever.  A
    caught signal is reset to its default in a child: so the process that runs the tests
    catches and drops them (it still outlives its terminal), and the processes its tests
    start get the defaults (they stop on a hangup, as they would on a terminal).  pytest's
    main process, where it only hands the tests to xdist's workers, keeps them ignored, so
    that the workers start with them ignored and catch them in turn.
    """
    if not os.environ.get('PYTEST_XDIST_WORKER') and getattr(config.option, 'numprocesses',
                                                             None):
        return
    for sig in (signal.SIGINT, signal.SIGHUP):
        if signal.getsignal(sig) is signal.SIG_IGN:
            _CAUGHT.append((sig, signal.signal(sig, _dropped)))


def pytest_unconfigure(config):
    """Give back the ignoring, so that a signal during the interpreter's exit does nothing."""
    while _CAUGHT:
        sig, before = _CAUGHT.pop()
        signal.signal(sig, before)


@pytest.fixture
def ros_domain_id():
    """Return a ROS_DOMAIN_ID held by this test alone on the machine (see ros_domains.py)."""
    with held_domain_id() as domain:
        yield domain


def pytest_collection_modifyitems(config, items):
    """Put the tests that start ROS processes or follow the wall clock into two xdist groups.

    Each group runs one test after the other on one worker; the tests that only compute run
    on the third and on whichever worker is free. The timed tests come first so that their
    workers start with them; they are shared between the groups by their usual wall times
    (test/worker_groups.py), each group in collection order.
    """
    groups = [pytest.mark.xdist_group(f'wall_clock_{k}') for k in range(WALL_CLOCK_GROUPS)]
    timed, others = [], []
    for item in items:
        ros = item.path.parent.name == 'ros' and item.path.name not in LOCKSTEP_ONLY \
            and not item.get_closest_marker('lockstep')
        if ros or item.get_closest_marker('multiprocess') or \
                item.get_closest_marker('wall_clock'):
            timed.append(item)
        else:
            others.append(item)
    here = Path(__file__).resolve().parent
    keys = [f'{item.path.relative_to(here).as_posix()}::{item.originalname}' for item in timed]
    for item, k in zip(timed, timed_groups(keys)):
        item.add_marker(groups[k])
    items[:] = timed + others
