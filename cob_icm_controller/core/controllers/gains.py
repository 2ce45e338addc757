"""The sphere controller's tuning (apart from the controller so that the config can hold it)."""

from __future__ import annotations

from dataclasses import dataclass

from ..base import ConfigError, _check_range
from ..parameters import bounds as _bounds, default as _default


@dataclass(frozen=True)
class SphereGains:
    """Tuning of the sphere controller (rad on the unit sphere, s).

    Each field is the ROS parameter ``sphere_<field>``; its default, unit, range and meaning
    are declared in core/parameters.py.
    """

    k_att: float = _default('sphere_k_att')
    v_max: float = _default('sphere_v_max')
    clearance: float = _default('sphere_clearance')
    influence: float = _default('sphere_influence')
    push: float = _default('sphere_push')
    # near a singular point the steering a given ICM speed needs grows like 1/distance and
    # its rate of change like 1/distance^2: the speed is capped at k_near * distance so the
    # wheels can always still turn the ICM aside within their acceleration
    k_near: float = _default('sphere_k_near')
    headroom: float = _default('sphere_headroom')
    # moving the ICM changes the wheel speeds (rho times the gradient of eq 11): this
    # fraction of each drive's acceleration is what the ICM motion may use; the rest is
    # for rho and for the steering coupling
    turn_share: float = _default('sphere_turn_share')
    flip_margin: float = _default('sphere_flip_margin')
    flip_reach: float = _default('sphere_flip_reach')
    flip_speed: float = _default('sphere_flip_speed')
    margin: float = _default('sphere_margin')
    # trajectory points per command: 1 is one constant-acceleration segment per motor and
    # cycle; more sample the cycle's twist path, so the wheels agree while the ICM moves
    points: int = _default('sphere_points')

    def __post_init__(self) -> None:
        """Validate every value."""
        # ranges: core/parameters.py; the influence radius also exceeds the keep-out radius
        for name in ('k_att', 'v_max', 'clearance', 'push', 'margin', 'k_near', 'headroom',
                     'turn_share', 'flip_margin', 'flip_reach', 'flip_speed', 'points'):
            _check_range(f'sphere_{name}', getattr(self, name), *_bounds(f'sphere_{name}'))
        if self.points != int(self.points):
            raise ConfigError(f'parameter sphere_points must be a whole number, '
                              f'got {self.points!r}')
        _, high, _ = _bounds('sphere_influence')
        _check_range('sphere_influence', self.influence, self.clearance, high, low_open=True)
