"""Wheel odometry: the base's pose integrated from measured wheel states (no ROS).

Each measurement (steering angles and rates, drive-motor rates) gives the least-squares
rigid-body twist of :meth:`BaseModel.forward` (the off-centred contact point and the
steer/drive coupling included) and the slip left over.  The pose follows the trapezoid of
two successive twists along an exact arc, the way the fake base integrates its ground truth,
so that both agree when they see the same wheel states at the same times.

Covariances say how well the wheels agree: with slip ``s`` (m/s, the RMS contact-point
velocity no rigid motion explains) the twist variance is ``s^2`` along x and y and
``(s / d)^2`` about z (``d``: the RMS distance of the contact points from the centre); the
pose variance grows by the twist variance times ``dt^2`` each step, plus a floor so that a
perfect measurement still reads as a measurement.
"""

from __future__ import annotations

import math

import numpy as np

from .base import BaseModel

#: variance floor (m^2/s^2 and rad^2/s^2): what perfectly agreeing wheels still leave open
TWIST_VARIANCE_FLOOR = 1e-6


def integrate_pose(pose, twist, dt: float) -> np.ndarray:
    """Return the pose (x, y, yaw) after moving with body twist (v_x, v_y, omega) for dt s.

    Exact for a constant twist: the base follows a circular arc (a line when omega = 0).
    """
    x, y, yaw = (float(v) for v in pose)
    vx, vy, w = (float(v) for v in twist)
    turn = w * dt
    if abs(turn) < 1e-9:
        sin_term, cos_term = dt, 0.5 * turn * dt      # sin(wt)/w, (1 - cos(wt))/w
    else:
        sin_term, cos_term = math.sin(turn) / w, (1.0 - math.cos(turn)) / w
    dx = sin_term * vx - cos_term * vy                 # in the start frame
    dy = cos_term * vx + sin_term * vy
    c, s = math.cos(yaw), math.sin(yaw)
    yaw_new = math.atan2(math.sin(yaw + turn), math.cos(yaw + turn))
    return np.array([x + c * dx - s * dy, y + s * dx + c * dy, yaw_new])


class WheelOdometry:
    """Pose, twist and their covariances from a stream of timestamped wheel states."""

    def __init__(self, model: BaseModel) -> None:
        """Start at the origin, at rest, with no measurement yet."""
        self.model = model
        self._lever = float(np.sqrt(np.mean(model.x ** 2 + model.y ** 2)))   # m
        self.reset()

    def reset(self, pose=(0.0, 0.0, 0.0)) -> None:
        """Put the base at ``pose`` (x, y, yaw) and forget the last measurement."""
        self.pose = np.array(pose, dtype=float)
        self.twist = np.zeros(3)
        self.slip = 0.0
        self.pose_variance = np.zeros(3)          # x, y, yaw
        self.twist_variance = np.full(3, TWIST_VARIANCE_FLOOR)
        self.last_ns: int | None = None
        self.updates = 0

    def update(self, steer_angle, steer_rate, drive_rate, t_ns: int) -> bool:
        """Take one measurement at ``t_ns`` (ns); False (nothing changed) if it is not newer.

        The first measurement only sets the twist; later ones move the pose by the mean of
        the last and this twist over the time between them.
        """
        if self.last_ns is not None and t_ns <= self.last_ns:
            return False
        twist, slip = self.model.forward(steer_angle, steer_rate, drive_rate)
        twist = np.asarray(twist, dtype=float)
        slip = float(slip)
        linear = slip * slip + TWIST_VARIANCE_FLOOR
        self_var = np.array([linear, linear, linear / (self._lever * self._lever)])
        if self.last_ns is not None:
            dt = (t_ns - self.last_ns) * 1e-9
            self.pose = integrate_pose(self.pose, 0.5 * (self.twist + twist), dt)
            self.pose_variance = self.pose_variance + self_var * dt * dt
        self.twist, self.slip, self.twist_variance = twist, slip, self_var
        self.last_ns = int(t_ns)
        self.updates += 1
        return True

    def pose_covariance(self) -> list[float]:
        """Return the 6 x 6 row-major pose covariance (x, y, z, roll, pitch, yaw)."""
        return _covariance6(self.pose_variance)

    def twist_covariance(self) -> list[float]:
        """Return the 6 x 6 row-major twist covariance (v_x, v_y, v_z, roll, pitch, yaw rates)."""
        return _covariance6(self.twist_variance)


def _covariance6(variance_xy_yaw) -> list[float]:
    """Return a planar variance (x, y, yaw) as a 6 x 6 row-major list; z, roll, pitch fixed."""
    cov = [0.0] * 36
    cov[0], cov[7], cov[35] = (float(v) for v in variance_xy_yaw)
    return cov
