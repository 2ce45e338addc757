"""Reference implementations on numpy arrays: the oracles the production fast paths match.

The controllers compute each cycle with Python floats over the wheels (numpy's per-call
overhead outweighs its arithmetic on four wheels). These are the same equations written the
direct way on arrays — eq 9 (steering angles), eq 10 (steering rates), eq 11 (drive rates)
and the two controllers' steps composed of them — kept here so that tests can hold the
production code to them within a tolerance.
"""

from __future__ import annotations

import math

import numpy as np

from cob_icm_controller.core.angles import diff, wrap_scalar
from cob_icm_controller.core.base import BaseModel, WheelCommand
from cob_icm_controller.core.icm import icm_to_twist
from cob_icm_controller.core.potential import PotentialGains

HALF_PI = 0.5 * np.pi


def repulsive_force(x, singular, gains: PotentialGains) -> np.ndarray:
    """Return the summed repulsive force F_S (eq 18) at ICM points x (..., 2): (..., 2).

    Inside r_0 each singularity pushes along the gradient of r_IS, away from itself; the
    magnitude is bounded at r_IS = 1e-9 so that the force stays finite on the point itself.
    """
    x = np.asarray(x, dtype=float)[..., None, :]
    dphi = diff(x[..., 0], singular[:, 0])
    dtheta = x[..., 1] - singular[:, 1]
    r = np.maximum(np.sqrt((dphi / gains.a) ** 2 + (dtheta / gains.b) ** 2), 1e-9)
    # eta (1/r - 1/r_0) / r^2 times d r / d x = (dphi / a^2, dtheta / b^2) / r
    scale = np.maximum(gains.eta * (1.0 / r - 1.0 / gains.r_0), 0.0) / (r * r * r)
    return np.stack([(scale * dphi).sum(-1) / gains.a ** 2,
                     (scale * dtheta).sum(-1) / gains.b ** 2], axis=-1)


def attractive_force(x, x_dot, x_target, gains: PotentialGains):
    """Return (F_T, x_dot_d, nu) of eq 19-21 for ICM x, its rate x_dot and target x_target.

    All three are (phi, theta) pairs; the phi error is wrapped so that the ICM is pulled the
    short way round.  Returns F_T and x_dot_d as arrays of shape (2,), nu as a float.
    """
    e_phi = wrap_scalar(float(x_target[0]) - float(x[0]))
    e_theta = float(x_target[1]) - float(x[1])
    gain = gains.k_p / gains.k_nu
    d_phi, d_theta = gain * e_phi, gain * e_theta                               # eq 20
    speed = math.hypot(d_phi, d_theta)
    nu = min(1.0, gains.v_max / speed) if speed > 0.0 else 1.0                  # eq 21
    force = np.array([-gains.k_nu * (float(x_dot[0]) - nu * d_phi),              # eq 19
                      -gains.k_nu * (float(x_dot[1]) - nu * d_theta)])
    return force, np.array([d_phi, d_theta]), nu


def steer_angles(model: BaseModel, axis_velocity, current):
    """Eq 9: of psi and psi + pi the angle nearer ``current``; held where an axis stands.

    Returns ``(angle, sign)`` with ``sign`` = -1 for reversed drive; shapes (..., N).
    """
    v = np.asarray(axis_velocity, dtype=float)
    current = np.asarray(current, dtype=float)
    speed = np.hypot(v[..., 0], v[..., 1])
    psi = np.arctan2(v[..., 1], v[..., 0])
    forward = diff(psi, current)
    backward = np.where(forward < 0.0, forward + np.pi, forward - np.pi)
    use_back = np.abs(backward) < np.abs(forward)
    delta = np.where(use_back, backward, forward)
    moving = speed > 1e-9
    angle = np.where(moving, current + delta, current)
    sign = np.where(moving & use_back, -1.0, 1.0)
    return angle, sign


def drive_rates(model: BaseModel, twist, steer_angle, steer_rate):
    """Eq 11: the drive-motor rates that roll each wheel without slip, for twists (..., 3).

    Includes the sideways offset (the contact point moves along the rolling direction when
    the module turns) and the steer/drive gear coupling.
    """
    v = model.axis_velocity(twist)
    t = np.asarray(twist, dtype=float)
    psi = np.asarray(steer_angle, dtype=float)
    steer_rate = np.asarray(steer_rate, dtype=float)
    along = np.cos(psi) * v[..., 0] + np.sin(psi) * v[..., 1]
    wheel = (along - model.d_w * (t[..., 2:3] + steer_rate)) / model.r
    return wheel + model.coupling * steer_rate


def icm_steering(model: BaseModel, phi, theta, phi_dot, theta_dot):
    """Return ``(ux, uy, steer_rate, rho_max)`` for one ICM state, as arrays.

    ``(ux, uy)`` are the axis velocities per unit rho, ``steer_rate`` eq 10 (inf or nan on
    a steering axis) and ``rho_max`` the drive-limited rho of ``BaseModel.max_rho``.
    """
    cp, sp, ct, st = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta)
    sd = st / model.d_max
    ux = ct * cp - sd * model.y
    uy = ct * sp + sd * model.x
    cd = ct / model.d_max
    dux = -ct * sp * phi_dot + (-st * cp * theta_dot) - cd * theta_dot * model.y
    duy = ct * cp * phi_dot + (-st * sp * theta_dot) + cd * theta_dot * model.x
    norm2 = ux * ux + uy * uy
    with np.errstate(divide='ignore', invalid='ignore'):
        steer_rate = (ux * duy - uy * dux) / norm2
    rho_max = model.config.max_drive_rate * model.r / (
        float(np.sqrt(norm2).max()) + abs(model.d_w) * abs(sd))
    return ux, uy, steer_rate, rho_max


def icm_drive_rates(model: BaseModel, rho, theta, ux, uy, steer_angle, steer_rate):
    """Eq 11 for rho times the unit axis velocities ``(ux, uy)``."""
    along = rho * (np.cos(steer_angle) * ux + np.sin(steer_angle) * uy)
    omega = rho * math.sin(theta) / model.d_max
    return ((along - model.d_w * (omega + steer_rate)) / model.r
            + model.coupling * steer_rate)


def paper_step(ctrl, target) -> WheelCommand:
    """One step of a PaperController, composed of the array functions above."""
    if ctrl.aligning:
        return ctrl._align_command()
    gains, dt, model = ctrl.config.gains, ctrl.dt, ctrl.model
    rho_d, phi_d, theta_d = ctrl.limited_target(target)
    x = np.array([ctrl.phi, ctrl.theta])
    x_dot = np.array([ctrl.phi_dot, ctrl.theta_dot])
    f_t, _, _ = attractive_force(x, x_dot, np.array([phi_d, theta_d]), gains)
    force = f_t + repulsive_force(x, ctrl.singular, gains)
    x_dot = x_dot + force / gains.virtual_mass * dt
    speed = math.hypot(x_dot[0], x_dot[1])
    if speed > gains.v_max:                      # the ICM's own speed held to v_max
        x_dot = x_dot * (gains.v_max / speed)
    phi = wrap_scalar(ctrl.phi + x_dot[0] * dt)
    theta = ctrl.theta + x_dot[1] * dt
    if abs(theta) > HALF_PI:
        theta = float(np.clip(theta, -HALF_PI, HALF_PI))
        x_dot[1] = 0.0
    ctrl.debug = {'error': np.array([wrap_scalar(phi_d - ctrl.phi), theta_d - ctrl.theta]),
                  'force': force, 'velocity': x_dot.copy()}
    ctrl.phi, ctrl.theta = phi, theta
    ctrl.phi_dot, ctrl.theta_dot = float(x_dot[0]), float(x_dot[1])
    ux, uy, steer_rate, rho_max = icm_steering(model, phi, theta, x_dot[0], x_dot[1])
    rho = ctrl.rho_control.step(rho_d, dt, rho_max)
    steer, _ = steer_angles(model, np.stack([ux, uy], -1), ctrl.last.steer_angle)
    if not np.all(np.isfinite(steer_rate)):     # on an axis: what the angle step needs
        steer_rate = np.where(np.isfinite(steer_rate), steer_rate,
                              (steer - ctrl.last.steer_angle) / dt)
    drive_rate = icm_drive_rates(model, rho, theta, ux, uy, steer, steer_rate)
    return ctrl._command(steer, steer_rate, drive_rate)


def direct_step(ctrl, target) -> WheelCommand:
    """One step of a DirectController, composed of the array functions above."""
    if ctrl.aligning:
        return ctrl._align_command()
    model, dt = ctrl.model, ctrl.dt
    rho_d, phi_d, theta_d = ctrl.limited_target(target)
    rho = ctrl.rho_control.step(rho_d, dt, float(model.max_rho(phi_d, theta_d)))
    ctrl.phi, ctrl.theta = float(phi_d), float(theta_d)
    ctrl.phi_dot = ctrl.theta_dot = 0.0
    twist = icm_to_twist(rho, phi_d, theta_d, model.d_max)
    desired, _ = steer_angles(model, model.axis_direction(phi_d, theta_d),
                              ctrl.last.steer_angle)
    limit = model.config.max_steer_rate
    steer_rate = np.clip((desired - ctrl.last.steer_angle) / dt, -limit, limit)
    steer = ctrl.last.steer_angle + steer_rate * dt
    drive_rate = drive_rates(model, twist, desired, steer_rate)
    peak = float(np.max(np.abs(drive_rate)))
    if peak > model.config.max_drive_rate:
        drive_rate = drive_rate * (model.config.max_drive_rate / peak)
    ctrl.debug = {'error': np.zeros(2), 'force': np.zeros(2), 'velocity': np.zeros(2)}
    return ctrl._command(steer, steer_rate, drive_rate)


STEPS = {'paper': paper_step, 'direct': direct_step}
