"""``replay --check``: feed a recorded run's commands through the controller core and plant.

The controller node and the fake base are thin wrappers of ``core.controllers`` and
``core.plant.WheelModulePlant``; given the same inputs at the same times they give the same
outputs.  :func:`check_run` rebuilds the closed loop from the bag and compares, cycle by
cycle, the recomputed ``wheel_commands`` with the recorded ones.

Alignment convention (what the node and the recorder must do for an exact match):

1. *Cycles* are the recorded ``wheel_commands`` header stamps.  Stamps are put on the grid
   ``t_0 + k / rate_hz`` (``t_0`` the first stamp, nearest grid slot); a second message in
   one slot (the rest command icm_controller publishes on shutdown carries the last cycle's
   clock reading) is not a cycle and is left out.  The first cycle is the one in which the
   node reset its controller core from the measured wheel states.
2. *Commands* are the Twist messages on the controller's sources (``sources`` /
   ``priorities`` of the parameter file, under the run's namespace), taken at their **log
   times**: the recorder's clock must read what the controller's clock read when the
   controller took the message.  A command logged at ``t`` is seen by every cycle at ``T``
   with ``t <= T`` -- a command logged at a cycle's time is used by that cycle -- and is
   fresh while ``0 <= T - t < command_timeout`` (integer nanoseconds, the
   ``int(command_timeout * 1e9)`` of the node).  Of the fresh sources the highest priority
   wins; in a tie, the later one.  Non-finite Twists are ignored (the node refuses them).
   Without a fresh source the target is rho = 0 with the last phi and theta.
3. *The plant* starts at the first recorded ``joint_states`` (its stamp is plant time 0;
   without joint_states: at the first cycle, wheels as ``initial_steer_angles``) and is
   advanced in steps of ``round(1e9 / fake_base rate_hz)`` ns (the fake base's
   ``step_ns * 1e-9`` seconds) up to each cycle; the cycle then reads the plant state as
   its measurement, and its command is given to the plant at that time.

Recorded ``joint_states``, ``icm_state`` and ``icm_target`` are compared too, for
information; the verdict is on ``wheel_commands`` only.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .runlog import RecordedRun, load_run
from .schema import BagError

__all__ = ['CheckReport', 'check_run', 'run_closed_loop']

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
        out = [f'{self.path}: {self.cycles} cycles recomputed with controller '
               f'{self.controller!r}; command inputs: '
               + (', '.join(f'{k} ({v})' for k, v in self.inputs.items()) or 'none')]
        out.append('max |recomputed - recorded|:')
        for name, value in self.differences.items():
            out.append(f'  wheel_commands {name:<20} {value:.3e}')
        for name, value in self.information.items():
            out.append(f'  {name:<35} {value:.3e}  (information)')
        out.extend(f'note: {n}' for n in self.notes)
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
                'missing_cycles': self.missing_cycles, 'notes': self.notes}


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
    """Load the parameter file (CONTRACT section 2 names, the nodes' defaults)."""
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
    guard = OutputGuard(s.base, 1.0 / s.rate_hz)        # as icm_controller publishes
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
    try:
        result = run_closed_loop(run, settings)
    except (ValueError, FloatingPointError) as err:    # e.g. non-finite recorded states
        raise BagError(f"the run in '{path}' cannot be recomputed: {err}") from None
    n = base.n_wheels
    recorded = run.wheel_commands
    index = result['index']
    differences: dict[str, float] = {}
    for what, plural in (('position', 'positions'), ('velocity', 'velocities'),
                         ('acceleration', 'accelerations')):
        theirs = getattr(recorded, what)
        if theirs is None:
            continue
        diff = np.abs(result[what] - theirs[index])
        differences[f'steer {plural}'] = float(diff[:, :n].max())
        differences[f'drive {plural}'] = float(diff[:, n:].max())
    information: dict[str, float] = {}
    for name in ('icm_state', 'icm_target'):
        value = _series_difference(getattr(run, name), result['cycle_ns'], result[name])
        if value is not None:
            information[name] = value
    (js_pos, js_vel), js_compared = result['joint_states']
    if js_compared:
        information['joint_states positions'] = js_pos
        information['joint_states velocities'] = js_vel
    notes = []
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
                       notes=notes)
