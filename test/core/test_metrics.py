"""Settle metrics on constructed traces, and the reference time on hand-checked cases."""

import math

import numpy as np
import pytest

from cob_icm_controller.core.base import BaseConfig, BaseModel
from cob_icm_controller.core.controllers.common import limit_targets
from cob_icm_controller.core.metrics import (
    bang_bang_time,
    compute_metrics,
    dwell_times,
    reference_times,
    settle_summary,
    settle_times,
)
from cob_icm_controller.core.scenarios import make_scenario
from cob_icm_controller.core.sim import simulate

DT = 0.05


def _trace(errors_per_target):
    """Return (t_actual, times, index, error) for targets of the given per-sample errors."""
    index = np.concatenate([np.full(len(e), j) for j, e in enumerate(errors_per_target)])
    error = np.concatenate(errors_per_target).astype(float)
    t_actual = (np.arange(len(index)) + 1) * DT
    starts = np.searchsorted(index, np.arange(len(errors_per_target)))
    times = starts * DT
    return t_actual, times, index, error


def test_settled_at_the_last_entry_into_tolerance_not_the_first_touch():
    # target 0 touches at its 2nd sample, leaves, and stays in from its 5th: settled at 5 dt;
    # target 1 is in at its first sample and stays: dt; target 2 leaves at its last sample
    t_actual, times, index, error = _trace([[9, 0, 9, 9, 0, 0, 0, 0],
                                            [0, 0, 0, 0],
                                            [9, 0, 0, 0, 9]])
    settle, counted = settle_times(t_actual, times, index, error, np.full(len(error), 0.5))
    assert settle[0] == pytest.approx(5 * DT)
    assert settle[1] == pytest.approx(DT)
    assert math.isnan(settle[2])
    assert counted.tolist() == [True, True, True]


def test_target_met_when_it_begins_is_not_counted():
    t_actual, times, index, error = _trace([[0, 0, 0], [9, 0, 0]])
    settle, counted = settle_times(t_actual, times, index, error, np.full(len(error), 0.5),
                                   already=[True, False])
    assert counted.tolist() == [False, True]
    assert settle[1] == pytest.approx(2 * DT)


def test_summary_restricted_mean_counts_unsettled_targets_at_their_dwell():
    settle = np.array([0.1, np.nan, 0.3, 0.2, 5.0])
    counted = np.array([True, True, True, True, False])
    dwell = np.array([0.5, 0.5, 0.5, 0.5, 0.5])
    s = settle_summary(settle, counted, dwell)
    assert s['settled_fraction'] == pytest.approx(0.75)
    assert s['restricted_settle_time'] == pytest.approx((0.1 + 0.5 + 0.3 + 0.2) / 4)
    # lower median of (0.1, 0.2, 0.3, inf)
    assert s['median_settle_time'] == pytest.approx(0.2)
    few = settle_summary(np.array([0.1, np.nan, np.nan]), np.ones(3, bool), np.ones(3))
    assert few['median_settle_time'] is None
    assert few['restricted_settle_time'] == pytest.approx((0.1 + 1 + 1) / 3)


def test_dwell_runs_to_the_next_target():
    t_actual, times, index, _ = _trace([[1] * 10, [1] * 4])
    assert dwell_times(t_actual, times, index) == pytest.approx([0.5, 0.2])


def test_bang_bang_times_by_hand():
    # from rest, 1 rad at 100 rad/s^2 and 24.4 rad/s: the peak sqrt(100) = 10 < 24.4, a
    # triangle of 2 sqrt(d / a) = 0.2 s
    assert bang_bang_time(1.0, 0.0, 24.4, 100.0) == pytest.approx(0.2)
    # 10 rad: peak sqrt(1000) > 24.4: 0.244 s up, 0.244 s down covering 5.9536 rad, the rest
    # 4.0464 rad at 24.4 rad/s = 0.16584 s
    assert bang_bang_time(10.0, 0.0, 24.4, 100.0) == pytest.approx(0.488 + 4.0464 / 24.4)
    # moving away at 10 rad/s from a goal 1 rad behind...: brake 0.1 s (0.5 rad), then 1.5
    # rad back from rest: 2 sqrt(0.015) s
    assert bang_bang_time(-1.0, 10.0, 24.4, 100.0) == pytest.approx(
        0.1 + 2 * math.sqrt(0.015))
    # already there at rest: no time; arriving too fast to stop: overshoot and come back
    assert bang_bang_time(0.0, 0.0, 24.4, 100.0) == 0.0
    assert bang_bang_time(0.1, 10.0, 24.4, 100.0) > 0.1


def test_fig8_first_target_reference_is_set_by_the_right_drive_motors():
    """fig8's first target (rho, phi, theta) = (1, 0, 0.8) from rest: 0.60 s.

    By hand: omega = sin 0.8 / d_max = 0.71736 rad/s, v_x = cos 0.8 = 0.69671 m/s.  The
    front-right axis (0.235, -0.185) moves with (0.69671 + 0.71736 * 0.185, 0.71736 * 0.235)
    = (0.82942, 0.16858) m/s, 0.84638 m/s (the back-right axis the same, mirrored; the left
    ones 0.58865 m/s).  Its drive motor needs (0.84638 - 0.022 * 0.71736) / 0.075 = 11.0746
    rad/s (within 12.267), from rest at 20 rad/s^2: 0.55373 s.  Its steering, 0.20052 rad
    at 100 rad/s^2, takes 2 sqrt(0.20052 / 100) = 0.0896 s.  Plus the 0.01 s delay: 0.5637
    s, rounded up to the next 0.05 s sample: 0.60 s.
    """
    model = BaseModel(BaseConfig())
    target = limit_targets(model, make_scenario('fig8').targets)[1:2]
    assert target[0] == pytest.approx([1.0, 0.0, 0.8])
    z = np.zeros((1, 4))
    ref = reference_times(model, target, z, z, z, delay=0.01, sample_period=DT)
    assert ref == pytest.approx([0.60])
    # the drive acceleration decides: twice its limit takes the drive part to 0.277 s, so
    # the time drops to 0.30 s
    fast = BaseModel(BaseConfig(max_drive_accel=40.0))
    assert reference_times(fast, target, z, z, z, delay=0.01,
                           sample_period=DT) == pytest.approx([0.30])
    # without the rounding: 0.01 + 11.0746 / 20
    exact = reference_times(model, target, z, z, z, delay=0.01, sample_period=1e-6)
    assert exact == pytest.approx([0.01 + 0.553729], abs=2e-6)


def test_reference_takes_the_reversed_wheel_when_that_is_sooner():
    # pure translation along x from rest with every wheel steered to pi: beta + pi = pi is
    # where the wheels are, the drives run backwards; no steering time at all
    model = BaseModel(BaseConfig())
    target = np.array([[0.5, 0.0, 0.0]])
    angle = np.full((1, 4), math.pi)
    z = np.zeros((1, 4))
    t = reference_times(model, target, angle, z, z, delay=0.0, sample_period=1e-6)
    assert t == pytest.approx([0.5 / 0.075 / 20.0], abs=2e-6)
    # the same wheels already rolling backwards at that rate: nothing left to do
    rolling = np.full((1, 4), -0.5 / 0.075)
    t = reference_times(model, target, angle, z, rolling, delay=0.0, sample_period=1e-6)
    assert t == pytest.approx([0.0], abs=2e-6)
    # steered a quarter turn off: 2 sqrt((pi / 2) / 100) = 0.2507 s, shorter than the drive
    quarter = np.full((1, 4), math.pi / 2)
    t = reference_times(model, target, quarter, z, rolling * 0, delay=0.0,
                        sample_period=1e-6)
    assert t == pytest.approx([max(2 * math.sqrt(math.pi / 2 / 100), 0.5 / 0.075 / 20)],
                              abs=2e-6)


def test_reference_of_a_stop_only_stops_the_motors():
    model = BaseModel(BaseConfig())
    steer = np.full((1, 4), 10.0)          # rad/s: 0.1 s to stop at 100 rad/s^2
    drive = np.full((1, 4), 4.0)           # rad/s: 0.2 s at 20 rad/s^2
    t = reference_times(model, np.zeros((1, 3)), np.zeros((1, 4)), steer, drive, delay=0.0,
                        sample_period=1e-6)
    assert t == pytest.approx([0.2], abs=2e-6)


def test_sim_reports_the_settle_and_reference_metrics_for_fig8():
    result = simulate(make_scenario('fig8'), 'sphere')
    m = result.metrics
    for name in ('settled_fraction', 'restricted_settle_time', 'median_settle_time',
                 'reference_settle_time', 'reference_settled_fraction', 'settle_ratio'):
        assert m[name] is not None, name
    assert m['settle_ratio'] == pytest.approx(m['restricted_settle_time']
                                              / m['reference_settle_time'])
    # four counted targets (the start at rest is not); the first from rest takes 0.60 s
    assert m['reference_settle_time'] >= 0.60 / 4
    assert m['restricted_settle_time'] >= m['reference_settle_time'] * 0.9
    assert m['settled_fraction'] * 4 == pytest.approx(4 - m['unsettled_targets'])


def test_estimated_start_states_give_the_recorded_reference_on_fig8():
    # the demo's metrics estimate the start states from the samples; on fig8 they agree
    # with the states the sim recorded to well within a sample
    result = simulate(make_scenario('fig8'), 'paper')
    log = result.log
    m = compute_metrics(result.model, t_actual=log.t + DT, steer_rate_cmd=log.steer_rate_cmd,
                        drive_rate_cmd=log.drive_rate_cmd, steer_angle=log.steer_angle,
                        steer_rate=log.steer_rate, drive_rate=log.drive_rate,
                        target_limited=log.target_limited, target_index=log.target_index,
                        target_times=result.scenario.times)
    assert m['reference_settle_time'] == pytest.approx(
        result.metrics['reference_settle_time'], abs=0.02)
    assert m['restricted_settle_time'] == result.metrics['restricted_settle_time']
