"""Slip against trajectory points per cycle, on the same runs.

The tempo controller's commands of 1 point (the state at the cycle's start and its
acceleration), 2 (start and end: one quintic a cycle), 3 and 6 points (every 10 ms, the fake
base's step) per cycle.

Run: ./run python benchmarks/points_slip.py [--random-duration S]
Prints one Markdown table row per (scenario, points): max and RMS slip (m/s), the plant's
clipped steps, settled fraction and settle ratio.
"""

import argparse

from cob_icm_controller.core.controllers.tempo import TempoController
from cob_icm_controller.core.scenarios import make_scenario
from cob_icm_controller.core.sim import simulate


def main() -> None:
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--random-duration', type=float, default=60.0)
    args = parser.parse_args()
    print('| scenario | points per message | max_slip m/s | rms_slip m/s | clipped steps | '
          'settled | settle_ratio |')
    print('|---|---|---|---|---|---|---|')
    for name, duration in (('fig8', None), ('random', args.random_duration)):
        for points in (0, 1, 2, 5):
            TempoController.points = points
            m = simulate(make_scenario(name, duration), 'tempo').metrics
            print(f'| {name} | {points + 1} | {m["max_slip"]:.2e} | '
                  f'{m["rms_slip"]:.2e} | {m["plant_clipped_steps"]} | '
                  f'{m["settled_fraction"]:.3f} | {m["settle_ratio"]:.2f} |', flush=True)


if __name__ == '__main__':
    main()
