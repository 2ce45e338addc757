"""Wheel odometry: hand-derived motions, slip-driven covariance, agreement with the plant."""

import math

import numpy as np
import pytest

from cob_icm_controller.core.base import BaseConfig, BaseModel, WheelCommand
from cob_icm_controller.core.odometry import TWIST_VARIANCE_FLOOR, WheelOdometry, integrate_pose
from cob_icm_controller.core.plant import WheelModulePlant
import numpy_oracles as oracle

MODEL = BaseModel(BaseConfig())


def straight(speed: float):
    """Wheel states of a pure translation along x at ``speed`` m/s."""
    n = MODEL.n
    return np.zeros(n), np.zeros(n), np.full(n, speed / MODEL.r)


def test_translation_integrates_to_speed_times_time() -> None:
    odom = WheelOdometry(MODEL)
    for k in range(101):                                  # 1 s at 100 Hz
        odom.update(*straight(0.5), k * 10_000_000)
    np.testing.assert_allclose(odom.pose, [0.5, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(odom.twist, [0.5, 0.0, 0.0], atol=1e-12)
    assert odom.slip < 1e-12


def test_rotation_on_the_spot_with_offset_and_coupling() -> None:
    """Wheels tangent to the circle, drive rates compensated: pure omega, no slip."""
    omega = 0.8
    twist = np.array([0.0, 0.0, omega])
    steer, _ = oracle.steer_angles(MODEL, MODEL.axis_velocity(twist), np.zeros(MODEL.n))
    steer_rate = np.zeros(MODEL.n)
    drive = oracle.drive_rates(MODEL, twist, steer, steer_rate)
    odom = WheelOdometry(MODEL)
    for k in range(51):                                   # 0.5 s
        odom.update(steer, steer_rate, drive, k * 10_000_000)
    np.testing.assert_allclose(odom.pose, [0.0, 0.0, 0.4], atol=1e-9)
    assert odom.slip < 1e-9
    assert odom.twist_variance[0] == pytest.approx(TWIST_VARIANCE_FLOOR)


def test_disagreeing_wheels_raise_the_covariance() -> None:
    odom = WheelOdometry(MODEL)
    steer, rate, drive = straight(0.5)
    drive = drive.copy()
    drive[0] *= 1.2                                       # one wheel rolls 20 % faster
    odom.update(steer, rate, drive, 0)
    odom.update(steer, rate, drive, 100_000_000)
    assert odom.slip > 0.01
    assert odom.twist_covariance()[0] == pytest.approx(odom.slip ** 2 + TWIST_VARIANCE_FLOOR)
    assert odom.pose_covariance()[0] > 0.0
    assert odom.pose_covariance()[35] > 0.0


def test_old_measurements_are_ignored() -> None:
    odom = WheelOdometry(MODEL)
    assert odom.update(*straight(0.3), 1000)
    assert not odom.update(*straight(0.3), 1000)
    assert not odom.update(*straight(0.3), 999)
    assert odom.updates == 1


def test_arc_is_exact_for_constant_twist() -> None:
    pose = integrate_pose((0.0, 0.0, 0.0), (1.0, 0.0, math.pi / 2), 1.0)   # quarter circle
    r = 1.0 / (math.pi / 2)
    np.testing.assert_allclose(pose, [r, r, math.pi / 2], atol=1e-12)


def test_odometry_follows_a_plant_driven_on_a_curve() -> None:
    """The plant's wheels on a curve, odometry against the twist integrated finely."""
    plant = WheelModulePlant(MODEL.config)
    twist = np.array([0.3, 0.1, 0.4])
    steer, _ = oracle.steer_angles(MODEL, MODEL.axis_velocity(twist), np.zeros(MODEL.n))
    drive = oracle.drive_rates(MODEL, twist, steer, np.zeros(MODEL.n))
    z = np.zeros(MODEL.n)
    odom = WheelOdometry(MODEL)
    truth = np.zeros(3)
    last = None
    for k in range(300):
        plant.command(WheelCommand(steer, z, z, z, drive, z))
        state = plant.advance(0.01)
        odom.update(state.steer_angle, state.steer_rate, state.drive_rate, (k + 1) * 10**7)
        now, _ = MODEL.forward(state.steer_angle, state.steer_rate, state.drive_rate)
        if last is not None:
            truth = integrate_pose(truth, 0.5 * (last + now), 0.01)
        last = now
    np.testing.assert_allclose(odom.pose, truth, atol=1e-12)
    assert np.hypot(*odom.pose[:2]) > 0.3


@pytest.mark.parametrize('config', [BaseConfig(), BaseConfig(
    axes=((0.3, 0.0), (-0.2, 0.25), (-0.2, -0.25)), wheel_offset=-0.03,
    steer_drive_coupling=-0.7)])
def test_float_fit_equals_the_model_forward_kinematics(config) -> None:
    from cob_icm_controller.core.odometry import forward_values
    model = BaseModel(config)
    rng = np.random.default_rng(5)
    for _ in range(200):
        steer, steer_rate, drive = rng.uniform(-4, 4, (3, model.n))
        twist, slip = forward_values(model, steer, steer_rate, drive)
        want, want_slip = model.forward(steer, steer_rate, drive)
        np.testing.assert_allclose(twist, want, rtol=1e-12, atol=1e-12)
        assert slip == pytest.approx(float(want_slip), rel=1e-9, abs=1e-12)
