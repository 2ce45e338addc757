"""How much the paper controller's headline numbers depend on the values the paper leaves open.

Run: nice -n 10 ./run python benchmarks/sensitivity.py [--duration S] [--jobs N] [--json FILE]
                                                         [--runs FILE] [--partial]

The paper gives k_p, eta, r_0, a, b but not the friction k_nu, the scale d_max nor the speed
rho of its random targets.  This runs the paper controller on the 2 h random run (Care-O-bot 3,
a new target every 0.5 s) for every k_nu in {3, 4, 5, 6}, d_max in {0.5, 1, 2} m and rho in
{0.5, 1} m/s, five seeds each, and prints one markdown row per setting with mean ± spread
(half the range over the seeds) of:

- ``max_all``/``p99_all``: max and 99th percentile of |commanded steering rate| over all
  wheel samples (rad/s);
- ``max_worst``/``p99_worst``: the same over the worst wheel of each cycle (rad/s);
- ``min_r_IS``: the closest the controller's own ICM came to a singular point, in ellipse
  units (eq 17: 1 is the ellipse's edge, r_0 = 1.4 where repulsion starts);
- ``min_icm_d``: the closest the measured ICM came to a steering axis (m), from the wheel
  states (``min_icm_wheel_distance``);
- the settle metrics ``settled_fraction``, ``restricted_settle_time``,
  ``median_settle_time``, ``reference_settle_time`` and ``settle_ratio`` of the run (s; a
  median of None, fewer than half the targets settled, is left out of its mean).

``--runs FILE`` appends every finished run to FILE as one JSON line and skips the runs FILE
already holds, so an interrupted study resumes where it stopped; the runs go seed by seed,
so a study stopped early has every setting with its first seeds.  ``--partial`` prints the
table of what FILE holds without running anything.
"""

from __future__ import annotations

import argparse
from concurrent.futures import ProcessPoolExecutor, as_completed
import dataclasses
import itertools
import json
import sys
import time

import numpy as np

from cob_icm_controller.core.config import load_all
from cob_icm_controller.core.potential import ellipsoidal_distance
from cob_icm_controller.core.scenarios import make_scenario
from cob_icm_controller.core.sim import simulate

K_NU = (3.0, 4.0, 5.0, 6.0)
D_MAX = (0.5, 1.0, 2.0)
RHO = (0.5, 1.0)
SEEDS = (1, 2, 3, 4, 5)
SETTLE = ('settled_fraction', 'restricted_settle_time', 'median_settle_time',
          'reference_settle_time', 'settle_ratio')
COLUMNS = ('max_all', 'p99_all', 'max_worst', 'p99_worst', 'min_r_IS', 'min_icm_d')


def run_metrics(result) -> dict:
    """Return the study's quantities of one :func:`simulate` result."""
    log = result.log
    rates = np.abs(log.steer_rate_cmd)
    worst = rates.max(axis=1)
    gains = result.controller_config.gains
    r_is = ellipsoidal_distance(log.icm[:, 1:], result.model.singular_points(),
                                gains.a, gains.b)
    m = result.metrics
    row = {'max_all': float(rates.max()), 'p99_all': float(np.percentile(rates, 99)),
           'max_worst': float(worst.max()), 'p99_worst': float(np.percentile(worst, 99)),
           'min_r_IS': float(r_is.min()),
           'min_icm_d': (float(m['min_icm_wheel_distance'])
                         if m.get('min_icm_wheel_distance') is not None else float('nan'))}
    for name in SETTLE:
        row[name] = float('nan') if m.get(name) is None else float(m[name])
    return row


def configs(k_nu: float, d_max: float):
    """Return (base, controller, plant) of Care-O-bot 3 with k_nu and d_max replaced."""
    base, cc, pc, _ = load_all('cob3')
    base = dataclasses.replace(base, d_max=d_max)
    cc = dataclasses.replace(cc, gains=dataclasses.replace(cc.gains, k_nu=k_nu))
    return base, cc, pc


def job(args):
    """Simulate one (k_nu, d_max, rho, seed, duration); return its key and quantities."""
    k_nu, d_max, rho, seed, duration = args
    base, cc, pc = configs(k_nu, d_max)
    scenario = make_scenario('random', duration, seed)
    scenario.targets[:, 0] = rho
    result = simulate(scenario, 'paper', base=base, controller_config=cc, plant_config=pc)
    return (k_nu, d_max, rho, seed), run_metrics(result)


def summarise(rows: dict) -> list[dict]:
    """Group per-seed rows by (k_nu, d_max, rho): mean and half-range of every quantity."""
    groups: dict = {}
    for (k_nu, d_max, rho, seed), row in rows.items():
        groups.setdefault((k_nu, d_max, rho), []).append(row)
    table = []
    for key in sorted(groups):
        runs = groups[key]
        entry = {'k_nu': key[0], 'd_max': key[1], 'rho': key[2], 'seeds': len(runs)}
        for name in COLUMNS + SETTLE:
            values = np.array([r.get(name, np.nan) for r in runs], dtype=float)
            values = values[np.isfinite(values)]
            entry[name] = ((float(values.mean()), float(np.ptp(values) / 2), values.size)
                           if values.size else (float('nan'), float('nan'), 0))
        table.append(entry)
    return table


def markdown(table: list[dict], names=COLUMNS) -> str:
    """Return the summary as a markdown table, mean ± half-range.

    A cell averaged over fewer runs than its row's seeds (a median of None left out) says how
    many in brackets; a cell no run has is an em dash.
    """
    lines = ['| k_nu | d_max m | rho m/s | seeds | ' + ' | '.join(names) + ' |',
             '|---|---|---|---|' + '---|' * len(names)]
    for e in table:
        cells = []
        for n in names:
            mean, spread, count = e[n]
            digits = (4 if n in ('settled_fraction', 'restricted_settle_time') else
                      3 if n in ('min_icm_d', 'min_r_IS', 'settle_ratio', 'median_settle_time',
                                 'reference_settle_time') else 2)
            cell = f'{mean:.{digits}f} ± {spread:.{digits}f}' if count else '—'
            if 0 < count < e['seeds']:
                cell += f' ({count})'
            cells.append(cell)
        lines.append(f'| {e["k_nu"]:g} | {e["d_max"]:g} | {e["rho"]:g} | {e["seeds"]} | '
                     + ' | '.join(cells) + ' |')
    return '\n'.join(lines)


def read_runs(path: str) -> dict:
    """Return the runs a ``--runs`` file holds, keyed (k_nu, d_max, rho, seed, duration).

    A last line cut short by an interrupted write is skipped; that run is made again.
    """
    rows = {}
    try:
        with open(path, encoding='utf-8') as f:
            for line in f:
                try:
                    rec = json.loads(line)
                except json.JSONDecodeError:
                    continue
                key = (rec.pop('k_nu'), rec.pop('d_max'), rec.pop('rho'), rec.pop('seed'),
                       rec.pop('duration'))
                rows[key] = rec
    except FileNotFoundError:
        pass
    return rows


def main() -> int:
    """Run the grid in parallel and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--duration', type=float, default=7200.0, help='s per run')
    parser.add_argument('--jobs', type=int, default=2, help='parallel runs (default 2)')
    parser.add_argument('--seeds', type=int, default=len(SEEDS), help='seeds per setting')
    parser.add_argument('--json', metavar='FILE', help='also write every run as JSON')
    parser.add_argument('--runs', metavar='FILE',
                        help='append each finished run to FILE (JSON lines); skip those it holds')
    parser.add_argument('--partial', action='store_true',
                        help='print the table of the runs in --runs FILE and run nothing')
    args = parser.parse_args()
    if args.partial and not args.runs:
        parser.error('--partial needs --runs FILE')
    grid = [(k, d, r, s, args.duration) for k, d, r, s in
            itertools.product(K_NU, D_MAX, RHO, SEEDS[:args.seeds])]
    done = read_runs(args.runs) if args.runs else {}
    rows = {g[:4]: done[g] for g in grid if g in done}
    # seed by seed: a study stopped early has every setting with its first seeds
    todo = [] if args.partial else sorted((g for g in grid if g not in done),
                                          key=lambda g: (g[3], g[:3]))
    t0 = time.perf_counter()
    if todo:
        print(f'sensitivity: {len(rows)} of {len(grid)} runs already in {args.runs}, '
              f'{len(todo)} to run', file=sys.stderr, flush=True)
        with ProcessPoolExecutor(args.jobs) as ex:
            futures = [ex.submit(job, g) for g in todo]
            for future in as_completed(futures):
                key, row = future.result()
                rows[key] = row
                if args.runs:
                    with open(args.runs, 'a', encoding='utf-8') as f:
                        f.write(json.dumps({'k_nu': key[0], 'd_max': key[1], 'rho': key[2],
                                            'seed': key[3], 'duration': args.duration,
                                            **row}) + '\n')
                print(f'sensitivity: {len(rows)} of {len(grid)} runs, '
                      f'{time.perf_counter() - t0:.0f} s wall (k_nu {key[0]:g}, d_max '
                      f'{key[1]:g}, rho {key[2]:g}, seed {key[3]}: max {row["max_all"]:.2f} '
                      f'rad/s, min r_IS {row["min_r_IS"]:.3f}, settle ratio '
                      f'{row["settle_ratio"]:.2f})', file=sys.stderr, flush=True)
    if args.json:
        with open(args.json, 'w', encoding='utf-8') as f:
            json.dump([{'k_nu': k[0], 'd_max': k[1], 'rho': k[2], 'seed': k[3], **v}
                       for k, v in sorted(rows.items())], f, indent=1)
    if not rows:
        where = (f' in {args.runs} of {args.duration:g} s (the study without --partial '
                 'writes them there)') if args.partial else ''
        print(f'sensitivity: no runs to tabulate{where}', file=sys.stderr)
        return 1
    table = summarise(rows)
    print(markdown(table, COLUMNS))
    print()
    print(markdown(table, SETTLE))
    if len(rows) < len(grid):
        print(f'\nsensitivity: the table holds {len(rows)} of the {len(grid)} runs',
              file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
