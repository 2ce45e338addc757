"""The naive baseline: per-wheel inverse kinematics, each steering motor limited alone."""

from __future__ import annotations

import math

from .common import Controller, FastPathMixin


class DirectController(FastPathMixin, Controller):
    """What a plain swerve controller does, for comparison.

    The commanded twist (rho ramped with the same acceleration limit as the other
    controllers) goes straight through per-wheel inverse kinematics; each steering motor
    turns towards its own target angle at up to its rate limit, and every wheel drives at
    once at the speed its target angle needs (offset and coupling compensated), the set
    scaled down together when one exceeds the drive limit.  Nothing coordinates the wheels
    while they turn, so they disagree (slip) until all of them have arrived.
    """

    name = 'direct'

    def __init__(self, model, config, dt) -> None:
        """Set up the caches of the list fast path."""
        super().__init__(model, config, dt)
        self._cache_model = (None, None, None)  # (model, axis x list, axis y list)
        # (limited target array, its values, its max_rho, unit axis velocities)
        self._cache_target = (None, None, None, None)

    def _step_values(self, target) -> None:
        """Turn each wheel towards the target's angle within its rate; store the set points."""
        model, dt = self.model, self.dt
        if self._cache_model[0] is not model:
            self._cache_model = (model,) + model.geometry_lists()
        _, xs, ys = self._cache_model
        limited = self.limited_target(target)
        if self._cache_target[0] is not limited:
            values = limited.tolist()
            # limited_target has just worked out max_rho at the target's (phi, theta)
            self._cache_target = (limited, values, self._target_rho_max,
                                  model.axis_direction_lists(values[1], values[2]))
        _, (rho_d, phi_d, theta_d), rho_max, (ux, uy) = self._cache_target
        rho = self.rho_control.step(rho_d, dt, rho_max)
        self.phi, self.theta = phi_d, theta_d
        self.phi_dot = self.theta_dot = 0.0
        # the twist of the target ICM (core.icm.icm_to_twist)
        c = math.cos(theta_d)
        vx, vy = rho * c * math.cos(phi_d), rho * c * math.sin(phi_d)
        w = rho * math.sin(theta_d) / model.d_max
        last_angle, last_rate, _, last_drive_angle, last_drive_rate, _ = self.last_values()
        desired, _ = model.steer_angles_lists(ux, uy, last_angle)
        limit = model.config.max_steer_rate
        d_w, r, coupling = model.d_w, model.r, model.coupling
        cos, sin = math.cos, math.sin
        steer, steer_rate, drive_rate = [], [], []
        for psi, cur, x, y in zip(desired, last_angle, xs, ys):
            rate = min(max((psi - cur) / dt, -limit), limit)
            steer.append(cur + rate * dt)
            steer_rate.append(rate)
            # drive_rates: the axis velocity along the target direction, eq 11
            along = cos(psi) * (vx - w * y) + sin(psi) * (vy + w * x)
            drive_rate.append((along - d_w * (w + rate)) / r + coupling * rate)
        peak = max(map(abs, drive_rate))
        if peak > model.config.max_drive_rate:           # desaturate, keep the ratios
            factor = model.config.max_drive_rate / peak
            drive_rate = [d * factor for d in drive_rate]
        self._set_debug_values((0.0,) * 6)
        self._set_last_values((
            steer, steer_rate, [(s - ls) / dt for s, ls in zip(steer_rate, last_rate)],
            [la + 0.5 * (d + ld) * dt
             for la, d, ld in zip(last_drive_angle, drive_rate, last_drive_rate)],
            drive_rate, [(d - ld) / dt for d, ld in zip(drive_rate, last_drive_rate)]))
