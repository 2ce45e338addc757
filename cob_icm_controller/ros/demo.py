"""``cob-icm demo``: icm_controller, fake_base, scenario_player and a recorder in one process.

The nodes are the real ones (the executables' classes) on in-process SingleThreadedExecutors.
With ``fast`` fake_base is the time master and a :class:`~.lockstep.LockstepDriver` steps
simulated time as fast as the callbacks go (the scenario player in the first stage, the
controller, fake base and recorder in the second); without it every node runs on the wall
clock, in real time.

The recorder subscribes to every topic of the run, writes each message into a rosbag2 bag
(``<out>/<run-name>/``, log time from its node clock) and keeps what the settle and
rate metrics need: the commanded rates from ``wheel_commands``, the actual wheel states from
``joint_states``, the tracked targets from ``icm_target`` and the controlled ICM from
``icm_state``.  The metrics are computed from those topics with ``core.metrics``; the
result carries the run's arrays and what the figures need, and the command layer draws them
into ``<out>/<run-name>/figures/`` (this module draws nothing).

What the recorder keeps goes, row by row, into unnamed temporary files (:class:`Spill`), not
into the process's memory, so that a long run (the 2-hour soak) does not grow with its
length; the rows are read back once the run has ended.  The demo also measures, and reports
with the metrics, the run's own resident-memory growth (``rss_growth_mib``: VmRSS at the end
of the run, before the metrics are computed, minus VmRSS after the warm-up, the first
:data:`WARMUP_FRACTION` of the scenario and at most :data:`WARMUP_MAX_S`) and whether every
message published on a recorded topic was recorded (``messages_published``,
``messages_recorded``, ``count_mismatch_topics``).  Once the scenario has ended the other
nodes stop and the recorder is drained of every message already sent to it before the bag
is closed; a run that still recorded fewer messages than were published, or ran fewer
control cycles than planned (``cycles_planned``; real time on a busy machine), lists each
shortfall in one sentence (``shortfalls``).
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, field
import datetime
from pathlib import Path
import struct
import sys
import tempfile
import time
from typing import Any, Callable

import numpy as np
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.serialization import deserialize_message
from rclpy.signals import SignalHandlerOptions

from ..core.base import BaseModel, ConfigError
from ..core.config import resolve_config
from ..core.metrics import compute_metrics
from ..core.scenarios import make_scenario
from ..errors import CobIcmError
from . import convert
from .controller_node import IcmControllerNode
from .fake_base_node import FakeBaseNode
from .lockstep import (
    LockstepDriver,
    LockstepTimeout,
    controller_settled,
    spin_until,
    spin_until_idle,
)
from .runtime import QOS, StartupError, one_line, parameter_list, teardown_watchdog
from .scenario_player import ScenarioPlayerNode


class DemoError(CobIcmError, ValueError):
    """The demo cannot run; the message is one line."""


def type_name(msg_type) -> str:
    """Return 'pkg/msg/Type' of a message class."""
    return f'{msg_type.__module__.split(".")[0]}/msg/{msg_type.__name__}'


# ---------------------------------------------------------------------------- bag
def open_bag(path: Path):
    """Return a rosbag2 writer for ``path`` (a new directory), or None when unavailable."""
    try:
        from ..bag.writer import BagWriter
    except ImportError:              # the bag package is optional for the demo
        return None
    try:
        return BagWriter(path, compression='none')
    except ValueError as exc:        # BagError
        raise DemoError(one_line(exc)) from None


class Spill:
    """Fixed-layout rows appended to an unnamed temporary file: constant memory, any length.

    ``fields`` are (name, count) pairs after the int64 ``stamp``: that many float64 values.
    :meth:`rows` reads everything back as one structured array.
    """

    def __init__(self, fields: list[tuple[str, int]]) -> None:
        """Open the file (removed by the system when closed or when the process ends)."""
        self.dtype = np.dtype([('stamp', '<i8')] + [(n, '<f8', (c,)) for n, c in fields])
        self._sizes = [c for _, c in fields]
        self._file = tempfile.TemporaryFile(prefix='cob_icm_demo_')
        self.count = 0
        self.last_stamp: int | None = None

    def append(self, stamp: int, *values) -> None:
        """Append one row: the stamp (ns) and one float64 array per field."""
        parts = [struct.pack('<q', stamp)]
        for value, size in zip(values, self._sizes):
            array = np.asarray(value, dtype='<f8')
            if array.shape != (size,):
                raise ValueError(f'row field of shape {array.shape}, expected ({size},)')
            parts.append(array.tobytes())
        self._file.write(b''.join(parts))
        self.count += 1
        self.last_stamp = stamp

    def rows(self) -> np.ndarray:
        """Return every row appended so far (a structured array, arrival order)."""
        self._file.flush()
        self._file.seek(0)
        rows = np.fromfile(self._file, dtype=self.dtype, count=self.count)
        self._file.seek(0, 2)
        return rows

    def close(self) -> None:
        """Remove the file."""
        self._file.close()


@dataclass
class Recorded:
    """What the metrics need, per topic, in arrival order (stamps in ns), kept in spills."""

    n_steer: int
    n_drive: int
    first_command_log_ns: int | None = None                   # the scenario's Twist topic
    commands: Spill = field(init=False)                       # wheel_commands
    joint_states: Spill = field(init=False)
    target: Spill = field(init=False)                         # icm_target
    icm: Spill = field(init=False)                            # icm_state
    counts: dict = field(default_factory=dict)                # topic -> messages

    def __post_init__(self) -> None:
        """Open the spills."""
        wheels = [('steer_angle', self.n_steer), ('steer_rate', self.n_steer),
                  ('drive_rate', self.n_drive)]
        self.commands = Spill(wheels)
        self.joint_states = Spill(wheels)
        self.target = Spill([('vector', 3)])
        self.icm = Spill([('vector', 3)])

    def close(self) -> None:
        """Remove the spills' files."""
        for spill in (self.commands, self.joint_states, self.target, self.icm):
            spill.close()


class RecorderNode(Node):
    """Subscribes (raw) to the run's topics; writes the bag and keeps the metric inputs."""

    def __init__(self, topics: list[tuple[str, type]], *, command_topic: str,
                 steer_joints, drive_joints, bag=None, context=None,
                 overrides: dict | None = None) -> None:
        """Subscribe to ``topics`` ((resolved name, message class) pairs)."""
        super().__init__('demo_recorder', context=context, start_parameter_services=False,
                         parameter_overrides=parameter_list(overrides))
        self.bag = bag
        self.steer_joints = tuple(steer_joints)
        self.drive_joints = tuple(drive_joints)
        self.data = Recorded(len(self.steer_joints), len(self.drive_joints))
        self.command_topic = command_topic
        #: writes /tf and /tf_static from the recorded odom and joint_states (bag.tf)
        self.tf = None
        self.derived = 0            # messages written that no node published (tf, URDF)
        qos = QoSProfile(depth=200, reliability=QOS.reliability, durability=QOS.durability,
                         history=QOS.history)
        self._subs = []
        for name, msg_type in topics:
            if bag is not None:
                bag.add_topic(name, type_name(msg_type), QOS)
            self.data.counts[name] = 0
            handler = self._handler(name, msg_type)
            self._subs.append(self.create_subscription(msg_type, name, handler, qos, raw=True))

    def _handler(self, name: str, msg_type) -> Callable[[bytes, dict], None]:
        keep = {
            '/wheel_commands': self._keep_command, '/joint_states': self._keep_joint_state,
            '/icm_target': lambda m: self._keep_vector(self.data.target, m),
            '/icm_state': lambda m: self._keep_vector(self.data.icm, m),
        }.get(name)
        is_command = name == self.command_topic

        def on_message(data: bytes, info: dict) -> None:
            log_ns = self.get_clock().now().nanoseconds
            self.data.counts[name] += 1
            if self.bag is not None:
                # publish time: the middleware's source timestamp (system time, as rosbag2)
                source_ns = info.get('source_timestamp') if isinstance(info, dict) else None
                self.bag.write(name, data, log_ns,
                               source_ns if isinstance(source_ns, int) and source_ns > 0
                               else log_ns)
            if self.tf is not None and name in self.tf.topics():
                written = self.tf.written + self.tf.static_written
                self.tf.record(name, deserialize_message(data, msg_type), log_ns)
                self.derived += self.tf.written + self.tf.static_written - written
            if is_command and self.data.first_command_log_ns is None:
                self.data.first_command_log_ns = log_ns
            if keep is not None:
                keep(deserialize_message(data, msg_type))
        return on_message

    def _keep_command(self, msg) -> None:
        cmd = convert.wheel_command(msg, self.steer_joints, self.drive_joints)
        self.data.commands.append(convert.stamp_ns(msg.header.stamp), cmd.steer_angle,
                                  cmd.steer_rate, cmd.drive_rate)

    def _keep_joint_state(self, msg) -> None:
        state = convert.wheel_state(msg, self.steer_joints, self.drive_joints)
        self.data.joint_states.append(convert.stamp_ns(msg.header.stamp), state.steer_angle,
                                      state.steer_rate, state.drive_rate)

    @staticmethod
    def _keep_vector(store: Spill, msg) -> None:
        store.append(convert.stamp_ns(msg.header.stamp), convert.vector3_array(msg))


def record_scene(recorder: RecorderNode, bag, ctrl: IcmControllerNode) -> None:
    """Write the robot description into the bag and have the recorder write /tf."""
    from std_msgs.msg import String

    from ..bag.tf import TfRecorder
    from .odometry import STATIC_QOS
    from .scene import DESCRIPTION_QOS
    base = ctrl.settings.base
    name = ctrl.scene_output.description_pub.topic_name
    bag.add_topic(name, type_name(String), DESCRIPTION_QOS)
    bag.write(name, String(data=ctrl.scene_output.description),
              recorder.get_clock().now().nanoseconds)
    recorder.derived += 1
    recorder.tf = TfRecorder(bag, base, QOS, STATIC_QOS,
                             odom_topic=ctrl.odometry_output.pub.topic_name,
                             joint_topic='/joint_states')


# ------------------------------------------------------------------------ metrics
@dataclass
class TopicRun:
    """The per-cycle arrays of a run as measured on the topics (K cycles, N wheels)."""

    t: np.ndarray                 # (K,) s since the scenario's first command, cycle stamps
    t_actual: np.ndarray          # (K,) s, stamp of the wheel states after each cycle
    target: np.ndarray            # (K, 3) icm_target
    icm: np.ndarray               # (K, 3) icm_state
    steer_rate_cmd: np.ndarray    # (K, N) wheel_commands velocities, steer joints
    drive_rate_cmd: np.ndarray    # (K, N) drive joints
    steer_angle: np.ndarray       # (K, N) joint_states one cycle later
    steer_rate: np.ndarray
    drive_rate: np.ndarray
    target_index: np.ndarray      # (K,) which target (changes of icm_target)
    target_times: np.ndarray      # (M,) s, when each target began


def _by_stamp(rows: np.ndarray, stamps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return (found, vectors): per stamp, the vector of the last row with that stamp.

    The last row wins, as when the rows are stored in a dict by stamp in arrival order.
    """
    keys = rows['stamp']
    if keys.size == 0:
        return np.zeros(stamps.shape, dtype=bool), np.zeros(stamps.shape + (3,))
    order = np.argsort(keys, kind='stable')
    last = np.searchsorted(keys[order], stamps, side='right') - 1
    rows_at = order[np.maximum(last, 0)]
    found = (last >= 0) & (keys[rows_at] == stamps)
    return found, np.ascontiguousarray(rows['vector'][rows_at])


def topic_run(data: Recorded, start_ns: int, end_ns: int, period_ns: int) -> TopicRun:
    """Pair each controller cycle in [start_ns, end_ns) with the wheel states one period later.

    The actual sample of a cycle is the last joint_states stamped at or before the next
    cycle, what the controller's next cycle would see.
    """
    commands = data.commands.rows()
    joints = data.joint_states.rows()
    stamps = np.ascontiguousarray(commands['stamp'])
    js_all = np.ascontiguousarray(joints['stamp'])
    if stamps.size == 0 or js_all.size == 0:
        raise DemoError('no wheel_commands or joint_states were recorded (did the nodes connect?)')
    order = np.argsort(js_all, kind='stable')
    js = js_all[order]
    pick = np.searchsorted(js, stamps + period_ns, side='right') - 1
    valid = (stamps >= start_ns) & (stamps < end_ns) & (pick >= 0)
    valid &= js[np.maximum(pick, 0)] > stamps
    has_target, targets = _by_stamp(data.target.rows(), stamps)
    has_icm, icms = _by_stamp(data.icm.rows(), stamps)
    valid &= has_target & has_icm
    k = np.flatnonzero(valid)
    if k.size == 0:
        raise DemoError('no complete control cycle was recorded (did the nodes connect?)')
    pick = order[pick[k]]
    target = targets[k]
    change = np.concatenate([[True], np.any(np.diff(target, axis=0) != 0.0, axis=1)])
    t = (stamps[k] - start_ns) * 1e-9
    return TopicRun(
        t=t, t_actual=(js_all[pick] - start_ns) * 1e-9,
        target=target, icm=icms[k],
        steer_rate_cmd=np.ascontiguousarray(commands['steer_rate'][k]),
        drive_rate_cmd=np.ascontiguousarray(commands['drive_rate'][k]),
        steer_angle=np.ascontiguousarray(joints['steer_angle'][pick]),
        steer_rate=np.ascontiguousarray(joints['steer_rate'][pick]),
        drive_rate=np.ascontiguousarray(joints['drive_rate'][pick]),
        target_index=np.cumsum(change) - 1, target_times=t[change])


def run_metrics(model: BaseModel, run: TopicRun) -> dict:
    """Return the run's metrics (core.metrics) measured on the topics."""
    return compute_metrics(model, t_actual=run.t_actual, steer_rate_cmd=run.steer_rate_cmd,
                           drive_rate_cmd=run.drive_rate_cmd, steer_angle=run.steer_angle,
                           steer_rate=run.steer_rate, drive_rate=run.drive_rate,
                           target_limited=run.target, target_index=run.target_index,
                           target_times=run.target_times)


# ---------------------------------------------------------------------------- run
@dataclass
class DemoResult:
    """A finished demo: metrics, the arrays they came from, where the bag went.

    ``published`` and ``recorded`` are the messages per recorded topic that the run's nodes
    published (counted from the moment the recorder was matched to them, plus what it had
    received before) and that the recorder received.  ``model``, ``gains``, ``figure_dir``
    and ``title`` are what the run's figures are drawn with, and where they go.
    """

    metrics: dict
    run: TopicRun
    bag: Path | None
    messages: int
    published: dict = field(default_factory=dict)
    recorded: dict = field(default_factory=dict)
    #: one sentence per way the run fell short of its plan (messages the recorder never
    #: got, control cycles that did not run); empty for a complete run
    shortfalls: list = field(default_factory=list)
    model: BaseModel | None = None
    gains: Any = None                 # the controller's PotentialGains
    figure_dir: Path | None = None    # <out>/<run-name>/figures/ (<out>/<run-name>/ unrecorded)
    title: str = ''

    @property
    def lost(self) -> int:
        """Return how many published messages on the recorded topics the recorder never got."""
        return sum(max(0, n - self.recorded.get(t, 0)) for t, n in self.published.items())


#: the resident-memory baseline is taken after this fraction of the scenario ...
WARMUP_FRACTION = 0.1
#: ... and at most this far into it (s of scenario time)
WARMUP_MAX_S = 60.0


def rss_mib() -> float | None:
    """Return this process's resident memory (VmRSS, MiB), None where /proc is not there."""
    try:
        with open('/proc/self/status', 'rb') as f:
            for line in f:
                if line.startswith(b'VmRSS:'):
                    return int(line.split()[1]) / 1024.0
    except (OSError, ValueError, IndexError):
        pass
    return None


class RssMonitor:
    """Samples VmRSS once per second of scenario time; the baseline after the warm-up."""

    def __init__(self, duration: float) -> None:
        """Take the baseline at min(WARMUP_FRACTION * duration, WARMUP_MAX_S)."""
        self.warmup_s = min(WARMUP_FRACTION * duration, WARMUP_MAX_S)
        self.baseline: float | None = None
        self.last: float | None = None
        self.peak: float | None = None
        self.samples = 0
        self._next = self.warmup_s

    def sample(self, scenario_s: float, force: bool = False) -> None:
        """Read VmRSS when due (every second of scenario time after the warm-up)."""
        if not force and scenario_s < self._next:
            return
        self._next = max(self._next, scenario_s) + 1.0
        value = rss_mib()
        if value is None:
            return
        self.last = value
        self.samples += 1
        if self.baseline is None:
            self.baseline = value
        self.peak = value if self.peak is None else max(self.peak, value)

    def metrics(self) -> dict:
        """Return rss_baseline_mib, rss_end_mib, rss_growth_mib and rss_peak_growth_mib."""
        if self.baseline is None:
            return {'rss_baseline_mib': None, 'rss_end_mib': None, 'rss_growth_mib': None,
                    'rss_peak_growth_mib': None}
        return {'rss_baseline_mib': self.baseline, 'rss_end_mib': self.last,
                'rss_growth_mib': self.last - self.baseline,
                'rss_peak_growth_mib': self.peak - self.baseline}


def count_publications(nodes, topics) -> dict:
    """Count, per topic in ``topics``, the messages the nodes' publishers publish from now on.

    Each such publisher's ``publish`` is wrapped (on the instance); publishers of one topic
    in several nodes add up.
    """
    counts = {name: 0 for name in topics}
    for node in nodes:
        for pub in node.publishers:
            name = pub.topic_name
            if name not in counts:
                continue

            def publish(msg, _publish=pub.publish, _name=name):
                _publish(msg)
                counts[_name] += 1
            pub.publish = publish
    return counts


#: s (wall) a lockstep stage waits for a node whose clock lags the step before /clock is resent
CLOCK_RESEND_S = 1.0


class ClockResend:
    """A lockstep stage condition that resends /clock when the stage's node missed it.

    The nodes' /clock subscriptions are rclpy's TimeSource's, best effort: a lost /clock
    message is harmless to free-running nodes (the next one comes a step later), but in
    lockstep the next step waits for the node's clock to reach this one, for ever.  When the
    node's clock is still behind the step after CLOCK_RESEND_S of wall time, the fake base's
    /clock publisher sends the step's time again (the bag then holds that /clock twice;
    ``resends`` counts them, reported as ``clock_resends``).
    """

    def __init__(self, condition: Callable[[int], bool], node: Node, clock_pub,
                 resends: dict) -> None:
        """Wrap ``condition(t_ns)`` of the stage whose node is ``node``."""
        self.condition = condition
        self.node = node
        self.clock_pub = clock_pub
        self.resends = resends
        self._t = None
        self._since = 0.0

    def __call__(self, t_ns: int) -> bool:
        """Return the stage condition; resend /clock when the node's clock lags for too long."""
        if self.condition(t_ns):
            return True
        node_ns = self.node.get_clock().now().nanoseconds
        if node_ns < t_ns:
            now = time.perf_counter()
            if self._t != t_ns:
                self._t, self._since = t_ns, now
            elif now - self._since >= CLOCK_RESEND_S:
                self.clock_pub.publish(convert.clock_msg(t_ns))
                self.resends[self.node.get_name()] = self.resends.get(self.node.get_name(), 0) + 1
                print(f'\ndemo: {self.node.get_name()}\'s clock at {node_ns * 1e-9:.3f} s after '
                      f'{now - self._since:.1f} s at step {t_ns * 1e-9:.3f} s: /clock resent',
                      file=sys.stderr, flush=True)
                self._since = now
        return False


def _stall_state(ctrl, player, fake) -> str:
    """Return the nodes' clocks and the controller's cycle state, for a stalled lockstep."""
    try:
        return (f' (clocks: icm_controller {ctrl.get_clock().now().nanoseconds * 1e-9:.3f} s, '
                f'scenario_player {player.get_clock().now().nanoseconds * 1e-9:.3f} s, '
                f'fake_base {fake.sim_time_ns * 1e-9:.3f} s; controller cycle due '
                f'{ctrl.cycle_due()}; last command stamps: controller '
                f'{ctrl.last_command_stamp_ns}, fake_base {fake.last_command_stamp_ns})')
    except Exception as exc:        # a diagnostic only
        return f' (node state unavailable: {one_line(exc)})'


def run_name(scenario: str, out: Path) -> str:
    """Return a new run name under ``out``: demo_<scenario>_<YYYYmmdd_HHMMSS>[_n]."""
    base = f'demo_{scenario}_{datetime.datetime.now():%Y%m%d_%H%M%S}'
    name, k = base, 1
    while (out / name).exists():
        k += 1
        name = f'{base}_{k}'
    return name


def _progress_printer(label: str, total: float, enabled: bool,
                      extra: Callable[[], str] | None = None):
    """Return (report(scenario_s), finish()): the progress line on stderr.

    On a terminal one line rewritten in place every second, in a log a line every 10 s.
    """
    wall0 = time.perf_counter()
    tty = sys.stderr.isatty()
    state = {'next': wall0 + 2.0, 'printed': False}

    def report(sim_s: float) -> None:
        now = time.perf_counter()
        if enabled and now >= state['next']:
            line = (f'{label}: {sim_s:7.1f} of {total:.0f} s ({100.0 * sim_s / total:4.1f} %), '
                    f'{now - wall0:5.1f} s wall{extra() if extra is not None else ""}')
            print('\r' + line if tty else line, end='' if tty else '\n', file=sys.stderr,
                  flush=True)
            state['next'] = now + (1.0 if tty else 10.0)
            state['printed'] = True

    def finish() -> None:
        if state['printed'] and tty:
            print(file=sys.stderr)
    return report, finish


def run_demo(scenario: str = 'fig8', *, duration: float | None = None, seed: int | None = None,
             controller: str | None = None, out: str | Path = 'runs', fast: bool = True,
             config: str | None = None, record: bool = True, progress: bool = False,
             reaction_timeout: float = 30.0,
             foxglove: int | None = None, watch_teardown: bool = False) -> DemoResult:
    """Run the scenario through icm_controller and fake_base; return the topic-measured metrics.

    ``reaction_timeout`` (s, wall) is how long a lockstep stage may take before the run is
    given up as a node that stopped reacting.  It is generous: with 5 s, two 2-hour runs on a
    heavily loaded machine (load 5 to 7 on 2 cores) ended with a stage not reached in time
    (cause not established; a resend by Fast DDS's reliable protocol, whose heartbeats are
    seconds apart, is a candidate).

    ``foxglove`` (a port; 0: any free one) also serves the run live to the Foxglove app
    (:mod:`.live_view`) while it runs.

    ``watch_teardown`` (for a process of its own, as ``cob-icm demo``): a middleware
    teardown that takes longer than :data:`.runtime.TEARDOWN_S` ends the process with
    status 1 and the threads' stacks, the bag finished before; the summary is lost then.
    Off, a caller's process is never ended (a teardown that hangs holds it).

    Raises DemoError (one line) for unusable arguments, parameters or output paths.
    """
    try:
        params_file = resolve_config(config)
        scene = make_scenario(scenario, duration, seed)
    except (ConfigError, ValueError) as exc:
        raise DemoError(one_line(exc)) from None
    out = Path(out)
    context = Context()
    rclpy.init(args=['--ros-args', '--params-file', str(params_file), '--log-level', 'warn'],
               context=context,
               signal_handler_options=SignalHandlerOptions.NO)
    nodes: list[Node] = []
    executors: list[SingleThreadedExecutor] = []
    bag = None
    recorder = None
    resends: dict = {}
    ctrl = player = fake = view = None
    try:
        try:
            fake = FakeBaseNode(context=context, external_stepping=fast,
                                overrides={'publish_clock': fast, 'real_time_factor': 0.0})
            nodes.append(fake)
            ctrl_overrides = {'use_sim_time': fast}
            if controller is not None:
                ctrl_overrides['controller'] = controller
            ctrl = IcmControllerNode(context=context, overrides=ctrl_overrides)
            nodes.append(ctrl)
            player = ScenarioPlayerNode(context=context, overrides={
                'use_sim_time': fast, 'scenario': scenario,
                'duration': float(scene.duration), 'seed': -1 if seed is None else int(seed),
                'd_max': ctrl.settings.model.d_max,
                'rate_hz': ctrl.settings.rate_hz})
            nodes.append(player)
            view = None
            if foxglove is not None:
                from .live_view import LiveViewNode
                view = LiveViewNode(context=context, overrides={
                    'port': int(foxglove), 'use_sim_time': fast})
                nodes.append(view)
                print(f'serving the run to Foxglove on ws://127.0.0.1:{view.port}',
                      file=sys.stderr, flush=True)
        except StartupError as exc:
            raise DemoError(str(exc)) from None
        name = run_name(scene.name, out)
        bag = open_bag(out / name) if record else None
        topics = [(player.publisher.topic_name, player.publisher.msg_type)]
        topics += [(p.topic_name, p.msg_type) for p in (
            ctrl.wheel_commands_pub, ctrl.icm_state_pub, ctrl.icm_target_pub,
            ctrl.cmd_vel_active_pub, ctrl.diagnostics_pub, ctrl.cycle_log.publisher,
            fake.joint_states_pub, fake.odom_pub, fake.slip_pub, ctrl.odometry_output.pub,
            ctrl.scene_output.pub)]
        if fake.clock_pub is not None:
            topics.append((fake.clock_pub.topic_name, fake.clock_pub.msg_type))
        base = ctrl.settings.base
        recorder = RecorderNode(topics, command_topic=player.publisher.topic_name,
                                steer_joints=base.steer_joints, drive_joints=base.drive_joints,
                                bag=bag, context=context, overrides={'use_sim_time': fast})
        nodes.append(recorder)
        if bag is not None:            # what a viewer needs: the URDF and the transforms
            record_scene(recorder, bag, ctrl)

        main_ex = SingleThreadedExecutor(context=context)
        for node in (ctrl, fake):
            main_ex.add_node(node)
        executors.append(main_ex)
        if fast:
            source_ex = SingleThreadedExecutor(context=context)
            source_ex.add_node(player)
            record_ex = SingleThreadedExecutor(context=context)
            record_ex.add_node(recorder)
            executors += [source_ex, record_ex]
        else:
            main_ex.add_node(player)
            main_ex.add_node(recorder)
        if view is not None:
            (record_ex if fast else main_ex).add_node(view)
        def connected() -> bool:
            return (player.publisher.get_subscription_count() >= 2
                    and ctrl.wheel_commands_pub.get_subscription_count() >= 2
                    and fake.joint_states_pub.get_subscription_count() >= 2)

        spin_until(main_ex, connected, 5.0, 'in-process topic matching')
        if fast:
            spin_until_idle(record_ex, 5.0)
        # counted from now, when every publisher the recorder depends on is matched to it (a
        # message published before it had matched can never reach it); what it got before
        # counts as published and recorded
        published = count_publications([n for n in nodes if n is not recorder],
                                       [name for name, _ in topics])
        before = dict(recorder.data.counts)

        period_ns = int(round(1e9 / ctrl.settings.rate_hz))
        label = f'demo {scene.name}'
        rss = RssMonitor(scene.duration)

        def rss_text() -> str:
            return '' if rss.last is None else f', rss {rss.last:.1f} MiB'
        report, finish = _progress_printer(label, scene.duration, progress, rss_text)

        def tick(scenario_s: float) -> None:
            rss.sample(scenario_s)
            report(scenario_s)
        wall0 = time.perf_counter()
        if fast:
            driver = LockstepDriver(fake, [
                (source_ex, ClockResend(player.settled, player, fake.clock_pub, resends)),
                (main_ex, ClockResend(controller_settled(ctrl, fake), ctrl, fake.clock_pub,
                                      resends))],
                reaction_timeout=reaction_timeout, drain=[record_ex])
            driver.run_until(lambda t: player.finished,
                             progress=lambda t: tick(player.scenario_time(t)))
        else:
            while not player.finished:
                main_ex.spin_once(timeout_sec=0.05)
                tick(player.scenario_time(ctrl.get_clock().now().nanoseconds))
            # the wheel states after the last cycle
            last = ctrl.last_cycle_ns or 0
            joints = recorder.data.joint_states
            spin_until(main_ex, lambda: joints.last_stamp is not None
                       and joints.last_stamp >= last + period_ns, 2.0, 'final joint_states')
        wall = time.perf_counter() - wall0
        rss.sample(scene.duration, force=True)      # the end of the run, before the metrics
        finish()
        # nothing publishes any more; the recorder takes every message already sent to it
        if not fast:
            for node in (ctrl, fake, player):
                main_ex.remove_node(node)
        published = {t: n + before.get(t, 0) for t, n in published.items()}
        drain_recorder(record_ex if fast else main_ex, recorder, published)
        data = recorder.data
        if data.first_command_log_ns is None:
            raise DemoError('the scenario player\'s commands were not recorded')
        start_ns = data.first_command_log_ns
        end_ns = start_ns + int(round(scene.duration * 1e9))
        run = topic_run(data, start_ns, end_ns, period_ns)
        model = ctrl.settings.model
        metrics = run_metrics(model, run)
        metrics.update({'sim_time': len(run.t) * period_ns * 1e-9, 'wall_time': wall,
                        'cycles': int(len(run.t)), 'controller': ctrl.settings.controller,
                        'scenario': scene.name, 'seed': scene.seed})
        metrics.update(rss.metrics())
        metrics['clock_resends'] = sum(resends.values())
        recorded = dict(data.counts)
        published = dict(published)
        # the bag holds, beside them, what the recorder wrote itself (transforms, URDF)
        messages = sum(recorded.values()) + recorder.derived
        planned = int(round(scene.duration * ctrl.settings.rate_hz))
        metrics.update({
            'messages_published': sum(published.values()),
            'messages_recorded': sum(recorded.values()),
            'count_mismatch_topics': sorted(t for t in recorded
                                            if recorded[t] != published.get(t)),
            'cycles_planned': planned})
        shortfalls = describe_shortfalls(published, recorded, metrics['cycles'], planned,
                                         period_ns)
        metrics['shortfalls'] = shortfalls
        bag_path = None
        if bag is not None:
            bag.close()
            bag_path = bag.path
        return DemoResult(
            metrics, run, bag_path, messages, published, recorded, shortfalls, model=model,
            gains=ctrl.settings.controller_config.gains,
            figure_dir=(out / name / 'figures') if bag_path is not None else (out / name),
            title=f'({scene.name}, {ctrl.settings.controller}, ROS)')
    except LockstepTimeout as exc:
        raise DemoError(f'a node stopped reacting: {exc}'
                        f'{_stall_state(ctrl, player, fake)}') from None
    finally:
        if bag is not None and not bag.closed:
            bag.close()
        if recorder is not None:
            recorder.data.close()
        # the bag is finished: a middleware teardown that hangs ends the process (exit 1,
        # the threads' stacks on stderr) instead of holding it for ever
        with teardown_watchdog() if watch_teardown else contextlib.nullcontext():
            for executor in executors:
                executor.shutdown(timeout_sec=0.1)
            for node in nodes:
                close = getattr(node, 'close', None) if node is view else None
                if close is not None:
                    close()                  # the live view's server
                node.destroy_node()
            rclpy.try_shutdown(context=context)


def drain_recorder(executor, recorder: RecorderNode, published: dict,
                   limit_s: float = 2.0) -> None:
    """Spin the recorder's executor until it has every message published on its topics.

    Called once the other nodes are off the executor (nothing new is published): a message
    the middleware has delivered but the recorder has not taken yet would otherwise be lost
    when the bag closes.  Bounded by ``limit_s`` of wall time (a message the middleware
    dropped never comes; :func:`describe_shortfalls` reports it).
    """
    counts = recorder.data.counts
    deadline = time.monotonic() + limit_s
    while time.monotonic() < deadline:
        if all(counts.get(t, 0) >= n for t, n in published.items()):
            break
        executor.spin_once(timeout_sec=0.05)


def describe_shortfalls(published: dict, recorded: dict, cycles: int, planned: int,
                        period_ns: int) -> list[str]:
    """Return one sentence per shortfall of a run: messages not recorded, cycles not run."""
    out = []
    short = {t: (recorded.get(t, 0), n) for t, n in published.items()
             if recorded.get(t, 0) < n}
    if short:
        got = sum(r for r, _ in short.values())
        sent = sum(n for _, n in short.values())
        out.append(f'recorded {got} of {sent} messages published on '
                   f'{", ".join(sorted(short))}: {sent - got} lost')
    if cycles < planned:
        out.append(f'ran {cycles} of {planned} planned control cycles '
                   f'({cycles * period_ns * 1e-9:.4g} of {planned * period_ns * 1e-9:.4g} s '
                   'of scenario): cycles came late or not at all, as on a busy machine in '
                   'real time; the metrics cover the cycles that ran')
    return out
