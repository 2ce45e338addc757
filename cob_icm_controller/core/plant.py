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
        self.state = state.copy() if state is not None else WheelState.zeros(n)
        self.time = 0.0
        self.rate_max = np.concatenate([np.full(n, base.max_steer_rate),
                                        np.full(n, base.max_drive_rate)])
        self.accel_max = np.concatenate([np.full(n, base.max_steer_accel),
                                         np.full(n, base.max_drive_accel)])
        self._pending: deque = deque()
        self._active: WheelCommand | None = None
        self._active_since = 0.0
        self._last_command_time = -np.inf
        #: integration steps in which a motor's demand was beyond its rate or acceleration
        self.clipped_steps = 0
        self.steps = 0

    def command(self, cmd: WheelCommand) -> None:
        """Give a command now; it takes effect ``delay`` seconds later."""
        self._pending.append((self.time + self.config.delay, cmd))
        self._last_command_time = self.time

    def advance(self, duration: float) -> WheelState:
        """Integrate ``duration`` seconds and return the wheel states at the end."""
        end = self.time + duration
        step = self.config.step
        while self.time < end - 1e-12:
            while self._pending and self._pending[0][0] <= self.time + 1e-12:
                _, self._active = self._pending.popleft()
                self._active_since = self.time
            t_next = min(end, self.time + step)
            if self._pending and self._pending[0][0] < t_next - 1e-12:
                t_next = self._pending[0][0]
            self._integrate(t_next - self.time)
            self.time = t_next
        return self.state

    def _demand(self) -> np.ndarray:
        """Return the rate demand of every motor (steer then drive) for the next step."""
        n, s = self.n, self.state
        cmd = self._active
        timed_out = self.time - self._last_command_time > self.config.command_timeout
        if cmd is None or timed_out:
            return np.zeros(2 * n)
        ref = cmd.steer_angle + cmd.steer_rate * (self.time - self._active_since)
        steer = cmd.steer_rate + self.config.steer_position_gain * (ref - s.steer_angle)
        return np.concatenate([steer, cmd.drive_rate])

    def _integrate(self, duration: float) -> None:
        """Integrate one step of constant demand."""
        if duration <= 0.0:
            return
        n, s = self.n, self.state
        demand = self._demand()
        limited = np.clip(demand, -self.rate_max, self.rate_max)
        rate = np.concatenate([s.steer_rate, s.drive_rate])
        new_rate, distance = ramp(rate, limited, self.accel_max, duration)
        self.steps += 1
        reach = np.abs(limited - rate) > self.accel_max * duration * (1 + 1e-9)
        if np.any(limited != demand) or np.any(reach):
            self.clipped_steps += 1
        s.steer_rate = new_rate[:n]
        s.drive_rate = new_rate[n:]
        s.steer_angle = s.steer_angle + distance[:n]
        s.drive_angle = s.drive_angle + distance[n:]
