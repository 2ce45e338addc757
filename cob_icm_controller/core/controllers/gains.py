"""The sphere controller's tuning (apart from the controller so that the config can hold it)."""

from __future__ import annotations

from dataclasses import dataclass
import math

from ..base import _check_range


@dataclass(frozen=True)
class SphereGains:
    """Tuning of the sphere controller (rad on the unit sphere, s)."""

    k_att: float = 10.0           # 1/s, geodesic attraction
    v_max: float = 3.0 * math.pi  # rad/s, ICM speed cap on the sphere
    clearance: float = 0.12       # rad, keep-out radius round each singular point
    influence: float = 0.35       # rad, where the obstacle starts to bend the path
    push: float = 20.0            # 1/s, push back out if ever inside the keep-out radius
    # near a singular point the steering a given ICM speed needs grows like 1/distance and
    # its rate of change like 1/distance^2: the speed is capped at k_near * distance so the
    # wheels can always still turn the ICM aside within their acceleration
    k_near: float = 3.0           # 1/s
    headroom: float = 0.9         # fraction of the drive-rate limit rho may use
    # moving the ICM changes the wheel speeds (rho times the gradient of eq 11): this
    # fraction of each drive's acceleration is what the ICM motion may use; the rest is
    # for rho and for the steering coupling
    turn_share: float = 0.5
    flip_margin: float = 0.3      # rad of steering a drive reversal must save
    flip_reach: float = 0.5       # rad: at speed, reverse only for a near reversal
    flip_speed: float = 0.2       # m/s: below this |rho| a reversal is always allowed
    margin: float = 0.995         # fraction of each limit the planner uses

    def __post_init__(self) -> None:
        """Validate every value."""
        _check_range('sphere_k_att', self.k_att, 0.0, 1e3, low_open=True)
        _check_range('sphere_v_max', self.v_max, 0.0, 1e3, low_open=True)
        _check_range('sphere_clearance', self.clearance, 0.0, 1.0)
        _check_range('sphere_influence', self.influence, self.clearance, 1.5, low_open=True)
        _check_range('sphere_push', self.push, 0.0, 1e3)
        _check_range('sphere_margin', self.margin, 0.5, 1.0)
        _check_range('sphere_k_near', self.k_near, 0.0, 1e3, low_open=True)
        _check_range('sphere_headroom', self.headroom, 0.1, 1.0)
        _check_range('sphere_turn_share', self.turn_share, 0.05, 0.95)
        _check_range('sphere_flip_margin', self.flip_margin, 0.0, math.pi)
        _check_range('sphere_flip_reach', self.flip_reach, 0.0, math.pi)
        _check_range('sphere_flip_speed', self.flip_speed, 0.0, 100.0)
