"""The wheel-module plant: limits, delay, timeout."""

from hypothesis import given, strategies as st
import numpy as np
from numpy.testing import assert_allclose
import pytest

from cob_icm_controller.core.base import BaseConfig, WheelCommand
from cob_icm_controller.core.plant import PlantConfig, WheelModulePlant

BASE = BaseConfig()
wild = st.floats(-500.0, 500.0)
commands = st.lists(st.tuples(st.lists(wild, min_size=4, max_size=4),
                              st.lists(wild, min_size=4, max_size=4),
                              st.lists(wild, min_size=4, max_size=4)),
                    min_size=1, max_size=12)


def _cmd(angle, steer_rate, drive_rate):
    z = np.zeros(4)
    return WheelCommand(np.array(angle), np.array(steer_rate), z, z, np.array(drive_rate), z)


@given(commands, st.sampled_from([0.002, 0.01, 0.025]))
def test_plant_rates_and_accelerations_never_exceed_limits(sequence, step):
    plant = WheelModulePlant(BASE, PlantConfig(step=step))
    previous = plant.state
    for angle, steer_rate, drive_rate in sequence:
        plant.command(_cmd(angle, steer_rate, drive_rate))
        for _ in range(5):
            state = plant.advance(0.01)
            assert np.all(np.abs(state.steer_rate) <= BASE.max_steer_rate * (1 + 1e-12))
            assert np.all(np.abs(state.drive_rate) <= BASE.max_drive_rate * (1 + 1e-12))
            assert np.all(np.abs(state.steer_rate - previous.steer_rate)
                          <= BASE.max_steer_accel * 0.01 * (1 + 1e-9))
            assert np.all(np.abs(state.drive_rate - previous.drive_rate)
                          <= BASE.max_drive_accel * 0.01 * (1 + 1e-9))
            previous = state


def test_a_step_demand_is_followed_at_the_acceleration_limit():
    # drive demand 10 rad/s from rest: 20 rad/s^2 for 0.2 s is 4 rad/s, angle 0.4 rad
    plant = WheelModulePlant(BASE, PlantConfig(delay=0.0, step=0.01))
    z = np.zeros(4)
    plant.command(WheelCommand(z, z, z, z, np.full(4, 10.0), z))
    state = plant.advance(0.2)
    assert_allclose(state.drive_rate, 4.0, atol=1e-12)
    assert_allclose(state.drive_angle, 0.4, atol=1e-12)


def test_reference_within_limits_is_followed_exactly():
    # a steering segment accelerating at 50 rad/s^2 from rest: within the 100 rad/s^2 limit
    plant = WheelModulePlant(BASE, PlantConfig(delay=0.0, step=0.01))
    z = np.zeros(4)
    plant.command(WheelCommand(z, z, np.full(4, 50.0), z, z, np.full(4, 10.0)))
    state = plant.advance(0.1)
    assert_allclose(state.steer_rate, 5.0, atol=1e-12)
    assert_allclose(state.steer_angle, 0.5 * 50.0 * 0.1 ** 2, atol=1e-12)
    assert_allclose(state.drive_rate, 1.0, atol=1e-12)


def test_a_numpy_duration_leaves_the_states_python_floats():
    # a duration computed from an array (a numpy scalar) integrates to the same values,
    # and the time and the motor states stay Python floats
    plants = [WheelModulePlant(BASE, PlantConfig()) for _ in range(2)]
    z = np.zeros(4)
    for plant in plants:
        plant.command(WheelCommand(z, z, np.full(4, 50.0), z, z, np.full(4, 10.0)))
    plants[0].advance_values(0.013)
    plants[1].advance_values(np.float64(0.013))
    assert plants[0].advance_values(0.037) == plants[1].advance_values(0.037)
    assert type(plants[1].time) is float
    angle, rate, drive_angle, drive_rate = plants[1].advance_values(0.05)
    assert {type(v) for v in angle + rate + drive_angle + drive_rate} == {float}


def test_command_takes_effect_after_the_delay():
    plant = WheelModulePlant(BASE, PlantConfig(delay=0.01, step=0.001))
    plant.command(_cmd(np.zeros(4), np.zeros(4), np.full(4, 5.0)))
    assert_allclose(plant.advance(0.0099).drive_rate, 0.0)
    state = plant.advance(0.0101)            # 0.02 s in all: 0.01 s of acceleration
    assert_allclose(state.drive_rate, BASE.max_drive_accel * 0.01, rtol=1e-6)


def test_command_timeout_brakes_to_rest_within_limits():
    plant = WheelModulePlant(BASE, PlantConfig(command_timeout=0.2))
    plant.command(_cmd(np.zeros(4), np.zeros(4), np.full(4, 10.0)))
    plant.advance(1.0)
    # rate was reached, then commands stopped: 0.2 s after the last one it brakes
    rates = [plant.advance(0.01).drive_rate[0] for _ in range(100)]
    assert rates[-1] == pytest.approx(0.0, abs=1e-12)
    steps = np.abs(np.diff(rates))
    assert steps.max() <= BASE.max_drive_accel * 0.01 * (1 + 1e-9)


def test_steering_tracks_commanded_angle():
    plant = WheelModulePlant(BASE)
    for _ in range(40):
        plant.command(_cmd(np.full(4, 0.5), np.zeros(4), np.zeros(4)))
        state = plant.advance(0.05)
    assert_allclose(state.steer_angle, 0.5, atol=1e-3)


def test_new_limits_carry_the_motion_and_the_commands_in_flight():
    plant = WheelModulePlant(BASE, PlantConfig(delay=0.01))
    z = np.zeros(4)
    for _ in range(20):
        plant.command(WheelCommand(z, z, z, z, np.full(4, 5.0), z))
        plant.advance(0.05)
    plant.command(WheelCommand(z, z, z, z, np.full(4, 5.0), z))   # in flight
    from dataclasses import replace
    changed = plant.with_config(replace(BASE, max_drive_accel=19.0), PlantConfig(delay=0.01))
    state = changed.advance(0.05)
    assert_allclose(state.drive_rate, 5.0)          # kept its speed: no braking gap
    assert changed.time == pytest.approx(plant.time + 0.05)
