"""The wheel-module plant: steer and drive motors with rate and acceleration limits.

Each steering motor tracks its commanded angle trajectory (the commanded rate as feedforward
plus ``steer_position_gain`` times the angle error); each drive motor tracks its commanded
rate.  Either motor's rate moves towards its demand at no more than the acceleration limit
and never beyond the rate limit; between integration steps the rate ramp is integrated in
closed form, so positions are exact for the piecewise-linear rates.  Commands take effect
``delay`` seconds after they are given (the paper's 10 ms).  When no command has arrived for
``command_timeout`` seconds the motors brake to rest within their limits.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from .base import BaseConfig, WheelCommand, WheelState, _check_range


@dataclass(frozen=True)
class PlantConfig:
    """Plant settings (s, 1/s)."""

    delay: float = 0.01                 # s, command delay (the paper's simulation)
    step: float = 0.01                  # s, integration step, finer than the 50 ms cycle
    steer_position_gain: float = 10.0   # 1/s, steering angle-error feedback
    command_timeout: float = 0.5        # s, brake to rest when commands stop

    def __post_init__(self) -> None:
        """Validate every value."""
        _check_range('delay', self.delay, 0.0, 10.0)
        _check_range('step', self.step, 0.0, 1.0, low_open=True)
        _check_range('steer_position_gain', self.steer_position_gain, 0.0, 1e3)
        _check_range('command_timeout', self.command_timeout, 0.0, 1e3, low_open=True)


def ramp(rate, demand, accel_max, duration):
    """Move ``rate`` towards ``demand`` at ``accel_max`` for ``duration`` s.

    Returns ``(new_rate, distance)``: the rate at the end and the integral of the rate
    (the angle travelled), both exact for the linear ramp-then-hold profile.
    """
    delta = demand - rate
    t_ramp = np.minimum(np.abs(delta) / accel_max, duration)
    accel = np.sign(delta) * accel_max
    new_rate = rate + accel * t_ramp
    distance = rate * t_ramp + 0.5 * accel * t_ramp * t_ramp + new_rate * (duration - t_ramp)
    return new_rate, distance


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
        # motors stacked: steer 0..N-1, drive N..2N-1
        self._position = np.concatenate([state.steer_angle, state.drive_angle]).astype(float)
        self._rate = np.concatenate([state.steer_rate, state.drive_rate]).astype(float)
        self.time = 0.0
        self.rate_max = np.concatenate([np.full(n, base.max_steer_rate),
                                        np.full(n, base.max_drive_rate)])
        self.accel_max = np.concatenate([np.full(n, base.max_steer_accel),
                                         np.full(n, base.max_drive_accel)])
        self._inv_accel = 1.0 / self.accel_max
        self._pending: deque = deque()
        self._active_rate = None          # (2N,) commanded rates of the active command
        self._active_ref = None           # (N,) commanded steer angles at activation
        self._active_since = 0.0
        self._last_command_time = -np.inf

    @property
    def state(self) -> WheelState:
        """Return a copy of the current wheel states."""
        n = self.n
        return WheelState(self._position[:n].copy(), self._rate[:n].copy(),
                          self._position[n:].copy(), self._rate[n:].copy())

    def command(self, cmd: WheelCommand) -> None:
        """Give a command now; it takes effect ``delay`` seconds later."""
        rate = np.concatenate([cmd.steer_rate, cmd.drive_rate]).astype(float)
        self._pending.append((self.time + self.config.delay, rate,
                              np.array(cmd.steer_angle, dtype=float)))
        self._last_command_time = self.time

    def advance(self, duration: float) -> WheelState:
        """Integrate ``duration`` seconds and return the wheel states at the end."""
        end = self.time + duration
        step = self.config.step
        pending = self._pending
        while self.time < end - 1e-12:
            while pending and pending[0][0] <= self.time + 1e-12:
                _, self._active_rate, self._active_ref = pending.popleft()
                self._active_since = self.time
            t_next = min(end, self.time + step)
            if pending and pending[0][0] < t_next - 1e-12:
                t_next = pending[0][0]
            self._integrate(t_next - self.time)
            self.time = t_next
        return self.state

    def _integrate(self, duration: float) -> None:
        """Integrate one step of constant demand (closed-form rate ramps, see :func:`ramp`)."""
        if duration <= 0.0:
            return
        n = self.n
        rate = self._rate
        if (self._active_rate is None
                or self.time - self._last_command_time > self.config.command_timeout):
            demand = np.zeros(2 * n)
        else:
            demand = self._active_rate.copy()
            ref = self._active_ref + demand[:n] * (self.time - self._active_since)
            demand[:n] += self.config.steer_position_gain * (ref - self._position[:n])
        limited = np.minimum(np.maximum(demand, -self.rate_max), self.rate_max)
        delta = limited - rate
        t_ramp = np.minimum(np.abs(delta) * self._inv_accel, duration)
        new_rate = rate + np.copysign(self.accel_max, delta) * t_ramp
        self._position = self._position + (0.5 * (rate + new_rate) * t_ramp
                                           + new_rate * (duration - t_ramp))
        self._rate = new_rate
