"""What the figures draw, as arrays: no matplotlib here, so that tests can check it.

Every figure function in :mod:`cob_icm_controller.plots.figures` draws what these functions
return: path segments that never cross a phi wrap or an antipodal flip, the measured ICM
only while the base moves, the spans under repulsive influence, the target marks, and which
figures a run of a given length gets.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.angles import diff
from ..core.base import BaseModel
from ..core.icm import twist_to_icm
from ..core.potential import PotentialGains, ellipsoidal_distance, repulsive_potential

#: a path step longer than this (rad, phi wrapped) is a jump, not motion: an antipodal flip
#: (phi + pi, -theta) or a measured ICM passing the pole; the controllers move the ICM at
#: most 3 pi rad/s, 0.47 rad in a 50 ms cycle
MAX_STEP = 0.75
#: the Fig. 8 set is drawn for runs up to this long (s), Fig. 9 for longer runs
SHORT_RUN = 120.0

FIG7 = ('fig7a_potential_cartesian.png', 'fig7b_potential_plane.png')
FIG8 = ('fig8a_icm_path.png', 'fig8b_setpoints.png', 'fig8c_error_force_velocity.png',
        'steer_rates.png')
FIG9 = ('fig9a_icm_configurations.png', 'fig9b_steer_rate_histogram.png')


def figure_names(duration: float) -> tuple[str, ...]:
    """Return the file names of the figures a run of ``duration`` seconds gets.

    Fig. 7 (the field) always; Fig. 8 (one sequence of targets over time) for a short run;
    Fig. 9 (what a long run accumulates) only for a long one: over a 10 s run its density
    and histogram are a handful of targets, not a distribution.
    """
    names = list(FIG7)
    if duration <= SHORT_RUN:
        names += FIG8
    else:
        names += FIG9
    return tuple(names)


def rho_floor(model: BaseModel) -> float:
    """Return the speed (m/s) below which the measured ICM is not drawn.

    At rest phi and theta of the measured twist are the direction of wheel-state noise and
    jump across the plane; 1 % of the top wheel speed is the floor the metrics use too.
    """
    return 0.01 * model.config.max_wheel_speed


def measured_icm(model: BaseModel, steer_angle, steer_rate, drive_rate,
                 floor: float | None = None) -> np.ndarray:
    """Return the measured ICM (K, 3) of (rho, phi, theta) from wheel states (K, N).

    phi and theta are NaN where rho is below ``floor`` (default :func:`rho_floor`) or where
    the twist leaves them undefined, so that nothing is drawn there.
    """
    floor = rho_floor(model) if floor is None else floor
    twist, _ = model.forward(steer_angle, steer_rate, drive_rate)
    icm = twist_to_icm(twist, model.d_max)
    phi = np.where(icm.phi_defined & (icm.rho >= floor), icm.phi, np.nan)
    theta = np.where(icm.theta_defined & (icm.rho >= floor), icm.theta, np.nan)
    return np.column_stack([icm.rho, phi, theta])


def path_segments(phi, theta, max_step: float = MAX_STEP) -> list[np.ndarray]:
    """Split a (phi, theta) path into the pieces that can be drawn as lines.

    A path breaks at undefined samples (NaN), where phi wraps past +-pi and where one step
    is longer than ``max_step`` (wrapped phi): an antipodal flip or a jump is not a line
    through the plane.  Returns arrays (M, 2) of at least two points each.
    """
    phi = np.asarray(phi, dtype=float)
    theta = np.asarray(theta, dtype=float)
    if phi.size == 0:
        return []
    valid = np.isfinite(phi) & np.isfinite(theta)
    step = np.hypot(diff(phi[1:], phi[:-1]), theta[1:] - theta[:-1])
    joined = (valid[1:] & valid[:-1] & (np.abs(phi[1:] - phi[:-1]) <= np.pi)
              & (step <= max_step))
    cuts = np.flatnonzero(~joined) + 1
    segments = []
    for start, stop in zip(np.concatenate([[0], cuts]), np.concatenate([cuts, [phi.size]])):
        if stop - start >= 2 and valid[start]:
            segments.append(np.column_stack([phi[start:stop], theta[start:stop]]))
    return segments


def path_length(phi, theta) -> float:
    """Return the length (rad, wrapped phi) of the lines :func:`path_segments` draws.

    Zero for a path that only jumps between held points (the direct controller's commanded
    ICM): it draws nothing visible, so its figure gets no legend entry for it.
    """
    total = 0.0
    for seg in path_segments(phi, theta):
        total += float(np.hypot(diff(seg[1:, 0], seg[:-1, 0]), np.diff(seg[:, 1])).sum())
    return total


def influence(icm_phi_theta, model: BaseModel, gains: PotentialGains) -> np.ndarray:
    """Return per sample the smallest r_IS (eq 17, ellipse units) to any singular point."""
    x = np.asarray(icm_phi_theta, dtype=float)
    return ellipsoidal_distance(x, model.singular_points(), gains.a, gains.b).min(axis=-1)


def spans(t, mask) -> list[tuple[float, float]]:
    """Return the (start, end) times of the runs of True in ``mask`` (end: the next sample)."""
    t = np.asarray(t, dtype=float)
    mask = np.asarray(mask, dtype=bool)
    if not mask.any():
        return []
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    edges = np.diff(np.concatenate([[0], mask.astype(int), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    return [(float(t[s]), float(t[e - 1] + dt)) for s, e in zip(starts, ends)]


def influence_spans(t, icm_phi_theta, model: BaseModel,
                    gains: PotentialGains) -> list[tuple[float, float]]:
    """Return the time spans in which the ICM was inside a repulsive region (r_IS <= r_0)."""
    return spans(t, influence(icm_phi_theta, model, gains) <= gains.r_0)


@dataclass
class TargetMark:
    """A target of a run in the (phi, theta) plane, labelled as the paper does (a, b, ...)."""

    index: int          # first sample of the target
    time: float         # s
    phi: float
    theta: float
    label: str


def _letters(k: int) -> str:
    """Return 'a', ..., 'z', 'aa', 'ab', ... for k = 0, 1, ..."""
    text = ''
    k += 1
    while k:
        k, r = divmod(k - 1, 26)
        text = chr(ord('a') + r) + text
    return text


def target_marks(t, target, merge: float = 0.15) -> list[TargetMark]:
    """Return one mark per new (phi, theta) target; targets at one place share one mark.

    A change of rho alone (a stop at the last direction) is no new place in the plane.
    Marks within ``merge`` rad of an earlier one join its label ("a, e"), so that no two
    labels are drawn on top of each other.
    """
    t = np.asarray(t, dtype=float)
    target = np.asarray(target, dtype=float)
    if target.shape[0] == 0:
        return []
    change = np.any(np.diff(target[:, 1:], axis=0) != 0, axis=1)
    starts = np.concatenate([[0], np.flatnonzero(change) + 1])
    marks: list[TargetMark] = []
    for k, j in enumerate(starts):
        phi, theta = float(target[j, 1]), float(target[j, 2])
        label = _letters(k)
        for m in marks:
            if np.hypot(float(diff(phi, m.phi)), theta - m.theta) < merge:
                m.label += f', {label}'
                break
        else:
            marks.append(TargetMark(int(j), float(t[j]), phi, theta, label))
    return marks


def target_lines(t, target) -> list[tuple[float, float, np.ndarray]]:
    """Return the set-point lines of a run: (start, end, (rho, phi, theta)) per target."""
    t = np.asarray(t, dtype=float)
    target = np.asarray(target, dtype=float)
    if t.size == 0:
        return []
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    change = np.flatnonzero(np.any(np.diff(target, axis=0) != 0, axis=1)) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change, [t.size]])
    return [(float(t[s]), float(t[e - 1] + dt), target[s].copy()) for s, e in zip(starts, ends)]


def plane_grid(n_phi: int = 361, n_theta: int = 181):
    """Return (phi, theta) meshgrids over the whole plane."""
    return np.meshgrid(np.linspace(-np.pi, np.pi, n_phi),
                       np.linspace(-np.pi / 2, np.pi / 2, n_theta))


def attractive_potential(x, goal, gains: PotentialGains) -> np.ndarray:
    """Return the attractive potential k_p |x - x_d|^2 / 2 at (phi, theta) points (..., 2).

    Eq 19-20 at rest pull with k_p (x_d - x): the gradient of this potential; the phi
    error is wrapped, as the controller wraps it.
    """
    x = np.asarray(x, dtype=float)
    e_phi = diff(goal[0], x[..., 0])
    e_theta = goal[1] - x[..., 1]
    return 0.5 * gains.k_p * (e_phi * e_phi + e_theta * e_theta)


#: the goal of the paper's Fig. 7: (phi, theta) = (pi/2, 2 pi/7)
FIG7_GOAL = (np.pi / 2, 2 * np.pi / 7)


def total_potential(x, model: BaseModel, gains: PotentialGains, goal=FIG7_GOAL) -> np.ndarray:
    """Return the repulsive plus attractive potential at (phi, theta) points (..., 2)."""
    return (repulsive_potential(x, model.singular_points(), gains)
            + attractive_potential(x, goal, gains))


def cartesian_to_plane(x, y, d_max: float, turn: float = 1.0):
    """Return (phi, theta) of the ICM at (x, y) in the robot frame (eq 2 inverted).

    The ICM fixes the twist up to its rate: omega > 0 (``turn`` = 1, left turns, theta > 0)
    gives v = omega (y, -x); omega < 0 its antipode (phi + pi, -theta).
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    vx, vy = turn * y, -turn * x
    phi = np.arctan2(vy, vx)
    theta = np.arctan2(turn * d_max, np.hypot(x, y))
    return phi, theta


def run_arrays_from_icm(t, icm, target, gains: PotentialGains):
    """Return (error, force, velocity) (K, 2) of a recorded run from its ICM and targets.

    ``icm[k]`` is the ICM a cycle ends with (as ``icm_state`` is published), so the error
    cycle k acts on is ``target[k]`` minus the ICM it started from, ``icm[k - 1]`` (phi
    wrapped); velocity: the ICM's rate over the cycle; force: virtual mass times the
    rate's change, the net force that moved the ICM.
    """
    t = np.asarray(t, dtype=float)
    icm = np.asarray(icm, dtype=float)
    target = np.asarray(target, dtype=float)
    before = np.vstack([icm[:1], icm[:-1]])
    error = np.column_stack([diff(target[:, 1], before[:, 1]), target[:, 2] - before[:, 2]])
    velocity = np.zeros((t.size, 2))
    force = np.zeros((t.size, 2))
    if t.size > 1:
        dt = np.diff(t)[:, None]
        step = np.column_stack([diff(icm[1:, 1], icm[:-1, 1]), np.diff(icm[:, 2])])
        velocity[1:] = step / dt
        force[1:] = gains.virtual_mass * np.diff(velocity, axis=0) / dt
        # a jump (an antipodal flip, a pass over the pole) is no rate: left undrawn
        jump = np.flatnonzero(np.hypot(step[:, 0], step[:, 1]) > MAX_STEP) + 1
        velocity[jump] = np.nan
        force[jump] = np.nan
        force[np.minimum(jump + 1, t.size - 1)] = np.nan
    return error, force, velocity
