"""Shared test settings: hypothesis profile; ROS isolation is set by ./run and checked here."""

import os
import tempfile

from hypothesis import HealthCheck, settings
import pytest
from ros_domains import held_domain_id

settings.register_profile('ci', max_examples=60, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.load_profile('ci')

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'OFF')
os.environ.setdefault('ROS_LOG_DIR', tempfile.mkdtemp(prefix='cob_icm_test_roslog_'))


@pytest.fixture
def ros_domain_id():
    """Return a ROS_DOMAIN_ID held by this test alone on the machine (see ros_domains.py)."""
    with held_domain_id() as domain:
        yield domain
