"""A controller that moves the twist to each target time-optimally under the motors' limits.

On each new target the twist's path is planned from where the plan stands: the straight
line in twist space ``X(s) = X0 + s (X* - X0)``, ``X = (v_x, v_y, omega d_max)``, from the
current twist to the limited target, ``s`` from 0 to 1.  Along it every wheel's axis
velocity is linear in ``s`` and never passes through zero (unless the line passes through
that axis's singular twist), so each wheel keeps its rolling direction sign, its steering
angle, rate and acceleration and its drive rate follow from ``s``, ``sigma = ds/dt`` and
``sigma_dot`` in closed form.  The path is then time-parameterised (the classic
time-optimal path parameterisation on a grid of ``s``, backward pass from rest at the end,
forward pass from the current speed along the line): every steering and drive motor
within its rate and acceleration limits (times a margin), rho dipping where the line
passes low twists.  A start from rest first turns the wheels, at rest and each
time-optimally, to the line's directions (the twist stays zero, so the wheels agree).

Every wheel state is computed from one twist, so the wheels agree exactly along the path;
each cycle's command carries ``points`` points (the plan sampled ``points`` times a cycle
and at its end, positions, rates and accelerations), which the base follows by quintic
interpolation.  ``points = 0`` gives one point per cycle (the state at its start and its
acceleration).
"""

from __future__ import annotations

from bisect import bisect_right
import math

import numpy as np

from ..base import WheelCommand, WheelState
from ..icm import twist_to_icm
from .common import Controller

#: grid cells of s per plan
GRID = 48
#: fraction of each rate and acceleration limit the plan uses
MARGIN = 0.95


def _bang_bang(x0: float, v0: float, goal: float, rate_max: float, accel: float):
    """Return (x0, sign, v, t1, t2, t3, peak, accel): a time-optimal move to rest at goal."""
    d = goal - x0
    v = max(-rate_max, min(rate_max, v0))
    sign = 1.0 if d - v * abs(v) / (2.0 * accel) >= 0.0 else -1.0
    d, v = sign * d, sign * v
    peak = math.sqrt(max(accel * d + 0.5 * v * v, 0.0))
    if peak <= rate_max:
        t2 = 0.0
    else:
        peak = rate_max
        t2 = (d - (rate_max * rate_max - 0.5 * v * v) / accel) / rate_max
    return (x0, sign, v, (peak - v) / accel, t2, peak / accel, peak, accel)


def _bang_bang_at(p, t: float):
    """Return (angle, rate, accel) of a :func:`_bang_bang` move ``t`` s after it began."""
    x0, sign, v, t1, t2, t3, peak, a = p
    if t < t1:
        x, r, acc = v * t + 0.5 * a * t * t, v + a * t, a
    else:
        x = v * t1 + 0.5 * a * t1 * t1
        if t < t1 + t2:
            x, r, acc = x + peak * (t - t1), peak, 0.0
        else:
            x += peak * t2
            u = min(t - t1 - t2, t3)
            x, r = x + peak * u - 0.5 * a * u * u, peak - a * u
            acc = -a if t - t1 - t2 < t3 else 0.0
    return x0 + sign * x, sign * r, sign * acc


class TempoController(Controller):
    """Time-optimal twist paths to each target, every wheel from the same twist."""

    name = 'tempo'
    #: points per cycle of each command (0: one point)
    points = 5

    def __init__(self, model, config, dt) -> None:
        """Keep the limits (times the margin) and start at rest."""
        super().__init__(model, config, dt)
        c = model.config
        self.s_rate, self.s_acc = c.max_steer_rate * MARGIN, c.max_steer_accel * MARGIN
        self.d_rate, self.d_acc = c.max_drive_rate * MARGIN, c.max_drive_accel * MARGIN
        self.h = model.coupling - model.d_w / model.r      # drive rate per steer rate
        # at rest a turning wheel drives its motor by h times the steering: both limits
        self.align_acc = min(self.s_acc, self.d_acc / abs(self.h)) if self.h else self.s_acc
        self.align_rate = min(self.s_rate, self.d_rate / abs(self.h)) if self.h else \
            self.s_rate
        self._xs, self._ys = model.geometry_lists()
        self._d, self._r, self._dw = float(model.d_max), float(model.r), float(model.d_w)
        self.clipped_cycles = 0
        self._start(WheelState.zeros(model.n))

    # ------------------------------------------------------------------ state
    def _start(self, state: WheelState) -> None:
        n = self.model.n
        self._angle = np.asarray(state.steer_angle, dtype=float).tolist()
        self._drive_angle = np.asarray(state.drive_angle, dtype=float).tolist()
        self._x = [0.0, 0.0, 0.0]
        self._time = 0.0                 # s since the plan began
        self._align = None               # per wheel bang-bang moves at rest, or None
        self._align_end = 0.0
        self._line = None                # the twist line and its time table, or None
        self._line_end = 0.0
        self._hold = ([0.0, 0.0, 0.0], list(self._angle), [0.0] * n)   # X, angle, drive
        self._key = None

    def reset(self, measured: WheelState) -> None:
        """Start from the measured wheel states (at rest: the twist is taken as zero)."""
        super().reset(measured)
        self.aligning = False
        self._start(measured)

    @property
    def icm(self) -> np.ndarray:
        """Return the planned twist as (rho, phi, theta)."""
        x = self._x
        icm = twist_to_icm(np.array([x[0], x[1], x[2] / self._d]), self._d, self.phi,
                           self.theta)
        self.phi, self.theta = float(icm.phi), float(icm.theta)
        return np.array([float(icm.rho), self.phi, self.theta])

    # --------------------------------------------------------------- the plan
    def _axis(self, x):
        """Return the axis velocities (lists) of twist X = (v_x, v_y, omega d_max)."""
        w = x[2] / self._d
        return [x[0] - w * y for y in self._ys], [x[1] + w * xx for xx in self._xs]

    def _sample(self, t: float):
        """Return the plan at ``t``: (X, X_dot, angle, steer rate, steer accel, drive rate,
        drive accel), lists."""
        n = self.model.n
        if self._align is not None and t < self._align_end:
            out = [_bang_bang_at(p, t) for p in self._align]
            rate = [o[1] for o in out]
            acc = [o[2] for o in out]
            h = self.h
            return ([0.0] * 3, [0.0] * 3, [o[0] for o in out], rate, acc,
                    [h * v for v in rate], [h * a for a in acc])
        line = self._line
        if line is None or t >= self._line_end:
            x, angle, drive = self._hold
            z = [0.0] * n
            return list(x), [0.0] * 3, list(angle), z, list(z), list(drive), list(z)
        x0, dx, ux, uy, vx0, vy0, dvx, dvy, sign, base, s_grid, sig, t_grid = line
        tau = t - self._align_end
        k = max(0, min(bisect_right(t_grid, tau) - 1, len(s_grid) - 2))
        ds = s_grid[k + 1] - s_grid[k]
        sig_dot = (sig[k + 1] ** 2 - sig[k] ** 2) / (2.0 * ds)
        u = tau - t_grid[k]
        s = min(s_grid[k] + sig[k] * u + 0.5 * sig_dot * u * u, 1.0)
        sigma = max(sig[k] + sig_dot * u, 0.0)
        return self._on_line(line, s, sigma, sig_dot)

    def _on_line(self, line, s, sigma, sig_dot):
        x0, dx, ux, uy, vx0, vy0, dvx, dvy, sign, base, *_ = line
        x = [x0[i] + s * dx[i] for i in range(3)]
        xd = [sigma * dx[i] for i in range(3)]
        angle, rate, acc, drive, dacc = [], [], [], [], []
        h, r, dw = self.h, self._r, self._dw
        w, dw_ = x[2] / self._d, dx[2] / self._d
        for i in range(len(sign)):
            vx, vy = vx0[i] + s * dvx[i], vy0[i] + s * dvy[i]
            cross0 = vx0[i] * dvy[i] - vy0[i] * dvx[i]
            speed2 = vx * vx + vy * vy
            speed = math.sqrt(speed2)
            dot = vx * dvx[i] + vy * dvy[i]
            if speed2 > 1e-18:
                b1 = cross0 / speed2
                b2 = -2.0 * cross0 * dot / (speed2 * speed2)
                dspeed = dot / speed
            else:
                b1 = b2 = 0.0
                dspeed = math.hypot(dvx[i], dvy[i])
            if speed2 <= 1e-18:
                # on the axis's zero (a start from rest, a stop): the direction it leaves
                # along or arrives from, not the rounding error's
                vx, vy = (dvx[i], dvy[i]) if s < 0.5 else (-dvx[i], -dvy[i])
            angle.append(base[i] + math.atan2(ux[i] * vy - uy[i] * vx,
                                              ux[i] * vx + uy[i] * vy))
            rate.append(b1 * sigma)
            a = b2 * sigma * sigma + b1 * sig_dot
            acc.append(a)
            drive.append((sign[i] * speed - dw * w) / r + h * b1 * sigma)
            dacc.append((sign[i] * dspeed - dw * dw_) / r * sigma + h * a)
        return x, xd, angle, rate, acc, drive, dacc

    def _coefficients(self, line, s):
        """Return per motor (cap, terms): the rate cap on sigma and (alpha, gamma, b) of
        accel = alpha sigma^2 + gamma sigma + b sigma_dot, at s."""
        x0, dx, ux, uy, vx0, vy0, dvx, dvy, sign, *_ = line
        h, r, dw = self.h, self._r, self._dw
        w = (x0[2] + s * dx[2]) / self._d
        dw_ = dx[2] / self._d
        cap = math.inf
        terms = []
        s_acc, d_acc = self.s_acc, self.d_acc
        for i in range(len(sign)):
            vx, vy = vx0[i] + s * dvx[i], vy0[i] + s * dvy[i]
            cross0 = vx0[i] * dvy[i] - vy0[i] * dvx[i]
            speed2 = vx * vx + vy * vy
            if speed2 > 1e-18:
                speed = math.sqrt(speed2)
                dot = vx * dvx[i] + vy * dvy[i]
                b1 = cross0 / speed2
                b2 = -2.0 * cross0 * dot / (speed2 * speed2)
                dspeed = dot / speed
            else:
                speed, b1, b2, dspeed = 0.0, 0.0, 0.0, math.hypot(dvx[i], dvy[i])
            if abs(b1) > 1e-12:
                cap = min(cap, self.s_rate / abs(b1))
            d0 = (sign[i] * speed - dw * w) / r
            e = h * b1
            if e > 1e-12:
                cap = min(cap, max(self.d_rate - d0, 0.0) / e)
            elif e < -1e-12:
                cap = min(cap, max(self.d_rate + d0, 0.0) / -e)
            terms.append((b2, 0.0, b1, s_acc))
            terms.append((h * b2, (sign[i] * dspeed - dw * dw_) / r, e, d_acc))
        return cap, terms

    def _feasible_cap(self, cap, terms):
        """Return the largest sigma <= cap at which some sigma_dot meets every motor's
        acceleration limit (bisection: the feasible sigmas form an interval from 0)."""
        if cap == math.inf:
            cap = 1e3
        lo, hi = self._bounds(terms, cap)
        if lo <= hi:
            return cap
        low, high = 0.0, cap
        for _ in range(30):
            mid = 0.5 * (low + high)
            lo, hi = self._bounds(terms, mid)
            if lo <= hi:
                low = mid
            else:
                high = mid
        return low

    @staticmethod
    def _bounds(terms, sigma):
        lo, hi = -math.inf, math.inf
        s2 = sigma * sigma
        for alpha, gamma, b, limit in terms:
            rest = alpha * s2 + gamma * sigma
            if abs(b) > 1e-12:
                a1, a2 = (-limit - rest) / b, (limit - rest) / b
                if a1 > a2:
                    a1, a2 = a2, a1
                lo, hi = max(lo, a1), min(hi, a2)
            elif abs(rest) > limit:
                return math.nan, math.nan        # too fast here whatever sigma_dot
        return lo, hi

    def _plan_line(self, x0, x1, angle, sigma0):
        dx = [x1[i] - x0[i] for i in range(3)]
        vx0, vy0 = self._axis(x0)
        vx1, vy1 = self._axis(x1)
        n = len(vx0)
        dvx = [vx1[i] - vx0[i] for i in range(n)]
        dvy = [vy1[i] - vy0[i] for i in range(n)]
        ux, uy, sign = [], [], []
        for i in range(n):
            if math.hypot(vx0[i], vy0[i]) > 1e-9:
                a, b = vx0[i], vy0[i]
            else:
                a, b = dvx[i], dvy[i]
            ux.append(a)
            uy.append(b)
            sign.append(1.0 if math.cos(angle[i] - math.atan2(b, a)) >= 0.0 else -1.0)
        line = [x0, dx, ux, uy, vx0, vy0, dvx, dvy, sign, list(angle)]
        m = GRID
        s_grid = [k / m for k in range(m + 1)]
        ds = 1.0 / m
        coeffs = [self._coefficients(line, s) for s in s_grid]
        caps = [self._feasible_cap(cap, terms) for cap, terms in coeffs]
        bounds = self._bounds

        def reach(k, k_next, sigma, top, low_end):
            """Return the sigma at grid point k_next reached from sigma at k by the constant
            sigma_dot that meets the limits at both ends: the largest (smallest when
            low_end) within [0, top], by bisection."""
            lo, hi = bounds(coeffs[k][1], sigma)
            if lo != lo:
                lo = hi = 0.0
            sign = 1.0 if k_next > k else -1.0
            a_hi = hi if sign > 0 else -lo            # sigma^2 grows by 2 a ds at most
            a_lo = lo if sign > 0 else -hi
            best = min(top, math.sqrt(max(sigma * sigma + 2.0 * a_hi * ds, 0.0)))
            floor = min(best, math.sqrt(max(sigma * sigma + 2.0 * a_lo * ds, 0.0)))

            def ok(c):
                acc = sign * (c * c - sigma * sigma) / (2.0 * ds)
                lo2, hi2 = bounds(coeffs[k_next][1], c)
                return lo2 - 1e-9 <= acc <= hi2 + 1e-9

            if ok(best):
                return best
            low, high = floor, best
            if not ok(low):
                return low
            for _ in range(10):
                mid = 0.5 * (low + high)
                if ok(mid):
                    low = mid
                else:
                    high = mid
            return low

        back = [0.0] * (m + 1)
        for k in range(m - 1, -1, -1):
            back[k] = reach(k + 1, k, back[k + 1], caps[k], False)
        sig = [min(max(sigma0, 0.0), back[0], caps[0])]
        for k in range(m):
            sig.append(reach(k, k + 1, sig[k], min(back[k + 1], caps[k + 1]), False))
        sig[m] = 0.0
        t_grid = [0.0]
        for k in range(m):
            t_grid.append(t_grid[-1] + 2.0 * ds / max(sig[k] + sig[k + 1], 1e-9))
        line += [s_grid, sig, t_grid]
        return line, t_grid[-1]

    def _replan(self, target_x) -> None:
        """Plan from the plan's state now to the new target twist."""
        x, xd, angle, rate, _, drive, _ = self._sample(self._time)
        self._time = 0.0
        self._align = None
        self._align_end = 0.0
        self._line = None
        self._line_end = 0.0
        rho0 = math.sqrt(sum(v * v for v in x))
        if math.sqrt(sum((a - b) ** 2 for a, b in zip(x, target_x))) < 1e-12:
            self._hold = (list(target_x), angle, drive)
            return
        if rho0 < 1e-9:
            # from rest: turn the wheels to the line's directions first, each on its own
            vx, vy = self._axis(target_x)
            goals = []
            for i, a in enumerate(angle):
                if math.hypot(vx[i], vy[i]) < 1e-9:
                    goals.append(a)
                    continue
                beta = math.atan2(vy[i], vx[i])
                delta = (beta - a + math.pi) % (2.0 * math.pi) - math.pi
                if abs(delta) > math.pi / 2:
                    delta -= math.copysign(math.pi, delta)
                goals.append(a + delta)
            self._align = [_bang_bang(a, v, g, self.align_rate, self.align_acc)
                           for a, v, g in zip(angle, rate, goals)]
            self._align_end = max(p[3] + p[4] + p[5] for p in self._align)
            angle = goals
            x = [0.0, 0.0, 0.0]
            sigma0 = 0.0
        else:
            dx = [target_x[i] - x[i] for i in range(3)]
            sigma0 = max(0.0, sum(a * b for a, b in zip(xd, dx)) / sum(v * v for v in dx))
        self._line, duration = self._plan_line(x, list(target_x), angle, sigma0)
        self._line_end = self._align_end + duration
        end = self._on_line(self._line, 1.0, 0.0, 0.0)
        self._hold = (list(target_x), end[2], end[5])

    # -------------------------------------------------------------- one cycle
    def step(self, target, measured: WheelState | None = None) -> WheelCommand:
        """Return this cycle's command: the plan sampled ``points`` times and at its end."""
        limited = self.limited_target(target)
        key = (float(limited[0]), float(limited[1]), float(limited[2]))
        if key != self._key:
            self._key = key
            rho, phi, theta = key
            ct = math.cos(theta)
            self._replan([rho * ct * math.cos(phi), rho * ct * math.sin(phi),
                          rho * math.sin(theta)])
        dt = self.dt
        count = max(int(self.points), 1)
        samples = [self._sample(self._time + j * dt / count) for j in range(count + 1)]
        n = self.model.n
        drive_angle = [list(self._drive_angle)]
        for j in range(count):
            a, b = samples[j], samples[j + 1]
            hstep = dt / count
            drive_angle.append([drive_angle[j][i] + 0.5 * (a[5][i] + b[5][i]) * hstep
                                + (a[6][i] - b[6][i]) * hstep * hstep / 12.0
                                for i in range(n)])
        commands = [WheelCommand(np.array(sm[2]), np.array(sm[3]), np.array(sm[4]),
                                 np.array(da), np.array(sm[5]), np.array(sm[6]),
                                 time_from_start=j * dt / count)
                    for j, (sm, da) in enumerate(zip(samples, drive_angle))]
        first = commands[0]
        if self.points > 0:
            first.later = tuple(commands[1:])
        self._time += dt
        self._drive_angle = drive_angle[-1]
        self._x = samples[-1][0]
        rho = math.sqrt(sum(v * v for v in self._x))
        self.rho_control.rho = rho
        self.last = first
        return first
