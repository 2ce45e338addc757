"""replay --check on runs that were not lockstep: a real-time demo, separate processes.

The controller records what its core took in each cycle (``cycle_inputs``); the check
re-runs the core on those inputs, so timing does not matter, and a changed command is
named by its cycle and joint.
"""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from bagcli_testlib import REPO_ROOT, child_env
from cob_icm_controller.bag import BagReader, BagWriter
from cob_icm_controller.bag.check import check_run

BIN = Path(sys.executable).parent
CONFIG = str(REPO_ROOT / 'config' / 'cob3.yaml')


def _only_bag(out: Path) -> Path:
    """Return the one bag directory under out."""
    bags = [p for p in out.iterdir() if (p / 'metadata.yaml').is_file()]
    assert len(bags) == 1, list(out.iterdir())
    return bags[0]


@pytest.fixture(scope='module')
def realtime_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Return the bag of a real-time `cob-icm demo` (wall clock, its own executors)."""
    out = tmp_path_factory.mktemp('realtime')
    result = subprocess.run(
        [str(BIN / 'cob-icm'), 'demo', '--scenario', 'fig8', '--duration', '3', '--out',
         str(out)], capture_output=True, text=True, timeout=120, cwd=str(REPO_ROOT),
        env=child_env(ROS_AUTOMATIC_DISCOVERY_RANGE='OFF'))
    assert result.returncode == 0, result.stderr[-2000:]
    return _only_bag(out)


def test_realtime_demo_checks_clean(realtime_bag: Path) -> None:
    """Every recorded cycle is recomputed exactly from its recorded inputs."""
    report = check_run(realtime_bag)
    assert report.method == 'cycle inputs'
    assert report.cycles >= 50
    assert report.ok, report.lines()
    assert report.max_difference == 0.0


@pytest.mark.multiprocess
def test_cross_process_run_checks_clean(tmp_path: Path, monkeypatch: pytest.MonkeyPatch
                                       ) -> None:
    """icm_controller, fake_base, scenario_player and `cob-icm record -a`, four processes.

    fake_base is stopped (SIGSTOP) long enough for the controller to lose its feedback and,
    when it goes on, to restart from the measured wheel states: a reset in mid-run, from a
    state no model of the base predicts.
    """
    domain = random.Random(os.getpid() ^ time.monotonic_ns()).randint(120, 220)
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')   # for the probe below
    env = child_env(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    bag = tmp_path / 'run'
    started: list[subprocess.Popen] = []

    def start(*argv: str) -> subprocess.Popen:
        log = open(tmp_path / f'{Path(argv[0]).name}.{len(started)}.log', 'w+')
        proc = subprocess.Popen([str(BIN / argv[0]), *argv[1:]], env=env, stdout=log,
                                stderr=subprocess.STDOUT, cwd=str(REPO_ROOT))
        proc.log = log                                   # type: ignore[attr-defined]
        started.append(proc)
        return proc

    probe = _Probe(domain)
    try:
        recorder = start('cob-icm', 'record', '-a', '-o', str(bag), '--duration', '9')
        start('icm_controller', '--ros-args', '--params-file', CONFIG)
        # the controller's first cycle (its reset from the measured wheels) comes with the
        # base's first joint_states: the base starts once the recorder takes every topic
        assert probe.wait(probe.recorder_ready, 20.0), _log(recorder)
        base = start('fake_base', '--ros-args', '--params-file', CONFIG)
        start('scenario_player', '--ros-args', '-p', 'scenario:=fig8', '-p', 'duration:=5.0')
        assert probe.wait(lambda: probe.commands >= 30, 20.0), _log(base)
        base.send_signal(signal.SIGSTOP)                 # no joint_states for 1 s (20 cycles)
        stopped_at = probe.commands
        try:
            assert probe.wait(lambda: probe.commands >= stopped_at + 20, 10.0)
        finally:
            base.send_signal(signal.SIGCONT)
        recorder.wait(timeout=60)
        assert recorder.returncode == 0, _log(recorder)
    finally:
        probe.close()
        for proc in reversed(started):
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        for proc in started:
            try:
                proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            proc.log.close()                             # type: ignore[attr-defined]
    events = [msg.header.frame_id for topic, _, _, _, msg in BagReader(bag).decoded(
        '/cycle_inputs')]
    assert events.count('reseed') == 2, events           # start-up, feedback back
    report = check_run(bag)
    assert report.method == 'cycle inputs'
    assert report.cycles >= 50, report.lines()
    assert report.ok, report.lines()

    # one recorded command changed: the check names its cycle and joint
    changed = tmp_path / 'changed'
    reader = BagReader(bag)
    stamps = []
    with BagWriter(changed) as writer:
        for info in reader.topic_info():
            writer.add_topic(info.name, info.type)
        commands = 0
        for topic, _, log_ns, publish_ns, msg in reader.decoded():
            if topic == '/wheel_commands':
                commands += 1
                if commands == 30:
                    velocities = list(msg.points[0].velocities)
                    velocities[5] += 1e-3
                    msg.points[0].velocities = velocities
                    stamps.append(msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec)
            if topic == '/cycle_inputs':
                stamps.append(('cycle', msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec))
            writer.write(topic, msg, log_ns, publish_ns)
    changed_stamp = next(s for s in stamps if isinstance(s, int))
    cycle_stamps = [s[1] for s in stamps if isinstance(s, tuple)]
    cycle = sorted(cycle_stamps).index(changed_stamp)
    bad = check_run(changed)
    assert not bad.ok
    assert abs(bad.differences['drive velocities'] - 1e-3) < 1e-9
    assert bad.first_difference.startswith(f'cycle {cycle} at ')
    assert 'drive velocity of bl_caster_r_wheel_joint' in bad.first_difference
    assert f'first difference: {bad.first_difference}' in bad.lines()


class _Probe:
    """A node of the test on the run's domain: counts wheel_commands, reads the graph."""

    def __init__(self, domain: int) -> None:
        """Start a context and a node (discovery on localhost)."""
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions
        from trajectory_msgs.msg import JointTrajectory
        from cob_icm_controller.ros.runtime import QOS
        self.context = Context()
        rclpy.init(args=[], context=self.context, domain_id=domain,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node('check_runs_probe', context=self.context,
                                      start_parameter_services=False)
        self.commands = 0
        self.node.create_subscription(JointTrajectory, '/wheel_commands', self._count, QOS)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def _count(self, _msg: object) -> None:
        self.commands += 1

    def recorder_ready(self) -> bool:
        """Return whether every topic icm_controller publishes has a second subscriber."""
        topics = [name for name, _ in self.node.get_topic_names_and_types()
                  if name in ('/wheel_commands', '/icm_state', '/cycle_inputs')]
        return '/wheel_commands' in topics and all(
            self.node.count_subscribers(t) >= (2 if t == '/wheel_commands' else 1)
            for t in topics)

    def wait(self, condition, timeout: float) -> bool:
        """Spin until condition() holds or the monotonic deadline passes."""
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > deadline:
                return False
            self.executor.spin_once(timeout_sec=0.05)
        return True

    def close(self) -> None:
        """Release the node and the context."""
        import rclpy
        self.executor.shutdown(timeout_sec=0.1)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def _log(proc: subprocess.Popen) -> str:
    """Return the end of a process's log."""
    proc.log.seek(0)                                     # type: ignore[attr-defined]
    return proc.log.read()[-2000:]                       # type: ignore[attr-defined]
