"""The best coordinated motion: minimum-time slip-free twist trajectories, found offline.

Run: ./run python benchmarks/coordinated_limit.py [--targets K] [--jobs J] [--steps S]
     [--figure PNG]
(needs casadi: ./run python -m pip install casadi)

For the same target pairs as benchmarks/tempo_limits.py (the ``random`` scenario's, rho = 1
limited, each from the steady motion at the previous target) the least time over all base
twist trajectories with every wheel rolling without slip and every motor within its rate
and acceleration limits is sought by a direct transcription solved with IPOPT:

* per knot the twist (v_x, v_y, omega), each steering angle and steering rate; the steering
  acceleration is constant between knots (the angle follows exactly), the drive rate is the
  core's no-slip rate at the knot (rolling speed, wheel offset, steer/drive coupling) and
  linear between knots; at every knot each wheel points along its steering axis's velocity
  (zero lateral velocity, an equality), the signed rolling speed letting a wheel roll
  backwards instead of turning by pi;
* the final time T is free, in ``--steps`` (50) steps of T / 50 (10 ms at T = 0.5 s);
* to the target exactly (its twist, every steering rate zero) and, separately, into the
  settle tolerance (5 % of rho, 99 % of it at the knots) from which the twist never leaves
  again (a 0.25 s hold that ends with every steering at rest);
* the exact variant from four initial guesses (the tempo plan, the straight line in twist
  space, the path through the zero twist, each motor alone as the reference moves it), the
  tolerance variant from the exact variant's best and the first two; the fastest solution
  that passes an independent check is kept, and where none does tempo's plan (for the
  tolerance the exact row's time) stands in, counted as a failure.

The check recomputes, in plain numpy, every limit from the solution and the slip with the
core's forward model (the least-squares twist of the wheel states and what is left over)
at the knots and at 20 points inside every step.  The times get the 10 ms command delay and
are rounded up to the 50 ms sample, as the reference and tempo_limits.py's table.

A local solver gives an achievable time (an upper bound on the optimum), not a proof of the
optimum.  Two rigorous lower bounds come from relaxations: the reference itself for the
exact target (every motor has at least its own move to make), and for the tolerance each
motor's least time into the set of states some twist within the tolerance allows.
"""

from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np
from tempo_limits import steady_pairs

from cob_icm_controller.core.angles import TWO_PI
from cob_icm_controller.core.base import BaseConfig, BaseModel
from cob_icm_controller.core.icm import icm_to_twist, twist_norm
from cob_icm_controller.core.metrics import reference_times

DT, DELAY, DWELL = 0.05, 0.01, 0.5
STEPS = 50                      # default steps to the settle instant (10 ms at 0.5 s)
T_MAX = 3.0                     # s, the longest motion sought
MARGIN_TOL = 0.99               # of the tolerance, at the knots (the check looks between)
TAIL, TAIL_STEP = 25, 0.01      # the tolerance variant's hold: 25 steps of 10 ms
SETTLE_TOL = 0.05               # of rho, as the settle metric
MAX_ITER = 150                  # IPOPT iterations per solve (a converged one takes 25-100)
FEAS = 1e-6                     # relative excess over a limit the check accepts
INSIDE = 20                     # check points inside every step


# ---------------------------------------------------------------------------- the pairs
def make_pairs(model, n_targets):
    """Return the target pairs of tempo_limits.py with tempo's plan and the reference.

    Each pair: start twist, start angles, start drive rates, target twist, tempo's plan time
    (s, without delay), the reference time (s, with delay and rounding) and tempo's plan
    sampled as a function of time (for an initial guess).
    """
    d = model.d_max
    pairs = []
    for ctrl, tgt, x, angle, rate, drive, duration in steady_pairs(model, n_targets):
        ref = float(reference_times(
            model, tgt[None, :], np.array([angle]), np.array([rate]), np.array([drive]),
            delay=DELAY, sample_period=DT)[0])
        raw = float(reference_times(
            model, tgt[None, :], np.array([angle]), np.array([rate]), np.array([drive]),
            delay=0.0, sample_period=1e-6)[0])
        grid = np.linspace(0.0, duration, 401)
        plan = [ctrl._sample(t) for t in grid]
        tempo = (grid, np.array([[p[0][0], p[0][1], p[0][2] / d] for p in plan]),
                 np.array([p[2] for p in plan]), np.array([p[3] for p in plan]))
        pairs.append(dict(
            x0=np.array([x[0], x[1], x[2] / d]), angle0=np.array(angle),
            rate0=np.array(rate), drive0=np.array(drive),
            target=tgt.copy(), xt=icm_to_twist(tgt[0], tgt[1], tgt[2], d),
            tempo_time=duration, reference=ref, reference_raw=raw, tempo=tempo))
    return pairs


def rounded(t):
    """Return a motion time (s) with the command delay, rounded up to the sample."""
    return math.ceil((t + DELAY) / DT - 1e-9) * DT


# ------------------------------------------------------------------ the lower bounds
def tolerance_bound(model, pair):
    """Return a rigorous lower bound (s, no delay) on reaching the settle tolerance.

    At the settle instant the twist lies within the tolerance ball and every wheel points
    along its axis velocity: each steering angle lies within asin(r_i / |v_i|) of the
    target direction (or of its reverse, the drive then reversed), r_i the largest change of
    the axis velocity over the ball, and each drive rate within the rates the rolling
    speeds, the turn rates and any steering rate within its limit give.  Each motor alone
    needs at least its time into that set (the steering from rest with a free final rate).
    """
    cfg = model.config
    xt = pair['xt']
    rho = float(twist_norm(xt, model.d_max))
    tol = max(SETTLE_TOL * rho, 1e-3)
    v = model.axis_velocity(xt)
    speed = np.hypot(v[:, 0], v[:, 1])
    beta = np.arctan2(v[:, 1], v[:, 0])
    reach = tol * np.sqrt(1.0 + (model.d_a / model.d_max) ** 2)
    w_lo, w_hi = xt[2] - tol / model.d_max, xt[2] + tol / model.d_max
    slack = abs(model.coupling - model.d_w / model.r) * cfg.max_steer_rate
    a_s, w_s = cfg.max_steer_accel, cfg.max_steer_rate

    def steer_time(dist):
        dist = max(dist, 0.0)
        if w_s * w_s / a_s >= 2.0 * dist:
            return math.sqrt(2.0 * dist / a_s)
        return w_s / a_s + (dist - w_s * w_s / (2.0 * a_s)) / w_s

    def drive_time(d0, lo, hi):
        return max(lo - d0, d0 - hi, 0.0) / cfg.max_drive_accel

    worst = 0.0
    for i in range(model.n):
        a0, d0 = pair['angle0'][i], pair['drive0'][i]
        if reach[i] >= speed[i]:                         # any direction within the ball
            s_lo, s_hi = -(speed[i] + reach[i]), speed[i] + reach[i]
            t = drive_time(d0, (s_lo - model.d_w * w_hi) / model.r - slack,
                           (s_hi - model.d_w * w_lo) / model.r + slack)
            worst = max(worst, t)
            continue
        half = math.asin(reach[i] / speed[i])
        best = math.inf
        for flip, sign in ((0.0, 1.0), (math.pi, -1.0)):
            goal = beta[i] + flip
            off = (goal - a0 + math.pi) % TWO_PI - math.pi      # nearest copy, signed
            t_s = steer_time(abs(off) - half)
            if sign > 0:
                s_lo, s_hi = speed[i] - reach[i], speed[i] + reach[i]
            else:
                s_lo, s_hi = -(speed[i] + reach[i]), -(speed[i] - reach[i])
            t_d = drive_time(d0, (s_lo - model.d_w * w_hi) / model.r - slack,
                             (s_hi - model.d_w * w_lo) / model.r + slack)
            best = min(best, max(t_s, t_d))
        worst = max(worst, best)
    return worst


# ------------------------------------------------------------------- the transcription
class Transcription:
    """The NLP for K free-length steps, exact target or tolerance with a tail (casadi)."""

    def __init__(self, model, k, tolerant):
        """Build the NLP and its IPOPT solver for ``k`` steps."""
        import casadi as ca
        cfg = model.config
        n = model.n
        self.k, self.n, self.tolerant = k, n, tolerant
        m = k + (TAIL if tolerant else 0)          # steps in all
        self.m = m
        t_end = ca.SX.sym('T')
        xs = ca.SX.sym('X', 3, m + 1)
        psi = ca.SX.sym('psi', n, m + 1)
        rate = ca.SX.sym('rate', n, m + 1)
        par = ca.SX.sym('p', 4)                    # target twist, tolerance
        h = [t_end / k] * k + [TAIL_STEP] * (m - k)
        r, dw, coupling = model.r, model.d_w, model.coupling
        hc = coupling - dw / r
        px, py = model.x, model.y

        def wheel(x, p, w_s, i):
            vx = x[0] - x[2] * py[i]
            vy = x[1] + x[2] * px[i]
            c, s = ca.cos(p), ca.sin(p)
            lateral = -s * vx + c * vy
            drive = (c * vx + s * vy - dw * x[2]) / r + hc * w_s
            return lateral, drive

        eq, ineq_lo, ineq_hi, ineq = [], [], [], []
        drives = [[None] * (m + 1) for _ in range(n)]
        for j in range(m + 1):
            for i in range(n):
                lat, drv = wheel(xs[:, j], psi[i, j], rate[i, j], i)
                eq.append(lat)
                drives[i][j] = drv
                ineq.append(drv)
                ineq_lo.append(-cfg.max_drive_rate)
                ineq_hi.append(cfg.max_drive_rate)
        for j in range(m):
            for i in range(n):
                r0, r1 = rate[i, j], rate[i, j + 1]
                eq.append(psi[i, j + 1] - psi[i, j] - h[j] * (r0 + r1) / 2.0)
                ineq += [r1 - r0 - cfg.max_steer_accel * h[j],
                         r1 - r0 + cfg.max_steer_accel * h[j],
                         drives[i][j + 1] - drives[i][j] - cfg.max_drive_accel * h[j],
                         drives[i][j + 1] - drives[i][j] + cfg.max_drive_accel * h[j]]
                ineq_lo += [-ca.inf, 0.0, -ca.inf, 0.0]
                ineq_hi += [0.0, ca.inf, 0.0, ca.inf]
        if tolerant:
            d = model.d_max
            for j in range(k, m + 1):
                e = xs[:, j] - par[0:3]
                ineq.append(e[0] ** 2 + e[1] ** 2 + (d * e[2]) ** 2
                            - (MARGIN_TOL * par[3]) ** 2)
                ineq_lo.append(-ca.inf)
                ineq_hi.append(0.0)
        g = ca.vertcat(*eq, *ineq)
        self.lbg = np.concatenate([np.zeros(len(eq)), ineq_lo])
        self.ubg = np.concatenate([np.zeros(len(eq)), ineq_hi])
        z = ca.vertcat(t_end, ca.vec(xs), ca.vec(psi), ca.vec(rate))
        # the time, and a whisper of the steering accelerations so the rest is not left
        # to drift where the time does not care (at most a few microseconds' worth)
        du = rate[:, 1:] - rate[:, :-1]
        f = t_end + 1e-6 * ca.sumsqr(du)
        opts = {'ipopt.print_level': 0, 'print_time': 0, 'ipopt.sb': 'yes',
                'ipopt.max_iter': MAX_ITER, 'ipopt.tol': 1e-8, 'ipopt.constr_viol_tol': 1e-9,
                'ipopt.acceptable_tol': 1e-6, 'ipopt.acceptable_constr_viol_tol': 1e-8}
        self.solver = ca.nlpsol('coord', 'ipopt', {'x': z, 'f': f, 'g': g, 'p': par}, opts)
        self.cfg = cfg

    @staticmethod
    def pack(t, xs, psi, rate):
        """Return the flat variable vector, knot by knot (arrays (m+1, 3), (m+1, n) x 2)."""
        return np.concatenate([[t], xs.reshape(-1), psi.reshape(-1), rate.reshape(-1)])

    def unpack(self, z):
        """Return (T, X, psi, rate) of a flat variable vector (knots only)."""
        z = np.asarray(z, dtype=float).ravel()
        m, n = self.m, self.n
        a = 1
        xs = z[a:a + 3 * (m + 1)].reshape(m + 1, 3)
        a += 3 * (m + 1)
        psi = z[a:a + n * (m + 1)].reshape(m + 1, n)
        a += n * (m + 1)
        rate = z[a:a + n * (m + 1)].reshape(m + 1, n)
        return float(z[0]), xs, psi, rate

    def solve(self, pair, guess, t_max):
        """Return (status, T, X, psi, rate) from an initial guess (T, X, psi, rate)."""
        m, n = self.m, self.n
        z0 = self.pack(*guess)
        inf = np.inf
        lbx = np.full(z0.shape, -inf)
        ubx = np.full(z0.shape, inf)
        w_s = self.cfg.max_steer_rate
        lbx[0], ubx[0] = 0.02, t_max
        a = 1
        ix = a + np.arange(3 * (m + 1)).reshape(m + 1, 3)
        a += 3 * (m + 1)
        ip = a + np.arange(n * (m + 1)).reshape(m + 1, n)
        a += n * (m + 1)
        ir = a + np.arange(n * (m + 1)).reshape(m + 1, n)
        lbx[ir], ubx[ir] = -w_s, w_s
        lbx[ix[0]] = ubx[ix[0]] = pair['x0']
        lbx[ip[0]] = ubx[ip[0]] = pair['angle0']
        lbx[ir[0]] = ubx[ir[0]] = pair['rate0']
        lbx[ir[m]] = ubx[ir[m]] = 0.0
        if not self.tolerant:
            lbx[ix[m]] = ubx[ix[m]] = pair['xt']
        rho = float(twist_norm(pair['xt'], 1.0))
        par = np.concatenate([pair['xt'], [max(SETTLE_TOL * rho, 1e-3)]])
        out = self.solver(x0=z0, lbx=lbx, ubx=ubx, lbg=self.lbg, ubg=self.ubg, p=par)
        status = self.solver.stats()['return_status']
        return (status,) + self.unpack(out['x'])


# ---------------------------------------------------------------------------- the check
def check(model, pair, sol, k, tolerant):
    """Return the largest violations of a solution, recomputed in numpy.

    A dict: ratios of the largest steering rate, steering acceleration, drive rate and
    drive acceleration to their limits; the knots' lateral residual (m/s); the forward
    model's slip (m/s) at the knots and its maximum inside the steps; the end error (the
    exact variant: twist error, m/s; the tolerance variant: the largest error over the hold
    over the tolerance); the start-state mismatch.
    """
    cfg = model.config
    t_end, xs, psi, rate = sol
    m = len(xs) - 1
    h = np.array([t_end / k] * k + [TAIL_STEP] * (m - k))
    v = model.axis_velocity(xs)                               # (m+1, n, 2)
    c, s = np.cos(psi), np.sin(psi)
    lateral = np.abs(-s * v[..., 0] + c * v[..., 1]).max()
    roll = c * v[..., 0] + s * v[..., 1]
    # the drive motor's rate from the wheel's: (rolling - offset (omega + steer rate)) / r,
    # plus the coupling's share of the steering (core/base.py's model)
    wheel = (roll - model.d_w * (xs[:, 2:3] + rate)) / model.r
    drive = wheel + model.coupling * rate
    accel = np.diff(rate, axis=0) / h[:, None]
    dacc = np.diff(drive, axis=0) / h[:, None]
    phase = np.abs(np.diff(psi, axis=0) - h[:, None] * (rate[1:] + rate[:-1]) / 2.0).max()
    _, slip_knots = model.forward(psi, rate, drive)
    # inside each step: the angle quadratic, the rates linear, as the motors move
    f = (np.arange(1, INSIDE + 1) / (INSIDE + 1))[None, :, None]
    tau = h[:, None, None] * f
    ang_in = psi[:-1, None] + rate[:-1, None] * tau + 0.5 * accel[:, None] * tau ** 2
    rate_in = rate[:-1, None] + accel[:, None] * tau
    drive_in = drive[:-1, None] + dacc[:, None] * tau
    twist_in, slip_in = model.forward(ang_in, rate_in, drive_in)
    out = dict(steer_rate=np.abs(rate).max() / cfg.max_steer_rate,
               steer_accel=np.abs(accel).max() / cfg.max_steer_accel,
               drive_rate=np.abs(drive).max() / cfg.max_drive_rate,
               drive_accel=np.abs(dacc).max() / cfg.max_drive_accel,
               lateral=float(lateral), phase=float(phase),
               slip_knots=float(slip_knots.max()), slip_inside=float(slip_in.max()),
               start=float(max(np.abs(psi[0] - pair['angle0']).max(),
                               np.abs(drive[0] - pair['drive0']).max() * model.r)))
    twist_end, _ = model.forward(psi[-1], rate[-1], drive[-1])
    rho = float(twist_norm(pair['xt'], model.d_max))
    if tolerant:
        tol = max(SETTLE_TOL * rho, 1e-3)
        held, _ = model.forward(psi[k:], rate[k:], drive[k:])
        err = max(twist_norm(held - pair['xt'], model.d_max).max(),
                  twist_norm(twist_in[k:] - pair['xt'], model.d_max).max())
        out['end'] = float(err / tol)
    else:
        out['end'] = float(twist_norm(twist_end - pair['xt'], model.d_max))
    out['end_rate'] = float(np.abs(rate[-1]).max())
    return out


def passes(v, tolerant):
    """Return whether a check's figures are within the limits and the no-slip condition."""
    limits = max(v['steer_rate'], v['steer_accel'], v['drive_rate'], v['drive_accel'])
    end_ok = v['end'] <= 1.0 + FEAS if tolerant else v['end'] <= 1e-6
    return (limits <= 1.0 + FEAS and v['lateral'] <= 1e-6 and v['phase'] <= 1e-8
            and v['slip_knots'] <= 1e-6 and v['start'] <= 1e-8 and end_ok
            and v['end_rate'] <= 1e-8)


# -------------------------------------------------------------------------- the guesses
def _unwrap_along(model, xs, angle0):
    """Return steering angles following the axis velocities of twists xs (nearest mod pi)."""
    v = model.axis_velocity(xs)
    out = np.empty((len(xs), model.n))
    cur = np.array(angle0, dtype=float)
    for j in range(len(xs)):
        speed = np.hypot(v[j, :, 0], v[j, :, 1])
        beta = np.arctan2(v[j, :, 1], v[j, :, 0])
        step = (beta - cur + np.pi / 2) % np.pi - np.pi / 2
        cur = np.where(speed > 1e-6, cur + step, cur)
        out[j] = cur
    return out


def _smooth(u):
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


def _goal(model, xt, angle0):
    """Return each wheel's nearest angle (mod pi) along the target's axis velocity."""
    v = model.axis_velocity(xt)
    beta = np.arctan2(v[:, 1], v[:, 0])
    speed = np.hypot(v[:, 0], v[:, 1])
    step = (beta - angle0 + np.pi / 2) % np.pi - np.pi / 2
    return np.where(speed > 1e-9, angle0 + step, angle0)


def _with_tail(guess, tail):
    t, xs, psi, rate = guess
    if not tail:
        return guess
    return (t, np.vstack([xs, np.repeat(xs[-1:], tail, 0)]),
            np.vstack([psi, np.repeat(psi[-1:], tail, 0)]),
            np.vstack([rate, np.zeros((tail, rate.shape[1]))]))


def guesses(model, pair, k, t_guess):
    """Yield (name, (T, X, psi, rate)) initial guesses on k steps."""
    tau = np.linspace(0.0, 1.0, k + 1)
    x0, xt = pair['x0'], pair['xt']
    # tempo's plan, resampled
    grid, tx, tp, tr = pair['tempo']
    if grid[-1] > 0.0:
        at = tau * grid[-1]
        xs = np.stack([np.interp(at, grid, tx[:, i]) for i in range(3)], axis=1)
        psi = np.stack([np.interp(at, grid, tp[:, i]) for i in range(model.n)], axis=1)
        rate = np.stack([np.interp(at, grid, tr[:, i]) for i in range(model.n)], axis=1)
        rate[-1] = 0.0
        yield 'tempo', (float(grid[-1]), xs, psi, rate)
    # the straight line in twist space
    sm = _smooth(tau)[:, None]
    xs = x0 + sm * (xt - x0)
    psi = _unwrap_along(model, xs, pair['angle0'])
    rate = np.gradient(psi, t_guess / k, axis=0)
    rate[0] = rate[-1] = 0.0
    yield 'line', (t_guess, xs, psi, rate)
    # through the zero twist, the wheels turning while the base stands
    goal = _goal(model, xt, pair['angle0'])
    a, b = 0.35, 0.65
    xs = np.where(tau[:, None] < a, x0 * (1.0 - _smooth(tau / a))[:, None],
                  xt * _smooth((tau - b) / (1.0 - b))[:, None])
    psi = pair['angle0'] + _smooth((tau - a) / (b - a))[:, None] * (goal - pair['angle0'])
    rate = np.gradient(psi, t_guess / k, axis=0)
    rate[0] = rate[-1] = 0.0
    yield 'zero', (t_guess, xs, psi, rate)
    # each motor alone, as the reference moves it; the twist the wheels fit best
    t_ref = max(pair['reference'] - DELAY, 0.1)
    d_goal = (np.einsum('ij,ij->i', model.axis_velocity(xt),
                        np.stack([np.cos(goal), np.sin(goal)], 1))
              - model.d_w * xt[2]) / model.r
    psi = pair['angle0'] + _smooth(tau)[:, None] * (goal - pair['angle0'])
    rate = np.gradient(psi, t_ref / k, axis=0)
    rate[0] = rate[-1] = 0.0
    drive = pair['drive0'] + tau[:, None] * (d_goal - pair['drive0'])
    xs, _ = model.forward(psi, rate, drive)
    xs[0], xs[-1] = x0, xt
    yield 'motors', (t_ref, xs, psi, rate)


def path_shape(pair, xs):
    """Return how far a motion's twists xs (K+1, 3) leave the straight line, how low they go.

    The largest distance from the line between the start and the target twist over its
    length, and the least rho over the target's (omega taken as a speed, d_max = 1 m).
    """
    x0, xt = pair['x0'], pair['xt']
    chord = xt - x0
    length2 = float(chord @ chord)
    if length2 <= 0.0:
        return 0.0, 1.0
    s = np.clip(((xs - x0) @ chord) / length2, 0.0, 1.0)
    off = np.linalg.norm(xs - (x0 + s[:, None] * chord), axis=1).max()
    return float(off / math.sqrt(length2)), float(
        np.linalg.norm(xs, axis=1).min() / np.linalg.norm(xt))


# ------------------------------------------------------------------------------ running
_CACHE = {}


def _transcription(model, k, tolerant):
    key = (k, tolerant)
    if key not in _CACHE:
        _CACHE[key] = Transcription(model, k, tolerant)
    return _CACHE[key]


def solve_pair(args):
    """Return the best verified exact and tolerance times of one pair, and the records."""
    index, pair = args
    model = BaseModel(BaseConfig())
    t_ub = min(max(pair['tempo_time'], 0.05), T_MAX)
    k, t_max = pair['steps'], T_MAX
    result = {'index': index}
    seeds = {}
    for tolerant in (False, True):
        nlp = _transcription(model, k, tolerant)
        best, records = None, []
        todo = list(guesses(model, pair, k, t_ub))
        if tolerant:
            # from the exact solution and the two guesses that win the exact variant
            todo = [g for g in todo if g[0] in ('tempo', 'line')]
            if 'exact' in seeds:
                todo.insert(0, ('exact', seeds['exact']))
        for name, guess in todo:
            guess = _with_tail(guess, TAIL if tolerant else 0)
            status, t, xs, psi, rate = nlp.solve(pair, guess, t_max)
            v = check(model, pair, (t, xs, psi, rate), k, tolerant)
            ok = passes(v, tolerant)
            records.append((name, status, t, ok, v))
            if ok and (best is None or t < best[0]):
                best = (t, name, v, (t, xs[:k + 1], psi[:k + 1], rate[:k + 1]))
        key = 'tol' if tolerant else 'exact'
        result[key] = best
        if best is not None and not tolerant:
            result['shape'] = path_shape(pair, best[3][1])
        result[key + '_records'] = records
        if best is not None and not tolerant:
            seeds['exact'] = best[3]
    return result


def summary(t):
    """Return (within the dwell, restricted mean, median) of times t (s; inf = none)."""
    t = np.asarray(t, dtype=float)
    return (float(np.mean(t <= DWELL + 1e-9)), float(np.minimum(t, DWELL).mean()),
            float(np.median(t)))


def figure(path, rows):
    """Write the histogram of the per-target times of the named rows."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(8, 4.2))
    edges = np.arange(0.0, 2.05, 0.05) + 0.025
    for (name, t), colour in zip(rows, ('0.55', 'tab:blue', 'tab:orange', 'tab:green')):
        t = np.minimum(np.asarray(t, dtype=float), 2.0 - 0.001)
        ax.hist(t, bins=edges, histtype='step', linewidth=1.8, label=name, color=colour)
    ax.axvline(DWELL + DT / 2, color='k', linestyle=':', linewidth=1.0)
    ax.text(DWELL + DT / 2 + 0.01, ax.get_ylim()[1] * 0.95,
            'left: settled before the next target (<= 0.5 s)', va='top', fontsize=8)
    ax.set_xlabel('settle time from the target\'s start (s, 10 ms delay, 50 ms samples; '
                  '>= 2 s in the last bin)')
    ax.set_ylabel('targets')
    ax.set_title(f'random targets, {len(rows[0][1])} pairs: each from the steady motion at '
                 'the previous one', fontsize=10)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    """Solve every pair, check the solutions and print the comparison."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--targets', type=int, default=200)
    parser.add_argument('--jobs', type=int, default=2, help='worker processes')
    parser.add_argument('--steps', type=int, default=STEPS,
                        help='transcription steps to the settle instant')
    parser.add_argument('--figure', default=None, help='write the histogram (PNG) here')
    args = parser.parse_args()
    try:
        import casadi  # noqa: F401
    except ImportError:
        print('coordinated_limit: needs casadi (with IPOPT); install it with '
              './run python -m pip install casadi', file=sys.stderr)
        sys.exit(2)
    if args.targets < 2 or args.steps < 5 or args.jobs < 1:
        print('coordinated_limit: --targets must be at least 2, --steps at least 5, '
              '--jobs at least 1', file=sys.stderr)
        sys.exit(2)
    start = time.monotonic()
    model = BaseModel(BaseConfig())
    pairs = make_pairs(model, args.targets)
    for p in pairs:
        p['steps'] = args.steps
    work = list(enumerate(pairs))
    if args.jobs > 1:
        import multiprocessing
        with multiprocessing.get_context('fork').Pool(args.jobs) as pool:
            results = pool.map(solve_pair, work, chunksize=1)
    else:
        results = [solve_pair(w) for w in work]
    n = len(pairs)
    reference = np.array([p['reference'] for p in pairs])
    tempo = np.array([rounded(p['tempo_time']) for p in pairs])
    lower_tol = np.array([rounded(tolerance_bound(model, p)) for p in pairs])
    exact = np.array([rounded(r['exact'][0]) if r['exact'] else np.inf for r in results])
    tol = np.array([rounded(r['tol'][0]) if r['tol'] else np.inf for r in results])
    best_exact = np.minimum(exact, tempo)         # tempo's plan is a coordinated motion too
    best_tol = np.minimum(np.minimum(tol, best_exact), tempo)
    rows = [('reference (each motor alone; a lower bound for the exact target)', reference),
            ('lower bound into the 5 % tolerance (each motor alone, relaxed)', lower_tol),
            ('tempo plan', tempo),
            ('coordinated, exact target (best found)', best_exact),
            ('coordinated, into the 5 % tolerance (best found)', best_tol)]
    print(f'{n} pairs, {time.monotonic() - start:.0f} s wall, {args.jobs} jobs')
    print(f'{"":>66} within {DWELL} s  restricted mean  median   / reference\'s '
          'restricted mean')
    ref_mean = summary(reference)[1]
    for name, t in rows:
        a, b, c = summary(t)
        print(f'{name:>66}  {a:10.3f}  {b:13.3f} s  {c:.3f} s  {b / ref_mean:.2f}')
    for key, label in (('exact', 'exact target'), ('tol', 'into the tolerance')):
        found = [r for r in results if r[key]]
        fails = n - len(found)
        recs = [rec for r in results for rec in r[key + '_records']]
        n_ok = sum(rec[3] for rec in recs)
        winners = {}
        for r in found:
            winners[r[key][1]] = winners.get(r[key][1], 0) + 1
        worst = {name: max(r[key][2][name] for r in found) for name in
                 ('steer_rate', 'steer_accel', 'drive_rate', 'drive_accel', 'lateral',
                  'slip_knots', 'slip_inside', 'end')} if found else {}
        fallback = 'tempo\'s plan' if key == 'exact' else 'the exact row\'s'
        print(f'{label}: no verified solution for {fails} of {n} pairs (their time above: '
              f'{fallback}); {n_ok} of {len(recs)} solves verified; best from '
              + ', '.join(f'{k}: {v}' for k, v in sorted(winners.items())))
        if worst:
            print('  largest over the kept solutions: limit ratios steer rate '
                  f'{worst["steer_rate"]:.6f}, steer accel {worst["steer_accel"]:.6f}, '
                  f'drive rate {worst["drive_rate"]:.6f}, drive accel '
                  f'{worst["drive_accel"]:.6f}; lateral {worst["lateral"]:.1e} m/s, slip at '
                  f'the knots {worst["slip_knots"]:.1e} m/s, inside the steps '
                  f'{worst["slip_inside"]:.1e} m/s; end '
                  f'{worst["end"]:.2e}' + (' of the tolerance' if key == 'tol' else ' m/s'))
            inside = np.array([r[key][2]['slip_inside'] for r in found])
            print('  slip inside the steps over the kept solutions: median '
                  f'{np.median(inside):.1e}, p90 {np.percentile(inside, 90):.1e} m/s')
        better = np.sum((exact if key == 'exact' else tol) < tempo - 1e-9)
        print(f'  faster than tempo\'s plan on {better} of {n} pairs')
    below = sum(r['exact'][0] < p['reference_raw'] - 1e-5 for r, p in zip(results, pairs)
                if r['exact'])
    below_tol = sum(r['tol'][0] < tolerance_bound(model, p) - 1e-5
                    for r, p in zip(results, pairs) if r['tol'])
    print(f'solutions faster than their lower bound (a bug if any): exact {below}, '
          f'tolerance {below_tol}')
    shapes = np.array([r['shape'] for r in results if 'shape' in r])
    if len(shapes):
        print('kept exact motions: off the straight twist line by median '
              f'{np.median(shapes[:, 0]):.2f} (p10 {np.percentile(shapes[:, 0], 10):.2f}, '
              f'p90 {np.percentile(shapes[:, 0], 90):.2f}) of its length; least rho over the '
              f'target\'s median {np.median(shapes[:, 1]):.2f}, smallest '
              f'{shapes[:, 1].min():.2f}')
    print('coordinated / reference (exact): median '
          f'{np.median(best_exact / np.maximum(reference, DT)):.2f}')
    if args.figure:
        figure(args.figure, [('reference (each motor alone)', reference),
                             ('tempo plan', tempo),
                             ('best coordinated, exact', best_exact),
                             ('best coordinated, 5 % tolerance', best_tol)])
        print(f'figure: {args.figure}')


if __name__ == '__main__':
    main()
