"""End-to-end latency Twist -> wheel_commands of icm_controller, and its timer jitter.

Run: ./run python benchmarks/latency.py [--steps-20 N] [--steps-200 N]
[--executor events|single]

Everything runs in one process on an executor of the kind ``run_main`` uses (rclpy's
EventsExecutor unless $COB_ICM_EXECUTOR or --executor says ``single``: the
SingleThreadedExecutor), on the wall clock in real time (no simulated time), with
ROS_AUTOMATIC_DISCOVERY_RANGE=OFF: icm_controller (config/cob3.yaml, rate_hz overridden to
20 and to 200), fake_base (config/cob3.yaml, 100 Hz on the node clock) and a probe node.

Latency.  The probe publishes step changes of the commanded Twist on ``cmd_vel/joy``,
alternating v_x between 0.30 and 0.35 m/s (pure translation: phi and theta stay, only rho
changes).  The controller's rho loop moves rho towards the new target in the first cycle
that sees it, and rho approaches its target monotonically (no overshoot), so the first
``wheel_commands`` message whose summed drive-joint velocity moves in the direction of the
step (by more than 1e-6 rad/s against the previous message) is the first one reflecting
it.  Latency = its receive time - the publish time (time.perf_counter_ns, same process).
Each step is published from a one-shot timer armed a random U(0, 1) control period after
the previous event, so its phase relative to the control timer is random and the latency
is expected to be roughly uniform over one period plus the processing overhead; the phase
quartile counts printed below check this.

Floor.  In the same run, same executor and process, the probe also sends a bare
Twist publisher -> subscriber hop (topic ``latency_floor``, the same QoS) before every step,
at a random moment too, while the controller and fake base run ("loaded"); and once before
the controller nodes exist, with only the probe in the executor ("idle").  Each phase
(idle floor, 20 Hz, 200 Hz) has an executor of its own, of the same kind.

Split.  The controller's Twist callback is wrapped (an instance attribute: one
time.time_ns() per Twist, then the node's own callback) to split each latency into the Twist
hop, the wait for the cycle that reflected it (its header stamp) and that cycle plus the
wheel_commands hop; "reflected one cycle late" counts steps whose first cycle after the
Twist callback did not show them (a check of the detection: it should be 0).

Jitter.  The intervals between consecutive wheel_commands, by receive time and by header
stamp (the controller's clock at the start of its cycle), over the whole latency run.

Prints median / p99 / max of each, and the ratios to one control period.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
import random
import tempfile
import time

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'OFF')
os.environ.setdefault('ROS_LOG_DIR', tempfile.mkdtemp(prefix='cob_icm_bench_roslog_'))

from geometry_msgs.msg import Twist  # noqa: E402
import numpy as np  # noqa: E402
import rclpy  # noqa: E402
from rclpy.clock import Clock, ClockType  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.node import Node  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402

from cob_icm_controller.core.config import load_params  # noqa: E402
from cob_icm_controller.ros import convert  # noqa: E402
from cob_icm_controller.ros.controller_node import IcmControllerNode  # noqa: E402
from cob_icm_controller.ros.fake_base_node import FakeBaseNode  # noqa: E402
from cob_icm_controller.ros.runtime import EXECUTORS, QOS, executor_kind, make_executor  # noqa: E402

CONFIG = Path(__file__).resolve().parents[1] / 'config' / 'cob3.yaml'
SPEEDS = (0.30, 0.35)           # m/s, alternating step targets
THRESHOLD = 1e-6                # rad/s change of the summed drive velocities
STEADY = Clock(clock_type=ClockType.STEADY_TIME)


class Probe(Node):
    """Publishes Twist steps and floor hops from a one-shot timer, watches wheel_commands."""

    def __init__(self, context, name: str, period: float | None, steps: int,
                 rng: random.Random) -> None:
        """``period`` None: floor hops only (no controller), ``steps`` of them."""
        super().__init__(name, context=context, start_parameter_services=False)
        self.period = period
        self.steps = steps
        self.rng = rng
        self.twist_pub = self.create_publisher(Twist, 'cmd_vel/joy', QOS)
        self.floor_pub = self.create_publisher(Twist, 'latency_floor', QOS)
        self.create_subscription(Twist, 'latency_floor', self._on_floor, QOS)
        self.create_subscription(JointTrajectory, 'wheel_commands', self._on_command, QOS)
        self.timer = self.create_timer(1.0, self._on_timer, clock=STEADY)
        self.timer.cancel()
        self.action = None
        # results
        self.floor_ns: list[int] = []
        self.latency_ns: list[int] = []
        self.phase: list[float] = []
        self.recv_ns: list[int] = []
        self.stamp_ns: list[int] = []
        self.noise_events = 0
        self.split: list[tuple[int, int, int, int]] = []   # hop, wait, cycle+hop, skipped
        self.twist_cb_ns: int | None = None                # set by the controller wrapper
        # state
        self.level = 0                   # index into SPEEDS of the commanded speed
        self.pending_ns: int | None = None
        self.pending_dir = 0
        self.floor_sent_ns: int | None = None
        self.last_sum: float | None = None
        self.last_recv_ns: int | None = None
        self.last_stamp: int | None = None
        self.pending_wall_ns = 0
        self.recording = False
        self.counting_noise = False
        self.done = False

    # ------------------------------------------------------------------ one-shot timer
    def arm(self, delay_s: float, action) -> None:
        """Call ``action`` once, ``delay_s`` from now (steady clock)."""
        self.action = action
        self.timer.timer_period_ns = max(int(delay_s * 1e9), 1)
        self.timer.reset()

    def _on_timer(self) -> None:
        self.timer.cancel()
        action, self.action = self.action, None
        if action is not None:
            action()

    def random_delay(self) -> float:
        """U(0, 1) control period (U(0, 1 ms) for the idle floor)."""
        return self.rng.random() * (self.period if self.period else 1e-3)

    # ------------------------------------------------------------------------ floor
    def send_floor(self) -> None:
        """Publish one floor hop; the next event is armed when it arrives."""
        msg = Twist()
        self.floor_sent_ns = time.perf_counter_ns()
        self.floor_pub.publish(msg)

    def _on_floor(self, msg: Twist) -> None:
        t = time.perf_counter_ns()
        if self.floor_sent_ns is None:
            return
        self.floor_ns.append(t - self.floor_sent_ns)
        self.floor_sent_ns = None
        if self.period is None:                      # idle floor: hops only
            if len(self.floor_ns) >= self.steps:
                self.done = True
            else:
                self.arm(self.random_delay(), self.send_floor)
        else:
            self.arm(self.random_delay(), self.send_step)

    # ------------------------------------------------------------------------- steps
    def hold(self) -> None:
        """Publish the current speed again (keeps the source fresh while settling)."""
        self.twist_pub.publish(convert.twist_msg((SPEEDS[self.level], 0.0, 0.0)))

    def send_step(self) -> None:
        """Publish the other speed; remember when and in which direction."""
        self.level ^= 1
        self.pending_dir = 1 if self.level == 1 else -1
        msg = convert.twist_msg((SPEEDS[self.level], 0.0, 0.0))
        t = time.perf_counter_ns()
        self.pending_ns = t
        self.pending_wall_ns = time.time_ns()
        self.twist_cb_ns = None
        if self.last_recv_ns is not None and self.period:
            self.phase.append(((t - self.last_recv_ns) * 1e-9 / self.period) % 1.0)
        self.twist_pub.publish(msg)

    def start_steps(self) -> None:
        """Begin the step sequence (floor hop, step, detection, floor hop, ...)."""
        self.recording = True
        self.arm(self.random_delay(), self.send_floor)

    def _on_command(self, msg: JointTrajectory) -> None:
        t = time.perf_counter_ns()
        t_wall = time.time_ns()
        n = len(msg.joint_names) // 2
        total = float(sum(msg.points[0].velocities[n:]))
        if self.recording:
            self.recv_ns.append(t)
            self.stamp_ns.append(convert.stamp_ns(msg.header.stamp))
        previous, self.last_sum = self.last_sum, total
        previous_stamp = self.last_stamp
        self.last_stamp = stamp = convert.stamp_ns(msg.header.stamp)
        self.last_recv_ns = t
        if previous is None:
            return
        change = total - previous
        if self.counting_noise and abs(change) > THRESHOLD:
            self.noise_events += 1
        if self.pending_ns is not None and self.pending_dir * change > THRESHOLD:
            self.latency_ns.append(t - self.pending_ns)
            if self.twist_cb_ns is not None:
                # publish -> controller's Twist callback (wall clock) -> start of the cycle
                # that reflected it (header stamp) -> its receipt here; skipped: a cycle
                # started after the Twist callback and did not show the step
                skipped = int(previous_stamp is not None
                              and previous_stamp > self.twist_cb_ns)
                self.split.append((self.twist_cb_ns - self.pending_wall_ns,
                                   stamp - self.twist_cb_ns, t_wall - stamp, skipped))
            self.pending_ns = None
            if len(self.latency_ns) >= self.steps:
                self.done = True
                self.recording = False
            else:
                self.arm(self.random_delay(), self.send_floor)


def spin_until(executor, condition, timeout: float, what: str, each=None) -> None:
    """Spin until ``condition()``; RuntimeError after ``timeout`` s wall."""
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise RuntimeError(f'{what} not reached within {timeout:g} s')
        executor.spin_once(timeout_sec=0.05)
        if each is not None:
            each()


def idle_floor(context, kind: str, hops: int, rng) -> np.ndarray:
    """Bare publisher -> subscriber hops with only the probe in the executor (ns)."""
    executor = make_executor(context, kind)
    probe = Probe(context, 'latency_probe_idle', None, hops, rng)
    executor.add_node(probe)
    try:
        probe.arm(0.01, probe.send_floor)
        spin_until(executor, lambda: probe.done, 60.0, 'idle floor')
    finally:
        executor.shutdown(timeout_sec=0.1)     # an executor per phase: nodes let go at once
        probe.destroy_node()
    return np.array(probe.floor_ns)


def run_rate(context, kind: str, rate_hz: float, steps: int, rng) -> dict:
    """Run controller, fake base and probe at ``rate_hz``; return the probe's measurements."""
    executor = make_executor(context, kind)
    ctrl = IcmControllerNode(context=context, overrides={
        **load_params(CONFIG, 'icm_controller'), 'rate_hz': float(rate_hz)})
    fake = FakeBaseNode(context=context, overrides=load_params(CONFIG, 'fake_base'))
    period = 1.0 / rate_hz
    probe = Probe(context, f'latency_probe_{int(rate_hz)}', period, steps, rng)
    nodes = (ctrl, fake, probe)
    # the sources' subscriptions hand each command to inputs.accept (looked up per message)
    accept = ctrl.inputs.accept

    def timed_accept(source, msg, at_ns):      # one time.time_ns() per Twist, then the node's
        if source.topic == 'cmd_vel/joy':
            probe.twist_cb_ns = time.time_ns()
        accept(source, msg, at_ns)
    ctrl.inputs.accept = timed_accept
    for node in nodes:
        executor.add_node(node)
    try:
        last_hold = [0.0]

        def keep_fresh():
            if time.monotonic() - last_hold[0] > 0.2:
                probe.hold()
                last_hold[0] = time.monotonic()

        spin_until(executor, lambda: ctrl.started, 10.0, 'controller start', keep_fresh)
        # settle on the first speed (rho ramps up), then check the steady state is quiet
        t_settle = time.monotonic() + 1.5
        spin_until(executor, lambda: time.monotonic() > t_settle, 5.0, 'settle', keep_fresh)
        probe.counting_noise = True
        t_quiet = time.monotonic() + 0.5
        spin_until(executor, lambda: time.monotonic() > t_quiet, 5.0, 'quiet', keep_fresh)
        probe.counting_noise = False
        t0 = time.monotonic()
        probe.start_steps()
        spin_until(executor, lambda: probe.done, 180.0, f'{steps} steps at {rate_hz:g} Hz')
        wall = time.monotonic() - t0
    finally:
        executor.shutdown(timeout_sec=0.1)
        for node in nodes:
            node.destroy_node()
    return {'period': period, 'latency': np.array(probe.latency_ns),
            'floor': np.array(probe.floor_ns), 'phase': np.array(probe.phase),
            'recv': np.array(probe.recv_ns), 'stamp': np.array(probe.stamp_ns),
            'noise': probe.noise_events, 'split': np.array(probe.split), 'wall': wall,
            'cycles': ctrl.cycles}


def ms(values_ns) -> np.ndarray:
    """Return nanoseconds as milliseconds."""
    return np.asarray(values_ns, dtype=float) * 1e-6


def main() -> None:
    """Measure and print the tables."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--steps-20', type=int, default=400, help='step changes at 20 Hz')
    parser.add_argument('--steps-200', type=int, default=1000, help='step changes at 200 Hz')
    parser.add_argument('--idle-hops', type=int, default=1000, help='idle floor hops')
    parser.add_argument('--seed', type=int, default=1)
    parser.add_argument('--executor', choices=list(EXECUTORS), default=None,
                        help="default: run_main's ($COB_ICM_EXECUTOR, else events)")
    args = parser.parse_args()
    rng = random.Random(args.seed)
    kind = executor_kind(args.executor)
    print(f'load average before the run: {os.getloadavg()[0]:.2f} ({os.cpu_count()} CPUs); '
          f'executor: {EXECUTORS[kind].__name__} ({kind})')

    context = Context()
    rclpy.init(args=[], context=context)
    try:
        floor_idle = ms(idle_floor(context, kind, args.idle_hops, rng))
        runs = {rate: run_rate(context, kind, rate, steps, rng)
                for rate, steps in ((20.0, args.steps_20), (200.0, args.steps_200))}
    finally:
        rclpy.try_shutdown(context=context)

    print()
    print('Latency (ms): Twist publish -> first wheel_commands reflecting it; floor: bare '
          'Twist pub -> sub hop, same process and executor')
    print(f'{"rate Hz":>8}  {"path":<26}{"n":>6}{"median":>9}{"p99":>9}{"max":>9}'
          f'{"med/P":>8}{"p99/P":>8}  {"p99 < P+2ms":>11}')
    rows = [('—', 'floor, idle executor', floor_idle, None)]
    for rate, r in runs.items():
        rows.append((f'{rate:g}', 'floor, loaded', ms(r['floor']), r['period']))
        rows.append((f'{rate:g}', 'Twist -> wheel_commands', ms(r['latency']), r['period']))
    for rate, path, values, period in rows:
        med, p99, mx = np.median(values), np.percentile(values, 99), values.max()
        if period is None:
            ratios, verdict = f'{"—":>8}{"—":>8}', ''
        else:
            p = period * 1e3
            ratios = f'{med / p:>8.2f}{p99 / p:>8.2f}'
            verdict = (('yes' if p99 < p + 2.0 else 'NO')
                       if path.startswith('Twist') else '')
        print(f'{rate:>8}  {path:<26}{len(values):>6}{med:>9.3f}{p99:>9.3f}{mx:>9.3f}'
              f'{ratios}  {verdict:>11}')

    print()
    print('Step phase relative to the control timer (publish time - last wheel_commands '
          'receipt, in periods), counts per quartile [0, .25) [.25, .5) [.5, .75) [.75, 1):')
    for rate, r in runs.items():
        counts = np.histogram(r['phase'], bins=4, range=(0.0, 1.0))[0]
        lat_p = ms(r['latency']) / (r['period'] * 1e3)
        print(f'  {rate:g} Hz: {" ".join(str(c) for c in counts)};  latency/P min '
              f'{lat_p.min():.3f}, quartiles {np.percentile(lat_p, 25):.3f} '
              f'{np.percentile(lat_p, 50):.3f} {np.percentile(lat_p, 75):.3f}, '
              f'max {lat_p.max():.3f};  steady-state noise events: {r["noise"]}; '
              f'{len(r["latency"])} steps in {r["wall"]:.1f} s wall')

    print()
    print('Where the latency goes (ms, wall clock): publish -> controller Twist callback | '
          '-> start of the cycle that reflected it (header stamp) | -> wheel_commands '
          'receipt')
    print(f'{"rate Hz":>8}  {"segment":<30}{"median":>9}{"p99":>9}{"max":>9}')
    for rate, r in runs.items():
        sp = r['split']
        for k, label in enumerate(('Twist hop', 'wait for the cycle', 'cycle + hop')):
            v = sp[:, k] * 1e-6
            print(f'{rate:>8g}  {label:<30}{np.median(v):>9.3f}{np.percentile(v, 99):>9.3f}'
                  f'{v.max():>9.3f}')
        print(f'{rate:>8g}  {"steps reflected one cycle late":<30}{int(sp[:, 3].sum()):>9d}'
              f' of {len(sp)}')

    print()
    print('Timer jitter: intervals between consecutive wheel_commands (ms)')
    print(f'{"rate Hz":>8}  {"clock":<22}{"n":>7}{"median":>9}{"p1":>9}{"p99":>9}{"max":>9}'
          f'{"p99 |dev|":>11}{"p99|dev|/P":>12}')
    for rate, r in runs.items():
        p = r['period'] * 1e3
        for label, series in (('receive time', r['recv']), ('header stamp', r['stamp'])):
            iv = ms(np.diff(series))
            dev = np.abs(iv - p)
            print(f'{rate:>8g}  {label:<22}{len(iv):>7}{np.median(iv):>9.3f}'
                  f'{np.percentile(iv, 1):>9.3f}{np.percentile(iv, 99):>9.3f}{iv.max():>9.3f}'
                  f'{np.percentile(dev, 99):>11.3f}{np.percentile(dev, 99) / p:>12.3f}')


if __name__ == '__main__':
    main()
