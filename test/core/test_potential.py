"""Repulsive and attractive forces (eq 16-21)."""

import math

from hypothesis import given, strategies as st
import numpy as np
from numpy.testing import assert_allclose
import pytest

from cob_icm_controller.core.angles import diff
from cob_icm_controller.core.potential import (
    PotentialGains,
    ellipsoidal_distance,
    repulsive_potential,
)
from numpy_oracles import attractive_force, repulsive_force

GAINS = PotentialGains()
SINGLE = np.array([[0.9, 1.28]])
points = st.tuples(st.floats(-math.pi, math.pi), st.floats(-math.pi / 2, math.pi / 2))


def test_fig7_gains_are_the_defaults():
    assert (GAINS.k_p, GAINS.eta, GAINS.r_0, GAINS.a, GAINS.b) == (6.0, 8.0, 1.4, 0.5, 0.15)


@given(points)
def test_repulsion_is_zero_outside_r0(x):
    r = ellipsoidal_distance(np.array(x), SINGLE, GAINS.a, GAINS.b)[0]
    force = repulsive_force(np.array(x), SINGLE, GAINS)
    if r >= GAINS.r_0:
        assert_allclose(force, 0.0)
        assert repulsive_potential(np.array(x), SINGLE, GAINS) == 0.0


@given(points)
def test_repulsion_points_away_from_its_singularity_inside_r0(x):
    x = np.array(x)
    r = ellipsoidal_distance(x, SINGLE, GAINS.a, GAINS.b)[0]
    if not 1e-3 < r < GAINS.r_0 * 0.999:
        return
    force = repulsive_force(x, SINGLE, GAINS)
    away = np.array([diff(x[0], SINGLE[0, 0]), x[1] - SINGLE[0, 1]])
    assert float(force @ away) > 0.0
    assert np.linalg.norm(force) > 0.0


@given(points)
def test_force_is_minus_gradient_of_potential(x):
    x = np.array(x)
    r = ellipsoidal_distance(x, SINGLE, GAINS.a, GAINS.b)[0]
    if not 0.05 < r < GAINS.r_0 - 0.01:
        return
    h = 1e-7
    grad = np.array([(repulsive_potential(x + d, SINGLE, GAINS)
                      - repulsive_potential(x - d, SINGLE, GAINS)) / (2 * h)
                     for d in (np.array([h, 0]), np.array([0, h]))])
    assert_allclose(repulsive_force(x, SINGLE, GAINS), -grad, rtol=1e-4, atol=1e-6)


def test_repulsion_wraps_phi_across_pi():
    s = np.array([[math.pi - 0.05, 0.0]])
    x = np.array([-math.pi + 0.05, 0.0])        # 0.1 rad away across the seam
    force = repulsive_force(x, s, GAINS)
    assert force[0] > 0.0                       # pushed further in +phi, away across the seam


def test_attraction_pulls_the_short_way_and_caps_speed():
    force, x_dot_d, nu = attractive_force([3.0, 0.0], [0.0, 0.0], [-3.0, 0.0], GAINS)
    assert x_dot_d[0] > 0.0                     # -3 is 0.28 rad ahead of 3, across pi
    assert force[0] > 0.0
    _, x_dot_d, nu = attractive_force([0.0, -1.5], [0.0, 0.0], [3.0, 1.5], GAINS)
    assert np.linalg.norm(nu * x_dot_d) == pytest.approx(GAINS.v_max)     # eq 21
    force, _, _ = attractive_force([0.1, 0.2], [0.5, -0.3], [0.1, 0.2], GAINS)
    assert_allclose(force, [-GAINS.k_nu * 0.5, GAINS.k_nu * 0.3])         # friction only


@pytest.mark.parametrize('name', ['k_p', 'r_0', 'a', 'b', 'k_nu', 'v_max', 'virtual_mass'])
def test_nonpositive_gain_is_refused_by_name(name):
    with pytest.raises(ValueError, match=name):
        PotentialGains(**{name: 0.0})
