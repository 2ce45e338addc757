"""The paper's figures (Fig. 7a-9b) drawn with matplotlib from a run's arrays.

What each figure draws comes from :mod:`cob_icm_controller.plots.data`; this module only
draws it.  The controller's own ICM is the default path; the measured one (from the wheel
states, not drawn while the base is at rest) is optional.
"""

from __future__ import annotations

from dataclasses import asdict
import json
from pathlib import Path

import matplotlib

matplotlib.use('Agg')
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Ellipse, Patch  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..core.base import BaseModel  # noqa: E402
from ..core.potential import PotentialGains  # noqa: E402
from . import data  # noqa: E402

DPI = 90
PHI_TICKS = ([-np.pi, -np.pi / 2, 0, np.pi / 2, np.pi], ['-π', '-π/2', '0', 'π/2', 'π'])
THETA_TICKS = ([-np.pi / 2, -np.pi / 4, 0, np.pi / 4, np.pi / 2],
               ['-π/2', '-π/4', '0', 'π/4', 'π/2'])
SET_POINT = dict(color='tab:blue', lw=1.6)
CONTROLLED = dict(color='k', ls='--', lw=1.2)
MEASURED = dict(color='0.55', lw=0.8)
SPAN = dict(color='0.85', lw=0)


def wheel_names(model: BaseModel) -> list[str]:
    """Return a short name per wheel: the steer joint's first word ('fl', 'bl', ...)."""
    names = [j.split('_')[0] for j in model.config.steer_joints]
    return names if len(set(names)) == len(names) else list(model.config.steer_joints)


def _save(fig, path: Path) -> Path:
    fig.savefig(path, dpi=DPI, bbox_inches='tight')
    plt.close(fig)
    return path


def draw_plane(ax, model: BaseModel, gains: PotentialGains, *, fill: bool = True) -> None:
    """Draw the singular points (eq 13), their ellipses (r_IS = 1) and influence (r_0)."""
    for phi, theta in model.singular_points():
        for shift in (-2 * np.pi, 0.0, 2 * np.pi):
            ax.add_patch(Ellipse((phi + shift, theta), 2 * gains.r_0 * gains.a,
                                 2 * gains.r_0 * gains.b, fill=False, color='k', lw=0.8))
            if fill:
                ax.add_patch(Ellipse((phi + shift, theta), 2 * gains.a, 2 * gains.b,
                                     color='tab:red', alpha=0.3, lw=0))
        ax.plot(phi, theta, 'x', color='tab:red', ms=5)
    ax.set_xlim(-np.pi, np.pi)
    ax.set_ylim(-np.pi / 2, np.pi / 2)
    ax.set_xticks(*PHI_TICKS)
    ax.set_yticks(*THETA_TICKS)
    ax.set_xlabel('φ_ICM [rad]')
    ax.set_ylabel('θ_ICM [rad]')


def plane_legend_handles(fill: bool = True) -> list:
    """Return legend entries for what :func:`draw_plane` draws."""
    handles = [Line2D([], [], marker='x', ls='', color='tab:red', label='singular point (eq 13)'),
               Patch(fill=False, edgecolor='k', label='influence region r_IS = r_0')]
    if fill:
        handles.insert(1, Patch(color='tab:red', alpha=0.3, label='ellipse r_IS = 1'))
    return handles


def _below_legend(fig, ax, handles, ncol: int = 3) -> None:
    """Put a legend under the axes, away from the plane's singular regions."""
    ax.legend(handles=handles, loc='upper center', bbox_to_anchor=(0.5, -0.17), ncol=ncol,
              fontsize=8, frameon=False)


def draw_path(ax, phi, theta, **kw) -> int:
    """Draw a (phi, theta) path as its :func:`data.path_segments`; return the count."""
    segments = data.path_segments(phi, theta)
    for seg in segments:
        ax.plot(seg[:, 0], seg[:, 1], **kw)
    return len(segments)


def fig7a(path: Path, model: BaseModel, gains: PotentialGains, extent: float = 1.5) -> Path:
    """Fig. 7a: the repulsive and attractive potential over the ICM's Cartesian position.

    Each point (x, y) is the ICM of left turns (omega > 0) about it; the field of right
    turns is the same under the antipodal map, which eq 13 and eq 17 respect.
    """
    xs = np.linspace(-extent, extent, 301)
    x, y = np.meshgrid(xs, xs)
    phi, theta = data.cartesian_to_plane(x, y, model.d_max)
    u = data.total_potential(np.stack([phi, theta], -1), model, gains)
    fig, ax = plt.subplots(figsize=(6, 5))
    im = ax.pcolormesh(x, y, np.log10(1.0 + u), shading='auto', cmap='turbo')
    fig.colorbar(im, ax=ax, label='log10(1 + U) [U in rad²/s²]')
    ax.plot(model.x, model.y, 'wo', ms=5, mec='k', label='steering axes')
    g_phi, g_theta = data.FIG7_GOAL
    r = model.d_max / np.tan(g_theta)
    ax.plot(-r * np.sin(g_phi), r * np.cos(g_phi), 'w*', ms=12, mec='k',
            label='goal (π/2, 2π/7)')
    ax.set_aspect('equal')
    ax.set_xlabel('x_ICM [m]')
    ax.set_ylabel('y_ICM [m]')
    ax.legend(loc='upper center', bbox_to_anchor=(0.5, -0.12), ncol=2, fontsize=8,
              frameon=False)
    ax.set_title('Fig. 7a: potential over the Cartesian ICM (left turns, ω > 0)')
    return _save(fig, path)


def fig7b(path: Path, model: BaseModel, gains: PotentialGains) -> Path:
    """Fig. 7b: the repulsive and attractive potential in the (phi, theta) plane."""
    pg, tg = data.plane_grid()
    u = data.total_potential(np.stack([pg, tg], -1), model, gains)
    fig, ax = plt.subplots(figsize=(7, 4.4))
    im = ax.pcolormesh(pg, tg, np.log10(1.0 + u), shading='auto', cmap='turbo')
    fig.colorbar(im, ax=ax, label='log10(1 + U) [U in rad²/s²]')
    draw_plane(ax, model, gains, fill=False)
    ax.plot(*data.FIG7_GOAL, 'w*', ms=12, mec='k')
    handles = plane_legend_handles(fill=False) + [
        Line2D([], [], marker='*', ls='', color='w', mec='k', ms=10, label='goal (π/2, 2π/7)')]
    _below_legend(fig, ax, handles)
    ax.set_title('Fig. 7b: potential in the (φ, θ) plane, repulsive + attractive')
    return _save(fig, path)


def fig8a(path: Path, model: BaseModel, gains: PotentialGains, run: dict, label: str,
          measured: bool = False) -> Path:
    """Fig. 8a: the ICM path in the (phi, theta) plane with the targets a, b, c, ..."""
    fig, ax = plt.subplots(figsize=(7, 4.6))
    draw_fig8a(ax, model, gains, run, measured)
    handles = plane_legend_handles()
    if data.path_length(run['icm'][:, 1], run['icm'][:, 2]) > 0:
        handles.append(Line2D([], [], color='tab:blue', lw=1.5, label='controller ICM'))
    if measured and run.get('measured') is not None:
        handles.append(Line2D([], [], **{**MEASURED, 'ls': '--'}, label='measured ICM'))
    handles.append(Line2D([], [], marker='o', ls='', color='tab:red', label='target'))
    _below_legend(fig, ax, handles)
    ax.set_title(f'Fig. 8a: ICM path in the (φ, θ) plane — {label}')
    return _save(fig, path)


def draw_fig8a(ax, model, gains, run: dict, measured: bool = False, path_key: str = 'icm'):
    """Draw Fig. 8a's content on ``ax``."""
    draw_plane(ax, model, gains)
    icm = run[path_key]
    draw_path(ax, icm[:, 1], icm[:, 2], color='tab:blue', lw=1.5)
    if measured and run.get('measured') is not None:
        m = run['measured']
        draw_path(ax, m[:, 1], m[:, 2], **{**MEASURED, 'ls': '--'})
    for mark in data.target_marks(run['t'], run['target']):
        ax.plot(mark.phi, mark.theta, 'o', color='tab:red', ms=5)
        # labels stay inside the axes: left of a mark near phi = pi, below one near the top;
        # a white box keeps a label readable where the path runs through it
        dx = -6 if mark.phi > 2.4 else 5
        dy = -12 if mark.theta > 1.2 else 4
        ax.annotate(mark.label, (mark.phi, mark.theta), textcoords='offset points',
                    xytext=(dx, dy), ha='right' if dx < 0 else 'left', color='tab:red',
                    fontsize=10, fontweight='bold', zorder=5,
                    bbox=dict(boxstyle='round,pad=0.1', fc='white', ec='none', alpha=0.85))


def _shade(ax, spans) -> None:
    for start, end in spans:
        ax.axvspan(start, end, **SPAN)


def _time_series(ax, t, values, wrap: bool = False, **kw) -> None:
    """Plot a time series, broken at NaN and, for an angle, where it wraps past +-pi."""
    values = np.asarray(values, dtype=float)
    if wrap:
        values = values.copy()
        jumps = np.flatnonzero(np.abs(np.diff(values)) > np.pi) + 1
        values = np.insert(values, jumps, np.nan)
        t = np.insert(np.asarray(t, dtype=float), jumps, np.nan)
    ax.plot(t, values, **kw)


def fig8b(path: Path, model: BaseModel, gains: PotentialGains, run: dict, label: str,
          measured: bool = False) -> Path:
    """Fig. 8b: set points (blue solid) and controlled values (black dashed) of rho, phi, theta."""
    t = run['t']
    fig, axes = plt.subplots(3, 1, figsize=(7, 6), sharex=True)
    shaded = data.influence_spans(t, run['icm'][:, 1:], model, gains)
    lines = data.target_lines(t, run['target'])
    for i, (ax, name, unit) in enumerate(zip(axes, ('ρ', 'φ', 'θ'), ('m/s', 'rad', 'rad'))):
        _shade(ax, shaded)
        for start, end, value in lines:
            ax.hlines(value[i], start, end, **SET_POINT)
        _time_series(ax, t, run['icm'][:, i], wrap=i == 1, **CONTROLLED)
        if measured and run.get('measured') is not None:
            _time_series(ax, t, run['measured'][:, i], wrap=i == 1, **MEASURED)
        ax.set_ylabel(f'{name}_ICM [{unit}]')
        ax.grid(alpha=0.3)
    axes[1].set_ylim(-np.pi - 0.2, np.pi + 0.2)
    axes[2].set_ylim(-np.pi / 2 - 0.1, np.pi / 2 + 0.1)
    axes[-1].set_xlabel('t [s]')
    handles = [Line2D([], [], **SET_POINT, label='set point'),
               Line2D([], [], **CONTROLLED, label='controlled'),
               Patch(**SPAN, label='under repulsive influence')]
    if measured and run.get('measured') is not None:
        handles.insert(2, Line2D([], [], **MEASURED, label='measured'))
    axes[-1].legend(handles=handles, loc='upper center', bbox_to_anchor=(0.5, -0.35),
                    ncol=4, fontsize=8, frameon=False)
    axes[0].set_title(f'Fig. 8b: set points and controlled values — {label}')
    return _save(fig, path)


def fig8c(path: Path, model: BaseModel, gains: PotentialGains, run: dict, label: str) -> Path:
    """Fig. 8c: control error, force and velocity of phi (red dotted) and theta (green)."""
    t = run['t']
    fig, axes = plt.subplots(3, 1, figsize=(7, 6), sharex=True)
    shaded = data.influence_spans(t, run['icm'][:, 1:], model, gains)
    rows = (('error', 'error [rad]'), ('force', 'force [rad/s²]'),
            ('velocity', 'velocity [rad/s]'))
    for ax, (key, ylabel) in zip(axes, rows):
        _shade(ax, shaded)
        values = run[key]
        ax.plot(t, values[:, 0], ':', color='tab:red', lw=1.4)
        ax.plot(t, values[:, 1], '-.', color='tab:green', lw=1.2)
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel('t [s]')
    handles = [Line2D([], [], ls=':', color='tab:red', lw=1.4, label='φ'),
               Line2D([], [], ls='-.', color='tab:green', lw=1.2, label='θ'),
               Patch(**SPAN, label='under repulsive influence')]
    axes[-1].legend(handles=handles, loc='upper center', bbox_to_anchor=(0.5, -0.35),
                    ncol=3, fontsize=8, frameon=False)
    source = run.get('force_source', 'the controller')
    axes[0].set_title(f'Fig. 8c: control error, force and velocity — {label}')
    axes[1].set_title(f'force per unit virtual mass, from {source}', fontsize=8)
    return _save(fig, path)


def steer_rates(path: Path, model: BaseModel, run: dict, label: str) -> Path:
    """Draw the commanded steering rate of each wheel over time, with the limit."""
    t = run['t']
    limit = model.config.max_steer_rate
    fig, ax = plt.subplots(figsize=(7, 3.2))
    for i, name in enumerate(wheel_names(model)):
        ax.plot(t, run['steer_rate_cmd'][:, i], lw=0.9, label=f'wheel {name}')
    ax.axhline(limit, color='tab:red', ls='--', lw=0.8)
    ax.axhline(-limit, color='tab:red', ls='--', lw=0.8, label=f'limit ±{limit:g} rad/s')
    ax.set_xlabel('t [s]')
    ax.set_ylabel('ω_S commanded [rad/s]')
    ax.grid(alpha=0.3)
    ax.legend(loc='upper center', bbox_to_anchor=(0.5, -0.22), ncol=min(model.n + 1, 5),
              fontsize=8, frameon=False)
    ax.set_title(f'Commanded steering rate per wheel — {label}')
    return _save(fig, path)


def draw_fig9a(ax, model, gains, points, colorbar: bool = True, vmax: float | None = None):
    """Draw where a run's ICM was as a density (log colour); return (samples, image).

    One bin is 2 x 2 degrees; a bin the ICM never visited stays white.  ``vmax`` fixes the
    top of the colour scale (several panels on one scale).
    """
    from matplotlib.colors import LogNorm
    ok = np.isfinite(points[:, 1]) & np.isfinite(points[:, 2])
    image = None
    if ok.any():
        image = ax.hist2d(points[ok, 1], points[ok, 2], bins=FIG9A_BINS, range=FIG9A_RANGE,
                          cmap='Blues', cmin=1, norm=LogNorm(vmin=1, vmax=vmax))[3]
        if colorbar:
            ax.figure.colorbar(image, ax=ax, label='cycles per 2° × 2° bin')
    draw_plane(ax, model, gains, fill=False)
    return int(ok.sum()), image


def fig9a_peak(points) -> float:
    """Return the most cycles any Fig. 9a bin of ``points`` holds."""
    ok = np.isfinite(points[:, 1]) & np.isfinite(points[:, 2])
    h, _, _ = np.histogram2d(points[ok, 1], points[ok, 2], bins=FIG9A_BINS, range=FIG9A_RANGE)
    return float(max(h.max(), 1.0))


FIG9A_BINS = [180, 90]
FIG9A_RANGE = [[-np.pi, np.pi], [-np.pi / 2, np.pi / 2]]


def fig9a(path: Path, model: BaseModel, gains: PotentialGains, run: dict, label: str,
          measured: bool = False) -> Path:
    """Fig. 9a: the ICM configurations a long run accumulated, as a density."""
    which = 'measured' if measured and run.get('measured') is not None else 'icm'
    fig, ax = plt.subplots(figsize=(7, 4.6))
    count, _ = draw_fig9a(ax, model, gains, run[which])
    what = 'measured ICM (base moving)' if which == 'measured' else 'controller ICM'
    _below_legend(fig, ax, plane_legend_handles(fill=False) + [
        Patch(color='tab:blue', label=f'{what}: cycles spent there')])
    ax.set_title(f'Fig. 9a: {what}, {count} cycles over {_duration(run["t"])} — {label}')
    return _save(fig, path)


def _duration(t) -> str:
    span = float(t[-1] - t[0]) if len(t) > 1 else 0.0
    return f'{span / 3600:.3g} h' if span >= 3600 else f'{span / 60:.3g} min' \
        if span >= 120 else f'{span:.3g} s'


def draw_fig9b(ax, model, rates, label: str | None = None, **kw) -> None:
    """Draw the histogram of |commanded steering rate|, all wheels and the worst wheel."""
    rates = np.abs(np.asarray(rates, dtype=float))
    limit = model.config.max_steer_rate
    top = max(limit * 1.1, float(rates.max()) if rates.size else 0.0)
    bins = np.linspace(0.0, top, 100)
    prefix = f'{label}: ' if label else ''
    ax.hist(rates.ravel(), bins=bins, histtype='stepfilled', alpha=kw.get('alpha', 0.5),
            color=kw.get('color', 'tab:blue'), label=f'{prefix}all wheels', log=True)
    ax.hist(rates.max(axis=1), bins=bins, histtype='step', lw=1.2,
            color=kw.get('edge', 'k'), label=f'{prefix}worst wheel per cycle', log=True)
    ax.axvline(limit, color='tab:red', ls='--', lw=1.0)
    ax.set_xlabel('|commanded steering rate| [rad/s]')
    ax.set_ylabel('count (cycles × wheels; cycles)')
    ax.grid(alpha=0.3)


def fig9b(path: Path, model: BaseModel, run: dict, label: str) -> Path:
    """Fig. 9b: histogram of the commanded steering rates of all wheels."""
    fig, ax = plt.subplots(figsize=(7, 3.6))
    draw_fig9b(ax, model, run['steer_rate_cmd'])
    limit = model.config.max_steer_rate
    ax.plot([], [], color='tab:red', ls='--', label=f'limit {limit:g} rad/s')
    ax.legend(fontsize=8, loc='upper right')
    ax.set_title(f'Fig. 9b: commanded steering rates over {_duration(run["t"])} — {label}')
    return _save(fig, path)


def plot_run(out_dir, model: BaseModel, gains: PotentialGains, *, t, target, icm,
             steer_rate_cmd, actual=None, error=None, force=None, velocity=None,
             title: str = '', measured: bool = False, force_source: str | None = None,
             long_run: bool | None = None) -> list[Path]:
    """Write the paper's figures of one run into ``out_dir``; return the paths written.

    ``t`` (K,) s; ``target`` and ``icm`` (K, 3) of (rho, phi, theta), ``icm`` the
    controller's; ``steer_rate_cmd`` (K, N) rad/s; ``actual`` (K, 3) the measured ICM
    (NaN where undefined, see :func:`data.measured_icm`), drawn only with ``measured``;
    ``error``/``force``/``velocity`` (K, 2) for Fig. 8c, derived from the ICM
    (:func:`data.run_arrays_from_icm`) when not given.  Which figures a run gets:
    :func:`data.figure_names` (``long_run`` forces Fig. 9 instead of Fig. 8).
    """
    t = np.asarray(t, dtype=float)
    if t.size < 2:
        raise ValueError(f'a run of {t.size} cycle(s) has nothing to plot')
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    icm = np.asarray(icm, dtype=float)
    target = np.asarray(target, dtype=float)
    run = {'t': t, 'target': target, 'icm': icm,
           'steer_rate_cmd': np.asarray(steer_rate_cmd, dtype=float), 'measured': actual}
    if error is None or force is None or velocity is None:
        error, force, velocity = data.run_arrays_from_icm(t, icm, target, gains)
        force_source = force_source or 'the change of the recorded ICM rate'
    run.update(error=np.asarray(error), force=np.asarray(force),
               velocity=np.asarray(velocity), force_source=force_source or 'the controller')
    duration = float(t[-1] - t[0] + np.median(np.diff(t)))
    names = data.figure_names(duration)
    if long_run is not None:
        names = data.FIG7 + (data.FIG9 if long_run else data.FIG8)
    label = title or 'run'
    draw = {
        'fig7a_potential_cartesian.png': lambda p: fig7a(p, model, gains),
        'fig7b_potential_plane.png': lambda p: fig7b(p, model, gains),
        'fig8a_icm_path.png': lambda p: fig8a(p, model, gains, run, label, measured),
        'fig8b_setpoints.png': lambda p: fig8b(p, model, gains, run, label, measured),
        'fig8c_error_force_velocity.png': lambda p: fig8c(p, model, gains, run, label),
        'steer_rates.png': lambda p: steer_rates(p, model, run, label),
        'fig9a_icm_configurations.png': lambda p: fig9a(p, model, gains, run, label, measured),
        'fig9b_steer_rate_histogram.png': lambda p: fig9b(p, model, run, label),
    }
    return [draw[name](out / name) for name in names]


def sim_arrays(result) -> dict:
    """Return the arrays of a :func:`simulate` result that the figures and the report use."""
    log = result.log
    return {'t': log.t, 'target': log.target_limited, 'icm': log.icm,
            'steer_rate_cmd': log.steer_rate_cmd, 'steer_angle': log.steer_angle,
            'steer_rate': log.steer_rate, 'drive_rate': log.drive_rate,
            'error': log.error, 'force': log.force, 'velocity': log.velocity}


def sim_label(result) -> str:
    """Return 'scenario, controller' of a sim result."""
    return f'{result.scenario.name}, {result.metrics["controller"]}'


def plot_sim(result, out_dir, measured: bool = False, save_run: bool = True,
             label: str | None = None) -> list[Path]:
    """Write the figures of a :func:`cob_icm_controller.core.sim.simulate` result.

    With ``save_run`` the directory also gets ``run.npz`` (the arrays drawn) and
    ``run.json`` (metrics, base geometry, gains), which ``cob-icm report DIR`` reads.
    """
    model = result.model
    arrays = sim_arrays(result)
    # the direct controller has no ICM path of its own (its icm is the target it commands
    # straight): its figures show the measured ICM as well
    measured = measured or result.metrics.get('controller') == 'direct'
    actual = data.measured_icm(model, arrays['steer_angle'], arrays['steer_rate'],
                               arrays['drive_rate'])
    # only the paper controller logs eq 18-19's error, force and velocity; the others' are
    # derived from their ICM path as a bag's are
    paper = result.metrics.get('controller') == 'paper'
    written = plot_run(out_dir, model, result.controller_config.gains, t=arrays['t'],
                       target=arrays['target'], icm=arrays['icm'],
                       steer_rate_cmd=arrays['steer_rate_cmd'], actual=actual,
                       error=arrays['error'] if paper else None,
                       force=arrays['force'] if paper else None,
                       velocity=arrays['velocity'] if paper else None,
                       title=label or sim_label(result), measured=measured,
                       force_source='the controller (eq 18 + eq 19)' if paper else None)
    if save_run:
        save_sim_run(result, out_dir)
    return written


def save_sim_run(result, out_dir) -> None:
    """Write ``run.npz`` and ``run.json`` of a sim result into ``out_dir``.

    ``run.npz`` holds what the figures draw (the measured ICM instead of the wheel states
    it comes from), in float32 but for the times: a 2 h run is about 10 MB.
    """
    out = Path(out_dir)
    a = sim_arrays(result)
    measured = data.measured_icm(result.model, a.pop('steer_angle'), a.pop('steer_rate'),
                                 a.pop('drive_rate'))
    arrays = {k: (v if k == 't' else np.asarray(v, dtype=np.float32)) for k, v in a.items()}
    np.savez_compressed(out / 'run.npz', measured=measured.astype(np.float32), **arrays)
    meta = {'kind': 'sim', 'label': sim_label(result), 'metrics': result.metrics,
            'base': asdict(result.model.config),
            'gains': asdict(result.controller_config.gains)}
    (out / 'run.json').write_text(json.dumps(meta, indent=1, default=_jsonable) + '\n',
                                  encoding='utf-8')


def _jsonable(value):
    if hasattr(value, 'item'):
        return value.item()
    if isinstance(value, tuple):
        return list(value)
    raise TypeError(f'not JSON serialisable: {value!r}')
