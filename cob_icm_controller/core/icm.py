"""The spherical ICM representation of a planar twist (eq 1-8).

A twist ``t = (v_x, v_y, omega)`` (m/s, m/s, rad/s) in the robot frame maps to

* ``rho   = sqrt(v_x^2 + v_y^2 + (omega d_max)^2)``        (eq 3, m/s)
* ``phi   = atan2(v_y, v_x)``                              (eq 4, rad, in [-pi, pi))
* ``theta = atan(omega d_max / sqrt(v_x^2 + v_y^2))``      (eq 5, rad, in [-pi/2, pi/2])

and back by eq 6-8.  ``d_max`` (m) gives ``omega`` the dimension of a speed.

Where the representation is undefined the caller carries the last defined value:
``phi`` is undefined when ``v_x = v_y = 0`` (pure rotation or rest), ``theta`` when the
whole twist is zero.  :func:`twist_to_icm` takes those previous values and returns them
unchanged in exactly those cases (``defined`` flags say which).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .angles import wrap

#: Below this speed (m/s) a component counts as zero and its angle as undefined.
EPS_SPEED = 1e-12


class Icm(NamedTuple):
    """An ICM state (eq 3-5) with flags telling which angles were defined."""

    rho: np.ndarray
    phi: np.ndarray
    theta: np.ndarray
    phi_defined: np.ndarray
    theta_defined: np.ndarray


def twist_to_icm(twist, d_max: float, phi_prev=0.0, theta_prev=0.0) -> Icm:
    """Convert twists of shape (..., 3) to (rho, phi, theta) (eq 3-5).

    ``phi_prev`` / ``theta_prev`` (broadcastable to the leading shape) are returned where
    ``phi`` / ``theta`` are undefined.
    """
    twist = np.asarray(twist, dtype=float)
    if twist.shape[-1] != 3:
        raise ValueError(f'twist must have 3 components, got shape {twist.shape}')
    vx, vy, w = twist[..., 0], twist[..., 1], twist[..., 2] * d_max
    v = np.hypot(vx, vy)
    rho = np.sqrt(v * v + w * w)                                  # eq 3
    phi_defined = v > EPS_SPEED
    theta_defined = rho > EPS_SPEED
    phi = np.where(phi_defined, np.arctan2(vy, vx), wrap(phi_prev))      # eq 4
    theta = np.where(theta_defined, np.arctan2(w, v), theta_prev)        # eq 5
    return Icm(rho, wrap(phi), theta, phi_defined, theta_defined)


def icm_to_twist(rho, phi, theta, d_max: float) -> np.ndarray:
    """Convert (rho, phi, theta) back to twists of shape (..., 3) (eq 6-8)."""
    rho = np.asarray(rho, dtype=float)
    phi = np.asarray(phi, dtype=float)
    theta = np.asarray(theta, dtype=float)
    c = np.cos(theta)
    return np.stack(np.broadcast_arrays(rho * c * np.cos(phi),       # eq 6
                                        rho * c * np.sin(phi),       # eq 7
                                        rho * np.sin(theta) / d_max),  # eq 8
                    axis=-1)


def twist_norm(twist, d_max: float) -> np.ndarray:
    """Return rho (eq 3) of twists of shape (..., 3): the speed measure used by the metrics."""
    twist = np.asarray(twist, dtype=float)
    return np.sqrt(twist[..., 0] ** 2 + twist[..., 1] ** 2 + (twist[..., 2] * d_max) ** 2)


def icm_cartesian(twist) -> np.ndarray:
    """Return the ICM in the robot frame (eq 2), shape (..., 2); +-inf when omega = 0."""
    twist = np.asarray(twist, dtype=float)
    vx, vy, w = twist[..., 0], twist[..., 1], twist[..., 2]
    with np.errstate(divide='ignore', invalid='ignore'):
        x = np.where(w != 0.0, -vy / np.where(w != 0.0, w, 1.0), np.copysign(np.inf, -vy))
        y = np.where(w != 0.0, vx / np.where(w != 0.0, w, 1.0), np.copysign(np.inf, vx))
    return np.stack([x, y], axis=-1)
