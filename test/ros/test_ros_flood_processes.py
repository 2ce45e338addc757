"""A flood from separate processes: Twist at kHz rates on every input of an icm_controller
process (its console script, with a fake_base process for its wheel states).  The controller
keeps its control rate and stays up.  Own ROS_DOMAIN_ID, discovery on localhost only.

The in-process flood is in test_ros_bad_input.py; here the messages cross process
boundaries, through the middleware, as they would from real drivers and planners.

Both executors the nodes can spin on are tried ($COB_ICM_EXECUTOR).  On rclpy's
EventsExecutor (the default) every arriving message is queued as an event ahead of the
timer's, so without run_main's TimerKeeper a flood like this one (four topics at 2.5 kHz)
stalls the controller's cycles.
"""

from __future__ import annotations

from pathlib import Path
import signal
import subprocess
import sys
import time

import pytest
from trajectory_msgs.msg import JointTrajectory

from cob_icm_controller.ros import convert
from ros_testlib import CONFIG, cob3, domain_tap, output, wait_for

pytestmark = pytest.mark.multiprocess
BIN = Path(sys.executable).parent
FLOOD_S = 3.0
FLOOD_HZ = 2500.0                     # per topic; two topics per process: 5 kHz a process

START_DELAY_S = 3.5                   # the floods start together, this long after launch

#: a flooding publisher: once its topics have a subscriber, from the given start time (system
#: time, ns) Twist on the topics at the given rate for the given time; prints
#: "<start ns> <end ns> <messages>" (system time) on stdout
FLOOD = '''
import sys, time
import rclpy
from rclpy.context import Context
from geometry_msgs.msg import Twist
from cob_icm_controller.ros.runtime import QOS

topics, rate, seconds, vx = sys.argv[1].split(','), float(sys.argv[2]), float(sys.argv[3]), \\
    float(sys.argv[4])
start_at = int(sys.argv[6])
ctx = Context()
rclpy.init(args=[], context=ctx)
node = rclpy.create_node(f'flood_{sys.argv[5]}', context=ctx, start_parameter_services=False)
pubs = [node.create_publisher(Twist, topic, QOS) for topic in topics]
deadline = time.monotonic() + 30.0
while not all(p.get_subscription_count() for p in pubs):
    if time.monotonic() > deadline:
        sys.exit('the controller did not subscribe within 30 s')
    time.sleep(0.01)
msg = Twist()
msg.linear.x = vx
time.sleep(max(0.0, (start_at - time.time_ns()) * 1e-9))
n = 0
start = time.time_ns()
t0 = time.monotonic()
while True:
    elapsed = time.monotonic() - t0
    if elapsed >= seconds:
        break
    due = int(elapsed * rate) + 1
    while n < due:
        for p in pubs:
            p.publish(msg)
        n += 1
    time.sleep(0.0002)
end = time.time_ns()
print(start, end, n * len(pubs), flush=True)
node.destroy_node()
rclpy.try_shutdown(context=ctx)
'''


@pytest.fixture
def local(domain):
    """Yield (executor, tap) of this process on the test's domain (no Twist subscription)."""
    with domain_tap(domain, {'wheel_commands': JointTrajectory}) as (_, executor, tap):
        yield executor, tap


@pytest.mark.parametrize('executor_kind', ['single', 'events'])
def test_controller_process_keeps_its_rate_under_a_kilohertz_flood_from_two_processes(
        executor_kind, local, processes, monkeypatch):
    executor, tap = local
    monkeypatch.setenv('COB_ICM_EXECUTOR', executor_kind)      # for the started processes
    rate_hz = float(cob3('icm_controller')['rate_hz'])
    sources = list(cob3('icm_controller')['sources'])
    assert len(sources) == 4
    controller = processes('icm_controller', '--ros-args', '--params-file', str(CONFIG))
    fake = processes('fake_base', '--ros-args', '--params-file', str(CONFIG))
    got = tap.got['wheel_commands']
    wait_for(executor, lambda: len(got) >= 10, timeout=30.0, what='wheel_commands flowing')

    # two processes, each flooding two of the four inputs (every input, the highest-priority
    # one with the largest speed: the controller follows it)
    start_at = time.time_ns() + int(START_DELAY_S * 1e9)
    floods = [processes(sys.executable, '-c', FLOOD, ','.join(topics), str(FLOOD_HZ),
                        str(FLOOD_S), str(vx), str(k), str(start_at), stdout=subprocess.PIPE)
              for k, (topics, vx) in enumerate([(sources[:2], 0.3), (sources[2:], 0.1)])]
    wait_for(executor, lambda: all(f.poll() is not None for f in floods),
             timeout=START_DELAY_S + FLOOD_S + 40.0, what='the floods to end')
    reports = []
    for flood in floods:
        out = flood.stdout.read().decode()
        assert flood.returncode == 0, output(flood) + out
        start, end, sent = (int(v) for v in out.split())
        reports.append((start, end, sent))
        # the flood was one: kilohertz, through the middleware (a generous bound on the
        # publisher's own rate; it aims at 2 x FLOOD_HZ)
        assert sent / ((end - start) * 1e-9) > 1000.0, f'flood at {sent / FLOOD_S:.0f} Hz'
    window_start = max(r[0] for r in reports)
    window_end = min(r[1] for r in reports)
    window = (window_end - window_start) * 1e-9
    assert window > 0.5 * FLOOD_S

    # the controller's cycles while both floods ran, by the commands' own stamps
    wait_for(executor, lambda: convert.stamp_ns(got[-1].header.stamp) > window_end + 2e8,
             timeout=10.0, what='wheel_commands after the floods')
    during = [m for m in got if window_start <= convert.stamp_ns(m.header.stamp) < window_end]
    expected = rate_hz * window
    assert 0.5 * expected <= len(during) <= 1.5 * expected + 2, \
        f'{len(during)} wheel_commands in {window:.2f} s of flood at {rate_hz:g} Hz'
    # never two cycles for one: no command closer than half a period to the one before
    stamps = [convert.stamp_ns(m.header.stamp) for m in during]
    gaps = [b - a for a, b in zip(stamps, stamps[1:])]
    assert min(gaps) >= 0.5e9 / rate_hz, f'two cycles {min(gaps) * 1e-6:.3f} ms apart'
    # it followed the flood (the base was commanded to move) ...
    assert any(max(abs(v) for v in m.points[0].velocities) > 0.0 for m in during)
    # ... and stays up and keeps publishing after it
    assert controller.poll() is None, output(controller)
    n = len(got)
    wait_for(executor, lambda: len(got) >= n + 5, timeout=10.0, what='more wheel_commands')
    for proc in (controller, fake):
        proc.send_signal(signal.SIGINT)
        wait_for(executor, lambda: proc.poll() is not None, 10.0, f'{proc.args[0]} to exit')
        assert proc.returncode == 0, output(proc)
        assert 'Traceback' not in output(proc)
