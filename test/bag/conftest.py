"""Fixtures for the bag tests (helpers live in bag_testlib.py beside this file)."""

from __future__ import annotations

import os
from pathlib import Path
import sys

import pytest

HERE = Path(__file__).resolve().parent
REPO_ROOT = HERE.parents[1]
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))  # so the test modules can import bag_testlib


@pytest.fixture
def child_env() -> dict[str, str]:
    """Return an environment for a child Python that imports this package from the repo."""
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join(
        [str(REPO_ROOT)] + [p for p in env.get('PYTHONPATH', '').split(os.pathsep) if p])
    env.setdefault('ROS_LOG_DIR', '/tmp')
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'OFF'
    return env


@pytest.fixture
def python() -> str:
    """Return the interpreter running the tests (the project's venv)."""
    return sys.executable
