"""Each target's settle time against its reference, per controller (fig8 by default).

Run: ./run python benchmarks/settle_targets.py [--scenario fig8] [--controllers sphere,paper]
Prints one Markdown row per target: its settle time (s, '—' when it did not settle within
its dwell), its reference time (s) and their ratio.  The reference starts from the wheel
states estimated from the samples (the last sample before the target carried over the
command delay), as metrics.target_start_states does for runs without recorded states.
"""

import argparse

import numpy as np

from cob_icm_controller.core.metrics import (
    reference_times,
    target_settle_times,
    target_start_states,
)
from cob_icm_controller.core.scenarios import make_scenario
from cob_icm_controller.core.sim import simulate


def main() -> None:
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--scenario', default='fig8')
    parser.add_argument('--controllers', default='sphere,paper,direct')
    args = parser.parse_args()
    print('| controller | target | settle s | reference s | ratio |')
    print('|---|---|---|---|---|')
    for name in args.controllers.split(','):
        result = simulate(make_scenario(args.scenario), name)
        log, model = result.log, result.model
        dt = float(log.t[1] - log.t[0])
        times = result.scenario.times
        t_actual = log.t + dt
        settle = target_settle_times(model, t_actual=t_actual, steer_angle=log.steer_angle,
                                     steer_rate=log.steer_rate, drive_rate=log.drive_rate,
                                     target_limited=log.target_limited,
                                     target_index=log.target_index, target_times=times)
        start = target_start_states(t_actual, log.target_index, len(times), log.steer_angle,
                                    log.steer_rate, log.drive_rate, delay=0.01,
                                    initial_state=(np.zeros(model.n),) * 3)
        first = np.minimum(np.searchsorted(log.target_index, np.arange(len(times))),
                           len(log.target_index) - 1)
        ref = reference_times(model, log.target_limited[first], *start, delay=0.01,
                              sample_period=dt)
        for j, (s, r) in enumerate(zip(settle, ref)):
            shown = '—' if not np.isfinite(s) else f'{s:.2f}'
            ratio = '—' if not np.isfinite(s) else f'{s / r:.2f}'
            print(f'| {name} | {j} | {shown} | {r:.2f} | {ratio} |', flush=True)


if __name__ == '__main__':
    main()
