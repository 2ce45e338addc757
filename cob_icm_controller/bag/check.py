"""``replay --check``: recompute a recorded run's wheel_commands with the controller core.

A bag recorded with icm_controller's ``cycle_inputs`` (every recording of the controller's
topics: ``cob-icm demo``, ``cob-icm record -a``) holds, per cycle, what the core and the
output guard took in -- the arbitrated target, the measured wheel states, whether the core
was reset from the measurement, the guard's time step, whether the measurement was fresh
for it and whether it held a previous command.  :func:`check_run` then re-runs the core and
the guard on exactly those inputs and compares each command with the wheel_commands of the
same stamp, so any run checks clean whatever its timing (real time, separate processes,
stalls), and a difference names the first cycle and joint where it appears.

A bag without ``cycle_inputs`` is recomputed as a closed loop instead: the recorded Twist
commands fed through arbitration, the core and the wheel-module plant.  That matches only a
lockstep run (``cob-icm demo --fast``, a simulation), under this convention:

1. *Cycles* are the recorded ``wheel_commands`` header stamps, put on the grid
   ``t_0 + k / rate_hz``; a second message in one slot (the rest command at shutdown) is
   left out.  The first cycle resets the core from the measured wheel states.
2. *Commands* are the Twists on the controller's sources at their log times: a command
   logged at ``t`` is seen by every cycle at ``T >= t`` and fresh while
   ``T - t < command_timeout``; the highest priority wins, in a tie the later one.
3. *The plant* starts at the first ``joint_states`` and advances in the fake base's steps;
   its state is the measurement of the core and of the output guard (fresh every cycle).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import os
from typing import Any

import numpy as np

from .runlog import RecordedRun, load_run
from .schema import BagError

__all__ = ['CheckReport', 'check_run', 'replay_cycles', 'run_closed_loop']

CYCLE_INPUTS = 'cycle_inputs'
#: the entries after the joints in cycle_inputs: without, then with the output guard's
_EXTRA = ('target_rho', 'target_phi', 'target_theta', 'elapsed')
_EXTRA_GUARDED = _EXTRA + ('guard_elapsed', 'guard_measured', 'guard_previous',
                           'guard_period', 'guard_lag', 'guard_corrected')

DEFAULT_TOLERANCE = 1e-6


@dataclass
class CheckReport:
    """Max abs differences between recomputed and recorded values, per field."""

    path: str
    cycles: int
    tolerance: float
    differences: dict[str, float]            # wheel_commands fields (the verdict)
    information: dict[str, float]            # icm_state, icm_target, joint_states
    inputs: dict[str, int]                   # source topic -> command messages
    skipped_duplicates: int = 0
    missing_cycles: int = 0
    controller: str = ''
    notes: list[str] = field(default_factory=list)
    method: str = 'closed loop'              # or 'cycle inputs'
    first_difference: str = ''               # the first cycle and joint over the tolerance
    guard_corrected: int = 0                 # cycles the recorded output guard corrected

    @property
    def max_difference(self) -> float:
        """Return the largest wheel_commands difference."""
        return max(self.differences.values(), default=0.0)

    @property
    def ok(self) -> bool:
        """Return whether every wheel_commands difference is within the tolerance."""
        return self.cycles > 0 and self.max_difference <= self.tolerance

    def lines(self) -> list[str]:
        """Return the report as lines of text."""
        if self.method == 'cycle inputs':
            out = [f'{self.path}: {self.cycles} cycles recomputed with controller '
                   f'{self.controller!r} from the recorded cycle inputs']
        else:
            out = [f'{self.path}: {self.cycles} cycles recomputed with controller '
                   f'{self.controller!r} in a closed loop; command inputs: '
                   + (', '.join(f'{k} ({v})' for k, v in self.inputs.items()) or 'none')]
        out.append('max |recomputed - recorded|:')
        for name, value in self.differences.items():
            out.append(f'  wheel_commands {name:<20} {value:.3e}')
        for name, value in self.information.items():
            out.append(f'  {name:<35} {value:.3e}  (information)')
        out.extend(f'note: {n}' for n in self.notes)
        if self.first_difference and not self.ok:
            out.append(f'first difference: {self.first_difference}')
        verdict = 'OK' if self.ok else 'MISMATCH'
        out.append(f'{verdict}: max difference {self.max_difference:.3e} '
                   f'(tolerance {self.tolerance:g})')
        return out

    def as_dict(self) -> dict[str, Any]:
        """Return the report as a JSON-ready dict."""
        return {'path': self.path, 'cycles': self.cycles, 'controller': self.controller,
                'tolerance': self.tolerance, 'ok': self.ok,
                'max_difference': self.max_difference, 'differences': self.differences,
                'information': self.information, 'inputs': self.inputs,
                'skipped_duplicates': self.skipped_duplicates,
                'missing_cycles': self.missing_cycles, 'notes': self.notes,
                'method': self.method, 'first_difference': self.first_difference,
                'guard_corrected': self.guard_corrected}


@dataclass
class _Settings:
    """What the closed loop needs from the parameter file."""

    base: Any
    model: Any
    controller_config: Any
    plant_config: Any
    controller: str
    rate_hz: float
    command_timeout_ns: int
    sources: tuple[str, ...]
    priorities: tuple[int, ...]
    plant_step_ns: int
    initial_steer_angles: np.ndarray


def _settings(config: Any, controller: str | None) -> _Settings:
    """Load the parameter file (the nodes' parameter names and defaults)."""
    from ..core.base import BaseModel
    from ..core.config import load_all, load_params
    from ..core.controllers import CONTROLLERS
    base, ctrl_cfg, plant_cfg, params = load_all(config)
    name = controller or str(params.get('controller', 'paper'))
    if name not in CONTROLLERS:
        raise BagError(f"unknown controller '{name}'; choose from "
                       f"{', '.join(sorted(CONTROLLERS))}")
    fake = load_params(config, 'fake_base')
    rate_hz = float(params.get('rate_hz', 20.0))
    fake_rate = float(fake.get('rate_hz', 100.0))
    if not (np.isfinite(rate_hz) and rate_hz > 0 and np.isfinite(fake_rate) and fake_rate > 0):
        raise BagError('rate_hz of icm_controller and fake_base must be positive')
    default_sources = ('cmd_vel/joy', 'cmd_vel/arm', 'cmd_vel/nav', 'cmd_vel')
    sources = tuple(str(s) for s in params.get('sources', default_sources))
    priorities = tuple(int(p) for p in params.get('priorities', (100, 50, 10, 0)))
    if len(sources) != len(priorities):
        raise BagError('parameters sources and priorities must have the same length')
    n = base.n_wheels
    angles = list(fake.get('initial_steer_angles', []) or [0.0] * n)
    if len(angles) != n:
        raise BagError(f'parameter initial_steer_angles needs {n} values')
    return _Settings(
        base=base, model=BaseModel(base), controller_config=ctrl_cfg, plant_config=plant_cfg,
        controller=name, rate_hz=rate_hz,
        command_timeout_ns=int(float(params.get('command_timeout', 0.5)) * 1e9),
        sources=sources, priorities=priorities,
        plant_step_ns=int(round(1e9 / fake_rate)),
        initial_steer_angles=np.array(angles, dtype=float))


def _cycles(stamps: np.ndarray, period_ns: int) -> tuple[np.ndarray, int, int]:
    """Return (indices of the cycle messages, duplicates left out, missing grid slots)."""
    order = np.argsort(stamps, kind='stable')
    t0 = int(stamps[order[0]])
    slots = np.rint((stamps[order] - t0) / period_ns).astype(np.int64)
    keep = np.ones(len(order), dtype=bool)
    keep[1:] = slots[1:] != slots[:-1]
    kept = slots[keep]
    missing = int(np.sum(np.maximum(np.diff(kept) - 1, 0))) if len(kept) > 1 else 0
    return order[keep], int(np.sum(~keep)), missing


def run_closed_loop(run: RecordedRun, settings: _Settings) -> dict[str, Any]:
    """Recompute the run's cycles; return recomputed and matched recorded arrays."""
    from ..core.base import WheelState
    from ..core.controllers import make_controller
    from ..core.guard import OutputGuard
    from ..core.icm import twist_to_icm
    from ..core.plant import WheelModulePlant
    s = settings
    n = s.base.n_wheels
    recorded = run.wheel_commands
    period_ns = int(round(1e9 / s.rate_hz))
    index, duplicates, missing = _cycles(recorded.stamp_ns, period_ns)
    cycle_ns = recorded.stamp_ns[index]

    joints = run.joint_states
    js_order = (np.argsort(joints.stamp_ns, kind='stable')
                if joints is not None and len(joints.stamp_ns) else None)
    if js_order is not None and joints.stamp_ns[js_order[0]] <= cycle_ns[0]:
        first = js_order[0]
        origin_ns = int(joints.stamp_ns[first])
        pos, vel = joints.position[first], joints.velocity[first]
        initial = WheelState(pos[:n].copy(), vel[:n].copy(), pos[n:].copy(), vel[n:].copy())
    else:
        origin_ns = int(cycle_ns[0])
        initial = WheelState(s.initial_steer_angles.copy(), np.zeros(n), np.zeros(n),
                             np.zeros(n))
    plant = WheelModulePlant(s.base, s.plant_config, initial)
    ctrl = make_controller(s.controller, s.model, s.controller_config, 1.0 / s.rate_hz)
    # the controller's output guard, the plant's state as its (always fresh) measurement
    guard = OutputGuard(s.base, 1.0 / s.rate_hz)
    step_ns = s.plant_step_ns
    step_s = step_ns * 1e-9

    # joint_states comparisons, when the plant passes their stamps
    js_stamps = joints.stamp_ns[js_order] if js_order is not None else np.zeros(0, np.int64)
    js_next = 0
    js_diff = [0.0, 0.0]
    js_compared = 0

    def compare_joint_states(now_ns: int) -> None:
        nonlocal js_next, js_compared
        while js_next < len(js_stamps) and js_stamps[js_next] <= now_ns:
            if js_stamps[js_next] == now_ns:
                k = js_order[js_next]
                state = plant.state
                pos = np.concatenate([state.steer_angle, state.drive_angle])
                vel = np.concatenate([state.steer_rate, state.drive_rate])
                js_diff[0] = max(js_diff[0], float(np.max(np.abs(pos - joints.position[k]))))
                js_diff[1] = max(js_diff[1], float(np.max(np.abs(vel - joints.velocity[k]))))
                js_compared += 1
            js_next += 1

    plant_ns = origin_ns
    compare_joint_states(plant_ns)
    inputs = run.inputs
    next_input = 0
    latest: list[tuple[int, np.ndarray] | None] = [None] * len(s.sources)
    target = np.zeros(3)
    K = len(cycle_ns)
    out = {name: np.empty((K, 2 * n)) for name in ('position', 'velocity', 'acceleration')}
    icm_state = np.empty((K, 3))
    icm_target = np.empty((K, 3))
    for k, t_ns in enumerate(int(t) for t in cycle_ns):
        while plant_ns + step_ns <= t_ns:           # the fake base's steps
            plant.advance(step_s)
            plant_ns += step_ns
            compare_joint_states(plant_ns)
        if plant_ns < t_ns:                          # off the plant's grid (wall-clock runs)
            plant.advance((t_ns - plant_ns) * 1e-9)
            plant_ns = t_ns
            compare_joint_states(plant_ns)
        while next_input < len(inputs) and inputs[next_input][0] <= t_ns:
            log_ns, source, twist = inputs[next_input]
            latest[source] = (log_ns, twist)
            next_input += 1
        measured = plant.state
        if k == 0:
            ctrl.reset(measured)
            target = np.array([0.0, ctrl.phi, ctrl.theta])
        best = None
        for i, entry in enumerate(latest):
            if entry is None:
                continue
            age = t_ns - entry[0]
            if not 0 <= age < s.command_timeout_ns:
                continue
            key = (s.priorities[i], entry[0])
            if best is None or key > best[0]:
                best = (key, entry[1])
        if best is None:
            target = np.array([0.0, target[1], target[2]])
        else:
            icm = twist_to_icm(best[1], s.model.d_max, target[1], target[2])
            target = np.array([float(icm.rho), float(icm.phi), float(icm.theta)])
        cmd = guard.apply(ctrl.step(target, measured), measured,
                          (t_ns - int(cycle_ns[k - 1])) * 1e-9 if k else None)
        icm_state[k] = ctrl.icm
        icm_target[k] = ctrl.limited_target(target)
        plant.command(cmd)
        out['position'][k] = np.concatenate([cmd.steer_angle, cmd.drive_angle])
        out['velocity'][k] = np.concatenate([cmd.steer_rate, cmd.drive_rate])
        out['acceleration'][k] = np.concatenate([cmd.steer_accel, cmd.drive_accel])
    return {'cycle_ns': cycle_ns, 'index': index, 'duplicates': duplicates,
            'missing': missing, 'icm_state': icm_state, 'icm_target': icm_target,
            'joint_states': (js_diff, js_compared), **out}


def _cycle_inputs(path: Any, topic: str, joints: list[str]) -> list[tuple] | None:
    """Return (stamp ns, event, positions, velocities, extras) per recorded cycle.

    ``extras`` maps each entry after the joints (``target_rho`` ... ``guard_corrected``)
    to its value.  None when the bag has no cycle inputs.
    """
    from .reader import BagReader
    reader = BagReader(path, log_problems=False, log_warnings=False)  # said by load_run
    if not any(t.name == topic and t.type == 'sensor_msgs/msg/JointState'
               for t in reader.topic_info()):
        return None
    layouts = {tuple(joints) + extra: extra for extra in (_EXTRA, _EXTRA_GUARDED)}
    n = len(joints)
    rows = []
    for _, _, log_ns, _, msg in reader.decoded([topic]):
        names = tuple(msg.name)
        extra = layouts.get(names)
        if extra is None:
            raise BagError(f'{topic}: the message at {log_ns} ns names ({", ".join(msg.name)}), '
                           f'not the configured base\'s joints and {", ".join(_EXTRA_GUARDED)}')
        if len(msg.position) != len(names) or len(msg.velocity) != len(names):
            raise BagError(f'{topic}: the message at {log_ns} ns has '
                           f'{len(msg.position)} positions and {len(msg.velocity)} velocities '
                           f'for {len(names)} names')
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        position = np.array(msg.position, dtype=float)
        rows.append((int(stamp), str(msg.header.frame_id), position[:n],
                     np.array(msg.velocity, dtype=float)[:n],
                     dict(zip(extra, position[n:].tolist()))))
    rows.sort(key=lambda r: r[0])
    return rows


_FIELDS = (('position', 'positions', 'steer_angle', 'drive_angle'),
           ('velocity', 'velocities', 'steer_rate', 'drive_rate'),
           ('acceleration', 'accelerations', 'steer_accel', 'drive_accel'))


def _recorded_command(recorded: Any, j: int, n: int) -> Any:
    """Return the recorded wheel_commands message ``j`` as a WheelCommand."""
    from ..core.base import WheelCommand
    parts = []
    for what in ('position', 'velocity', 'acceleration'):
        values = getattr(recorded, what)
        row = np.zeros(2 * n) if values is None else np.array(values[j], dtype=float)
        parts.append((row[:n], row[n:]))
    (sa, da), (sr, dr), (sc, dc) = parts
    return WheelCommand(sa, sr, sc, da, dr, dc)


def replay_cycles(rows: list[tuple], recorded: Any, settings: _Settings, joints: list[str],
                  tolerance: float) -> dict[str, Any]:
    """Re-run the core and the output guard on recorded cycle inputs; compare the commands.

    Each cycle the core steps on the recorded target and measurement; the guard (built with
    the recorded period and lag) then holds its command as the node's guard did: with the
    recorded time since the previous command, the measurement only where it was recorded
    as fresh, and the previous command only where the node's guard had one (this replay's
    own previous result, or the recorded command before this cycle when the replay has
    none yet).  Cycles recorded without the guard's inputs compare the core's command.

    Returns the max differences per field, the icm values per cycle, the compared cycles'
    stamps, the first difference over the tolerance (text), notes and the cycles the
    recorded guard corrected.
    """
    from ..core.base import WheelState
    from ..core.controllers import make_controller
    from ..core.guard import OutputGuard
    s = settings
    n = s.base.n_wheels
    ctrl = make_controller(s.controller, s.model, s.controller_config, 1.0 / s.rate_hz)
    guard: OutputGuard | None = None
    where: dict[int, int] = {}
    for index, stamp in enumerate(recorded.stamp_ns.tolist()):
        where.setdefault(int(stamp), index)          # a cycle's command comes first
    order = np.argsort(recorded.stamp_ns, kind='stable')
    sorted_stamps = recorded.stamp_ns[order]
    differences: dict[str, float] = {}
    for what, plural, _, _ in _FIELDS:
        if getattr(recorded, what) is not None:
            differences[f'steer {plural}'] = differences[f'drive {plural}'] = 0.0
    notes: list[str] = []
    first = ''
    started = False
    skipped = without_command = unguarded = corrected = 0
    stamps: list[int] = []
    icm_state: list[Any] = []
    icm_target: list[Any] = []
    t0 = rows[0][0] if rows else 0
    for k, (stamp, event, pos, vel, extra) in enumerate(rows):
        if event == 'rebuilt' and started:
            notes.append(f'the core was rebuilt by a parameter change at cycle {k} '
                         f'({(stamp - t0) * 1e-9:.3f} s): compared up to there')
            break
        measured = WheelState(pos[:n].copy(), vel[:n].copy(), pos[n:2 * n].copy(),
                              vel[n:2 * n].copy())
        if event in ('reseed', 'rebuilt'):
            ctrl.reset(measured)
            started = True
        if not started:
            skipped += 1
            continue
        target = np.array([extra['target_rho'], extra['target_phi'], extra['target_theta']])
        cmd = ctrl.step(target, measured)
        if 'guard_period' in extra:
            period, lag = extra['guard_period'], extra['guard_lag']
            if guard is None or guard.period != period or guard.lag != lag:
                guard = OutputGuard(s.base, period, lag)
            if not extra['guard_previous']:
                guard.forget()
            elif guard.previous is None:
                # the node's guard went on from a command before this replay's first one
                i = int(np.searchsorted(sorted_stamps, stamp)) - 1
                if i >= 0:
                    guard.previous = _recorded_command(recorded, int(order[i]), n)
            elapsed = extra['guard_elapsed']
            cmd = guard.apply(cmd, measured if extra['guard_measured'] else None,
                              None if np.isnan(elapsed) else elapsed)
            corrected += bool(extra['guard_corrected'])
        else:
            unguarded += 1
        j = where.get(stamp)
        if j is None:
            without_command += 1
            continue
        stamps.append(stamp)
        icm_state.append(np.array(ctrl.icm, dtype=float))
        icm_target.append(np.array(ctrl.limited_target(target), dtype=float))
        for what, plural, steer_name, drive_name in _FIELDS:
            theirs = getattr(recorded, what)
            if theirs is None:
                continue
            ours = np.concatenate([getattr(cmd, steer_name), getattr(cmd, drive_name)])
            diff = np.abs(ours - theirs[j])
            for side, part in (('steer', slice(0, n)), ('drive', slice(n, 2 * n))):
                key = f'{side} {plural}'
                differences[key] = max(differences[key], float(diff[part].max()))
            if not first and not np.all(diff <= tolerance):
                i = int(np.argmax(~(diff <= tolerance)))
                side = 'steer' if i < n else 'drive'
                first = (f'cycle {k} at {(stamp - t0) * 1e-9:.3f} s, {side} {what} of '
                         f'{joints[i]}: recomputed {ours[i]:.9g}, recorded {theirs[j][i]:.9g}')
    if skipped:
        notes.append(f'{skipped} cycles before the first reset from the measured wheel states '
                     '(the core state before it is unknown) left out')
    if without_command:
        notes.append(f'{without_command} cycles without a recorded wheel_commands of their stamp')
    if unguarded:
        notes.append(f'{unguarded} cycles recorded without the output guard\'s inputs: '
                     'compared with the core\'s command')
    if corrected:
        notes.append(f'{corrected} cycles in which the output guard corrected the core\'s '
                     'command (recomputed the same way)')
    return {'differences': differences, 'cycle_ns': np.array(stamps, dtype=np.int64),
            'icm_state': np.array(icm_state).reshape(-1, 3),
            'icm_target': np.array(icm_target).reshape(-1, 3), 'first': first,
            'notes': notes, 'guard_corrected': corrected}


def _series_difference(series: Any, cycle_ns: np.ndarray, values: np.ndarray) -> float | None:
    """Return the max abs difference at the cycles a stamped series has (None: none)."""
    if series is None or not len(series.stamp_ns):
        return None
    where = {int(t): i for i, t in enumerate(series.stamp_ns)}   # first wins: no duplicates
    rows = [(k, where[int(t)]) for k, t in enumerate(cycle_ns) if int(t) in where]
    if not rows:
        return None
    ours = values[[r[0] for r in rows]]
    theirs = series.values[[r[1] for r in rows]]
    return float(np.max(np.abs(ours - theirs)))


def check_run(path: str | os.PathLike[str], *, config: Any = None,
              controller: str | None = None, tolerance: float = DEFAULT_TOLERANCE,
              namespace: str | None = None) -> CheckReport:
    """Recompute a recorded run's wheel_commands; return the per-field differences.

    Raises BagError (one line) for an unreadable bag, a bag without wheel_commands, or
    messages that do not fit the configured base; ConfigError for a bad parameter file.
    """
    if not (isinstance(tolerance, (int, float)) and tolerance >= 0):
        raise BagError(f'tolerance must be >= 0, not {tolerance!r}')
    settings = _settings(config, controller)
    base = settings.base
    joints = list(base.steer_joints) + list(base.drive_joints)
    run = load_run(path, joints, sources=settings.sources, namespace=namespace)
    if run.wheel_commands is None or not len(run.wheel_commands.stamp_ns):
        raise BagError(f"bag '{path}' has no messages on {run.namespace}/wheel_commands: "
                       'nothing to check')
    rows = _cycle_inputs(path, f'{run.namespace}/{CYCLE_INPUTS}', joints)
    if rows is not None:
        try:
            replayed = replay_cycles(rows, run.wheel_commands, settings, joints, tolerance)
        except (ValueError, FloatingPointError) as err:
            raise BagError(f"the run in '{path}' cannot be recomputed: {err}") from None
        information = {}
        for name in ('icm_state', 'icm_target'):
            value = _series_difference(getattr(run, name), replayed['cycle_ns'],
                                       replayed[name])
            if value is not None:
                information[name] = value
        return CheckReport(path=str(path), cycles=len(replayed['cycle_ns']),
                           tolerance=float(tolerance), differences=replayed['differences'],
                           information=information, inputs={}, controller=settings.controller,
                           notes=replayed['notes'], method='cycle inputs',
                           first_difference=replayed['first'],
                           guard_corrected=replayed['guard_corrected'])
    try:
        result = run_closed_loop(run, settings)
    except (ValueError, FloatingPointError) as err:    # e.g. non-finite recorded states
        raise BagError(f"the run in '{path}' cannot be recomputed: {err}") from None
    n = base.n_wheels
    recorded = run.wheel_commands
    index = result['index']
    differences: dict[str, float] = {}
    first: tuple[int, str] | None = None
    for what, plural in (('position', 'positions'), ('velocity', 'velocities'),
                         ('acceleration', 'accelerations')):
        theirs = getattr(recorded, what)
        if theirs is None:
            continue
        diff = np.abs(result[what] - theirs[index])
        differences[f'steer {plural}'] = float(diff[:, :n].max())
        differences[f'drive {plural}'] = float(diff[:, n:].max())
        over = np.argwhere(~(diff <= tolerance))
        if len(over) and (first is None or over[0][0] < first[0]):
            k, i = int(over[0][0]), int(over[0][1])
            at = (result['cycle_ns'][k] - result['cycle_ns'][0]) * 1e-9
            first = (k, f"cycle {k} at {at:.3f}"
                     f" s, {'steer' if i < n else 'drive'} {what} of {joints[i]}: recomputed "
                     f'{result[what][k, i]:.9g}, recorded {theirs[index][k, i]:.9g}')
    information: dict[str, float] = {}
    for name in ('icm_state', 'icm_target'):
        value = _series_difference(getattr(run, name), result['cycle_ns'], result[name])
        if value is not None:
            information[name] = value
    (js_pos, js_vel), js_compared = result['joint_states']
    if js_compared:
        information['joint_states positions'] = js_pos
        information['joint_states velocities'] = js_vel
    notes = [f'no {run.namespace}/{CYCLE_INPUTS} recorded: recomputed as a closed loop '
             'through the plant, exact only for a lockstep run (demo --fast, a simulation)']
    if result['duplicates']:
        notes.append(f"{result['duplicates']} wheel_commands sharing a cycle's slot left out "
                     '(e.g. the rest command at shutdown)')
    if result['missing']:
        notes.append(f"{result['missing']} cycles missing from the recording: the recomputed "
                     'run cannot follow the recorded one past them')
    if not run.inputs:
        notes.append('no command inputs recorded: the controller was fed rho = 0 throughout')
    inputs: dict[str, int] = {}
    for source, topic in run.input_topics.items():
        i = settings.sources.index(source)
        inputs[topic] = sum(1 for entry in run.inputs if entry[1] == i)
    return CheckReport(path=str(path), cycles=len(index), tolerance=float(tolerance),
                       differences=differences, information=information, inputs=inputs,
                       skipped_duplicates=result['duplicates'],
                       missing_cycles=result['missing'], controller=settings.controller,
                       notes=notes, first_difference=first[1] if first else '')
