"""Player and ``cob-icm replay``: recorded timing, remaps, TwistStamped onto the controller."""

from __future__ import annotations

from pathlib import Path
import subprocess
import sys
import time

import pytest

from bagcli_testlib import REPO_ROOT, SEC, spin_until, time_msg, twist
from cob_icm_controller.bag import BagError, BagWriter
from cob_icm_controller.bag.player import Player, is_controller_input, parse_remap

#: log times (s after the bag start) and (v_x, v_y, omega) of the teleop commands
TELEOP = [(0.0, (0.1, 0.0, 0.5)), (0.2, (0.2, -0.1, 0.0)), (0.6, (0.0, 0.3, -0.7)),
          (0.7, (-0.4, 0.0, 0.1))]
START = 1_000 * SEC


def _teleop_bag(path: Path) -> Path:
    """Write a bag: TwistStamped /teleop/cmd, a String topic and a /clock topic."""
    from geometry_msgs.msg import TwistStamped
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import String
    with BagWriter(path) as bag:
        bag.add_topic('/teleop/cmd', 'geometry_msgs/msg/TwistStamped')
        bag.add_topic('/status', 'std_msgs/msg/String')
        bag.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
        for k in range(8):
            t = START + k * SEC // 10
            bag.write('/clock', Clock(clock=time_msg(t)), t)
        for i, (t, values) in enumerate(TELEOP):
            msg = TwistStamped()
            msg.header.stamp = time_msg(START + int(t * SEC))
            msg.header.frame_id = 'base_link'
            msg.twist = twist(*values)
            bag.write('/teleop/cmd', msg, START + int(t * SEC))
            bag.write('/status', String(data=f'status {i}'), START + int(t * SEC) + 1)
    return path


def _play(executor, player: Player, done, timeout: float = 10.0) -> None:
    """Step the player and spin until done() or the deadline."""
    deadline = time.monotonic() + timeout
    while not done():
        assert time.monotonic() < deadline, 'replay did not finish in time'
        wait = player.step()
        executor.spin_once(timeout_sec=0.05 if wait is None else min(wait, 0.05))


def test_twist_stamped_remapped_onto_joy_is_published_as_twist(context, executor, node, tmp_path):
    """--remap /teleop/cmd:=cmd_vel/joy: Twist values as recorded, gaps scaled by the rate."""
    from geometry_msgs.msg import Twist
    from std_msgs.msg import String
    bag = _teleop_bag(tmp_path / 'bag')
    received: list[tuple[float, Twist]] = []
    status: list[str] = []
    node.create_subscription(Twist, 'cmd_vel/joy',
                             lambda m: received.append((time.monotonic(), m)), 10)
    node.create_subscription(String, '/status', lambda m: status.append(m.data), 10)
    player = Player(context, bag, rate=2.0, remaps={'/teleop/cmd': 'cmd_vel/joy'})
    executor.add_node(player.node)
    assert player.routes == {'/teleop/cmd': ('cmd_vel/joy', 'geometry_msgs/msg/Twist'),
                             '/status': ('/status', 'std_msgs/msg/String')}   # no /clock
    publishers = list(player.publishers.values())
    assert spin_until(executor, lambda: all(p.get_subscription_count() >= 1 for p in publishers))
    started = time.monotonic()
    _play(executor, player, lambda: player.done and len(received) == 4 and len(status) == 4)
    assert [(m.linear.x, m.linear.y, m.angular.z) for _, m in received] == [v for _, v in TELEOP]
    assert status == [f'status {i}' for i in range(4)]
    # relative timing: the player never publishes early, and keeps the recorded proportions
    recorded = [t for t, _ in TELEOP]
    arrival = [t - received[0][0] for t, _ in received]
    assert received[-1][0] - started >= (recorded[-1] / 2.0) * 0.98
    gaps = [b - a for a, b in zip(arrival, arrival[1:])]
    expected = [(b - a) / 2.0 for a, b in zip(recorded, recorded[1:])]
    assert gaps[1] / gaps[0] == pytest.approx(expected[1] / expected[0], rel=0.25)
    assert gaps[1] / gaps[2] == pytest.approx(expected[1] / expected[2], rel=0.35)
    assert player.counts == {'/teleop/cmd': 4, '/status': 4}
    player.close()


def test_loop_replays_in_order_and_topics_select(context, executor, node, tmp_path):
    """--loop starts over after the last message; --topics plays only what is named."""
    from geometry_msgs.msg import TwistStamped
    bag = _teleop_bag(tmp_path / 'bag')
    received: list[float] = []
    node.create_subscription(TwistStamped, '/teleop/cmd',
                             lambda m: received.append(m.twist.linear.x), 10)
    player = Player(context, bag, rate=20.0, loop=True, topics=['teleop/cmd'])
    executor.add_node(player.node)
    assert player.routes == {'/teleop/cmd': ('/teleop/cmd', 'geometry_msgs/msg/TwistStamped')}
    publisher = player.publishers['/teleop/cmd']
    assert spin_until(executor, lambda: publisher.get_subscription_count() == 1)
    _play(executor, player, lambda: len(received) >= 12)
    assert player.passes >= 2 and not player.done
    assert received[:12] == [v[0] for _, v in TELEOP] * 3
    player.close()


def test_player_refuses_what_it_cannot_play(context, tmp_path):
    """Unknown topics and remap sources, bad rates, clashing types: BagError, one line."""
    bag = _teleop_bag(tmp_path / 'bag')
    with pytest.raises(BagError, match="remap source '/nope' is not in the bag"):
        Player(context, bag, remaps={'/nope': 'cmd_vel'})
    with pytest.raises(BagError, match="topic '/missing' is not in the bag"):
        Player(context, bag, topics=['missing'])
    with pytest.raises(BagError, match='rate must be a positive number'):
        Player(context, bag, rate=0.0)
    with pytest.raises(BagError, match='cannot both be published'):
        Player(context, bag, remaps={'/status': 'cmd_vel', '/teleop/cmd': 'cmd_vel'})
    with pytest.raises(BagError, match='cannot publish on'):
        Player(context, bag, remaps={'/status': 'not a topic!'})


def test_unknown_type_is_one_line(context, tmp_path):
    """A recorded type this machine lacks: one line naming it; info still lists it."""
    from mcap.writer import Writer
    path = tmp_path / 'unknown.mcap'
    with open(path, 'wb') as stream:
        writer = Writer(stream)
        writer.start(profile='ros2', library='test')
        schema = writer.register_schema('no_such_pkg/msg/Thing', 'ros2msg', b'float64 x\n')
        channel = writer.register_channel('/thing', 'cdr', schema)
        writer.add_message(channel, log_time=1, data=b'\x00\x01\x00\x00' + bytes(8),
                           publish_time=1)
        writer.finish()
    with pytest.raises(BagError, match="unknown message type 'no_such_pkg/msg/Thing'"):
        Player(context, path)
    from cob_icm_controller.cli import main
    assert main(['info', str(path)]) == 0
    assert main(['replay', str(path), '--delay', '0']) == 1


def test_remap_rules_and_controller_inputs():
    """SRC:=DST parsing; which destinations count as the controller's Twist inputs."""
    assert parse_remap('/teleop/cmd:=cmd_vel/joy') == ('/teleop/cmd', 'cmd_vel/joy')
    for bad in ('cmd_vel', ':=x', 'x:=', 'a:=b:=c'):
        with pytest.raises(BagError, match='SRC:=DST'):
            parse_remap(bad)
    for name in ('cmd_vel', '/cmd_vel', 'cmd_vel/joy', '/robot/cmd_vel/nav', 'cmd_vel/arm'):
        assert is_controller_input(name)
    for name in ('/cmd_vel_active', 'teleop/cmd', '/my_cmd_vel', 'cmd_vel/joy/x'):
        assert not is_controller_input(name)
    assert is_controller_input('/base/input', extra=['base/input'])


@pytest.mark.multiprocess
def test_replay_command_in_its_own_process(loopback_context, isolated_env, tmp_path):
    """``replay BAG --remap SRC:=DST`` (a ROS-looking argument not taken by rclpy) end to end."""
    from geometry_msgs.msg import Twist
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    bag = _teleop_bag(tmp_path / 'bag')
    node = Node('bagcli_listener', context=loopback_context)
    executor = SingleThreadedExecutor(context=loopback_context)
    executor.add_node(node)
    received: list[Twist] = []
    topic = f'/bagcli_{id(tmp_path)}/joy'
    node.create_subscription(Twist, topic, received.append, 10)
    child = subprocess.Popen(
        [sys.executable, '-m', 'cob_icm_controller.cli', 'replay', str(bag),
         '--rate', '4', '--delay', '0', '--wait-for-subscribers', '20',
         '--topics', '/teleop/cmd', '--twist', topic,
         '--remap', f'/teleop/cmd:={topic}'],
        env=isolated_env, cwd=str(REPO_ROOT), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True)
    try:
        assert spin_until(executor, lambda: len(received) == 4 or child.poll() is not None,
                          timeout=20.0)
        out, err = child.communicate(timeout=15)
    finally:
        if child.poll() is None:
            child.kill()
            child.communicate()
        executor.shutdown(timeout_sec=0.1)
        node.destroy_node()
    assert child.returncode == 0, err
    assert 'published 4 messages on 1 topics' in out
    assert [(m.linear.x, m.linear.y, m.angular.z) for m in received] == [v for _, v in TELEOP]
