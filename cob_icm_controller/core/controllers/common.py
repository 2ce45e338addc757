"""The interface every controller implements, and the pieces they share."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..base import BaseModel, ConfigError, WheelCommand, WheelState, _check_range
from ..icm import twist_norm
from ..parameters import bounds as _bounds, default as _default
from ..potential import PotentialGains
from .gains import SphereGains


@dataclass(frozen=True)
class ControllerConfig:
    """Controller settings: the potential-field gains and the independent rho loop."""

    gains: PotentialGains = field(default_factory=PotentialGains)
    sphere: SphereGains = field(default_factory=SphereGains)
    rho_gain: float = _default('rho_gain')              # 1/s, proportional gain of rho
    rho_accel_max: float = _default('rho_accel_max')    # m/s^2, |d rho / dt| limit

    def __post_init__(self) -> None:
        """Validate the rho loop's values."""
        _check_range('rho_gain', self.rho_gain, *_bounds('rho_gain'))
        _check_range('rho_accel_max', self.rho_accel_max, *_bounds('rho_accel_max'))


def limit_targets(model: BaseModel, targets) -> np.ndarray:
    """Scale targets (..., 3) of (rho, phi, theta) down to the drive limits, direction kept.

    rho is clipped to [0, rho_max(phi, theta)]; the direction is never distorted.
    """
    targets = np.array(targets, dtype=float)
    rho_max = model.max_rho(targets[..., 1], targets[..., 2])
    targets[..., 0] = np.clip(targets[..., 0], 0.0, rho_max)
    return targets


def align_step(model: BaseModel, dt: float, angle, rate, drive_rate, goal,
               margin: float = 1.0):
    """One step of turning the wheels to ``goal`` angles with the base at rest, in limits.

    Used at start-up when the measured steering angles fit no ICM: each steering motor
    approaches its goal near time-optimally within its acceleration (rate sqrt(2 a |err|)
    with a margin), linearly close to the goal so that the discrete steps converge; the
    drives only cancel the turning contact point and the coupling, so nothing scrubs and
    the base does not move.  Returns ``(angle, rate, drive_rate, done)`` for the end of the
    step; at ``done`` the wheels stand at the goal, at rest.
    """
    c = model.config
    s_max, s_acc = c.max_steer_rate * margin, c.max_steer_accel * margin
    d_acc = c.max_drive_accel * margin
    err = goal - angle
    want = np.sign(err) * np.minimum.reduce([
        np.full_like(err, s_max), np.sqrt(2.0 * s_acc * 0.8 * np.abs(err)), 5.0 * np.abs(err)])
    rate_new = np.clip(want, rate - s_acc * dt, rate + s_acc * dt)
    h = model.coupling - model.d_w / model.r           # drive rate per steering rate
    drive_new = np.clip(h * rate_new, drive_rate - d_acc * dt, drive_rate + d_acc * dt)
    angle_new = angle + 0.5 * (rate + rate_new) * dt
    done = bool(np.all(np.abs(goal - angle_new) < 1e-3) and np.all(np.abs(rate_new) < 0.05)
                and np.all(np.abs(drive_new) < d_acc * dt))
    if done:
        z = np.zeros(model.n)
        return np.array(goal, dtype=float), z, z.copy(), True
    return angle_new, rate_new, drive_new, False


#: a measured configuration fits an ICM when its steering angles are within this (rad RMS)
FIT_TOLERANCE = 1e-3


class RhoControl:
    """rho controlled on its own: proportional with an acceleration limit."""

    SNAP = 0.005    # m/s

    def __init__(self, gain: float, accel_max: float) -> None:
        """Store the gain (1/s) and the acceleration limit (m/s^2)."""
        self.gain = gain
        self.accel_max = accel_max
        self.rho = 0.0
        self.rho_dot = 0.0

    def step(self, rho_target: float, dt: float, rho_max: float = np.inf) -> float:
        """Advance rho one step towards ``rho_target``, never above ``rho_max``."""
        error = rho_target - self.rho
        rate = min(max(self.gain * error, -self.accel_max), self.accel_max)
        new = self.rho + rate * dt
        # never overshoot, and finish the exponential tail: within SNAP of the target
        # (0.07 rad/s of drive on Care-O-bot 3) the last step goes all the way, so that
        # the base really comes to rest instead of creeping towards it
        if error * (rho_target - new) < 0.0 or abs(rho_target - new) <= self.SNAP:
            new = rho_target
        new = min(max(new, 0.0), rho_max)
        self.rho_dot = (new - self.rho) / dt
        self.rho = new
        return new


class Controller:
    """One control cycle: (target ICM, measured wheels) -> wheel set points."""

    name = 'controller'

    def __init__(self, model: BaseModel, config: ControllerConfig, dt: float) -> None:
        """Keep the model, settings and cycle time (s); start at rest, wheels at zero."""
        if not dt > 0.0:
            raise ConfigError(f'control period must be positive, got {dt!r}')
        self.model = model
        self.config = config
        self.dt = float(dt)
        self.rho_control = RhoControl(config.rho_gain, config.rho_accel_max)
        n = model.n
        self.phi = 0.0
        self.theta = 0.0
        self.phi_dot = 0.0
        self.theta_dot = 0.0
        self.last = WheelCommand.rest(np.zeros(n))
        self.debug = {'error': np.zeros(2), 'force': np.zeros(2), 'velocity': np.zeros(2)}
        self._target_key = None
        self._target_limited = np.zeros(3)
        self._target_rho_max = 0.0      # max_rho at the limited target's (phi, theta)
        self.aligning = False
        self._align_goal = np.zeros(n)

    @property
    def icm(self) -> np.ndarray:
        """Return the controlled ICM state (rho, phi, theta)."""
        return np.array([self.rho_control.rho, self.phi, self.theta])

    def limited_target(self, target) -> np.ndarray:
        """Scale a target (rho, phi, theta) down along its own (phi, theta) to the limits."""
        key = (float(target[0]), float(target[1]), float(target[2]))
        if key != self._target_key:
            self._target_key = key
            # limit_targets for one target, on floats (the same to the last bit)
            rho, phi, theta = key
            rho_max = self._target_rho_max = self.model.max_rho_value(phi, theta)
            self._target_limited = np.array([min(max(rho, 0.0), rho_max), phi, theta])
        return self._target_limited

    def reset(self, measured: WheelState) -> None:
        """Start from the measured wheel states: no step in any set point."""
        model = self.model
        phi, theta, err = model.fit_icm(measured.steer_angle)
        twist, _ = model.forward(measured.steer_angle, measured.steer_rate, measured.drive_rate)
        self.phi, self.theta = phi, theta
        # wheels that fit no ICM are first turned to the fitted configuration, at rest
        self.aligning = err > FIT_TOLERANCE
        u = model.axis_direction(phi, theta)
        self._align_goal = np.array(model.steer_angles_lists(
            u[:, 0].tolist(), u[:, 1].tolist(), measured.steer_angle.tolist())[0])
        self.phi_dot = self.theta_dot = 0.0
        self.rho_control.rho = float(twist_norm(twist, model.d_max))
        self.rho_control.rho_dot = 0.0
        self.last = WheelCommand(measured.steer_angle.astype(float).copy(),
                                 measured.steer_rate.astype(float).copy(),
                                 np.zeros(model.n),
                                 measured.drive_angle.astype(float).copy(),
                                 measured.drive_rate.astype(float).copy(),
                                 np.zeros(model.n))

    def step(self, target, measured: WheelState | None = None) -> WheelCommand:
        """Compute one cycle's wheel set points for target (rho, phi, theta)."""
        raise NotImplementedError

    def continue_from(self, other: Controller) -> None:
        """Take over the motion of ``other``, the core this one replaces: no step in any set point.

        A core of the same kind and ICM scale takes the controlled ICM and the last set points
        as they are (a gain changed); any other (another controller, another d_max) starts
        from the wheel states the last command of ``other`` leads to, as it would from
        measured ones.
        """
        if type(other) is type(self) and other.model.d_max == self.model.d_max:
            self.phi, self.theta = other.phi, other.theta
            self.phi_dot, self.theta_dot = other.phi_dot, other.theta_dot
            self.rho_control.rho = other.rho_control.rho
            self.rho_control.rho_dot = other.rho_control.rho_dot
            self.aligning, self._align_goal = other.aligning, other._align_goal
            self.last = other.last
        else:
            self.reset(other.planned_state())

    def planned_state(self) -> WheelState:
        """Return the wheel states the last command leads to (where a successor starts)."""
        last = self.last
        return WheelState(last.steer_angle.copy(), last.steer_rate.copy(),
                          last.drive_angle.copy(), last.drive_rate.copy())

    def _align_command(self) -> WheelCommand:
        """One start-up alignment cycle (see :func:`align_step`); rho is held at zero."""
        last = self.last
        angle, rate, drive, done = align_step(self.model, self.dt, last.steer_angle,
                                              last.steer_rate, last.drive_rate,
                                              self._align_goal)
        if done:
            self.aligning = False
        self.rho_control.rho = self.rho_control.rho_dot = 0.0
        return self._command(angle, rate, drive)

    def _command(self, steer_angle, steer_rate, drive_rate) -> WheelCommand:
        """Complete a command: integrate drive angles, difference rates into accelerations."""
        dt, last = self.dt, self.last
        cmd = WheelCommand(
            steer_angle=np.asarray(steer_angle, dtype=float),
            steer_rate=np.asarray(steer_rate, dtype=float),
            steer_accel=(steer_rate - last.steer_rate) / dt,
            drive_angle=last.drive_angle + 0.5 * (drive_rate + last.drive_rate) * dt,
            drive_rate=np.asarray(drive_rate, dtype=float),
            drive_accel=(drive_rate - last.drive_rate) / dt)
        self.last = cmd
        return cmd


def _command_of_lists(values: tuple) -> WheelCommand:
    return WheelCommand(*[np.array(v) for v in values])


def _lists_of_command(c: WheelCommand) -> tuple:
    return tuple(np.asarray(v, dtype=float).tolist()
                 for v in (c.steer_angle, c.steer_rate, c.steer_accel, c.drive_angle,
                           c.drive_rate, c.drive_accel))


def _debug_of_floats(values: tuple) -> dict:
    e0, e1, f0, f1, v0, v1 = values
    return {'error': np.array((e0, e1)), 'force': np.array((f0, f1)),
            'velocity': np.array((v0, v1))}


def _floats_of_debug(d: dict) -> tuple:
    return tuple(float(v) for name in ('error', 'force', 'velocity') for v in d[name])


class _TwoForms:
    """A value kept as numpy arrays (what callers read) or as floats (a fast path's).

    Assigning one form drops the other, which is made once, when it is next read.
    """

    def __init__(self, arrays: str, floats: str, to_arrays, to_floats) -> None:
        """Keep the forms in instance attributes ``arrays`` and ``floats``."""
        self._names = arrays, floats
        self._make = to_arrays, to_floats

    def _get(self, obj, k: int):
        value = getattr(obj, self._names[k])
        if value is None:
            value = self._make[k](getattr(obj, self._names[1 - k]))
            setattr(obj, self._names[k], value)
        return value

    def _set(self, obj, k: int, value) -> None:
        setattr(obj, self._names[k], value)
        setattr(obj, self._names[1 - k], None)

    def __get__(self, obj, owner=None):
        """Return the arrays form (the descriptor itself on the class)."""
        return self if obj is None else self._get(obj, 0)

    def __set__(self, obj, value) -> None:
        """Store the arrays form."""
        self._set(obj, 0, value)

    def floats(self, obj):
        """Return the floats form of ``obj``'s value."""
        return self._get(obj, 1)

    def set_floats(self, obj, values) -> None:
        """Store the floats form of ``obj``'s value."""
        self._set(obj, 1, values)


class FastPathMixin:
    """A controller whose cycle is computed with Python floats, numpy arrays made on demand.

    Mixed in before :class:`Controller`.  The subclass implements :meth:`_step_values`,
    which advances one cycle and stores the command with :meth:`_set_last_values` (six
    lists) and the debug values with :meth:`_set_debug_values` (six floats).  ``last`` and
    ``debug`` are then built as numpy arrays only when read; assigning them (as
    Controller.__init__, reset and _command do) works as before.  :meth:`step_lists` is the
    simulation's fast path: the command as lists, no arrays made at all.
    """

    #: every step's command, icm and debug are new objects, never changed later
    fresh_outputs = True

    #: the last command, as a WheelCommand of arrays or as six float lists
    last = _TwoForms('_last_cmd', '_last_values', _command_of_lists, _lists_of_command)
    #: the last step's 'error', 'force' and 'velocity' (phi, theta), as arrays or six floats
    debug = _TwoForms('_debug', '_debug_values', _debug_of_floats, _floats_of_debug)

    def last_values(self) -> tuple:
        """Return the last command's six arrays as float lists (do not modify them)."""
        return FastPathMixin.last.floats(self)

    def _set_last_values(self, values: tuple) -> None:
        FastPathMixin.last.set_floats(self, values)

    def debug_values(self) -> tuple:
        """Return :attr:`debug` as six floats: error, force and velocity (phi, theta)."""
        return FastPathMixin.debug.floats(self)

    def _set_debug_values(self, values: tuple) -> None:
        FastPathMixin.debug.set_floats(self, values)

    def icm_values(self) -> tuple:
        """Return :attr:`icm` as three floats (rho, phi, theta)."""
        return float(self.rho_control.rho), float(self.phi), float(self.theta)

    def step(self, target, measured: WheelState | None = None) -> WheelCommand:
        """Compute one cycle's wheel set points for target (rho, phi, theta)."""
        if self.aligning:
            return self._align_command()
        self._step_values(target)
        return self.last

    def step_lists(self, target) -> tuple:
        """Do :meth:`step`; return the command as six float lists (do not modify them).

        (steer angle, steer rate, steer accel, drive angle, drive rate, drive accel).
        """
        if self.aligning:
            self._align_command()
            return self.last_values()
        self._step_values(target)
        return self._last_values

    def _step_values(self, target) -> None:
        raise NotImplementedError
