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


def _on_hangup(signum, frame) -> None:
    """Do nothing: a suite started under nohup outlives its terminal."""


def _signals_as_on_a_terminal() -> None:
    """Catch SIGINT and SIGHUP in the test processes where they were ignored at start.

    The tests send these signals to themselves and to the processes they start, and expect
    what a terminal gives: Ctrl-C a KeyboardInterrupt, a hangup a stop.  A suite started in
    the background by a script inherits SIGINT ignored, one under nohup SIGHUP ignored, and
    every child of a test would inherit that too (Python keeps an ignored SIGINT, the nodes
    keep an ignored SIGHUP as nohup asks), so those tests would wait for a child that never
    stops.  A caught signal is reset to its default in a child, an ignored one is not: so
    SIGINT raises KeyboardInterrupt here, and SIGHUP is caught and dropped here (in xdist's
    workers too, told by the environment), and the children start as on a terminal.
    """
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    if signal.getsignal(signal.SIGHUP) is signal.SIG_IGN \
            or os.environ.get('COB_ICM_TEST_HANGUP_IGNORED'):
        os.environ['COB_ICM_TEST_HANGUP_IGNORED'] = '1'
        signal.signal(signal.SIGHUP, _on_hangup)


_signals_as_on_a_terminal()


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
