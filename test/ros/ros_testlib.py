"""Helpers of the ROS tests: config values, bounded spin loops, a tap node, a lockstep rig."""

from __future__ import annotations

import contextlib
import os
from pathlib import Path
import tempfile
import time

os.environ.setdefault('ROS_LOG_DIR', tempfile.mkdtemp(prefix='cob_icm_test_roslog_'))
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'OFF')

import rclpy  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.signals import SignalHandlerOptions  # noqa: E402

from cob_icm_controller.core.config import load_params  # noqa: E402
from cob_icm_controller.ros import convert  # noqa: E402
from cob_icm_controller.ros.controller_node import IcmControllerNode  # noqa: E402
from cob_icm_controller.ros.fake_base_node import FakeBaseNode  # noqa: E402
from cob_icm_controller.ros.lockstep import LockstepDriver, controller_settled, spin_until_idle  # noqa: E402
from cob_icm_controller.ros.runtime import QOS  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
CONFIG = REPO / 'config' / 'cob3.yaml'


def cob3(node: str) -> dict:
    """Return the parameters of ``node`` in config/cob3.yaml (``/**`` merged)."""
    return load_params(CONFIG, node)


def wait_for(executor, condition, timeout: float = 5.0, what: str = 'condition') -> None:
    """Spin until ``condition()`` holds; fail the test after ``timeout`` s (monotonic)."""
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, f'{what} not reached within {timeout} s'
        executor.spin_once(timeout_sec=0.01)


class Tap(Node):
    """A test node: publishes on any topic, keeps every message of the topics it watches."""

    def __init__(self, context, watch: dict, *, use_sim_time: bool = True) -> None:
        """Subscribe to ``watch`` ({topic: message class}); messages go to self.got[topic]."""
        super().__init__('test_tap', context=context, start_parameter_services=False,
                         parameter_overrides=[Parameter(
                             'use_sim_time', value=use_sim_time)])
        self.got = {topic: [] for topic in watch}
        self.log_ns = {topic: [] for topic in watch}
        self._pubs = {}
        self._subs = {topic: self.create_subscription(msg_type, topic, self._keeper(topic), QOS)
                      for topic, msg_type in watch.items()}

    def _keeper(self, topic):
        def keep(msg):
            self.got[topic].append(msg)
            self.log_ns[topic].append(self.get_clock().now().nanoseconds)
        return keep

    def watch(self, topic: str, msg_type) -> None:
        """Start taking ``topic`` into self.got[topic] (from now on)."""
        self.got.setdefault(topic, [])
        self.log_ns.setdefault(topic, [])
        self._subs[topic] = self.create_subscription(msg_type, topic, self._keeper(topic), QOS)

    def unwatch(self, topic: str) -> None:
        """Stop taking ``topic`` (what was kept stays in self.got)."""
        self.destroy_subscription(self._subs.pop(topic))

    def publish(self, topic: str, msg) -> None:
        """Publish ``msg`` on ``topic`` (a publisher is created on first use)."""
        pub = self._pubs.get(topic)
        if pub is None:
            pub = self._pubs[topic] = self.create_publisher(type(msg), topic, QOS)
        pub.publish(msg)

    def twist(self, topic: str, vx: float = 0.0, vy: float = 0.0, wz: float = 0.0) -> None:
        """Publish a Twist (v_x, v_y, omega) on ``topic``."""
        self.publish(topic, convert.twist_msg((vx, vy, wz)))


class Rig:
    """icm_controller + fake_base (+ a Tap) in lockstep on simulated time, in one context.

    The tap publishes before each step (so the controller sees its commands at once) and is
    drained after each step (so it holds every message of the step).
    """

    def __init__(self, context, watch: dict, *, controller: dict | None = None,
                 fake: dict | None = None, with_controller: bool = True,
                 extra_nodes=(), controller_options: dict | None = None,
                 fake_options: dict | None = None) -> None:
        """Build the nodes with config/cob3.yaml values plus the given overrides.

        ``*_options`` go to the Node constructor (``cli_args`` for remapping, say).
        """
        self.fake = FakeBaseNode(context=context, external_stepping=True, overrides={
            **cob3('fake_base'), 'publish_clock': True, 'real_time_factor': 0.0,
            **(fake or {})}, **(fake_options or {}))
        self.ctrl = None
        if with_controller:
            self.ctrl = IcmControllerNode(context=context, overrides={
                **cob3('icm_controller'), 'use_sim_time': True, **(controller or {})},
                **(controller_options or {}))
        self.tap = Tap(context, watch)
        self.executor = SingleThreadedExecutor(context=context)
        for node in (self.ctrl, self.fake, *extra_nodes):
            if node is not None:
                self.executor.add_node(node)
        self.tap_executor = SingleThreadedExecutor(context=context)
        self.tap_executor.add_node(self.tap)
        if self.ctrl is not None:
            self.driver = LockstepDriver(
                self.fake, [(self.executor, controller_settled(self.ctrl, self.fake))],
                drain=[self.tap_executor])
        else:                            # no timer to wait for: take whatever came
            self.driver = LockstepDriver(self.fake, [],
                                         drain=[self.executor, self.tap_executor])
        self.step()                      # the initial state at simulated time 0

    def step(self) -> int:
        """Advance one fake_base step; return the simulated time (ns)."""
        return self.driver.step()

    def run_for(self, seconds: float, each_step=None) -> int:
        """Step for ``seconds`` simulated; ``each_step(t_ns)`` runs before every step."""
        end = self.driver.time_ns + int(round(seconds * 1e9))
        t = self.driver.time_ns
        while True:
            if each_step is not None:
                each_step(t)
            t = self.step()
            if t >= end:
                return t

    def flush(self) -> None:
        """Let the tap take everything published so far."""
        spin_until_idle(self.tap_executor, 5.0)

    def close(self) -> None:
        """Shut the executors down (the context fixture destroys the nodes)."""
        self.executor.shutdown(timeout_sec=0.1)
        self.tap_executor.shutdown(timeout_sec=0.1)


def output(proc) -> str:
    """Return what a process started by the ``processes`` fixture has written so far."""
    proc.log.seek(0)
    return proc.log.read()


@contextlib.contextmanager
def domain_tap(domain: int, topics: dict):
    """Yield (context, executor, tap) on ROS_DOMAIN_ID ``domain`` (wall clock); shut down after.

    The tap subscribes to ``topics`` ({name: type}), for the tests that watch processes.
    """
    ctx = Context()
    rclpy.init(args=[], context=ctx, domain_id=domain,
               signal_handler_options=SignalHandlerOptions.NO)
    executor = SingleThreadedExecutor(context=ctx)
    tap = Tap(ctx, topics, use_sim_time=False)
    executor.add_node(tap)
    try:
        yield ctx, executor, tap
    finally:
        executor.shutdown(timeout_sec=0.1)
        tap.destroy_node()
        rclpy.try_shutdown(context=ctx)

