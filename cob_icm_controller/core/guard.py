"""The output guard: every wheel command feasible from the measured wheel state.

Whatever a controller core computes (any core, any accepted gains, a stall, a clock jump, a
belief that no longer matches the wheels), the command that leaves the controller passes
:meth:`OutputGuard.apply` first.  Per motor it is held

* within the rate limit (``max_steer_rate``, ``max_drive_rate``);
* within ``accel * h`` of the previously published command's rate, ``h`` the time actually
  elapsed since that command (at most one period and at most :data:`MAX_STEP`: a command
  never asks for more than that much acceleration, however long ago the last one was);
* within ``accel * (h + lag)`` of the *measured* rate (``lag``: how far the measurement may
  trail the command it answers, a command delay and a sensor period), when a measurement
  is fresh; when the previous command and the measurement disagree by more than both
  windows together, the measurement wins;
* its steering angle within ``max_steer_rate * (h + lag)`` of the measured angle (the
  distance a motor can cover in that time), so that no position step reaches the motor;
* its accelerations within ``max_steer_accel`` and ``max_drive_accel``.

A motor's values are only replaced when they are outside these windows (by more than a
rounding tolerance), so a core that keeps its own limits passes unchanged, bit for bit.
Each cycle in which anything was replaced is counted (:attr:`OutputGuard.corrected`).

:func:`check_loop_stability` refuses gains that make the potential field's discrete loop
unstable or alternate from cycle to cycle at the control period.
"""

from __future__ import annotations

import math

import numpy as np

from .base import BaseConfig, ConfigError, WheelCommand, WheelState

#: s, the longest time a command's acceleration window spans (a late or rare cycle)
MAX_STEP = 0.1
#: s, how far a fresh measurement may trail the command it answers
DEFAULT_LAG = 0.05
#: relative tolerance below which a value is taken as within its window (rounding)
_TOLERANCE = 1e-9


class OutputGuard:
    """Hold each published command within the limits, relative to the measured state."""

    def __init__(self, base: BaseConfig, period: float, lag: float = DEFAULT_LAG) -> None:
        """Take the base's limits, the control period (s) and the measurement lag (s)."""
        if not (math.isfinite(period) and period > 0.0):
            raise ConfigError(f'control period must be positive, got {period!r}')
        self.base = base
        self.period = float(period)
        self.lag = float(lag)
        self.previous: WheelCommand | None = None
        #: cycles in which some value was replaced
        self.corrected = 0
        #: what the last corrected cycle replaced (e.g. 'drive rate', 'steer angle')
        self.last_correction = ''

    def step_time(self, elapsed: float | None) -> float:
        """Return the acceleration window's time for ``elapsed`` s since the last command."""
        cap = min(self.period, MAX_STEP)
        if elapsed is None or not math.isfinite(elapsed):
            return cap
        return min(max(float(elapsed), 0.0), cap)

    def apply(self, cmd: WheelCommand, measured: WheelState | None,
              elapsed: float | None) -> WheelCommand:
        """Return ``cmd`` held within the windows (the same object when nothing changed).

        ``measured``: the latest measured wheel states, or None when none is fresh (then
        only the previous command and the absolute limits bound the command).
        ``elapsed``: s since the previously published command (None: none yet).
        """
        c = self.base
        h = self.step_time(elapsed)
        prev = self.previous
        what = []
        steer_rate, s_changed = _window(
            cmd.steer_rate, c.max_steer_rate, c.max_steer_accel, h, self.lag,
            None if prev is None else prev.steer_rate,
            None if measured is None else measured.steer_rate)
        drive_rate, d_changed = _window(
            cmd.drive_rate, c.max_drive_rate, c.max_drive_accel, h, self.lag,
            None if prev is None else prev.drive_rate,
            None if measured is None else measured.drive_rate)
        steer_angle, a_changed = cmd.steer_angle, False
        if measured is not None:
            reach = c.max_steer_rate * (h + self.lag)
            m = np.asarray(measured.steer_angle, dtype=float)
            lo, hi = m - reach, m + reach
            if _outside(steer_angle, lo, hi, reach):
                steer_angle, a_changed = np.clip(steer_angle, lo, hi), True
        steer_accel, sa_changed = _accel(cmd.steer_accel, steer_rate, s_changed, prev, 'steer',
                                         c.max_steer_accel, h, measured, self.lag)
        drive_accel, da_changed = _accel(cmd.drive_accel, drive_rate, d_changed, prev, 'drive',
                                         c.max_drive_accel, h, measured, self.lag)
        for flag, name in ((s_changed, 'steer rate'), (d_changed, 'drive rate'),
                           (a_changed, 'steer angle'), (sa_changed, 'steer accel'),
                           (da_changed, 'drive accel')):
            if flag:
                what.append(name)
        if what:
            self.corrected += 1
            self.last_correction = ', '.join(what)
            drive_angle = cmd.drive_angle
            if d_changed and prev is not None:
                # integrate the drive angle with the rates actually commanded
                drive_angle = prev.drive_angle + 0.5 * (prev.drive_rate + drive_rate) * h
            cmd = WheelCommand(np.array(steer_angle, dtype=float), steer_rate, steer_accel,
                               np.array(drive_angle, dtype=float), drive_rate, drive_accel)
        self.previous = cmd
        return cmd

    def forget(self) -> None:
        """Drop the previous command (the next one is bounded by the measurement only)."""
        self.previous = None


def _outside(values, lo, hi, scale) -> bool:
    """Return whether some value is outside [lo, hi] by more than the rounding tolerance."""
    tol = _TOLERANCE * max(1.0, float(np.max(np.abs(scale))))
    return bool(np.any(values < lo - tol) or np.any(values > hi + tol))


def _window(rate, limit, accel, h, lag, previous, measured):
    """Return (rates held within the limit and the windows, whether any was replaced)."""
    rate = np.asarray(rate, dtype=float)
    lo = np.full_like(rate, -limit)
    hi = np.full_like(rate, limit)
    if measured is not None:
        m = np.clip(np.asarray(measured, dtype=float), -limit, limit)
        lo = np.maximum(lo, m - accel * (h + lag))
        hi = np.minimum(hi, m + accel * (h + lag))
    if previous is not None:
        p = np.asarray(previous, dtype=float)
        lo2, hi2 = np.maximum(lo, p - accel * h), np.minimum(hi, p + accel * h)
        # where the previous command and the measurement part, the measurement wins
        agree = lo2 <= hi2
        lo, hi = np.where(agree, lo2, lo), np.where(agree, hi2, hi)
    if not _outside(rate, lo, hi, limit):
        return rate, False
    return np.clip(rate, lo, hi), True


def _accel(accel, rate, rate_changed, previous, group, limit, h, measured, lag):
    """Return (accelerations within the limit, whether any was replaced).

    A motor whose rate was replaced gets the acceleration that led to its new rate (from
    the previous command, or from the measured rate), clipped to the limit.
    """
    accel = np.asarray(accel, dtype=float)
    changed = False
    if rate_changed:
        if previous is not None and h >= 1e-6:
            base = getattr(previous, f'{group}_rate')
            accel = (rate - base) / h
        elif measured is not None:
            accel = (rate - getattr(measured, f'{group}_rate')) / (h + lag)
        else:
            accel = np.zeros_like(rate)
        changed = True
    if _outside(accel, -limit, limit, limit):
        changed = True
    if changed:
        accel = np.clip(accel, -limit, limit)
    return accel, changed


def loop_stability(k_p: float, k_nu: float, virtual_mass: float, dt: float) -> str | None:
    """Return why the potential field's discrete loop fails at period ``dt``, or None.

    The ICM point (mass m) is integrated semi-implicitly: v+ = v + dt (k_p e - k_nu v) / m,
    x+ = x + dt v+.  Linearised (e = -x) its characteristic polynomial is
    z^2 - (2 - c - k) z + (1 - c) with c = k_nu dt / m, k = k_p dt^2 / m.  Both roots are
    inside the unit circle and none is negative real (no cycle-to-cycle alternation) when
    c <= 1 and c + k <= 2.
    """
    c = k_nu * dt / virtual_mass
    k = k_p * dt * dt / virtual_mass
    if c > 1.0:
        return (f'k_nu * dt / virtual_mass = {c:.4g} > 1 at {1.0 / dt:g} Hz: the ICM velocity '
                f'would overshoot every cycle (raise virtual_mass or rate_hz, or lower k_nu)')
    if c + k > 2.0:
        return (f'(k_nu * dt + k_p * dt^2) / virtual_mass = {c + k:.4g} > 2 at {1.0 / dt:g} '
                f'Hz: the ICM would oscillate from cycle to cycle (raise virtual_mass or '
                f'rate_hz, or lower k_p)')
    return None


def check_loop_stability(controller: str, gains, dt: float) -> None:
    """Raise ConfigError when ``gains`` make the ``controller``'s loop unstable at ``dt``.

    Only the paper's potential field integrates a point mass; the other cores keep their
    own limits and are not refused here (the output guard still holds their commands).
    """
    if controller != 'paper':
        return
    reason = loop_stability(gains.k_p, gains.k_nu, gains.virtual_mass, dt)
    if reason is not None:
        raise ConfigError(f'gains refused: {reason}')


def continuity_break(elapsed: float, period: float) -> str | None:
    """Return why the core's belief cannot be trusted after ``elapsed`` s, or None.

    A command more than two periods after the last one (the process stalled, the clock
    jumped forward) or before it (the clock went back): the wheels did what the core does
    not know, so it is re-seeded from the measured state.
    """
    if elapsed < 0.0:
        return f'the clock went back by {-elapsed:.3f} s since the last command'
    if elapsed > 2.0 * period:
        return (f'{elapsed:.3f} s since the last command (more than two periods of '
                f'{period:g} s: a stall or a clock jump)')
    return None


def fresh_within(received_ns, now_ns: int, period: float) -> bool:
    """Return whether every measurement (ns, on the clock of now_ns) is two steps old at most."""
    oldest = min(received_ns)
    # (a measurement ahead of now is of a clock that went back: not fresh either)
    return oldest >= 0 and 0 <= now_ns - max(received_ns) \
        and now_ns - oldest <= 2.0 * min(period, MAX_STEP) * 1e9
