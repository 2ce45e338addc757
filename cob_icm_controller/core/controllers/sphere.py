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
"""

from __future__ import annotations

import math

import numpy as np

from ..base import WheelCommand, WheelState
from .common import FIT_TOLERANCE, Controller, align_step
from .gains import SphereGains


def _unit(v):
    return v / math.sqrt(float(v @ v))


def _exp(n, v, dt):
    """Move from unit vector n along tangent velocity v for dt (the sphere's exponential map)."""
    speed = math.sqrt(float(v @ v))
    angle = speed * dt
    if angle < 1e-12:
        return n
    out = math.cos(angle) * n + math.sin(angle) * (v / speed)
    return out / math.sqrt(float(out @ out))


def _cross(a, b):
    """Return the cross product of two 3-vectors (np.cross is slow on tiny arrays)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


def _basis(n):
    """Return an orthonormal basis (3, 2) of the tangent plane at n."""
    a = np.array([0.0, 0.0, 1.0]) if abs(n[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    e1 = _unit(a - (a @ n) * n)
    out = np.empty((3, 2))
    out[:, 0] = e1
    out[:, 1] = _cross(n, e1)
    return out


def _largest_step(lo, hi, base, step, smallest=False):
    """Return the largest lambda in [0, 1] with lo <= base + lambda step <= hi (all rows).

    With ``smallest`` the smallest such lambda instead.
    If no lambda satisfies every row, the one with the smallest worst violation is
    returned.  The second value says whether the answer is feasible.
    """
    with np.errstate(divide='ignore', invalid='ignore', over='ignore'):
        a1 = (lo - base) / step
        a2 = (hi - base) / step
    moving = np.abs(step) > 1e-15
    lower = np.where(moving, np.minimum(a1, a2), -np.inf)
    upper = np.where(moving, np.maximum(a1, a2), np.inf)
    still_ok = moving | ((base >= lo - 1e-12) & (base <= hi + 1e-12))
    lam_lo, lam_hi = max(0.0, float(lower.max())), min(1.0, float(upper.min()))
    if still_ok.all() and lam_lo <= lam_hi:
        return (lam_lo if smallest else lam_hi), True
    candidates = np.concatenate([[0.0, 1.0], np.clip(lower[moving], 0, 1),
                                 np.clip(upper[moving], 0, 1)])
    values = base[None, :] + candidates[:, None] * step[None, :]
    violation = np.maximum(lo - values, values - hi).max(axis=1)
    return float(candidates[int(np.argmin(violation))]), False


#: each segment's end rates are this blend of "land on the new ICM's steering angles
#: exactly" and "the rates of the ICM's motion there": landing exactly leaves the rates no
#: freedom (an error in them alternates from cycle to cycle for ever), the rates alone let
#: the angles drift; half of each removes an angle or rate error within two cycles
LANDING_BLEND = 0.5


def _least_squares(a, b):
    """Return the x (2,) minimising |a x - b| for a (M, 2); zero if a is degenerate."""
    m00, m01, m11 = float(a[:, 0] @ a[:, 0]), float(a[:, 0] @ a[:, 1]), float(a[:, 1] @ a[:, 1])
    r0, r1 = float(a[:, 0] @ b), float(a[:, 1] @ b)
    det = m00 * m11 - m01 * m01
    if abs(det) <= 1e-12 * max(1.0, m00 * m11):
        return np.zeros(2)
    return np.array([m11 * r0 - m01 * r1, m00 * r1 - m01 * r0]) / det


class SphereController(Controller):
    """The ICM on the unit sphere with wheel limits respected by construction."""

    name = 'sphere'

    def __init__(self, model, config, dt) -> None:
        """Set up; the singular points are the 2N unit vectors of the wheel axes."""
        super().__init__(model, config, dt)
        self.gains = config.sphere
        self.singular = model.singular_unit_vectors()
        c = model.config
        m = self.gains.margin
        self.s_max, self.s_acc = c.max_steer_rate * m, c.max_steer_accel * m
        self.d_max_rate, self.d_acc = c.max_drive_rate * m, c.max_drive_accel * m
        self.h = model.coupling - model.d_w / model.r   # drive rate per steer rate
        self.n = np.array([1.0, 0.0, 0.0])
        self.n_dot = np.zeros(3)
        self.rho = 0.0
        self.psi = np.zeros(model.n)        # the plan's wheel state at the segment start
        self.w_s = np.zeros(model.n)
        self.w_d = np.zeros(model.n)
        self.drive_angle = np.zeros(model.n)
        self.aligning = False
        self._choice_key = None
        self._choice = (0.0, self.n)
        self.clipped_cycles = 0
        self.infeasible_cycles = 0

    # ------------------------------------------------------------------ state
    @property
    def icm(self) -> np.ndarray:
        """Return the ICM as (rho >= 0, phi, theta) of the twist rho n."""
        return np.array([abs(self.rho), self.phi, self.theta])

    def _update_angles(self) -> None:
        """Set (phi, theta) from the twist direction sign(rho) n, phi kept at the poles."""
        n = self.n if self.rho >= 0.0 else -self.n
        self.theta = math.asin(max(-1.0, min(1.0, float(n[2]))))
        if math.hypot(n[0], n[1]) > 1e-9:
            self.phi = math.atan2(n[1], n[0])

    def reset(self, measured: WheelState) -> None:
        """Start from the measured wheels: track at once if they agree, else align first."""
        model = self.model
        phi, theta, err = model.fit_icm(measured.steer_angle)
        self.phi, self.theta = phi, theta
        ct = math.cos(theta)
        self.n = np.array([ct * math.cos(phi), ct * math.sin(phi), math.sin(theta)])
        self.n_dot = np.zeros(3)
        twist, _ = model.forward(measured.steer_angle, measured.steer_rate, measured.drive_rate)
        tn = np.array([twist[0], twist[1], twist[2] * model.d_max])
        self.rho = float(tn @ self.n)
        self.psi = measured.steer_angle.astype(float).copy()
        self.w_s = np.clip(measured.steer_rate.astype(float), -self.s_max, self.s_max)
        self.w_d = np.clip(measured.drive_rate.astype(float), -self.d_max_rate, self.d_max_rate)
        self.drive_angle = measured.drive_angle.astype(float).copy()
        self.aligning = err > FIT_TOLERANCE
        self.rho_control.rho = abs(self.rho)
        self.last = WheelCommand(self.psi.copy(), self.w_s.copy(), np.zeros(model.n),
                                 self.drive_angle.copy(), self.w_d.copy(), np.zeros(model.n))

    def planned_state(self) -> WheelState:
        """Return the wheel states at the end of the segment last commanded."""
        return WheelState(self.psi.copy(), self.w_s.copy(), self.drive_angle.copy(),
                          self.w_d.copy())

    # --------------------------------------------------------------- geometry
    def _wheel_terms(self, n):
        """Return (ux, uy, Q, W) at n.

        ``(ux, uy)`` (N,) are the axis velocities per unit rho; ``Q`` (N, 3) maps an ICM
        velocity to steering rates (eq 10 on the sphere); ``W`` (N, 3) maps it to the rate
        of change of |u_i|, the wheel speed per unit rho (eq 12's geometric part).
        """
        model = self.model
        ux = n[0] - n[2] * model.y / model.d_max
        uy = n[1] + n[2] * model.x / model.d_max
        norm2 = ux * ux + uy * uy
        q = np.empty((model.n, 3))
        q[:, 0], q[:, 1] = -uy / norm2, ux / norm2
        q[:, 2] = (ux * model.x + uy * model.y) / (model.d_max * norm2)
        norm = np.sqrt(norm2)
        w = np.empty((model.n, 3))
        w[:, 0], w[:, 1] = ux / norm, uy / norm
        w[:, 2] = (uy * model.x - ux * model.y) / (model.d_max * norm)
        return ux, uy, q, w

    def _steer_angles(self, ux, uy):
        """Return the steering angles nearest the plan's current ones, and the drive signs."""
        angle, sign = self.model.steer_angles(np.stack([ux, uy], -1), self.psi)
        return angle, sign

    # --------------------------------------------------------------- guidance
    def _field(self, n, target):
        """Return the ICM velocity (tangent at n) the field asks for."""
        g = self.gains
        c = max(-1.0, min(1.0, float(n @ target)))
        alpha = math.acos(c)
        v = np.zeros(3)
        if alpha > 1e-9:
            t = target - c * n
            v = min(g.v_max, g.k_att * alpha) * t / math.sqrt(float(t @ t))
        cos_all = self.singular @ n
        closest = math.acos(max(-1.0, min(1.0, float(cos_all.max()))))
        speed = math.sqrt(float(v @ v))
        cap = g.k_near * closest
        if speed > cap:
            v = v * (cap / speed)
        for j in np.flatnonzero(cos_all > math.cos(g.influence)):
            s = self.singular[j]
            cs = min(1.0, float(cos_all[j]))
            delta = math.acos(cs)
            d = s - cs * n
            norm = math.sqrt(float(d @ d))
            if norm < 1e-12:
                continue
            d /= norm
            w = min(1.0, (g.influence - delta) / (g.influence - g.clearance))
            approach = float(v @ d)
            if approach > 0.0:
                v = v - w * approach * d
                # a target beyond the obstacle is reached round its side, not never
                target_delta = math.acos(max(-1.0, min(1.0, float(target @ s))))
                if target_delta > g.clearance:
                    side = _cross(n, d)
                    sign = 1.0 if float(v @ side) >= 0.0 else -1.0
                    v = v + w * approach * sign * side
            if delta < g.clearance:
                v = v - g.push * (g.clearance - delta) * d
        return v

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
        c = max(-1.0, min(1.0, float(self.n @ n_t)))
        keep = 1.0 if self.rho >= 0.0 else -1.0          # the sign that keeps rho's sign
        alpha_keep = math.acos(keep * c)
        alpha_flip = math.pi - alpha_keep
        slow = abs(self.rho) < g.flip_speed
        flip = alpha_flip < alpha_keep - g.flip_margin and (slow or alpha_flip < g.flip_reach)
        sign = -keep if flip else keep
        return sign * rho_t, sign * n_t

    # ------------------------------------------------------------------- step
    def step(self, target, measured: WheelState | None = None) -> WheelCommand:
        """Plan one segment towards target (rho, phi, theta) and return its start."""
        if self.aligning:
            return self._align_step()
        rho_t, phi_t, theta_t = self.limited_target(target)
        key = (rho_t, phi_t, theta_t)
        if key != self._choice_key:          # decide once per target: no chattering
            ct = math.cos(theta_t)
            n_t = np.array([ct * math.cos(phi_t), ct * math.sin(phi_t), math.sin(theta_t)])
            self._choice_key = key
            self._choice = self._choose_target(rho_t, n_t)
        return self._track_step(*self._choice)

    def _track_step(self, rho_t, n_t) -> WheelCommand:
        """One cycle of normal tracking.

        The segment's end is planned as a displacement of the ICM from where its present
        velocity leads.  Each wheel's end rate is half what carries it onto the new ICM's
        steering angle on a segment of constant acceleration and half the rate of the
        ICM's motion there (:data:`LANDING_BLEND`); its end angle is where that segment
        takes it, so the next segment starts exactly where this one ends, in angle and in
        rate, and a plant that follows segments never sees a jump.
        """
        dt = self.dt
        # predicted with the present velocity (a predictor extrapolating the last change
        # would leave the field's attraction an undamped mode at k_att dt = 0.5)
        n_pred = _exp(self.n, self.n_dot, dt)
        plan = self._plan(n_pred, self.n_dot, rho_t, n_t)
        n_true = _exp(self.n, 0.5 * (self.n_dot + plan[1]), dt)
        if float(n_true @ n_pred) < math.cos(2e-3):
            # the field was asked at the wrong place: ask it where the ICM will be
            plan = self._plan(n_true, plan[1], rho_t, n_t)
        return self._emit(*plan)

    def _geometry(self, n):
        """Return (qb, basis, psi, g, gb) of the ICM n.

        ``qb`` (N, 2) steering rates per ICM velocity in the tangent ``basis`` (3, 2),
        ``psi`` the steering angles nearest the plan's, ``g`` the drive rates per unit rho,
        ``gb`` (N, 2) their change per unit rho and ICM velocity.
        """
        model = self.model
        basis = _basis(n)
        ux, uy, q, w = self._wheel_terms(n)
        qb = q @ basis                                    # steer rates per tangent coords
        psi, sign = self._steer_angles(ux, uy)
        g = (sign * np.hypot(ux, uy) - model.d_w * n[2] / model.d_max) / model.r
        # drive-rate change per unit rho and ICM velocity
        gb = ((sign[:, None] * w) @ basis - model.d_w / model.d_max * basis[2]) / model.r
        return qb, basis, psi, g, gb

    def _trapezoid_rates(self, psi_new):
        """Return the end rates of constant-acceleration segments from psi to psi_new."""
        return 2.0 * (psi_new - self.psi) / self.dt - self.w_s

    def _plan(self, n_pred, y_pred, rho_t, n_t):
        """Choose the next ICM and rho within every wheel limit.

        The unknown is the ICM's displacement ``z`` (tangent coordinates at ``n_pred``);
        the steering rates it needs are, to first order, ``w_0 + (2 / dt) Q z`` and the
        ICM's velocity at the end ``y_pred + (2 / dt) z``.  The largest step from "keep the
        wheels' rates" towards "what the field asks" within the linearised limits is
        taken, then checked exactly at the new ICM and shortened if the linearisation
        was optimistic.
        """
        dt = self.dt
        model = self.model
        qb, basis, psi_pred, g, gb = self._geometry(n_pred)
        turn = self.gains.turn_share * self.d_acc
        v_field = self._field(n_pred, n_t)
        y_d = basis.T @ v_field
        if self.rho * rho_t < 0.0:
            # a drive reversal: rho passes through zero first and the ICM waits, so that
            # the wheels do not steer while the base barely moves (where a few mm/s of slip
            # would swing the measured direction of motion about)
            y_d = np.zeros(2)
        # slow down to turn: the rho at which the field's ICM speed fits the drives
        need = float(np.max(np.abs(gb @ y_d)))
        if need * abs(rho_t) > turn:
            rho_t = math.copysign(turn / need, rho_t)
        k = 2.0 / dt
        a = k * qb                                         # steer rates per displacement
        yb_pred = basis.T @ y_pred
        c = LANDING_BLEND
        w_0 = (1.0 - c) * self._trapezoid_rates(psi_pred) + c * (qb @ yb_pred)
        z_0 = _least_squares(a, self.w_s - w_0)           # keep the wheels' rates
        z_d = 0.5 * dt * (y_d - yb_pred)                  # the field's velocity at the end
        s_lo = np.maximum(-self.s_max, self.w_s - self.s_acc * dt)
        s_hi = np.minimum(self.s_max, self.w_s + self.s_acc * dt)
        d_lo = np.maximum(-self.d_max_rate, self.w_d - self.d_acc * dt)
        d_hi = np.minimum(self.d_max_rate, self.w_d + self.d_acc * dt)
        rho = self.rho
        # 1. the ICM displacement, rho held
        base_s, step_s = w_0 + a @ z_0, a @ (z_d - z_0)
        base_t = rho * (gb @ (yb_pred + k * z_0))
        step_t = rho * (gb @ (k * (z_d - z_0)))
        lo = np.concatenate([s_lo, d_lo, np.full(model.n, -turn)])
        hi = np.concatenate([s_hi, d_hi, np.full(model.n, turn)])
        lam, ok = _largest_step(lo, hi,
                                np.concatenate([base_s, rho * g + self.h * base_s, base_t]),
                                np.concatenate([step_s, self.h * step_s, step_t]))
        if not ok:
            self.infeasible_cycles += 1
        # exactly at the new ICM: shorten the step until the true rates fit
        exact_lo = np.concatenate([s_lo, d_lo]) - 1e-12
        exact_hi = np.concatenate([s_hi, d_hi]) + 1e-12
        for _ in range(8):
            z = z_0 + lam * (z_d - z_0)
            n_next = _exp(n_pred, basis @ z, 1.0)
            qb_n, basis_n, psi_geo, g_n, _ = self._geometry(n_next)
            n_dot_new = basis @ (yb_pred + k * z)
            n_dot_new -= float(n_dot_new @ n_next) * n_next     # tangent at n_next
            w_s_new = ((1.0 - c) * self._trapezoid_rates(psi_geo)
                       + c * (qb_n @ (basis_n.T @ n_dot_new)))
            rates = np.concatenate([w_s_new, rho * g_n + self.h * w_s_new])
            if np.all(rates >= exact_lo) and np.all(rates <= exact_hi):
                break
            lam *= 0.5
        psi_new = self.psi + 0.5 * (self.w_s + w_s_new) * dt
        # 2. rho towards its target with the steering fixed, leaving the drives headroom
        #    for the next cycle's steering
        # (blended by how fast the field asks the ICM to move, so that it does not toggle)
        turning = min(1.0, math.sqrt(float(y_d @ y_d)) / 0.5)
        room = self.d_max_rate * (1.0 - (1.0 - self.gains.headroom) * turning)
        base_d = rho * g_n + self.h * w_s_new
        lam, ok = _largest_step(np.maximum(d_lo, -room), np.minimum(d_hi, room), base_d,
                                (rho_t - rho) * g_n)
        if ok:
            rho_new = rho + lam * (rho_t - rho)
        else:
            # rho must give way to stay within the drives: towards zero, as little as
            # leaves the room, or if that is more than one cycle can do, as far as the
            # drive accelerations allow
            lam, ok = _largest_step(np.maximum(d_lo, -room), np.minimum(d_hi, room), base_d,
                                    -rho * g_n, smallest=True)
            if not ok:
                lam, _ = _largest_step(d_lo, d_hi, base_d, -rho * g_n)
            rho_new = rho - lam * rho
        w_d_new = rho_new * g_n + self.h * w_s_new
        return n_next, n_dot_new, rho_new, psi_new, w_s_new, w_d_new

    def _emit(self, n_next, n_dot_new, rho_new, psi_new, w_s_new, w_d_new) -> WheelCommand:
        """Command the segment from the plan's current wheel state to the new one."""
        dt = self.dt
        # limits hold for every command, whatever the planning achieved
        w_s_clipped, w_d_new, clipped = self._clip(w_s_new, w_d_new)
        if clipped:
            self.clipped_cycles += 1
            if np.any(w_s_clipped != w_s_new):
                # the segment must still end where the next begins
                w_s_new = w_s_clipped
                psi_new = self.psi + 0.5 * (self.w_s + w_s_new) * dt
        cmd = WheelCommand(self.psi.copy(), self.w_s.copy(), (w_s_new - self.w_s) / dt,
                           self.drive_angle.copy(), self.w_d.copy(), (w_d_new - self.w_d) / dt)
        self.drive_angle = self.drive_angle + 0.5 * (self.w_d + w_d_new) * dt
        self.psi, self.w_s, self.w_d = psi_new, w_s_new, w_d_new
        self.n, self.n_dot, self.rho = n_next, n_dot_new, float(rho_new)
        self.rho_control.rho = abs(self.rho)
        self._update_angles()
        self.debug = {'error': np.zeros(2), 'force': np.zeros(2),
                      'velocity': np.array([float(np.linalg.norm(n_dot_new)), 0.0])}
        self.last = cmd
        return cmd

    def _clip(self, w_s_new, w_d_new):
        """Clip new rates to the rate limits and to one step of acceleration."""
        c = self.model.config
        dt = self.dt
        s = np.clip(w_s_new, self.w_s - c.max_steer_accel * dt, self.w_s + c.max_steer_accel * dt)
        s = np.clip(s, -c.max_steer_rate, c.max_steer_rate)
        d = np.clip(w_d_new, self.w_d - c.max_drive_accel * dt, self.w_d + c.max_drive_accel * dt)
        d = np.clip(d, -c.max_drive_rate, c.max_drive_rate)
        clipped = bool(np.any(np.abs(s - w_s_new) > 1e-9) or np.any(np.abs(d - w_d_new) > 1e-9))
        return s, d, clipped

    # -------------------------------------------------------------- alignment
    def _align_step(self) -> WheelCommand:
        """Bring inconsistent measured wheels to the fitted configuration, base at rest."""
        ux, uy, _, _ = self._wheel_terms(self.n)
        goal, _ = self._steer_angles(ux, uy)
        psi_next, w_s_new, w_d_new, done = align_step(
            self.model, self.dt, self.psi, self.w_s, self.w_d, goal, self.gains.margin)
        if done:
            # the last segment lands on the goal exactly (the next begins there): its end
            # rates are what that takes, small, and tracking starts from them
            dt = self.dt
            w_end = self._trapezoid_rates(goal)
            w_s_new = np.clip(w_end, self.w_s - self.s_acc * dt, self.w_s + self.s_acc * dt)
            w_d_new = np.clip(self.h * w_s_new, self.w_d - self.d_acc * dt,
                              self.w_d + self.d_acc * dt)
            done = bool(np.all(w_s_new == w_end) and np.all(w_d_new == self.h * w_s_new))
            psi_next = goal if done else self.psi + 0.5 * (self.w_s + w_s_new) * dt
        if done:
            self.aligning = False
        return self._emit(self.n, np.zeros(3), 0.0, psi_next, w_s_new, w_d_new)


__all__ = ['SphereController', 'SphereGains']
