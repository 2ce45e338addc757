"""Fixtures of the ROS tests: one Context per test, one executor, lockstep rigs.

No fixed sleeps: every wait is a spin loop bounded by a monotonic deadline.  In-process
tests keep ROS traffic inside the process (ROS_AUTOMATIC_DISCOVERY_RANGE=OFF, as ./run
sets); the multi-process tests choose their own ROS_DOMAIN_ID.  Helpers are in
ros_testlib.py beside this file.
"""

from __future__ import annotations

import os
from pathlib import Path
import subprocess
import sys

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))          # so the test modules can import ros_testlib

import pytest  # noqa: E402
import rclpy  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.signals import SignalHandlerOptions  # noqa: E402

from ros_testlib import Rig  # noqa: E402


@pytest.fixture
def context():
    """Yield an initialised rclpy Context of its own; shut it down afterwards."""
    ctx = Context()
    rclpy.init(args=[], context=ctx, signal_handler_options=SignalHandlerOptions.NO)
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)


@pytest.fixture
def executor(context):
    """Yield a SingleThreadedExecutor on the test's context."""
    ex = SingleThreadedExecutor(context=context)
    try:
        yield ex
    finally:
        ex.shutdown(timeout_sec=0.1)


@pytest.fixture
def rig(context):
    """Return a factory of lockstep rigs (icm_controller + fake_base + tap) on the context."""
    made = []

    def make(watch: dict, **kwargs) -> Rig:
        r = Rig(context, watch, **kwargs)
        made.append(r)
        return r
    yield make
    for r in made:
        r.close()


@pytest.fixture
def domain(ros_domain_id, monkeypatch):
    """Return a ROS_DOMAIN_ID of this test's own, set with discovery on localhost for this
    process and every process it starts.
    """
    monkeypatch.setenv('ROS_DOMAIN_ID', str(ros_domain_id))
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    return ros_domain_id


@pytest.fixture
def processes(tmp_path):
    """Start processes (an executable of this environment by name, or a path); stop whatever
    is still running at the end (by its own pid).  Each process's output goes to a log file
    (``output(proc)`` reads it) unless the call redirects it.
    """
    started = []
    bin_dir = Path(sys.executable).parent

    def start(exe: str, *args: str, **kwargs) -> subprocess.Popen:
        log = open(tmp_path / f'{Path(exe).name}.{len(started)}.log', 'w+')
        kwargs.setdefault('stdout', log)
        kwargs.setdefault('stderr', log)
        proc = subprocess.Popen([str(bin_dir / exe), *args], env=dict(os.environ), **kwargs)
        proc.log = log
        started.append(proc)
        return proc
    yield start
    for proc in started:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
        if proc.stdout not in (None, proc.log):
            proc.stdout.close()
        proc.log.close()
