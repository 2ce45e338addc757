"""How ``mean_settle_time`` answers a faster controller: the same controller at other speeds.

Run: ./run python benchmarks/settle_selection.py [--duration S] [--jobs N]

``mean_settle_time`` averages over the targets that settled before the
next one came.  On the 0.5 s random run most targets cannot settle in time, so the figure is
a mean over a selection, and the selection grows with the controller's speed.  This runs
``paper`` and ``sphere`` with every speed gain scaled by a factor f (paper: k_p by f^2, k_nu
and v_max by f, which keeps the damping ratio; sphere: k_att, v_max and k_near by f) on the
``random`` scenario (seed 1, Care-O-bot 3, 2 h by default) and prints per run the mean
settle time, the unsettled targets and the p99 commanded steering rate.  f = 1 is the
shipped tuning.
"""

from __future__ import annotations

import argparse
from concurrent.futures import ProcessPoolExecutor
import dataclasses
import sys
import time

from cob_icm_controller.core.config import load_all
from cob_icm_controller.core.scenarios import make_scenario
from cob_icm_controller.core.sim import simulate

FACTORS = {'paper': (0.5, 0.7, 1.0, 1.4, 2.0), 'sphere': (0.5, 0.7, 1.0, 1.4)}


def run(job):
    """Simulate one (controller, factor, duration); return its row."""
    controller, f, duration = job
    base, cc, pc, _ = load_all('cob3')
    if controller == 'paper':
        g = cc.gains
        cc = dataclasses.replace(cc, gains=dataclasses.replace(
            g, k_p=g.k_p * f * f, k_nu=g.k_nu * f, v_max=g.v_max * f))
    else:
        s = cc.sphere
        cc = dataclasses.replace(cc, sphere=dataclasses.replace(
            s, k_att=s.k_att * f, v_max=s.v_max * f, k_near=s.k_near * f))
    m = simulate(make_scenario('random', duration, 1), controller, base=base,
                 controller_config=cc, plant_config=pc).metrics
    return controller, f, m


def main() -> int:
    """Run every (controller, factor) and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--duration', type=float, default=7200.0)
    parser.add_argument('--jobs', type=int, default=2)
    args = parser.parse_args()
    jobs = [(c, f, args.duration) for c, fs in FACTORS.items() for f in fs]
    print('| controller | f | mean_settle_time | unsettled_targets | p99_steer_rate | '
          'steer_viol | drive_viol |')
    print('|---|---|---|---|---|---|---|')
    t0 = time.perf_counter()
    with ProcessPoolExecutor(args.jobs) as ex:
        for k, (c, f, m) in enumerate(ex.map(run, jobs), 1):
            settle = m['mean_settle_time']
            settle = '—' if settle is None else f'{settle:.3f}'
            print(f'| {c} | {f:g} | {settle} | {m["unsettled_targets"]} | '
                  f'{m["p99_steer_rate"]:.2f} | {m["steer_rate_violations"]} | '
                  f'{m["drive_rate_violations"]} |', flush=True)
            print(f'settle_selection: {k} of {len(jobs)} runs, '
                  f'{time.perf_counter() - t0:.0f} s wall', file=sys.stderr, flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
