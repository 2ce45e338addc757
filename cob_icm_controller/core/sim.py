"""The closed loop without ROS: scenario -> controller -> wheel set points -> plant."""

from __future__ import annotations

from dataclasses import dataclass, field
import struct
import sys
import time

import numpy as np

from .base import BaseConfig, BaseModel, WheelState
from .controllers import ControllerConfig, make_controller
from .controllers.common import limit_targets
from .guard import OutputGuard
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


def _advance_capturing(plant, dt: float, captures, start_states):
    """Advance the plant one cycle, storing its wheel states at the given offsets (s).

    ``captures`` are (target, offset) pairs; ``start_states`` (3, T, N) receives the steer
    angles, steer rates and drive rates.  Returns the end states as three lists.
    """
    done = 0.0
    for j, offset in sorted(captures, key=lambda c: c[1]):
        if offset > done:
            plant.advance_values(offset - done)
            done = offset
        state = plant.state
        start_states[0, j], start_states[1, j], start_states[2, j] = (
            state.steer_angle, state.steer_rate, state.drive_rate)
    angle, rate, _, drive_rate = plant.advance_values(dt - done)
    return angle, rate, drive_rate


def simulate(scenario: Scenario, controller: str = 'paper', *,
             base: BaseConfig | None = None,
             controller_config: ControllerConfig | None = None,
             plant_config: PlantConfig | None = None,
             rate_hz: float = 20.0,
             initial_state: WheelState | None = None,
             progress: bool = False, guard: bool = False) -> SimResult:
    """Run ``scenario`` in closed loop and return the log and the section-5 metrics.

    ``guard``: pass every command through the output guard (core.guard.OutputGuard), as
    icm_controller does, measured state = the plant's; ``guard_corrected_cycles`` in the
    metrics counts the cycles it changed.
    """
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
    # controllers with a list fast path (paper, direct) run without numpy in the loop: each
    # cycle's log row is packed into one byte buffer, turned into the log arrays at the end
    output_guard = OutputGuard(base, dt) if guard else None
    fast = (hasattr(ctrl, 'step_lists') and hasattr(plant, 'advance_values')
            and output_guard is None)
    step, command, advance = ctrl.step, plant.command, plant.advance
    if fast:
        step_lists, command_values, advance_values = (ctrl.step_lists, plant.command_values,
                                                      plant.advance_values)
        icm_values, debug_values = ctrl.icm_values, ctrl.debug_values
        point_rows, command_rows = getattr(ctrl, 'point_rows', None), plant.command_rows
        width = 6 * n + 3 + 6
        pack = struct.Struct(f'{width}d').pack
        packed = bytearray()
        target_rows = target.tolist()
    # the wheel states each target's reference time starts from: when its first command
    # takes effect (the target's start plus the command delay); cycle -> [(target, offset)]
    delay = plant.config.delay
    n_targets = len(scenario.times)
    start_states = np.full((3, n_targets, n), np.nan)
    capture: dict = {}
    for j, k0 in enumerate(np.searchsorted(index, np.arange(n_targets))):
        if k0 < k_total and index[k0] == j:
            due = times[k0] + delay
            kc = int(np.floor(due / dt + 1e-9))
            offset = max(due - kc * dt, 0.0)
            if offset < 1e-12 * max(1.0, dt):
                offset = 0.0
            if kc < k_total:
                capture.setdefault(kc, []).append((j, offset))
    for k in range(k_total):
        if fast:
            values = step_lists(target_rows[k])
            rows = point_rows() if point_rows is not None else None
            if rows is None:
                command_values(*values)
            else:                   # a command of several points
                command_rows(rows)
            if k in capture:
                p_angle, p_rate, p_drive_rate = _advance_capturing(
                    plant, dt, capture[k], start_states)
            else:
                p_angle, p_rate, _, p_drive_rate = advance_values(dt)
            packed += pack(*values[0], *values[1], *values[4], *p_angle, *p_rate,
                           *p_drive_rate, *icm_values(), *debug_values())
        else:
            cmd = step(target[k], state)
            if output_guard is not None:
                cmd = output_guard.apply(cmd, state, dt if k else None)
            command(cmd)
            if k in capture:
                _advance_capturing(plant, dt, capture[k], start_states)
                state = plant.state
            else:
                state = advance(dt)
            out['steer_angle_cmd'][k] = cmd.steer_angle
            out['steer_rate_cmd'][k] = cmd.steer_rate
            out['drive_rate_cmd'][k] = cmd.drive_rate
            out['steer_angle'][k] = state.steer_angle
            out['steer_rate'][k] = state.steer_rate
            out['drive_rate'][k] = state.drive_rate
            icm[k] = ctrl.icm
            for name in debug:
                debug[name][k] = ctrl.debug[name]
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
    if fast:
        rows = np.frombuffer(bytes(packed), dtype=float).reshape(k_total, width)
        column = 0
        for name, size in (('steer_angle_cmd', n), ('steer_rate_cmd', n),
                           ('drive_rate_cmd', n), ('steer_angle', n), ('steer_rate', n),
                           ('drive_rate', n)):
            out[name][:] = rows[:, column:column + size]
            column += size
        icm[:] = rows[:, column:column + 3]
        column += 3
        for name in ('error', 'force', 'velocity'):
            debug[name][:] = rows[:, column:column + 2]
            column += 2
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
                              target_times=scenario.times, initial_twist=initial_twist,
                              delay=delay, start_states=tuple(start_states))
    metrics.update({'sim_time': k_total * dt, 'wall_time': wall, 'cycles': k_total,
                    'plant_clipped_steps': plant.clipped_steps,
                    # the sphere controller's own last-resort clips (0 for the others)
                    'controller_clipped_cycles': getattr(ctrl, 'clipped_cycles', 0),
                    **({'guard_corrected_cycles': output_guard.corrected}
                       if output_guard is not None else {}),
                    'controller': controller, 'scenario': scenario.name,
                    'seed': scenario.seed})
    return SimResult(log, metrics, scenario, model, controller_config)
