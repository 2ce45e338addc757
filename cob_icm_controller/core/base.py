"""Kinematics of a base with N >= 3 steerable, sideways off-centred standard wheels.

Frames and signs.  Steering axis ``i`` sits at ``(x_i, y_i)`` (m) in the robot frame.  A
wheel module steered to ``psi_i`` (rad) rolls along ``e_i = (cos psi_i, sin psi_i)``; its
contact point lies ``wheel_offset`` (m) to the left of the axis, along
``n_i = (-sin psi_i, cos psi_i)`` (a negative offset puts it to the right).

Rolling without slip.  The steering axis moves with ``v_a,i = (v_x - omega y_i,
v_y + omega x_i)``.  The contact point's lateral velocity is ``n_i . v_a,i`` whatever the
offset, so the wheel must point along ``v_a,i`` (eq 9).  Along ``e_i`` the wheel centre moves
with ``e_i . v_a,i - wheel_offset (omega + omega_S,i)``: when the module turns (on the spot
or with the base) the off-centred contact point travels along the rolling direction and the
wheel has to roll with it, or it scrubs.

Steer/drive coupling.  In a Care-O-bot wheel module the drive motor turns the wheel through
a gear that the steering motion also drives: with the drive motor held, steering by one
radian rolls the wheel by ``-coupling`` radians.  So the drive motor rate is
``omega_D = omega_wheel + coupling * omega_S``.  Everything named ``drive`` here is the motor
side (what a wheel-module controller receives), ``wheel`` the wheel itself.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
import math

import numpy as np

from ..errors import ConfigError
from .angles import TWO_PI, wrap
from .parameters import (  # noqa: F401
    COB3_AXES,
    COB3_DRIVE_JOINTS,
    COB3_STEER_JOINTS,
    bounds as _bounds,
    default as _default,
)


def _check_range(name: str, value: float, low: float, high: float,
                 low_open: bool = False) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f'parameter {name} must be a number, got {value!r}')
    ok = math.isfinite(value) and (value > low if low_open else value >= low) and value <= high
    if not ok:
        bracket = '(' if low_open else '['
        raise ConfigError(f'parameter {name} = {value!r} is out of range {bracket}{low}, {high}]')


@dataclass(frozen=True)
class BaseConfig:
    """Geometry and actuator limits of the base (Care-O-bot 3 by default; units in names)."""

    #: steering-axis positions (x, y) in the robot frame, m; front-left first, counter-clockwise
    axes: tuple = COB3_AXES
    # defaults, units and ranges: core/parameters.py
    wheel_radius: float = _default('wheel_radius')
    wheel_offset: float = _default('wheel_offset')
    steer_drive_coupling: float = _default('steer_drive_coupling')
    d_max: float = _default('d_max')
    max_steer_rate: float = _default('max_steer_rate')
    max_steer_accel: float = _default('max_steer_accel')
    max_drive_rate: float = _default('max_drive_rate')
    max_drive_accel: float = _default('max_drive_accel')
    steer_joints: tuple = COB3_STEER_JOINTS
    drive_joints: tuple = COB3_DRIVE_JOINTS

    def __post_init__(self) -> None:
        """Validate every value; raise ConfigError naming the first bad one."""
        try:
            axes = tuple(tuple(a) for a in self.axes)
        except TypeError:
            raise ConfigError(f'parameter axes must be a list of (x, y) pairs, '
                              f'got {self.axes!r}') from None
        object.__setattr__(self, 'axes', axes)
        if len(axes) < 3 or any(len(a) != 2 for a in axes):
            raise ConfigError(f'parameter axes needs at least 3 (x, y) pairs, got {len(axes)}')
        for x, y in axes:
            _check_range('axes', x, *_bounds('axes_x'))
            _check_range('axes', y, *_bounds('axes_y'))
        axes = tuple((float(x), float(y)) for x, y in axes)
        object.__setattr__(self, 'axes', axes)
        for x, y in axes:
            if math.hypot(x, y) < 1e-3:
                raise ConfigError('parameter axes: a steering axis at the base centre '
                                  'makes eq 13 undefined; offsets must be >= 1 mm')
        for name in ('wheel_radius', 'wheel_offset', 'steer_drive_coupling', 'd_max',
                     'max_steer_rate', 'max_steer_accel', 'max_drive_rate', 'max_drive_accel'):
            _check_range(name, getattr(self, name), *_bounds(name))
        n = len(axes)
        for name in ('steer_joints', 'drive_joints'):
            names = getattr(self, name)
            if isinstance(names, str) or not isinstance(names, (list, tuple)) or \
                    not all(isinstance(j, str) and j for j in names):
                raise ConfigError(f'parameter {name} must be a list of joint names, '
                                  f'got {names!r}')
        steer, drive = tuple(self.steer_joints), tuple(self.drive_joints)
        if n != 4 and steer == COB3_STEER_JOINTS:       # other layouts get generated names
            steer = tuple(f'wheel{i}_steer_joint' for i in range(n))
        if n != 4 and drive == COB3_DRIVE_JOINTS:
            drive = tuple(f'wheel{i}_drive_joint' for i in range(n))
        if len(steer) != n or len(drive) != n:
            raise ConfigError(f'parameter steer_joints/drive_joints: need {n} names each')
        if len(set(steer + drive)) != 2 * n:
            raise ConfigError('parameter steer_joints/drive_joints: joint names must be unique')
        object.__setattr__(self, 'steer_joints', steer)
        object.__setattr__(self, 'drive_joints', drive)

    @property
    def n_wheels(self) -> int:
        """Return the number of wheel modules."""
        return len(self.axes)

    @property
    def max_wheel_speed(self) -> float:
        """Return the wheel's top ground speed (m/s) at the drive-rate limit."""
        return self.max_drive_rate * self.wheel_radius

    @classmethod
    def from_dict(cls, values: dict) -> 'BaseConfig':
        """Build from a flat dict (unknown keys ignored); 'axes_x'/'axes_y' lists accepted."""
        names = {f.name for f in fields(cls)}
        kwargs = {k: v for k, v in values.items() if k in names}
        if 'axes_x' in values or 'axes_y' in values:
            xs, ys = values.get('axes_x', []), values.get('axes_y', [])
            if not isinstance(xs, (list, tuple)) or not isinstance(ys, (list, tuple)):
                raise ConfigError('parameters axes_x and axes_y must be lists of numbers, '
                                  f'got {xs!r} and {ys!r}')
            if len(xs) != len(ys):
                raise ConfigError('parameters axes_x and axes_y must have the same length')
            kwargs['axes'] = tuple(zip(xs, ys))
        return cls(**kwargs)


@dataclass
class WheelCommand:
    """Per-wheel set points of one control cycle (arrays of shape (N,))."""

    steer_angle: np.ndarray    # rad, continuous (not wrapped)
    steer_rate: np.ndarray     # rad/s
    steer_accel: np.ndarray    # rad/s^2
    drive_angle: np.ndarray    # rad, integrated drive-motor angle
    drive_rate: np.ndarray     # rad/s, compensated for offset and coupling
    drive_accel: np.ndarray    # rad/s^2
    #: s, when this point is due, counted from when the command takes effect
    time_from_start: float = 0.0
    #: further points of the same command, ascending in time_from_start (WheelCommands
    #: whose own ``later`` is empty): followed as joint_trajectory_controller follows a
    #: multi-point trajectory; empty for a one-point command
    later: tuple = ()
    #: whether the points' accelerations were given (quintic between points) or not (cubic)
    with_accel: bool = True

    @classmethod
    def rest(cls, steer_angle, drive_angle=None) -> 'WheelCommand':
        """Return a command holding the given steering angles with the wheels stopped."""
        steer_angle = np.array(steer_angle, dtype=float)
        z = np.zeros_like(steer_angle)
        return cls(steer_angle, z.copy(), z.copy(),
                   z.copy() if drive_angle is None else np.array(drive_angle, dtype=float),
                   z.copy(), z.copy())


@dataclass
class WheelState:
    """Measured (or simulated) wheel-module states (arrays of shape (N,))."""

    steer_angle: np.ndarray
    steer_rate: np.ndarray
    drive_angle: np.ndarray
    drive_rate: np.ndarray

    @classmethod
    def zeros(cls, n: int) -> 'WheelState':
        """Return a base at rest with every wheel at angle zero."""
        return cls(np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n))

    def copy(self) -> 'WheelState':
        """Return a deep copy."""
        return WheelState(self.steer_angle.copy(), self.steer_rate.copy(),
                          self.drive_angle.copy(), self.drive_rate.copy())


@dataclass
class BaseModel:
    """Inverse and forward kinematics of the base described by a :class:`BaseConfig`."""

    config: BaseConfig = field(default_factory=BaseConfig)

    def __post_init__(self) -> None:
        """Precompute the geometry arrays."""
        axes = np.asarray(self.config.axes, dtype=float)
        self.x = axes[:, 0].copy()
        self.y = axes[:, 1].copy()
        self.n = len(axes)
        self.d_a = np.hypot(self.x, self.y)              # m, axis distance from centre
        self.phi_a = np.arctan2(self.y, self.x)          # rad, axis bearing
        c = self.config
        self.r = c.wheel_radius
        self.d_w = c.wheel_offset
        self.coupling = c.steer_drive_coupling
        self.d_max = c.d_max

    # ----------------------------------------------------------------- inverse
    def axis_velocity(self, twist) -> np.ndarray:
        """Return each steering axis's velocity (m/s), shape (..., N, 2), for twists (..., 3)."""
        t = np.asarray(twist, dtype=float)
        vx, vy, w = t[..., 0:1], t[..., 1:2], t[..., 2:3]
        return np.stack([vx - w * self.y, vy + w * self.x], axis=-1)

    def axis_direction(self, phi, theta) -> np.ndarray:
        """Return the axis velocities per unit rho for ICM (phi, theta), shape (..., N, 2)."""
        phi = np.asarray(phi, dtype=float)[..., None]
        theta = np.asarray(theta, dtype=float)[..., None]
        c, s = np.cos(theta), np.sin(theta) / self.d_max
        return np.stack([c * np.cos(phi) - s * self.y, c * np.sin(phi) + s * self.x], axis=-1)

    # ------------------------------------------------- per-cycle work (lists)
    # The controllers' per-cycle work on N ~ 4 wheels, written with Python floats: numpy's
    # per-call overhead outweighs its arithmetic on arrays that small.  The tests hold each
    # to an array form of the same equation (test/numpy_oracles.py).

    def geometry_lists(self) -> tuple[list, list]:
        """Return the steering-axis positions as two lists of floats ``(x, y)``."""
        return self.x.tolist(), self.y.tolist()

    def icm_steering_lists(self, phi: float, theta: float, phi_dot: float,
                           theta_dot: float, xs=None, ys=None):
        """Return ``(ux, uy, steer_rate, rho_max)`` for one ICM state and its rate.

        ``ux``, ``uy`` (lists of N) are the axis velocities per unit rho (their direction is
        eq 9's steering angle), ``steer_rate`` is eq 10 and ``rho_max`` the drive-limited
        rho of :meth:`max_rho`.  ``xs``/``ys`` are :meth:`geometry_lists` (computed when
        omitted).  On a steering axis (``|u_i| = 0``) the steer rate is nan.
        """
        if xs is None:
            xs, ys = self.geometry_lists()
        cp, sp, ct, st = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta)
        d_max = self.d_max
        sd = st / d_max
        cd = ct / d_max
        a_x = ct * cp
        a_y = ct * sp
        # dux = -ct sp phi_dot + (-st cp theta_dot) - cd theta_dot y, left to right
        b_x = -ct * sp * phi_dot + (-st * cp * theta_dot)
        b_y = ct * cp * phi_dot + (-st * sp * theta_dot)
        c = cd * theta_dot
        ux, uy, rate = [], [], []
        peak2 = -1.0
        for x, y in zip(xs, ys):
            u = a_x - sd * y
            v = a_y + sd * x
            du = b_x - c * y
            dv = b_y + c * x
            norm2 = u * u + v * v
            rate.append((u * dv - v * du) / norm2 if norm2 != 0.0 else math.nan)
            if norm2 > peak2:
                peak2 = norm2
            ux.append(u)
            uy.append(v)
        # sqrt is monotonic and correctly rounded: max of the roots = root of the max
        rho_max = self.config.max_drive_rate * self.r / (
            math.sqrt(peak2) + abs(self.d_w) * abs(sd))
        return ux, uy, rate, rho_max

    @staticmethod
    def steer_angles_lists(ux, uy, current, speed=None) -> tuple[list, list]:
        """Choose the steering angles for axis velocities ``(ux, uy)`` (eq 9), as two lists.

        Of ``psi`` and ``psi + pi`` (drive reversed) the one needing the least steering from
        ``current`` (N floats, rad, continuous) is taken.  Where an axis does not move
        (``speed``, the axis speeds, by default ``hypot(ux, uy)``, at most 1e-9) the wheel
        keeps its current angle.  Returns ``(angle, sign)`` with ``sign`` = -1 for reversed
        drive.
        """
        pi, two_pi, atan2 = math.pi, TWO_PI, math.atan2
        if speed is None:
            speed = map(math.hypot, ux, uy)
        angle, sign = [], []
        for u, v, cur, sp in zip(ux, uy, current, speed):
            forward = (atan2(v, u) - cur + pi) % two_pi - pi
            backward = forward + pi if forward < 0.0 else forward - pi
            use_back = abs(backward) < abs(forward)
            if sp > 1e-9:
                angle.append(cur + (backward if use_back else forward))
                sign.append(-1.0 if use_back else 1.0)
            else:
                angle.append(cur)
                sign.append(1.0)
        return angle, sign

    def wheel_rates(self, steer_rate, drive_rate) -> np.ndarray:
        """Return the wheels' own rolling rates (rad/s) from motor rates (coupling removed)."""
        return np.asarray(drive_rate, dtype=float) - self.coupling * np.asarray(steer_rate)

    # ----------------------------------------------------------------- forward
    def forward(self, steer_angle, steer_rate, drive_rate) -> tuple[np.ndarray, np.ndarray]:
        """Return the least-squares twist (..., 3) and the slip (..., ) from wheel states.

        Each rolling wheel fixes the velocity of its contact point to
        ``(r omega_wheel + d_w omega_S) e_i`` (no lateral slip); the twist is the rigid-body
        motion that best fits all 2N components, and the slip is the RMS over wheels of the
        contact-point velocity left over (m/s, zero when the wheels agree on one motion).
        """
        psi = np.asarray(steer_angle, dtype=float)
        steer_rate = np.asarray(steer_rate, dtype=float)
        cos, sin = np.cos(psi), np.sin(psi)
        cx = self.x - self.d_w * sin                      # contact point, m
        cy = self.y + self.d_w * cos
        speed = self.r * self.wheel_rates(steer_rate, drive_rate) + self.d_w * steer_rate
        bx, by = speed * cos, speed * sin
        n = float(self.n)
        sx, sy = cx.sum(-1), cy.sum(-1)
        m = np.zeros(psi.shape[:-1] + (3, 3))
        m[..., 0, 0] = n
        m[..., 1, 1] = n
        m[..., 0, 2] = m[..., 2, 0] = -sy
        m[..., 1, 2] = m[..., 2, 1] = sx
        m[..., 2, 2] = (cx * cx + cy * cy).sum(-1)
        rhs = np.stack([bx.sum(-1), by.sum(-1), (cx * by - cy * bx).sum(-1)], axis=-1)
        twist = np.linalg.solve(m, rhs[..., None])[..., 0]
        vx, vy, w = twist[..., 0:1], twist[..., 1:2], twist[..., 2:3]
        rx = bx - (vx - w * cy)
        ry = by - (vy + w * cx)
        slip = np.sqrt(np.mean(rx * rx + ry * ry, axis=-1))
        return twist, slip

    # ------------------------------------------------------------ singularities
    def singular_points(self) -> np.ndarray:
        """Return the 2N singular ICM configurations (phi, theta) of eq 13, shape (2N, 2).

        Row ``2 i`` is wheel i's point above the plane (theta > 0), row ``2 i + 1`` below.
        """
        theta = np.arctan(self.d_max / self.d_a)
        pts = np.empty((2 * self.n, 2))
        pts[0::2, 0] = wrap(self.phi_a - np.pi / 2)
        pts[0::2, 1] = theta
        pts[1::2, 0] = wrap(self.phi_a + np.pi / 2)
        pts[1::2, 1] = -theta
        return pts

    def singular_unit_vectors(self) -> np.ndarray:
        """Return the 2N singular points as unit vectors of (v_x, v_y, omega d_max)."""
        d = np.stack([self.y, -self.x, np.full(self.n, self.d_max)], axis=-1)
        d /= np.linalg.norm(d, axis=-1, keepdims=True)
        out = np.empty((2 * self.n, 3))
        out[0::2] = d
        out[1::2] = -d
        return out

    def icm_axis_distance(self, twist) -> np.ndarray:
        """Return the Cartesian distance (m) from the ICM (eq 2) to each steering axis.

        Equal to ``|v_a,i| / |omega|``; infinite for a translation.  Shape (..., N).
        """
        v = self.axis_velocity(twist)
        w = np.abs(np.asarray(twist, dtype=float)[..., 2:3])
        speed = np.hypot(v[..., 0], v[..., 1])
        with np.errstate(divide='ignore', invalid='ignore'):
            return np.where(w > 0.0, speed / np.where(w > 0.0, w, 1.0), np.inf)

    # ------------------------------------------------------------------ limits
    def max_rho(self, phi, theta) -> np.ndarray:
        """Return the largest rho (m/s) at ICM (phi, theta) with every drive within its rate.

        Steady state (no steering): drive motor rate per unit rho is at most
        ``(|u_i| + |d_w| |sin theta| / d_max) / r`` whichever way the wheel points.
        """
        u = self.axis_direction(phi, theta)
        demand = (np.hypot(u[..., 0], u[..., 1])
                  + abs(self.d_w) * np.abs(np.sin(np.asarray(theta)))[..., None] / self.d_max)
        return self.config.max_drive_rate * self.r / np.max(demand, axis=-1)

    def axis_direction_lists(self, phi: float, theta: float) -> tuple[list, list]:
        """Return :meth:`axis_direction` of one ICM as two lists ``(ux, uy)``, bit for bit."""
        ct = math.cos(theta)
        c_x, c_y, sd = ct * math.cos(phi), ct * math.sin(phi), math.sin(theta) / self.d_max
        xs, ys = self.geometry_lists()
        return [c_x - sd * y for y in ys], [c_y + sd * x for x in xs]

    def max_rho_value(self, phi: float, theta: float) -> float:
        """Return :meth:`max_rho` of one ICM as a float, the same to the last bit.

        The axis speeds go through np.hypot as in :meth:`max_rho` (math.hypot can differ
        in the last bit); the rest is the same arithmetic on floats.
        """
        ux, uy = self.axis_direction_lists(phi, theta)
        extra = abs(self.d_w) * abs(math.sin(theta)) / self.d_max
        demand = max(speed + extra for speed in np.hypot(ux, uy).tolist())
        return self.config.max_drive_rate * self.r / demand

    def fit_icm(self, steer_angle) -> tuple[float, float, float]:
        """Return the (phi, theta) whose steering angles best match ``steer_angle`` mod pi.

        Used at start-up to begin from the wheels' measured configuration.  Returns
        ``(phi, theta, rms_error)`` with the RMS of the angle mismatch (rad, mod pi).
        """
        steer_angle = np.asarray(steer_angle, dtype=float)
        phi_grid, theta_grid = np.meshgrid(np.linspace(-np.pi, np.pi, 73),
                                           np.linspace(-np.pi / 2, np.pi / 2, 37))

        def cost(phi, theta):
            u = self.axis_direction(phi, theta)
            psi = np.arctan2(u[..., 1], u[..., 0])
            err = np.sin(psi - steer_angle)             # zero for a match mod pi
            return np.mean(err * err, axis=-1)

        c = cost(phi_grid, theta_grid)
        k = np.unravel_index(np.argmin(c), c.shape)
        phi, theta = float(phi_grid[k]), float(theta_grid[k])
        step = np.array([np.pi / 36, np.pi / 36])
        best = float(c[k])
        for _ in range(400):                            # pattern search refinement
            improved = False
            for dphi, dtheta in ((1, 0), (-1, 0), (0, 1), (0, -1)):
                p = phi + dphi * step[0]
                t = float(np.clip(theta + dtheta * step[1], -np.pi / 2, np.pi / 2))
                val = float(cost(p, t))
                if val < best:
                    best, phi, theta, improved = val, float(wrap(p)), t, True
            if not improved:
                step /= 2.0
                if step[0] < 1e-6:
                    break
        return phi, theta, math.sqrt(best)
