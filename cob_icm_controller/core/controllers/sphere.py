"""Past the paper: the ICM on the unit sphere, limits by construction, redundancy used.

The ICM is the unit vector ``n`` of the normalised twist ``(v_x, v_y, omega d_max) / rho``:
pure rotation is an ordinary point (the poles), distances are geodesic, and the 2N singular
configurations are the unit vectors of the wheel axes (eq 13 in vector form).  The twist is
``rho n`` with rho signed, so ``(rho, n)`` and ``(-rho, -n)`` are the same motion: of the
target and its antipode the controller takes the one it can reach sooner, and the wheels
flip their drive direction instead of turning half a revolution.

Each cycle plans one trajectory segment per motor (angle, rate, acceleration) that starts
where the previous one ended, so a plant that honours accelerations follows it exactly:

1. a velocity field on the sphere: the geodesic towards the target (capped speed), with each
   singular point's neighbourhood an obstacle whose approach component is turned aside
   (so a target straight behind it is reached round the side, no saddle) and never entered
   (the next position is predicted: no dive at a finite step);
2. the next ICM position (hence its velocity) and rho are chosen on the segment from "keep
   the wheels' rates" to "what the field asks" as far as every wheel's steer rate, steer
   acceleration, drive rate and drive acceleration allow (each is linear, to first order,
   in the ICM's displacement and in rho: the largest feasible step is found in closed
   form, then checked exactly and shortened if need be);
3. a final clip to the limits, which the planning makes a no-op in practice and which makes
   the limits hold for every command whatever happens (counted in ``clipped_cycles``).

How it is computed.  N is 3 to 6 wheels and the vectors have 3 components: numpy's
per-call overhead would be most of a cycle's cost, so the cycle runs on Python floats
(lists), a wheel's terms computed together in one loop over the wheels.  The tests
hold the cycle to an array form of the same equations (test/core/test_sphere_fast.py, to
1e-9 relative).
"""

from __future__ import annotations

import math

import numpy as np

from ..base import WheelCommand, WheelState
from .common import FIT_TOLERANCE, Controller, FastPathMixin, align_step
from .gains import SphereGains


def _dot(a, b):
    """Return the dot product of two 3-vectors."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _dot2(a, b):
    """Return the dot product of two 2-vectors."""
    return a[0] * b[0] + a[1] * b[1]


def _exp(n, v, dt):
    """Move from unit vector n along tangent velocity v for dt (the sphere's exponential map)."""
    v0, v1, v2 = v
    speed = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
    angle = speed * dt
    if angle < 1e-12:
        return n
    ca, sa = math.cos(angle), math.sin(angle)
    n0, n1, n2 = n
    o0 = ca * n0 + sa * (v0 / speed)
    o1 = ca * n1 + sa * (v1 / speed)
    o2 = ca * n2 + sa * (v2 / speed)
    norm = math.sqrt(o0 * o0 + o1 * o1 + o2 * o2)
    return [o0 / norm, o1 / norm, o2 / norm]


def _basis(n):
    """Return an orthonormal basis ``(e1, e2)`` of the tangent plane at n."""
    n0, n1, n2 = n
    a0, a1, a2 = (0.0, 0.0, 1.0) if abs(n2) < 0.9 else (1.0, 0.0, 0.0)
    an = a0 * n0 + a1 * n1 + a2 * n2
    t0, t1, t2 = a0 - an * n0, a1 - an * n1, a2 - an * n2
    norm = math.sqrt(t0 * t0 + t1 * t1 + t2 * t2)
    e0, e1, e2 = t0 / norm, t1 / norm, t2 / norm
    return [e0, e1, e2], [n1 * e2 - n2 * e1, n2 * e0 - n0 * e2, n0 * e1 - n1 * e0]


def _largest_step(lo, hi, base, step, smallest=False):
    """Return the largest lambda in [0, 1] with lo <= base + lambda step <= hi (all rows).

    With ``smallest`` the smallest such lambda instead.
    If no lambda satisfies every row, the one with the smallest worst violation is
    returned.  The second value says whether the answer is feasible.  All four are
    sequences of floats of one length.
    """
    # the bounds on lambda of the rows the step moves, tightened row by row (the
    # first of equal bounds kept, as max() and min() do)
    lam_lo, lam_hi = -math.inf, math.inf
    still_ok = True
    for l_i, h_i, b_i, s_i in zip(lo, hi, base, step):
        if abs(s_i) > 1e-15:
            a1, a2 = (l_i - b_i) / s_i, (h_i - b_i) / s_i
            if a2 < a1:
                a1, a2 = a2, a1
            if a1 > lam_lo:
                lam_lo = a1
            if a2 < lam_hi:
                lam_hi = a2
        elif not (b_i >= l_i - 1e-12 and b_i <= h_i + 1e-12):
            still_ok = False        # a row the step does not move must hold already
    lam_lo, lam_hi = max(0.0, lam_lo), min(1.0, lam_hi)
    if still_ok and lam_lo <= lam_hi:
        return (lam_lo if smallest else lam_hi), True
    return _least_violation(lo, hi, base, step), False


def _least_violation(lo, hi, base, step):
    """Return the lambda of :func:`_largest_step` when none is feasible.

    The candidates are 0, 1 and each moving row's bounds clipped to [0, 1] (the lower
    bounds first, then the upper, rows in order); the first with the smallest worst
    violation wins, as np.argmin picks it.  A candidate no better than the best so far is
    given up at the first row that shows it, and the row that last showed it is tried
    first (the worst violation is a maximum: the order of the rows does not change it).
    """
    lower, upper = [], []
    for l_i, h_i, b_i, s_i in zip(lo, hi, base, step):
        if abs(s_i) > 1e-15:
            a1, a2 = (l_i - b_i) / s_i, (h_i - b_i) / s_i
            low = a2 if a2 < a1 else a1         # min(a1, a2) and max(a1, a2)
            high = a2 if a2 > a1 else a1
            lower.append(1.0 if low > 1.0 else (0.0 if low < 0.0 else low))
            upper.append(1.0 if high > 1.0 else (0.0 if high < 0.0 else high))
    rows = list(zip(lo, hi, base, step))
    best, best_violation = 0.0, math.inf
    hot_l, hot_h, hot_b, hot_s = rows[0]        # the row tried first for each candidate
    for cand in [0.0, 1.0] + lower + upper:
        value = hot_b + cand * hot_s
        if hot_l - value >= best_violation or value - hot_h >= best_violation:
            continue
        # the worst of every row's two violations (as max() has it: NaN left out)
        violation = -math.inf
        for row in rows:
            l_i, h_i, b_i, s_i = row
            value = b_i + cand * s_i
            below, above = l_i - value, value - h_i
            if below > violation:
                violation = below
            if above > violation:
                violation = above
            if violation >= best_violation:
                hot_l, hot_h, hot_b, hot_s = row
                break
        if violation < best_violation:
            best, best_violation = cand, violation
    return float(best)


def _nearest_within(value, gains, lo, hi):
    """Return the x nearest ``value`` with lo <= x gains <= hi (all rows), else ``value``."""
    x_lo, x_hi = -math.inf, math.inf
    for g_i, l_i, h_i in zip(gains, lo, hi):
        if abs(g_i) > 1e-12:
            a1, a2 = l_i / g_i, h_i / g_i
            if a2 < a1:
                a1, a2 = a2, a1
            x_lo, x_hi = max(x_lo, a1), min(x_hi, a2)
        elif not l_i <= 0.0 <= h_i:
            return value
    if x_lo > x_hi:
        return value
    return min(max(value, x_lo), x_hi)


def _rate_window(rates, step, limit):
    """Return the bounds of rates one step of change from ``rates``, within limit.

    ``(lo, hi, lo - 1e-12, hi + 1e-12)`` with ``lo = np.maximum(-limit, rates - step)`` and
    ``hi = np.minimum(limit, rates + step)``, as lists.
    """
    lo, hi, lo_x, hi_x = [], [], [], []
    for x in rates:
        a, b = x - step, x + step
        a = a if a > -limit else -limit
        b = b if b < limit else limit
        lo.append(a)
        hi.append(b)
        lo_x.append(a - 1e-12)
        hi_x.append(b + 1e-12)
    return lo, hi, lo_x, hi_x


def _clip_window(values, rates, step, limit):
    """Return ``np.clip(np.clip(values, rates - step, rates + step), -limit, limit)``.

    And whether that moved a value by more than 1e-9.
    """
    out = []
    moved = False
    for value, w in zip(values, rates):
        a, b = w - step, w + step
        x = a if value < a else value
        x = b if x > b else x
        x = -limit if x < -limit else x
        x = limit if x > limit else x
        out.append(x)
        if abs(x - value) > 1e-9:
            moved = True
    return out, moved


#: each segment's end rates are this blend of "land on the new ICM's steering angles
#: exactly" and "the rates of the ICM's motion there": landing exactly leaves the rates no
#: freedom (an error in them alternates from cycle to cycle for ever), the rates alone let
#: the angles drift; half of each removes an angle or rate error within two cycles
LANDING_BLEND = 0.5


#: the twist path's accelerations are checked at this many equal steps a cycle at least
CHECK_STEPS = 5
#: a path whose accelerations exceed a limit is planned again with the acceleration
#: windows narrowed to what the excess asks, by this factor more, at most this many times
#: and never below MIN_WINDOW of their width
NARROW = 1.02
REPLANS = 4
MIN_WINDOW = 0.05


def _least_squares(m00, m01, m11, r0, r1):
    """Return the x (2,) minimising |a x - b| for a (M, 2), from its normal equations.

    ``m00, m01, m11`` are the products of a's columns, ``r0, r1`` those of each with b.
    Zero if the columns are degenerate.
    """
    det = m00 * m11 - m01 * m01
    if abs(det) <= 1e-12 * max(1.0, m00 * m11):
        return 0.0, 0.0
    return (m11 * r0 - m01 * r1) / det, (m00 * r1 - m01 * r0) / det


def _hermite_weights(s, dt):
    """Return the cubic Hermite weights over a cycle of ``dt`` s at its fraction ``s``.

    The curve is ``c0 p0 + c1 m0 + c2 p1 + c3 m1`` (points p, derivatives m, from the
    cycle's start to its end); its derivative weighs ``p0 - p1``, ``m0`` and ``m1`` by
    ``d0, d1, d3``, its second derivative by ``e0, e1, e3`` (the weight of ``p1`` is minus
    that of ``p0``).
    """
    s2, s3 = s * s, s * s * s
    c0, c1 = 2.0 * s3 - 3.0 * s2 + 1.0, (s3 - 2.0 * s2 + s) * dt
    c2, c3 = 3.0 * s2 - 2.0 * s3, (s3 - s2) * dt
    d0, d1 = (6.0 * s2 - 6.0 * s) / dt, 3.0 * s2 - 4.0 * s + 1.0
    d3 = 3.0 * s2 - 2.0 * s
    e0, e1, e3 = (12.0 * s - 6.0) / (dt * dt), (6.0 * s - 4.0) / dt, (6.0 * s - 2.0) / dt
    return c0, c1, c2, c3, d0, d1, d3, e0, e1, e3


class SphereController(FastPathMixin, Controller):
    """The ICM on the unit sphere with wheel limits respected by construction.

    The state (``n``, ``n_dot``, ``psi``, ``w_s``, ``w_d``, ``drive_angle``) is kept as
    lists of floats; the attributes of those names return it as numpy arrays.
    """

    name = 'sphere'

    def __init__(self, model, config, dt) -> None:
        """Set up; the singular points are the 2N unit vectors of the wheel axes."""
        super().__init__(model, config, dt)
        self.gains = config.sphere
        self.singular = model.singular_unit_vectors()
        self._singular_rows = self.singular.tolist()
        c = model.config
        m = self.gains.margin
        self.s_max, self.s_acc = c.max_steer_rate * m, c.max_steer_accel * m
        self.d_max_rate, self.d_acc = c.max_drive_rate * m, c.max_drive_accel * m
        self.h = model.coupling - model.d_w / model.r   # drive rate per steer rate
        # the model's constants as floats, read every cycle
        self._xs, self._ys = model.geometry_lists()
        self._d_max, self._r, self._d_w = float(model.d_max), float(model.r), float(model.d_w)
        self._n = [1.0, 0.0, 0.0]
        self._n_dot = [0.0, 0.0, 0.0]
        self.rho = 0.0
        zeros = [0.0] * model.n
        self._psi = zeros            # the plan's wheel state at the segment start
        self._w_s = zeros            # (lists are replaced, never changed in place: the
        self._w_d = zeros            # commands handed out share them)
        self._drive_angle = zeros
        self.aligning = False
        self._choice_key = None
        self._choice = (0.0, self._n)
        self.clipped_cycles = 0
        self.infeasible_cycles = 0
        #: trajectory points per command: 1 is one constant-acceleration segment per motor
        #: and cycle; more sample the cycle's one twist path at equal steps (positions,
        #: rates and accelerations), which a joint-trajectory follower interpolates
        self.points = int(round(self.gains.points))
        self._exact = self.points > 1
        self._blend = 1.0 if self._exact else LANDING_BLEND
        self._point_rows = None
        # the path's accelerations are checked at samples against the limits less the
        # margin: the quintics between the samples peak a little above them
        self._steer_accel_limit, self._drive_accel_limit = self.s_acc, self.d_acc
        self._s_scale = self._d_scale = 1.0     # the acceleration windows' narrowing
        self._k_xy = [(x / self._d_max, y / self._d_max) for x, y in zip(self._xs, self._ys)]
        self._turn = self.gains.turn_share * self.d_acc    # drive rate change for turning
        self._cos_replan = math.cos(2e-3)   # a prediction this far off is planned again
        self._cos_influence = math.cos(self.gains.influence)

    # ------------------------------------------------------------------ state
    n = property(lambda self: np.array(self._n), doc='the ICM, a unit vector (3,)')
    n_dot = property(lambda self: np.array(self._n_dot), doc="the ICM's velocity (3,)")
    psi = property(lambda self: np.array(self._psi), doc="the plan's steering angles (N,)")
    w_s = property(lambda self: np.array(self._w_s), doc="the plan's steering rates (N,)")
    w_d = property(lambda self: np.array(self._w_d), doc="the plan's drive rates (N,)")
    drive_angle = property(lambda self: np.array(self._drive_angle),
                           doc="the plan's drive angles (N,)")

    @property
    def icm(self) -> np.ndarray:
        """Return the ICM as (rho >= 0, phi, theta) of the twist rho n."""
        return np.array([abs(self.rho), self.phi, self.theta])

    def _update_angles(self) -> None:
        """Set (phi, theta) from the twist direction sign(rho) n, phi kept at the poles."""
        n = self._n if self.rho >= 0.0 else [-x for x in self._n]
        self.theta = math.asin(max(-1.0, min(1.0, float(n[2]))))
        if math.hypot(n[0], n[1]) > 1e-9:
            self.phi = math.atan2(n[1], n[0])

    def reset(self, measured: WheelState) -> None:
        """Start from the measured wheels: track at once if they agree, else align first."""
        model = self.model
        phi, theta, err = model.fit_icm(measured.steer_angle)
        self.phi, self.theta = phi, theta
        ct = math.cos(theta)
        self._n = [ct * math.cos(phi), ct * math.sin(phi), math.sin(theta)]
        self._n_dot = [0.0, 0.0, 0.0]
        twist, _ = model.forward(measured.steer_angle, measured.steer_rate, measured.drive_rate)
        tn = [float(twist[0]), float(twist[1]), float(twist[2] * model.d_max)]
        self.rho = _dot(tn, self._n)
        self._psi = measured.steer_angle.astype(float).tolist()
        self._w_s = np.clip(measured.steer_rate.astype(float), -self.s_max,
                            self.s_max).tolist()
        self._w_d = np.clip(measured.drive_rate.astype(float), -self.d_max_rate,
                            self.d_max_rate).tolist()
        self._drive_angle = measured.drive_angle.astype(float).tolist()
        self.aligning = err > FIT_TOLERANCE
        if self._exact and not self.aligning:
            # the ICM velocity that best explains the steering rates, so that the twist
            # path starts where the wheels are going
            qb, _, basis_rows, _, _, _ = self._geometry(self._n, False)
            fit = np.linalg.lstsq(np.asarray(qb), np.array(self._w_s), rcond=None)[0]
            self._n_dot = (np.asarray(basis_rows) @ fit).tolist()
        self.rho_control.rho = abs(self.rho)
        self.last = WheelCommand(self.psi, self.w_s, np.zeros(model.n),
                                 self.drive_angle, self.w_d, np.zeros(model.n))

    def planned_state(self) -> WheelState:
        """Return the wheel states at the end of the segment last commanded."""
        return WheelState(self.psi, self.w_s, self.drive_angle, self.w_d)

    def continue_from(self, other) -> None:
        """Start from the wheel states the last command of ``other`` leads to.

        Even from another sphere core: the plan is made from the wheel states, so it is
        made afresh from those.
        """
        self.reset(other.planned_state())

    # --------------------------------------------------------------- geometry
    def _axis_velocities(self, n):
        """Return ``(ux, uy)`` (lists of N), the axis velocities per unit rho at n."""
        n0, n1, n2 = n
        d_max = self._d_max
        ux = [n0 - n2 * y / d_max for y in self._ys]
        uy = [n1 + n2 * x / d_max for x in self._xs]
        return ux, uy

    def _steer_angles(self, ux, uy, speed):
        """Return the steering angles nearest the plan's current ones, and the drive signs.

        :meth:`BaseModel.steer_angles_lists`, given the axis speeds.
        """
        return self.model.steer_angles_lists(ux, uy, self._psi, speed)

    # --------------------------------------------------------------- guidance
    def _field(self, n, target):
        """Return the ICM velocity (tangent at n) the field asks for."""
        g = self.gains
        n0, n1, n2 = n
        x0, x1, x2 = target
        c = max(-1.0, min(1.0, n0 * x0 + n1 * x1 + n2 * x2))
        alpha = math.acos(c)
        v0 = v1 = v2 = 0.0
        if alpha > 1e-9:
            t0, t1, t2 = x0 - c * n0, x1 - c * n1, x2 - c * n2
            gain, norm = min(g.v_max, g.k_att * alpha), math.sqrt(t0 * t0 + t1 * t1 + t2 * t2)
            v0, v1, v2 = gain * t0 / norm, gain * t1 / norm, gain * t2 / norm
        rows = self._singular_rows
        cos_all = [x * n0 + y * n1 + z * n2 for x, y, z in rows]
        closest = math.acos(max(-1.0, min(1.0, max(cos_all))))
        speed = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
        cap = g.k_near * closest
        if speed > cap:
            f = cap / speed
            v0, v1, v2 = v0 * f, v1 * f, v2 * f
        cos_influence, influence, clearance = self._cos_influence, g.influence, g.clearance
        for j, cs in enumerate(cos_all):
            if not cs > cos_influence:
                continue
            s0, s1, s2 = rows[j]
            cs = min(1.0, cs)
            delta = math.acos(cs)
            d0, d1, d2 = s0 - cs * n0, s1 - cs * n1, s2 - cs * n2
            norm = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            if norm < 1e-12:
                continue
            d0, d1, d2 = d0 / norm, d1 / norm, d2 / norm
            w = min(1.0, (influence - delta) / (influence - clearance))
            approach = v0 * d0 + v1 * d1 + v2 * d2
            if approach > 0.0:
                f = w * approach
                v0, v1, v2 = v0 - f * d0, v1 - f * d1, v2 - f * d2
                # a target beyond the obstacle is reached round its side, not never
                target_delta = math.acos(max(-1.0, min(1.0, x0 * s0 + x1 * s1 + x2 * s2)))
                if target_delta > clearance:
                    side0, side1, side2 = n1 * d2 - n2 * d1, n2 * d0 - n0 * d2, n0 * d1 - n1 * d0
                    f = f * (1.0 if v0 * side0 + v1 * side1 + v2 * side2 >= 0.0 else -1.0)
                    v0, v1, v2 = v0 + f * side0, v1 + f * side1, v2 + f * side2
            if delta < clearance:
                f = g.push * (clearance - delta)
                v0, v1, v2 = v0 - f * d0, v1 - f * d1, v2 - f * d2
        return [v0, v1, v2]

    def _choose_target(self, rho_t, n_t):
        """Return the signed (rho, n) of the target or its antipode: the one that steers less.

        The ICM travels the shorter geodesic, and where that is towards the antipode the
        wheels reverse their drives instead of turning.  Reversing takes rho through zero,
        so at speed it is done only for a near reversal of the motion (the antipode within
        ``flip_reach`` rad: turning instead would swerve the base sideways); from rest or at
        low speed always.  Keeping the present drive direction is preferred by
        ``flip_margin`` rad so that the choice does not flicker.
        """
        g = self.gains
        c = max(-1.0, min(1.0, _dot(self._n, n_t)))
        keep = 1.0 if self.rho >= 0.0 else -1.0          # the sign that keeps rho's sign
        alpha_keep = math.acos(keep * c)
        alpha_flip = math.pi - alpha_keep
        slow = abs(self.rho) < g.flip_speed
        flip = alpha_flip < alpha_keep - g.flip_margin and (slow or alpha_flip < g.flip_reach)
        sign = -keep if flip else keep
        return sign * rho_t, [sign * x for x in n_t]

    # ------------------------------------------------------------------- step
    def step(self, target, measured: WheelState | None = None) -> WheelCommand:
        """Plan one segment towards target (rho, phi, theta) and return its start."""
        self._step_values(target)
        return self.last

    def step_lists(self, target) -> tuple:
        """Do :meth:`step`; return the command as six float lists (do not modify them)."""
        self._step_values(target)
        return self._last_values

    def _step_values(self, target) -> None:
        """Advance one cycle (aligning or tracking) and store its command."""
        if self.aligning:
            self._align_step()
            return
        rho_t, phi_t, theta_t = key = tuple(self.limited_target(target).tolist())
        if key != self._choice_key:          # decide once per target: no chattering
            ct = math.cos(theta_t)
            n_t = [ct * math.cos(phi_t), ct * math.sin(phi_t), math.sin(theta_t)]
            self._choice_key = key
            self._choice = self._choose_target(rho_t, n_t)
        self._track_step(*self._choice)

    def _track_step(self, rho_t, n_t) -> None:
        """One cycle of normal tracking.

        The segment's end is planned as a displacement of the ICM from where its present
        velocity leads.  Each wheel's end rate is half what carries it onto the new ICM's
        steering angle on a segment of constant acceleration and half the rate of the
        ICM's motion there (:data:`LANDING_BLEND`); its end angle is where that segment
        takes it, so the next segment starts exactly where this one ends, in angle and in
        rate, and a plant that follows segments never sees a jump.
        """
        dt = self.dt
        n, n_dot = self._n, self._n_dot
        # predicted with the present velocity (a predictor extrapolating the last change
        # would leave the field's attraction an undamped mode at k_att dt = 0.5)
        n_pred = _exp(n, n_dot, dt)
        windows = self._windows()
        icm = self._plan_icm(n_pred, n_dot, rho_t, n_t, windows)
        (a0, a1, a2), (b0, b1, b2) = n_dot, icm[1]
        t0, t1, t2 = _exp(n, [0.5 * (a0 + b0), 0.5 * (a1 + b1), 0.5 * (a2 + b2)], dt)
        n_true = [t0, t1, t2]
        start = (n_pred, n_dot)
        if t0 * n_pred[0] + t1 * n_pred[1] + t2 * n_pred[2] < self._cos_replan:
            # the field was asked at the wrong place: ask it where the ICM will be (rho
            # is planned once, after the ICM's step that is kept)
            start = (n_true, icm[1])
            icm = self._plan_icm(n_true, icm[1], rho_t, n_t, windows)
        plan = self._plan_rho(icm, windows)
        if not self._exact:
            self._emit(*plan)
            return
        # the limits bound each wheel's mean acceleration over the cycle; along the path
        # it varies: where it exceeds a limit somewhere, plan again with narrower windows
        for _ in range(REPLANS):
            rows, steer, drive = self._path_points(*plan)
            if steer >= 1.0 and drive >= 1.0:
                break
            self._s_scale = min(self._s_scale, steer / NARROW)
            self._d_scale = min(self._d_scale, drive / NARROW)
            plan = self._plan(*start, rho_t, n_t)
        else:
            rows, steer, drive = self._path_points(*plan)
        self._s_scale = self._d_scale = 1.0
        if steer < 1.0 or drive < 1.0:
            # the last resort: no command leaves the limits (counted in clipped_cycles)
            self.clipped_cycles += 1
            count = self.model.n
            s_lim, d_lim = self._steer_accel_limit, self._drive_accel_limit
            for row in rows:
                acc = row[3]
                for i, a in enumerate(acc):
                    lim = s_lim if i < count else d_lim
                    if a > lim or a < -lim:
                        acc[i] = lim if a > 0.0 else -lim
        self._emit(*plan, rows=rows)

    def _geometry(self, n, with_gb=True):
        """Return (qb, basis, basis_rows, psi, g, gb) of the ICM n.

        ``qb`` (N rows of 2) steering rates per ICM velocity in the tangent ``basis``
        (``(e1, e2)``; ``basis_rows`` is it as 3 rows of 2), ``psi`` the steering angles
        nearest the plan's, ``g`` the drive rates per unit rho, ``gb`` (N rows of 2) their
        change per unit rho and ICM velocity (None unless ``with_gb``).  Lists of floats.
        """
        e1, e2 = _basis(n)
        try:
            return self._tangent_terms(n, e1, e2, with_gb, 1.0, math.sqrt)
        except ZeroDivisionError:
            # on a steering axis (the field keeps the ICM away): numpy scalars give IEEE
            # inf/nan where Python floats raise
            with np.errstate(divide='ignore', invalid='ignore'):
                return self._tangent_terms(n, e1, e2, with_gb, np.float64(1.0), np.sqrt)

    def _tangent_terms(self, n, e1, e2, with_gb, one, sqrt):
        """Return :meth:`_geometry` from the tangent basis, in the number type of ``one``.

        Per wheel, ``(u, v)`` is the axis velocity per unit rho, ``Q`` (a row of 3) maps an
        ICM velocity to its steering rate (eq 10 on the sphere) and ``W`` (a row of 3) to
        the rate of change of |u_i|, the wheel speed per unit rho (eq 12's geometric
        part); both are taken times the basis at once.
        """
        d_max, r, d_w = self._d_max, self._r, self._d_w
        n0, n1, n2 = n
        a0, a1, a2 = e1
        b0, b1, b2 = e2
        ux, uy, qb, speed, wb = [], [], [], [], []
        for x, y in zip(self._xs, self._ys):
            u = n0 - n2 * y / d_max
            v = n1 + n2 * x / d_max
            m2 = (u * u + v * v) * one
            q0, q1, q2 = -v / m2, u / m2, (u * x + v * y) / (d_max * m2)
            ux.append(u)
            uy.append(v)
            qb.append([q0 * a0 + q1 * a1 + q2 * a2, q0 * b0 + q1 * b1 + q2 * b2])
            m = sqrt(m2)
            speed.append(m)
            if with_gb:
                w0, w1, w2 = u / m, v / m, (v * x - u * y) / (d_max * m)
                wb.append((w0 * a0 + w1 * a1 + w2 * a2, w0 * b0 + w1 * b1 + w2 * b2))
        if sqrt is not math.sqrt:
            speed = [float(x) for x in speed]      # the axis speeds as floats
        psi, sign = self.model.steer_angles_lists(ux, uy, self._psi, speed)
        omega = d_w * n[2] / d_max
        basis_rows = [[a0, b0], [a1, b1], [a2, b2]]
        if not with_gb:
            g = [(s * sp - omega) / r for s, sp in zip(sign, speed)]
            return qb, (e1, e2), basis_rows, psi, g, None
        # the drive-rate change per unit rho and ICM velocity: (sign W) times the basis,
        # less the wheel offset's share of the rotation
        c0, c1 = d_w / d_max * a2, d_w / d_max * b2
        g, gb = [], []
        for s, sp, (wa, wb_) in zip(sign, speed, wb):
            g.append((s * sp - omega) / r)
            gb.append([(s * wa - c0) / r, (s * wb_ - c1) / r])
        return qb, (e1, e2), basis_rows, psi, g, gb

    def _trapezoid_rates(self, psi_new):
        """Return the end rates of constant-acceleration segments from psi to psi_new."""
        dt = self.dt
        return [2.0 * (p - q) / dt - w for p, q, w in zip(psi_new, self._psi, self._w_s)]

    def _windows(self) -> tuple:
        """Return the rate windows the plans of this cycle are made within (lists).

        ``(s_lo, s_hi, d_lo, d_hi, lo, hi, s_lo_x, s_hi_x, d_lo_x, d_hi_x)``: one cycle of
        acceleration round the steering and the drive rates within their limits, the
        rows of the ICM step's linearised problem (steering, drive, turn), and the
        steering and drive windows widened by 1e-12 for the exact check.  They depend on
        the wheel state at the cycle's start and the windows' narrowing only.
        """
        dt = self.dt
        s_lo, s_hi, s_lo_x, s_hi_x = _rate_window(self._w_s, self._s_scale * self.s_acc * dt,
                                                  self.s_max)
        d_lo, d_hi, d_lo_x, d_hi_x = _rate_window(self._w_d, self._d_scale * self.d_acc * dt,
                                                  self.d_max_rate)
        count, turn = len(s_lo), self._turn
        return (s_lo, s_hi, d_lo, d_hi,
                s_lo + d_lo + [-turn] * count, s_hi + d_hi + [turn] * count,
                s_lo_x, s_hi_x, d_lo_x, d_hi_x)

    def _plan(self, n_pred, y_pred, rho_t, n_t):
        """Choose the next ICM and rho within every wheel limit.

        The unknown is the ICM's displacement ``z`` (tangent coordinates at ``n_pred``);
        the steering rates it needs are, to first order, ``w_0 + (2 / dt) Q z`` and the
        ICM's velocity at the end ``y_pred + (2 / dt) z``.  The largest step from "keep the
        wheels' rates" towards "what the field asks" within the linearised limits is
        taken, then checked exactly at the new ICM and shortened if the linearisation
        was optimistic (:meth:`_plan_icm`); then rho (:meth:`_plan_rho`).  Vectors in and
        out are lists of floats.
        """
        windows = self._windows()
        return self._plan_rho(self._plan_icm(n_pred, y_pred, rho_t, n_t, windows), windows)

    def _plan_icm(self, n_pred, y_pred, rho_t, n_t, windows):
        """Do the first part of :meth:`_plan`: the ICM's displacement, rho held.

        Returns what the second part takes: ``(n_next, n_dot_new, rho_t, y_d, psi_geo,
        g_n, w_s_new, base_d)``, with rho_t lowered so that the field's ICM speed fits the
        drives, ``y_d`` the field's velocity in the tangent basis and ``base_d`` the
        drive rates at the new ICM with rho held.
        """
        dt = self.dt
        h = self.h
        rho = self.rho
        qb, (e1, e2), basis_rows, psi_pred, g, gb = self._geometry(n_pred)
        f0, f1, f2 = self._field(n_pred, n_t)
        y_d = [e1[0] * f0 + e1[1] * f1 + e1[2] * f2,     # basis.T @ v: plain sums
               e2[0] * f0 + e2[1] * f1 + e2[2] * f2]
        if rho * rho_t < 0.0:
            # a drive reversal: rho passes through zero first and the ICM waits, so that
            # the wheels do not steer while the base barely moves (where a few mm/s of slip
            # would swing the measured direction of motion about)
            y_d = [0.0, 0.0]
        yd0, yd1 = y_d
        k = 2.0 / dt
        f0, f1, f2 = y_pred
        yb0 = e1[0] * f0 + e1[1] * f1 + e1[2] * f2
        yb1 = e2[0] * f0 + e2[1] * f1 + e2[2] * f2
        c = self._blend
        keep = 1.0 - c
        # per wheel: the steer rates per displacement (k Q, a row of 2), the rates w_0 the
        # present ICM velocity lands with (trapezoid and ICM rates blended), and the
        # normal equations of "keep the rates" (sums over the wheels in their order)
        a, w_0 = [], []
        m00 = m01 = m11 = r0 = r1 = 0.0
        for (q0, q1), p_new, p, w in zip(qb, psi_pred, self._psi, self._w_s):
            a0, a1 = k * q0, k * q1
            w0 = keep * (2.0 * (p_new - p) / dt - w) + c * (q0 * yb0 + q1 * yb1)
            a.append((a0, a1))
            w_0.append(w0)
            e = w - w0
            m00 += a0 * a0
            m01 += a0 * a1
            m11 += a1 * a1
            r0 += a0 * e
            r1 += a1 * e
        z00, z01 = _least_squares(m00, m01, m11, r0, r1)       # keep the rates
        # towards the field's velocity at the end
        dz0 = 0.5 * dt * (yd0 - yb0) - z00
        dz1 = 0.5 * dt * (yd1 - yb1) - z01
        gbase0, gbase1 = yb0 + k * z00, yb1 + k * z01
        gstep0, gstep1 = k * dz0, k * dz1
        # the rows of the linearised problem: steering rates, drive rates, turn
        need, base_s, step_s, base_d, step_d, base_t, step_t = [], [], [], [], [], [], []
        for (a0, a1), w0, (gb0, gb1), gi in zip(a, w_0, gb, g):
            need.append(abs(gb0 * yd0 + gb1 * yd1))
            bs = w0 + (a0 * z00 + a1 * z01)
            st = a0 * dz0 + a1 * dz1
            base_s.append(bs)
            step_s.append(st)
            base_d.append(rho * gi + h * bs)
            step_d.append(h * st)
            base_t.append(rho * (gb0 * gbase0 + gb1 * gbase1))
            step_t.append(rho * (gb0 * gstep0 + gb1 * gstep1))
        # slow down to turn: the rho at which the field's ICM speed fits the drives
        need = max(need)
        turn = self._turn
        if need * abs(rho_t) > turn:
            rho_t = math.copysign(turn / need, rho_t)
        _, _, _, _, lo, hi, s_lo_x, s_hi_x, d_lo_x, d_hi_x = windows
        lam, ok = _largest_step(lo, hi, base_s + base_d + base_t, step_s + step_d + step_t)
        if not ok:
            self.infeasible_cycles += 1
        # exactly at the new ICM: shorten the step until the true rates fit
        psi, w_s = self._psi, self._w_s
        for _ in range(8):
            z0, z1 = z00 + lam * dz0, z01 + lam * dz1
            v0, v1 = yb0 + k * z0, yb1 + k * z1
            n_next = _exp(n_pred, [x * z0 + y * z1 for x, y in basis_rows], 1.0)
            qb_n, (e1_n, e2_n), _, psi_geo, g_n, _ = self._geometry(n_next, False)
            (x0, y0), (x1, y1), (x2, y2) = basis_rows
            f0, f1, f2 = x0 * v0 + y0 * v1, x1 * v0 + y1 * v1, x2 * v0 + y2 * v1
            m0, m1, m2 = n_next
            radial = f0 * m0 + f1 * m1 + f2 * m2
            f0, f1, f2 = f0 - radial * m0, f1 - radial * m1, f2 - radial * m2     # tangent
            n_dot_new = [f0, f1, f2]
            t0 = e1_n[0] * f0 + e1_n[1] * f1 + e1_n[2] * f2
            t1 = e2_n[0] * f0 + e2_n[1] * f1 + e2_n[2] * f2
            w_s_new, base_d = [], []
            fits = True
            for (q0, q1), p_new, p, w, gi, s_l, s_h, d_l, d_h in zip(
                    qb_n, psi_geo, psi, w_s, g_n, s_lo_x, s_hi_x, d_lo_x, d_hi_x):
                ws = keep * (2.0 * (p_new - p) / dt - w) + c * (q0 * t0 + q1 * t1)
                bd = rho * gi + h * ws
                w_s_new.append(ws)
                base_d.append(bd)
                if not (ws >= s_l and ws <= s_h and bd >= d_l and bd <= d_h):
                    fits = False
            if fits and (not self._exact or (self._steer_path_fits(n_next, n_dot_new)
                                             and self._drive_path_fits(n_next, n_dot_new,
                                                                       psi_geo))):
                break
            lam *= 0.5
        return n_next, n_dot_new, rho_t, y_d, psi_geo, g_n, w_s_new, base_d

    def _plan_rho(self, icm, windows):
        """Do the second part of :meth:`_plan`: rho, the ICM's step (``icm``) taken.

        Returns ``(n_next, n_dot_new, rho_new, psi_new, w_s_new, w_d_new)``.
        """
        n_next, n_dot_new, rho_t, y_d, psi_geo, g_n, w_s_new, base_d = icm
        d_lo, d_hi = windows[2], windows[3]
        dt = self.dt
        h = self.h
        rho = self.rho
        if self._exact:
            psi_new = psi_geo        # several points a cycle: the wheels land exactly
        else:
            psi_new = [p + 0.5 * (x + y) * dt for p, x, y in zip(self._psi, self._w_s, w_s_new)]
        # 2. rho towards its target with the steering fixed, leaving the drives headroom
        #    for the next cycle's steering
        # (blended by how fast the field asks the ICM to move, so that it does not toggle)
        turning = min(1.0, math.sqrt(_dot2(y_d, y_d)) / 0.5)
        room = self.d_max_rate * (1.0 - (1.0 - self.gains.headroom) * turning)
        # the room is kept as far as one cycle's drive accelerations reach: a drive
        # beyond it (the room shrinks as the field turns) comes back at the limit
        # (max(lo, min(-room, hi)) and min(hi, max(room, lo)), written out)
        room_lo, room_hi = [], []
        nroom = -room
        for x, y in zip(d_lo, d_hi):
            m = y if y < nroom else nroom
            room_lo.append(m if m > x else x)
            m = x if x > room else room
            room_hi.append(m if m < y else y)
        towards_target = [(rho_t - rho) * x for x in g_n]
        lam, ok = _largest_step(room_lo, room_hi, base_d, towards_target)
        if ok:
            rho_new = rho + lam * (rho_t - rho)
        else:
            # rho must give way to stay within the drives: towards zero, as little as
            # leaves the room, or if that is more than one cycle can do, as far as the
            # drive accelerations allow
            towards_zero = [-rho * x for x in g_n]
            lam, ok = _largest_step(room_lo, room_hi, base_d, towards_zero, smallest=True)
            if not ok:
                lam, ok = _largest_step(d_lo, d_hi, base_d, towards_zero)
            rho_new = rho - lam * rho
            if not ok:
                # the ICM's motion alone takes a drive beyond its acceleration window:
                # the rho nearest that within every drive's window, if there is one
                # (it may be away from zero and from the target)
                rho_new = _nearest_within(rho_new, g_n, [x - h * y for x, y in zip(d_lo, w_s_new)],
                                          [x - h * y for x, y in zip(d_hi, w_s_new)])
        w_d_new = [rho_new * x + h * y for x, y in zip(g_n, w_s_new)]
        return n_next, n_dot_new, rho_new, psi_new, w_s_new, w_d_new

    def _emit(self, n_next, n_dot_new, rho_new, psi_new, w_s_new, w_d_new,
              rows=None) -> None:
        """Command the segment from the plan's current wheel state to the new one (lists).

        With ``rows`` (:meth:`_path_points`) the command is those points, the cycle's twist
        path sampled; otherwise it is one constant-acceleration segment per motor.
        """
        dt = self.dt
        w_s, w_d = self._w_s, self._w_d
        # limits hold for every command, whatever the planning achieved
        w_s_clipped, w_d_new, clipped = self._clip(w_s_new, w_d_new)
        if clipped:
            self.clipped_cycles += 1
            if w_s_clipped != w_s_new or rows is not None:
                # the segment must still end where the next begins (a one-point segment,
                # also where the plan was a path)
                w_s_new = w_s_clipped
                psi_new = [p + 0.5 * (x + y) * dt for p, x, y in zip(self._psi, w_s, w_s_new)]
        drive_angle = self._drive_angle
        if rows is not None and not clipped:
            self._point_rows = rows
            count = self.model.n
            _, angle, rate, accel = rows[0]
            self._set_last_values((angle[:count], rate[:count], accel[:count],
                                   angle[count:], rate[count:], accel[count:]))
            self._drive_angle = rows[-1][1][count:]
        else:
            self._point_rows = None
            self._set_last_values((self._psi, w_s,
                                   [(x - y) / dt for x, y in zip(w_s_new, w_s)], drive_angle,
                                   w_d, [(x - y) / dt for x, y in zip(w_d_new, w_d)]))
            self._drive_angle = [a + 0.5 * (x + y) * dt
                                 for a, x, y in zip(drive_angle, w_d, w_d_new)]
        self._psi, self._w_s, self._w_d = psi_new, w_s_new, w_d_new
        self._n, self._n_dot, self.rho = n_next, n_dot_new, float(rho_new)
        self.rho_control.rho = abs(self.rho)
        self._update_angles()
        # np.linalg.norm of a vector is the square root of its dot product
        self._set_debug_values((0.0, 0.0, 0.0, 0.0, math.sqrt(_dot(n_dot_new, n_dot_new)), 0.0))

    def _path_points(self, n1, m1, rho1, psi1, w_s1, w_d1) -> tuple:
        """Return the cycle's twist path sampled at ``points`` equal steps, as plant rows.

        The ICM runs along ``p / |p|`` with ``p`` the cubic Hermite curve (in R^3) from the
        present ICM and its velocity to ``n1`` and ``m1``; rho goes linearly to ``rho1``.
        Every wheel's state is that of the one twist at each sample: the steering angle is
        the direction of ``A_i p`` (the axis velocity, linear in ``p``), its rate and
        acceleration the derivatives of that direction, the drive rate eq 11 with the
        coupling, the drive angle the integral of the rate (Hermite's rule, exact for a
        cubic rate).  So the wheels agree at every sample, and in between as closely as a
        quintic through the samples follows the path.  The first and last samples take
        the plan's own angles and rates (the cycle's ends, where neighbouring commands
        meet).  Rows are ``(time_from_start, angles, rates, accels)``, steering then drive.

        Returns ``(rows, steer, drive)``: the rows and, for the steering and the drive
        motors, the narrowing of the planner's acceleration windows that would bring the
        path's accelerations within their limits (1.0 where they are; from the samples, or
        from :data:`CHECK_STEPS` samples a cycle where the points are fewer).
        """
        count = self.points - 1
        samples = self._path_samples(n1, m1, rho1, psi1, count)
        check = samples if count >= CHECK_STEPS else self._path_samples(
            n1, m1, rho1, psi1, CHECK_STEPS)
        dt = self.dt
        steer = self._narrowing(check, 2, self._w_s, w_s1, self._steer_accel_limit, self.s_acc)
        drive = self._narrowing(check, 4, self._w_d, w_d1, self._drive_accel_limit, self.d_acc)
        # the ends as planned (bit for bit where the neighbouring commands meet)
        first, last = samples[0], samples[-1]
        samples[0] = (self._psi, self._w_s, first[2], self._w_d, first[4])
        samples[-1] = (psi1, w_s1, last[2], w_d1, last[4])
        step = dt / count
        rows = []
        drive_angle = self._drive_angle
        for j, (angle, rate, acc, drive_rate, drive_acc) in enumerate(samples):
            if j:
                _, _, _, w_prev, a_prev = samples[j - 1]
                drive_angle = [q + 0.5 * (u + v) * step + (b - c) * step * step / 12.0
                               for q, u, v, b, c in zip(drive_angle, w_prev, drive_rate,
                                                        a_prev, drive_acc)]
            rows.append((j * step, angle + drive_angle, rate + drive_rate, acc + drive_acc))
        return rows, steer, drive

    def _steer_path_fits(self, n1, m1) -> bool:
        """Return whether the steering accelerations along the path to ``n1`` fit.

        They depend on the ICM's path only (not on rho), so the ICM's step is shortened
        until they do; checked at :data:`CHECK_STEPS` samples a cycle at least.
        """
        dt = self.dt
        count = max(self.points - 1, CHECK_STEPS)
        limit = self._steer_accel_limit
        n0, m0 = self._n, self._n_dot
        k_xy = self._k_xy
        # the curve's first and second derivatives (as in _path_samples), per sample
        diff = [a - c for a, c in zip(n0, n1)]
        for j in range(count + 1):
            s = j / count
            c0, c1, c2, c3, d0, d1, d3, e0, e1, e3 = _hermite_weights(s, dt)
            p0, p1, p2 = (c0 * a + c1 * b + c2 * c + c3 * e for a, b, c, e in zip(n0, m0, n1, m1))
            q0, q1, q2 = (d0 * f + d1 * b + d3 * e for f, b, e in zip(diff, m0, m1))
            r0, r1, r2 = (e0 * f + e1 * b + e3 * e for f, b, e in zip(diff, m0, m1))
            for kx, ky in k_xy:
                vx, vy = p0 - p2 * ky, p1 + p2 * kx
                vxd, vyd = q0 - q2 * ky, q1 + q2 * kx
                v2 = vx * vx + vy * vy
                cross = vx * vyd - vy * vxd
                a = ((vx * (r1 + r2 * kx) - vy * (r0 - r2 * ky)) / v2
                     - 2.0 * cross * (vx * vxd + vy * vyd) / (v2 * v2))
                if a > limit or a < -limit:
                    return False
        return True

    def _drive_path_fits(self, n1, m1, psi1) -> bool:
        """Return whether the drive accelerations along the path to ``n1`` fit, rho held.

        Near a steering axis a wheel's speed and direction change fast along the ICM's
        path, and its drive's acceleration peaks far above its mean over the cycle:
        narrowing the drives' windows (which bound the mean) would then only keep the ICM
        from braking, so the ICM's step is shortened instead, as for the steering.
        """
        limit = self._drive_accel_limit
        samples = self._path_samples(n1, m1, self.rho, psi1, max(self.points - 1, CHECK_STEPS))
        return all(-limit <= a <= limit for sample in samples for a in sample[4])

    def _narrowing(self, samples, column, start, end, limit, planned):
        """Return the window narrowing (<= 1) that keeps a motor group's accelerations.

        The planner bounds each motor's mean acceleration over the cycle (its rate change
        over dt) by ``planned``; along the path the acceleration peaks above the mean.  For
        each motor whose peak exceeds ``limit`` the mean that would bring the peak to the
        limit (the peak taken to scale with the mean) is a fraction of ``planned``; the
        smallest such fraction is returned, 1.0 when no motor exceeds its limit.
        """
        dt = self.dt
        out = 1.0
        for i, (w0, w1) in enumerate(zip(start, end)):
            peak = max(abs(sm[column][i]) for sm in samples)
            if peak > limit:
                mean = abs(w1 - w0) / dt
                out = min(out, max(mean * limit / (peak * planned), MIN_WINDOW))
        return out

    def _path_samples(self, n1, m1, rho1, psi1, count) -> list:
        """Return the wheel states at ``count + 1`` equal steps of the cycle's twist path.

        Each is ``(angles, steer rates, steer accels, drive rates, drive accels)``; the
        path is :meth:`_path_points`'s.
        """
        dt = self.dt
        n0, m0, rho0 = self._n, self._n_dot, self.rho
        d_max, r, h = self._d_max, self._r, self.h
        cw = self._d_w / d_max
        xs, ys = self._xs, self._ys
        drho = (rho1 - rho0) / dt
        pi, atan2, sqrt, two_pi = math.pi, math.atan2, math.sqrt, 2.0 * math.pi
        # each wheel's drive sign over the cycle, from its end angle
        flip = []
        for x, y, psi in zip(xs, ys, psi1):
            vx = n1[0] - n1[2] * y / d_max
            vy = n1[1] + n1[2] * x / d_max
            flip.append(math.cos(psi - atan2(vy, vx)) < 0.0)
        samples = []
        psi_prev = self._psi
        for j in range(count + 1):
            s = j / count
            tau = s * dt
            c0, c1, c2, c3, d0, d1, d3, e0, e1, e3 = _hermite_weights(s, dt)
            p = [c0 * a + c1 * b + c2 * c + c3 * e for a, b, c, e in zip(n0, m0, n1, m1)]
            pd = [d0 * (a - c) + d1 * b + d3 * e for a, b, c, e in zip(n0, m0, n1, m1)]
            pdd = [e0 * (a - c) + e1 * b + e3 * e for a, b, c, e in zip(n0, m0, n1, m1)]
            pn = sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2])
            pn_d = (p[0] * pd[0] + p[1] * pd[1] + p[2] * pd[2]) / pn
            rho = rho0 + drho * tau
            angle, rate, acc, drive, drive_acc = [], [], [], [], []
            for x, y, back, prev in zip(xs, ys, flip, psi_prev):
                ky, kx = y / d_max, x / d_max
                vx, vy = p[0] - p[2] * ky, p[1] + p[2] * kx
                vxd, vyd = pd[0] - pd[2] * ky, pd[1] + pd[2] * kx
                vxdd, vydd = pdd[0] - pdd[2] * ky, pdd[1] + pdd[2] * kx
                v2 = vx * vx + vy * vy
                cross = vx * vyd - vy * vxd
                dot = vx * vxd + vy * vyd
                w = cross / v2
                a = (vx * vydd - vy * vxdd) / v2 - 2.0 * cross * dot / (v2 * v2)
                beta = atan2(vy, vx) + (pi if back else 0.0)
                angle.append(prev + (beta - prev + pi) % two_pi - pi)
                v = sqrt(v2)
                sv, svd = (-v, -dot / v) if back else (v, dot / v)
                num, num_d = sv - cw * p[2], svd - cw * pd[2]
                g = num / (r * pn)
                g_d = (num_d * pn - num * pn_d) / (r * pn * pn)
                rate.append(w)
                acc.append(a)
                drive.append(rho * g + h * w)
                drive_acc.append(drho * g + rho * g_d + h * a)
            psi_prev = angle
            samples.append((angle, rate, acc, drive, drive_acc))
        return samples

    def point_rows(self):
        """Return the last command's points as plant rows, or None for a one-point command.

        Rows are ``(time_from_start, angles, rates, accels)`` with the steering motors
        first (do not modify them).
        """
        return self._point_rows

    @property
    def last(self) -> WheelCommand:
        """Return the last command, its further points in ``later``."""
        cmd = self._last_cmd
        if cmd is None:
            rows = self._point_rows
            if rows is None:
                return FastPathMixin.last.__get__(self)
            count = self.model.n
            array = np.array
            points = [WheelCommand(array(a[:count]), array(w[:count]), array(c[:count]),
                                   array(a[count:]), array(w[count:]), array(c[count:]),
                                   time_from_start=t) for t, a, w, c in rows]
            cmd = self._last_cmd = WheelCommand(
                points[0].steer_angle, points[0].steer_rate, points[0].steer_accel,
                points[0].drive_angle, points[0].drive_rate, points[0].drive_accel,
                later=tuple(points[1:]))
        return cmd

    @last.setter
    def last(self, cmd: WheelCommand) -> None:
        self._last_cmd = cmd
        self._last_values = None
        self._point_rows = None

    def _clip(self, w_s_new, w_d_new):
        """Clip new rates (lists) to the rate limits and to one step of acceleration."""
        c = self.model.config
        dt = self.dt
        s_acc, s_max = c.max_steer_accel * dt, c.max_steer_rate
        d_acc, d_max = c.max_drive_accel * dt, c.max_drive_rate
        s, s_moved = _clip_window(w_s_new, self._w_s, s_acc, s_max)
        d, d_moved = _clip_window(w_d_new, self._w_d, d_acc, d_max)
        return s, d, s_moved or d_moved

    # -------------------------------------------------------------- alignment
    def _align_step(self) -> None:
        """Bring inconsistent measured wheels to the fitted configuration, base at rest."""
        ux, uy = self._axis_velocities(self._n)
        goal, _ = self._steer_angles(ux, uy, np.hypot(ux, uy).tolist())
        goal = np.array(goal)
        psi, w_s, w_d = self.psi, self.w_s, self.w_d
        psi_next, w_s_new, w_d_new, done = align_step(
            self.model, self.dt, psi, w_s, w_d, goal, self.gains.margin)
        if done and self._exact:
            rows = self._align_landing(goal.tolist())
            if rows is not None:
                # tracking starts at rest on the goal: the wheels agree with the ICM
                self.aligning = False
                zeros = [0.0] * self.model.n
                self._emit(self._n, [0.0, 0.0, 0.0], 0.0, goal.tolist(), zeros, zeros,
                           rows=rows)
                return
        if done:
            # the last segment lands on the goal exactly (the next begins there): its end
            # rates are what that takes, small, and tracking starts from them
            dt = self.dt
            w_end = np.array(self._trapezoid_rates(goal))
            w_s_new = np.clip(w_end, w_s - self.s_acc * dt, w_s + self.s_acc * dt)
            w_d_new = np.clip(self.h * w_s_new, w_d - self.d_acc * dt, w_d + self.d_acc * dt)
            done = bool(np.all(w_s_new == w_end) and np.all(w_d_new == self.h * w_s_new))
            psi_next = goal if done else psi + 0.5 * (w_s + w_s_new) * dt
        if done:
            self.aligning = False
        self._emit(self._n, [0.0, 0.0, 0.0], 0.0, psi_next.tolist(), w_s_new.tolist(),
                   w_d_new.tolist())

    def _align_landing(self, goal):
        """Return the two points that bring the wheels onto ``goal`` at rest, or None.

        Each steering motor follows the cubic from its angle and rate to the goal at rest
        within one cycle, its drive stops at a constant rate of change; None when that
        needs more than a motor's acceleration.
        """
        dt = self.dt
        a_start, a_end, drive_acc = [], [], []
        for p, w, v, q in zip(self._psi, self._w_s, self._w_d, goal):
            d = q - p
            a_start.append((6.0 * d - 4.0 * w * dt) / (dt * dt))
            a_end.append((-6.0 * d + 2.0 * w * dt) / (dt * dt))
            drive_acc.append(-v / dt)
        if (max(map(abs, a_start + a_end)) > self.s_acc
                or max(map(abs, drive_acc)) > self.d_acc):
            return None
        zeros = [0.0] * self.model.n
        drive_end = [a + 0.5 * v * dt for a, v in zip(self._drive_angle, self._w_d)]
        return [(0.0, self._psi + self._drive_angle, self._w_s + self._w_d,
                 a_start + drive_acc),
                (dt, list(goal) + drive_end, zeros + zeros, a_end + drive_acc)]


__all__ = ['SphereController', 'SphereGains']
