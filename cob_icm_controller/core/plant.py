"""The wheel-module plant: steer and drive motors with rate and acceleration limits.

A command is a trajectory segment per motor: angle, rate and acceleration at the moment it
takes effect.  From then on the motor's reference is ``angle + rate tau + accel tau^2 / 2``
(rate ``rate + accel tau``) until the next command.  Each steering motor tracks its
reference angle (reference rate as feedforward plus ``steer_position_gain`` times the angle
error); each drive motor tracks its reference rate.  Within one integration step a motor's
rate changes linearly towards its demand by at most ``max_accel * step`` and never beyond
the rate limit, so a reference that is itself within the limits is followed exactly and one
that is not is clipped, never exceeded.  Commands take effect ``delay`` seconds after they
are given (the paper's 10 ms).  When no command has arrived for ``command_timeout`` seconds
the motors brake to rest within their limits.

The motors are integrated one by one with plain floats: at 2N = 8 motors numpy's per-call
overhead made the vectorised form five times slower (27 us against 5 us per step here).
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
        pos, rate = np.array(self._position), np.array(self._rate)
        return WheelState(pos[:n], rate[:n], pos[n:], rate[n:])

    def command(self, cmd: WheelCommand) -> None:
        """Give a command now; it takes effect ``delay`` seconds later."""
        segment = (np.concatenate([cmd.steer_angle, cmd.drive_angle]).tolist(),
                   np.concatenate([cmd.steer_rate, cmd.drive_rate]).tolist(),
                   np.concatenate([cmd.steer_accel, cmd.drive_accel]).tolist())
        if not all(np.isfinite(v).all() for v in segment):
            raise ValueError('wheel command with non-finite values')
        self._pending.append((self.time + self.config.delay, segment))
        self._last_command_time = self.time

    def advance(self, duration: float) -> WheelState:
        """Integrate ``duration`` seconds and return the wheel states at the end."""
        end = self.time + duration
        step = self.config.step
        pending = self._pending
        while self.time < end - 1e-12:
            while pending and pending[0][0] <= self.time + 1e-12:
                _, self._active = pending.popleft()
                self._active_since = self.time
            t_next = min(end, self.time + step)
            if pending and pending[0][0] < t_next - 1e-12:
                t_next = pending[0][0]
            self._integrate(t_next - self.time)
            self.time = t_next
        return self.state

    def _integrate(self, h: float) -> None:
        """Integrate one step of ``h`` seconds."""
        if h <= 0.0:
            return
        n = self.n
        rate, position = self._rate, self._position
        rate_max, accel_max = self._rate_max, self._accel_max
        stopped = (self._active is None
                   or self.time - self._last_command_time > self.config.command_timeout)
        if not stopped:
            ref_angle, ref_rate, ref_accel = self._active
            tau0 = self.time - self._active_since
            tau1 = tau0 + h
            gain = self.config.steer_position_gain
        clipped = False
        for i in range(2 * n):
            if stopped:
                demand = 0.0
            else:
                demand = ref_rate[i] + ref_accel[i] * tau1
                if i < n:          # steering: track the reference angle
                    ref = ref_angle[i] + (ref_rate[i] + 0.5 * ref_accel[i] * tau0) * tau0
                    demand += gain * (ref - position[i])
            limit = rate_max[i]
            if demand > limit:
                demand, clipped = limit, True
            elif demand < -limit:
                demand, clipped = -limit, True
            reach = accel_max[i] * h
            r0 = rate[i]
            change = demand - r0
            if change > reach:
                clipped = clipped or change > reach * (1.0 + 1e-9)
                change = reach
            elif change < -reach:
                clipped = clipped or change < -reach * (1.0 + 1e-9)
                change = -reach
            r1 = r0 + change
            position[i] += 0.5 * (r0 + r1) * h
            rate[i] = r1
        self.steps += 1
        self.clipped_steps += clipped
