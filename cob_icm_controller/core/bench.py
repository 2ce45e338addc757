"""``cob-icm bench``: every controller on every standard scenario, same plant, one table."""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor, as_completed
import os
import sys
import time

import numpy as np

from .config import load_all
from .metrics import target_settle_times
from .scenarios import STANDARD, make_scenario
from .sim import simulate

#: the controllers a bench runs unless told otherwise: tempo is left out, its planning
#: takes up to a third of a second in a cycle (no use at 20 Hz) and hours on the 2 h run
DEFAULT_CONTROLLERS = ('direct', 'paper', 'sphere')
COLUMNS = (('layout', '{}'), ('scenario', '{}'), ('controller', '{}'),
           ('steer_rate_violations', '{:d}'), ('drive_rate_violations', '{:d}'),
           ('max_steer_rate', '{:.2f}'), ('p99_steer_rate', '{:.2f}'),
           ('min_icm_wheel_distance', '{:.3f}'), ('max_slip', '{:.4f}'),
           ('rms_slip', '{:.4f}'), ('settled_fraction', '{:.3f}'),
           ('restricted_settle_time', '{:.3f}'), ('median_settle_time', '{:.3f}'),
           ('reference_settle_time', '{:.3f}'), ('reference_settled_fraction', '{:.3f}'),
           ('settle_ratio', '{:.2f}'), ('unsettled_targets', '{:d}'),
           ('mean_settle_time', '{:.3f}'), ('rms_twist_error', '{:.3f}'),
           ('plant_clipped_steps', '{:d}'), ('wall_time', '{:.1f}'))
HEADERS = {'steer_rate_violations': 'steer_viol', 'drive_rate_violations': 'drive_viol',
           'max_steer_rate': 'max_wS', 'p99_steer_rate': 'p99_wS',
           'min_icm_wheel_distance': 'min_icm_d', 'settled_fraction': 'settled',
           'restricted_settle_time': 'restr_s', 'median_settle_time': 'median_s',
           'reference_settle_time': 'ref_s', 'reference_settled_fraction': 'ref_settled',
           'settle_ratio': 'ratio', 'unsettled_targets': 'unsettled',
           'mean_settle_time': 'biased_mean_s', 'rms_twist_error': 'rms_err',
           'plant_clipped_steps': 'clipped', 'wall_time': 'wall_s'}


def _job(job):
    layout, scenario_name, controller, duration, seed = job
    base, ctrl_cfg, plant_cfg, params = load_all(layout)
    scenario = make_scenario(scenario_name, duration, seed)
    result = simulate(scenario, controller, base=base, controller_config=ctrl_cfg,
                      plant_config=plant_cfg, rate_hz=float(params.get('rate_hz', 20.0)))
    metrics = dict(result.metrics)
    metrics['layout'] = layout
    log = result.log
    dt = float(log.t[1] - log.t[0]) if len(log.t) > 1 else 1.0 / float(params.get('rate_hz', 20))
    settle = target_settle_times(result.model, t_actual=log.t + dt,
                                 steer_angle=log.steer_angle, steer_rate=log.steer_rate,
                                 drive_rate=log.drive_rate, target_limited=log.target_limited,
                                 target_index=log.target_index, target_times=scenario.times)
    return metrics, settle


def pair_with_paper(rows: list[dict], settles: list) -> None:
    """Add the like-with-like settle comparison against ``paper`` to each other row.

    ``mean_settle_time`` averages over the targets a controller settled, so a controller
    that settles more (and harder) targets can show a longer mean.  Over the targets both
    it and ``paper`` settled in the same run: ``paired_settle_ratio`` = its mean settle
    time there / paper's, ``paired_settle_targets`` = how many such targets there were,
    ``paired_settle_time`` and ``paired_settle_time_paper`` the two means.
    """
    paper = {(r['layout'], r['scenario']): s for r, s in zip(rows, settles)
             if r['controller'] == 'paper'}
    for row, mine in zip(rows, settles):
        ref = paper.get((row['layout'], row['scenario']))
        if ref is None or row['controller'] == 'paper' or len(ref) != len(mine):
            continue
        both = np.isfinite(ref) & np.isfinite(mine)
        row['paired_settle_targets'] = int(both.sum())
        if both.any():
            row['paired_settle_time'] = float(mine[both].mean())
            row['paired_settle_time_paper'] = float(ref[both].mean())
            row['paired_settle_ratio'] = (row['paired_settle_time']
                                          / row['paired_settle_time_paper']
                                          if row['paired_settle_time_paper'] > 0 else None)


def run_bench(layouts=('cob3',), scenarios=STANDARD, controllers=None,
              random_duration: float = 7200.0, seed: int = 1, jobs: int | None = None,
              progress: bool = True) -> list[dict]:
    """Run the grid and return one metrics dict per (layout, scenario, controller)."""
    controllers = tuple(controllers or DEFAULT_CONTROLLERS)
    grid = [(layout, s, c, random_duration if s == 'random' else None, seed)
            for layout in layouts for s in scenarios for c in controllers]
    for layout in layouts:
        load_all(layout)                         # fail early on a bad layout name
    jobs = jobs or min(len(grid), os.cpu_count() or 1)
    results = [None] * len(grid)
    settles = [None] * len(grid)
    t0 = time.perf_counter()
    # the long random runs first, so that both cores stay busy to the end
    order = sorted(range(len(grid)), key=lambda i: not grid[i][1].startswith('random'))
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        futures = {pool.submit(_job, grid[i]): i for i in order}
        done = 0
        for future in as_completed(futures):
            i = futures[future]
            results[i], settles[i] = future.result()
            done += 1
            if progress:
                print(f'\rbench: {done}/{len(grid)} runs, {time.perf_counter() - t0:5.0f} s',
                      end='' if sys.stderr.isatty() else '\n', file=sys.stderr, flush=True)
    if progress and sys.stderr.isatty():
        print(file=sys.stderr)
    pair_with_paper(results, settles)
    return results


def format_table(rows: list[dict]) -> str:
    """Return the results as an aligned plain-text table (Markdown-compatible)."""
    names = [name for name, _ in COLUMNS]
    cells = [[HEADERS.get(n, n) for n in names]]
    for row in rows:
        line = []
        for name, fmt in COLUMNS:
            value = row.get(name)
            line.append('—' if value is None else fmt.format(value))
        cells.append(line)
    widths = [max(len(r[i]) for r in cells) for i in range(len(names))]
    out = []
    for k, r in enumerate(cells):
        out.append('| ' + ' | '.join(c.ljust(w) for c, w in zip(r, widths)) + ' |')
        if k == 0:
            out.append('|' + '|'.join('-' * (w + 2) for w in widths) + '|')
    return '\n'.join(out)
