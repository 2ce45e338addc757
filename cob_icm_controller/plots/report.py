"""``cob-icm report RUN_OR_BAG -o DIR``: one self-contained HTML page of a run.

RUN_OR_BAG is one of

- a recorded bag (an ``.mcap`` file or a bag directory, e.g. one ``cob-icm demo --out``
  wrote, or the run directory holding it);
- a directory ``cob-icm sim --plot DIR`` wrote (it holds ``run.npz`` and ``run.json``);
- a scenario, ``NAME`` or ``NAME:CONTROLLER[,CONTROLLER...]`` (``fig8``, ``random:paper``):
  simulated here with every controller named (default paper, direct, sphere), their
  figures side by side.  ``--set NAME=VALUE`` changes a parameter of the base, the gains or
  the plant (``d_max=0.2``, ``k_nu=3``, ``v_max=9.42``, ``delay=0.02``).

The page (``DIR/report.html``) embeds every figure as base64 PNG, the metric tables and the
command that made it; the PNGs are also left in ``DIR``.
"""

from __future__ import annotations

import argparse
import base64
import dataclasses
import html
import json
import math
from pathlib import Path
import shlex
import sys

import numpy as np

from ..errors import CobIcmError

DEFAULT_CONTROLLERS = ('paper', 'direct', 'sphere')

#: a line under each figure: what it shows and how to read it
CAPTIONS = {
    'fig7a_potential_cartesian.png': 'Repulsive + attractive potential over the ICM position '
                                     'in the robot frame; dark blue low, dark red high.',
    'fig7b_potential_plane.png': 'The same field in the (φ, θ) plane: the eight singular '
                                 'points of eq 13 and the goal (π/2, 2π/7).',
    'fig8a_icm_path.png': 'The controller\'s ICM path through the targets a, b, c, ...; '
                          'it should bend round the ellipses.',
    'fig8b_setpoints.png': 'Set points (blue) and controlled values (black dashed) of ρ, φ, θ; '
                           'grey spans: ICM inside a repulsive region.',
    'fig8c_error_force_velocity.png': 'Control error, force and ICM velocity for φ (red) and '
                                      'θ (green); grey: under repulsive influence.',
    'steer_rates.png': 'Commanded steering rate of each wheel against the motor limit.',
    'fig9a_icm_configurations.png': 'Where the ICM spent the run (cycles per bin, log '
                                    'colour): it should stay out of the black influence '
                                    'regions.',
    'fig9b_steer_rate_histogram.png': 'How often each steering rate was commanded (log '
                                      'scale); the dashed line is the motor limit.',
    'fig8a_compare.png': 'Fig. 8a for each controller on the same targets (direct: its '
                         'measured ICM, it has none of its own).',
    'fig9a_compare.png': 'Fig. 9a for each controller on the same targets.',
    'fig9b_compare.png': 'Fig. 9b for each controller on the same targets.',
}


class ReportError(CobIcmError):
    """A user-facing failure: one line."""


# ----------------------------------------------------------------------- quantities
def figure_metrics(model, gains, t, icm, steer_rate_cmd, measured=None) -> dict:
    """Return the quantities every report shows, from the arrays the figures draw.

    Steering rates over all samples and over the worst wheel of each cycle; the closest
    the controller's ICM came to a singular point (r_IS, eq 17, ellipse units); the closest
    the measured ICM came to a steering axis (m), while the base moved.
    """
    from ..core.icm import icm_to_twist
    from .data import influence
    rates = np.abs(np.asarray(steer_rate_cmd, dtype=float))
    worst = rates.max(axis=1)
    icm = np.asarray(icm, dtype=float)
    out = {'duration_s': float(t[-1] - t[0]) if len(t) > 1 else 0.0, 'cycles': int(len(t)),
           'max_steer_rate': float(rates.max()),
           'p99_steer_rate': float(np.percentile(rates, 99)),
           'max_steer_rate_worst_wheel': float(worst.max()),
           'p99_steer_rate_worst_wheel': float(np.percentile(worst, 99)),
           'min_r_IS_controller': float(influence(icm[:, 1:], model, gains).min())}
    if measured is not None:
        ok = np.isfinite(measured[:, 1]) & np.isfinite(measured[:, 2])
        if ok.any():
            m = measured[ok]
            twist = icm_to_twist(m[:, 0], m[:, 1], m[:, 2], model.d_max)
            out['min_icm_axis_distance_measured'] = float(
                model.icm_axis_distance(twist).min())
    return out


# ----------------------------------------------------------------------- sources
def _is_bag(path: Path) -> bool:
    return (path.is_file() and path.suffix == '.mcap') or \
        (path.is_dir() and ((path / 'metadata.yaml').is_file() or any(path.glob('*.mcap'))))


def classify(spec: str) -> tuple[str, object]:
    """Return ('bag', path), ('sim_dir', path) or ('scenario', (name, controllers))."""
    from ..core.controllers import CONTROLLERS
    from ..core.scenarios import SCENARIOS
    path = Path(spec)
    if path.exists():
        if path.is_dir() and (path / 'run.json').is_file() and (path / 'run.npz').is_file():
            return 'sim_dir', path
        if _is_bag(path):
            return 'bag', path
        if path.is_dir():
            bags = [p for p in sorted(path.iterdir()) if _is_bag(p)]
            if len(bags) == 1:
                return 'bag', bags[0]
        raise ReportError(f"'{spec}' is neither a bag, nor a directory of 'cob-icm sim "
                          "--plot', nor one holding a single bag")
    name, _, ctrls = spec.partition(':')
    if name not in SCENARIOS:
        raise ReportError(f"'{spec}' is no file, and no scenario (choose from "
                          f"{', '.join(sorted(SCENARIOS))}, optionally :controller,...)")
    controllers = tuple(c for c in ctrls.split(',') if c) or DEFAULT_CONTROLLERS
    bad = [c for c in controllers if c not in CONTROLLERS]
    if bad:
        raise ReportError(f"unknown controller {', '.join(bad)}; choose from "
                          f"{', '.join(sorted(CONTROLLERS))}")
    return 'scenario', (name, controllers)


def apply_settings(settings: list[str], base, cc, pc):
    """Return (base, controller config, plant config) with NAME=VALUE settings applied."""
    for item in settings:
        name, sep, text = item.partition('=')
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if not sep or not math.isfinite(value):
            raise ReportError(f"--set {item!r}: expected NAME=NUMBER")
        base_fields = {f.name for f in dataclasses.fields(base)}
        gain_fields = {f.name for f in dataclasses.fields(cc.gains)}
        sphere_fields = {f'sphere_{f.name}' for f in dataclasses.fields(cc.sphere)}
        if name in gain_fields:
            cc = dataclasses.replace(cc, gains=dataclasses.replace(cc.gains, **{name: value}))
        elif name in sphere_fields:
            cc = dataclasses.replace(cc, sphere=dataclasses.replace(
                cc.sphere, **{name[len('sphere_'):]: value}))
        elif name in ('rho_gain', 'rho_accel_max'):
            cc = dataclasses.replace(cc, **{name: value})
        elif name in base_fields and isinstance(getattr(base, name), float):
            base = dataclasses.replace(base, **{name: value})
        elif name in {f.name for f in dataclasses.fields(pc)}:
            pc = dataclasses.replace(pc, **{name: value})
        else:
            raise ReportError(f'--set {name}: not a parameter of the base, the gains or the '
                              'plant')
    return base, cc, pc


# ----------------------------------------------------------------------- sections
def _sim_section(result, out: Path, measured: bool, settings=()) -> dict:
    """Plot one sim result into ``out``; return its section of the page."""
    from .data import measured_icm
    from .figures import plot_sim, sim_arrays, sim_label
    label = ', '.join([sim_label(result), *settings])
    files = plot_sim(result, out, measured=measured, save_run=False, label=label)
    a = sim_arrays(result)
    actual = measured_icm(result.model, a['steer_angle'], a['steer_rate'], a['drive_rate'])
    quantities = figure_metrics(result.model, result.controller_config.gains, a['t'],
                                a['icm'], a['steer_rate_cmd'], actual)
    if result.metrics['controller'] == 'direct':
        # direct has no ICM trajectory: its icm is the commanded target, not a path
        quantities['min_r_IS_controller'] = None
    return {'title': result.metrics['controller'], 'figures': files,
            'metrics': {**quantities, **result.metrics}}


_WHICH = {'icm': 'controller ICM', 'measured': 'measured ICM'}


def _comparison(results, out: Path, settings=()) -> list[Path]:
    """Write the side-by-side figures of several sim results of one scenario."""
    title = ', '.join([results[0].scenario.name, *settings])
    import matplotlib.pyplot as plt

    from . import figures as F
    from .data import figure_names, measured_icm
    files = []
    n = len(results)
    duration = results[0].scenario.duration
    long = 'fig9a_icm_configurations.png' in figure_names(duration)
    runs = []
    for r in results:
        a = F.sim_arrays(r)
        a['measured'] = measured_icm(r.model, a['steer_angle'], a['steer_rate'],
                                     a['drive_rate'])
        runs.append(a)
    if not long:
        fig, axes = plt.subplots(1, n, figsize=(5.2 * n, 3.6), squeeze=False)
        for ax, r, a in zip(axes[0], results, runs):
            key = 'measured' if r.metrics['controller'] == 'direct' else 'icm'
            F.draw_fig8a(ax, r.model, r.controller_config.gains, a, path_key=key)
            ax.set_title(f'{r.metrics["controller"]}: {_WHICH[key]}')
            if ax is not axes[0][0]:
                ax.set_ylabel('')
        fig.suptitle(f'Fig. 8a side by side — {title}', y=1.06)
        files.append(F._save(fig, out / 'fig8a_compare.png'))
        return files
    fig, axes = plt.subplots(1, n, figsize=(5.2 * n, 3.6), squeeze=False)
    keys = ['measured' if r.metrics['controller'] == 'direct' else 'icm' for r in results]
    vmax = max(F.fig9a_peak(a[key]) for a, key in zip(runs, keys))
    image = None
    for ax, r, a, key in zip(axes[0], results, runs, keys):
        count, drawn = F.draw_fig9a(ax, r.model, r.controller_config.gains, a[key],
                                    colorbar=False, vmax=vmax)
        image = drawn or image
        ax.set_title(f'{r.metrics["controller"]}: {_WHICH[key]}, {count} cycles')
        if ax is not axes[0][0]:
            ax.set_ylabel('')
    if image is not None:       # one colour scale for all panels
        fig.colorbar(image, ax=list(axes[0]), label='cycles per 2° × 2° bin', pad=0.01)
    fig.suptitle(f'Fig. 9a side by side — {title}', y=1.06)
    files.append(F._save(fig, out / 'fig9a_compare.png'))
    fig, axes = plt.subplots(1, n, figsize=(5.2 * n, 3.4), squeeze=False, sharey=True)
    for ax, r, a in zip(axes[0], results, runs):
        F.draw_fig9b(ax, r.model, a['steer_rate_cmd'])
        ax.set_title(r.metrics['controller'])
        if ax is not axes[0][0]:
            ax.set_ylabel('')
    axes[0][0].plot([], [], color='tab:red', ls='--',
                    label=f'limit {results[0].model.config.max_steer_rate:g} rad/s')
    axes[0][0].legend(fontsize=7, loc='upper right')
    fig.suptitle(f'Fig. 9b side by side — {title}', y=1.06)
    files.append(F._save(fig, out / 'fig9b_compare.png'))
    return files


def build(spec: str, out_dir, *, duration=None, seed=None, config=None,
          settings=(), namespace=None, measured=False, progress=False) -> dict:
    """Make the figures and tables of ``spec`` in ``out_dir``; return the page's content."""
    out = Path(out_dir)
    kind, what = classify(spec)
    page = {'kind': kind, 'source': spec, 'sections': [], 'comparison': []}
    if kind == 'scenario':
        from ..core.base import ConfigError
        from ..core.config import load_all, number
        from ..core.scenarios import make_scenario
        from ..core.sim import simulate
        name, controllers = what
        try:
            base, cc, pc, params = load_all(config)
            base, cc, pc = apply_settings(list(settings), base, cc, pc)
            scenario = make_scenario(name, duration, seed)
            rate = number(params, 'rate_hz', 20.0)
            results = [simulate(scenario, c, base=base, controller_config=cc,
                                plant_config=pc, rate_hz=rate, progress=progress)
                       for c in controllers]
        except (ConfigError, ValueError, TypeError) as exc:
            raise ReportError(str(exc)) from None
        for r in results:
            page['sections'].append(_sim_section(r, out / r.metrics['controller'], measured,
                                                 settings))
        if len(results) > 1:
            page['comparison'] = _comparison(results, out, settings)
        page['title'] = ', '.join([f'{name}: {", ".join(controllers)}', *settings])
    elif kind == 'sim_dir':
        page['sections'].append(_sim_dir_section(what, out / 'figures', measured))
        page['title'] = page['sections'][0]['title']
    else:
        from ..bag.schema import BagError
        from .bag import bag_arrays
        from .figures import plot_run
        try:
            a = bag_arrays(what, config=config, namespace=namespace)
        except BagError as exc:
            raise ReportError(str(exc)) from None
        files = plot_run(out / 'figures', a['model'], a['gains'], t=a['t'],
                         target=a['target'], icm=a['icm'], steer_rate_cmd=a['steer_rate_cmd'],
                         actual=a['measured'], title=a['label'], measured=measured)
        page['sections'].append({
            'title': a['label'], 'figures': files,
            'metrics': figure_metrics(a['model'], a['gains'], a['t'], a['icm'],
                                      a['steer_rate_cmd'], a['measured'])})
        page['title'] = f'bag {a["label"]}'
    return page


def _sim_dir_section(path: Path, out: Path, measured: bool) -> dict:
    """Re-draw a ``sim --plot`` directory's run from its run.npz and run.json."""
    from ..core.base import BaseConfig, BaseModel, ConfigError
    from ..core.potential import PotentialGains
    from .figures import plot_run
    try:
        meta = json.loads((path / 'run.json').read_text(encoding='utf-8'))
        with np.load(path / 'run.npz') as npz:
            arrays = {k: npz[k] for k in ('t', 'target', 'icm', 'steer_rate_cmd', 'measured',
                                           'error', 'force', 'velocity')}
        model = BaseModel(BaseConfig(**meta['base']))
        gains = PotentialGains(**meta['gains'])
    except (OSError, ValueError, KeyError, TypeError, ConfigError) as exc:
        raise ReportError(f'{path}: not a readable sim run ({exc})') from None
    arrays = {k: np.asarray(v, dtype=float) for k, v in arrays.items()}
    actual = arrays['measured']
    controller = meta.get('metrics', {}).get('controller')
    paper = controller == 'paper'       # only it logs eq 18-19's values; see plot_sim
    files = plot_run(out, model, gains, t=arrays['t'], target=arrays['target'],
                     icm=arrays['icm'], steer_rate_cmd=arrays['steer_rate_cmd'], actual=actual,
                     error=arrays['error'] if paper else None,
                     force=arrays['force'] if paper else None,
                     velocity=arrays['velocity'] if paper else None,
                     title=meta.get('label', path.name),
                     measured=measured or controller == 'direct',
                     force_source='the controller (eq 18 + eq 19)' if paper else None)
    quantities = figure_metrics(model, gains, arrays['t'], arrays['icm'],
                                arrays['steer_rate_cmd'], actual)
    return {'title': meta.get('label', path.name), 'figures': files,
            'metrics': {**quantities, **meta.get('metrics', {})}}


# ----------------------------------------------------------------------- HTML
def _value(v) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return '—'
    if isinstance(v, float):
        return f'{v:.4g}'
    if isinstance(v, (list, tuple)):
        return ', '.join(map(str, v)) or '—'
    return str(v)


def _img(path: Path) -> str:
    data = base64.b64encode(Path(path).read_bytes()).decode('ascii')
    caption = CAPTIONS.get(Path(path).name, '')
    return (f'<figure><img alt="{html.escape(Path(path).name)}" '
            f'src="data:image/png;base64,{data}"><figcaption><code>'
            f'{html.escape(Path(path).name)}</code> {html.escape(caption)}</figcaption>'
            '</figure>')


def render(page: dict, command: str) -> str:
    """Return the HTML of a page built by :func:`build`."""
    sections = page['sections']
    keys: list[str] = []
    for s in sections:
        keys += [k for k in s['metrics'] if k not in keys]
    head = ''.join(f'<th>{html.escape(s["title"])}</th>' for s in sections)
    rows = ''.join(f'<tr><th>{html.escape(k)}</th>'
                   + ''.join(f'<td>{html.escape(_value(s["metrics"].get(k)))}</td>'
                             for s in sections) + '</tr>' for k in keys)
    parts = [
        '<!DOCTYPE html>', '<html lang="en"><head><meta charset="utf-8">',
        f'<title>cob-icm report: {html.escape(page["title"])}</title>',
        '<style>body{font-family:sans-serif;max-width:1200px;margin:auto;padding:1em}'
        'table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:2px 8px;'
        'text-align:right}th{text-align:left}img{max-width:100%}'
        'figure{display:inline-block;margin:0.5em;vertical-align:top;max-width:48%}'
        'figure.wide{max-width:100%}figcaption{font-size:90%}</style></head><body>',
        f'<h1>cob-icm report: {html.escape(page["title"])}</h1>',
        f'<p>Made by <code>{html.escape(command)}</code> from {html.escape(page["kind"])} '
        f'<code>{html.escape(str(page["source"]))}</code>.</p>',
        '<h2>Metrics</h2>', f'<table id="metrics"><tr><th>metric</th>{head}</tr>{rows}'
        '</table>',
        '<p>Steering rates in rad/s (commanded; all wheel samples and the worst wheel of '
        'each cycle); <code>min_r_IS_controller</code> in ellipse units of eq 17 (1: the '
        'ellipse, r_0: where repulsion starts), from the controller\'s own ICM (none for '
        '<code>direct</code>, which commands the target twist straight); distances '
        'in m, from the measured wheel states.</p>']
    if page['comparison']:
        parts.append('<h2>Side by side</h2>')
        parts += [_img(p).replace('<figure>', '<figure class="wide">')
                  for p in page['comparison']]
    for s in sections:
        parts.append(f'<h2>Figures: {html.escape(s["title"])}</h2>')
        parts += [_img(p) for p in s['figures']]
    parts.append('</body></html>')
    return '\n'.join(parts) + '\n'


def write_report(spec: str, out_dir, command: str | None = None, **kwargs) -> Path:
    """Build and write ``out_dir/report.html``; return its path."""
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ReportError(f"output path '{out}' exists and is not a directory")
    page = build(spec, out, **kwargs)
    out.mkdir(parents=True, exist_ok=True)
    command = command or shlex.join(['cob-icm', 'report', spec, '-o', str(out)])
    path = out / 'report.html'
    path.write_text(render(page, command), encoding='utf-8')
    return path


# ----------------------------------------------------------------------- CLI
def cmd_report(args) -> int:
    """``cob-icm report``: write the page, print its path."""
    words = ['cob-icm', 'report', args.run, '-o', args.output]
    for flag, value in (('--duration', args.duration), ('--seed', args.seed),
                        ('--config', args.config), ('--namespace', args.namespace)):
        if value is not None:
            words += [flag, f'{value:g}' if isinstance(value, float) else str(value)]
    for item in args.set or []:
        words += ['--set', item]
    if args.measured:
        words.append('--measured')
    command = shlex.join(words)
    try:
        path = write_report(args.run, args.output, command=command, duration=args.duration,
                            seed=args.seed, config=args.config, settings=args.set or [],
                            namespace=args.namespace, measured=args.measured, progress=True)
    except (ReportError, OSError) as exc:
        print(f'cob-icm report: error: {str(exc).splitlines()[0]}', file=sys.stderr)
        return 1
    print(path)
    return 0


def add_parser(sub) -> None:
    """Register ``report`` on the ``cob-icm`` subparsers."""
    p = sub.add_parser('report', help='one self-contained HTML page of a bag, a sim --plot '
                       'directory or a scenario (figures, metric tables, command)',
                       description=__doc__.split('\n\n', 1)[1].split('\n\nThe page')[0])
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.add_argument('run', metavar='RUN_OR_BAG',
                   help='bag, sim --plot directory, or SCENARIO[:CONTROLLER,...]')
    p.add_argument('-o', '--output', required=True, metavar='DIR',
                   help='directory for report.html and its PNGs')
    p.add_argument('--duration', type=float, default=None, help='s (scenario only)')
    p.add_argument('--seed', type=int, default=None, help='random scenarios (scenario only)')
    p.add_argument('--set', action='append', metavar='NAME=VALUE',
                   help='change a base, gain or plant parameter (scenario only; repeatable)')
    p.add_argument('--config', default=None, help='parameter file or layout name')
    p.add_argument('--namespace', default=None, help='the run\'s namespace in a bag')
    p.add_argument('--measured', action='store_true',
                   help='also draw the measured ICM (default: the controller\'s only)')
    p.set_defaults(func=cmd_report)
