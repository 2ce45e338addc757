"""What a view of the base shows, as plain geometry in the base frame (no ROS).

The ICM of a (rho, phi, theta) state (eq 2 with eq 6-8: at ``d_max / tan(theta)`` to the
left of the direction of travel), each wheel's contact-point velocity for a twist, and the
singular points (eq 13: the ICM on a steering axis) with the outline of their keep-out
regions, the potential field's ellipses of semi-axes ``a`` (phi) and ``b`` (theta)
(eq 17), mapped from the (phi, theta) plane into the base plane.
"""

from __future__ import annotations

import numpy as np

from .base import BaseModel

#: ICM positions farther than this (m) are not drawn (a translation puts it at infinity)
FAR = 20.0


def icm_point(phi, theta, d_max: float) -> np.ndarray:
    """Return the ICM (x, y) in the base frame for (phi, theta), shape (..., 2) (eq 2, 6-8).

    Infinite where theta = 0 (a translation).
    """
    phi = np.asarray(phi, dtype=float)
    theta = np.asarray(theta, dtype=float)
    with np.errstate(divide='ignore', invalid='ignore'):
        distance = d_max / np.tan(theta)
        distance = np.where(np.abs(np.sin(theta)) < 1e-12, np.inf, distance)
        xy = np.stack([-distance * np.sin(phi), distance * np.cos(phi)], axis=-1)
    return np.where(np.isnan(xy), np.inf, xy)          # inf * 0 along an axis: still far


def contact_points(model: BaseModel, steer_angle) -> np.ndarray:
    """Return the wheels' contact points (x, y) in the base frame, shape (N, 2)."""
    psi = np.asarray(steer_angle, dtype=float)
    return np.stack([model.x - model.d_w * np.sin(psi), model.y + model.d_w * np.cos(psi)],
                    axis=-1)


def contact_velocities(model: BaseModel, twist, steer_angle) -> np.ndarray:
    """Return the rigid-body velocity (m/s) of each contact point for a body twist, (N, 2)."""
    vx, vy, w = (float(v) for v in twist)
    c = contact_points(model, steer_angle)
    return np.stack([vx - w * c[:, 1], vy + w * c[:, 0]], axis=-1)


def keep_out_outlines(model: BaseModel, a: float, b: float, samples: int = 48) -> np.ndarray:
    """Return each singular point's keep-out ellipse mapped into the base plane.

    Shape (2N, samples + 1, 2), closed outlines; points beyond :data:`FAR` are clipped to
    it along their direction (an ellipse that reaches theta = 0 runs off to infinity).
    """
    t = np.linspace(0.0, 2.0 * np.pi, samples + 1)
    pts = model.singular_points()                       # (2N, 2): (phi, theta)
    phi = pts[:, :1] + a * np.cos(t)
    theta = pts[:, 1:] + b * np.sin(t)
    xy = icm_point(phi, theta, model.d_max)
    r = np.hypot(xy[..., 0], xy[..., 1])
    scale = np.where(np.isfinite(r) & (r > FAR), FAR / np.where(r > 0, r, 1.0), 1.0)
    xy = np.where(np.isfinite(xy), xy * scale[..., None], 0.0)
    return xy
