"""Slip against points per command: the sphere controller with 1, 2, 3, 5 and 10 points.

One point a cycle is one constant-acceleration segment per motor; more sample the cycle's
twist path (quintics between them in the plant).  On `random`, 600 s by default.

Run: ./run python benchmarks/points_slip.py [--duration S] [--points 1,2,3,5,10]
Prints one Markdown table row per points count: max and RMS slip (m/s), rate violations,
the plant's clipped steps, settled fraction, settle ratio and the run's wall time.
"""

import argparse
import dataclasses

from cob_icm_controller.core.controllers import ControllerConfig
from cob_icm_controller.core.scenarios import make_scenario
from cob_icm_controller.core.sim import simulate


def main() -> None:
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--duration', type=float, default=600.0)
    parser.add_argument('--scenario', default='random')
    parser.add_argument('--points', default='1,2,3,5,10')
    args = parser.parse_args()
    print('| points per command | max_slip m/s | rms_slip m/s | steer / drive violations | '
          'plant clipped steps | settled | settle_ratio | wall s |')
    print('|---|---|---|---|---|---|---|---|')
    for points in (int(p) for p in args.points.split(',')):
        config = ControllerConfig()
        config = dataclasses.replace(config,
                                     sphere=dataclasses.replace(config.sphere, points=points))
        m = simulate(make_scenario(args.scenario, args.duration), 'sphere',
                     controller_config=config).metrics
        print(f'| {points} | {m["max_slip"]:.2e} | {m["rms_slip"]:.2e} | '
              f'{m["steer_rate_violations"]} / {m["drive_rate_violations"]} | '
              f'{m["plant_clipped_steps"]} | {m["settled_fraction"]:.3f} | '
              f'{m["settle_ratio"]:.3f} | {m["wall_time"]:.1f} |', flush=True)


if __name__ == '__main__':
    main()
