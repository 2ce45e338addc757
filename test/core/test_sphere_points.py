"""The sphere controller's several-point commands: every point is one twist's wheel state."""

import dataclasses

import numpy as np
import pytest

from cob_icm_controller.core.base import BaseConfig, BaseModel, WheelState
from cob_icm_controller.core.controllers import ControllerConfig, make_controller
from cob_icm_controller.core.icm import twist_norm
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


# Wheel states met on the 2 h `random` run (seed 1) with six points a command, a cycle
# before the controller went wrong there, and the targets that followed (each for
# `cycles` cycles).  A controller reset from them, on a plant without command delay (so
# that the plant follows the very first command), meets the same situation.
_DRIVE_BEYOND_ROOM = dict(
    # at speed, a new target that turns: the drive-rate room shrinks below a drive's rate
    # by more than one cycle's acceleration
    angle=[-5.277114577205089, -5.09315921235011, -11.105610850129583, -4.885501455843756],
    rate=[0.07937909062115282, 0.07495107858626117, 0.10640160801033618, 0.15838209890448954],
    drive=[-8.362083613367794, -11.96711407732725, -11.182547049027415, -7.179161902327967],
    targets=[([1.0, -1.3583838921738032, -0.5153146156332784], 10)])
_NEAR_AXIS = dict(
    # a new target at speed that has the ICM turn round close to a steering axis
    angle=[66.78140508016416, 79.26128596266963, 10.085794364547795, 10.171201918100579],
    rate=[0.9198461849844652, -0.2655287907968859, -1.0681799987233387, 0.08613555140941646],
    drive=[6.563863331785482, 5.813390084237801, 6.090200280308934, 6.801177625633863],
    targets=[([1.0, 3.032424934283638, 0.41916414515679024], 10),
             ([1.0, -2.7851802954867373, 1.551333493641065], 10),
             ([1.0, -2.8243443710767817, -0.21473173918362476], 10)])
_NEAR_AXIS_2 = dict(
    angle=[50.201088578647955, 44.19431638704379, 0.26932711677232624, 12.483850663111092],
    rate=[1.6708639758885822, 0.48617016786539685, 0.3035264436150461, 2.23406247043092],
    drive=[-5.7302973343021835, -6.09978142285322, -4.857114340781381, -4.299547687736352],
    targets=[([1.0, -2.2011096051611108, -1.0202037038687954], 5),
             ([1.0, -0.2113405648009996, 0.26411836973035574], 10),
             ([1.0, -0.19241915969881562, -1.1720719491538762], 10),
             ([1.0, -1.9688867656172084, -1.1217049046732868], 5)])


def _run_case(case):
    """Run the case; return the plant, the controller, the slip and the ICM's distance.

    Both are sampled at every plant step (10 ms), the distance to the nearest steering
    axis only while the base moves.
    """
    base = BaseConfig()
    model = BaseModel(base)
    n = model.n
    state = WheelState(np.array(case['angle']), np.array(case['rate']), np.zeros(n),
                       np.array(case['drive']))
    plant = WheelModulePlant(base, PlantConfig(delay=0.0), state)
    ctrl = make_controller('sphere', model, _config(6), DT)
    ctrl.reset(plant.state)
    assert not ctrl.aligning
    slips, distances = [], []
    for target, cycles in case['targets']:
        for _ in range(cycles):
            plant.command(ctrl.step(np.array(target)))
            for _ in range(5):
                st = plant.advance(DT / 5)
                twist, slip = model.forward(st.steer_angle, st.steer_rate, st.drive_rate)
                slips.append(float(slip))
                if twist_norm(twist, model.d_max) > 0.01 * base.max_wheel_speed:
                    distances.append(float(model.icm_axis_distance(twist).min()))
    return plant, ctrl, np.array(slips), np.array(distances)


def test_a_drive_beyond_the_shrunk_room_comes_back_within_its_acceleration():
    plant, ctrl, slips, _ = _run_case(_DRIVE_BEYOND_ROOM)
    assert plant.clipped_steps == 0
    assert ctrl.clipped_cycles == 0
    assert slips.max() < 1e-4


@pytest.mark.parametrize('case', [_NEAR_AXIS, _NEAR_AXIS_2], ids=['fast-turn', 'fast-turn-2'])
def test_the_icm_brakes_in_time_near_a_steering_axis(case):
    plant, ctrl, slips, distances = _run_case(case)
    assert plant.clipped_steps == 0
    assert ctrl.clipped_cycles == 0
    assert slips.max() < 1e-4
    assert distances.min() > 0.06          # m; the paper controller's on the 2 h run
