"""The tempo controller: one twist for every wheel, within the limits, points per cycle."""

import math

import numpy as np
import pytest

from cob_icm_controller.core.base import BaseConfig, BaseModel
from cob_icm_controller.core.controllers import ControllerConfig, make_controller
from cob_icm_controller.core.scenarios import make_scenario
from cob_icm_controller.core.sim import simulate

BASE = BaseConfig()


def _plan_samples(ctrl, step=0.002):
    end = ctrl._segments[-1][3] if ctrl._segments else 0.0
    times = np.arange(0.0, end + 0.1, step)
    return times, [ctrl._sample(t) for t in times]


@pytest.mark.parametrize('seed', [1, 2])
def test_plans_keep_every_wheel_on_one_twist_within_the_limits(seed):
    model = BaseModel(BASE)
    ctrl = make_controller('tempo', model, ControllerConfig(), 0.05)
    targets = make_scenario('random', 4.0, seed=seed).targets
    for target in targets:
        ctrl.step(target)
        start = ctrl._sample(0.0)
        times, samples = _plan_samples(ctrl)
        angle = np.array([s[2] for s in samples])
        rate = np.array([s[3] for s in samples])
        drive = np.array([s[5] for s in samples])
        # the wheels agree: the least-squares twist of their states leaves no slip
        _, slip = model.forward(angle, rate, drive)
        assert slip.max() < 1e-9
        assert np.abs(rate).max() <= BASE.max_steer_rate * (1 + 1e-6)
        assert np.abs(drive).max() <= BASE.max_drive_rate * (1 + 1e-6)
        # accelerations from the sampled rates: the plan keeps the limits times MARGIN at
        # its grid points and checks three points per cell; in between a cell can still go
        # up to about 10 % over the limit (which the plant clips): bounded here, not zero
        steer_acc = np.abs(np.diff(rate, axis=0)).max() / 0.002
        drive_acc = np.abs(np.diff(drive, axis=0)).max() / 0.002
        assert steer_acc <= BASE.max_steer_accel * 1.15
        assert drive_acc <= BASE.max_drive_accel * 1.15
        # the new plan starts where the old one stood: no jump in any wheel state
        assert np.allclose(angle[0], start[2]) and np.allclose(rate[0], start[3])
        for _ in range(3):
            ctrl.step(target)


def test_fig8_first_target_from_rest_within_its_reference_and_wheels_agree():
    result = simulate(make_scenario('fig8'), 'tempo')
    m = result.metrics
    assert m['steer_rate_violations'] == 0 and m['drive_rate_violations'] == 0
    assert m['settled_fraction'] == 1.0
    assert m['max_slip'] < 1e-3
    # the first target (from rest, reference 0.60 s): turn 0.13 s at rest, then drive up
    log = result.log
    k = np.searchsorted(log.target_index, 1)
    err = np.abs(log.drive_rate[k:k + 20] - log.drive_rate[k + 19]).max(axis=1)
    settled = np.argmax(err < 0.05 * 11.07) + 1
    assert settled * 0.05 <= 1.5 * 0.60


def test_more_points_per_cycle_less_slip_on_fig8():
    from cob_icm_controller.core.controllers.tempo import TempoController
    slips = []
    try:
        for points in (0, 5):
            TempoController.points = points
            slips.append(simulate(make_scenario('fig8'), 'tempo').metrics['max_slip'])
    finally:
        TempoController.points = 5
    assert slips[1] < 0.1 * slips[0]
    assert math.isfinite(slips[0])
