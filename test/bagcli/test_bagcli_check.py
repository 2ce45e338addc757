"""``replay --check``: a recorded run's commands through the controller core and the plant."""

from __future__ import annotations

from pathlib import Path

import pytest

from bagcli_testlib import closed_loop_bag, twist
from cob_icm_controller.bag import BagError, BagWriter
from cob_icm_controller.bag.check import check_run
from cob_icm_controller.cli import main


@pytest.fixture(scope='module')
def loop_bag(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, int]:
    """Return a lockstep-like run bag (nav, then joystick, a timeout gap) and its cycles."""
    path = tmp_path_factory.mktemp('check') / 'run'
    return path, closed_loop_bag(path)


def test_recomputed_run_matches_at_numerical_precision(loop_bag, capsys):
    """Same inputs at the same times give the same wheel_commands: difference < 1e-9."""
    path, cycles = loop_bag
    report = check_run(path)
    assert report.cycles == cycles == 100
    assert report.skipped_duplicates == 1                  # the rest command at shutdown
    assert set(report.differences) == {f'{j} {f}' for j in ('steer', 'drive')
                                       for f in ('positions', 'velocities', 'accelerations')}
    assert report.max_difference < 1e-9
    assert max(report.information.values()) < 1e-9        # icm_state/target, joint_states
    assert report.inputs == {'/cmd_vel/joy': 8, '/cmd_vel': 31}
    assert report.ok
    assert main(['replay', '--check', str(path)]) == 0
    out = capsys.readouterr().out
    assert 'OK: max difference' in out and 'wheel_commands steer velocities' in out


def test_perturbed_wheel_commands_fail_the_check(tmp_path, capsys):
    """One steer rate off by 1e-4 in one cycle: MISMATCH, one error line, status 1."""
    def perturb(k: int, msg) -> None:
        if k == 40:
            velocities = list(msg.points[0].velocities)
            velocities[2] += 1e-4
            msg.points[0].velocities = velocities

    path = tmp_path / 'run'
    closed_loop_bag(path, duration=3.0, perturb=perturb)
    report = check_run(path)
    assert report.differences['steer velocities'] == pytest.approx(1e-4, rel=1e-6)
    assert report.differences['drive velocities'] < 1e-9   # the rest of the run still matches
    assert not report.ok
    assert report.first_difference.startswith(
        'cycle 40 at 2.000 s, steer velocity of br_caster_rotation_joint: ')
    assert main(['replay', '--check', str(path)]) == 1
    captured = capsys.readouterr()
    assert 'MISMATCH' in captured.out and 'first difference: cycle 40 at' in captured.out
    assert captured.err.count('\n') == 1
    assert 'differ from the recorded ones by 1.000e-04' in captured.err
    assert main(['replay', '--check', '--tolerance', '1e-3', str(path)]) == 0


def test_the_check_sees_the_arbitration(loop_bag, tmp_path):
    """Another controller, or the joystick's commands lost, changes the recomputed run."""
    path, _ = loop_bag
    assert check_run(path, controller='direct').max_difference > 1e-3
    from cob_icm_controller.bag import BagReader
    from cob_icm_controller.bag.reader import info
    pruned = tmp_path / 'pruned'
    topics = {t['name']: t['type'] for t in info(path)['topics']}
    with BagWriter(pruned) as out, BagReader(path) as reader:
        for name, type_name in topics.items():
            if name != '/cmd_vel/joy':
                out.add_topic(name, type_name)
        for topic, _, log_ns, publish_ns, data in reader.messages():
            if topic != '/cmd_vel/joy':
                out.write(topic, data, log_ns, publish_ns)
    assert check_run(pruned).max_difference > 1e-3


def test_check_needs_wheel_commands(tmp_path, capsys):
    """A bag without the controller's output: one line, status 1."""
    path = tmp_path / 'inputs_only'
    with BagWriter(path) as bag:
        bag.add_topic('/cmd_vel', 'geometry_msgs/msg/Twist')
        bag.write('/cmd_vel', twist(0.1, 0, 0), 1)
    with pytest.raises(BagError, match='no messages on /wheel_commands'):
        check_run(path)
    assert main(['replay', '--check', str(path)]) == 1
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and 'nothing to check' in err


def test_lockstep_nodes_and_recorder_agree_with_the_check(context, tmp_path):
    """icm_controller + fake_base + scenario player in lockstep, recorded: exact match.

    Uses the ROS nodes (cob_icm_controller.ros) the way ``cob-icm demo --fast`` runs them,
    with this package's Recorder in a drained executor.
    """
    lockstep = pytest.importorskip('cob_icm_controller.ros.lockstep')
    nodes_mod = pytest.importorskip('cob_icm_controller.ros.controller_node')
    fake_mod = pytest.importorskip('cob_icm_controller.ros.fake_base_node')
    player_mod = pytest.importorskip('cob_icm_controller.ros.scenario_player')
    if not hasattr(lockstep, 'spin_until_idle'):
        pytest.skip('ros.lockstep without spin_until_idle/drain')
    from rclpy.executors import SingleThreadedExecutor

    from cob_icm_controller.bag.recorder import Recorder
    from cob_icm_controller.ros.runtime import QOS
    fake = fake_mod.FakeBaseNode(context=context, external_stepping=True,
                                 overrides={'publish_clock': True, 'real_time_factor': 0.0})
    ctrl = nodes_mod.IcmControllerNode(context=context, overrides={'use_sim_time': True})
    player = player_mod.ScenarioPlayerNode(context=context, overrides={
        'use_sim_time': True, 'scenario': 'random', 'duration': 2.0, 'seed': 3,
        'topic': 'cmd_vel/nav'})
    recorder = Recorder(context, tmp_path / 'run', [], use_sim_time=True)
    for name, type_name in (('cmd_vel/nav', 'geometry_msgs/msg/Twist'),
                            ('wheel_commands', 'trajectory_msgs/msg/JointTrajectory'),
                            ('joint_states', 'sensor_msgs/msg/JointState'),
                            ('icm_state', 'geometry_msgs/msg/Vector3Stamped')):
        recorder.add_topic(name, type_name, QOS)
    recorder.start()
    executors = [SingleThreadedExecutor(context=context) for _ in range(3)]
    main_ex, source_ex, record_ex = executors
    main_ex.add_node(ctrl)
    main_ex.add_node(fake)
    source_ex.add_node(player)
    record_ex.add_node(recorder.node)
    try:
        lockstep.spin_until(main_ex, lambda: player.publisher.get_subscription_count() >= 2
                            and fake.joint_states_pub.get_subscription_count() >= 2, 5.0)
        lockstep.spin_until_idle(record_ex, 5.0)
        driver = lockstep.LockstepDriver(
            fake, [(source_ex, player.settled),
                   (main_ex, lockstep.controller_settled(ctrl, fake))], drain=[record_ex])
        driver.run_until(lambda t: player.finished)
        ctrl.close()                                   # the rest command, as on shutdown
        lockstep.spin_until_idle(record_ex, 1.0)
    finally:
        recorder.close()
        for executor in executors:
            executor.shutdown(timeout_sec=0.1)
        for n in (fake, ctrl, player):
            n.destroy_node()
    assert recorder.counts['/wheel_commands'] > 30
    report = check_run(tmp_path / 'run')
    assert report.cycles >= 40 and report.inputs['/cmd_vel/nav'] >= 40
    assert report.max_difference < 1e-9, report.lines()
    assert report.information['joint_states positions'] < 1e-9
