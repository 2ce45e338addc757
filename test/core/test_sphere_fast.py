"""The sphere controller's float fast path gives numpy's numbers.

``SphereController._plan`` runs on Python floats.  Here
the same plan is composed of numpy operations (``_Reference``), and both must agree on
states met in closed loop and on random ones, on three layouts, within rounding (1e-9
relative: the two sum in different orders; a wrong formula is off by far more).
"""

import dataclasses
import math

import numpy as np
import pytest

from cob_icm_controller.core.base import BaseModel
from cob_icm_controller.core.config import load_all
from cob_icm_controller.core.controllers import make_controller
from cob_icm_controller.core.controllers.sphere import _exp, _least_violation
from cob_icm_controller.core.plant import WheelModulePlant
from cob_icm_controller.core.scenarios import make_scenario
import numpy_oracles as oracle


# ------------------------------------------------------------ numpy reference
def _ref_unit(v):
    return v / math.sqrt(float(v @ v))


def _ref_exp(n, v, dt):
    speed = math.sqrt(float(v @ v))
    angle = speed * dt
    if angle < 1e-12:
        return n
    out = math.cos(angle) * n + math.sin(angle) * (v / speed)
    return out / math.sqrt(float(out @ out))


def _ref_cross(a, b):
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


def _ref_basis(n):
    a = np.array([0.0, 0.0, 1.0]) if abs(n[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    e1 = _ref_unit(a - (a @ n) * n)
    out = np.empty((3, 2))
    out[:, 0] = e1
    out[:, 1] = _ref_cross(n, e1)
    return out


def _ref_largest_step(lo, hi, base, step, smallest=False):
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


def _ref_least_squares(a, b):
    m00, m01, m11 = float(a[:, 0] @ a[:, 0]), float(a[:, 0] @ a[:, 1]), float(a[:, 1] @ a[:, 1])
    r0, r1 = float(a[:, 0] @ b), float(a[:, 1] @ b)
    det = m00 * m11 - m01 * m01
    if abs(det) <= 1e-12 * max(1.0, m00 * m11):
        return np.zeros(2)
    return np.array([m11 * r0 - m01 * r1, m00 * r1 - m01 * r0]) / det


class _Reference:
    """The plan of a SphereController ``ctrl`` in numpy, from the controller's state."""

    def __init__(self, ctrl):
        self.ctrl = ctrl
        self.model = ctrl.model
        self.psi, self.w_s, self.w_d = ctrl.psi, ctrl.w_s, ctrl.w_d
        self.infeasible = 0

    def wheel_terms(self, n):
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

    def geometry(self, n):
        model = self.model
        basis = _ref_basis(n)
        ux, uy, q, w = self.wheel_terms(n)
        qb = q @ basis
        psi, sign = oracle.steer_angles(model, np.stack([ux, uy], -1), self.psi)
        g = (sign * np.hypot(ux, uy) - model.d_w * n[2] / model.d_max) / model.r
        gb = ((sign[:, None] * w) @ basis - model.d_w / model.d_max * basis[2]) / model.r
        return qb, basis, psi, g, gb

    def field(self, n, target):
        g = self.ctrl.gains
        singular = self.ctrl.singular
        c = max(-1.0, min(1.0, float(n @ target)))
        alpha = math.acos(c)
        v = np.zeros(3)
        if alpha > 1e-9:
            t = target - c * n
            v = min(g.v_max, g.k_att * alpha) * t / math.sqrt(float(t @ t))
        cos_all = singular @ n
        closest = math.acos(max(-1.0, min(1.0, float(cos_all.max()))))
        speed = math.sqrt(float(v @ v))
        cap = g.k_near * closest
        if speed > cap:
            v = v * (cap / speed)
        for j in np.flatnonzero(cos_all > math.cos(g.influence)):
            s = singular[j]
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
                target_delta = math.acos(max(-1.0, min(1.0, float(target @ s))))
                if target_delta > g.clearance:
                    side = _ref_cross(n, d)
                    sign = 1.0 if float(v @ side) >= 0.0 else -1.0
                    v = v + w * approach * sign * side
            if delta < g.clearance:
                v = v - g.push * (g.clearance - delta) * d
        return v

    def trapezoid_rates(self, psi_new):
        return 2.0 * (psi_new - self.psi) / self.ctrl.dt - self.w_s

    def plan(self, n_pred, y_pred, rho_t, n_t):
        ctrl = self.ctrl
        dt = ctrl.dt
        model = self.model
        h = ctrl.h
        qb, basis, psi_pred, g, gb = self.geometry(n_pred)
        turn = ctrl.gains.turn_share * ctrl.d_acc
        v_field = self.field(n_pred, n_t)
        y_d = basis.T @ v_field
        if ctrl.rho * rho_t < 0.0:
            y_d = np.zeros(2)
        need = float(np.max(np.abs(gb @ y_d)))
        if need * abs(rho_t) > turn:
            rho_t = math.copysign(turn / need, rho_t)
        k = 2.0 / dt
        a = k * qb
        yb_pred = basis.T @ y_pred
        c = ctrl._blend
        w_0 = (1.0 - c) * self.trapezoid_rates(psi_pred) + c * (qb @ yb_pred)
        z_0 = _ref_least_squares(a, self.w_s - w_0)
        z_d = 0.5 * dt * (y_d - yb_pred)
        s_lo = np.maximum(-ctrl.s_max, self.w_s - ctrl.s_acc * dt)
        s_hi = np.minimum(ctrl.s_max, self.w_s + ctrl.s_acc * dt)
        d_lo = np.maximum(-ctrl.d_max_rate, self.w_d - ctrl.d_acc * dt)
        d_hi = np.minimum(ctrl.d_max_rate, self.w_d + ctrl.d_acc * dt)
        rho = ctrl.rho
        base_s, step_s = w_0 + a @ z_0, a @ (z_d - z_0)
        base_t = rho * (gb @ (yb_pred + k * z_0))
        step_t = rho * (gb @ (k * (z_d - z_0)))
        lo = np.concatenate([s_lo, d_lo, np.full(model.n, -turn)])
        hi = np.concatenate([s_hi, d_hi, np.full(model.n, turn)])
        lam, ok = _ref_largest_step(lo, hi,
                                    np.concatenate([base_s, rho * g + h * base_s, base_t]),
                                    np.concatenate([step_s, h * step_s, step_t]))
        self.infeasible += not ok
        exact_lo = np.concatenate([s_lo, d_lo]) - 1e-12
        exact_hi = np.concatenate([s_hi, d_hi]) + 1e-12
        for _ in range(8):
            z = z_0 + lam * (z_d - z_0)
            n_next = _ref_exp(n_pred, basis @ z, 1.0)
            qb_n, basis_n, psi_geo, g_n, _ = self.geometry(n_next)
            n_dot_new = basis @ (yb_pred + k * z)
            n_dot_new -= float(n_dot_new @ n_next) * n_next
            w_s_new = ((1.0 - c) * self.trapezoid_rates(psi_geo)
                       + c * (qb_n @ (basis_n.T @ n_dot_new)))
            rates = np.concatenate([w_s_new, rho * g_n + h * w_s_new])
            if np.all(rates >= exact_lo) and np.all(rates <= exact_hi):
                break
            lam *= 0.5
        psi_new = self.psi + 0.5 * (self.w_s + w_s_new) * dt
        turning = min(1.0, math.sqrt(float(y_d @ y_d)) / 0.5)
        room = ctrl.d_max_rate * (1.0 - (1.0 - ctrl.gains.headroom) * turning)
        base_d = rho * g_n + h * w_s_new
        room_lo = np.maximum(d_lo, np.minimum(-room, d_hi))
        room_hi = np.minimum(d_hi, np.maximum(room, d_lo))
        lam, ok = _ref_largest_step(room_lo, room_hi, base_d, (rho_t - rho) * g_n)
        if ok:
            rho_new = rho + lam * (rho_t - rho)
        else:
            lam, ok = _ref_largest_step(room_lo, room_hi, base_d, -rho * g_n, smallest=True)
            if not ok:
                lam, ok = _ref_largest_step(d_lo, d_hi, base_d, -rho * g_n)
            rho_new = rho - lam * rho
            if not ok:
                moving = np.abs(g_n) > 1e-12
                with np.errstate(divide='ignore', invalid='ignore'):
                    bounds = np.sort(np.stack([(d_lo - h * w_s_new) / g_n,
                                               (d_hi - h * w_s_new) / g_n])[:, moving], axis=0)
                x_lo, x_hi = bounds[0].max(initial=-np.inf), bounds[1].min(initial=np.inf)
                fixed_ok = np.all((d_lo <= h * w_s_new) & (h * w_s_new <= d_hi) | moving)
                if fixed_ok and x_lo <= x_hi:
                    rho_new = min(max(rho_new, x_lo), x_hi)
        w_d_new = rho_new * g_n + h * w_s_new
        return n_next, n_dot_new, rho_new, psi_new, w_s_new, w_d_new


# ---------------------------------------------------------------------- tests
def _one_point(config):
    """Return ``config`` with one point per command: the plan the reference computes.

    (With several points the plan also shortens the ICM's step until the steering
    accelerations along the path fit, which the reference leaves out.)
    """
    return dataclasses.replace(config, sphere=dataclasses.replace(config.sphere, points=1))


def _assert_same_plan(ctrl, n_pred, y_pred, rho_t, n_t):
    ref = _Reference(ctrl)
    expected = ref.plan(np.array(n_pred), np.array(y_pred), rho_t, np.array(n_t))
    infeasible = ctrl.infeasible_cycles
    got = ctrl._plan(list(n_pred), list(y_pred), rho_t, list(n_t))
    for e, g in zip(expected, got):
        np.testing.assert_allclose(np.asarray(g, dtype=float), np.asarray(e, dtype=float),
                                   rtol=1e-9, atol=1e-12)
    assert ctrl.infeasible_cycles - infeasible == ref.infeasible
    return ref.infeasible


@pytest.mark.parametrize('layout', ['cob3', 'tri3', 'hex6'])
def test_plan_equals_numpy_in_closed_loop(layout):
    base, ctrl_cfg, plant_cfg, _ = load_all(layout)
    model = BaseModel(base)
    ctrl = make_controller('sphere', model, _one_point(ctrl_cfg), 0.05)
    plant = WheelModulePlant(base, plant_cfg)
    ctrl.reset(plant.state)
    scenario = make_scenario('random', 30.0, seed=3)
    targets = scenario.targets[scenario.index(np.arange(600) * 0.05)]
    for k, target in enumerate(targets):
        if k % 3 == 0 and not ctrl.aligning:
            # the plan this cycle would make, from the controller's present state
            rho_t, phi_t, theta_t = (float(x) for x in ctrl.limited_target(target))
            ct = math.cos(theta_t)
            rho_s, n_t = ctrl._choose_target(
                rho_t, [ct * math.cos(phi_t), ct * math.sin(phi_t), math.sin(theta_t)])
            n_pred = _exp(ctrl._n, ctrl._n_dot, ctrl.dt)
            _assert_same_plan(ctrl, n_pred, ctrl._n_dot, rho_s, n_t)
        plant.command(ctrl.step(target))
        plant.advance(0.05)


@pytest.mark.parametrize('layout', ['cob3', 'tri3', 'hex6'])
def test_plan_equals_numpy_on_random_states(layout):
    base, ctrl_cfg, _, _ = load_all(layout)
    model = BaseModel(base)
    ctrl = make_controller('sphere', model, _one_point(ctrl_cfg), 0.05)
    rng = np.random.default_rng(11)
    infeasible = 0
    for _ in range(300):
        n_pred = rng.standard_normal(3)
        n_pred /= np.linalg.norm(n_pred)
        y_pred = rng.standard_normal(3) * rng.uniform(0.0, 3.0)
        y_pred -= (y_pred @ n_pred) * n_pred
        n_t = rng.standard_normal(3)
        n_t /= np.linalg.norm(n_t)
        # a wheel state of any rates within the limits, and any rho
        ctrl._psi = rng.uniform(-4.0, 4.0, model.n).tolist()
        ctrl._w_s = rng.uniform(-ctrl.s_max, ctrl.s_max, model.n).tolist()
        ctrl._w_d = rng.uniform(-ctrl.d_max_rate, ctrl.d_max_rate, model.n).tolist()
        ctrl.rho = float(rng.uniform(-1.5, 1.5))
        infeasible += _assert_same_plan(ctrl, n_pred.tolist(), y_pred.tolist(),
                                        float(rng.uniform(-1.5, 1.5)), n_t.tolist())
    assert infeasible > 0          # the rare branches were met too


def _ref_least_violation(lo, hi, base, step):
    """The least-violation search as a plain loop: every candidate, every row, in order."""
    lower, upper = [], []
    for l_i, h_i, b_i, s_i in zip(lo, hi, base, step):
        if abs(s_i) > 1e-15:
            a1, a2 = (l_i - b_i) / s_i, (h_i - b_i) / s_i
            lower.append(min(max(min(a1, a2), 0.0), 1.0))
            upper.append(min(max(max(a1, a2), 0.0), 1.0))
    best, best_violation = 0.0, math.inf
    for cand in [0.0, 1.0] + lower + upper:
        violation = -math.inf
        for l_i, h_i, b_i, s_i in zip(lo, hi, base, step):
            value = b_i + cand * s_i
            violation = max(violation, l_i - value, value - h_i)
        if violation < best_violation:
            best, best_violation = cand, violation
    return best


def test_least_violation_is_the_plain_search_to_the_bit():
    # the search gives candidates up early and tries rows out of order: the same pick as
    # trying everything, also where candidates tie (values on a coarse grid) and rows do
    # not move (zero steps)
    rng = np.random.default_rng(5)
    for k in range(3000):
        rows = int(rng.integers(1, 16))
        lo = rng.uniform(-2.0, 0.0, rows)
        hi = lo + rng.uniform(-0.5, 1.0, rows)
        base, step = rng.uniform(-3.0, 3.0, rows), rng.uniform(-3.0, 3.0, rows)
        step[rng.uniform(size=rows) < 0.2] = 0.0
        if k % 2:
            lo, hi, base, step = (np.round(x * 4.0) / 4.0 for x in (lo, hi, base, step))
        args = [x.tolist() for x in (lo, hi, base, step)]
        got, expected = _least_violation(*args), _ref_least_violation(*args)
        assert (got, math.copysign(1.0, got)) == (expected, math.copysign(1.0, expected))


@pytest.mark.parametrize('layout', ['cob3', 'tri3', 'hex6'])
def test_geometry_on_a_steering_axis_is_numpy_s(layout):
    # an ICM exactly on a wheel's steering axis: that wheel's terms divide by zero, and
    # the geometry carries numpy's inf/nan there, the other wheels' terms unchanged
    base, ctrl_cfg, _, _ = load_all(layout)
    model = BaseModel(base)
    ctrl = make_controller('sphere', model, _one_point(ctrl_cfg), 0.05)
    ref = _Reference(ctrl)
    for x, y in zip(model.x.tolist(), model.y.tolist()):
        n = [0.6 * y / model.d_max, -(0.6 * x / model.d_max), 0.6]   # u = v = 0 exactly
        with np.errstate(divide='ignore', invalid='ignore'):
            qb_r, basis_r, psi_r, g_r, gb_r = ref.geometry(np.array(n))
            qb, (e1, e2), _, psi, g, gb = ctrl._geometry(n)
        assert not np.isfinite(np.asarray(qb, dtype=float)).all()
        for got, expected in ((qb, qb_r), (np.array([e1, e2]).T, basis_r), (psi, psi_r),
                              (g, g_r), (gb, gb_r)):
            np.testing.assert_allclose(np.asarray(got, dtype=float), expected,
                                       rtol=1e-9, atol=1e-12)
