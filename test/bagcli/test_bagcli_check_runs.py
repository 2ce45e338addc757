"""replay --check on runs that were not lockstep: a real-time demo, separate processes.

The controller records what its core and its output guard took in each cycle
(``cycle_inputs``); the check re-runs both on those inputs, so timing does not matter, and a
changed command is named by its cycle and joint.
"""

from __future__ import annotations

from pathlib import Path
import signal
import subprocess
import sys
import time

import pytest

from bagcli_testlib import REPO_ROOT, child_env
from cob_icm_controller.bag import BagReader, BagWriter
from cob_icm_controller.bag.check import check_run

BIN = Path(sys.executable).parent
CONFIG = str(REPO_ROOT / 'config' / 'cob3.yaml')

# a real-time demo and processes on the wall clock
pytestmark = pytest.mark.wall_clock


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
        [str(BIN / 'cob-icm'), 'demo', '--scenario', 'fig8', '--duration', '3',
         '--no-figures', '--out', str(out)], capture_output=True, text=True, timeout=120,
        cwd=str(REPO_ROOT), env=child_env(ROS_AUTOMATIC_DISCOVERY_RANGE='OFF'))
    assert result.returncode == 0, result.stderr[-2000:]
    return _only_bag(out)


def test_realtime_demo_checks_clean(realtime_bag: Path) -> None:
    """Every recorded cycle is recomputed exactly from its recorded inputs, guard included."""
    report = check_run(realtime_bag)
    assert report.method == 'cycle inputs'
    assert report.cycles >= 50
    assert report.ok, report.lines()
    assert report.max_difference == 0.0
    assert not any('without the output guard' in note for note in report.notes), report.notes


def test_realtime_demo_with_a_changed_command_mismatches(realtime_bag: Path,
                                                         tmp_path: Path) -> None:
    """One recorded wheel_commands value changed: MISMATCH naming its cycle and joint."""
    _assert_names_the_change(realtime_bag, tmp_path / 'changed', 25, 'positions', 1, 1e-4,
                             'steer position', 'bl_caster_rotation_joint')


def test_cycle_inputs_without_the_guard_entries_compare_the_core(realtime_bag: Path,
                                                                  tmp_path: Path) -> None:
    """A recording whose cycle_inputs end at ``elapsed``: the core alone, and said so."""
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import JointState
    older = tmp_path / 'older'
    reader = BagReader(realtime_bag)
    with BagWriter(older) as writer:
        for info in reader.topic_info():
            writer.add_topic(info.name, info.type)
        for topic, _, log_ns, publish_ns, data in reader.messages():
            if topic == '/cycle_inputs':
                msg = deserialize_message(data, JointState)
                keep = list(msg.name).index('elapsed') + 1
                msg.name, msg.position = msg.name[:keep], msg.position[:keep]
                msg.velocity = msg.velocity[:keep]
                data = serialize_message(msg)
            writer.write(topic, data, log_ns, publish_ns)
    full, core_only = check_run(realtime_bag), check_run(older)
    assert core_only.method == 'cycle inputs' and core_only.cycles == full.cycles
    assert any('cycles recorded without the output guard' in note
               for note in core_only.notes), core_only.notes
    assert not any('without the output guard' in note for note in full.notes), full.notes
    if not full.guard_corrected:          # nothing the core-only comparison could miss
        assert core_only.ok, core_only.lines()


def test_the_check_reads_the_names_the_controller_records() -> None:
    """bag.check cannot import the ros layer: the two lists of cycle_inputs names agree."""
    from cob_icm_controller.bag import check
    from cob_icm_controller.ros import cycle_log
    assert check._EXTRA_GUARDED == cycle_log.EXTRA_NAMES


def _assert_names_the_change(bag: Path, out: Path, number: int, field: str, joint: int,
                             delta: float, what: str, joint_name: str) -> None:
    """Change one recorded command value; the check must name that cycle, motor and joint."""
    cycle = _change_command(bag, out, number, field, joint, delta)
    bad = check_run(out)
    assert not bad.ok
    key = f'{what.split()[0]} {field}'
    assert abs(bad.differences[key] - delta) < 1e-9
    assert bad.first_difference.startswith(f'cycle {cycle} at ')
    assert f'{what} of {joint_name}' in bad.first_difference
    assert f'first difference: {bad.first_difference}' in bad.lines()


def _change_command(bag: Path, out: Path, number: int, field: str, joint: int,
                    delta: float) -> int:
    """Copy ``bag`` to ``out`` with wheel_commands message ``number`` (from 1) changed.

    Every other message keeps its bytes.  Returns the cycle (index among the recorded
    cycle_inputs, by stamp) of the changed command.
    """
    from rclpy.serialization import deserialize_message, serialize_message
    from trajectory_msgs.msg import JointTrajectory
    reader = BagReader(bag)
    changed_stamp = None
    cycle_stamps = []
    with BagWriter(out) as writer:
        for info in reader.topic_info():
            writer.add_topic(info.name, info.type)
        commands = 0
        for topic, _, log_ns, publish_ns, data in reader.messages():
            if topic == '/wheel_commands':
                commands += 1
                if commands == number:
                    msg = deserialize_message(data, JointTrajectory)
                    values = list(getattr(msg.points[0], field))
                    values[joint] += delta
                    setattr(msg.points[0], field, values)
                    data = serialize_message(msg)
                    changed_stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
            elif topic == '/cycle_inputs':
                cycle_stamps.append(int.from_bytes(data[4:8], 'little') * 10**9
                                    + int.from_bytes(data[8:12], 'little'))
            writer.write(topic, data, log_ns, publish_ns)
    assert changed_stamp is not None
    return sorted(cycle_stamps).index(changed_stamp)


@pytest.mark.multiprocess
def test_cross_process_run_checks_clean(tmp_path: Path, ros_domain_id: int,
                                       monkeypatch: pytest.MonkeyPatch) -> None:
    """icm_controller, fake_base, scenario_player and `cob-icm record -a`, four processes.

    fake_base is stopped (SIGSTOP) long enough for the controller to lose its feedback (the
    output guard goes on without a fresh measurement) and, when it goes on, to restart from
    the measured wheel states; then icm_controller itself is stopped until the base's
    watchdog has braked the wheels, and restarts from them (the guard without a previous
    command).  Resets in mid-run, from states no model of the base predicts.
    """
    domain = ros_domain_id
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
        recorder = start('cob-icm', 'record', '-a', '-o', str(bag), '--duration', '60')
        controller = start('icm_controller', '--ros-args', '--params-file', CONFIG)
        # the controller's first cycle (its reset from the measured wheels) comes with the
        # base's first joint_states: the base starts once the recorder takes every topic
        assert probe.wait(probe.recorder_ready, 20.0), _log(recorder)
        base = start('fake_base', '--ros-args', '--params-file', CONFIG)
        start('scenario_player', '--ros-args', '-p', 'scenario:=fig8', '-p', 'duration:=7.0')
        assert probe.wait(lambda: probe.commands >= 30, 20.0), _log(base)
        base.send_signal(signal.SIGSTOP)                 # no joint_states: the feedback is lost
        try:
            assert probe.wait(lambda: probe.feedback_losses >= 1, 10.0), _log(controller)
        finally:
            base.send_signal(signal.SIGCONT)
        resumed_at = probe.commands
        assert probe.wait(lambda: probe.commands >= resumed_at + 10 and probe.moving(), 10.0)
        controller.send_signal(signal.SIGSTOP)           # no commands: the watchdog brakes
        stopped = time.monotonic()
        try:
            # at rest, and stopped for longer than the stall that makes the controller
            # restart from the measured state (the base may be at rest already)
            assert probe.wait(lambda: not probe.moving() and time.monotonic() - stopped > 0.5,
                              10.0), _log(base)
        finally:
            controller.send_signal(signal.SIGCONT)
        restarted_at = probe.commands
        assert probe.wait(lambda: probe.commands >= restarted_at + 20, 10.0), _log(controller)
        recorder.send_signal(signal.SIGINT)              # the recording ends after the restart
        recorder.wait(timeout=30)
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
    names = None
    rows = []
    for _, _, _, _, msg in BagReader(bag).decoded('/cycle_inputs'):
        names = list(msg.name)
        rows.append((msg.header.frame_id, dict(zip(names, msg.position))))
    events = [event for event, _ in rows]
    # start-up, feedback back, the controller's restart after its stop (and one after any
    # cycle a loaded machine ran more than two periods late)
    assert events.count('reseed') >= 3, events
    started_at = events.index('reseed')
    assert any(not r['guard_measured'] for _, r in rows[started_at:]), 'no stale measurement'
    assert any(not r['guard_previous'] for _, r in rows[started_at + 1:]), 'never forgotten'
    report = check_run(bag)
    assert report.method == 'cycle inputs'
    assert report.cycles >= 50, report.lines()
    assert report.ok, report.lines()
    assert report.guard_corrected == sum(bool(r['guard_corrected']) for _, r in
                                         rows[started_at:])

    # one recorded command changed: the check names its cycle and joint
    _assert_names_the_change(bag, tmp_path / 'changed', 30, 'velocities', 5, 1e-3,
                             'drive velocity', 'bl_caster_r_wheel_joint')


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
        from diagnostic_msgs.msg import DiagnosticArray
        from sensor_msgs.msg import JointState
        self.commands = 0
        self.feedback_losses = 0
        self.drive_rates: list[float] = []
        self.node.create_subscription(JointTrajectory, '/wheel_commands', self._count, QOS)
        self.node.create_subscription(JointState, '/joint_states', self._joints, QOS)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._diagnostics, QOS)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def _count(self, _msg: object) -> None:
        self.commands += 1

    def _diagnostics(self, msg) -> None:
        for status in msg.status:
            if status.name.startswith('/icm_controller:'):
                for item in status.values:
                    if item.key == 'feedback_losses' and item.value.isdigit():
                        self.feedback_losses = int(item.value)

    def _joints(self, msg) -> None:
        self.drive_rates = [v for name, v in zip(msg.name, msg.velocity) if 'wheel' in name]

    def moving(self) -> bool:
        """Return whether the latest joint_states has a wheel turning (over 0.1 rad/s)."""
        return any(abs(v) > 0.1 for v in self.drive_rates)

    def recorder_ready(self) -> bool:
        """Return whether the recorder subscribes to the controller's topics.

        All three must be on this process's graph: seen with only some of them, the
        recorder could still miss cycle_inputs' first message, the start's re-seed.
        """
        wanted = ('/wheel_commands', '/icm_state', '/cycle_inputs')
        topics = {name for name, _ in self.node.get_topic_names_and_types()}
        return all(t in topics and self.node.count_subscribers(t)
                   >= (2 if t == '/wheel_commands' else 1) for t in wanted)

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
