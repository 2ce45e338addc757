"""teleop_keyboard: drive the base from a terminal; publishes geometry_msgs/Twist.

The usual layout (as teleop_twist_keyboard)::

    Moving around:          Strafing (hold Shift):
       u    i    o             U    I    O
       j    k    l             J    K    L
       m    ,    .             M    <    >

    i/,  forward/back     j/l  turn left/right    u o m .  arcs
    J/L  strafe left/right (with Shift the letters move sideways instead of turning)
    q/z  all speeds +/-10 %   w/x  linear only   e/c  turn only
    k or space: stop          any other key: stop          Ctrl-C: quit (a zero Twist is sent)

Publishes on ``cmd_vel/joy`` (the controller's highest-priority source; remap as needed) at
``repeat_rate``, because the controller drops a source after its command_timeout.  The last
motion is kept until a stop key (or, with ``key_timeout`` > 0, until no key came for that
long).  Needs a terminal on stdin: without one it prints one error line and exits 1.
"""

from __future__ import annotations

import os
import select
import sys
import textwrap
import time

from geometry_msgs.msg import Twist
from rclpy.duration import Duration
from rclpy.node import Node

from . import convert
from .params import TELEOP_KEYBOARD, declare
from .runtime import QOS, check_arguments, parameter_list, run_main

NODE_NAME = 'teleop_keyboard'
TOPIC = 'cmd_vel/joy'

#: key -> (forward, sideways, turn) direction, each -1, 0 or 1
MOVE_BINDINGS = {
    'i': (1, 0, 0), 'o': (1, 0, -1), 'j': (0, 0, 1), 'l': (0, 0, -1),
    'u': (1, 0, 1), ',': (-1, 0, 0), '.': (-1, 0, 1), 'm': (-1, 0, -1),
    'I': (1, 0, 0), 'O': (1, -1, 0), 'J': (0, 1, 0), 'L': (0, -1, 0),
    'U': (1, 1, 0), '<': (-1, 0, 0), '>': (-1, -1, 0), 'M': (-1, 1, 0),
}
#: key -> (linear factor, turn factor) in units of one speed step (+1 up, -1 down)
SPEED_BINDINGS = {'q': (1, 1), 'z': (-1, -1), 'w': (1, 0), 'x': (-1, 0),
                  'e': (0, 1), 'c': (0, -1)}
STOP_KEYS = ('k', 'K', ' ')
HELP = textwrap.dedent(__doc__.split('::', 1)[1].split('Publishes on', 1)[0]).strip('\n')


class KeyboardState:
    """The key logic: current direction and speeds; no ROS in here."""

    def __init__(self, speed: float, turn: float, step: float, max_speed: float,
                 max_turn: float) -> None:
        """Start standing still with ``speed`` (m/s) and ``turn`` (rad/s)."""
        self.speed = speed
        self.turn = turn
        self.step = step
        self.max_speed = max_speed
        self.max_turn = max_turn
        self.direction = (0, 0, 0)

    def press(self, key: str) -> str | None:
        """Apply one key; return a line to show when the speeds changed."""
        if key in MOVE_BINDINGS:
            self.direction = MOVE_BINDINGS[key]
            return None
        if key in SPEED_BINDINGS:
            lin, ang = SPEED_BINDINGS[key]
            self.speed = min(self.speed * self.step ** lin, self.max_speed)
            self.turn = min(self.turn * self.step ** ang, self.max_turn)
            return f'speed {self.speed:.3g} m/s, turn {self.turn:.3g} rad/s'
        self.direction = (0, 0, 0)                     # k, space and any other key stop
        return None

    def stop(self) -> None:
        """Stand still (speeds unchanged)."""
        self.direction = (0, 0, 0)

    def twist(self) -> tuple[float, float, float]:
        """Return (v_x, v_y, omega) of the current direction and speeds."""
        fwd, side, rot = self.direction
        return fwd * self.speed, side * self.speed, rot * self.turn


class KeyboardTeleopNode(Node):
    """Publishes the keyboard's Twist at a fixed rate; a zero Twist when closed."""

    def __init__(self, node_name: str = NODE_NAME, *, context=None, namespace: str | None = None,
                 overrides: dict | None = None, echo=None, **node_options) -> None:
        """Declare the parameters, create the publisher and the repeat timer."""
        super().__init__(node_name, context=context, namespace=namespace,
                         parameter_overrides=parameter_list(overrides, context),
                         **node_options)
        v = declare(self, TELEOP_KEYBOARD)
        self.keys = KeyboardState(v['speed'], v['turn'], v['speed_step'], v['max_speed'],
                                  v['max_turn'])
        self.key_timeout = float(v['key_timeout'])
        self._echo = echo or (lambda line: None)
        self._last_key = time.monotonic()
        self._was_moving = False
        self.publisher = self.create_publisher(Twist, TOPIC, QOS)
        self.timer = self.create_timer(1.0 / float(v['repeat_rate']), self.publish)

    def handle_key(self, key: str) -> None:
        """Apply a key press and publish the new command at once (a stop key included)."""
        self._last_key = time.monotonic()
        line = self.keys.press(key)
        if line:
            self._echo(line)
        self._was_moving = True          # a key always gets its Twist out, a stop too
        self.publish()

    def publish(self) -> None:
        """Publish the current command while it moves the base; one zero Twist on stop.

        After ``key_timeout`` without a key the command stops.  A stopped keyboard goes
        quiet after its one zero Twist: it publishes on the controller's highest-priority
        source, and repeating zeros there would shut out navigation and arm control.
        """
        if self.key_timeout > 0.0 and time.monotonic() - self._last_key > self.key_timeout:
            self.keys.stop()
        twist = self.keys.twist()
        moving = any(v != 0.0 for v in twist)
        if moving or self._was_moving:
            self.publisher.publish(convert.twist_msg(twist))
        self._was_moving = moving

    def close(self) -> None:
        """Publish a zero Twist: the base must stop when its driver goes away."""
        self.keys.stop()
        self.publisher.publish(Twist())
        self.publisher.wait_for_all_acked(Duration(seconds=0.5))


def main(args=None) -> int:
    """Run teleop_keyboard in the terminal on stdin."""
    answered = check_arguments(NODE_NAME, list(sys.argv if args is None else args))
    if answered is not None:
        return answered
    if not sys.stdin.isatty():
        print(f'{NODE_NAME}: error: stdin is not a terminal; run it in a terminal of its own '
              '(for scripted driving publish geometry_msgs/Twist on cmd_vel/joy instead)',
              file=sys.stderr)
        return 1
    import termios
    import tty
    fd = sys.stdin.fileno()
    saved = termios.tcgetattr(fd)
    nodes: list[KeyboardTeleopNode] = []

    def echo(line: str) -> None:
        try:
            print(line, flush=True)
        except OSError:                      # the terminal hung up: nowhere to show it
            pass

    def make(context):
        nodes.append(KeyboardTeleopNode(context=context, echo=echo))
        print(HELP, flush=True)
        return nodes

    def poll() -> None:
        while nodes and select.select([fd], [], [], 0.0)[0]:
            try:
                data = os.read(fd, 1)
            except OSError:                  # the terminal hung up (EIO): as end of input
                data = b''
            if not data:                     # end of input: stop and leave
                raise KeyboardInterrupt
            nodes[0].handle_key(data.decode('latin-1'))

    try:
        tty.setcbreak(fd)                    # keys one by one, no echo; Ctrl-C still SIGINT
        return run_main(NODE_NAME, args, make, poll=poll)
    finally:
        try:
            termios.tcsetattr(fd, termios.TCSADRAIN, saved)
        except termios.error:                # the terminal hung up: no mode to give back
            pass


if __name__ == '__main__':
    raise SystemExit(main())
