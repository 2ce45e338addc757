"""The paper's figures, from a simulation's arrays or from a recorded run.

Fig. 7b: the potential field in the (phi, theta) plane.  Fig. 8a: the ICM path over the
singular regions; 8b: set points against controlled values; 8c: control error, force and
velocity.  Fig. 9a: the accumulated ICM configurations of a long run; 9b: the histogram of
commanded steering rates.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import Ellipse  # noqa: E402
import numpy as np  # noqa: E402

from .core.base import BaseModel  # noqa: E402
from .core.icm import twist_to_icm  # noqa: E402
from .core.potential import PotentialGains, repulsive_potential  # noqa: E402

PHI_TICKS = ([-np.pi, -np.pi / 2, 0, np.pi / 2, np.pi], ['-π', '-π/2', '0', 'π/2', 'π'])
THETA_TICKS = ([-np.pi / 2, -np.pi / 4, 0, np.pi / 4, np.pi / 2],
               ['-π/2', '-π/4', '0', 'π/4', 'π/2'])


def forward_fill(values: np.ndarray, defined: np.ndarray) -> np.ndarray:
    """Carry the last defined value over undefined samples (the first defined one back)."""
    values = np.asarray(values, dtype=float)
    if not defined.any():
        return np.zeros_like(values)
    idx = np.where(defined, np.arange(len(values)), 0)
    np.maximum.accumulate(idx, out=idx)
    first = int(np.argmax(defined))
    idx[:first] = first
    return values[idx]


def actual_icm(model: BaseModel, steer_angle, steer_rate, drive_rate) -> np.ndarray:
    """Return the measured ICM (rho, phi, theta) per sample from wheel states (K, N)."""
    twist, _ = model.forward(steer_angle, steer_rate, drive_rate)
    icm = twist_to_icm(twist, model.d_max)
    phi = forward_fill(icm.phi, icm.phi_defined)
    theta = forward_fill(icm.theta, icm.theta_defined)
    return np.column_stack([icm.rho, phi, theta])


def _plane(ax, model: BaseModel, gains: PotentialGains) -> None:
    """Draw the singular points (eq 13) and their influence ellipses on a (phi, theta) axis."""
    for phi, theta in model.singular_points():
        for shift in (-2 * np.pi, 0.0, 2 * np.pi):
            ax.add_patch(Ellipse((phi + shift, theta), 2 * gains.r_0 * gains.a,
                                 2 * gains.r_0 * gains.b, fill=False, color='k', lw=0.8))
            ax.add_patch(Ellipse((phi + shift, theta), 2 * gains.a, 2 * gains.b,
                                 color='tab:red', alpha=0.25, lw=0))
        ax.plot(phi, theta, 'x', color='tab:red', ms=6)
    ax.set_xlim(-np.pi, np.pi)
    ax.set_ylim(-np.pi / 2, np.pi / 2)
    ax.set_xticks(*PHI_TICKS)
    ax.set_yticks(*THETA_TICKS)
    ax.set_xlabel('φ_ICM [rad]')
    ax.set_ylabel('θ_ICM [rad]')


def _path(ax, phi, theta, **kw) -> None:
    """Plot a path in the (phi, theta) plane, broken where phi wraps."""
    phi = np.asarray(phi)
    theta = np.asarray(theta)
    jumps = np.flatnonzero(np.abs(np.diff(phi)) > np.pi) + 1
    for i, (p, t) in enumerate(zip(np.split(phi, jumps), np.split(theta, jumps))):
        ax.plot(p, t, **(kw if i == 0 else {k: v for k, v in kw.items() if k != 'label'}))


def plot_run(out_dir, model: BaseModel, gains: PotentialGains, *, t, target, icm,
             steer_rate_cmd, actual=None, error=None, force=None, velocity=None,
             title: str = '', long_run: bool | None = None) -> list[Path]:
    """Write the figures for one run into ``out_dir``; return the paths written.

    ``t`` (K,) s; ``target`` and ``icm`` (K, 3) of (rho, phi, theta); ``steer_rate_cmd``
    (K, N) rad/s; ``actual`` (K, 3) the measured ICM; ``error``/``force``/``velocity``
    (K, 2) for Fig. 8c when the controller has them.  Long runs (over 60 s unless
    ``long_run`` says) get Fig. 9 instead of the time plots.
    """
    t = np.asarray(t)
    if t.size < 2:
        raise ValueError(f'a run of {t.size} cycle(s) has nothing to plot')
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    long_run = (t[-1] - t[0] > 60.0) if long_run is None else long_run
    written = []
    limit = model.config.max_steer_rate

    # Fig. 7b: potential field
    fig, ax = plt.subplots(figsize=(7, 4.2))
    pg, tg = np.meshgrid(np.linspace(-np.pi, np.pi, 361), np.linspace(-np.pi / 2, np.pi / 2, 181))
    u = repulsive_potential(np.stack([pg, tg], -1), model.singular_points(), gains)
    im = ax.pcolormesh(pg, tg, np.log10(1.0 + u), shading='auto', cmap='turbo')
    fig.colorbar(im, ax=ax, label='log10(1 + U_S)')
    _plane(ax, model, gains)
    ax.set_title('Repulsive potential in the (φ, θ) plane (Fig. 7b)')
    written.append(_save(fig, out / 'fig7b_potential.png'))

    if not long_run:
        # Fig. 8a: ICM path
        fig, ax = plt.subplots(figsize=(7, 4.2))
        _plane(ax, model, gains)
        _path(ax, icm[:, 1], icm[:, 2], color='tab:blue', lw=1.5, label='controlled ICM')
        if actual is not None:
            _path(ax, actual[:, 1], actual[:, 2], color='k', lw=0.8, ls='--',
                  label='measured ICM')
        changes = np.flatnonzero(np.any(np.diff(target, axis=0) != 0, axis=1)) + 1
        for k, j in enumerate(np.concatenate([[0], changes])):
            ax.plot(target[j, 1], target[j, 2], 'o', color='tab:red', ms=5)
            ax.annotate(chr(ord('a') + k % 26), (target[j, 1], target[j, 2]),
                        textcoords='offset points', xytext=(4, 4), color='tab:red')
        ax.legend(loc='lower left', fontsize=8)
        ax.set_title(f'ICM path in the (φ, θ) plane (Fig. 8a) {title}')
        written.append(_save(fig, out / 'fig8a_icm_path.png'))

        # Fig. 8b: set points vs controlled values
        fig, axes = plt.subplots(3, 1, figsize=(7, 6), sharex=True)
        for i, (ax, name, unit) in enumerate(zip(axes, ('ρ', 'φ', 'θ'),
                                                 ('m/s', 'rad', 'rad'))):
            ax.step(t, target[:, i], where='post', color='tab:blue', label='set point')
            ax.plot(t, icm[:, i], 'k--', label='controlled')
            if actual is not None:
                ax.plot(t, actual[:, i], color='0.6', lw=0.8, label='measured')
            ax.set_ylabel(f'{name} [{unit}]')
            ax.grid(alpha=0.3)
        axes[0].legend(fontsize=8, ncol=3)
        axes[-1].set_xlabel('t [s]')
        axes[0].set_title(f'Set points and controlled values (Fig. 8b) {title}')
        written.append(_save(fig, out / 'fig8b_setpoints.png'))

        # Fig. 8c: error, force, velocity
        if error is not None and force is not None and velocity is not None:
            fig, axes = plt.subplots(3, 1, figsize=(7, 6), sharex=True)
            for ax, data, name in zip(axes, (error, force, velocity),
                                      ('error [rad]', 'force', 'velocity [rad/s]')):
                ax.plot(t, data[:, 0], ':', color='tab:red', label='φ')
                ax.plot(t, data[:, 1], '-.', color='tab:green', label='θ')
                ax.set_ylabel(name)
                ax.grid(alpha=0.3)
            axes[0].legend(fontsize=8)
            axes[-1].set_xlabel('t [s]')
            axes[0].set_title(f'Control error, force and velocity (Fig. 8c) {title}')
            written.append(_save(fig, out / 'fig8c_error_force_velocity.png'))

        # steering rates over time, with the limit
        fig, ax = plt.subplots(figsize=(7, 3))
        ax.plot(t, steer_rate_cmd, lw=0.8)
        ax.axhline(limit, color='tab:red', ls='--')
        ax.axhline(-limit, color='tab:red', ls='--', label='limit')
        ax.set_xlabel('t [s]')
        ax.set_ylabel('ω_S [rad/s]')
        ax.legend(fontsize=8)
        ax.set_title(f'Commanded steering rates, all wheels {title}')
        written.append(_save(fig, out / 'steer_rates.png'))

    # Fig. 9a: accumulated configurations
    fig, ax = plt.subplots(figsize=(7, 4.2))
    points = actual if actual is not None else icm
    moving = points[:, 0] > 0.01 * model.config.max_wheel_speed
    if moving.any():
        h = ax.hist2d(points[moving, 1], points[moving, 2], bins=[180, 90],
                      range=[[-np.pi, np.pi], [-np.pi / 2, np.pi / 2]], cmap='Blues', cmin=1,
                      norm=matplotlib.colors.LogNorm())
        fig.colorbar(h[3], ax=ax, label='samples')
    else:
        ax.text(0.0, 0.0, 'the base did not move', ha='center', va='center')
    _plane(ax, model, gains)
    ax.set_title(f'Accumulated ICM configurations (Fig. 9a) {title}')
    written.append(_save(fig, out / 'fig9a_icm_configurations.png'))

    # Fig. 9b: steering-rate histogram
    fig, ax = plt.subplots(figsize=(7, 3.5))
    rates = np.abs(np.asarray(steer_rate_cmd)).ravel()
    top = max(limit * 1.1, float(rates.max()) if rates.size else 0.0)
    ax.hist(rates, bins=100, range=(0, top), color='tab:blue', log=True)
    ax.axvline(limit, color='tab:red', ls='--', label=f'limit {limit:g} rad/s')
    ax.set_xlabel('|commanded steering rate| [rad/s], all wheels')
    ax.set_ylabel('cycles × wheels')
    ax.legend(fontsize=8)
    ax.set_title(f'Steering-rate histogram (Fig. 9b) {title}')
    written.append(_save(fig, out / 'fig9b_steer_rate_histogram.png'))
    return written


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_sim(result, out_dir) -> list[Path]:
    """Write the figures of a :func:`cob_icm_controller.core.sim.simulate` result."""
    log = result.log
    model = result.model
    actual = actual_icm(model, log.steer_angle, log.steer_rate, log.drive_rate)
    title = f'({result.scenario.name}, {result.metrics["controller"]})'
    return plot_run(out_dir, model, result.controller_config.gains, t=log.t,
                    target=log.target_limited, icm=log.icm, steer_rate_cmd=log.steer_rate_cmd,
                    actual=actual, error=log.error, force=log.force, velocity=log.velocity,
                    title=title)
