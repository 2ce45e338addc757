"""Base kinematics: hand-derived values and properties (eq 9-13)."""

import math

from hypothesis import given, strategies as st
import numpy as np
from numpy.testing import assert_allclose
import pytest

from cob_icm_controller.core.angles import diff
from cob_icm_controller.core.base import BaseConfig, BaseModel, ConfigError
from cob_icm_controller.core.icm import icm_to_twist
import numpy_oracles as oracle

MODEL = BaseModel(BaseConfig())
twists = st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-2, 2)).filter(
    lambda t: math.hypot(t[0], t[1]) + abs(t[2]) > 1e-3)


def test_cob3_singular_points_by_hand():
    # wheel fl at (0.235, 0.185): phi_a = atan2(0.185, 0.235), d_a = 0.2991 m, d_max = 1 m
    phi_a = math.atan2(0.185, 0.235)
    theta_s = math.atan(1.0 / math.hypot(0.235, 0.185))
    assert theta_s == pytest.approx(1.2802, abs=1e-4)
    points = MODEL.singular_points()
    assert points.shape == (8, 2)
    assert_allclose(points[0], [phi_a - math.pi / 2, theta_s])
    assert_allclose(points[1], [phi_a + math.pi / 2, -theta_s])
    # the four points above the plane, by symmetry of the rectangle
    upper = np.sort(points[0::2, 0])
    assert_allclose(upper, [-(math.pi / 2 + phi_a), -(math.pi / 2 - phi_a),
                            math.pi / 2 - phi_a, math.pi / 2 + phi_a], atol=1e-12)
    assert_allclose(upper[2], 0.9039, atol=1e-4)
    assert_allclose(points[1::2, 1], -theta_s)


def test_singular_point_puts_icm_on_its_axis():
    for i, (phi, theta) in enumerate(MODEL.singular_points()):
        twist = icm_to_twist(1.0, phi, theta, MODEL.d_max)
        distance = MODEL.icm_axis_distance(twist)
        assert distance[i // 2] == pytest.approx(0.0, abs=1e-12)
        assert np.all(np.delete(distance, i // 2) > 0.2)


def test_pure_translation_steers_all_wheels_alike():
    twist = np.array([0.3, 0.4, 0.0])
    angle, sign = oracle.steer_angles(MODEL, MODEL.axis_velocity(twist), np.zeros(4))
    assert_allclose(angle, math.atan2(0.4, 0.3))
    assert_allclose(sign, 1.0)
    drive = oracle.drive_rates(MODEL, twist, angle, np.zeros(4))
    assert_allclose(drive, 0.5 / 0.075)


def test_pure_rotation_points_every_wheel_tangentially():
    twist = np.array([0.0, 0.0, 1.0])
    angle, sign = oracle.steer_angles(MODEL, MODEL.axis_velocity(twist), np.zeros(4))
    radial = np.arctan2(MODEL.y, MODEL.x)
    # the rolling direction is perpendicular to the axis's position vector
    assert_allclose(np.cos(angle - radial), 0.0, atol=1e-12)
    # and the wheel speed is omega times the axis distance, minus the offset's own turn
    drive = oracle.drive_rates(MODEL, twist, angle, np.zeros(4))
    expected = (sign * MODEL.d_a * 1.0 - 0.022 * 1.0) / 0.075
    assert_allclose(drive, expected)


def test_drive_compensation_of_module_turning_on_the_spot():
    # base at rest, each module turning at 2 rad/s: the off-centred contact point travels
    # backwards at d_w * 2 along the rolling direction, so the wheel must roll with it;
    # the drive motor also has to cancel the gear coupling
    steer_rate = np.full(4, 2.0)
    drive = oracle.drive_rates(MODEL, np.zeros(3), np.zeros(4), steer_rate)
    assert_allclose(drive, -0.022 * 2.0 / 0.075 + 0.5 * 2.0)
    twist, slip = MODEL.forward(np.zeros(4), steer_rate, drive)
    assert_allclose(twist, 0.0, atol=1e-12)
    assert slip == pytest.approx(0.0, abs=1e-12)
    # without the compensation the base would move or the wheels scrub
    moved, slip_plain = MODEL.forward(np.zeros(4), steer_rate, np.zeros(4))
    assert np.linalg.norm(moved) + slip_plain > 1e-2


@given(twists, st.lists(st.floats(-3, 3), min_size=4, max_size=4),
       st.lists(st.floats(-5, 5), min_size=4, max_size=4))
def test_forward_inverts_inverse_with_zero_slip(twist, current, steer_rate):
    twist = np.array(twist)
    angle, _ = oracle.steer_angles(MODEL, MODEL.axis_velocity(twist), np.array(current))
    drive = oracle.drive_rates(MODEL, twist, angle, np.array(steer_rate))
    back, slip = MODEL.forward(angle, np.array(steer_rate), drive)
    assert_allclose(back, twist, atol=1e-9)
    assert slip == pytest.approx(0.0, abs=1e-9)


def test_disagreeing_wheels_give_slip():
    # all wheels forward, one of them steered sideways
    angle = np.array([0.0, 0.0, 0.0, math.pi / 2])
    _, slip = MODEL.forward(angle, np.zeros(4), np.full(4, 5.0))
    assert slip > 0.1


@given(twists, st.lists(st.floats(-10, 10), min_size=4, max_size=4))
def test_steer_angle_is_the_nearer_of_psi_and_psi_plus_pi(twist, current):
    current = np.array(current)
    v = MODEL.axis_velocity(np.array(twist))
    angle, sign = oracle.steer_angles(MODEL, v, current)
    assert np.all(np.abs(angle - current) <= math.pi / 2 + 1e-9)
    # the chosen direction, with its sign, is the axis velocity's direction
    psi = np.arctan2(v[:, 1], v[:, 0])
    assert_allclose(np.cos(diff(angle + np.where(sign < 0, math.pi, 0.0), psi)), 1.0)


@given(st.floats(-math.pi, math.pi), st.floats(-1.2, 1.2), st.floats(-3, 3), st.floats(-3, 3))
def test_eq10_steer_rate_is_derivative_of_eq9(phi, theta, phi_dot, theta_dot):
    h = 1e-6
    u0 = MODEL.axis_direction(phi, theta)
    u1 = MODEL.axis_direction(phi + h * phi_dot, theta + h * theta_dot)
    norm = np.hypot(u0[:, 0], u0[:, 1])
    if norm.min() < 0.05:          # too close to a singular point for a finite difference
        return
    numeric = diff(np.arctan2(u1[:, 1], u1[:, 0]), np.arctan2(u0[:, 1], u0[:, 0])) / h
    analytic = oracle.icm_steering(MODEL, phi, theta, phi_dot, theta_dot)[2]
    assert_allclose(analytic, numeric, rtol=1e-4, atol=1e-3)


@given(st.floats(-math.pi, math.pi), st.floats(-math.pi / 2, math.pi / 2))
def test_max_rho_drives_the_busiest_wheel_at_its_limit(phi, theta):
    rho = float(MODEL.max_rho(phi, theta))
    twist = icm_to_twist(rho, phi, theta, MODEL.d_max)
    peak = 0.0
    for current in (np.zeros(4), np.full(4, math.pi)):     # either drive direction
        angle, _ = oracle.steer_angles(MODEL, MODEL.axis_velocity(twist), current)
        peak = max(peak, float(np.abs(oracle.drive_rates(MODEL, twist, angle, np.zeros(4))).max()))
    assert peak <= 12.267 * (1 + 1e-9)
    assert peak >= 12.267 * 0.85      # not needlessly conservative


def test_icm_axis_distance_matches_eq2():
    twist = icm_to_twist(1.0, 0.4, 0.9, 1.0)
    x_icm = np.array([-twist[1] / twist[2], twist[0] / twist[2]])
    expected = np.hypot(x_icm[0] - MODEL.x, x_icm[1] - MODEL.y)
    assert_allclose(MODEL.icm_axis_distance(twist), expected)
    assert np.all(np.isinf(MODEL.icm_axis_distance(np.array([1.0, 0.0, 0.0]))))


@given(st.floats(-math.pi, math.pi), st.floats(-1.5, 1.5))
def test_fit_icm_recovers_configuration_from_wheel_angles(phi, theta):
    u = MODEL.axis_direction(phi, theta)
    if np.hypot(u[:, 0], u[:, 1]).min() < 0.05:
        return
    angles = np.arctan2(u[:, 1], u[:, 0]) + np.array([0, math.pi, 0, -math.pi])  # mod pi
    fit_phi, fit_theta, err = MODEL.fit_icm(angles)
    assert err < 1e-4
    u_fit = MODEL.axis_direction(fit_phi, fit_theta)
    # same steering angles mod pi
    cross = u[:, 0] * u_fit[:, 1] - u[:, 1] * u_fit[:, 0]
    assert_allclose(cross / np.hypot(*u.T) / np.hypot(*u_fit.T), 0.0, atol=1e-3)


@pytest.mark.parametrize('kwargs, name', [
    ({'wheel_radius': 0.0}, 'wheel_radius'),
    ({'max_steer_rate': float('nan')}, 'max_steer_rate'),
    ({'d_max': -1.0}, 'd_max'),
    ({'axes': ((0.1, 0.1), (0.2, 0.2))}, 'axes'),
])
def test_bad_config_names_the_parameter(kwargs, name):
    with pytest.raises(ConfigError, match=name):
        BaseConfig(**kwargs)


def test_any_layout_three_and_six_wheels():
    for axes in (((0.3, 0.0), (-0.15, 0.26), (-0.15, -0.26)),
                 tuple((0.4 * math.cos(a), 0.3 * math.sin(a))
                       for a in np.linspace(0, 2 * math.pi, 6, endpoint=False))):
        model = BaseModel(BaseConfig(axes=axes))
        assert model.singular_points().shape == (2 * len(axes), 2)
        twist = np.array([0.2, -0.1, 0.5])
        angle, _ = oracle.steer_angles(model, model.axis_velocity(twist), np.zeros(len(axes)))
        drive = oracle.drive_rates(model, twist, angle, np.zeros(len(axes)))
        back, slip = model.forward(angle, np.zeros(len(axes)), drive)
        assert_allclose(back, twist, atol=1e-12)
        assert slip < 1e-12
