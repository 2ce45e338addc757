"""The paper's controller, faithfully: a potential field in the (phi, theta) plane."""

from __future__ import annotations

import math

from ..angles import TWO_PI, wrap_scalar
from ..potential import repulsive_force_scalar
from .common import Controller, FastPathMixin

HALF_PI = 0.5 * math.pi


class PaperController(FastPathMixin, Controller):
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
        self._cache_singular = (None, None)     # (source array, its rows as float pairs)
        self._cache_model = (None, None, None)  # (model, axis x list, axis y list)
        self._cache_target = (None, None)       # (limited target array, its float list)

    def _step_values(self, target) -> None:
        """Advance the ICM one step towards ``target``; store the wheel set points.

        Computed with Python floats over the N wheels: numpy's per-call overhead outweighs
        its arithmetic on arrays this small.
        """
        gains = self.config.gains
        dt = self.dt
        model = self.model
        if self._cache_model[0] is not model:
            self._cache_model = (model,) + model.geometry_lists()
        _, xs, ys = self._cache_model
        if self._cache_singular[0] is not self.singular:
            self._cache_singular = (self.singular, [tuple(p) for p in self.singular.tolist()])
        singular = self._cache_singular[1]
        limited = self.limited_target(target)
        if self._cache_target[0] is not limited:
            self._cache_target = (limited, limited.tolist())
        rho_d, phi_d, theta_d = self._cache_target[1]
        last_angle, last_rate, _, last_drive_angle, last_drive_rate, _ = self.last_values()

        phi0, theta0 = self.phi, self.theta
        phi_dot0, theta_dot0 = self.phi_dot, self.theta_dot
        # attraction, eq 19-21 (attractive_force_scalar, inline)
        e_phi = wrap_scalar(phi_d - phi0)
        e_theta = theta_d - theta0
        gain = gains.k_p / gains.k_nu
        d_phi, d_theta = gain * e_phi, gain * e_theta
        speed = math.hypot(d_phi, d_theta)
        nu = min(1.0, gains.v_max / speed) if speed > 0.0 else 1.0
        k_nu = gains.k_nu
        fs_phi, fs_theta = repulsive_force_scalar(phi0, theta0, singular, gains)
        f_phi = -k_nu * (phi_dot0 - nu * d_phi) + fs_phi
        f_theta = -k_nu * (theta_dot0 - nu * d_theta) + fs_theta
        mass = gains.virtual_mass
        v_phi = phi_dot0 + f_phi / mass * dt
        v_theta = theta_dot0 + f_theta / mass * dt
        # eq 21's nu "ensures that the velocity does not exceed a certain limit": it caps
        # the attraction; a repulsive force (1/r^3 near a singular point, e.g. when the
        # wheels start out near one) could still drive the ICM arbitrarily fast, so the
        # speed itself is held to v_max as well
        speed = math.hypot(v_phi, v_theta)
        if speed > gains.v_max:
            factor = gains.v_max / speed
            v_phi, v_theta = v_phi * factor, v_theta * factor
        phi = wrap_scalar(phi0 + v_phi * dt)
        theta = theta0 + v_theta * dt
        if abs(theta) > HALF_PI:                # the plane ends at pure rotation
            theta = min(max(theta, -HALF_PI), HALF_PI)
            v_theta = 0.0
        self._set_debug_values((e_phi, e_theta, f_phi, f_theta, v_phi, v_theta))
        self.phi, self.theta = phi, theta
        self.phi_dot, self.theta_dot = v_phi, v_theta
        ux, uy, steer_rate, rho_max = model.icm_steering_lists(phi, theta, v_phi, v_theta,
                                                               xs, ys)
        rho = self.rho_control.step(rho_d, dt, rho_max)
        # per wheel: eq 9's steering angle (of psi and psi + pi the nearer, held where the
        # axis does not move), eq 10's rate (on a steering axis it is unbounded: what the
        # angle step needs), eq 11's drive rate, then Controller._command's completion
        pi, two_pi = math.pi, TWO_PI
        atan2, hypot, cos, sin, isfinite = math.atan2, math.hypot, math.cos, math.sin, \
            math.isfinite
        omega = rho * math.sin(theta) / model.d_max
        d_w, r, coupling = model.d_w, model.r, model.coupling
        steer, drive_rate = [], []
        steer_accel, drive_angle, drive_accel = [], [], []
        for i in range(model.n):
            u, v, cur = ux[i], uy[i], last_angle[i]
            if hypot(u, v) > 1e-9:
                forward = (atan2(v, u) - cur + pi) % two_pi - pi
                backward = forward + pi if forward < 0.0 else forward - pi
                angle = cur + (backward if abs(backward) < abs(forward) else forward)
            else:
                angle = cur
            w = steer_rate[i]
            if not isfinite(w):
                w = steer_rate[i] = (angle - cur) / dt
            d = (rho * (cos(angle) * u + sin(angle) * v) - d_w * (omega + w)) / r + coupling * w
            ld = last_drive_rate[i]
            steer.append(angle)
            drive_rate.append(d)
            steer_accel.append((w - last_rate[i]) / dt)
            drive_angle.append(last_drive_angle[i] + 0.5 * (d + ld) * dt)
            drive_accel.append((d - ld) / dt)
        self._set_last_values((steer, steer_rate, steer_accel, drive_angle, drive_rate,
                               drive_accel))
