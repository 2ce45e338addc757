"""Where the coordinated motion's limit lies: planned times against the reference.

Run: ./run python benchmarks/tempo_limits.py [--targets K] [--bent L1,L2,...]
For K random targets (the ``random`` scenario's, rho = 1 limited), each from the wheels
standing still at the previous target's steady motion: the tempo controller's planned time
(the faster of the path from the moving twist and of stop, turn at rest and start again;
every wheel from one twist) plus the 10 ms command delay, rounded up to the 50 ms sample,
against the reference (each motor alone, bang-bang, the slowest deciding) from the same
state.  Prints the fraction within 0.5 s, the restricted mean over 0.5 s and the median
of both, and which of the plans was taken.

With ``--bent``, also the fastest of tempo's plan and of bent paths: the quadratic Bezier
curves in twist space from the twist at the first target to the second, their control
point the chord's midpoint moved by L times the chord's length, away from the origin, towards
it, or either way across (four per L; the path's farthest point from the chord is half as
far), each time-parameterised as tempo's paths are and kept only when no twist on it passes
through zero or needs a drive rate beyond the limit by more than 1e-6 of it (tempo rejects
its own curved paths at the limit exactly, and so also those whose ends, targets at the
drive limit, exceed it by a rounding error).
"""

import argparse
import math

import numpy as np

from cob_icm_controller.core.base import BaseConfig, BaseModel
from cob_icm_controller.core.controllers import ControllerConfig
from cob_icm_controller.core.controllers.common import limit_targets
from cob_icm_controller.core.controllers.tempo import GRID, TempoController
from cob_icm_controller.core.metrics import reference_times
from cob_icm_controller.core.scenarios import make_scenario

DT, DELAY, DWELL = 0.05, 0.01, 0.5


def steady_pairs(model, n_targets: int):
    """Yield, per pair of consecutive `random` targets, tempo's plan to the second one.

    From the steady motion at the first (its target long held): ``(ctrl, target, x, angle,
    rate, drive, duration)``, the controller just after planning, the twist and wheel state
    it starts from and the plan's length (s).  The same pairs for every benchmark of them.
    """
    targets = limit_targets(model, make_scenario('random', n_targets * 0.5).targets)
    ctrl = TempoController(model, ControllerConfig(), DT)
    for prev, tgt in zip(targets[:-1], targets[1:]):
        ctrl.step(prev)
        ctrl._time = 1e3                   # long after: the previous target held, steady
        ctrl.step(prev)
        x, _, angle, rate, _, drive, _ = ctrl._sample(ctrl._time)
        ctrl.step(tgt)
        duration = ctrl._segments[-1][3] if ctrl._segments else 0.0
        yield ctrl, tgt, x, angle, rate, drive, duration


def bent_duration(ctrl, x, angle, bends) -> float:
    """Return the shortest time of the bent paths from twist x to ctrl's target (inf: none).

    A path ``X(s) = x + s xa + s^2 (x1 - x - xa)`` with ``xa = 2 (C - x)`` is tempo's
    quadratic leaving x along xa: planned with a vanishing start speed, the path's own.
    """
    rho, phi, theta = ctrl._key
    x0 = np.array(x, dtype=float)
    x1 = rho * np.array([math.cos(theta) * math.cos(phi), math.cos(theta) * math.sin(phi),
                         math.sin(theta)])
    chord = x1 - x0
    length = float(np.linalg.norm(chord))
    middle = 0.5 * (x0 + x1)
    out = middle - chord * (middle @ chord) / max(chord @ chord, 1e-18)
    if np.linalg.norm(out) < 1e-9:          # the chord through the origin: any normal
        out = np.cross(chord, [0.0, 0.0, 1.0] if abs(chord[2]) < 0.9 * length else
                       [1.0, 0.0, 0.0])
    out /= np.linalg.norm(out)
    across = np.cross(chord, out)
    across /= np.linalg.norm(across)
    best, eps = math.inf, 1e-9
    grid = [k / GRID for k in range(GRID + 1)]
    for bend in bends:
        for direction in (out, -out, across, -across):
            xa = 2.0 * (middle + bend * length * direction - x0)
            line, duration = ctrl._plan_line(list(x0), list(x1), angle, eps, list(xa * eps))
            if any(abs(t[3]) > ctrl.d_rate * (1.0 + 1e-6) for s in grid
                   for t in ctrl._wheel_terms(line, s)):
                continue
            if min(math.sqrt(sum(v * v for v in ctrl._on_line(line, s, 0.0, 0.0)[0]))
                   for s in grid[1:-1]) < 1e-6:
                continue
            best = min(best, duration)
    return best


def main() -> None:
    """Print the comparison."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--targets', type=int, default=500)
    parser.add_argument('--bent', default='', metavar='L1,L2,...',
                        help='also the best of tempo\'s plan and of paths bent by these '
                             'fractions of the chord (e.g. 0.15,0.3,0.5)')
    args = parser.parse_args()
    try:
        bends = [float(v) for v in args.bent.split(',') if v.strip()]
    except ValueError:
        parser.error(f'--bent: not a list of numbers: {args.bent!r}')
    model = BaseModel(BaseConfig())
    planned, reference, kinds, bent = [], [], [], []
    for ctrl, tgt, x, angle, rate, drive, duration in steady_pairs(model, args.targets):
        kinds.append(''.join(seg[0][0] for seg in ctrl._segments))
        planned.append(math.ceil((duration + DELAY) / DT - 1e-9) * DT)
        if bends:
            fastest = min(duration, bent_duration(ctrl, x, angle, bends))
            bent.append(math.ceil((fastest + DELAY) / DT - 1e-9) * DT)
        reference.append(float(reference_times(
            model, tgt[None, :], np.array([angle]), np.array([rate]), np.array([drive]),
            delay=DELAY, sample_period=DT)[0]))
    planned, reference = np.array(planned), np.array(reference)
    rows = [('tempo plan', planned)] + ([('or bent', np.array(bent))] if bends else []) + \
        [('reference', reference)]
    for name, t in rows:
        print(f'{name:>10}: within {DWELL} s {np.mean(t <= DWELL + 1e-9):.3f}, restricted mean '
              f'{np.minimum(t, DWELL).mean():.3f} s, median {np.median(t):.3f} s')
    ratio = planned / np.maximum(reference, DT)
    print(f'plan / reference: median {np.median(ratio):.2f}, p90 {np.percentile(ratio, 90):.2f}')
    values, counts = np.unique(kinds, return_counts=True)
    print('plans (l = path, a = turn at rest):',
          ', '.join(f'{v}: {c}' for v, c in zip(values, counts)))


if __name__ == '__main__':
    main()
