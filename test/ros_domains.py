"""ROS_DOMAIN_IDs for the multi-process tests: each held by one test at a time on the host.

Tests that start ROS processes talk to them on a domain of their own, so that neither a
parallel worker of the same run nor another run of the suite on this machine is a second
source on it.  A domain is held by an exclusive ``flock`` on a file named after it; the
kernel releases the lock when the holder exits, so a killed run leaves nothing behind.  Of
the free domains the one released longest ago is taken, so that processes still shutting
down on a domain just released do not meet the next test.  The ids stay within 1-101, the
range whose DDS ports stay below Linux's ephemeral ports; 57 is left to the docs'
examples.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
from pathlib import Path
import tempfile

POOL = [d for d in range(1, 102) if d != 57]
FOLDER = Path(tempfile.gettempdir()) / 'cob_icm_test_domains'


@contextlib.contextmanager
def held_domain_id(wanted: int | None = None):
    """Hold a ROS_DOMAIN_ID no other test on this machine holds; yield it.

    ``wanted``: that domain, waiting until its holder lets it go (the docs' examples name
    theirs); otherwise a free one of the pool.
    """
    FOLDER.mkdir(exist_ok=True)
    if wanted is not None:
        with open(FOLDER / f'{wanted}.lock', 'a') as handle:
            fcntl.flock(handle, fcntl.LOCK_EX)
            yield wanted
        return

    def released(domain: int) -> float:
        try:
            return (FOLDER / f'{domain}.lock').stat().st_mtime
        except FileNotFoundError:
            return 0.0
    for domain in sorted(POOL, key=released):
        path = FOLDER / f'{domain}.lock'
        handle = open(path, 'a')
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        os.utime(path)
        try:
            yield domain
        finally:
            os.utime(path)
            handle.close()
        return
    raise RuntimeError(f'all {len(POOL)} test ROS_DOMAIN_IDs are held by other tests')
