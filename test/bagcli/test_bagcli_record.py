"""Recorder and ``cob-icm record``: live topics into bags that independent readers accept."""

from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess
import sys
import time

import pytest

from bagcli_testlib import REPO_ROOT, spin_until, twist
from cob_icm_controller.bag import BagError, BagReader
from cob_icm_controller.bag.recorder import Recorder
from cob_icm_controller.cli import main


def _rosbags_messages(bag: Path) -> dict[str, list]:
    """Return {topic: [(log time, message)]} read by rosbags (an independent reader)."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    out: dict[str, list] = {}
    with Reader(bag) as reader:
        for connection in reader.connections:
            out.setdefault(connection.topic, [])
        for connection, timestamp, raw in reader.messages():
            out[connection.topic].append(
                (timestamp, store.deserialize_cdr(raw, connection.msgtype)))
    return out


def _reliability(bag: Path, topic: str) -> list[str]:
    """Return the reliability of each offered QoS profile rosbags reads for a topic."""
    from rosbags.rosbag2 import Reader
    with Reader(bag) as reader:
        for connection in reader.connections:
            if connection.topic == topic:
                return [q.reliability.name for q in connection.ext.offered_qos_profiles]
    raise AssertionError(f'{topic} not in {bag}')


def test_records_discovered_topics_with_adapted_qos(context, executor, node, tmp_path):
    """Three topics (one best effort) recorded; rosbags reads the same counts and values."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String
    cmd = node.create_publisher(type(twist(0, 0, 0)), 'cmd_vel', 10)
    joints = node.create_publisher(JointState, 'joint_states', 10)
    chatter = node.create_publisher(
        String, 'chatter', QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
    bag = tmp_path / 'bag'
    recorder = Recorder(context, bag, ['cmd_vel', 'joint_states', '/chatter'])
    executor.add_node(recorder.node)
    recorder.start()
    assert recorder.topics == {'/cmd_vel': 'geometry_msgs/msg/Twist',
                               '/joint_states': 'sensor_msgs/msg/JointState',
                               '/chatter': 'std_msgs/msg/String'}
    assert spin_until(executor, lambda: all(p.get_subscription_count() == 1
                                            for p in (cmd, joints, chatter)))
    for i in range(5):
        cmd.publish(twist(0.1 * i, -0.2 * i, 1.5 + i))
        joints.publish(JointState(name=['a', 'b'], position=[float(i), -1.0],
                                  velocity=[0.5, float(i) * 2]))
        chatter.publish(String(data=f'hello {i}'))
    assert spin_until(executor, lambda: recorder.message_count == 15), recorder.counts
    recorder.close()
    assert recorder.counts == {'/cmd_vel': 5, '/joint_states': 5, '/chatter': 5}

    read = _rosbags_messages(bag)
    assert {k: len(v) for k, v in read.items()} == recorder.counts
    assert [m.linear.x for _, m in read['/cmd_vel']] == pytest.approx([0.1 * i for i in range(5)])
    assert [m.angular.z for _, m in read['/cmd_vel']] == [1.5 + i for i in range(5)]
    expected = [[0.5, 2.0 * i] for i in range(5)]
    assert [list(m.velocity) for _, m in read['/joint_states']] == expected
    assert [m.data for _, m in read['/chatter']] == [f'hello {i}' for i in range(5)]
    times = [t for topic in read.values() for t, _ in topic]
    wall = time.time_ns()
    assert all(0 < wall - t < 60e9 for t in times)            # node clock: system time
    assert _reliability(bag, '/chatter') == ['BEST_EFFORT']   # the publisher's offer
    assert _reliability(bag, '/cmd_vel') == ['RELIABLE']


def test_all_topics_picks_up_late_publishers(context, executor, node, tmp_path):
    """topics=None records a topic that appears after start, found by periodic discovery."""
    from std_msgs.msg import Float64
    recorder = Recorder(context, tmp_path / 'bag', None, discovery_period=0.05)
    executor.add_node(recorder.node)
    recorder.start()
    assert '/late' not in recorder.topics
    late = node.create_publisher(Float64, 'late', 10)
    assert spin_until(executor, lambda: late.get_subscription_count() == 1)
    for i in range(3):
        late.publish(Float64(data=float(i)))
    assert spin_until(executor, lambda: recorder.counts.get('/late') == 3)
    recorder.close()
    with BagReader(tmp_path / 'bag') as reader:
        assert [m.data for _, _, _, _, m in reader.decoded('/late')] == [0.0, 1.0, 2.0]


def test_pre_declared_topic_on_simulated_time(context, executor, node, tmp_path):
    """add_topic subscribes before any publisher; log times come from /clock; on_message."""
    from builtin_interfaces.msg import Time
    from geometry_msgs.msg import Twist
    from rclpy.qos import QoSProfile
    from rclpy.serialization import deserialize_message
    from rosgraph_msgs.msg import Clock
    seen: list[tuple[str, float, int]] = []
    recorder = Recorder(context, tmp_path / 'bag', [], use_sim_time=True,
                        on_message=lambda topic, data, log_ns: seen.append(
                            (topic, deserialize_message(data, Twist).linear.x, log_ns)))
    recorder.add_topic('cmd_vel/joy', Twist, QoSProfile(depth=10))
    recorder.add_topic('cmd_vel/joy', 'geometry_msgs/Twist')        # again: a no-op
    with pytest.raises(BagError, match='recorded as geometry_msgs/msg/Twist'):
        recorder.add_topic('cmd_vel/joy', 'std_msgs/msg/String')
    executor.add_node(recorder.node)
    recorder.start()
    clock = node.create_publisher(Clock, '/clock', 10)
    cmd = node.create_publisher(type(twist(0, 0, 0)), 'cmd_vel/joy', 10)
    assert spin_until(executor, lambda: clock.get_subscription_count() >= 1
                      and cmd.get_subscription_count() == 1)
    clock.publish(Clock(clock=Time(sec=42, nanosec=5)))
    recorder_clock = recorder.node.get_clock()
    assert spin_until(executor, lambda: recorder_clock.now().nanoseconds == 42_000_000_005)
    before = time.time_ns()
    cmd.publish(twist(0.3, 0.0, 0.0))
    assert spin_until(executor, lambda: recorder.message_count == 1)
    recorder.close()
    with BagReader(tmp_path / 'bag') as reader:
        [(topic, _, log_ns, publish_ns, msg)] = list(reader.decoded())
    assert topic == '/cmd_vel/joy' and msg.linear.x == 0.3
    assert log_ns == 42_000_000_005                         # simulated time
    assert seen == [('/cmd_vel/joy', 0.3, 42_000_000_005)]
    assert before <= publish_ns <= time.time_ns()           # the middleware's source stamp


def test_recorder_refuses_existing_output(context, tmp_path):
    """An existing output path: BagError, nothing created, no node left behind."""
    (tmp_path / 'bag').mkdir()
    with pytest.raises(BagError, match='already exists'):
        Recorder(context, tmp_path / 'bag', ['x'])
    assert list((tmp_path / 'bag').iterdir()) == []


def test_record_command_errors_are_one_line(tmp_path, capsys):
    """Existing output, unwritable parent, no topics: one line on stderr, status 1."""
    (tmp_path / 'exists').mkdir()
    locked = tmp_path / 'locked'
    locked.mkdir()
    locked.chmod(0o500)
    cases = [['record', '-o', str(tmp_path / 'exists'), 'cmd_vel'],
             ['record', '-o', str(tmp_path / 'new')]]
    if os.geteuid() != 0:   # root writes anywhere
        cases.append(['record', '-o', str(locked / 'bag'), 'cmd_vel'])
    for argv in cases:
        assert main(argv) == 1
        err = capsys.readouterr().err
        assert err.count('\n') == 1 and err.startswith('cob-icm record: error:'), err
    assert not (tmp_path / 'new').exists()


def _namespace(tmp_path: Path) -> str:
    """Return a namespace of this test alone (its topics meet no other test's)."""
    return f'/bagcli_{os.getpid()}_{abs(hash(tmp_path.name)) % 10**8}'


def _start_recorder(env: dict, bag: Path, ns: str) -> subprocess.Popen:
    """Start ``record -o BAG cmd_vel`` in its own process, in namespace ``ns``."""
    return subprocess.Popen(
        [sys.executable, '-m', 'cob_icm_controller.cli', 'record', '-o', str(bag),
         'cmd_vel', '--ros-args', '-r', f'__ns:={ns}'],
        env=env, cwd=str(REPO_ROOT), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True)


def _publish_to_child(node, count: int) -> None:
    """Publish ``count`` Twists on the child's cmd_vel once it subscribed; wait for the acks.

    The publisher is transient local: the recorder, adapting to the offer, asks for the
    history too, so that nothing is lost while its side of the match completes (a volatile
    reader misses what comes before it has seen the writer, in any recorder).
    """
    from rclpy.duration import Duration
    from rclpy.qos import DurabilityPolicy, QoSProfile
    publisher = node.create_publisher(
        type(twist(0, 0, 0)), 'cmd_vel',
        QoSProfile(depth=100, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    deadline = time.monotonic() + 10.0
    while publisher.get_subscription_count() == 0:
        assert time.monotonic() < deadline, 'the recorder never subscribed'
        time.sleep(0.01)
    for i in range(count):
        publisher.publish(twist(float(i), 0.5, -0.25 * i))
    assert publisher.wait_for_all_acked(Duration(seconds=10.0))


@pytest.mark.multiprocess
def test_record_process_finishes_bag_on_sigint(loopback_context, isolated_env, tmp_path):
    """SIGINT: the child drains and closes the bag, prints the counts; rosbags reads it."""
    from rclpy.node import Node
    bag = tmp_path / 'bag'
    ns = _namespace(tmp_path)
    child = _start_recorder(isolated_env, bag, ns)
    node = Node('bagcli_publisher', context=loopback_context, namespace=ns)
    try:
        _publish_to_child(node, 20)
        child.send_signal(signal.SIGINT)
        out, err = child.communicate(timeout=15)
    finally:
        node.destroy_node()
        if child.poll() is None:
            child.kill()
            child.communicate()
    assert child.returncode == 0, err
    assert 'Traceback' not in err
    topic = f'{ns}/cmd_vel'
    assert topic in out and ' 20 ' in out, out
    assert (bag / 'metadata.yaml').is_file()
    assert 'durability: transient_local' in (bag / 'metadata.yaml').read_text()
    read = _rosbags_messages(bag)
    assert [m.linear.x for _, m in read[topic]] == [float(i) for i in range(20)]
    assert [m.angular.z for _, m in read[topic]] == [-0.25 * i for i in range(20)]


@pytest.mark.multiprocess
def test_record_process_killed_keeps_flushed_messages(loopback_context, isolated_env, tmp_path):
    """SIGKILL: what the flush timer handed to the OS stays readable (no summary, recovered)."""
    from rclpy.node import Node
    bag = tmp_path / 'bag'
    ns = _namespace(tmp_path)
    child = _start_recorder(isolated_env, bag, ns)
    node = Node('bagcli_publisher', context=loopback_context, namespace=ns)
    mcap = bag / 'bag_0.mcap'

    def readable() -> int:
        try:
            return BagReader(mcap).message_count
        except BagError:
            return -1

    try:
        _publish_to_child(node, 10)
        deadline = time.monotonic() + 5.0          # the recorder flushes every second
        while readable() < 10:
            assert time.monotonic() < deadline, 'the recording was never flushed'
            time.sleep(0.05)
        child.kill()
        child.wait(timeout=10)
    finally:
        node.destroy_node()
        if child.poll() is None:
            child.kill()
        child.communicate()
    assert not (bag / 'metadata.yaml').exists()
    reader = BagReader(bag)
    assert reader.recovered
    messages = [m for _, _, _, _, m in reader.decoded()]
    assert [m.linear.x for m in messages] == [float(i) for i in range(10)]


def test_a_closed_terminal_stops_a_bag_command_as_ctrl_c_does_unless_under_nohup():
    """SIGHUP asks record and replay to stop (the bag is finished); ignored, it stays so."""
    from cob_icm_controller.cli.bag import _StopSignals
    before = signal.getsignal(signal.SIGHUP)
    with _StopSignals() as stop:
        os.kill(os.getpid(), signal.SIGHUP)
        assert stop.requested
    assert signal.getsignal(signal.SIGHUP) is before
    signal.signal(signal.SIGHUP, signal.SIG_IGN)
    try:
        with _StopSignals() as stop:
            os.kill(os.getpid(), signal.SIGHUP)
            assert not stop.requested
        assert signal.getsignal(signal.SIGHUP) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGHUP, before)


def _controlling_terminal() -> None:
    """In the child, after setsid: make its stdin (the pty) its controlling terminal."""
    import fcntl
    import termios
    fcntl.ioctl(0, termios.TIOCSCTTY, 0)


@pytest.mark.multiprocess
def test_record_on_a_terminal_that_closes_finishes_the_bag_and_exits_0(
        loopback_context, isolated_env, tmp_path):
    """``cob-icm record`` in a terminal that closes (SIGHUP, then EIO on every write to it):
    the bag is finished and the exit status is 0, as for Ctrl-C; the summary has nowhere
    to go and is left out.
    """
    import pty
    import select

    from rclpy.node import Node
    bag = tmp_path / 'bag'
    ns = _namespace(tmp_path)
    master, slave = pty.openpty()
    child = subprocess.Popen(
        [sys.executable, '-m', 'cob_icm_controller.cli', 'record', '-o', str(bag),
         'cmd_vel', '--ros-args', '-r', f'__ns:={ns}'],
        env=isolated_env, cwd=str(REPO_ROOT), stdin=slave, stdout=slave, stderr=slave,
        start_new_session=True, preexec_fn=_controlling_terminal)
    os.close(slave)
    node = Node('bagcli_publisher', context=loopback_context, namespace=ns)
    try:
        seen = b''
        deadline = time.monotonic() + 30.0
        while b'recording' not in seen:
            assert time.monotonic() < deadline, seen
            if select.select([master], [], [], 0.1)[0]:
                seen += os.read(master, 4096)
        _publish_to_child(node, 5)
        os.close(master)                                    # the terminal goes away
        master = None
        status = child.wait(timeout=15)
    finally:
        node.destroy_node()
        if master is not None:
            os.close(master)
        if child.poll() is None:
            child.kill()
            child.wait()
    assert (bag / 'metadata.yaml').is_file()
    assert [m.linear.x for _, m in _rosbags_messages(bag)[f'{ns}/cmd_vel']] == [
        float(i) for i in range(5)]
    assert status == 0
