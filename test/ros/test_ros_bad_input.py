"""Bad input on every topic and parameter: the nodes stay up, the base stays within its
limits, every event is counted in diagnostics and logged at most once a second.
"""

from __future__ import annotations

import math
import os
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Twist, TwistStamped, Vector3Stamped
import numpy as np
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState, Joy
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from cob_icm_controller.core.base import BaseConfig, BaseModel
from cob_icm_controller.core.icm import twist_to_icm
from cob_icm_controller.ros import convert
from cob_icm_controller.ros.controller_node import IcmControllerNode
from cob_icm_controller.ros.fake_base_node import FakeBaseNode
from cob_icm_controller.ros.params import CONTROLLER, FAKE_BASE, ParameterError
from cob_icm_controller.ros.runtime import QOS
from cob_icm_controller.ros.teleop_joy import JoyTeleopNode
from ros_testlib import Tap, cob3, wait_for

BASE = BaseConfig()
JOINTS = list(BASE.steer_joints) + list(BASE.drive_joints)
WATCH = {'wheel_commands': JointTrajectory, 'icm_target': Vector3Stamped,
         'cmd_vel_active': TwistStamped, 'diagnostics': DiagnosticArray,
         'joint_states': JointState, 'fake_base/diagnostics': DiagnosticArray}
MS50 = 50_000_000
FIELDS = ('linear.x', 'linear.y', 'linear.z', 'angular.x', 'angular.y', 'angular.z')


def diag(msg: DiagnosticArray) -> tuple[int, str, dict]:
    status = msg.status[0]
    return status.level, status.message, {kv.key: kv.value for kv in status.values}


def twist(values) -> Twist:
    msg = Twist()
    for field, value in zip(FIELDS, values):
        part, axis = field.split('.')
        setattr(getattr(msg, part), axis, float(value))
    return msg


def commands(tap: Tap) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return (positions, velocities, accelerations) of every wheel_commands, one row each."""
    points = [m.points[0] for m in tap.got['wheel_commands']]
    return tuple(np.array([getattr(p, f) for p in points])
                 for f in ('positions', 'velocities', 'accelerations'))


#: the core's commanded drive rates may pass the limit by a little while the wheels steer at
#: the rho limit (the steer/drive coupling compensation on top of max_rho's steady-state
#: bound): 12.34 rad/s for 12.267 was seen for Twist (3, 4, 0); the base clips it
COMMAND_SLACK = 0.01


def assert_within_limits(tap: Tap) -> None:
    """Every command finite and (nearly) within the limits; every measured state within them."""
    _, rate, _ = commands(tap)
    assert np.all(np.isfinite(rate))
    assert np.max(np.abs(rate[:, :4])) <= BASE.max_steer_rate * (1 + COMMAND_SLACK)
    assert np.max(np.abs(rate[:, 4:])) <= BASE.max_drive_rate * (1 + COMMAND_SLACK)
    states = [convert.wheel_state(m, BASE.steer_joints, BASE.drive_joints)
              for m in tap.got['joint_states']]
    steer = np.array([s.steer_rate for s in states])
    drive = np.array([s.drive_rate for s in states])
    assert np.max(np.abs(steer)) <= BASE.max_steer_rate * (1 + 1e-9)
    assert np.max(np.abs(drive)) <= BASE.max_drive_rate * (1 + 1e-9)
    accel = np.diff(drive, axis=0) / 0.01
    assert np.max(np.abs(accel)) <= BASE.max_drive_accel * (1 + 1e-6)


# -------------------------------------------------------------------------- Twist
def test_non_finite_twists_are_refused_whole_and_the_last_good_command_times_out(rig, capfd):
    bad = [twist([value if i == k else 0.1 for i in range(6)])
           for k in range(6) for value in (math.nan, math.inf, -math.inf)]
    r = rig(WATCH)
    sent = {'bad': 0}

    def good(t_ns):
        if t_ns % MS50 == 0:
            r.tap.twist('cmd_vel/nav', 0.3, 0.0, 0.1)

    def worse(t_ns):                         # every 10 ms one of the 18 corrupt Twists
        r.tap.publish('cmd_vel/nav', bad[sent['bad'] % len(bad)])
        sent['bad'] += 1
    r.run_for(1.5, each_step=good)
    t_good = r.driver.time_ns - MS50                       # the last good Twist
    wall = time.monotonic()
    r.run_for(2.0, each_step=worse)
    wall = time.monotonic() - wall
    r.flush()
    stamp = [convert.stamp_ns(m.header.stamp) for m in r.tap.got['diagnostics']]
    info = [diag(m) for m in r.tap.got['diagnostics']]
    # tracking until command_timeout after the last good Twist, then ramping down to rest
    active = {v['active_source'] for t, (_, _, v) in zip(stamp, info)
              if t_good + MS50 <= t < t_good + 0.45e9}
    assert active == {'cmd_vel/nav'}
    after = {v['active_source'] for t, (_, _, v) in zip(stamp, info) if t > t_good + 0.55e9}
    assert after == {''}
    assert {level for level, _, _ in info[10:]} == {DiagnosticStatus.OK}
    assert sum(src.rejected for src in r.ctrl.sources) == sent['bad'] == 200
    assert int(info[-1][2]['rejected_twists']) >= 198
    _, rate, _ = commands(r.tap)
    assert np.max(np.abs(rate[-1])) < 1e-3                   # at rest in the end
    assert_within_limits(r.tap)
    logged = capfd.readouterr().err.count('cmd_vel/nav: refused Twist with a non-finite field')
    assert 1 <= logged <= 1 + math.ceil(wall)


@pytest.mark.parametrize('vx, vy, wz, d_max', [
    (1e308, 0.0, 0.0, 1.0),                   # squares overflow without the edge's scaling
    (-1e308, 1e308, 1e308, 1.0),
    (0.0, 0.0, -1e308, 100.0),                # omega * d_max alone overflows
    (3e307, -2e307, 5e-324, 1.0),             # a subnormal beside huge ones
    (0.2, 0.1, 1e6, 1.0),                     # absurd turn rate
    (3.0, 4.0, 0.0, 1.0),                     # merely too fast
])
def test_finite_but_too_large_twists_are_scaled_down_along_their_own_direction(
        rig, capfd, vx, vy, wz, d_max):
    r = rig(WATCH, controller={'d_max': d_max}, fake={'d_max': d_max})
    model = BaseModel(BaseConfig(d_max=d_max))

    def each(t_ns):
        if t_ns % MS50 == 0:
            r.tap.twist('cmd_vel', vx, vy, wz)
    wall = time.monotonic()
    r.run_for(1.5, each_step=each)
    wall = time.monotonic() - wall
    r.flush()
    # the direction (phi, theta) of the Twist, computed exactly: scale by a power of two
    k = 2.0 ** -math.frexp(max(abs(vx), abs(vy), abs(wz)))[1]
    want = twist_to_icm(np.array([vx * k, vy * k, wz * k]), d_max)
    target = convert.vector3_array(r.tap.got['icm_target'][-1])
    assert target[1:] == pytest.approx([float(want.phi), float(want.theta)], abs=1e-9)
    assert 0.0 < target[0] <= float(model.max_rho(target[1], target[2])) * (1 + 1e-12)
    active = r.tap.got['cmd_vel_active'][-1].twist
    got = np.array([active.linear.x, active.linear.y, active.angular.z])
    assert np.all(np.isfinite(got))
    _, _, values = diag(r.tap.got['diagnostics'][-1])
    assert values['active_source'] == 'cmd_vel'
    assert values['rejected_twists'] == '0'
    assert int(values['limited_twists']) == 30               # each Twist tracked, counted
    assert_within_limits(r.tap)
    logged = capfd.readouterr().err.count("cmd_vel: Twist beyond the base's limits")
    assert logged == 1                          # said once; the rest counted (limited_twists)


def test_a_steady_stream_of_twists_beyond_the_limits_is_logged_once_then_counted(rig, capfd):
    # more than two seconds of wall time: a message throttled to one a second would be
    # logged at least twice
    r = rig(WATCH)

    def each(t_ns):
        if t_ns % MS50 == 0:
            r.tap.twist('cmd_vel', 3.0, 4.0, 0.0)
    wall_end = time.monotonic() + 2.2
    runs = 0
    while time.monotonic() < wall_end or runs < 2:
        r.run_for(0.5, each_step=each)
        runs += 1
    r.flush()
    _, _, values = diag(r.tap.got['diagnostics'][-1])
    assert int(values['limited_twists']) >= 10 * runs - 1
    assert capfd.readouterr().err.count("cmd_vel: Twist beyond the base's limits") == 1


@pytest.mark.lockstep
def test_zero_and_subnormal_twists_stop_the_base_keeping_its_steering(rig):
    r = rig(WATCH)
    now = {'twist': (0.2, 0.2, 0.0)}

    def each(t_ns):
        if t_ns % MS50 == 0:
            r.tap.twist('cmd_vel', *now['twist'])
    r.run_for(1.5, each_step=each)
    r.flush()
    moving = len(r.tap.got['wheel_commands'])
    for value in ((5e-324, 0.0, 0.0), (0.0, -1e-310, 5e-324), (0.0, 0.0, 0.0)):
        now['twist'] = value
        r.run_for(1.0, each_step=each)
    r.flush()
    positions, rate, _ = commands(r.tap)
    # the wheels keep pointing along the last real command (phi = pi/4): no swing to phi 0
    np.testing.assert_allclose(positions[moving:, :4], math.pi / 4, atol=0.03)
    np.testing.assert_allclose(positions[-1, :4], math.pi / 4, atol=1e-3)
    assert np.max(np.abs(rate[-1])) < 1e-3
    level, _, values = diag(r.tap.got['diagnostics'][-1])
    assert level == DiagnosticStatus.OK and values['active_source'] == 'cmd_vel'
    assert values['rejected_twists'] == '0' and values['limited_twists'] == '0'
    assert_within_limits(r.tap)


# ----------------------------------------------------------------- JointState, commands
def test_joint_states_in_any_order_missing_a_joint_or_malformed(rig, capfd):
    r = rig({**WATCH}, controller={'feedback_timeout': 0.3},
            controller_options={'cli_args': ['--ros-args', '-r',
                                             'joint_states:=joint_states_relay']})
    mode = {'now': 'reversed'}

    def each(t_ns):
        if t_ns % MS50 == 0:
            r.tap.twist('cmd_vel', 0.2, 0.0, 0.0)
        got = r.tap.got['joint_states']
        if not got:
            return
        msg = got[-1]
        names, pos, vel = list(msg.name), list(msg.position), list(msg.velocity)
        if mode['now'] == 'reversed':
            out = JointState(name=names[::-1], position=pos[::-1], velocity=vel[::-1])
        else:                                  # no fl_caster_r_wheel_joint, plus junk
            keep = [i for i, n in enumerate(names) if n != 'fl_caster_r_wheel_joint']
            out = JointState(name=[names[i] for i in keep],
                             position=[pos[i] for i in keep],
                             velocity=[vel[i] for i in keep])
        out.header = msg.header
        r.tap.publish('joint_states_relay', out)
        r.tap.publish('joint_states_relay', JointState(name=JOINTS, position=[0.0] * 7))
        r.tap.publish('joint_states_relay', JointState(name=JOINTS[:1], position=[math.nan]))
    r.run_for(1.5, each_step=each)
    r.flush()
    level, _, values = diag(r.tap.got['diagnostics'][-1])
    assert level == DiagnosticStatus.OK and values['stale_joints'] == ''
    assert float(r.tap.got['cmd_vel_active'][-1].twist.linear.x) == pytest.approx(0.2)
    mode['now'] = 'missing'
    t_cut = r.driver.time_ns
    r.run_for(1.5, each_step=each)
    r.flush()
    stamp = [convert.stamp_ns(m.header.stamp) for m in r.tap.got['diagnostics']]
    info = [diag(m) for m in r.tap.got['diagnostics']]
    late = [(lvl, v) for t, (lvl, _, v) in zip(stamp, info) if t > t_cut + 0.35e9]
    assert {lvl for lvl, _ in late} == {DiagnosticStatus.ERROR}
    assert {v['stale_joints'] for _, v in late} == {'fl_caster_r_wheel_joint'}
    # three relay messages a step: the depth-10 queue drops what lockstep leaves untaken
    assert int(info[-1][2]['rejected_joint_states']) > 150
    _, rate, _ = commands(r.tap)
    assert np.max(np.abs(rate[-1])) < 1e-9                 # rest commanded
    assert_within_limits(r.tap)
    err = capfd.readouterr().err
    assert 1 <= err.count('refused joint_states') <= 5
    assert err.count('joint_states lost') == 1 and 'fl_caster_r_wheel_joint' in err


def test_fake_base_refuses_bad_wheel_commands_and_says_why(rig, capfd):
    r = rig(WATCH, with_controller=False)

    def trajectory(names, n_pos, n_vel):
        msg = JointTrajectory(joint_names=list(names))
        msg.points = [JointTrajectoryPoint(positions=[0.0] * n_pos, velocities=[1.0] * n_vel)]
        return msg
    bad = [(trajectory(['left', 'right'] + JOINTS[2:], 8, 8),
            'joint(s) fl_caster_rotation_joint, bl_caster_rotation_joint missing'),
           (trajectory(JOINTS, 8, 3), 'velocities has 3 values for 8 joints'),
           (trajectory(JOINTS, 2, 8), 'positions has 2 values for 8 joints')]
    wall = time.monotonic()
    for k, (msg, why) in enumerate(bad):           # one kind per second of simulated time
        r.run_for(1.0, each_step=lambda t: r.tap.publish('wheel_commands', msg))
        r.flush()
        assert r.fake.commands_refused == 100 * (k + 1)
        level, message, values = diag(r.tap.got['fake_base/diagnostics'][-1])
        assert level == DiagnosticStatus.WARN and 'wheel_commands refused' in message
        assert why in values['last_refusal'] and why in message
    wall = time.monotonic() - wall
    assert values['commands_received'] == '0'
    err = capfd.readouterr().err
    assert bad[0][1] in err                      # the first refusal is logged with its reason
    assert 1 <= err.count('refused wheel_commands') <= 1 + math.ceil(wall)
    state = convert.wheel_state(r.tap.got['joint_states'][-1], BASE.steer_joints,
                                BASE.drive_joints)
    assert np.all(state.drive_rate == 0.0) and np.all(state.steer_rate == 0.0)


# ----------------------------------------------------------------------------- Joy
def test_joy_with_missing_axes_or_buttons_is_refused_and_counted(context, executor, capfd):
    node = JoyTeleopNode(context=context)
    tap = Tap(context, {'cmd_vel/joy': Twist, 'teleop_joy/diagnostics': DiagnosticArray},
              use_sim_time=False)
    executor.add_node(node)
    executor.add_node(tap)
    wait_for(executor, lambda: node.publisher.get_subscription_count() > 0)
    held = [0, 0, 0, 0, 1, 0]
    bad = [Joy(axes=[], buttons=held), Joy(axes=[0.5, 0.5], buttons=held),
           Joy(axes=[0.5] * 4, buttons=[1]), Joy(axes=[0.5, math.nan, 0.0, 0.0], buttons=held),
           Joy(axes=[0.5, math.inf, 0.0, 0.0], buttons=held)]
    for k in range(100):                       # one at a time: the queue holds 10
        tap.publish('joy', bad[k % len(bad)])
        wait_for(executor, lambda: node.refused == k + 1, what=f'refusal {k + 1}')
    tap.publish('joy', Joy(axes=[0.0, 1.0, 0.0, 0.0], buttons=held))
    wait_for(executor, lambda: len(tap.got['cmd_vel/joy']) == 1, what='the good Joy')
    reports = tap.got['teleop_joy/diagnostics']
    wait_for(executor, lambda: reports and diag(reports[-1])[2]['joy_received'] == '101',
             timeout=3.0, what='teleop diagnostics')
    assert diag(reports[-1])[2]['joy_refused'] == '100'
    assert DiagnosticStatus.WARN in [diag(m)[0] for m in reports]
    assert tap.got['cmd_vel/joy'][0].linear.x == pytest.approx(0.5)
    err = capfd.readouterr().err
    assert 1 <= err.count('refused: Joy') <= 3


# ------------------------------------------------------------------------ the flood
def rss_bytes() -> int:
    with open(f'/proc/{os.getpid()}/statm') as f:
        return int(f.read().split()[1]) * os.sysconf('SC_PAGE_SIZE')


def test_a_flood_on_every_input_keeps_the_control_rate_and_memory_bounded(context):
    """Wall clock: 2 s (not the issue's 10 s) of three threads at some kHz on every input."""
    ctrl = IcmControllerNode(context=context, overrides=cob3('icm_controller'))
    fake = FakeBaseNode(context=context, overrides=cob3('fake_base'))
    joy_node = JoyTeleopNode(context=context)
    tap = Tap(context, {'wheel_commands': JointTrajectory, 'diagnostics': DiagnosticArray},
              use_sim_time=False)
    executor = SingleThreadedExecutor(context=context)
    for node in (ctrl, fake, joy_node, tap):
        executor.add_node(node)
    wait_for(executor, lambda: len(tap.got['wheel_commands']) >= 5, what='started')
    huge, nan = twist([1e308, -1e308, 0, 0, 0, 1e308]), twist([math.nan] * 6)
    floods = [
        [(t, m) for t in ('cmd_vel/joy', 'cmd_vel/arm', 'cmd_vel/nav', 'cmd_vel')
         for m in (nan, twist([0.1, 0, 0, 0, 0, 0]), huge)],
        [('joint_states', JointState(name=JOINTS, position=[0.0])),
         ('joint_states', JointState(name=['elbow'], position=[1.0]))],
        [('wheel_commands', JointTrajectory(joint_names=JOINTS)),
         ('joy', Joy(axes=[0.1], buttons=[]))],
    ]
    nodes = [Node(f'flood_{k}', context=context, start_parameter_services=False)
             for k in range(len(floods))]
    stop = threading.Event()
    sent = [0] * len(floods)

    def flood(k):
        pubs = {}
        for topic, msg in floods[k]:
            pubs.setdefault(topic, nodes[k].create_publisher(type(msg), topic, QOS))
        burst, period = 10, 10 / 3000.0          # 3 kHz per thread, in bursts of 10
        due = time.monotonic()
        while not stop.is_set():
            for _ in range(burst):
                topic, msg = floods[k][sent[k] % len(floods[k])]
                pubs[topic].publish(msg)
                sent[k] += 1
            due += period
            stop.wait(max(0.0, due - time.monotonic()))
    threads = [threading.Thread(target=flood, args=(k,)) for k in range(len(floods))]
    # the control rate of this process without the flood, just before it: a loaded machine
    # slows both, the flood alone is what the comparison sees
    calm0, t_calm = ctrl.cycles, time.monotonic()
    while time.monotonic() < t_calm + 1.0:
        executor.spin_once(timeout_sec=0.01)
    calm_rate = (ctrl.cycles - calm0) / (time.monotonic() - t_calm)
    cycles0, rss0 = ctrl.cycles, rss_bytes()
    t0 = time.monotonic()
    for th in threads:
        th.start()
    try:
        deadline = t0 + 2.0
        rss_mid = None
        while time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.01)
            if rss_mid is None and time.monotonic() > t0 + 0.5:
                rss_mid = rss_bytes()
    finally:
        stop.set()
        for th in threads:
            th.join()
    elapsed = time.monotonic() - t0
    cycles = ctrl.cycles - cycles0
    rate = [n / elapsed for n in sent]
    print(f'flood: {elapsed:.2f} s, sent/s per thread {[round(x) for x in rate]}, '
          f'{cycles} cycles ({cycles / elapsed:.1f} Hz, {calm_rate:.1f} Hz before), '
          f'rss {rss0 >> 20} -> {rss_mid >> 20} -> {rss_bytes() >> 20} MiB')
    assert min(rate) > 2000.0                                 # several kHz each
    # the control rate held: a starved loop runs at a few Hz (the EventsExecutor without
    # run_main's TimerKeeper: 2.5 Hz). Not 90 % of the calm rate: the flood's three
    # threads share this process's interpreter with the four nodes
    assert cycles >= 0.6 * calm_rate * elapsed and cycles >= 0.4 * 20.0 * elapsed
    assert rss_bytes() - rss_mid < 20 << 20                    # no per-message growth
    assert len(fake.plant._pending) <= 2
    wait_for(executor, lambda: len(tap.got['diagnostics']) >= 2, what='diagnostics')
    _, _, values = diag(tap.got['diagnostics'][-1])
    assert int(values['rejected_twists']) > 0 and int(values['rejected_joint_states']) > 0
    # the huge finite Twists were scaled, not refused; unless the flood crowded the base's own
    # joint_states out of the controller's queue (a process short of CPU: once, beside two
    # CPU burners), when it commands rest and takes no Twist, as it should
    assert int(values['limited_twists']) > 0 or ctrl.feedback_losses > 0
    # the flood's empty trajectories are refused: as another source while the controller's
    # commands keep the base's source lock, as malformed if they ever take it
    assert fake.commands_refused + fake._source_lock.refused > 0 and joy_node.refused > 0
    rate = np.array([m.points[0].velocities for m in tap.got['wheel_commands'] if m.points])
    assert np.all(np.isfinite(rate))
    assert np.max(np.abs(rate[:, 4:])) <= BASE.max_drive_rate * (1 + COMMAND_SLACK)


# ----------------------------------------------------------------------- parameters
def bad_values(spec) -> list:
    """Return out-of-range, wrong-typed and non-finite values for a parameter spec."""
    d = spec.default
    out = []
    if isinstance(d, bool):
        out += ['yes', 1]
    elif isinstance(d, int):
        out += ['many', 1.5]
        if spec.low is not None:
            out += [int(spec.low) - 1, int(spec.high) + 1]
    elif isinstance(d, float):
        out += ['fast', [d], math.nan, math.inf, -math.inf]
        if spec.low is not None:
            out += [spec.low if spec.low_open else spec.low - 1.0, spec.high * 2.0 + 1.0]
    elif isinstance(d, str):
        out += [7, ['a']]
        if spec.constraint:
            out += ['no such ' + spec.name]
    elif isinstance(d, list):
        out += ['text', 3.0]
        if d and isinstance(d[0], float):
            n = len(d)
            out += [[math.nan] * n, [math.inf] * n]
            if spec.low is not None:
                out += [[spec.high * 2.0 + 1.0] * n]
        elif d and isinstance(d[0], int):
            out += [[0.5] * len(d)]
        elif d and isinstance(d[0], str):
            out += [[1, 2, 3, 4]]
    return out


NODES = [(IcmControllerNode, 'icm_controller', CONTROLLER, ('k_p', 3.0)),
         (FakeBaseNode, 'fake_base', FAKE_BASE, ('delay', 0.02))]


@pytest.mark.lockstep
@pytest.mark.parametrize('make, section, specs, good', NODES, ids=['controller', 'fake_base'])
def test_every_parameter_refuses_bad_values_at_start_and_at_run_time(
        context, make, section, specs, good):
    config = cob3(section)
    node = make(context=context, overrides=config)
    settings = node.settings
    before = {s.name: node.get_parameter(s.name).value for s in specs}
    checked = 0
    for spec in specs:
        for value in bad_values(spec):
            what = f'{spec.name} = {value!r}'
            with pytest.raises(ParameterError) as info:       # at start: one line, named
                make(context=context, overrides={**config, spec.name: value}).destroy_node()
            text = str(info.value)
            assert spec.name in text and '\n' not in text, what
            # at run time: refused with a reason, and nothing of the set applied
            result = node.set_parameters_atomically([Parameter(good[0], value=good[1]),
                                                     Parameter(spec.name, value=value)])
            assert not result.successful and result.reason, what
            result = node.set_parameters([Parameter(spec.name, value=value)])[0]
            assert not result.successful and result.reason, what
            assert node.settings is settings, what
            now = {s.name: node.get_parameter(s.name).value for s in specs}
            assert now == before, what
            checked += 1
    assert checked >= 2 * len(specs)
