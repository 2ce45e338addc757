"""scenario_player: publishes a named scenario (docs/interface.md) as geometry_msgs/Twist.

The scenario (``core.scenarios``) is a piecewise-constant sequence of ICM targets
(rho, phi, theta); each is turned into a Twist with eq 6-8 (``core.icm.icm_to_twist``, the
``d_max`` of the base).  The player publishes the target in force on ``topic`` at
``rate_hz`` on the node clock (simulated time with use_sim_time).  Scenario time 0 is its
first publication.  At the end it publishes one zero Twist and stops (or starts over with
``loop``); the executable then exits.
"""

from __future__ import annotations

from geometry_msgs.msg import Twist
from rclpy.duration import Duration
from rclpy.node import Node

from ..core.base import ConfigError
from ..core.icm import icm_to_twist
from ..core.scenarios import SCENARIOS, Scenario, make_scenario
from . import convert
from .params import SCENARIO_PLAYER, ParameterError, build_or_raise, declare
from .runtime import QOS, parameter_list, run_main

NODE_NAME = 'scenario_player'


def build_scenario(values: dict) -> Scenario:
    """Return the scenario the parameters name (raises ConfigError for unusable values)."""
    name = str(values['scenario'])
    if name not in SCENARIOS:
        raise ConfigError(f'parameter scenario = {name!r}: choose from '
                          f'{", ".join(sorted(SCENARIOS))}')
    duration = float(values['duration']) or None
    seed = int(values['seed'])
    return make_scenario(name, duration, None if seed < 0 else seed)


class ScenarioPlayerNode(Node):
    """Publishes a scenario's targets as Twist at a fixed rate."""

    def __init__(self, node_name: str = NODE_NAME, *, context=None, namespace: str | None = None,
                 overrides: dict | None = None, **node_options) -> None:
        """Declare the parameters, build the scenario, create the publisher and the timer."""
        super().__init__(node_name, context=context, namespace=namespace,
                         parameter_overrides=parameter_list(overrides, context),
                         **node_options)
        values = declare(self, SCENARIO_PLAYER)
        self.scenario = build_or_raise(build_scenario, values)
        self.d_max = float(values['d_max'])
        if not self.d_max > 0.0:
            raise ParameterError(f'parameter d_max = {self.d_max!r} is out of range '
                                 '(0.0, 100.0] m')
        self.loop = bool(values['loop'])
        self.topic = str(values['topic'])
        self.start_ns: int | None = None
        self.published = 0
        self.finished = False
        self.publisher = self.create_publisher(Twist, self.topic, QOS)
        self.timer = self.create_timer(1.0 / float(values['rate_hz']), self._on_timer)
        self.get_logger().info(f'playing {self.scenario.name} ({self.scenario.duration:g} s) '
                               f'on {self.publisher.topic_name}')

    def scenario_time(self, now_ns: int) -> float:
        """Return the scenario time (s) at node-clock time ``now_ns``."""
        return 0.0 if self.start_ns is None else (now_ns - self.start_ns) * 1e-9

    def _on_timer(self) -> None:
        if self.finished:
            return
        now_ns = self.get_clock().now().nanoseconds
        if self.start_ns is None:
            self.start_ns = now_ns
        t = self.scenario_time(now_ns)
        if t >= self.scenario.duration - 1e-9:
            if self.loop:
                self.start_ns, t = now_ns, 0.0
            else:
                self.publisher.publish(Twist())
                self.published += 1
                self.finished = True
                self.get_logger().info(f'{self.scenario.name} finished')
                return
        rho, phi, theta = self.scenario.target(t)
        self.publisher.publish(convert.twist_msg(icm_to_twist(rho, phi, theta, self.d_max)))
        self.published += 1

    def cycle_due(self) -> bool:
        """Return whether the publishing timer is ready and has not run yet."""
        remaining = self.timer.time_until_next_call()
        return remaining is not None and remaining <= 0

    def settled(self, t_ns: int) -> bool:
        """Return whether nothing is due up to ``t_ns`` (lockstep drivers).

        The player only listens to /clock, so a step before its next publication needs no
        spinning at all: its clock catches up when the publication is due.
        """
        remaining = self.timer.time_until_next_call()
        return remaining is None or self.get_clock().now().nanoseconds + remaining > t_ns

    def close(self) -> None:
        """Publish a zero Twist: whatever listens must not keep the last target."""
        self.publisher.publish(Twist())
        self.publisher.wait_for_all_acked(Duration(seconds=0.5))


def main(args=None) -> int:
    """Run scenario_player (``scenario_player --ros-args -p scenario:=fig8``)."""
    nodes: list[ScenarioPlayerNode] = []

    def make(context):
        nodes.append(ScenarioPlayerNode(context=context))
        return nodes

    return run_main(NODE_NAME, args, make, done=lambda: bool(nodes) and nodes[0].finished)


if __name__ == '__main__':
    raise SystemExit(main())
