"""Slip against points per cycle: the tempo controller's commands with 0 (one point), 1,
2 and 5 points per cycle, on the same runs.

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
    print('| scenario | points per cycle | max_slip | rms_slip | clipped | settled | ratio |')
    print('|---|---|---|---|---|---|---|')
    for name, duration in (('fig8', None), ('random', args.random_duration)):
        for points in (0, 1, 2, 5):
            TempoController.points = points
            m = simulate(make_scenario(name, duration), 'tempo').metrics
            print(f'| {name} | {points or "1 (one point)"} | {m["max_slip"]:.2e} | '
                  f'{m["rms_slip"]:.2e} | {m["plant_clipped_steps"]} | '
                  f'{m["settled_fraction"]:.3f} | {m["settle_ratio"]:.2f} |', flush=True)


if __name__ == '__main__':
    main()
