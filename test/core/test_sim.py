"""The closed loop, its metrics and the `cob-icm sim` command."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from cob_icm_controller.core.base import BaseConfig, BaseModel, WheelState
from cob_icm_controller.core.metrics import settle_times
from cob_icm_controller.core.scenarios import make_scenario
from cob_icm_controller.core.sim import simulate

INTERFACE_METRICS = {
    'max_steer_rate', 'p99_steer_rate', 'steer_rate_limit', 'steer_rate_violations',
    'drive_rate_violations', 'min_icm_wheel_distance', 'max_slip', 'rms_slip',
    'mean_settle_time', 'unsettled_targets', 'rms_twist_error', 'sim_time', 'wall_time',
    'settled_fraction', 'restricted_settle_time', 'median_settle_time',
    'reference_settle_time', 'reference_settled_fraction', 'settle_ratio',
    'cycles', 'controller', 'scenario', 'seed'}


@pytest.fixture(scope='module')
def fig8_paper():
    return simulate(make_scenario('fig8'), 'paper')


def test_fig8_icm_keeps_away_from_the_wheels(fig8_paper):
    m = fig8_paper.metrics
    assert m['steer_rate_violations'] == 0
    assert m['max_steer_rate'] < 0.5 * m['steer_rate_limit']
    # the tightest target (theta = -1.4) puts the ICM 0.17 m from the centre, so ~0.15 m
    # from the nearest axis is what the targets ask; the field must not let it come closer
    assert m['min_icm_wheel_distance'] > 0.1
    model = fig8_paper.model
    log = fig8_paper.log
    s = model.singular_points()
    dphi = (log.icm[:, 1, None] - s[:, 0] + np.pi) % (2 * np.pi) - np.pi
    r = np.sqrt((dphi / 0.5) ** 2 + ((log.icm[:, 2, None] - s[:, 1]) / 0.15) ** 2)
    assert r.min() > 1.0        # never inside the core ellipse of any singular point


def test_fig8_reaches_each_target(fig8_paper):
    log = fig8_paper.log
    for t_end, (rho, phi, theta) in ((2.6, (1, 0, 0.8)), (5.3, (1, 3, 1.23)),
                                     (9.0, (1, 0, -1.4))):
        k = int(round(t_end / 0.05)) - 1
        assert abs(math.remainder(log.icm[k, 1] - phi, 2 * math.pi)) < 0.1 or rho == 0
        assert abs(log.icm[k, 2] - theta) < 0.12


def test_direct_baseline_scrubs_more_than_paper(fig8_paper):
    direct = simulate(make_scenario('fig8'), 'direct')
    assert direct.metrics['max_slip'] > 2 * fig8_paper.metrics['max_slip']
    assert direct.metrics['steer_rate_violations'] == 0      # it clips each motor itself


def test_metrics_have_the_contract_names(fig8_paper):
    assert INTERFACE_METRICS <= set(fig8_paper.metrics)
    assert fig8_paper.metrics['cycles'] == 200
    assert fig8_paper.metrics['sim_time'] == pytest.approx(10.0)


def test_settle_times_by_hand():
    t = np.array([0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
    index = np.array([0, 0, 0, 1, 1, 1])
    error = np.array([1.0, 0.01, 0.01, 1.0, 1.0, 1.0])
    settle, present = settle_times(t, np.array([0.0, 0.35]), index, error, np.full(6, 0.05))
    assert settle[0] == pytest.approx(0.2)
    assert math.isnan(settle[1])
    # a touch that is left again before the next target is no settling
    error[2] = 1.0
    settle, _ = settle_times(t, np.array([0.0, 0.35]), index, error, np.full(6, 0.05))
    assert math.isnan(settle[0])
    assert present.all()


def test_start_from_nonzero_steering_angles_without_jump():
    start = WheelState(np.array([0.3, -0.2, 1.0, 2.5]), np.zeros(4), np.zeros(4), np.zeros(4))
    result = simulate(make_scenario('fig8', duration=2.0), 'paper', initial_state=start)
    first = result.log.steer_angle_cmd[0]
    assert np.all(np.abs(first - start.steer_angle) < 24.4 * 0.05 + 1e-9)


def test_random_scenario_is_seeded():
    a = make_scenario('random', 5.0, seed=3)
    b = make_scenario('random', 5.0, seed=3)
    c = make_scenario('random', 5.0, seed=4)
    assert np.array_equal(a.targets, b.targets)
    assert not np.array_equal(a.targets, c.targets)
    assert len(a.times) == 10


def test_other_layouts_run(tmp_path):
    axes = ((0.3, 0.0), (-0.15, 0.26), (-0.15, -0.26))
    result = simulate(make_scenario('random', 20.0), 'paper', base=BaseConfig(axes=axes))
    assert result.log.steer_rate_cmd.shape == (400, 3)
    assert result.metrics['cycles'] == 400


def _cli(*args):
    return subprocess.run([sys.executable, '-m', 'cob_icm_controller.cli', *args],
                          capture_output=True, text=True, timeout=120)


def test_cli_sim_json_and_plot(tmp_path):
    proc = _cli('sim', '--scenario', 'fig8', '--json', '--plot', str(tmp_path))
    assert proc.returncode == 0, proc.stderr
    metrics = json.loads(proc.stdout.strip().splitlines()[-1])
    assert INTERFACE_METRICS <= set(metrics)
    assert metrics['scenario'] == 'fig8' and metrics['controller'] == 'paper'
    for name in ('fig8a_icm_path.png', 'fig8b_setpoints.png', 'fig8c_error_force_velocity.png'):
        assert (tmp_path / name).stat().st_size > 10_000
    assert not list(tmp_path.glob('fig9*')), 'a 10 s run gets no Fig. 9'


@pytest.mark.parametrize('args, words', [
    (('sim', '--scenario', 'nowhere'), 'invalid choice'),
    (('sim', '--duration', '-3'), 'positive'),
    (('sim', '--duration', 'nan'), 'positive'),
    (('sim', '--config', '/nonexistent/x.yaml'), 'does not exist'),
    (('sim', '--controller', 'magic'), 'invalid choice'),
    (('sim', '--duration', '1e15'), 'at most'),
    (('sim', '--duration', '0.01'), 'shorter than one control cycle'),
    (('sim', '--seed', '-1'), '--seed'),
    (('sim', '--plot', '/proc/no/such/dir'), 'cannot write figures'),
    (('bench', '--jobs', '0'), '--jobs'),
    (('bench', '--layouts', 'no_such_base'), 'unknown layout'),
])
def test_cli_bad_arguments_give_one_line(args, words):
    proc = _cli(*args)
    assert proc.returncode != 0
    assert 'Traceback' not in proc.stderr
    assert words in proc.stderr
    assert len(proc.stderr.strip().splitlines()) <= 3      # argparse prints usage + error


@pytest.mark.parametrize('yaml_text, words', [
    ('/**:\n  ros__parameters:\n    axes_x: 5\n', 'axes_x'),
    ('/**:\n  ros__parameters:\n    steer_joints: 3\n', 'steer_joints'),
    ('icm_controller:\n  ros__parameters:\n    k_p: [1, 2]\n', 'k_p'),
    ('fake_base:\n  ros__parameters:\n    delay: null\n', 'delay'),
    ('icm_controller:\n  ros__parameters:\n    rate_hz: [1]\n', 'rate_hz'),
    ('/**:\n  ros__parameters:\n    d_max: "1.0"\n', 'd_max'),
    ('/**:\n  ros__parameters:\n    wheel_radius: true\n', 'wheel_radius'),
])
def test_cli_wrong_typed_config_names_the_parameter(tmp_path, yaml_text, words):
    path = tmp_path / 'bad.yaml'
    path.write_text(yaml_text)
    proc = _cli('sim', '--config', str(path))
    assert proc.returncode == 1
    assert 'Traceback' not in proc.stderr
    assert words in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


def test_plot_of_a_run_without_motion(tmp_path):
    proc = _cli('sim', '--duration', '0.5', '--plot', str(tmp_path))
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / 'fig8a_icm_path.png').stat().st_size > 10_000      # no motion: no failure


def test_settle_time_skips_the_rest_the_base_starts_from(fig8_paper):
    # fig8 starts at rest with a rest target: not a target to settle on; the three moving
    # targets count, the stop target at 9 s does not settle within its second
    assert fig8_paper.metrics['unsettled_targets'] == 1
    assert fig8_paper.metrics['mean_settle_time'] > 1.0      # no 0.05 s from the start


def test_model_default_is_cob3():
    assert BaseModel().n == 4
