"""Where the coordinated motion's limit lies: planned times against the reference.

Run: ./run python benchmarks/tempo_limits.py [--targets K]
For K random targets (the ``random`` scenario's, rho = 1 limited), each from the wheels
standing still at the previous target's steady motion: the tempo controller's planned time
(the faster of the path from the moving twist and of stop, turn at rest and start again;
every wheel from one twist) plus the 10 ms command delay, rounded up to the 50 ms sample,
against the reference (each motor alone, bang-bang, the slowest deciding) from the same
state.  Prints the fraction within 0.5 s, the restricted mean over 0.5 s and the median
of both, and which of the plans was taken.
"""

import argparse
import math

import numpy as np

from cob_icm_controller.core.base import BaseConfig, BaseModel
from cob_icm_controller.core.controllers import ControllerConfig
from cob_icm_controller.core.controllers.common import limit_targets
from cob_icm_controller.core.controllers.tempo import TempoController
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


def main() -> None:
    """Print the comparison."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--targets', type=int, default=500)
    args = parser.parse_args()
    model = BaseModel(BaseConfig())
    planned, reference, kinds = [], [], []
    for ctrl, tgt, _, angle, rate, drive, duration in steady_pairs(model, args.targets):
        kinds.append(''.join(seg[0][0] for seg in ctrl._segments))
        planned.append(math.ceil((duration + DELAY) / DT - 1e-9) * DT)
        reference.append(float(reference_times(
            model, tgt[None, :], np.array([angle]), np.array([rate]), np.array([drive]),
            delay=DELAY, sample_period=DT)[0]))
    planned, reference = np.array(planned), np.array(reference)
    for name, t in (('tempo plan', planned), ('reference', reference)):
        print(f'{name:>10}: within {DWELL} s {np.mean(t <= DWELL + 1e-9):.3f}, restricted mean '
              f'{np.minimum(t, DWELL).mean():.3f} s, median {np.median(t):.3f} s')
    ratio = planned / np.maximum(reference, DT)
    print(f'plan / reference: median {np.median(ratio):.2f}, p90 {np.percentile(ratio, 90):.2f}')
    values, counts = np.unique(kinds, return_counts=True)
    print('plans (l = path, a = turn at rest):',
          ', '.join(f'{v}: {c}' for v, c in zip(values, counts)))


if __name__ == '__main__':
    main()
