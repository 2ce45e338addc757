"""Target sequences: the paper's Fig. 8 and Fig. 9 runs, and harder cases.

A scenario is a piecewise-constant sequence of ICM targets (rho, phi, theta): ``times[k]`` is
when target ``k`` begins.  rho is in m/s; targets beyond the base's limits are scaled down
along their own (phi, theta) by the controller, never distorted.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Scenario:
    """A named, piecewise-constant sequence of ICM targets."""

    name: str
    times: np.ndarray          # s, (K,), ascending, times[0] == 0
    targets: np.ndarray        # (K, 3): rho (m/s), phi (rad), theta (rad)
    duration: float            # s
    seed: int | None = None

    def index(self, t):
        """Return the index of the target in force at time(s) ``t``."""
        return np.searchsorted(self.times, np.asarray(t) + 1e-9, side='right') - 1

    def target(self, t: float) -> np.ndarray:
        """Return the target (rho, phi, theta) in force at time ``t``."""
        return self.targets[int(self.index(t))]


def fig8(duration: float | None = None, seed: int | None = None) -> Scenario:
    """Return the paper's Fig. 8 sequence (10 s)."""
    times = np.array([0.0, 1.0, 2.6, 5.3, 9.0])
    targets = np.array([[0.0, 0.0, 0.0],
                        [1.0, 0.0, 0.8],      # forward driven left turn
                        [1.0, 3.0, 1.23],     # tight left turn, diagonal drive
                        [1.0, 0.0, -1.4],     # tight right turn, near rotation on the spot
                        [0.0, 0.0, -1.4]])    # stop
    return Scenario('fig8', times, targets, 10.0 if duration is None else duration, seed)


def random_targets(duration: float | None = None, seed: int | None = 1,
                   period: float = 0.5, name: str = 'random') -> Scenario:
    """Return the paper's Fig. 9 run: a new target every 0.5 s, uniform over (phi, theta).

    rho = 1 m/s; theta is drawn uniform over [-pi/2, pi/2] as in the paper's plane.
    """
    duration = 7200.0 if duration is None else duration
    seed = 1 if seed is None else seed
    rng = np.random.default_rng(seed)
    k = max(1, int(np.ceil(duration / period)))
    times = np.arange(k) * period
    targets = np.column_stack([np.ones(k), rng.uniform(-np.pi, np.pi, k),
                               rng.uniform(-np.pi / 2, np.pi / 2, k)])
    return Scenario(name, times, targets, duration, seed)


def random_slow(duration: float | None = None, seed: int | None = 1) -> Scenario:
    """Return the random run with a new target every 2 s instead of 0.5 s (default 30 min).

    At 0.5 s almost no target settles for any controller, so the mean settle time of the
    paper's run averages over the few easiest targets; with 2 s most targets settle and the
    means compare like with like.
    """
    return random_targets(1800.0 if duration is None else duration, seed, period=2.0,
                          name='random_slow')


def _piecewise(name, times, targets, duration, seed=None) -> Scenario:
    return Scenario(name, np.array(times, dtype=float), np.array(targets, dtype=float),
                    duration, seed)


def rotation(duration: float | None = None, seed: int | None = None) -> Scenario:
    """Rotation on the spot, left then right: the pole of the (phi, theta) plane."""
    h = np.pi / 2
    return _piecewise('rotation', [0.0, 0.5, 3.5, 6.5],
                      [[0, 0, 0], [1, 0, h], [1, 0, -h], [0, 0, -h]],
                      8.0 if duration is None else duration)


def reversal(duration: float | None = None, seed: int | None = None) -> Scenario:
    """Target reversals: forward then backward, a left turn then the same turn reversed."""
    return _piecewise('reversal', [0.0, 0.5, 3.0, 5.5, 8.0, 10.5],
                      [[0, 0, 0], [1, 0, 0], [1, np.pi, 0], [1, 0, 0.8],
                       [1, np.pi, -0.8], [0, np.pi, -0.8]],
                      12.0 if duration is None else duration)


def behind(duration: float | None = None, seed: int | None = None) -> Scenario:
    """Targets straight behind a singular region: the paper's saddle point.

    The path from theta = 0.5 to theta = 1.5 at the phi of a singular point (eq 13, wheel
    bl of Care-O-bot 3 at phi = 0.904) runs through the middle of that point's region.
    """
    phi_s = 0.9039
    return _piecewise('behind', [0.0, 0.5, 3.5, 7.0, 10.5],
                      [[0, phi_s, 0.5], [1, phi_s, 0.5], [1, phi_s, 1.5],
                       [1, phi_s, 0.5], [0, phi_s, 0.5]],
                      12.0 if duration is None else duration)


def stop_go(duration: float | None = None, seed: int | None = None) -> Scenario:
    """Stop-and-go: drive, stop, set off in another direction, as a person at a joystick."""
    return _piecewise('stop_go', [0.0, 0.5, 2.5, 3.5, 5.5, 6.5, 8.5, 9.5],
                      [[0, 0, 0], [1, 0, 0], [0, 0, 0], [1, 1.2, 0.3], [0, 1.2, 0.3],
                       [1, -2.0, -0.6], [0, -2.0, -0.6], [0.6, 2.5, 1.5]],
                      11.0 if duration is None else duration)


SCENARIOS = {
    'fig8': fig8,
    'random': random_targets,
    'random_slow': random_slow,
    'rotation': rotation,
    'reversal': reversal,
    'behind': behind,
    'stop_go': stop_go,
}

#: the scenarios ``cob-icm bench`` runs, in its order
STANDARD = ('fig8', 'random', 'random_slow', 'rotation', 'reversal', 'behind', 'stop_go')


def make_scenario(name: str, duration: float | None = None,
                  seed: int | None = None) -> Scenario:
    """Build the scenario called ``name``."""
    try:
        factory = SCENARIOS[name]
    except KeyError:
        raise ValueError(f'unknown scenario {name!r}; choose from '
                         f'{", ".join(sorted(SCENARIOS))}') from None
    if duration is not None and not (np.isfinite(duration) and duration > 0):
        raise ValueError(f'duration must be a positive number of seconds, got {duration!r}')
    return factory(duration=duration, seed=seed)
