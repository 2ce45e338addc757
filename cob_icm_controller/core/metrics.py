"""The contract's metrics (CONTRACT section 5) from a run's arrays.

Rates are the commanded ones; everything else is measured on the base's actual motion (the
wheel states), so that every controller is judged on the same ground.
"""

from __future__ import annotations

import math

import numpy as np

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
    ``already`` (per target, optional) marks targets the base met when they began: they are
    no new target to settle on and count neither as settled nor as unsettled.
    Returns ``(settle, counted)``.
    """
    ok = error <= tolerance
    n_targets = len(times)
    settle = np.full(n_targets, np.nan)
    starts = np.searchsorted(index, np.arange(n_targets), side='left')
    ends = np.searchsorted(index, np.arange(n_targets), side='right')
    counted = ends > starts
    if already is not None:
        counted &= ~np.asarray(already, dtype=bool)
    for j in range(n_targets):
        s, e = starts[j], ends[j]
        if s == e:
            continue
        k = np.argmax(ok[s:e])
        if ok[s + k]:
            settle[j] = t_actual[s + k] - times[j]
    return settle, counted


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


def compute_metrics(model: BaseModel, *, t_actual, steer_rate_cmd, drive_rate_cmd,
                    steer_angle, steer_rate, drive_rate, target_limited, target_index,
                    target_times, initial_twist=None) -> dict:
    """Compute the section-5 metrics; arrays are per cycle (K, ...) as named.

    ``initial_twist`` is the base's twist before the first sample (at rest if omitted).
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
        'mean_settle_time': float(settled.mean()) if settled.size else None,
        'unsettled_targets': int(np.sum(present & ~np.isfinite(settle))),
        'rms_twist_error': float(np.sqrt(np.mean(error * error))) if error.size else 0.0,
    }
