"""A rebuilt controller core takes over the motion of the one it replaces (continue_from)."""

import dataclasses

import numpy as np
import pytest

from cob_icm_controller.core.base import BaseConfig, BaseModel, WheelState
from cob_icm_controller.core.controllers import ControllerConfig, make_controller

MODEL = BaseModel(BaseConfig())
DT = 0.02
TARGET = np.array([0.3, 0.5, 0.2])


def _moving(name: str, model=MODEL, config=None, cycles: int = 60):
    """Return a core of kind ``name`` that has driven towards TARGET for some cycles."""
    core = make_controller(name, model, config or ControllerConfig(), DT)
    core.reset(WheelState.zeros(model.n))
    for _ in range(cycles):
        core.step(TARGET)
    return core


def _assert_same_command(a, b):
    for field in ('steer_angle', 'steer_rate', 'steer_accel', 'drive_angle', 'drive_rate',
                  'drive_accel'):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=field)


@pytest.mark.parametrize('name', ['paper', 'direct'])
def test_a_gain_change_keeps_the_controlled_icm_and_the_last_set_points(name):
    old = _moving(name)
    assert old.icm[0] > 0.05                         # really moving
    new = make_controller(name, MODEL, ControllerConfig(rho_gain=old.config.rho_gain * 2), DT)
    new.continue_from(old)
    np.testing.assert_array_equal(new.icm, old.icm)
    assert (new.phi_dot, new.theta_dot) == (old.phi_dot, old.theta_dot)
    assert new.rho_control.rho_dot == old.rho_control.rho_dot
    _assert_same_command(new.last, old.last)
    # the next cycles of both go on from there within the base's limits: no jump
    limit = MODEL.config.max_steer_accel * DT * 1.01
    for core in (old, new):
        before = core.last
        after = core.step(TARGET)
        assert np.max(np.abs(after.steer_rate - before.steer_rate)) <= limit


def test_another_controller_starts_from_where_the_last_command_leads():
    old = _moving('paper')
    planned = old.planned_state()
    new = make_controller('direct', MODEL, ControllerConfig(), DT)
    new.continue_from(old)
    np.testing.assert_array_equal(new.last.steer_angle, planned.steer_angle)
    np.testing.assert_array_equal(new.last.steer_rate, planned.steer_rate)
    np.testing.assert_array_equal(new.last.drive_rate, planned.drive_rate)
    assert new.icm[0] == pytest.approx(old.icm[0], rel=1e-6)


def test_another_icm_scale_starts_from_the_wheel_states_too():
    old = _moving('paper')
    other = BaseModel(dataclasses.replace(BaseConfig(), d_max=MODEL.config.d_max * 1.5))
    new = make_controller('paper', other, ControllerConfig(), DT)
    new.continue_from(old)
    np.testing.assert_array_equal(new.last.steer_angle, old.planned_state().steer_angle)
    assert new.rho_control.rho_dot == 0.0 and new.phi_dot == 0.0       # as after reset
    assert old.rho_control.rho_dot != 0.0 or old.phi_dot != 0.0


def test_a_sphere_core_plans_afresh_from_the_wheel_states_even_after_a_sphere_core():
    old = _moving('sphere')
    planned = old.planned_state()
    new = make_controller('sphere', MODEL, ControllerConfig(), DT)
    new.continue_from(old)
    np.testing.assert_array_equal(new.psi, planned.steer_angle)
    np.testing.assert_array_equal(new.w_s, planned.steer_rate)
    np.testing.assert_array_equal(new.drive_angle, planned.drive_angle)
