"""The executors run_main can spin nodes on (runtime.make_executor): rclpy's EventsExecutor
(the default) and the SingleThreadedExecutor ($COB_ICM_EXECUTOR=single).  With each, real
nodes exchange messages, a parameter change rebuilds the controller's timer, the stop flag
(SIGINT / SIGTERM / SIGHUP) ends run_main cleanly, and the console scripts stop on a signal.
"""

from __future__ import annotations

import os
from pathlib import Path
import random
import signal
import subprocess
import sys
import time

from geometry_msgs.msg import Twist
import pytest
import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import Int32
from trajectory_msgs.msg import JointTrajectory

from cob_icm_controller.ros.controller_node import IcmControllerNode
from cob_icm_controller.ros.fake_base_node import FakeBaseNode
from cob_icm_controller.ros.runtime import (
    EXECUTOR_ENV,
    EXECUTORS,
    QOS,
    LogThrottle,
    RunContext,
    command_line_parameters,
    executor_kind,
    make_executor,
    run_main,
)
from ros_testlib import CONFIG, Tap, cob3, wait_for

BIN = Path(sys.executable).parent
KINDS = sorted(EXECUTORS)


def test_executor_kind_default_environment_and_refusal(monkeypatch):
    monkeypatch.delenv(EXECUTOR_ENV, raising=False)
    assert executor_kind() == 'events'
    monkeypatch.setenv(EXECUTOR_ENV, 'single')
    assert executor_kind() == 'single'
    assert executor_kind('events') == 'events'            # an explicit kind wins
    monkeypatch.setenv(EXECUTOR_ENV, 'bogus')
    with pytest.raises(ValueError, match='events, single'):
        executor_kind()


@pytest.mark.parametrize('kind', KINDS)
def test_controller_and_fake_base_work_on_the_executor(context, kind):
    """Twist in, wheel_commands out; a rate_hz change over the parameter service applies."""
    executor = make_executor(context, kind)
    ctrl = IcmControllerNode(context=context, overrides={**cob3('icm_controller'),
                                                         'rate_hz': 50.0})
    fake = FakeBaseNode(context=context, overrides=cob3('fake_base'))
    tap = Tap(context, {'wheel_commands': JointTrajectory}, use_sim_time=False)
    nodes = (ctrl, fake, tap)
    for node in nodes:
        executor.add_node(node)
    drive = tap.create_timer(0.05, lambda: tap.twist('cmd_vel/nav', 0.3, 0.0, 0.0))
    try:
        got = tap.got['wheel_commands']
        wait_for(executor, lambda: got and any(v > 0.1 for v in got[-1].points[0].velocities),
                 timeout=10.0, what='a moving wheel command')
        assert ctrl.active is not None and ctrl.active.topic == 'cmd_vel/nav'
        client = AsyncParameterClient(tap, 'icm_controller')
        wait_for(executor, lambda: client.services_are_ready(), timeout=10.0,
                 what='the parameter services')
        future = client.set_parameters([Parameter('rate_hz', value=100.0)])
        wait_for(executor, future.done, timeout=10.0, what='set_parameters')
        assert future.result().results[0].successful
        assert ctrl.settings.rate_hz == 100.0
        cycles = ctrl.cycles
        n = len(got)
        wait_for(executor, lambda: ctrl.cycles >= cycles + 5 and len(got) >= n + 5,
                 timeout=10.0, what='cycles on the new timer')
        assert ctrl.timer.timer_period_ns == 10_000_000
    finally:
        tap.destroy_timer(drive)
        executor.shutdown(timeout_sec=0.1)
        for node in nodes:
            node.destroy_node()


class _Pinger(Node):
    """Publishes a counter from a timer and counts what comes back; raises a signal at n."""

    def __init__(self, context, signum=None, at: int = 5) -> None:
        super().__init__('pinger', context=context, start_parameter_services=False)
        self.got = 0
        self.closed = False
        self.signum = signum
        self.at = at
        self.pub = self.create_publisher(Int32, 'ping', QOS)
        self.create_subscription(Int32, 'ping', self._on_ping, QOS)
        self.create_timer(0.01, lambda: self.pub.publish(Int32(data=self.got)))

    def _on_ping(self, msg) -> None:
        self.got += 1
        if self.got == self.at and self.signum is not None:
            os.kill(os.getpid(), self.signum)      # Ctrl-C / SIGTERM from inside a callback

    def close(self) -> None:
        self.closed = True


@pytest.mark.parametrize('kind', KINDS)
def test_run_main_runs_until_done(monkeypatch, kind):
    monkeypatch.setenv(EXECUTOR_ENV, kind)
    made = []

    def make(context):
        made.append(_Pinger(context))
        return made

    assert run_main('pinger', [], make, done=lambda: made[0].got >= 5) == 0
    assert made[0].got >= 5 and made[0].closed


#: a process whose node's teardown hangs (as Fast DDS can, destroying a participant while
#: another leaves): run_main with a 1 s teardown limit
HANGING_TEARDOWN = """
import time
from rclpy.node import Node
from cob_icm_controller.ros import runtime

class Stuck(Node):
    def __init__(self, context):
        super().__init__('stuck', context=context, start_parameter_services=False)

    def destroy_node(self):
        time.sleep(120)

runtime.TEARDOWN_S = 1.0
print(runtime.run_main('stuck', ['stuck'], lambda context: [Stuck(context)], done=lambda: True))
"""


def test_a_teardown_that_hangs_ends_the_process_after_its_limit():
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, '-c', HANGING_TEARDOWN], capture_output=True,
                          text=True, timeout=60)
    took = time.monotonic() - t0
    print(f'ended {took:.2f} s after start, status {proc.returncode}')
    assert proc.returncode == 1 and took < 30.0
    assert 'Timeout (0:00:01)!' in proc.stderr and 'destroy_node' in proc.stderr
    assert proc.stdout == ''                          # run_main never returned


@pytest.mark.parametrize('kind', KINDS)
@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM, signal.SIGHUP])
def test_run_main_stops_on_a_signal_and_closes_the_nodes(monkeypatch, kind, signum):
    monkeypatch.setenv(EXECUTOR_ENV, kind)
    made = []
    handler = signal.getsignal(signum)

    def make(context):
        made.append(_Pinger(context, signum))
        return made

    assert run_main('pinger', [], make) == 0
    assert made[0].got >= 5 and made[0].closed
    assert signal.getsignal(signum) is handler              # the handler is given back


@pytest.mark.parametrize('kind', KINDS)
def test_run_main_under_nohup_runs_on_through_a_sighup(monkeypatch, kind):
    """SIGHUP ignored when run_main starts (nohup): it stays ignored, the nodes run on."""
    monkeypatch.setenv(EXECUTOR_ENV, kind)
    made = []

    def make(context):
        made.append(_Pinger(context, signal.SIGHUP))      # a SIGHUP at the fifth ping
        return made

    previous = signal.signal(signal.SIGHUP, signal.SIG_IGN)
    try:
        assert run_main('pinger', [], make, done=lambda: made[0].got >= 20) == 0
        assert signal.getsignal(signal.SIGHUP) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGHUP, previous)
    assert made[0].got >= 20 and made[0].closed


class _Flooded(Node):
    """A 20 Hz timer counting cycles, and a subscription whose callback takes 1 ms."""

    def __init__(self, context) -> None:
        super().__init__('flooded', context=context, start_parameter_services=False)
        self.cycles = 0
        self.taken = 0
        self.create_subscription(Int32, 'flood', self._on_msg, QOS)
        self.create_timer(0.05, self._on_timer)

    def _on_msg(self, msg) -> None:
        self.taken += 1
        time.sleep(0.001)                 # slower than the flood: a queue builds up

    def _on_timer(self) -> None:
        self.cycles += 1


@pytest.mark.parametrize('kind', KINDS)
def test_run_main_keeps_a_timer_running_under_a_message_flood(monkeypatch, kind):
    """Messages arrive faster than their callback goes (3 kHz against 1 ms each) for 2 s:
    the 20 Hz timer still runs (on the EventsExecutor through runtime.TimerKeeper).
    """
    import threading
    monkeypatch.setenv(EXECUTOR_ENV, kind)
    made, stop, sent = [], threading.Event(), [0]

    def flood(pub):
        while not stop.is_set():
            for _ in range(30):
                pub.publish(Int32(data=sent[0]))
                sent[0] += 1
            stop.wait(0.01)

    def make(context):
        made.append(_Flooded(context))
        source = Node('flood_source', context=context, start_parameter_services=False)
        made.append(source)
        thread = threading.Thread(target=flood, args=(source.create_publisher(
            Int32, 'flood', QOS),))
        made.append(thread)
        thread.start()
        return made[:2]

    def done() -> bool:
        if time.monotonic() < t0 + 2.0:
            return False
        stop.set()                               # the flood ends before the nodes go
        made[2].join()
        return True

    t0 = time.monotonic()
    try:
        assert run_main('flooded', [], make, done=done) == 0
    finally:
        stop.set()
    node = made[0]
    assert sent[0] > 2 * node.taken                 # it was a flood: most never got taken
    assert node.cycles >= 10, f'{node.cycles} cycles in 2 s at 20 Hz'


def test_run_main_refuses_an_unknown_executor_in_one_line(monkeypatch, capsys):
    monkeypatch.setenv(EXECUTOR_ENV, 'bogus')
    assert run_main('pinger', [], lambda context: [_Pinger(context)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('pinger: error: COB_ICM_EXECUTOR=')


@pytest.mark.multiprocess
@pytest.mark.parametrize('kind', KINDS)
def test_console_scripts_on_the_executor_drive_and_stop_on_sigterm(tmp_path, monkeypatch, kind,
                                                                   ros_domain_id):
    """icm_controller + fake_base as processes on the executor; SIGTERM: rest, exit 0."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    domain = ros_domain_id
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain))
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')   # this process too
    env = dict(os.environ, **{EXECUTOR_ENV: kind})
    ctx = Context()
    rclpy.init(args=[], context=ctx, domain_id=domain,
               signal_handler_options=SignalHandlerOptions.NO)
    executor = SingleThreadedExecutor(context=ctx)
    tap = Tap(ctx, {'wheel_commands': JointTrajectory, 'cmd_vel/nav': Twist},
              use_sim_time=False)
    executor.add_node(tap)
    procs, logs = [], []
    try:
        for exe in ('icm_controller', 'fake_base'):
            log = open(tmp_path / f'{exe}.log', 'w+')
            logs.append(log)
            procs.append(subprocess.Popen(
                [str(BIN / exe), '--ros-args', '--params-file', str(CONFIG)],
                env=env, stdout=log, stderr=log))
        tap.create_timer(0.05, lambda: tap.twist('cmd_vel/nav', 0.3, 0.0, 0.0))
        got = tap.got['wheel_commands']
        wait_for(executor, lambda: got and any(v > 0.1 for v in got[-1].points[0].velocities),
                 timeout=30.0, what='a moving wheel command from the process')
        for proc in procs:
            proc.send_signal(signal.SIGTERM)
            wait_for(executor, lambda: proc.poll() is not None, 10.0, 'the process to exit')
            assert proc.returncode == 0
        assert list(got[-1].points[0].velocities) == [0.0] * 8      # rest was commanded
        for log in logs:
            log.seek(0)
            assert 'Traceback' not in log.read()
    finally:
        for proc in procs:
            if proc.poll() is None:
                proc.kill()
                proc.wait(timeout=10)
        for log in logs:
            log.close()
        executor.shutdown(timeout_sec=0.1)
        tap.destroy_node()
        rclpy.try_shutdown(context=ctx)


# ------------------------------------------------- what the faster cycle must keep
def test_joint_feedback_update_values_is_a_merge_by_name():
    """The per-name-list index gives what a dict merge gives: any order, subset, repeats."""
    import numpy as np

    from cob_icm_controller.core.feedback import JointFeedback
    steer = ['s0', 's1', 's2', 's3']
    drive = ['d0', 'd1', 'd2', 'd3']
    rng = random.Random(4)
    feedback = JointFeedback(steer, drive)
    position = dict.fromkeys(steer + drive, np.nan)
    velocity = dict.fromkeys(steer + drive, 0.0)
    received = dict.fromkeys(steer + drive, -1)
    pool = steer + drive + ['elbow', 'wrist']
    for step in range(200):
        names = [rng.choice(pool) for _ in range(rng.randint(0, 12))]
        pos = [rng.uniform(-3, 3) for _ in names]
        vel = [rng.uniform(-3, 3) for _ in names]
        merged = {n: (p, v) for n, p, v in zip(names, pos, vel)}   # a repeat: the last counts
        hit = False
        for name, (p, v) in merged.items():
            if name in position:
                position[name], velocity[name], received[name] = p, v, step
                hit = True
        assert feedback.update_values(tuple(names), pos, vel, step) == hit
        np.testing.assert_array_equal(feedback.position, list(position.values()))
        np.testing.assert_array_equal(feedback.velocity, list(velocity.values()))
        np.testing.assert_array_equal(feedback.received_ns, list(received.values()))
        assert feedback.complete == (min(received.values()) >= 0)


def test_topics_subscribed_late_get_every_cycle_from_then_on(context):
    """icm_state, icm_target, cmd_vel_active and diagnostics are built only for a subscriber:
    one that comes later gets each cycle, stamped as that cycle's wheel_commands.
    """
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import TwistStamped, Vector3Stamped
    from rclpy.executors import SingleThreadedExecutor

    from cob_icm_controller.ros import convert

    executor = SingleThreadedExecutor(context=context)
    ctrl = IcmControllerNode(context=context, overrides=cob3('icm_controller'))
    fake = FakeBaseNode(context=context, overrides=cob3('fake_base'))
    early = Tap(context, {'wheel_commands': JointTrajectory}, use_sim_time=False)
    nodes = [ctrl, fake, early]
    for node in nodes:
        executor.add_node(node)
    try:
        wait_for(executor, lambda: len(early.got['wheel_commands']) >= 3, timeout=10.0,
                 what='cycles')
        topics = {'icm_state': Vector3Stamped, 'icm_target': Vector3Stamped,
                  'cmd_vel_active': TwistStamped, 'diagnostics': DiagnosticArray}
        late = Node('late_tap', context=context, start_parameter_services=False)
        got = {topic: [] for topic in topics}
        for topic, msg_type in topics.items():
            late.create_subscription(msg_type, topic, got[topic].append, QOS)
        nodes.append(late)
        executor.add_node(late)
        wait_for(executor, lambda: all(len(v) >= 5 for v in got.values()), timeout=10.0,
                 what='the late topics')
        last = max(convert.stamp_ns(v[-1].header.stamp) for v in got.values())
        wait_for(executor, lambda: convert.stamp_ns(
            early.got['wheel_commands'][-1].header.stamp) >= last, timeout=10.0,
            what='the same cycles on wheel_commands')      # (delivered in any order)
        commands = {convert.stamp_ns(m.header.stamp) for m in early.got['wheel_commands']}
        for topic, msgs in got.items():             # one per cycle from the first on
            stamps = [convert.stamp_ns(m.header.stamp) for m in msgs]
            assert len(set(stamps)) == len(stamps), topic
            assert set(stamps) == {t for t in commands if stamps[0] <= t <= stamps[-1]}, topic
        assert got['cmd_vel_active'][-1].header.frame_id == 'base_link'
        assert got['diagnostics'][-1].status[0].name == '/icm_controller: ICM control'
    finally:
        executor.shutdown(timeout_sec=0.1)
        for node in nodes:
            node.destroy_node()


def test_log_throttle_lets_one_message_a_period_through_per_site():
    throttle = LogThrottle(3600.0)
    assert throttle('twist refused')
    assert not throttle('twist refused')          # within the period: suppressed
    assert throttle('joint_states refused')        # another site has its own period
    assert not throttle('joint_states refused')
    always = LogThrottle(0.0)
    assert always('site') and always('site')


def test_command_line_parameters_are_read_as_rcl_reads_them():
    argv = ['prog', '-p', 'outside:=1', '--ros-args', '--params-file', str(CONFIG),
            '-p', 'controller:=sphere', '--param', 'rate_hz:=30.0', '-p', 'sources:=[a, b]',
            '-p', 'k_p:=1e1', '-p', 'flag:=y', '-p', 'tilde:=~', '-p', 'day:=2001-01-01',
            '-p', 'fake_base:publish_clock:=true', '-p', 'broken', '--', '-p', 'after:=2',
            '--ros-args', '-p', 'eta:=8.0']
    assert command_line_parameters(argv) == {
        'controller': 'sphere', 'rate_hz': 30.0, 'sources': ['a', 'b'], 'k_p': 10.0,
        'flag': True, 'tilde': '~', 'day': '2001-01-01', 'eta': 8.0}
    # without a parameter file rcl's own precedence is right: nothing to pass on
    assert command_line_parameters(['prog', '--ros-args', '-p', 'k_p:=8.0']) == {}


def test_command_line_p_wins_over_the_parameter_file():
    # rcl alone lets config/cob3.yaml's "icm_controller: controller: paper" win over -p
    argv = ['icm_controller', '--ros-args', '--params-file', str(CONFIG),
            '-p', 'controller:=sphere', '-p', 'rate_hz:=30.0']
    context = RunContext()
    rclpy.init(args=argv, context=context, signal_handler_options=SignalHandlerOptions.NO)
    context.command_line_parameters = command_line_parameters(argv)
    try:
        node = IcmControllerNode(context=context)
        try:
            assert node.settings.controller == 'sphere'
            assert node.settings.rate_hz == 30.0
            # the file's other values still hold, and explicit overrides win over -p
            assert node.settings.sources == tuple(cob3('icm_controller')['sources'])
        finally:
            node.destroy_node()
        node = IcmControllerNode(context=context, overrides={'controller': 'direct'})
        try:
            assert node.settings.controller == 'direct'
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
