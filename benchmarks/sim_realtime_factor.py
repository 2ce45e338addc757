"""Real-time factor of the closed-loop simulation (``cob-icm sim``), per controller.

Run: ./run python benchmarks/sim_realtime_factor.py [--duration S]
Prints simulated seconds per wall second, and the cost per control cycle, measured in one
run for each controller on the same scenario and plant.
"""

import argparse
import time

from cob_icm_controller.core.controllers import CONTROLLERS
from cob_icm_controller.core.scenarios import make_scenario
from cob_icm_controller.core.sim import simulate


def main() -> None:
    """Measure and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--duration', type=float, default=600.0, help='simulated s per run')
    args = parser.parse_args()
    print(f'random scenario, {args.duration:.0f} s simulated per controller, 20 Hz')
    print(f'{"controller":<12}{"wall s":>10}{"real-time factor":>20}{"us/cycle":>12}'
          f'{"2 h would take s":>20}')
    for name in sorted(CONTROLLERS):
        scenario = make_scenario('random', args.duration, seed=1)
        t0 = time.perf_counter()
        result = simulate(scenario, name)
        wall = time.perf_counter() - t0
        rtf = args.duration / wall
        per_cycle = wall / result.metrics['cycles'] * 1e6
        print(f'{name:<12}{wall:>10.2f}{rtf:>20.0f}{per_cycle:>12.0f}{7200 / rtf:>20.1f}')


if __name__ == '__main__':
    main()
