"""teleop_keyboard, teleop_joy and scenario_player: their topics and their edge cases."""

from __future__ import annotations

import os
from pathlib import Path
import subprocess
import sys

from geometry_msgs.msg import Twist
import numpy as np
import pytest
from sensor_msgs.msg import Joy

from cob_icm_controller.core.icm import twist_to_icm
from cob_icm_controller.core.scenarios import make_scenario
from cob_icm_controller.ros.scenario_player import ScenarioPlayerNode
from cob_icm_controller.ros.teleop_joy import JoyTeleopNode
from cob_icm_controller.ros.teleop_keyboard import KeyboardState, KeyboardTeleopNode
from ros_testlib import Tap, cob3, wait_for

BIN = Path(sys.executable).parent


def values(msg: Twist) -> tuple:
    return (msg.linear.x, msg.linear.y, msg.angular.z)


# ------------------------------------------------------------------ keyboard
def test_keyboard_layout_moves_strafes_turns_steps_and_stops():
    keys = KeyboardState(speed=0.3, turn=0.8, step=1.1, max_speed=0.35, max_turn=2.0)
    expect = {'i': (0.3, 0, 0), ',': (-0.3, 0, 0), 'j': (0, 0, 0.8), 'l': (0, 0, -0.8),
              'u': (0.3, 0, 0.8), 'o': (0.3, 0, -0.8), 'm': (-0.3, 0, -0.8),
              '.': (-0.3, 0, 0.8), 'J': (0, 0.3, 0), 'L': (0, -0.3, 0), 'U': (0.3, 0.3, 0),
              'O': (0.3, -0.3, 0), 'M': (-0.3, 0.3, 0), '>': (-0.3, -0.3, 0)}
    for key, twist in expect.items():
        keys.press(key)
        assert keys.twist() == pytest.approx(twist), key
    keys.press('k')
    assert keys.twist() == (0, 0, 0)
    keys.press('i')
    keys.press('#')                                   # any other key stops too
    assert keys.twist() == (0, 0, 0)
    assert 'speed 0.33' in keys.press('q')            # +10 %
    keys.press('q')
    assert keys.speed == pytest.approx(0.35)          # capped at max_speed
    assert keys.turn == pytest.approx(0.8 * 1.1 ** 2)
    keys.press('x')
    keys.press('c')
    assert (keys.speed, keys.turn) == pytest.approx((0.35 / 1.1, 0.8 * 1.1))


def test_keyboard_node_publishes_keys_at_once_and_a_zero_twist_on_close(context, executor):
    node = KeyboardTeleopNode(context=context)
    tap = Tap(context, {'cmd_vel/joy': Twist}, use_sim_time=False)
    executor.add_node(node)
    executor.add_node(tap)
    wait_for(executor, lambda: node.publisher.get_subscription_count() > 0)
    node.handle_key('J')
    wait_for(executor, lambda: any(values(m) == (0.0, 0.3, 0.0)
                                   for m in tap.got['cmd_vel/joy']), what='strafe Twist')
    n = len(tap.got['cmd_vel/joy'])
    wait_for(executor, lambda: len(tap.got['cmd_vel/joy']) >= n + 2, what='repeats')
    assert values(tap.got['cmd_vel/joy'][-1]) == (0.0, 0.3, 0.0)     # kept until a stop key
    node.close()
    wait_for(executor, lambda: values(tap.got['cmd_vel/joy'][-1]) == (0.0, 0.0, 0.0),
             what='zero Twist')


def test_keyboard_without_a_terminal_prints_one_error_line():
    proc = subprocess.run([str(BIN / 'teleop_keyboard')], stdin=subprocess.DEVNULL,
                          capture_output=True, text=True, timeout=30,
                          env=dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='OFF'))
    assert proc.returncode == 1
    assert 'Traceback' not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and 'stdin is not a terminal' in lines[0]


# ----------------------------------------------------------------------- joy
def joy(axes, buttons) -> Joy:
    return Joy(axes=[float(a) for a in axes], buttons=list(buttons))


def test_joy_maps_axes_with_the_dead_man_and_refuses_short_messages(context, executor):
    node = JoyTeleopNode(context=context, overrides={'deadzone': 0.1})
    tap = Tap(context, {'cmd_vel/joy': Twist}, use_sim_time=False)
    executor.add_node(node)
    executor.add_node(tap)
    wait_for(executor, lambda: node.publisher.get_subscription_count() > 0)
    got = tap.got['cmd_vel/joy']

    def send(msg, count):
        tap.publish('joy', msg)
        wait_for(executor, lambda: len(got) >= count, what=f'{count} Twists')

    def settle():
        for _ in range(5):
            executor.spin_once(timeout_sec=0.0)

    axes = [0.5, -1.0, 0.0, 0.05, 0.0, 0.0]            # y, x, -, yaw (inside the dead zone)
    tap.publish('joy', joy(axes, [0] * 8))             # dead-man not held: nothing
    settle()
    assert got == []
    send(joy(axes, [0, 0, 0, 0, 1, 0, 0, 0]), 1)       # enable_button 4 held
    assert values(got[-1]) == pytest.approx((-0.5, 0.25, 0.0))
    send(joy([0.0, 1.0, 0.0, -0.5], [0, 0, 0, 0, 0, 1, 0, 0]), 2)   # turbo button 5
    assert values(got[-1]) == pytest.approx((0.9, 0.0, -1.0))
    send(joy(axes, [0] * 8), 3)                        # released: one zero Twist ...
    assert values(got[-1]) == (0.0, 0.0, 0.0)
    tap.publish('joy', joy(axes, [0] * 8))             # ... and then nothing
    tap.publish('joy', joy([0.1, 0.2], [0, 0, 0, 0, 1, 0]))          # too few axes: refused
    wait_for(executor, lambda: node.refused == 1, what='refusal')
    settle()
    assert len(got) == 3


# ------------------------------------------------------------------ scenario
@pytest.mark.lockstep
def test_scenario_player_publishes_the_scenario_on_simulated_time(rig, context):
    player = ScenarioPlayerNode(context=context, overrides={
        **cob3('scenario_player'), 'use_sim_time': True, 'topic': 'cmd_vel/nav',
        'duration': 3.0})
    r = rig({'cmd_vel/nav': Twist}, with_controller=False, extra_nodes=[player])
    r.run_for(3.5)
    r.flush()
    scenario = make_scenario('fig8', 3.0)
    got = r.tap.got['cmd_vel/nav']
    log = (np.array(r.tap.log_ns['cmd_vel/nav']) - player.start_ns) * 1e-9
    assert player.finished and len(got) == 3.0 * 20 + 1         # 20 Hz, then one zero
    np.testing.assert_allclose(np.diff(log), 0.05, atol=1e-9)
    for msg, t in zip(got[:-1], log[:-1]):
        icm = twist_to_icm(values(msg), 1.0)
        rho, phi, theta = scenario.target(t)
        assert float(icm.rho) == pytest.approx(rho, abs=1e-12), t
        if rho > 0:
            assert (float(icm.phi), float(icm.theta)) == pytest.approx((phi, theta)), t
    assert values(got[-1]) == (0.0, 0.0, 0.0)


def test_scenario_player_refuses_an_unknown_scenario_with_the_choices(context):
    from cob_icm_controller.ros.params import ParameterError
    with pytest.raises(ParameterError, match=r"scenario = 'nope': choose from .*fig8"):
        ScenarioPlayerNode(context=context, overrides={'scenario': 'nope'})


def test_joy_applies_a_runtime_change_and_refuses_an_out_of_range_one(context, executor):
    from rclpy.parameter import Parameter
    node = JoyTeleopNode(context=context)
    tap = Tap(context, {'cmd_vel/joy': Twist}, use_sim_time=False)
    executor.add_node(node)
    executor.add_node(tap)
    wait_for(executor, lambda: node.publisher.get_subscription_count() > 0)
    result = node.set_parameters([Parameter('scale_linear.x', value=0.2)])
    assert result[0].successful
    bad = node.set_parameters([Parameter('deadzone', value=5.0)])     # range [0, 1]
    assert not bad[0].successful
    assert node.deadzone == 0.05
    tap.publish('joy', joy([0.0, 1.0, 0.0, 0.0], [0, 0, 0, 0, 1, 0, 0, 0]))
    wait_for(executor, lambda: len(tap.got['cmd_vel/joy']) >= 1, what='a Twist')
    assert values(tap.got['cmd_vel/joy'][-1]) == pytest.approx((0.2, 0.0, 0.0))


def test_stopped_keyboard_goes_quiet_so_other_sources_can_drive(context, executor):
    """One zero Twist on stop, then nothing: cmd_vel/joy outranks navigation and the arm."""
    import time
    node = KeyboardTeleopNode(context=context, overrides={'repeat_rate': 50.0})
    tap = Tap(context, {'cmd_vel/joy': Twist}, use_sim_time=False)
    executor.add_node(node)
    executor.add_node(tap)
    wait_for(executor, lambda: node.publisher.get_subscription_count() > 0)
    got = tap.got['cmd_vel/joy']
    deadline = time.monotonic() + 0.3                  # idle from the start: nothing
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.01)
    assert got == []
    node.handle_key('i')
    wait_for(executor, lambda: len(got) >= 3, what='repeats while moving')
    node.handle_key('k')
    wait_for(executor, lambda: values(got[-1]) == (0.0, 0.0, 0.0), what='the zero Twist')
    n = len(got)
    deadline = time.monotonic() + 0.3                  # 15 repeat periods
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.01)
    assert len(got) <= n + 1                           # at most the stop's own repeat
    assert all(values(m) == (0.0, 0.0, 0.0) for m in got[n - 1:])
