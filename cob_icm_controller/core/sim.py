"""The closed loop without ROS: scenario -> controller -> wheel set points -> plant."""

from __future__ import annotations

from dataclasses import dataclass, field
import sys
import time

import numpy as np

from .base import BaseConfig, BaseModel, WheelState
from .controllers import ControllerConfig, make_controller
from .controllers.common import limit_targets
from .metrics import compute_metrics
from .plant import PlantConfig, WheelModulePlant
from .scenarios import Scenario


@dataclass
class SimLog:
    """Per-cycle arrays of a closed-loop run (K cycles, N wheels)."""

    t: np.ndarray                 # (K,) s, when each command was given
    target: np.ndarray            # (K, 3) raw target (rho, phi, theta)
    target_limited: np.ndarray    # (K, 3) scaled to the limits
    target_index: np.ndarray      # (K,)
    icm: np.ndarray               # (K, 3) controlled ICM state
    steer_angle_cmd: np.ndarray   # (K, N)
    steer_rate_cmd: np.ndarray    # (K, N)
    drive_rate_cmd: np.ndarray    # (K, N)
    steer_angle: np.ndarray       # (K, N) actual, one cycle later
    steer_rate: np.ndarray        # (K, N)
    drive_rate: np.ndarray        # (K, N)
    error: np.ndarray             # (K, 2) (phi, theta) control error
    force: np.ndarray             # (K, 2)
    velocity: np.ndarray          # (K, 2)


@dataclass
class SimResult:
    """A finished run: its log, metrics and the objects that produced it."""

    log: SimLog
    metrics: dict
    scenario: Scenario
    model: BaseModel
    controller_config: ControllerConfig = field(default_factory=ControllerConfig)


def simulate(scenario: Scenario, controller: str = 'paper', *,
             base: BaseConfig | None = None,
             controller_config: ControllerConfig | None = None,
             plant_config: PlantConfig | None = None,
             rate_hz: float = 20.0,
             initial_state: WheelState | None = None,
             progress: bool = False) -> SimResult:
    """Run ``scenario`` in closed loop and return the log and the section-5 metrics."""
    if not (np.isfinite(rate_hz) and 0.1 <= rate_hz <= 10000.0):
        raise ValueError(f'rate_hz must be within [0.1, 10000], got {rate_hz!r}')
    base = base or BaseConfig()
    controller_config = controller_config or ControllerConfig()
    model = BaseModel(base)
    dt = 1.0 / rate_hz
    ctrl = make_controller(controller, model, controller_config, dt)
    plant = WheelModulePlant(base, plant_config or PlantConfig(), initial_state)
    ctrl.reset(plant.state)
    k_total = int(round(scenario.duration / dt))
    if k_total < 1:
        raise ValueError(f'a duration of {scenario.duration:g} s is shorter than one control '
                         f'cycle ({dt:g} s)')
    n = model.n
    times = np.arange(k_total) * dt
    index = scenario.index(times)
    target = scenario.targets[index]
    out = {name: np.empty((k_total, n)) for name in
           ('steer_angle_cmd', 'steer_rate_cmd', 'drive_rate_cmd',
            'steer_angle', 'steer_rate', 'drive_rate')}
    icm = np.empty((k_total, 3))
    target_limited = limit_targets(model, scenario.targets)[index]
    debug = {name: np.empty((k_total, 2)) for name in ('error', 'force', 'velocity')}
    wall0 = time.perf_counter()
    next_report = wall0 + 2.0
    state = plant.state
    initial_twist = model.forward(state.steer_angle, state.steer_rate, state.drive_rate)[0]
    # the per-cycle rows are kept as references and copied into the log arrays a block at a
    # time (one numpy call per block instead of one per row); only for controllers that
    # promise fresh arrays every cycle (``fresh_outputs``), others are copied at once
    block = 512 if getattr(ctrl, 'fresh_outputs', False) else 1
    step, command, advance = ctrl.step, plant.command, plant.advance
    names = ('steer_angle_cmd', 'steer_rate_cmd', 'drive_rate_cmd',
             'steer_angle', 'steer_rate', 'drive_rate')
    logs = [out[name] for name in names] + [icm] + [debug[name] for name in debug]
    rows = [[] for _ in logs]
    (a_cmd, r_cmd, d_cmd, a_state, r_state, d_state, icm_rows, error_rows, force_rows,
     velocity_rows) = rows
    start = 0

    def flush(stop):
        if stop == start:
            return
        for log, refs in zip(logs, rows):
            log[start:stop] = refs
            refs.clear()

    for k in range(k_total):
        cmd = step(target[k], state)
        command(cmd)
        state = advance(dt)
        a_cmd.append(cmd.steer_angle)
        r_cmd.append(cmd.steer_rate)
        d_cmd.append(cmd.drive_rate)
        a_state.append(state.steer_angle)
        r_state.append(state.steer_rate)
        d_state.append(state.drive_rate)
        icm_rows.append(ctrl.icm)
        info = ctrl.debug
        error_rows.append(info['error'])
        force_rows.append(info['force'])
        velocity_rows.append(info['velocity'])
        if len(a_cmd) == block:
            flush(k + 1)
            start = k + 1
        if progress and (k & 255) == 0 and time.perf_counter() > next_report:
            wall = time.perf_counter() - wall0
            tty = sys.stderr.isatty()
            line = (f'sim {scenario.name}/{controller}: {times[k]:8.1f} of '
                    f'{scenario.duration:.0f} s simulated ({100.0 * k / k_total:4.1f} %), '
                    f'{wall:5.1f} s wall')
            # on a terminal one line rewritten in place, in a log a line every 10 s
            print('\r' + line if tty else line, end='' if tty else '\n', file=sys.stderr,
                  flush=True)
            next_report += 1.0 if tty else 10.0
    flush(k_total)
    wall = time.perf_counter() - wall0
    if progress and wall > 2.0 and sys.stderr.isatty():
        print(file=sys.stderr)
    log = SimLog(t=times, target=target, target_limited=target_limited, target_index=index,
                 icm=icm, error=debug['error'], force=debug['force'],
                 velocity=debug['velocity'], **out)
    metrics = compute_metrics(model, t_actual=times + dt, steer_rate_cmd=log.steer_rate_cmd,
                              drive_rate_cmd=log.drive_rate_cmd, steer_angle=log.steer_angle,
                              steer_rate=log.steer_rate, drive_rate=log.drive_rate,
                              target_limited=target_limited, target_index=index,
                              target_times=scenario.times, initial_twist=initial_twist)
    metrics.update({'sim_time': k_total * dt, 'wall_time': wall, 'cycles': k_total,
                    'plant_clipped_steps': plant.clipped_steps,
                    # the sphere controller's own last-resort clips (0 for the others)
                    'controller_clipped_cycles': getattr(ctrl, 'clipped_cycles', 0),
                    'controller': controller, 'scenario': scenario.name,
                    'seed': scenario.seed})
    return SimResult(log, metrics, scenario, model, controller_config)
