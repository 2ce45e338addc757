"""``cob-icm demo``: icm_controller, fake_base, scenario_player and a recorder in one process.

The nodes are the real ones (the executables' classes) on in-process SingleThreadedExecutors.
With ``fast`` fake_base is the time master and a :class:`~.lockstep.LockstepDriver` steps
simulated time as fast as the callbacks go (the scenario player in the first stage, the
controller, fake base and recorder in the second); without it every node runs on the wall
clock, in real time.

The recorder subscribes to every topic of the run, writes each message into a rosbag2 bag
(``<out>/<run-name>/``, log time from its node clock) and keeps what the CONTRACT section-5
metrics need: the commanded rates from ``wheel_commands``, the actual wheel states from
``joint_states``, the tracked targets from ``icm_target`` and the controlled ICM from
``icm_state``.  The metrics are computed from those topics with ``core.metrics``; the
figures (``plots.plot_run``) go to ``<out>/<run-name>/figures/``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import datetime
import json
from pathlib import Path
import sys
import time
from typing import Callable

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
from . import convert
from .controller_node import IcmControllerNode
from .fake_base_node import FakeBaseNode
from .lockstep import (
    LockstepDriver, LockstepTimeout, controller_settled, spin_until, spin_until_idle)
from .runtime import QOS, StartupError, one_line, parameter_list
from .scenario_player import ScenarioPlayerNode


class DemoError(ValueError):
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


@dataclass
class Recorded:
    """What the metrics need, per topic, in arrival order (stamps in ns)."""

    command_log_ns: list = field(default_factory=list)        # the scenario's Twist topic
    cmd_stamp: list = field(default_factory=list)             # wheel_commands
    cmd_steer_angle: list = field(default_factory=list)
    cmd_steer_rate: list = field(default_factory=list)
    cmd_drive_rate: list = field(default_factory=list)
    js_stamp: list = field(default_factory=list)              # joint_states
    js_steer_angle: list = field(default_factory=list)
    js_steer_rate: list = field(default_factory=list)
    js_drive_rate: list = field(default_factory=list)
    target: dict = field(default_factory=dict)                # icm_target: stamp -> (3,)
    icm: dict = field(default_factory=dict)                   # icm_state: stamp -> (3,)
    counts: dict = field(default_factory=dict)                # topic -> messages


class RecorderNode(Node):
    """Subscribes (raw) to the run's topics; writes the bag and keeps the metric inputs."""

    def __init__(self, topics: list[tuple[str, type]], *, command_topic: str,
                 steer_joints, drive_joints, bag=None, context=None,
                 overrides: dict | None = None) -> None:
        """Subscribe to ``topics`` ((resolved name, message class) pairs)."""
        super().__init__('demo_recorder', context=context, start_parameter_services=False,
                         parameter_overrides=parameter_list(overrides))
        self.bag = bag
        self.data = Recorded()
        self.steer_joints = tuple(steer_joints)
        self.drive_joints = tuple(drive_joints)
        self.command_topic = command_topic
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
            if is_command:
                self.data.command_log_ns.append(log_ns)
            if keep is not None:
                keep(deserialize_message(data, msg_type))
        return on_message

    def _keep_command(self, msg) -> None:
        cmd = convert.wheel_command(msg, self.steer_joints, self.drive_joints)
        d = self.data
        d.cmd_stamp.append(convert.stamp_ns(msg.header.stamp))
        d.cmd_steer_angle.append(cmd.steer_angle)
        d.cmd_steer_rate.append(cmd.steer_rate)
        d.cmd_drive_rate.append(cmd.drive_rate)

    def _keep_joint_state(self, msg) -> None:
        state = convert.wheel_state(msg, self.steer_joints, self.drive_joints)
        d = self.data
        d.js_stamp.append(convert.stamp_ns(msg.header.stamp))
        d.js_steer_angle.append(state.steer_angle)
        d.js_steer_rate.append(state.steer_rate)
        d.js_drive_rate.append(state.drive_rate)

    @staticmethod
    def _keep_vector(store: dict, msg) -> None:
        store[convert.stamp_ns(msg.header.stamp)] = convert.vector3_array(msg)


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


def topic_run(data: Recorded, start_ns: int, end_ns: int, period_ns: int) -> TopicRun:
    """Pair each controller cycle in [start_ns, end_ns) with the wheel states one period later.

    The actual sample of a cycle is the last joint_states stamped at or before the next
    cycle, what the controller's next cycle would see.
    """
    stamps = np.asarray(data.cmd_stamp, dtype=np.int64)
    js_all = np.asarray(data.js_stamp, dtype=np.int64)
    if stamps.size == 0 or js_all.size == 0:
        raise DemoError('no wheel_commands or joint_states were recorded (did the nodes connect?)')
    order = np.argsort(js_all, kind='stable')
    js = js_all[order]
    pick = np.searchsorted(js, stamps + period_ns, side='right') - 1
    valid = (stamps >= start_ns) & (stamps < end_ns) & (pick >= 0)
    valid &= js[np.maximum(pick, 0)] > stamps
    valid &= np.array([s in data.target and s in data.icm for s in stamps.tolist()])
    k = np.flatnonzero(valid)
    if k.size == 0:
        raise DemoError('no complete control cycle was recorded (did the nodes connect?)')
    pick = order[pick[k]]
    target = np.array([data.target[s] for s in stamps[k].tolist()])
    change = np.concatenate([[True], np.any(np.diff(target, axis=0) != 0.0, axis=1)])
    t = (stamps[k] - start_ns) * 1e-9
    return TopicRun(
        t=t, t_actual=(js_all[pick] - start_ns) * 1e-9,
        target=target, icm=np.array([data.icm[s] for s in stamps[k].tolist()]),
        steer_rate_cmd=np.asarray(data.cmd_steer_rate)[k],
        drive_rate_cmd=np.asarray(data.cmd_drive_rate)[k],
        steer_angle=np.asarray(data.js_steer_angle)[pick],
        steer_rate=np.asarray(data.js_steer_rate)[pick],
        drive_rate=np.asarray(data.js_drive_rate)[pick],
        target_index=np.cumsum(change) - 1, target_times=t[change])


def run_metrics(model: BaseModel, run: TopicRun) -> dict:
    """Return the CONTRACT section-5 metrics of a run measured on the topics."""
    return compute_metrics(model, t_actual=run.t_actual, steer_rate_cmd=run.steer_rate_cmd,
                           drive_rate_cmd=run.drive_rate_cmd, steer_angle=run.steer_angle,
                           steer_rate=run.steer_rate, drive_rate=run.drive_rate,
                           target_limited=run.target, target_index=run.target_index,
                           target_times=run.target_times)


# ---------------------------------------------------------------------------- run
@dataclass
class DemoResult:
    """A finished demo: metrics, the arrays they came from, where bag and figures went."""

    metrics: dict
    run: TopicRun
    bag: Path | None
    figures: list
    messages: int


def run_name(scenario: str, out: Path) -> str:
    """Return a new run name under ``out``: demo_<scenario>_<YYYYmmdd_HHMMSS>[_n]."""
    base = f'demo_{scenario}_{datetime.datetime.now():%Y%m%d_%H%M%S}'
    name, k = base, 1
    while (out / name).exists():
        k += 1
        name = f'{base}_{k}'
    return name


def _progress_printer(label: str, total: float, enabled: bool):
    wall0 = time.perf_counter()
    state = {'next': wall0 + 2.0, 'printed': False}

    def report(sim_s: float) -> None:
        now = time.perf_counter()
        if enabled and now >= state['next']:
            print(f'\r{label}: {sim_s:7.1f} of {total:.0f} s ({100.0 * sim_s / total:4.1f} %), '
                  f'{now - wall0:5.1f} s wall', end='', file=sys.stderr, flush=True)
            state['next'] = now + 1.0
            state['printed'] = True

    def finish() -> None:
        if state['printed']:
            print(file=sys.stderr)
    return report, finish


def run_demo(scenario: str = 'fig8', *, duration: float | None = None, seed: int | None = None,
             controller: str | None = None, out: str | Path = 'runs', fast: bool = True,
             config: str | None = None, record: bool = True, plot: bool = True,
             progress: bool = False, reaction_timeout: float = 5.0) -> DemoResult:
    """Run the scenario through icm_controller and fake_base; return the topic-measured metrics.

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
        except StartupError as exc:
            raise DemoError(str(exc)) from None
        name = run_name(scene.name, out)
        bag = open_bag(out / name) if record else None
        topics = [(player.publisher.topic_name, player.publisher.msg_type)]
        topics += [(p.topic_name, p.msg_type) for p in (
            ctrl.wheel_commands_pub, ctrl.icm_state_pub, ctrl.icm_target_pub,
            ctrl.cmd_vel_active_pub, ctrl.diagnostics_pub, fake.joint_states_pub,
            fake.odom_pub, fake.slip_pub)]
        if fake.clock_pub is not None:
            topics.append((fake.clock_pub.topic_name, fake.clock_pub.msg_type))
        base = ctrl.settings.base
        recorder = RecorderNode(topics, command_topic=player.publisher.topic_name,
                                steer_joints=base.steer_joints, drive_joints=base.drive_joints,
                                bag=bag, context=context, overrides={'use_sim_time': fast})
        nodes.append(recorder)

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
        connected = (lambda: player.publisher.get_subscription_count() >= 2
                     and ctrl.wheel_commands_pub.get_subscription_count() >= 2
                     and fake.joint_states_pub.get_subscription_count() >= 2)
        spin_until(main_ex, connected, 5.0, 'in-process topic matching')
        if fast:
            spin_until_idle(record_ex, 5.0)

        period_ns = int(round(1e9 / ctrl.settings.rate_hz))
        label = f'demo {scene.name}'
        report, finish = _progress_printer(label, scene.duration, progress)
        wall0 = time.perf_counter()
        if fast:
            driver = LockstepDriver(fake, [(source_ex, player.settled),
                                           (main_ex, controller_settled(ctrl, fake))],
                                    reaction_timeout=reaction_timeout, drain=[record_ex])
            driver.run_until(lambda t: player.finished,
                             progress=lambda t: report(player.scenario_time(t)))
        else:
            while not player.finished:
                main_ex.spin_once(timeout_sec=0.05)
                report(player.scenario_time(ctrl.get_clock().now().nanoseconds))
            # the wheel states after the last cycle
            last = ctrl.last_cycle_ns or 0
            spin_until(main_ex, lambda: bool(recorder.data.js_stamp)
                       and recorder.data.js_stamp[-1] >= last + period_ns, 2.0,
                       'final joint_states')
        wall = time.perf_counter() - wall0
        finish()
        data = recorder.data
        if not data.command_log_ns:
            raise DemoError('the scenario player\'s commands were not recorded')
        start_ns = data.command_log_ns[0]
        end_ns = start_ns + int(round(scene.duration * 1e9))
        run = topic_run(data, start_ns, end_ns, period_ns)
        model = ctrl.settings.model
        metrics = run_metrics(model, run)
        metrics.update({'sim_time': len(run.t) * period_ns * 1e-9, 'wall_time': wall,
                        'cycles': int(len(run.t)), 'controller': ctrl.settings.controller,
                        'scenario': scene.name, 'seed': scene.seed})
        messages = sum(data.counts.values())
        bag_path = None
        if bag is not None:
            bag.close()
            bag_path = bag.path
        figures = []
        if plot:
            from ..plots import actual_icm, plot_run
            fig_dir = (out / name / 'figures') if bag_path is not None else (out / name)
            actual = actual_icm(model, run.steer_angle, run.steer_rate, run.drive_rate)
            figures = plot_run(fig_dir, model, ctrl.settings.controller_config.gains, t=run.t,
                               target=run.target, icm=run.icm,
                               steer_rate_cmd=run.steer_rate_cmd, actual=actual,
                               title=f'({scene.name}, {ctrl.settings.controller}, ROS)')
            (fig_dir / 'metrics.json').write_text(json.dumps(_clean(metrics), indent=1) + '\n')
        return DemoResult(metrics, run, bag_path, figures, messages)
    except LockstepTimeout as exc:
        raise DemoError(f'a node stopped reacting: {exc}') from None
    finally:
        if bag is not None and not bag.closed:
            bag.close()
        for executor in executors:
            executor.shutdown(timeout_sec=0.1)
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown(context=context)


def _clean(value):
    """Return ``value`` with numpy scalars as Python numbers and non-finite floats as None."""
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if hasattr(value, 'item'):
        value = value.item()
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value
