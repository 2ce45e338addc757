"""The sphere controller: limits by construction, redundancy, no saddle, any layout."""

import math

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from cob_icm_controller.core.base import BaseConfig, BaseModel, WheelState
from cob_icm_controller.core.config import load_all
from cob_icm_controller.core.controllers import ControllerConfig, make_controller
from cob_icm_controller.core.plant import PlantConfig, WheelModulePlant
from cob_icm_controller.core.scenarios import Scenario, make_scenario
from cob_icm_controller.core.sim import simulate

DT = 0.05
targets = st.tuples(st.floats(0.0, 1.5), st.floats(-math.pi, math.pi),
                    st.floats(-math.pi / 2, math.pi / 2), st.integers(1, 25))


def _check_limits(cfg: BaseConfig, commands) -> None:
    points = [p for c in commands for p in (c, *c.later)]
    steer = np.array([c.steer_rate for c in points])
    drive = np.array([c.drive_rate for c in points])
    steer_acc = np.array([c.steer_accel for c in points])
    drive_acc = np.array([c.drive_accel for c in points])
    eps = 1 + 1e-9
    assert np.all(np.abs(steer) <= cfg.max_steer_rate * eps)
    assert np.all(np.abs(drive) <= cfg.max_drive_rate * eps)
    assert np.all(np.abs(steer_acc) <= cfg.max_steer_accel * eps)
    assert np.all(np.abs(drive_acc) <= cfg.max_drive_accel * eps)
    # each command ends where the next begins: a plant that follows them never sees a jump
    # it must clip (a one-point command's end is its segment a cycle on, a several-point
    # command's its last point, due when the next takes effect)
    for a, b in zip(commands, commands[1:]):
        if a.later:
            end = a.later[-1]
            assert end.time_from_start == pytest.approx(DT)
            angle, rate, drive_rate = end.steer_angle, end.steer_rate, end.drive_rate
        else:
            angle = a.steer_angle + (a.steer_rate + 0.5 * a.steer_accel * DT) * DT
            rate = a.steer_rate + a.steer_accel * DT
            drive_rate = a.drive_rate + a.drive_accel * DT
        assert np.allclose(angle, b.steer_angle, atol=1e-9)
        assert np.allclose(rate, b.steer_rate, atol=1e-9)
        assert np.allclose(drive_rate, b.drive_rate, atol=1e-9)


def _drive(base: BaseConfig, sequence, start: WheelState | None = None, timeout_at=None):
    model = BaseModel(base)
    ctrl = make_controller('sphere', model, ControllerConfig(), DT)
    plant = WheelModulePlant(base, PlantConfig(), start)
    ctrl.reset(plant.state)
    commands = []
    k = 0
    for rho, phi, theta, hold in sequence:
        for _ in range(hold):
            target = (0.0, phi, theta) if timeout_at is not None and k >= timeout_at else \
                (rho, phi, theta)
            cmd = ctrl.step(np.array(target), plant.state)
            plant.command(cmd)
            plant.advance(DT)
            commands.append(cmd)
            k += 1
    return ctrl, plant, commands


@given(st.lists(targets, min_size=1, max_size=8),
       st.lists(st.floats(-math.pi, math.pi), min_size=4, max_size=4),
       st.one_of(st.none(), st.integers(0, 60)))
@settings(max_examples=40, deadline=None)
def test_random_targets_starts_and_timeouts_never_exceed_a_limit(sequence, angles, timeout):
    base = BaseConfig()
    start = WheelState(np.array(angles), np.zeros(4), np.zeros(4), np.zeros(4))
    _, _, commands = _drive(base, sequence, start, timeout)
    _check_limits(base, commands)


@given(st.lists(targets, min_size=1, max_size=5))
@settings(max_examples=15, deadline=None)
def test_other_layouts_never_exceed_a_limit(sequence):
    for layout in ('tri3', 'hex6'):
        base = load_all(layout)[0]
        _, _, commands = _drive(base, sequence)
        _check_limits(base, commands)


def test_start_from_inconsistent_angles_aligns_without_a_jump():
    base = BaseConfig()
    start = WheelState(np.array([0.3, -1.2, 2.0, 0.7]), np.zeros(4), np.zeros(4), np.zeros(4))
    ctrl, plant, commands = _drive(base, [(1.0, 0.0, 0.0, 60)], start)
    np.testing.assert_allclose(commands[0].steer_angle, start.steer_angle)
    _check_limits(base, commands)
    # aligned and driving straight ahead by the end, wheels agreeing
    state = plant.state
    twist, slip = BaseModel(base).forward(state.steer_angle, state.steer_rate, state.drive_rate)
    assert slip < 1e-3
    assert twist[0] == pytest.approx(0.92, abs=0.02)
    assert not ctrl.aligning


def test_restart_while_rolling_continues_without_a_step():
    base = BaseConfig()
    model = BaseModel(base)
    rolling = simulate(make_scenario('fig8', duration=2.0), 'sphere')
    last = rolling.log
    state = WheelState(last.steer_angle[-1], last.steer_rate[-1], np.zeros(4),
                       last.drive_rate[-1])
    ctrl = make_controller('sphere', model, ControllerConfig(), DT)
    ctrl.reset(state)
    cmd = ctrl.step(np.array([1.0, 0.0, 0.8]), state)
    np.testing.assert_allclose(cmd.steer_angle, state.steer_angle)
    np.testing.assert_allclose(cmd.drive_rate, state.drive_rate, atol=1e-12)
    assert not ctrl.aligning


def test_reversal_flips_the_drives_instead_of_steering():
    result = simulate(make_scenario('reversal'), 'sphere')
    log = result.log
    # forward (from 0.5 s) then backward (from 3 s): in 1.5..5.5 s no wheel steers
    window = (log.t >= 1.5) & (log.t < 5.5)
    assert np.abs(log.steer_rate_cmd[window]).max() < 1e-6
    assert log.drive_rate_cmd[window].max() > 10 and log.drive_rate_cmd[window].min() < -10
    assert result.metrics['unsettled_targets'] == 0


def test_target_behind_a_singular_region_is_reached():
    sphere = simulate(make_scenario('behind'), 'sphere').metrics
    paper = simulate(make_scenario('behind'), 'paper').metrics
    assert sphere['unsettled_targets'] == 0
    assert paper['unsettled_targets'] >= 1        # the paper's controller stops at the saddle


def test_no_dive_into_a_singular_region_at_20_hz():
    model = BaseModel()
    ctrl = make_controller('sphere', model, ControllerConfig(), DT)
    plant = WheelModulePlant(model.config)
    ctrl.reset(plant.state)
    scenario = make_scenario('random', 120.0, seed=7)
    closest = []
    for k in range(int(120.0 / DT)):
        cmd = ctrl.step(scenario.target(k * DT), plant.state)
        plant.command(cmd)
        plant.advance(DT)
        closest.append(math.acos(min(1.0, float(np.max(ctrl.singular @ ctrl.n)))))
    clearance = ctrl.gains.clearance
    assert min(closest) > 0.5 * clearance
    # at the boundary it settles, it does not oscillate with growing amplitude
    inside = np.array(closest) < clearance
    assert inside.mean() < 0.02


def test_bad_gain_names_itself():
    from cob_icm_controller.core.controllers import SphereGains
    with pytest.raises(ValueError, match='sphere_clearance'):
        SphereGains(clearance=-1.0)


@pytest.mark.parametrize('target', [(0.6, 0.5, 0.3), (0.8, 0.0, 0.8), (0.5, 2.0, -1.0)])
def test_slip_is_numerical_once_the_icm_is_still(target):
    # one point per cycle is a quadratic per motor, and along a moving ICM the wheels' exact
    # angles are not all quadratic in time: while the ICM moves some slip is left (small);
    # once it stands the wheels agree to rounding error
    scenario = Scenario('still', np.array([0.0]), np.array([target]), 6.0)
    result = simulate(scenario, 'sphere')
    _, slip = result.model.forward(result.log.steer_angle, result.log.steer_rate,
                                   result.log.drive_rate)
    assert result.metrics['unsettled_targets'] == 0
    assert slip[-40:].max() < 1e-12                   # the last 2 s
    assert slip.max() < 1e-3
    assert result.metrics['plant_clipped_steps'] == 0
