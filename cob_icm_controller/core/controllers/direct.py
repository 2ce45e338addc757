"""The naive baseline: per-wheel inverse kinematics, each steering motor limited alone."""

from __future__ import annotations

import numpy as np

from ..base import WheelCommand, WheelState
from ..icm import icm_to_twist
from .common import Controller


class DirectController(Controller):
    """What a plain swerve controller does, for comparison.

    The commanded twist (rho ramped with the same acceleration limit as the other
    controllers) goes straight through per-wheel inverse kinematics; each steering motor
    turns towards its own target angle at up to its rate limit, and every wheel drives at
    once at the speed its target angle needs (offset and coupling compensated), the set
    scaled down together when one exceeds the drive limit.  Nothing coordinates the wheels
    while they turn, so they disagree (slip) until all of them have arrived.
    """

    name = 'direct'
    #: every step returns new arrays (command, icm, debug) and never changes them later
    fresh_outputs = True

    def step(self, target, measured: WheelState | None = None) -> WheelCommand:
        """Return the set points for one cycle towards ``target`` (rho, phi, theta)."""
        if self.aligning:
            return self._align_command()
        model, dt = self.model, self.dt
        rho_d, phi_d, theta_d = self.limited_target(target)
        rho = self.rho_control.step(rho_d, dt, float(model.max_rho(phi_d, theta_d)))
        self.phi, self.theta = float(phi_d), float(theta_d)
        self.phi_dot = self.theta_dot = 0.0
        twist = icm_to_twist(rho, phi_d, theta_d, model.d_max)
        desired, _ = model.steer_angles(model.axis_direction(phi_d, theta_d),
                                        self.last.steer_angle)
        limit = model.config.max_steer_rate
        steer_rate = np.clip((desired - self.last.steer_angle) / dt, -limit, limit)
        steer = self.last.steer_angle + steer_rate * dt
        drive_rate = model.drive_rates(twist, desired, steer_rate)
        peak = float(np.max(np.abs(drive_rate)))
        if peak > model.config.max_drive_rate:           # desaturate, keep the ratios
            drive_rate = drive_rate * (model.config.max_drive_rate / peak)
        self.debug = {'error': np.zeros(2), 'force': np.zeros(2), 'velocity': np.zeros(2)}
        return self._command(steer, steer_rate, drive_rate)
