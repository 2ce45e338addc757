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
GRID = 64
#: fraction of each acceleration limit the plan uses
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
        # the rates to the limit (a target may need the full drive rate), the accelerations
        # with a margin for what changes between the grid points
        self.s_rate, self.s_acc = c.max_steer_rate, c.max_steer_accel * MARGIN
        self.d_rate, self.d_acc = c.max_drive_rate, c.max_drive_accel * MARGIN
        self.h = model.coupling - model.d_w / model.r      # drive rate per steer rate
        # at rest a turning wheel drives its motor by h times the steering: both limits
        self.align_acc = min(self.s_acc, self.d_acc / abs(self.h)) if self.h else self.s_acc
        self.align_rate = min(self.s_rate, self.d_rate / abs(self.h)) if self.h else \
            self.s_rate
        self._xs, self._ys = model.geometry_lists()
        self._d, self._r, self._dw = float(model.d_max), float(model.r), float(model.d_w)
        self._steer_limit, self._drive_limit = c.max_steer_rate, c.max_drive_rate
        self.clipped_cycles = 0
        self._start(WheelState.zeros(model.n))

    # ------------------------------------------------------------------ state
    def _start(self, state: WheelState) -> None:
        n = self.model.n
        self._angle = np.asarray(state.steer_angle, dtype=float).tolist()
        self._drive_angle = np.asarray(state.drive_angle, dtype=float).tolist()
        self._x = [0.0, 0.0, 0.0]
        self._time = 0.0                 # s since the plan began
        # the plan: segments (kind, data, start, end) in time order, 'align' (per wheel
        # bang-bang moves at rest) or 'line' (a twist line and its time table)
        self._segments = []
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
        """Return the plan at ``t`` as lists.

        The lists are X, X_dot, angle, steer rate, steer accel, drive rate, drive accel.
        """
        n = self.model.n
        for kind, data, start, end in self._segments:
            if t < end:
                break
        else:
            x, angle, drive = self._hold
            z = [0.0] * n
            return list(x), [0.0] * 3, list(angle), z, list(z), list(drive), list(z)
        tau = max(t - start, 0.0)
        if kind == 'align':
            out = [_bang_bang_at(p, tau) for p in data]
            rate = [o[1] for o in out]
            acc = [o[2] for o in out]
            h = self.h
            return ([0.0] * 3, [0.0] * 3, [o[0] for o in out], rate, acc,
                    [h * v for v in rate], [h * a for a in acc])
        s_grid, sig, t_grid = data[-3:]
        k = max(0, min(bisect_right(t_grid, tau) - 1, len(s_grid) - 2))
        ds = s_grid[k + 1] - s_grid[k]
        sig_dot = (sig[k + 1] ** 2 - sig[k] ** 2) / (2.0 * ds)
        u = tau - t_grid[k]
        s = min(s_grid[k] + sig[k] * u + 0.5 * sig_dot * u * u, 1.0)
        sigma = max(sig[k] + sig_dot * u, 0.0)
        return self._on_line(data, s, sigma, sig_dot)

    def _wheel_terms(self, line, s):
        """Yield per wheel (direction, beta', beta'', D, D') at s.

        These are the axis velocity (or the direction it leaves or reaches zero along), the
        steering angle's first two derivatives in s, the drive rate at rest of the path and
        its derivative.
        """
        x0, xa, xb, ux, uy, vx0, vy0, avx, avy, bvx, bvy, sign, base, *_ = line
        r, dw, d = self._r, self._dw, self._d
        w = (x0[2] + s * (xa[2] + s * xb[2])) / d
        w1 = (xa[2] + 2.0 * s * xb[2]) / d
        for i in range(len(sign)):
            vx = vx0[i] + s * (avx[i] + s * bvx[i])
            vy = vy0[i] + s * (avy[i] + s * bvy[i])
            v1x, v1y = avx[i] + 2.0 * s * bvx[i], avy[i] + 2.0 * s * bvy[i]
            speed2 = vx * vx + vy * vy
            if speed2 > 1e-18:
                speed = math.sqrt(speed2)
                cross1 = vx * v1y - vy * v1x
                dot1 = vx * v1x + vy * v1y
                b1 = cross1 / speed2
                b2 = (2.0 * (vx * bvy[i] - vy * bvx[i]) / speed2
                      - 2.0 * cross1 * dot1 / (speed2 * speed2))
                dspeed = dot1 / speed
                ax, ay = vx, vy
            else:
                # on the axis's zero (a start from rest, a stop): the direction it leaves
                # along or arrives from, not the rounding error's
                speed, b1, b2, dspeed = 0.0, 0.0, 0.0, math.hypot(v1x, v1y)
                ax, ay = (v1x, v1y) if s < 0.5 else (-v1x, -v1y)
            yield ((ax, ay), b1, b2, (sign[i] * speed - dw * w) / r,
                   (sign[i] * dspeed - dw * w1) / r)

    def _on_line(self, line, s, sigma, sig_dot):
        """Return the wheel states on the path at s, moving at sigma, sigma_dot."""
        x0, xa, xb = line[0], line[1], line[2]
        x = [x0[i] + s * (xa[i] + s * xb[i]) for i in range(3)]
        xd = [sigma * (xa[i] + 2.0 * s * xb[i]) for i in range(3)]
        angle, rate, acc, drive, dacc = [], [], [], [], []
        h = self.h
        anchors = line[13]
        k = min(int(s * GRID), GRID)
        base, ref = anchors[k]
        for i, ((ax, ay), b1, b2, d0, d1) in enumerate(self._wheel_terms(line, s)):
            # the angle from the nearest grid point's, where it is known unwrapped
            ux, uy = ref[i]
            angle.append(base[i] + math.atan2(ux * ay - uy * ax, ux * ax + uy * ay))
            rate.append(b1 * sigma)
            steer_acc = b2 * sigma * sigma + b1 * sig_dot
            acc.append(steer_acc)
            drive.append(d0 + h * b1 * sigma)
            dacc.append(d1 * sigma + h * steer_acc)
        return x, xd, angle, rate, acc, drive, dacc

    def _coefficients(self, line, s):
        """Return (cap, terms) at s.

        The rate cap on sigma, and per motor (alpha, gamma, b, limit) of
        accel = alpha sigma^2 + gamma sigma + b sigma_dot.
        """
        h = self.h
        cap = math.inf
        terms = []
        s_rate, d_rate, s_acc, d_acc = self.s_rate, self.d_rate, self.s_acc, self.d_acc
        for _, b1, b2, d0, d1 in self._wheel_terms(line, s):
            if abs(b1) > 1e-12:
                cap = min(cap, s_rate / abs(b1))
            e = h * b1
            if e > 1e-12:
                cap = min(cap, max(d_rate - d0, 0.0) / e)
            elif e < -1e-12:
                cap = min(cap, max(d_rate + d0, 0.0) / -e)
            terms.append((b2, 0.0, b1, s_acc))
            terms.append((h * b2, d1, e, d_acc))
        return cap, terms

    def _feasible_cap(self, cap, terms):
        """Return the largest sigma <= cap at which every motor's acceleration can be met.

        Bisection: the feasible sigmas form an interval from 0.
        """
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

    def _passes(self, coeffs, caps, sigma0, ds):
        """Return sigma on the grid.

        The backward pass from rest at the end and the forward pass from sigma0, each as hard
        as the limits at the point it starts a cell from.
        """
        bounds = self._bounds
        m = len(caps) - 1
        # the classic passes: backward from rest at the end decelerating as hard as the
        # cell's end allows, forward from sigma0 accelerating as hard as its start allows
        back = [0.0] * (m + 1)
        for k in range(m - 1, -1, -1):
            lo = bounds(coeffs[k + 1][1], back[k + 1])[0]
            lo = lo if lo <= 0.0 else 0.0
            back[k] = min(caps[k], math.sqrt(back[k + 1] ** 2 - 2.0 * lo * ds))
        sig = [min(max(sigma0, 0.0), back[0], caps[0])]
        for k in range(m):
            hi = bounds(coeffs[k][1], sig[k])[1]
            hi = hi if hi == hi else 0.0
            sig.append(min(back[k + 1], caps[k + 1],
                           math.sqrt(max(sig[k] ** 2 + 2.0 * hi * ds, 0.0))))
        sig[m] = 0.0
        return sig

    def _worst_cells(self, line, s_grid, sig, ds):
        """Return (cell, factor) for the cells whose middle breaks a motor limit."""
        out = []
        limits = (self.s_rate, self.s_acc / MARGIN, self.d_rate, self.d_acc / MARGIN)
        for k in range(len(sig) - 1):
            sig_dot = (sig[k + 1] ** 2 - sig[k] ** 2) / (2.0 * ds)
            ratio = 0.0
            for f in (0.25, 0.5, 0.75):
                sigma = math.sqrt(max((1.0 - f) * sig[k] ** 2 + f * sig[k + 1] ** 2, 0.0))
                _, _, _, rate, acc, drive, dacc = self._on_line(
                    line, (1.0 - f) * s_grid[k] + f * s_grid[k + 1], sigma, sig_dot)
                ratio = max(ratio, max(map(abs, rate)) / limits[0],
                            max(map(abs, acc)) / limits[1], max(map(abs, drive)) / limits[2],
                            max(map(abs, dacc)) / limits[3])
            if ratio > 1.0:
                out.append((k, min(0.97, 1.0 / math.sqrt(ratio))))
        return out

    def _plan_line(self, x0, x1, angle, sigma0, x0_dot=None):
        """Plan the path from twist x0 to x1.

        Straight, or (given the twist's rate of change x0_dot and sigma0 > 0) the quadratic
        leaving x0 along x0_dot / sigma0, so that every wheel's steering and drive rates go
        on without a jump.
        """
        n = self.model.n
        if x0_dot is not None and sigma0 > 0.0:
            xa = [v / sigma0 for v in x0_dot]
            xb = [x1[i] - x0[i] - xa[i] for i in range(3)]
        else:
            xa = [x1[i] - x0[i] for i in range(3)]
            xb = [0.0, 0.0, 0.0]
        vx0, vy0 = self._axis(x0)
        avx, avy = self._axis(xa)
        bvx, bvy = self._axis(xb)
        ux, uy, sign = [], [], []
        for i in range(n):
            if math.hypot(vx0[i], vy0[i]) > 1e-9:
                a, b = vx0[i], vy0[i]
            else:
                a, b = avx[i], avy[i]
            ux.append(a)
            uy.append(b)
            sign.append(1.0 if math.cos(angle[i] - math.atan2(b, a)) >= 0.0 else -1.0)
        line = [x0, xa, xb, ux, uy, vx0, vy0, avx, avy, bvx, bvy, sign, list(angle)]
        # the steering angles unwrapped along the grid: (angles, directions) per grid point
        anchors = []
        angles = list(angle)
        previous = [(u, v) for u, v in zip(ux, uy)]
        for k in range(GRID + 1):
            here = [t[0] for t in self._wheel_terms(line, k / GRID)]
            angles = [a + math.atan2(p[0] * q[1] - p[1] * q[0], p[0] * q[0] + p[1] * q[1])
                      for a, p, q in zip(angles, previous, here)]
            anchors.append((angles, here))
            previous = here
        line.append(anchors)
        m = GRID
        s_grid = [k / m for k in range(m + 1)]
        ds = 1.0 / m
        coeffs = [self._coefficients(line, s) for s in s_grid]
        caps = [self._feasible_cap(cap, terms) for cap, terms in coeffs]

        for _ in range(8):
            sig = self._passes(coeffs, caps, sigma0, ds)
            # the limits hold at the grid points; between them the motors' terms change:
            # where a cell's middle breaks a limit, slow that cell down and plan again
            worst = self._worst_cells(line, s_grid, sig, ds)
            if not worst:
                break
            for cell, factor in worst:
                caps[cell] *= factor
                caps[cell + 1] *= factor
        t_grid = [0.0]
        for k in range(m):
            t_grid.append(t_grid[-1] + 2.0 * ds / max(sig[k] + sig[k + 1], 1e-9))
        line += [s_grid, sig, t_grid]
        return line, t_grid[-1]

    def _from_rest(self, angle, rate, target_x, start):
        """Return the segments of a start from rest at ``start`` (s), and the end angles.

        The wheels are turned at rest to the line's directions, then the line follows.
        """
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
        moves = [_bang_bang(a, v, g, self.align_rate, self.align_acc)
                 for a, v, g in zip(angle, rate, goals)]
        align_end = start + max(p[3] + p[4] + p[5] for p in moves)
        line, duration = self._plan_line([0.0, 0.0, 0.0], list(target_x), goals, 0.0)
        return [('align', moves, start, align_end),
                ('line', line, align_end, align_end + duration)]

    def _continuing(self, x, xd, target_x, angle):
        """Plan the path to target_x that leaves the twist x at its rate xd.

        See :meth:`_plan_line`; sigma0 from the chord, lowered where the limits need it.
        """
        chord = math.sqrt(sum((a - b) ** 2 for a, b in zip(x, target_x)))
        speed = math.sqrt(sum(v * v for v in xd))
        if speed < 1e-9:
            return self._plan_line(x, target_x, angle, 0.0)
        sigma0 = speed / chord
        for _ in range(3):
            line, duration = self._plan_line(x, target_x, angle, sigma0, xd)
            start = line[-2][0]
            if start >= sigma0 * (1.0 - 1e-9):
                break
            sigma0 = max(start, 1e-6 * sigma0)
        # a curved path may bulge beyond the drive limits (where no sigma helps) or stall:
        # then the straight line, whose twists stay within the limits of its two ends
        limit = self.d_rate
        bulge = any(abs(t[3]) > limit for k in range(GRID + 1)
                    for t in self._wheel_terms(line, k / GRID))
        if bulge or not duration < 60.0:
            dx = [b - a for a, b in zip(x, target_x)]
            sigma0 = max(0.0, sum(a * b for a, b in zip(xd, dx)) / (chord * chord))
            line, duration = self._plan_line(x, target_x, angle, sigma0)
        return line, duration

    def _replan(self, target_x) -> None:
        """Plan from the plan's state now to the new target twist.

        From rest: turn, then the line.  Moving: the faster of the straight line and of
        stopping along the line to rest, turning and starting again (the line through a
        low twist turns every wheel quickly; at rest they turn freely).
        """
        x, xd, angle, rate, _, drive, _ = self._sample(self._time)
        self._time = 0.0
        target_x = list(target_x)
        if math.sqrt(sum((a - b) ** 2 for a, b in zip(x, target_x))) < 1e-12:
            self._segments = []
            self._hold = (target_x, angle, drive)
            return
        if math.sqrt(sum(v * v for v in x)) < 1e-9:
            segments = self._from_rest(angle, rate, target_x, 0.0)
        else:
            line, duration = self._continuing(x, xd, target_x, angle)
            segments = [('line', line, 0.0, duration)]
            # a path through the zero twist reverses every wheel's rolling there, which
            # the per-wheel sign of a path cannot follow: such a path is a stop and a start
            through_zero = min(math.sqrt(sum(v * v for v in self._on_line(
                line, k / GRID, 0.0, 0.0)[0])) for k in range(1, GRID)) < 1e-6
            if any(abs(v) > 1e-12 for v in target_x):
                stop, stop_time = self._continuing(x, xd, [0.0, 0.0, 0.0], angle)
                if stop_time < duration or through_zero:
                    end = self._on_line(stop, 1.0, 0.0, 0.0)
                    rest = self._from_rest(end[2], end[3], target_x, stop_time)
                    if rest[-1][3] < duration or through_zero:
                        segments = [('line', stop, 0.0, stop_time)] + rest
        self._segments = segments
        end = self._on_line(segments[-1][1], 1.0, 0.0, 0.0)
        self._hold = (target_x, end[2], end[5])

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
        # the last resort: a plan may overshoot a rate limit between its grid points by a
        # little; no command leaves the limits (counted in clipped_cycles)
        clipped = False
        for sm in samples:
            for values, limit in ((sm[3], self._steer_limit), (sm[5], self._drive_limit)):
                for i, v in enumerate(values):
                    if v > limit or v < -limit:
                        values[i] = limit if v > 0.0 else -limit
                        clipped = True
        self.clipped_cycles += clipped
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
