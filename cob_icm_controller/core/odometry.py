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


def integrate_pose(pose, twist, dt: float) -> list[float]:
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
    return [x + c * dx - s * dy, y + s * dx + c * dy, yaw_new]


def forward_values(model: BaseModel, steer_angle, steer_rate, drive_rate, xs=None, ys=None
                   ) -> tuple[tuple[float, float, float], float]:
    """Return :meth:`BaseModel.forward` (twist, slip) for one wheel state, on Python floats.

    The same least-squares fit, its 3 x 3 normal equations eliminated by hand: numpy's
    per-call overhead made the array form cost about 100 us a measurement, at the 100 Hz of
    joint_states.  ``xs``, ``ys``: :meth:`BaseModel.geometry_lists`, if the caller keeps them.
    """
    if xs is None:
        xs, ys = model.geometry_lists()
    x, y, d_w, r, k = xs, ys, model.d_w, model.r, model.coupling
    n = len(x)
    s_bx = s_by = s_m = s_cx = s_cy = s_cc = 0.0
    cxs, cys, bxs, bys = [], [], [], []
    for i in range(n):
        psi, ws = float(steer_angle[i]), float(steer_rate[i])
        c, s = math.cos(psi), math.sin(psi)
        cx, cy = x[i] - d_w * s, y[i] + d_w * c            # contact point, m
        speed = r * (float(drive_rate[i]) - k * ws) + d_w * ws
        bx, by = speed * c, speed * s
        s_bx += bx
        s_by += by
        s_m += cx * by - cy * bx
        s_cx += cx
        s_cy += cy
        s_cc += cx * cx + cy * cy
        cxs.append(cx)
        cys.append(cy)
        bxs.append(bx)
        bys.append(by)
    # rows 1 and 2: n vx - Sy w = Sbx, n vy + Sx w = Sby; row 3 then gives w
    w = (s_m + (s_cy * s_bx - s_cx * s_by) / n) / (s_cc - (s_cx * s_cx + s_cy * s_cy) / n)
    vx = (s_bx + s_cy * w) / n
    vy = (s_by - s_cx * w) / n
    residual = 0.0
    for cx, cy, bx, by in zip(cxs, cys, bxs, bys):
        rx = bx - (vx - w * cy)
        ry = by - (vy + w * cx)
        residual += rx * rx + ry * ry
    return (vx, vy, w), math.sqrt(residual / n)


class WheelOdometry:
    """Pose, twist and their covariances from a stream of timestamped wheel states."""

    def __init__(self, model: BaseModel) -> None:
        """Start at the origin, at rest, with no measurement yet."""
        self.model = model
        self._lever = float(np.sqrt(np.mean(model.x ** 2 + model.y ** 2)))   # m
        self.reset()

    @property
    def model(self) -> BaseModel:
        """Return the base model the wheel states are read with."""
        return self._model

    @model.setter
    def model(self, model: BaseModel) -> None:
        self._model = model
        self._xs, self._ys = model.geometry_lists()        # for forward_values

    def reset(self, pose=(0.0, 0.0, 0.0)) -> None:
        """Put the base at ``pose`` (x, y, yaw) and forget the last measurement."""
        self.pose = [float(v) for v in pose]                # x, y, yaw
        self.twist = [0.0, 0.0, 0.0]                        # v_x, v_y, omega
        self.slip = 0.0
        self.pose_variance = [0.0, 0.0, 0.0]                # x, y, yaw
        self.twist_variance = [TWIST_VARIANCE_FLOOR] * 3
        self.last_ns: int | None = None
        self.updates = 0

    def update(self, steer_angle, steer_rate, drive_rate, t_ns: int) -> bool:
        """Take one measurement at ``t_ns`` (ns); False (nothing changed) if it is not newer.

        The first measurement only sets the twist; later ones move the pose by the mean of
        the last and this twist over the time between them.
        """
        if self.last_ns is not None and t_ns <= self.last_ns:
            return False
        twist, slip = forward_values(self.model, steer_angle, steer_rate, drive_rate,
                                     self._xs, self._ys)
        linear = slip * slip + TWIST_VARIANCE_FLOOR
        variance = (linear, linear, linear / (self._lever * self._lever))
        if self.last_ns is not None:
            dt = (t_ns - self.last_ns) * 1e-9
            last = self.twist
            self.pose = integrate_pose(self.pose, [0.5 * (a + b) for a, b in zip(last, twist)],
                                       dt)
            dt2 = dt * dt
            self.pose_variance = [p + v * dt2 for p, v in zip(self.pose_variance, variance)]
        self.twist, self.slip, self.twist_variance = list(twist), slip, list(variance)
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
