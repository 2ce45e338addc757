"""The run metrics (settling, its reference, rates, slip, ICM distance) from a run's arrays.

Rates are the commanded ones; everything else is measured on the base's actual motion (the
wheel states), so that every controller is judged on the same ground.
"""

from __future__ import annotations

import math

import numpy as np

from .angles import TWO_PI, diff
from .base import BaseModel
from .icm import icm_to_twist, twist_norm

#: below this (m/s) a stop target counts as reached: 5 % of zero would never be
SETTLE_FLOOR = 1e-3
#: the ICM distance is reported only when it came nearer than this (m)
FAR_ICM = 10.0


def settle_times(t_actual, times, index, error, tolerance, already=None):
    """Return per-target settle times (s, NaN when unsettled) of a piecewise target run.

    ``t_actual`` (K,) are the sample times, ``index`` (K,) the target in force for each sample,
    ``error`` (K,) the twist error rho(t - t_d) and ``tolerance`` (K,) the allowed error.
    A target is settled at the first of its samples after which the error stays within the
    tolerance up to its last sample (the next target's start): a touch that is left again
    does not count.  ``already`` (per target, optional) marks targets the base met when they
    began: they are no new target to settle on and count neither as settled nor as
    unsettled.  Returns ``(settle, counted)``.
    """
    ok = np.asarray(error) <= np.asarray(tolerance)
    n_targets = len(times)
    settle = np.full(n_targets, np.nan)
    starts = np.searchsorted(index, np.arange(n_targets), side='left')
    ends = np.searchsorted(index, np.arange(n_targets), side='right')
    counted = ends > starts
    if already is not None:
        counted &= ~np.asarray(already, dtype=bool)
    # per sample: the index of the first sample of the run of in-tolerance samples it ends
    k = np.arange(len(ok))
    last_bad = np.maximum.accumulate(np.where(ok, -1, k)) if len(ok) else k
    for j in range(n_targets):
        s, e = starts[j], ends[j]
        if s == e or not ok[e - 1]:
            continue
        first_good = max(int(last_bad[e - 1]) + 1, s)
        settle[j] = t_actual[first_good] - times[j]
    return settle, counted


def dwell_times(t_actual, times, index) -> np.ndarray:
    """Return each target's dwell (s): from its start to its last sample (the next start)."""
    ends = np.searchsorted(index, np.arange(len(times)), side='right')
    last = np.asarray(t_actual)[np.maximum(ends - 1, 0)] if len(t_actual) else np.zeros(0)
    return last - np.asarray(times) if len(t_actual) else np.zeros(len(times))


def settle_summary(settle, counted, dwell) -> dict:
    """Return the settle figures of per-target settle times (NaN = unsettled).

    ``settled_fraction`` of the counted targets; ``restricted_settle_time`` the mean over them
    of min(settle time, dwell) with an unsettled target counting its whole dwell (the area
    under the "not yet settled" curve, per target); ``median_settle_time`` the lower median
    with unsettled targets as infinitely late (None when fewer than half settle).
    """
    settle = np.asarray(settle, dtype=float)[counted]
    dwell = np.asarray(dwell, dtype=float)[counted]
    if not settle.size:
        return {'settled_fraction': None, 'restricted_settle_time': None,
                'median_settle_time': None}
    done = np.isfinite(settle)
    ordered = np.sort(np.where(done, settle, np.inf))
    median = float(ordered[(len(ordered) - 1) // 2])
    return {'settled_fraction': float(done.mean()),
            'restricted_settle_time': float(np.where(done, np.minimum(settle, dwell),
                                                     dwell).mean()),
            'median_settle_time': median if math.isfinite(median) else None}


def bang_bang_time(distance, rate, rate_max: float, accel_max: float) -> np.ndarray:
    """Return the least time (s) a motor needs to move ``distance`` and stop there.

    The motor starts at ``rate`` and may change its rate by at most ``accel_max`` per second
    and never beyond ``rate_max``: full acceleration towards the goal, a cruise at the rate
    limit when the distance is long enough, full braking (time-optimal control of a double
    integrator with a bounded rate).  Elementwise over arrays.
    """
    d = np.asarray(distance, dtype=float)
    v = np.clip(np.asarray(rate, dtype=float), -rate_max, rate_max)
    a = accel_max
    # go the way the goal lies from where the motor would stop braking now
    sign = np.where(d - v * np.abs(v) / (2.0 * a) >= 0.0, 1.0, -1.0)
    d, v = sign * d, sign * v
    peak = np.sqrt(np.maximum(a * d + 0.5 * v * v, 0.0))
    triangle = (2.0 * peak - v) / a
    cruise = (d - (rate_max * rate_max - 0.5 * v * v) / a) / rate_max
    trapezoid = (2.0 * rate_max - v) / a + cruise
    return np.where(peak <= rate_max, triangle, trapezoid)


def reference_times(model: BaseModel, target_limited, steer_angle, steer_rate, drive_rate,
                    *, delay: float, sample_period: float) -> np.ndarray:
    """Return each target's reference settle time (s) from the wheel states it begins at.

    ``target_limited`` (T, 3) are the targets (rho, phi, theta) within the limits,
    ``steer_angle``, ``steer_rate`` and ``drive_rate`` (T, N) the wheel states when each
    target's first command can take effect (after the command in flight).  Each motor alone
    goes time-optimally (:func:`bang_bang_time`) to the target's wheel state: the steering
    motor to the steering angle at rest (at beta, or at beta + pi with the drive reversed,
    whichever brings that wheel there sooner; any angle where the axis does not move), the
    drive motor to its rate (eq 11 at rest).  The slowest motor decides; the command delay is
    added and the time rounded up to the next sample.  The wheels need not agree on the way,
    so this is a reference, not a bound.
    """
    cfg = model.config
    target = np.asarray(target_limited, dtype=float)
    angle = np.asarray(steer_angle, dtype=float)
    w_s = np.asarray(steer_rate, dtype=float)
    w_d = np.asarray(drive_rate, dtype=float)
    twist = icm_to_twist(target[:, 0], target[:, 1], target[:, 2], model.d_max)
    v = model.axis_velocity(twist)                                 # (T, N, 2)
    speed = np.hypot(v[..., 0], v[..., 1])
    beta = np.arctan2(v[..., 1], v[..., 0])
    spin = -model.d_w * twist[:, 2:3] / model.r                    # drive rate from omega
    a_s, a_d = cfg.max_steer_accel, cfg.max_drive_accel
    best = np.full(angle.shape, np.inf)
    for flip, reverse in ((0.0, 1.0), (np.pi, -1.0)):
        goal = beta + flip
        near = angle + diff(goal, angle)                           # the nearest 2 pi copy
        t_steer = np.min([bang_bang_time(near + k * TWO_PI - angle, w_s,
                                         cfg.max_steer_rate, a_s) for k in (-1, 0, 1)],
                         axis=0)
        t_drive = np.abs(reverse * speed / model.r + spin - w_d) / a_d
        best = np.minimum(best, np.maximum(t_steer, t_drive))
    free = speed <= 1e-9                # the wheel may keep any angle: it only stops turning
    best = np.where(free, np.maximum(np.abs(w_s) / a_s, np.abs(spin - w_d) / a_d), best)
    total = best.max(axis=-1) + delay
    # whole samples (rounded: the period from a log's time differences carries float noise)
    return np.round(np.ceil(total / sample_period - 1e-9) * sample_period, 9)


def _settle(model, twist, t_actual, target_limited, target_index, target_times,
            initial_twist):
    """Return (settle, counted, error): per-target settle times and the twist error."""
    d_max = model.d_max
    target_twist = icm_to_twist(target_limited[:, 0], target_limited[:, 1],
                                target_limited[:, 2], d_max)
    error = twist_norm(twist - target_twist, d_max)
    tolerance = np.maximum(0.05 * target_limited[:, 0], SETTLE_FLOOR)
    # a target the base already met when it began (the rest it starts from, say) is no
    # new target: it would count as settled at the first sample
    before = np.vstack([np.zeros((1, 3)) if initial_twist is None
                        else np.asarray(initial_twist, dtype=float)[None, :], twist[:-1]])
    first = np.searchsorted(target_index, np.arange(len(target_times)), side='left')
    first = np.minimum(first, max(len(target_index) - 1, 0))
    already = (twist_norm(before[first] - target_twist[first], d_max)
               <= tolerance[first]) if len(target_index) else None
    settle, counted = settle_times(t_actual, target_times, target_index, error, tolerance,
                                   already)
    return settle, counted, error


def target_settle_times(model: BaseModel, *, t_actual, steer_angle, steer_rate, drive_rate,
                        target_limited, target_index, target_times,
                        initial_twist=None) -> np.ndarray:
    """Return each target's settle time (s) as ``mean_settle_time`` counts it, else NaN.

    NaN for a target that did not settle and for one that does not count (met already
    when it began, or without a sample); lets two runs be compared target by target.
    """
    twist, _ = model.forward(steer_angle, steer_rate, drive_rate)
    settle, counted, _ = _settle(model, twist, t_actual, target_limited, target_index,
                                 target_times, initial_twist)
    return np.where(counted, settle, np.nan)


def target_start_states(t_actual, target_index, n_targets, steer_angle, steer_rate,
                        drive_rate, *, delay: float, initial_state=None):
    """Return the wheel states at each target's start plus the command delay, from samples.

    The states are (angle, steer rate, drive rate), each (T, N).

    The last sample before a target begins (``initial_state``, else the first sample, for a
    target that begins with the run) is carried over the delay at its rates.  Runs that
    recorded the states at that moment pass them to :func:`compute_metrics` instead.
    """
    first = np.searchsorted(target_index, np.arange(n_targets), side='left')
    before = first - 1
    angle = np.asarray(steer_angle, dtype=float)
    w_s = np.asarray(steer_rate, dtype=float)
    w_d = np.asarray(drive_rate, dtype=float)
    if initial_state is not None:
        init = [np.asarray(v, dtype=float)[None, :] for v in initial_state]
        angle, w_s, w_d = (np.vstack([i0, x]) for i0, x in zip(init, (angle, w_s, w_d)))
        before = before + 1
    before = np.clip(before, 0, len(angle) - 1)
    return angle[before] + w_s[before] * delay, w_s[before], w_d[before]


def compute_metrics(model: BaseModel, *, t_actual, steer_rate_cmd, drive_rate_cmd,
                    steer_angle, steer_rate, drive_rate, target_limited, target_index,
                    target_times, initial_twist=None, delay: float = 0.01,
                    start_states=None, initial_state=None) -> dict:
    """Compute the run metrics; arrays are per cycle (K, ...) as named.

    ``initial_twist`` is the base's twist before the first sample (at rest if omitted).
    ``target_limited`` is per sample (K, 3).  ``start_states`` (angle, steer rate, drive rate;
    each (T, N)) are the wheel states at each target's start plus the command ``delay`` (s),
    from which the reference times are computed; estimated from the samples (and
    ``initial_state``, the wheel states (angle, steer rate, drive rate) before the first
    sample) by :func:`target_start_states` when omitted.
    """
    cfg = model.config
    d_max = model.d_max
    steer_abs = np.abs(np.asarray(steer_rate_cmd))
    drive_abs = np.abs(np.asarray(drive_rate_cmd))
    eps = 1e-9
    twist, slip = model.forward(steer_angle, steer_rate, drive_rate)
    settle, present, error = _settle(model, twist, t_actual, target_limited, target_index,
                                     target_times, initial_twist)
    rho_actual = twist_norm(twist, d_max)
    moving = rho_actual > 0.01 * cfg.max_wheel_speed
    distance = model.icm_axis_distance(twist).min(axis=-1)
    near = distance[moving]
    min_distance = float(near.min()) if near.size else math.inf
    settled = settle[present & np.isfinite(settle)]
    n_targets = len(target_times)
    t_actual = np.asarray(t_actual, dtype=float)
    dwell = dwell_times(t_actual, target_times, target_index)
    summary = settle_summary(settle, present, dwell)
    reference = {'reference_settle_time': None, 'reference_settled_fraction': None,
                 'settle_ratio': None}
    if len(t_actual) and present.any():
        if start_states is None:
            start_states = target_start_states(t_actual, target_index, n_targets,
                                               steer_angle, steer_rate, drive_rate,
                                               delay=delay, initial_state=initial_state)
        first = np.minimum(np.searchsorted(target_index, np.arange(n_targets)),
                           len(target_index) - 1)
        period = float(np.median(np.diff(t_actual))) if len(t_actual) > 1 else \
            float(t_actual[0] - target_times[0])
        ref = reference_times(model, np.asarray(target_limited)[first], *start_states,
                              delay=delay, sample_period=period)
        ref = np.where(ref <= dwell + 1e-9, ref, np.nan)
        ref_summary = settle_summary(ref, present, dwell)
        reference = {'reference_settle_time': ref_summary['restricted_settle_time'],
                     'reference_settled_fraction': ref_summary['settled_fraction']}
        reference['settle_ratio'] = (summary['restricted_settle_time']
                                     / reference['reference_settle_time']
                                     if reference['reference_settle_time'] else None)
    return {
        'max_steer_rate': float(steer_abs.max()) if steer_abs.size else 0.0,
        'p99_steer_rate': float(np.percentile(steer_abs, 99)) if steer_abs.size else 0.0,
        'steer_rate_limit': cfg.max_steer_rate,
        'steer_rate_violations': int(np.any(steer_abs > cfg.max_steer_rate * (1 + eps),
                                            axis=-1).sum()),
        'drive_rate_limit': cfg.max_drive_rate,
        'drive_rate_violations': int(np.any(drive_abs > cfg.max_drive_rate * (1 + eps),
                                            axis=-1).sum()),
        'min_icm_wheel_distance': min_distance if min_distance < FAR_ICM else None,
        'max_slip': float(slip.max()) if slip.size else 0.0,
        'rms_slip': float(np.sqrt(np.mean(slip * slip))) if slip.size else 0.0,
        **summary,
        'unsettled_targets': int(np.sum(present & ~np.isfinite(settle))),
        **reference,
        # the mean over settled targets only: it favours a controller that settles fewer
        # (the easy) targets, so it decides nothing; kept for comparison with older runs
        'mean_settle_time': float(settled.mean()) if settled.size else None,
        'rms_twist_error': float(np.sqrt(np.mean(error * error))) if error.size else 0.0,
    }
