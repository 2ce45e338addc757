"""The wheel-module plant: steer and drive motors with rate and acceleration limits.

A command is a trajectory segment per motor: angle, rate and acceleration at the moment it
takes effect.  From then on the motor's reference is ``angle + rate tau + accel tau^2 / 2``
(rate ``rate + accel tau``) until the next command.  Each steering motor tracks its
reference angle (reference rate as feedforward plus ``steer_position_gain`` times the angle
error); each drive motor tracks its reference rate.  Within one integration step a motor's
rate changes linearly towards its demand by at most ``max_accel * step`` and never beyond
the rate limit, so a reference that is itself within the limits is followed exactly and one
that is not is clipped, never exceeded.

A command of several points (ascending times from start, as in a
trajectory_msgs/JointTrajectory) is followed as ros2_controllers' joint_trajectory_controller
follows one: between two points each motor's reference is the cubic through their positions
and rates (the quintic through positions, rates and accelerations when those are given),
from the last point on it is that point's segment as above, and a first point due later than
the command takes effect is reached by the same interpolation from the reference in force
then (the controller's interpolation from its desired state).  A new command replaces the
points of an older one that are not yet due.

Commands take effect ``delay`` seconds after they are given (the paper's 10 ms).  When no
command has arrived for ``command_timeout`` seconds the motors brake to rest within their
limits.

The motors are integrated one by one with plain floats: at 2N = 8 motors numpy's per-call
overhead made the vectorised form five times slower (27 us against 5 us per step here).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
import math

import numpy as np

from .base import BaseConfig, WheelCommand, WheelState, _check_range
from .parameters import bounds as _bounds, default as _default


@dataclass(frozen=True)
class PlantConfig:
    """Plant settings (s, 1/s)."""

    # defaults, units and ranges: fake_base's in core/parameters.py
    delay: float = _default('delay', 'fake_base')       # s, command delay
    step: float = 1.0 / _default('rate_hz', 'fake_base')     # s, integration step
    steer_position_gain: float = _default('steer_position_gain', 'fake_base')   # 1/s
    command_timeout: float = _default('command_timeout', 'fake_base')   # s, then brake

    def __post_init__(self) -> None:
        """Validate every value."""
        _check_range('delay', self.delay, *_bounds('delay', 'fake_base'))
        _check_range('step', self.step, 0.0, 1.0, low_open=True)
        _check_range('steer_position_gain', self.steer_position_gain,
                     *_bounds('steer_position_gain', 'fake_base'))
        _check_range('command_timeout', self.command_timeout,
                     *_bounds('command_timeout', 'fake_base'))


class WheelModulePlant:
    """N wheel modules with limits, a command delay and a command timeout."""

    def __init__(self, base: BaseConfig, config: PlantConfig | None = None,
                 state: WheelState | None = None) -> None:
        """Start at ``state`` (at rest with all angles zero by default) at time 0."""
        self.base = base
        self.config = config or PlantConfig()
        n = base.n_wheels
        self.n = n
        state = state if state is not None else WheelState.zeros(n)
        # motors stacked as plain float lists: steer 0..N-1, drive N..2N-1
        self._position = [float(v) for v in np.concatenate([state.steer_angle,
                                                            state.drive_angle])]
        self._rate = [float(v) for v in np.concatenate([state.steer_rate, state.drive_rate])]
        self.time = 0.0
        self._rate_max = [base.max_steer_rate] * n + [base.max_drive_rate] * n
        self._accel_max = [base.max_steer_accel] * n + [base.max_drive_accel] * n
        self._pending: deque = deque()
        self._active = None            # (angle, rate, accel) lists of the active segment
        self._active_since = 0.0
        self._last_command_time = -np.inf
        #: integration steps in which some motor could not follow its demand (a command
        #: beyond a rate or acceleration limit, or a jump the motor needed time for)
        self.clipped_steps = 0
        self.steps = 0

    def with_config(self, base: BaseConfig, config: PlantConfig) -> 'WheelModulePlant':
        """Return a plant with new limits and settings that carries on this one's motion.

        The wheel states, the time, the command in force and those still in flight are kept
        (a command in flight keeps the time it was due at), so the wheels go on as they were
        commanded instead of braking until the next command.
        """
        if base.n_wheels != self.n:
            raise ValueError('a plant cannot change its number of wheels')
        new = WheelModulePlant(base, config, self.state)
        new.time = self.time
        new._pending = deque(self._pending)
        new._active = self._active
        new._active_since = self._active_since
        new._last_command_time = self._last_command_time
        new.clipped_steps, new.steps = self.clipped_steps, self.steps
        return new

    @property
    def state(self) -> WheelState:
        """Return a copy of the current wheel states."""
        n = self.n
        pos, rate = self._position, self._rate
        array = np.array
        return WheelState(array(pos[:n]), array(rate[:n]), array(pos[n:]), array(rate[n:]))

    def command(self, cmd: WheelCommand) -> None:
        """Give a command now; it takes effect ``delay`` seconds later."""
        if cmd.later:
            self.command_points([cmd, *cmd.later], cmd.with_accel)
            return
        self.command_values(_floats(cmd.steer_angle), _floats(cmd.steer_rate),
                            _floats(cmd.steer_accel), _floats(cmd.drive_angle),
                            _floats(cmd.drive_rate), _floats(cmd.drive_accel))

    def command_values(self, steer_angle, steer_rate, steer_accel, drive_angle, drive_rate,
                       drive_accel) -> None:
        """Do :meth:`command` for a command given as six lists of N floats."""
        angle = [*steer_angle, *drive_angle]
        rate = [*steer_rate, *drive_rate]
        accel = [*steer_accel, *drive_accel]
        segment = (angle, rate, accel)
        if not all(map(math.isfinite, angle + rate + accel)):
            raise ValueError('wheel command with non-finite values')
        self._queue(self.time + self.config.delay, segment)
        self._last_command_time = self.time

    def _queue(self, due: float, segment) -> None:
        """Queue a segment due at ``due``, dropping queued ones not due before it."""
        pending = self._pending
        while pending and pending[-1][0] >= due - 1e-12:
            pending.pop()
        pending.append((due, segment))

    def command_points(self, points, with_accel: bool = True) -> None:
        """Give a command of several points now (WheelCommands with ``time_from_start``).

        Point ``k`` is due ``delay + time_from_start`` seconds from now; between points each
        motor follows the quintic through both points' angles, rates and accelerations
        (``with_accel``) or the cubic through their angles and rates, from the last point on
        that point's segment.
        """
        rows = []
        for cmd in points:
            angle = [*_floats(cmd.steer_angle), *_floats(cmd.drive_angle)]
            rate = [*_floats(cmd.steer_rate), *_floats(cmd.drive_rate)]
            accel = ([*_floats(cmd.steer_accel), *_floats(cmd.drive_accel)] if with_accel
                     else [0.0] * len(angle))
            tfs = float(cmd.time_from_start)
            if not all(map(math.isfinite, angle + rate + accel + [tfs])):
                raise ValueError('wheel command with non-finite values')
            if len(angle) != 2 * self.n:
                raise ValueError(f'wheel command needs {self.n} values per joint group')
            if rows and not tfs > rows[-1][0]:
                raise ValueError('wheel command points must ascend in time_from_start')
            rows.append((tfs, angle, rate, accel))
        self.command_rows(rows, with_accel)

    def command_rows(self, rows, with_accel: bool = True) -> None:
        """Do :meth:`command_points` for points given as rows of floats.

        Each row is ``(time_from_start, angles, rates, accels)``, the lists over the motors
        (steering, then drive) and the times ascending; the caller vouches for that.
        """
        if not rows:
            raise ValueError('wheel command without points')
        start = self.time + self.config.delay
        if rows[0][0] < 0.0:
            raise ValueError('wheel command point with a negative time_from_start')
        pending = self._pending
        while pending and pending[-1][0] >= start - 1e-12:      # replaced by these points
            pending.pop()
        if rows[0][0] > 1e-12:
            # reach the first point from the reference in force when the command takes effect
            before = self._reference_at(start)
            self._queue(start, _spline(before, rows[0][1:], rows[0][0], with_accel))
        for (t0, *a), (t1, *b) in zip(rows, rows[1:]):
            self._queue(start + t0, _spline(a, b, t1 - t0, with_accel))
        self._queue(start + rows[-1][0], tuple(rows[-1][1:]))
        self._last_command_time = self.time

    def _reference_at(self, time: float) -> tuple:
        """Return the motors' reference (angle, rate, accel lists) at ``time`` (s).

        From the segment in force then (queued or active); the current motor states, at rest
        in acceleration, when no segment is.
        """
        segment, since = self._active, self._active_since
        for due, queued in self._pending:
            if due <= time + 1e-12:
                segment, since = queued, due
        if segment is None:
            return list(self._position), list(self._rate), [0.0] * (2 * self.n)
        tau = time - since
        if len(segment) == 2:
            coeffs = segment[1]
            return ([_poly(c, tau) for c in coeffs], [_poly_rate(c, tau) for c in coeffs],
                    [_poly_accel(c, tau) for c in coeffs])
        angle, rate, accel = segment
        return ([p + (r + 0.5 * a * tau) * tau for p, r, a in zip(angle, rate, accel)],
                [r + a * tau for r, a in zip(rate, accel)], list(accel))

    def advance(self, duration: float) -> WheelState:
        """Integrate ``duration`` seconds and return the wheel states at the end."""
        self.advance_values(duration)
        return self.state

    def advance_values(self, duration: float) -> tuple:
        """Do :meth:`advance`; return the states as lists.

        The lists are steer angle, steer rate, drive angle and drive rate.

        The integration steps are scheduled first (step length, the segment in force and
        its age), then each motor is integrated through all of them in turn: the motors do
        not interact within a step, so this is the step-by-step integration reordered, with
        the same arithmetic per motor and step.
        """
        t = self.time
        # a Python float: a numpy scalar (a duration computed from an array) would make
        # the time and then every motor state numpy scalars, the same values at several
        # times the cost per operation
        end = t + float(duration)
        step = self.config.step
        timeout = self.config.command_timeout
        last_command = self._last_command_time
        pending = self._pending
        active, since = self._active, self._active_since
        base = self.base
        a_steer, a_drive = base.max_steer_accel, base.max_drive_accel
        # per motor group: runs of steps of one segment [(segment or None, steps)], a step
        # (h, tau0, tau1, reach, -reach, index); the taus are 0 when braking
        steer_plan, drive_plan = [], []
        run_active = False
        count = 0
        while t < end - 1e-12:
            while pending and pending[0][0] <= t + 1e-12:
                _, active = pending.popleft()
                since = t
            t_next = t + step
            if end < t_next:
                t_next = end
            if pending and pending[0][0] < t_next - 1e-12:
                t_next = pending[0][0]
            h = t_next - t
            if h > 0.0:
                braking = active is None or t - last_command > timeout
                segment = None if braking else active
                if segment is not run_active:
                    run_active = segment
                    steer_steps, drive_steps = [], []
                    steer_plan.append((segment, steer_steps))
                    drive_plan.append((segment, drive_steps))
                reach_s, reach_d = a_steer * h, a_drive * h
                if braking:
                    tau0 = tau1 = 0.0
                else:
                    tau0 = t - since
                    tau1 = tau0 + h
                steer_steps.append((h, tau0, tau1, reach_s, -reach_s, count))
                drive_steps.append((h, tau0, tau1, reach_d, -reach_d, count))
                count += 1
            t = t_next
        self.time = t
        self._active, self._active_since = active, since
        if count:
            self._integrate_plans(steer_plan, drive_plan, count)
        n = self.n
        pos, rate = self._position, self._rate
        return pos[:n], rate[:n], pos[n:], rate[n:]

    def _integrate_plans(self, steer_plan: list, drive_plan: list, count: int) -> None:
        """Integrate ``count`` steps, motor by motor, as planned by :meth:`advance_values`.

        A run's segment is the (angle, rate, accel) reference in force, a ('poly',
        coefficients) one, or None to brake to rest (demand 0, within every rate limit);
        a step is ``(h, tau0, tau1, reach, -reach, index)`` with ``tau`` counted from the
        segment's start.  Within a step a motor's rate moves towards its demand by at most
        ``accel * h`` (clipped when more was needed by over 1e-9 relative) and never beyond
        its limit.
        """
        n = self.n
        rate, position = self._rate, self._position
        base = self.base
        gain = self.config.steer_position_gain
        tol = 1.0 + 1e-9
        clipped = [False] * count       # per step: some motor clipped
        for first, plan, limit in ((0, steer_plan, base.max_steer_rate),
                                   (n, drive_plan, base.max_drive_rate)):
            nlimit = -limit
            steering = first == 0
            for i in range(first, first + n):
                r0, p = rate[i], position[i]
                for segment, steps in plan:
                    poly = segment is not None and len(segment) == 2
                    if poly:                    # ('poly', coefficients per motor)
                        c = segment[1][i]
                    elif segment is not None:
                        ref_angle, ref_rate, ref_accel = segment
                        rr, ra = ref_rate[i], ref_accel[i]
                        angle0, half_ra = ref_angle[i], 0.5 * ra
                    for h, tau0, tau1, reach, nreach, j in steps:
                        if segment is None:
                            demand = 0.0
                        elif poly:
                            demand = _poly_rate(c, tau1)
                            if steering:
                                demand += gain * (_poly(c, tau0) - p)
                        elif steering:          # track the reference angle
                            demand = rr + ra * tau1 + gain * (
                                angle0 + (rr + half_ra * tau0) * tau0 - p)
                        else:
                            demand = rr + ra * tau1
                        if demand > limit:
                            demand = limit
                            clipped[j] = True
                        elif demand < nlimit:
                            demand = nlimit
                            clipped[j] = True
                        change = demand - r0
                        if change > reach:
                            if change > reach * tol:
                                clipped[j] = True
                            change = reach
                        elif change < nreach:
                            if change < nreach * tol:
                                clipped[j] = True
                            change = nreach
                        r1 = r0 + change
                        p += 0.5 * (r0 + r1) * h
                        r0 = r1
                rate[i], position[i] = r0, p
        self.steps += count
        self.clipped_steps += sum(clipped)


_F64 = np.dtype(float)


def _floats(values) -> list:
    """Return a command array's values as a list of floats."""
    if type(values) is np.ndarray and values.dtype is _F64 and values.ndim == 1:
        return values.tolist()
    return np.asarray(values, dtype=float).ravel().tolist()


def _spline(a, b, duration: float, with_accel: bool) -> tuple:
    """Return the ('poly', coefficients) segment from point ``a`` to point ``b``.

    ``a`` and ``b`` are (angle, rate, accel) lists over the motors; per motor the
    coefficients (lowest power first, tau from ``a``) of the quintic matching angle, rate
    and acceleration at both ends, or of the cubic matching angle and rate
    (joint_trajectory_controller's spline interpolation).
    """
    t = duration
    coeffs = []
    for p0, v0, a0, p1, v1, a1 in zip(*a, *b):
        d = p1 - p0
        if with_accel:
            coeffs.append((p0, v0, 0.5 * a0,
                           (20.0 * d - (8.0 * v1 + 12.0 * v0) * t - (3.0 * a0 - a1) * t * t)
                           / (2.0 * t ** 3),
                           (-30.0 * d + (14.0 * v1 + 16.0 * v0) * t + (3.0 * a0 - 2.0 * a1)
                            * t * t) / (2.0 * t ** 4),
                           (12.0 * d - 6.0 * (v1 + v0) * t - (a0 - a1) * t * t)
                           / (2.0 * t ** 5)))
        else:
            coeffs.append((p0, v0, (3.0 * d - (2.0 * v0 + v1) * t) / (t * t),
                           (-2.0 * d + (v0 + v1) * t) / t ** 3))
    return ('poly', coeffs)


def _poly(c, t: float) -> float:
    """Return the polynomial of coefficients ``c`` (lowest power first) at ``t``."""
    value = 0.0
    for coefficient in reversed(c):
        value = value * t + coefficient
    return value


def _poly_rate(c, t: float) -> float:
    """Return the polynomial's first derivative at ``t``."""
    value = 0.0
    for k in range(len(c) - 1, 0, -1):
        value = value * t + k * c[k]
    return value


def _poly_accel(c, t: float) -> float:
    """Return the polynomial's second derivative at ``t``."""
    value = 0.0
    for k in range(len(c) - 1, 1, -1):
        value = value * t + k * (k - 1) * c[k]
    return value
