"""The potential field of the paper in the (phi, theta) plane (eq 16-21).

Every singular configuration (eq 13) is an obstacle with a Khatib potential (eq 16) over an
ellipsoidal distance (eq 17); the target pulls through a friction-stabilised, speed-capped
attractive force (eq 19-21).  Differences in phi are wrapped, so the plane is a cylinder.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from .angles import TWO_PI, diff
from .base import _check_range
from .parameters import bounds as _bounds, default as _default


@dataclass(frozen=True)
class PotentialGains:
    """Gains of the potential-field controller (the paper's Fig. 7 values by default).

    ``k_nu`` (friction), ``v_max`` (ICM speed cap) and ``virtual_mass`` are not given in the
    paper; see config/cob3.yaml for why these defaults.
    """

    # defaults, units and ranges: core/parameters.py
    k_p: float = _default('k_p')                    # attraction per rad of error
    eta: float = _default('eta')                    # repulsion strength, eq 16
    r_0: float = _default('r_0')                    # influence radius in ellipse units
    a: float = _default('a')                        # ellipse semi-axis along phi, eq 17
    b: float = _default('b')                        # ellipse semi-axis along theta, eq 17
    k_nu: float = _default('k_nu')                  # friction, eq 19
    v_max: float = _default('v_max')                # ICM speed cap, eq 21
    virtual_mass: float = _default('virtual_mass')  # the paper integrates with mass 1

    def __post_init__(self) -> None:
        """Validate every gain; raise ConfigError naming the first bad one."""
        for name in ('k_p', 'eta', 'r_0', 'a', 'b', 'k_nu', 'v_max', 'virtual_mass'):
            _check_range(name, getattr(self, name), *_bounds(name))


def ellipsoidal_distance(x, singular, a: float, b: float) -> np.ndarray:
    """Return r_IS (eq 17) from ICM points x (..., 2) to singular points (M, 2): (..., M)."""
    x = np.asarray(x, dtype=float)[..., None, :]
    dphi = diff(x[..., 0], singular[:, 0])
    dtheta = x[..., 1] - singular[:, 1]
    return np.sqrt((dphi / a) ** 2 + (dtheta / b) ** 2)


def repulsive_potential(x, singular, gains: PotentialGains) -> np.ndarray:
    """Return the summed repulsive potential U_S (eq 16) at ICM points x (..., 2)."""
    r = np.maximum(ellipsoidal_distance(x, singular, gains.a, gains.b), 1e-9)
    u = 0.5 * gains.eta * (1.0 / r - 1.0 / gains.r_0) ** 2
    return np.where(r <= gains.r_0, u, 0.0).sum(-1)


# ------------------------------------------------------------------- forces (floats)
# The forces of the paper controller's cycle, computed with Python floats: on 2N ~ 8
# singular points numpy's per-call overhead would be most of the cost.  The tests hold them
# to the array form of eq 18 (test/numpy_oracles.py), with the same operations in the same
# order, so to the last bit.

def pairwise_sum(values) -> float:
    """Sum a list of floats in exactly numpy's order (``np.add.reduce``'s pairwise sum).

    Below 8 terms numpy adds them one by one, up to 128 in 8 interleaved partial sums, above
    that it splits the list in two; so a sum here equals ``np.sum`` of the same values.
    """
    n = len(values)
    if n < 8:
        res = 0.0
        for v in values:
            res += v
        return res
    if n <= 128:
        r0, r1, r2, r3, r4, r5, r6, r7 = values[:8]
        stop = n - n % 8
        for i in range(8, stop, 8):
            r0 += values[i]
            r1 += values[i + 1]
            r2 += values[i + 2]
            r3 += values[i + 3]
            r4 += values[i + 4]
            r5 += values[i + 5]
            r6 += values[i + 6]
            r7 += values[i + 7]
        res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
        for i in range(stop, n):
            res += values[i]
        return res
    half = n // 2
    half -= half % 8
    return pairwise_sum(values[:half]) + pairwise_sum(values[half:])


def repulsive_force_scalar(phi: float, theta: float, singular, gains: PotentialGains):
    """Return the summed repulsive force F_S (eq 18) at one ICM (phi, theta) as two floats.

    ``singular`` is a sequence of (phi, theta) pairs of floats (``points.tolist()``).
    Points clearly outside r_0 (r_IS^2 above r_0^2 (1 + 1e-6), far beyond rounding) push
    with exactly zero, so they add nothing to the sums and are not evaluated further.
    """
    a, b = gains.a, gains.b
    eta, inv_r0 = gains.eta, 1.0 / gains.r_0
    far2 = gains.r_0 * gains.r_0 * (1.0 + 1e-6)
    pi, two_pi, sqrt = math.pi, TWO_PI, math.sqrt
    f_phi = f_theta = None
    for k, (s_phi, s_theta) in enumerate(singular):
        dtheta = theta - s_theta
        q = dtheta / b
        q2 = q * q
        if q2 > far2:           # far on theta alone: r_IS^2 = p^2 + q^2 >= q^2
            continue
        dphi = (phi - s_phi + pi) % two_pi - pi
        p = dphi / a
        r2 = p * p + q2
        if r2 > far2:
            continue
        r = sqrt(r2)
        if not r > 1e-9:        # np.maximum(r, 1e-9), nan included
            r = 1e-9 if r == r else r
        scale = eta * (1.0 / r - inv_r0)
        if not scale >= 0.0:    # np.maximum(scale, 0.0)
            scale = 0.0 if scale == scale else scale
        scale = scale / (r * r * r)
        if f_phi is None:
            f_phi, f_theta = [0.0] * len(singular), [0.0] * len(singular)
        f_phi[k] = scale * dphi
        f_theta[k] = scale * dtheta
    if f_phi is None:
        return 0.0, 0.0
    return pairwise_sum(f_phi) / a ** 2, pairwise_sum(f_theta) / b ** 2
