"""The sphere controller's several-point commands: every point is one twist's wheel state."""

import dataclasses

import numpy as np
import pytest

from cob_icm_controller.core.base import BaseConfig, BaseModel
from cob_icm_controller.core.controllers import ControllerConfig, make_controller
from cob_icm_controller.core.plant import PlantConfig, WheelModulePlant
from cob_icm_controller.core.scenarios import make_scenario
from cob_icm_controller.core.sim import simulate

DT = 0.05


def _config(points: int) -> ControllerConfig:
    config = ControllerConfig()
    return dataclasses.replace(config, sphere=dataclasses.replace(config.sphere, points=points))


def test_every_point_of_a_command_is_one_twist():
    base = BaseConfig()
    model = BaseModel(base)
    ctrl = make_controller('sphere', model, _config(6), DT)
    plant = WheelModulePlant(base, PlantConfig())
    ctrl.reset(plant.state)
    scenario = make_scenario('random', 10.0, seed=4)
    several = 0
    for k in range(200):
        cmd = ctrl.step(scenario.target(k * DT))
        points = (cmd, *cmd.later)
        if cmd.later:
            several += 1
            times = [p.time_from_start for p in points]
            assert times == pytest.approx(np.linspace(0.0, DT, 6))
            for p in points:
                _, slip = model.forward(p.steer_angle, p.steer_rate, p.drive_rate)
                assert slip < 1e-9
        plant.command(cmd)
        plant.advance(DT)
    assert several > 150            # all but the start-up and last-resort cycles


def test_several_points_let_the_wheels_agree_while_the_icm_moves():
    one = simulate(make_scenario('fig8'), 'sphere', controller_config=_config(1)).metrics
    six = simulate(make_scenario('fig8'), 'sphere', controller_config=_config(6)).metrics
    assert one['max_slip'] > 1e-4
    assert six['max_slip'] < 1e-4
    assert six['plant_clipped_steps'] == 0
    assert six['steer_rate_violations'] == six['drive_rate_violations'] == 0


def test_one_point_is_one_segment_a_cycle():
    model = BaseModel(BaseConfig())
    ctrl = make_controller('sphere', model, _config(1), DT)
    ctrl.reset(WheelModulePlant(BaseConfig(), PlantConfig()).state)
    for _ in range(20):
        assert ctrl.step(np.array([1.0, 0.5, 0.3])).later == ()
        assert ctrl.point_rows() is None
