"""Fixtures for the bag-command tests: one rclpy Context and executor per test."""

from __future__ import annotations

import os
from pathlib import Path
import sys

import pytest

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))  # so the test modules can import bagcli_testlib

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'OFF')


@pytest.fixture
def context():
    """Return a fresh, initialised rclpy Context (nothing leaves the process), shut down after."""
    import rclpy
    from rclpy.context import Context
    from rclpy.signals import SignalHandlerOptions
    ctx = Context()
    rclpy.init(args=[], context=ctx, signal_handler_options=SignalHandlerOptions.NO)
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)


@pytest.fixture
def executor(context):
    """Return a SingleThreadedExecutor on the test's context."""
    from rclpy.executors import SingleThreadedExecutor
    ex = SingleThreadedExecutor(context=context)
    try:
        yield ex
    finally:
        ex.shutdown(timeout_sec=0.1)


@pytest.fixture
def node(context, executor):
    """Return a node of the test (publishers, subscribers), spun by ``executor``."""
    from rclpy.node import Node
    n = Node('bagcli_test', context=context)
    executor.add_node(n)
    try:
        yield n
    finally:
        n.destroy_node()


@pytest.fixture
def isolated_env(tmp_path, ros_domain_id):
    """Return an environment for ROS child processes talking to this one over loopback.

    A ROS_DOMAIN_ID of this test's own and discovery on localhost
    only; the test's own context is made afterwards with the same settings (see
    ``loopback_context``).
    """
    domain = ros_domain_id
    env = dict(os.environ)
    repo = str(HERE.parents[1])
    env['PYTHONPATH'] = os.pathsep.join(
        [repo] + [p for p in env.get('PYTHONPATH', '').split(os.pathsep) if p])
    env['ROS_DOMAIN_ID'] = str(domain)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.setdefault('ROS_LOG_DIR', str(tmp_path / 'roslog'))
    return env


@pytest.fixture
def loopback_context(isolated_env, monkeypatch):
    """Return a Context that discovers the child processes started with ``isolated_env``."""
    import rclpy
    from rclpy.context import Context
    from rclpy.signals import SignalHandlerOptions
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    monkeypatch.setenv('ROS_DOMAIN_ID', isolated_env['ROS_DOMAIN_ID'])
    ctx = Context()
    rclpy.init(args=[], context=ctx, signal_handler_options=SignalHandlerOptions.NO,
               domain_id=int(isolated_env['ROS_DOMAIN_ID']))
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)
