"""What the figures draw: path segments, the measured ICM, spans, marks, which figures a run gets.

These check the data the plotting functions hand to matplotlib (plots/data.py), and that
``plot_sim`` writes the files of every paper figure a run of its length gets.
"""

from __future__ import annotations

import numpy as np
import pytest

from cob_icm_controller.core.angles import diff
from cob_icm_controller.core.base import BaseConfig, BaseModel
from cob_icm_controller.core.config import load_all
from cob_icm_controller.core.potential import PotentialGains
from cob_icm_controller.core.scenarios import make_scenario
from cob_icm_controller.core.sim import simulate
from cob_icm_controller.plots import data
from cob_icm_controller.plots.figures import plot_sim


def _steps(segment):
    """Return each step's length (wrapped phi) and the raw phi change of a segment."""
    return (np.hypot(diff(segment[1:, 0], segment[:-1, 0]), np.diff(segment[:, 1])),
            np.abs(np.diff(segment[:, 0])))


def assert_drawable(segments):
    """No segment crosses a wrap, jumps (an antipodal flip) or holds an undefined point."""
    for seg in segments:
        assert len(seg) >= 2 and np.all(np.isfinite(seg))
        step, raw = _steps(seg)
        assert step.max() <= data.MAX_STEP and raw.max() <= np.pi


def test_a_path_across_the_wrap_breaks_there():
    """Phi running past +pi to -pi: two segments, neither holding the jump."""
    phi = np.array([2.9, 3.0, 3.1, -3.1, -3.0, -2.9])
    theta = np.linspace(0.1, 0.2, 6)
    segments = data.path_segments(phi, theta)
    assert [len(s) for s in segments] == [3, 3]
    assert_drawable(segments)


def test_an_antipodal_flip_breaks_the_path():
    """(phi, theta) -> (phi + pi, -theta) in one step is no line through the plane."""
    phi = np.array([0.1, 0.2, 0.3, 0.3 + np.pi - 0.05, 0.3 + np.pi - 0.04])
    theta = np.array([0.5, 0.5, 0.5, -0.5, -0.5])
    segments = data.path_segments(phi, theta)
    assert [len(s) for s in segments] == [3, 2]
    assert_drawable(segments)


def test_undefined_samples_break_the_path_and_are_not_drawn():
    """NaN (the base at rest) splits the path; lone points are dropped."""
    phi = np.array([0.0, 0.1, np.nan, 0.2, np.nan, 0.3, 0.35, 0.4])
    theta = np.zeros(8)
    segments = data.path_segments(phi, theta)
    assert [len(s) for s in segments] == [2, 3]
    assert_drawable(segments)


def test_path_length_counts_only_drawn_lines():
    """A path of held points joined by jumps draws nothing; a ramp draws its own length."""
    held = np.repeat([[0.0, 0.2], [2.0, 1.0], [-1.0, -1.2]], 5, axis=0)
    assert data.path_length(held[:, 0], held[:, 1]) == 0.0
    phi = np.linspace(0.0, 0.6, 13)
    assert data.path_length(phi, np.zeros(13)) == pytest.approx(0.6)
    wrapped = np.array([3.0, 3.1, -3.1, -3.0])
    assert data.path_length(wrapped, np.zeros(4)) == pytest.approx(0.2)


@pytest.fixture(scope='module')
def random_runs():
    """Return 60 s random runs of the three controllers (each through flips and wraps)."""
    base, cc, pc, _ = load_all('cob3')
    scenario = make_scenario('random', 60.0, 3)
    return [simulate(scenario, c, base=base, controller_config=cc, plant_config=pc)
            for c in ('paper', 'direct', 'sphere')]


def test_real_paths_have_no_segment_across_a_wrap_or_flip(random_runs):
    """Controller and measured ICM of real runs: every drawn segment is continuous."""
    crossings = 0
    for result in random_runs:
        log = result.log
        measured = data.measured_icm(result.model, log.steer_angle, log.steer_rate,
                                     log.drive_rate)
        for path in (log.icm, measured):
            raw = np.abs(np.diff(path[:, 1]))
            crossings += int(np.sum(raw[np.isfinite(raw)] > np.pi))
            assert_drawable(data.path_segments(path[:, 1], path[:, 2]))
    assert crossings > 0        # the runs do wrap: the check above had something to catch


def test_measured_icm_is_undefined_below_the_rho_floor():
    """At rest and crawling below the floor phi, theta are NaN; above it they are the twist's."""
    model = BaseModel(BaseConfig())
    floor = data.rho_floor(model)
    speeds = np.array([0.0, 0.2 * floor, 0.9 * floor, 1.5 * floor, 0.5])
    twist = np.column_stack([speeds * 0.6, speeds * 0.8, np.zeros(5)])
    angle, rate, drive = _wheels_for(model, twist)
    icm = data.measured_icm(model, angle, rate, drive)
    below = icm[:, 0] < floor
    assert below.tolist() == [True, True, True, False, False]
    assert np.all(np.isnan(icm[below, 1:])) and np.all(np.isfinite(icm[~below, 1:]))
    np.testing.assert_allclose(icm[~below, 1], np.arctan2(0.8, 0.6), atol=1e-6)


def _wheels_for(model, twist):
    """Wheel states (K, N) that move the base with each translation (steering still).

    Without rotation each contact point moves with its axis: the drives roll at axis speed.
    """
    assert np.all(np.asarray(twist)[:, 2] == 0)
    u = model.axis_velocity(twist)
    angle = np.arctan2(u[..., 1], u[..., 0])
    rate = np.zeros_like(angle)
    drive = np.hypot(u[..., 0], u[..., 1]) / model.r
    np.testing.assert_allclose(model.forward(angle, rate, drive)[0], twist, atol=1e-12)
    return angle, rate, drive


def test_influence_spans_cover_exactly_the_samples_inside_r0():
    """A path through a singular region: the spans hold the samples with r_IS <= r_0, no others."""
    model = BaseModel(BaseConfig())
    gains = PotentialGains()
    s_phi, s_theta = model.singular_points()[0]
    t = np.arange(100) * 0.05
    phi = s_phi + np.linspace(-0.9, 0.9, 100)   # r_IS from 1.8 down to 0 and back
    icm = np.column_stack([phi, np.full(100, s_theta)])
    spans = data.influence_spans(t, icm, model, gains)
    inside = data.influence(icm, model, gains) <= gains.r_0
    assert 0 < inside.sum() < 100 and len(spans) == 1
    in_span = np.zeros(100, bool)
    for start, end in spans:
        in_span |= (t >= start - 1e-9) & (t < end - 1e-9)
    assert np.array_equal(in_span, inside)


def test_fig8_marks_are_the_papers_a_to_d():
    """The Fig. 8 targets give a-d at the paper's places; the final stop is no new mark."""
    sc = make_scenario('fig8')
    t = np.arange(200) * 0.05
    target = sc.targets[sc.index(t)]
    marks = data.target_marks(t, target)
    assert [m.label for m in marks] == ['a', 'b', 'c', 'd']
    assert [(m.phi, m.theta) for m in marks] == [(0, 0), (0, 0.8), (3, 1.23), (0, -1.4)]


def test_marks_at_one_place_share_one_label_and_letters_go_past_z():
    """A return to an earlier target joins its label; the 27th target is 'aa', not '{'."""
    target = np.zeros((30, 3))
    target[:, 1] = np.arange(30) * 0.2
    target[5] = target[0]
    marks = data.target_marks(np.arange(30.0), target)
    assert marks[0].label == 'a, f'
    assert [m.label for m in marks][-4:] == ['aa', 'ab', 'ac', 'ad']
    assert len({m.label for m in marks}) == len(marks) == 29


def test_which_figures_a_run_gets():
    """Fig. 7 always, Fig. 8 for short runs, Fig. 9 only for long ones."""
    assert data.figure_names(10.0) == data.FIG7 + data.FIG8
    assert data.figure_names(7200.0) == data.FIG7 + data.FIG9
    assert not set(data.FIG9) & set(data.figure_names(data.SHORT_RUN))


def test_plot_sim_writes_every_paper_figure_of_a_short_and_a_long_run(tmp_path):
    """fig8: Fig. 7a, 7b, 8a-c and the per-wheel rates, no Fig. 9; a long run: 7a, 7b, 9a-b."""
    base, cc, pc, _ = load_all('cob3')
    short = simulate(make_scenario('fig8'), 'paper', base=base, controller_config=cc,
                     plant_config=pc)
    files = plot_sim(short, tmp_path / 'short')
    names = sorted(p.name for p in files)
    assert names == sorted(data.FIG7 + data.FIG8)
    assert not any((tmp_path / 'short' / n).exists() for n in data.FIG9)
    long = simulate(make_scenario('random', 150.0, 1), 'paper', base=base,
                    controller_config=cc, plant_config=pc)
    names = sorted(p.name for p in plot_sim(long, tmp_path / 'long'))
    assert names == sorted(data.FIG7 + data.FIG9)
    for p in list((tmp_path / 'short').glob('*.png')) + list((tmp_path / 'long').glob('*.png')):
        assert p.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_cartesian_to_plane_inverts_eq_2():
    """The ICM of the (phi, theta) that an (x, y) maps to is (x, y) again."""
    x, y = np.array([0.3, -0.8, 1.2]), np.array([0.1, 0.0, -0.7])
    phi, theta = data.cartesian_to_plane(x, y, 1.0)
    vx, vy, w = np.cos(theta) * np.cos(phi), np.cos(theta) * np.sin(phi), np.sin(theta)
    np.testing.assert_allclose(-vy / w, x, atol=1e-12)
    np.testing.assert_allclose(vx / w, y, atol=1e-12)


def test_force_from_a_recorded_icm_matches_the_controllers(random_runs):
    """Velocity and force derived from the paper controller's ICM equal what it logged."""
    result = random_runs[0]
    log = result.log
    gains = result.controller_config.gains
    error, force, velocity = data.run_arrays_from_icm(log.t, log.icm, log.target_limited, gains)
    np.testing.assert_allclose(error[1:], log.error[1:], atol=1e-9)
    np.testing.assert_allclose(velocity[1:], log.velocity[1:], atol=1e-6)
    np.testing.assert_allclose(force[2:], log.force[2:], atol=1e-6)


def test_derived_rates_are_not_drawn_across_a_flip():
    """A recorded ICM that flips to its antipode: no velocity or force at the flip."""
    t = np.arange(6) * 0.05
    icm = np.array([[1, 0.10, 0.5], [1, 0.12, 0.5], [1, 0.14, 0.5],
                    [-1, 0.14 + np.pi, -0.5], [-1, 0.16 + np.pi, -0.5],
                    [-1, 0.18 + np.pi, -0.5]])
    _, force, velocity = data.run_arrays_from_icm(t, icm, icm, PotentialGains())
    assert np.isnan(velocity[3]).all() and np.isfinite(velocity[[1, 2, 4, 5]]).all()
    assert np.isnan(force[3:5]).all()
    np.testing.assert_allclose(velocity[4], [0.4, 0.0], atol=1e-9)
