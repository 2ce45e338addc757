"""The paper's controller, faithfully: a potential field in the (phi, theta) plane."""

from __future__ import annotations

import math

import numpy as np

from ..angles import wrap_scalar
from ..base import WheelCommand, WheelState
from ..potential import attractive_force, repulsive_force
from .common import Controller

HALF_PI = 0.5 * np.pi


class PaperController(Controller):
    """Repulsive Khatib potentials around eq 13's points, attraction with friction (eq 16-21).

    The ICM (phi, theta) is a point mass (``virtual_mass``, 1 in the paper) driven by
    F_T + F_S and integrated once per control step (semi-implicit Euler); rho follows its
    target on its own with an acceleration limit.  Steering angles follow eq 9, steering rates
    eq 10, drive rates eq 11 (with the offset and coupling compensation).
    """

    name = 'paper'

    def __init__(self, model, config, dt) -> None:
        """Set up and cache the singular points (eq 13)."""
        super().__init__(model, config, dt)
        self.singular = model.singular_points()

    def step(self, target, measured: WheelState | None = None) -> WheelCommand:
        """Advance the ICM one step towards ``target`` and return the wheel set points."""
        if self.aligning:
            return self._align_command()
        gains = self.config.gains
        dt = self.dt
        rho_d, phi_d, theta_d = self.limited_target(target)
        x = np.array([self.phi, self.theta])
        x_dot = np.array([self.phi_dot, self.theta_dot])
        f_t, x_dot_d, _ = attractive_force(x, x_dot, np.array([phi_d, theta_d]), gains)
        f_s = repulsive_force(x, self.singular, gains)
        force = f_t + f_s
        x_dot = x_dot + force / gains.virtual_mass * dt
        # eq 21's nu "ensures that the velocity does not exceed a certain limit": it caps
        # the attraction; a repulsive force (1/r^3 near a singular point, e.g. when the
        # wheels start out near one) could still drive the ICM arbitrarily fast, so the
        # speed itself is held to v_max as well
        speed = math.hypot(x_dot[0], x_dot[1])
        if speed > gains.v_max:
            x_dot = x_dot * (gains.v_max / speed)
        phi = wrap_scalar(self.phi + x_dot[0] * dt)
        theta = self.theta + x_dot[1] * dt
        if abs(theta) > HALF_PI:                # the plane ends at pure rotation
            theta = float(np.clip(theta, -HALF_PI, HALF_PI))
            x_dot[1] = 0.0
        self.debug = {'error': np.array([wrap_scalar(phi_d - self.phi), theta_d - self.theta]),
                      'force': force, 'velocity': x_dot.copy()}
        self.phi, self.theta = phi, theta
        self.phi_dot, self.theta_dot = float(x_dot[0]), float(x_dot[1])
        ux, uy, steer_rate, rho_max = self.model.icm_steering(phi, theta, x_dot[0], x_dot[1])
        rho = self.rho_control.step(rho_d, dt, rho_max)
        steer, _ = self.model.steer_angles(np.stack([ux, uy], -1), self.last.steer_angle)  # eq 9
        # on a steering axis eq 10 is unbounded: ask for what the angle step needs
        if not np.all(np.isfinite(steer_rate)):
            steer_rate = np.where(np.isfinite(steer_rate), steer_rate,
                                  (steer - self.last.steer_angle) / dt)
        drive_rate = self.model.icm_drive_rates(rho, theta, ux, uy, steer, steer_rate)  # eq 11
        return self._command(steer, steer_rate, drive_rate)
