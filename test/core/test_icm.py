"""The spherical ICM representation (eq 1-8)."""

import math

from hypothesis import given, strategies as st
import numpy as np
from numpy.testing import assert_allclose
import pytest

from cob_icm_controller.core.icm import icm_cartesian, icm_to_twist, twist_norm, twist_to_icm

speed = st.floats(-3.0, 3.0, allow_nan=False)


def test_translation_forward_is_origin_of_plane():
    icm = twist_to_icm([0.5, 0.0, 0.0], d_max=1.0)
    assert_allclose([icm.rho, icm.phi, icm.theta], [0.5, 0.0, 0.0])


def test_strafe_left_is_phi_half_pi():
    icm = twist_to_icm([0.0, 0.3, 0.0], d_max=1.0)
    assert_allclose([icm.rho, icm.phi, icm.theta], [0.3, math.pi / 2, 0.0])


def test_pure_rotation_is_pole_and_keeps_previous_phi():
    icm = twist_to_icm([0.0, 0.0, -2.0], d_max=0.5, phi_prev=1.1, theta_prev=0.3)
    assert_allclose([icm.rho, icm.phi, icm.theta], [1.0, 1.1, -math.pi / 2])
    assert not icm.phi_defined and icm.theta_defined


def test_rest_keeps_both_previous_angles():
    icm = twist_to_icm([0.0, 0.0, 0.0], d_max=1.0, phi_prev=-2.0, theta_prev=0.7)
    assert_allclose([icm.rho, icm.phi, icm.theta], [0.0, -2.0, 0.7])
    assert not icm.phi_defined and not icm.theta_defined


def test_fig8_words_fit_d_max_one():
    # theta = 0.8: forward-driven left turn with the ICM ~0.97 m to the left
    twist = icm_to_twist(1.0, 0.0, 0.8, d_max=1.0)
    x, y = icm_cartesian(twist)
    assert x == pytest.approx(0.0, abs=1e-12)
    assert y == pytest.approx(1.0 / math.tan(0.8))


@given(speed, speed, speed, st.floats(0.1, 5.0))
def test_round_trip_twist(vx, vy, w, d_max):
    twist = np.array([vx, vy, w])
    icm = twist_to_icm(twist, d_max)
    back = icm_to_twist(icm.rho, icm.phi, icm.theta, d_max)
    assert_allclose(back, twist, atol=1e-9)
    assert icm.rho == pytest.approx(float(twist_norm(twist, d_max)))
    assert -math.pi <= icm.phi < math.pi
    assert -math.pi / 2 <= icm.theta <= math.pi / 2


@given(st.floats(0.01, 3.0), st.floats(-math.pi, math.pi - 1e-9),
       st.floats(-math.pi / 2 + 1e-6, math.pi / 2 - 1e-6), st.floats(0.1, 5.0))
def test_round_trip_icm_where_defined(rho, phi, theta, d_max):
    icm = twist_to_icm(icm_to_twist(rho, phi, theta, d_max), d_max)
    assert_allclose([icm.rho, icm.theta], [rho, theta], atol=1e-9)
    assert math.remainder(icm.phi - phi, 2 * math.pi) == pytest.approx(0.0, abs=1e-7)


def test_vectorised_over_leading_shape():
    twists = np.random.default_rng(0).normal(size=(5, 7, 3))
    icm = twist_to_icm(twists, 1.0)
    assert icm.rho.shape == (5, 7)
    assert_allclose(icm_to_twist(icm.rho, icm.phi, icm.theta, 1.0), twists, atol=1e-12)


def test_bad_shape_is_refused():
    with pytest.raises(ValueError, match='3 components'):
        twist_to_icm([1.0, 2.0], 1.0)
