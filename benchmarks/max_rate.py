"""Highest control rate icm_controller sustains, and its CPU share at 20 Hz.

Run: ./run python benchmarks/max_rate.py [--window S] [--rates 50,100,...]
[--executor events|single] [--cpu-window S] [--parts 1,2,3] [--repeat N]

``--parts`` picks the parts to run (default all three); ``--repeat`` runs part 2 N times
(its figures wobble with the machine's other load: compare within one run).

Part 1, sustained rate (in-process, wall clock, ROS_AUTOMATIC_DISCOVERY_RANGE=OFF):
icm_controller (config/cob3.yaml with rate_hz overridden) and fake_base (config/cob3.yaml,
100 Hz on the node clock) on one executor of the kind ``run_main`` uses (rclpy's
EventsExecutor unless $COB_ICM_EXECUTOR or --executor says ``single``).  After
the controller started and 0.5 s of warm-up, for ``--window`` seconds: cycles run (timer
callbacks), wheel_commands received by fake_base, expected = window x rate_hz, missed =
1 - received / expected; the duration of the controller's cycle callback (a subclass times
``_on_cycle``, nothing else changes); the busy share (cycle callbacks' total time / window)
and the whole process's CPU time / window.  "sustained" = under 1 % missed.

Floor rows: a bare rclpy timer publishing an empty JointTrajectory to a subscriber in the
same process and executor type, at the same rates (what rclpy alone sustains here).

Part 2, CPU share at 20 Hz, one process per node as deployed: ``icm_controller --ros-args
--params-file config/cob3.yaml`` and ``fake_base --ros-args --params-file config/cob3.yaml``
(the console scripts), plus an idle rclpy process (one Node with nothing on it, spun by the
same ``run_main``, so on the same executor) as the floor of any ROS node, on a private
ROS_DOMAIN_ID with
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST.  After the controller logs its start and 1 s more,
utime + stime of each process is read from /proc/<pid>/stat over ``--cpu-window`` s (10).
Part 3, the same in one process: controller + fake base vs fake base alone,
time.process_time over ``--cpu-window`` s each, the difference being the controller's share;
with rclpy's SingleThreadedExecutor (what the nodes used before) and
rclpy.experimental.EventsExecutor (what ``run_main`` uses by default).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
import signal
import subprocess
import sys
import tempfile
import threading
import time

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'OFF')
os.environ.setdefault('ROS_LOG_DIR', tempfile.mkdtemp(prefix='cob_icm_bench_roslog_'))

import numpy as np  # noqa: E402
import rclpy  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.experimental import EventsExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402

from cob_icm_controller.core.config import load_params  # noqa: E402
from cob_icm_controller.ros.controller_node import IcmControllerNode  # noqa: E402
from cob_icm_controller.ros.fake_base_node import FakeBaseNode  # noqa: E402
from cob_icm_controller.ros.runtime import EXECUTORS, QOS, executor_kind, make_executor  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / 'config' / 'cob3.yaml'
CLK_TCK = os.sysconf('SC_CLK_TCK')


class TimedController(IcmControllerNode):
    """icm_controller with its cycle callback timed (perf_counter_ns around it)."""

    def __init__(self, *args, **kwargs) -> None:
        """Build the controller node with empty timing lists."""
        self.cycle_start_ns: list[int] = []
        self.cycle_cost_ns: list[int] = []
        self.recording = False
        super().__init__(*args, **kwargs)

    def _on_cycle(self) -> None:
        t0 = time.perf_counter_ns()
        super()._on_cycle()
        if self.recording:
            self.cycle_start_ns.append(t0)
            self.cycle_cost_ns.append(time.perf_counter_ns() - t0)


def spin_for(executor, seconds: float) -> None:
    """Spin ``executor`` for ``seconds`` of wall time."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=min(0.1, max(end - time.monotonic(), 0.0)))


def spin_until(executor, condition, timeout: float, what: str) -> None:
    """Spin ``executor`` until ``condition()`` holds; fail naming ``what`` after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise RuntimeError(f'{what} not reached within {timeout:g} s')
        executor.spin_once(timeout_sec=0.05)


def sustained(context, rate_hz: float, window: float, kind: str) -> dict:
    """Run controller + fake base at ``rate_hz`` for ``window`` s; return the counts."""
    executor = make_executor(context, kind)
    ctrl = TimedController(context=context, overrides={
        **load_params(CONFIG, 'icm_controller'), 'rate_hz': float(rate_hz)})
    fake = FakeBaseNode(context=context, overrides=load_params(CONFIG, 'fake_base'))
    for node in (ctrl, fake):
        executor.add_node(node)
    try:
        spin_until(executor, lambda: ctrl.started, 10.0, 'controller start')
        spin_for(executor, 0.5)
        received0, cycles0 = fake.commands_received, ctrl.cycles
        cpu0 = time.process_time()
        ctrl.recording = True
        t0 = time.perf_counter()
        spin_for(executor, window)
        wall = time.perf_counter() - t0
        ctrl.recording = False
        cpu = time.process_time() - cpu0
        received, cycles = fake.commands_received - received0, ctrl.cycles - cycles0
    finally:
        executor.shutdown(timeout_sec=0.1)
        for node in (ctrl, fake):
            node.destroy_node()
    cost = np.array(ctrl.cycle_cost_ns) * 1e-3                          # us
    intervals = np.diff(np.array(ctrl.cycle_start_ns)) * 1e-6            # ms
    return {'rate': rate_hz, 'wall': wall, 'expected': wall * rate_hz, 'cycles': cycles,
            'received': received, 'cost': cost, 'intervals': intervals, 'cpu': cpu}


class BareLoop(Node):
    """The floor: a bare rclpy timer publishing an empty JointTrajectory to a subscriber."""

    def __init__(self, context, rate_hz: float) -> None:
        """Publish from a timer at ``rate_hz`` and count what the subscriber receives."""
        super().__init__('bare_loop', context=context, start_parameter_services=False)
        self.cycles = 0
        self.received = 0
        self.pub = self.create_publisher(JointTrajectory, 'bare_commands', QOS)
        self.create_subscription(JointTrajectory, 'bare_commands', self._on_msg, QOS)
        self.create_timer(1.0 / rate_hz, self._on_timer)

    def _on_timer(self) -> None:
        self.cycles += 1
        self.pub.publish(JointTrajectory())

    def _on_msg(self, msg) -> None:
        self.received += 1


def bare(context, rate_hz: float, window: float, kind: str) -> dict:
    """Run the bare timer -> publisher -> subscriber loop at ``rate_hz``."""
    executor = make_executor(context, kind)
    node = BareLoop(context, rate_hz)
    executor.add_node(node)
    try:
        spin_for(executor, 0.5)
        received0, cycles0 = node.received, node.cycles
        cpu0, t0 = time.process_time(), time.perf_counter()
        spin_for(executor, window)
        wall = time.perf_counter() - t0
        cpu = time.process_time() - cpu0
    finally:
        executor.shutdown(timeout_sec=0.1)
        node.destroy_node()
    return {'expected': wall * rate_hz, 'cycles': node.cycles - cycles0,
            'received': node.received - received0, 'cpu': cpu, 'wall': wall}


# ------------------------------------------------------------------ /proc CPU reading
def proc_cpu_s(pid: int) -> float:
    """Return utime + stime (s) of process ``pid`` (all its threads) from /proc/<pid>/stat."""
    with open(f'/proc/{pid}/stat') as f:
        fields = f.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK      # fields 14 and 15 of stat


#: python -c's argv[0] is '-c', which run_main would take for an argument of the node's own
IDLE_NODE = ('import sys; from rclpy.node import Node; '
             'from cob_icm_controller.ros.runtime import run_main; '
             "sys.exit(run_main('idle_node', ['idle_node'] + sys.argv[1:], "
             "lambda c: [Node('idle_node', context=c)]))")


def multiprocess_cpu(window: float, controller: str | None = None,
                     driving: bool = False) -> dict:
    """CPU share (% of one core) of controller, fake_base, idle node as separate processes.

    ``controller`` overrides config/cob3.yaml's controller (paper) for icm_controller; with
    ``driving`` a scenario_player process publishes the random scenario (a new target every
    0.5 s, looped) on cmd_vel, so that the controller drives instead of holding the base at
    rest.
    """
    bindir = Path(sys.executable).parent
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(100 + os.getpid() % 100)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    params = ['--ros-args', '--params-file', str(CONFIG)]
    commands = {
        'icm_controller (20 Hz)': [str(bindir / 'icm_controller'), *params,
                                   *(['-p', f'controller:={controller}'] if controller else [])],
        'fake_base (100 Hz)': [str(bindir / 'fake_base'), *params],
        'idle rclpy node': [sys.executable, '-c', IDLE_NODE],
    }
    if driving:
        commands['scenario_player (20 Hz)'] = [
            str(bindir / 'scenario_player'), '--ros-args', '-p', 'scenario:=random',
            '-p', 'loop:=true']
    procs = {name: subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE,
                                    stderr=subprocess.STDOUT, text=True, cwd=REPO)
             for name, cmd in commands.items()}
    started = threading.Event()
    logs: dict[str, list[str]] = {name: [] for name in procs}

    def reader(name, stream):
        for line in stream:
            logs[name].append(line.rstrip())
            if 'started from the measured wheel states' in line:
                started.set()

    for name, proc in procs.items():
        threading.Thread(target=reader, args=(name, proc.stdout), daemon=True).start()
    try:
        if not started.wait(20.0):
            raise RuntimeError('icm_controller did not start: '
                               + ' | '.join(logs['icm_controller (20 Hz)'][-5:]))
        time.sleep(1.0)
        before = {name: proc_cpu_s(p.pid) for name, p in procs.items()}
        t0 = time.perf_counter()
        time.sleep(window)
        wall = time.perf_counter() - t0
        after = {name: proc_cpu_s(p.pid) for name, p in procs.items()}
        for name, p in procs.items():
            if p.poll() is not None:
                raise RuntimeError(f'{name} exited early: ' + ' | '.join(logs[name][-5:]))
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in procs.values():
            try:
                p.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
    return {name: (after[name] - before[name]) / wall * 100.0 for name in procs}, wall


def inprocess_cpu(context, window: float, executor_type) -> tuple[float, float]:
    """process_time share (% of a core): controller 20 Hz + fake base, and fake base alone."""
    shares = []
    for with_controller in (True, False):
        executor = executor_type(context=context)
        fake = FakeBaseNode(context=context, overrides=load_params(CONFIG, 'fake_base'))
        nodes = [fake]
        if with_controller:
            ctrl = IcmControllerNode(context=context,
                                     overrides=load_params(CONFIG, 'icm_controller'))
            nodes.append(ctrl)
        for node in nodes:
            executor.add_node(node)
        try:
            if with_controller:
                spin_until(executor, lambda: ctrl.started, 10.0, 'controller start')
            spin_for(executor, 1.0)
            c0, t0 = time.process_time(), time.perf_counter()
            spin_for(executor, window)
            shares.append((time.process_time() - c0) / (time.perf_counter() - t0) * 100.0)
        finally:
            executor.shutdown(timeout_sec=0.1)
            for node in nodes:
                node.destroy_node()
    return shares[0], shares[1]


def main() -> None:
    """Measure and print the tables."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--window', type=float, default=3.0, help='s per rate')
    parser.add_argument('--rates', default='50,100,200,300,500,1000')
    parser.add_argument('--cpu-window', type=float, default=10.0)
    parser.add_argument('--executor', choices=list(EXECUTORS), default=None,
                        help="default: run_main's ($COB_ICM_EXECUTOR, else events)")
    parser.add_argument('--parts', default='1,2,3',
                        help='parts to run, e.g. 2 (CPU share of the processes only)')
    parser.add_argument('--repeat', type=int, default=1, help='runs of part 2')
    parser.add_argument('--controller', choices=('paper', 'direct', 'sphere'), default=None,
                        help="part 2's icm_controller core (default: config/cob3.yaml's)")
    parser.add_argument('--driving', action='store_true',
                        help='part 2 with a scenario_player driving the random scenario')
    args = parser.parse_args()
    parts = {int(p) for p in args.parts.split(',')}
    rates = [float(r) for r in args.rates.split(',')]
    kind = executor_kind(args.executor)
    os.environ['COB_ICM_EXECUTOR'] = kind            # the processes of part 2 too
    print(f'load average before the run: {os.getloadavg()[0]:.2f} ({os.cpu_count()} CPUs); '
          f'executor: {EXECUTORS[kind].__name__} ({kind})')

    results = floors = inproc = None
    if parts & {1, 3}:
        context = Context()
        rclpy.init(args=[], context=context)
        try:
            if 1 in parts:
                results = [sustained(context, rate, args.window, kind) for rate in rates]
                floors = [bare(context, rate, args.window, kind) for rate in rates]
            if 3 in parts:
                inproc = {kind.__name__: inprocess_cpu(context, args.cpu_window, kind)
                          for kind in (SingleThreadedExecutor, EventsExecutor)}
        finally:
            rclpy.try_shutdown(context=context)
    multis = [multiprocess_cpu(args.cpu_window, args.controller, args.driving)
              for _ in range(args.repeat)] \
        if 2 in parts else []

    if results is not None:
        print_sustained(results, floors, rates, args.window, kind)
    for multi, multi_wall in multis:
        print()
        print(f'CPU share at 20 Hz, % of one core, separate processes (/proc/<pid>/stat, '
              f'{multi_wall:.1f} s; controller {args.controller or "from config/cob3.yaml"}, '
              f'{"driving the random scenario" if args.driving else "base at rest"}):')
        for name, share in multi.items():
            print(f'  {name:<28}{share:>6.2f} %')
        own = multi['icm_controller (20 Hz)'] - multi['idle rclpy node']
        print(f'  {"controller - idle node":<28}{own:>6.2f} %')
    if inproc is not None:
        print(f'CPU share at 20 Hz, % of one core, one process (time.process_time, '
              f'{args.cpu_window:g} s each):')
        print(f'  {"executor":<28}{"controller + fake base":>24}{"fake base alone":>17}'
              f'{"difference (controller)":>25}')
        for name, (both, fake) in inproc.items():
            print(f'  {name:<28}{both:>22.2f} %{fake:>15.2f} %{both - fake:>23.2f} %')


def print_sustained(results, floors, rates, window, kind) -> None:
    """Print part 1's table."""
    print()
    print(f'Sustained rate: controller + fake base (100 Hz), one {EXECUTORS[kind].__name__}, '
          f'{window:g} s per rate')
    print(f'{"rate Hz":>8}{"expected":>10}{"cycles":>8}{"received":>10}{"missed %":>10}'
          f'{"cycle med us":>14}{"cycle p99 us":>14}{"interval p99 ms":>17}'
          f'{"busy %":>8}{"proc CPU %":>12}  {"<1 % missed":>11}')
    best = None
    for r in results:
        missed = max(0.0, 1.0 - r['received'] / r['expected']) * 100.0
        busy = r['cost'].sum() * 1e-6 / r['wall'] * 100.0
        ok = missed < 1.0
        if ok and (best is None or r['rate'] > best):
            best = r['rate']
        print(f'{r["rate"]:>8g}{r["expected"]:>10.0f}{r["cycles"]:>8d}{r["received"]:>10d}'
              f'{missed:>10.2f}{np.median(r["cost"]):>14.0f}{np.percentile(r["cost"], 99):>14.0f}'
              f'{np.percentile(r["intervals"], 99):>17.3f}{busy:>8.1f}'
              f'{r["cpu"] / r["wall"] * 100.0:>12.1f}  {"yes" if ok else "NO":>11}')
    print(f'{"floor":>8}  bare rclpy timer -> publish -> subscriber, same executor type:')
    for rate, f in zip(rates, floors):
        missed = max(0.0, 1.0 - f['received'] / f['expected']) * 100.0
        print(f'{rate:>8g}{f["expected"]:>10.0f}{f["cycles"]:>8d}{f["received"]:>10d}'
              f'{missed:>10.2f}{"":>14}{"":>14}{"":>17}{"":>8}'
              f'{f["cpu"] / f["wall"] * 100.0:>12.1f}  {"yes" if missed < 1.0 else "NO":>11}')
    print(f'highest rate tried with under 1 % missed: {best:g} Hz' if best else
          'no rate tried had under 1 % missed')


if __name__ == '__main__':
    main()
