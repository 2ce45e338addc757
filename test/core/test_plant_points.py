"""The plant follows commands of several points as joint_trajectory_controller does."""

import numpy as np
from numpy.testing import assert_allclose
import pytest

from cob_icm_controller.core.base import BaseConfig, WheelCommand
from cob_icm_controller.core.plant import PlantConfig, WheelModulePlant

BASE = BaseConfig()
Z = np.zeros(4)


def _drive_point(t, angle, rate, accel=0.0):
    return WheelCommand(Z, Z, Z, np.full(4, angle), np.full(4, rate), np.full(4, accel),
                        time_from_start=t)


def _hermite_rate(t, t0, p0, v0, t1, p1, v1):
    """Rate of the cubic Hermite curve through (p0, v0) at t0 and (p1, v1) at t1."""
    h = t1 - t0
    s = (t - t0) / h
    dh00, dh10 = (6 * s * s - 6 * s) / h, 3 * s * s - 4 * s + 1
    dh01, dh11 = (-6 * s * s + 6 * s) / h, 3 * s * s - 2 * s
    return dh00 * p0 + dh10 * v0 + dh01 * p1 + dh11 * v1


def _quintic_rate(t, t0, a, t1, b):
    """Rate of the quintic matching (angle, rate, accel) ``a`` at t0 and ``b`` at t1."""
    h = t1 - t0
    rows = []
    for x in (0.0, h):
        rows.append([x ** k for k in range(6)])
        rows.append([k * x ** (k - 1) if k else 0.0 for k in range(6)])
        rows.append([k * (k - 1) * x ** (k - 2) if k > 1 else 0.0 for k in range(6)])
    c = np.linalg.solve(np.array(rows), np.array([*a, *b]))
    x = t - t0
    return sum(k * c[k] * x ** (k - 1) for k in range(1, 6))


def test_cubic_between_position_and_velocity_points():
    # drive rates 0 -> 0.15 -> 0.05 rad/s over 0.02 s each, positions off the straight
    # line: the cubic's rate has a bend the one-point extrapolation could not follow
    pts = [(0.0, 0.0, 0.0), (0.02, 0.0018, 0.15), (0.04, 0.0042, 0.05)]
    cmd = _drive_point(*pts[0])
    cmd.later = tuple(_drive_point(*p) for p in pts[1:])
    cmd.with_accel = False
    plant = WheelModulePlant(BASE, PlantConfig(delay=0.0, step=0.005))
    plant.command(cmd)
    for k in range(1, 9):
        state = plant.advance(0.005)
        t = 0.005 * k
        (t0, p0, v0), (t1, p1, v1) = (pts[0], pts[1]) if t <= 0.02 + 1e-12 else (pts[1],
                                                                                 pts[2])
        assert_allclose(state.drive_rate, _hermite_rate(t, t0, p0, v0, t1, p1, v1),
                        atol=1e-12)
    # after the last point: its own segment (rate 0.05, no acceleration) goes on
    state = plant.advance(0.05)
    assert_allclose(state.drive_rate, 0.05, atol=1e-12)


def test_quintic_when_accelerations_are_given():
    a = (0.0, 0.0, 5.0)
    b = (0.003, 0.1, -2.0)
    cmd = _drive_point(0.0, *a)
    cmd.later = (_drive_point(0.04, *b),)
    plant = WheelModulePlant(BASE, PlantConfig(delay=0.01, step=0.005))
    plant.command(cmd)
    plant.advance(0.01)                                  # the delay: nothing due yet
    for k in range(1, 9):
        state = plant.advance(0.005)
        assert_allclose(state.drive_rate, _quintic_rate(0.005 * k, 0.0, a, 0.04, b),
                        atol=1e-12)
    # the cubic through the same points (accelerations left out) is another curve
    assert abs(_quintic_rate(0.02, 0.0, a, 0.04, b)
               - _hermite_rate(0.02, 0.0, 0.0, 0.0, 0.04, 0.003, 0.1)) > 1e-4


def test_one_point_command_keeps_its_meaning():
    one = WheelModulePlant(BASE, PlantConfig())
    two = WheelModulePlant(BASE, PlantConfig())
    cmd = WheelCommand(np.full(4, 0.2), np.full(4, 1.0), np.full(4, 3.0), Z, np.full(4, 2.0),
                       np.full(4, 1.0))
    one.command(cmd)
    two.command_values(*(v.tolist() for v in (cmd.steer_angle, cmd.steer_rate,
                                              cmd.steer_accel, cmd.drive_angle,
                                              cmd.drive_rate, cmd.drive_accel)))
    a, b = one.advance(0.3), two.advance(0.3)
    assert_allclose(a.steer_angle, b.steer_angle, rtol=0, atol=0)
    assert_allclose(a.drive_rate, b.drive_rate, rtol=0, atol=0)


def test_a_new_command_replaces_points_not_yet_due():
    plant = WheelModulePlant(BASE, PlantConfig(delay=0.0, step=0.01))
    cmd = _drive_point(0.0, 0.0, 0.0)
    cmd.later = (_drive_point(0.1, 0.1, 2.0),)
    plant.command(cmd)
    plant.advance(0.02)
    plant.command(WheelCommand.rest(Z, Z))               # stop: the 0.1 s point is dropped
    state = plant.advance(0.2)
    assert_allclose(state.drive_rate, 0.0, atol=1e-12)


def test_first_point_due_later_is_reached_from_the_reference_in_force():
    plant = WheelModulePlant(BASE, PlantConfig(delay=0.0, step=0.01))
    plant.command(_drive_point(0.0, 0.0, 1.0))           # rolling at 1 rad/s (within reach)
    plant.advance(0.05)
    plant.advance(0.05)
    first = _drive_point(0.02, 0.12, 1.0)                # on the same straight line
    first.later = (_drive_point(0.04, 0.14, 1.0),)
    plant.command(first)
    for _ in range(6):
        state = plant.advance(0.01)
        assert_allclose(state.drive_rate, 1.0, atol=1e-12)


def test_points_must_ascend():
    plant = WheelModulePlant(BASE, PlantConfig())
    cmd = _drive_point(0.02, 0.0, 0.0)
    cmd.later = (_drive_point(0.01, 0.0, 0.0),)
    with pytest.raises(ValueError, match='ascend'):
        plant.command(cmd)
