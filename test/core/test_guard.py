"""The output guard: every command within the limits relative to the measured state."""

import math

from hypothesis import HealthCheck, Phase, assume, example, given, settings, strategies as st
import numpy as np
import pytest

from cob_icm_controller.core.base import BaseConfig, ConfigError, WheelCommand, WheelState
from cob_icm_controller.core.controllers import ControllerConfig
from cob_icm_controller.core.guard import (
    DEFAULT_LAG,
    MAX_STEP,
    OutputGuard,
    check_loop_stability,
    loop_stability,
)
from cob_icm_controller.core.potential import PotentialGains
from cob_icm_controller.core.scenarios import make_scenario
from cob_icm_controller.core.sim import simulate

BASE = BaseConfig()
N = BASE.n_wheels
TOL = 1e-9


def _full(v) -> np.ndarray:
    return np.full(N, float(v)) if np.isscalar(v) else np.array(v, dtype=float)


def command(steer_rate=0.0, drive_rate=0.0, steer_angle=0.0, accel=0.0) -> WheelCommand:
    full = _full
    return WheelCommand(full(steer_angle), full(steer_rate), full(accel), np.zeros(N),
                        full(drive_rate), full(accel))


def state(steer_rate=0.0, drive_rate=0.0, steer_angle=0.0) -> WheelState:
    full = _full
    return WheelState(full(steer_angle), full(steer_rate), np.zeros(N), full(drive_rate))


def test_a_command_within_the_windows_passes_unchanged():
    guard = OutputGuard(BASE, 0.05)
    first = command(drive_rate=0.5, steer_rate=2.0)
    assert guard.apply(first, state(), None) is first
    second = command(drive_rate=1.4, steer_rate=6.9)       # +0.9 and +4.9 in 50 ms
    assert guard.apply(second, state(drive_rate=0.5, steer_rate=2.0), 0.05) is second
    assert guard.corrected == 0


def test_a_step_to_a_base_at_rest_is_held_to_what_the_motors_can_do():
    # the belief (previous command) says 8 rad/s, the wheels were braked to rest
    guard = OutputGuard(BASE, 0.05)
    guard.apply(command(drive_rate=8.0), None, None)
    out = guard.apply(command(drive_rate=8.2, steer_rate=20.0), state(), 0.05)
    reach = BASE.max_drive_accel * (0.05 + DEFAULT_LAG)
    assert np.all(np.abs(out.drive_rate) <= reach + TOL)
    assert np.all(np.abs(out.steer_rate) <= BASE.max_steer_accel * (0.05 + DEFAULT_LAG) + TOL)
    assert np.all(np.abs(out.drive_accel) <= BASE.max_drive_accel + TOL)
    assert guard.corrected == 1 and 'drive rate' in guard.last_correction


def test_a_long_gap_or_a_slow_rate_does_not_widen_the_window_beyond_max_step():
    guard = OutputGuard(BASE, 10.0)                          # rate_hz 0.1
    guard.apply(command(), state(), None)
    out = guard.apply(command(drive_rate=9.0), state(), 10.0)
    assert np.all(out.drive_rate <= BASE.max_drive_accel * MAX_STEP + TOL)


def test_a_steering_angle_far_from_the_measured_one_is_brought_within_reach():
    guard = OutputGuard(BASE, 0.05)
    out = guard.apply(command(steer_angle=3.0), state(steer_angle=0.0), None)
    assert np.all(out.steer_angle <= BASE.max_steer_rate * (0.05 + DEFAULT_LAG) + TOL)


def test_rates_beyond_the_limits_are_clipped():
    guard = OutputGuard(BASE, 0.05)
    guard.apply(command(drive_rate=12.2), state(drive_rate=12.2), None)
    out = guard.apply(command(drive_rate=12.271), state(drive_rate=12.2), 0.05)
    assert np.all(out.drive_rate <= BASE.max_drive_rate)


finite = st.floats(-100.0, 100.0, allow_nan=False)


@settings(max_examples=300, deadline=None)
@given(st.lists(finite, min_size=4 * N, max_size=4 * N),
       st.lists(finite, min_size=2 * N, max_size=2 * N),
       st.floats(0.0, 2.0), st.booleans())
def test_whatever_comes_in_goes_out_within_every_limit(cmd_values, meas_values, elapsed,
                                                       with_measured):
    a = np.array(cmd_values).reshape(4, N)
    m = np.array(meas_values).reshape(2, N)
    guard = OutputGuard(BASE, 0.05)
    prev = guard.apply(command(), state(), None)
    cmd = WheelCommand(a[0], a[1], a[2], np.zeros(N), a[3], a[2])
    measured = WheelState(np.zeros(N), m[0], np.zeros(N), m[1]) if with_measured else None
    out = guard.apply(cmd, measured, elapsed)
    h = guard.step_time(elapsed)
    for rate, accel, limit, amax, group in (
            (out.steer_rate, out.steer_accel, BASE.max_steer_rate, BASE.max_steer_accel,
             'steer'),
            (out.drive_rate, out.drive_accel, BASE.max_drive_rate, BASE.max_drive_accel,
             'drive')):
        assert np.all(np.abs(rate) <= limit + TOL)
        assert np.all(np.abs(accel) <= amax + TOL)
        if measured is not None:
            meas = np.clip(getattr(measured, f'{group}_rate'), -limit, limit)
            assert np.all(np.abs(rate - meas) <= amax * (h + DEFAULT_LAG) + 1e-6)
        else:
            assert np.all(np.abs(rate - getattr(prev, f'{group}_rate')) <= amax * h + 1e-6)
    if measured is not None:
        assert np.all(np.abs(out.steer_angle) <= BASE.max_steer_rate * (h + DEFAULT_LAG)
                      + 1e-6)


def test_the_sphere_core_keeps_its_limits_and_the_guard_never_acts():
    plain = simulate(make_scenario('fig8'), 'sphere').metrics
    guarded = simulate(make_scenario('fig8'), 'sphere', guard=True).metrics
    assert guarded.pop('guard_corrected_cycles') == 0
    for key in ('wall_time',):
        plain.pop(key), guarded.pop(key)
    assert guarded == plain


@pytest.mark.parametrize('name', ['paper', 'direct'])
def test_the_guarded_loop_keeps_the_drive_limits_the_bare_paper_core_exceeds(name):
    scenario = make_scenario('random', duration=30.0, seed=1)
    guarded = simulate(scenario, name, guard=True)
    log, dt = guarded.log, 0.05
    assert np.max(np.abs(log.drive_rate_cmd)) <= BASE.max_drive_rate + TOL
    # within the guard's own rounding tolerance: 1e-9 of the largest rate in play
    assert np.max(np.abs(np.diff(log.drive_rate_cmd, axis=0))) <= BASE.max_drive_accel * dt \
        + 1e-9 * BASE.max_drive_rate
    assert np.max(np.abs(np.diff(log.steer_rate_cmd, axis=0))) <= BASE.max_steer_accel * dt \
        + 1e-9 * BASE.max_steer_rate
    assert guarded.metrics['drive_rate_violations'] == 0
    if name == 'paper':
        assert simulate(scenario, name).metrics['drive_rate_violations'] > 0


# ------------------------------------------------------------------------ gains
def test_the_default_gains_are_stable_from_4_hz():
    gains = PotentialGains()
    for rate in (4.0, 20.0, 1000.0):
        assert loop_stability(gains.k_p, gains.k_nu, gains.virtual_mass, 1.0 / rate) is None
    assert 'k_nu' in loop_stability(gains.k_p, gains.k_nu, gains.virtual_mass, 1.0 / 3.0)


def test_the_gains_that_made_the_drives_flip_are_refused_with_the_reason():
    gains = PotentialGains(k_p=10000.0, virtual_mass=0.001, v_max=1000.0)
    with pytest.raises(ConfigError, match='gains refused: k_nu'):
        check_loop_stability('paper', gains, 0.05)
    check_loop_stability('sphere', gains, 0.05)               # does not integrate a mass


def flips(rates: np.ndarray, floor: float = 0.05, run: int = 5) -> int:
    """Count the cycles that end ``run`` cycles of a drive rate changing sign every cycle.

    (Each value beyond ``floor`` rad/s; a drive passing zero may chatter for a cycle or
    two, an unstable loop alternates for as long as it runs.)
    """
    s = np.sign(rates) * (np.abs(rates) > floor)
    change = (s[1:] * s[:-1]) < 0                         # (K-1, N): sign changed
    count = 0
    for k in range(len(change) - run + 2):
        count += int(np.any(np.all(change[k:k + run - 1], axis=0)))
    return count


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow],
          phases=[Phase.explicit, Phase.generate])
@example(k_p=1e4, k_nu=4.0, v_max=1e3, mass=1.0, rho_gain=1e3, rho_accel=1e3, eta=8.0,
         name='paper')
@given(k_p=st.floats(1e-3, 1e4), k_nu=st.floats(1e-3, 1e4), v_max=st.floats(1e-3, 1e3),
       mass=st.floats(1e-3, 1e3), rho_gain=st.floats(1e-3, 1e3),
       rho_accel=st.floats(1e-3, 1e3), eta=st.floats(0.0, 1e4),
       name=st.sampled_from(['paper', 'direct', 'sphere']))
def test_accepted_gains_keep_every_limit_and_never_flip_the_drives(
        k_p, k_nu, v_max, mass, rho_gain, rho_accel, eta, name):
    gains = PotentialGains(k_p=k_p, k_nu=k_nu, v_max=v_max, virtual_mass=mass, eta=eta)
    try:
        check_loop_stability(name, gains, 0.05)
    except ConfigError:
        assume(False)
    config = ControllerConfig(gains=gains, rho_gain=rho_gain, rho_accel_max=rho_accel)
    log = simulate(make_scenario('fig8', duration=4.0), name, controller_config=config,
                   guard=True).log
    dt = 0.05
    # within the guard's own rounding tolerance: 1e-9 of the largest rate in play
    assert np.max(np.abs(log.drive_rate_cmd)) <= BASE.max_drive_rate * (1.0 + 1e-9)
    assert np.max(np.abs(log.steer_rate_cmd)) <= BASE.max_steer_rate * (1.0 + 1e-9)
    assert np.max(np.abs(np.diff(log.drive_rate_cmd, axis=0))) <= BASE.max_drive_accel * dt \
        + 1e-9 * BASE.max_drive_rate
    assert np.max(np.abs(np.diff(log.steer_rate_cmd, axis=0))) <= BASE.max_steer_accel * dt \
        + 1e-9 * BASE.max_steer_rate
    assert flips(log.drive_rate_cmd) == 0


def test_the_flip_counter_sees_the_refused_gains_flip():
    gains = PotentialGains(k_p=10000.0, virtual_mass=0.001, v_max=1000.0)
    config = ControllerConfig(gains=gains, rho_gain=1000.0, rho_accel_max=1000.0)
    log = simulate(make_scenario('fig8', duration=6.0), 'paper', controller_config=config).log
    assert flips(log.drive_rate_cmd) > 10
    assert np.max(np.abs(log.drive_rate_cmd)) > BASE.max_drive_rate
    assert math.isfinite(float(np.max(log.drive_rate_cmd)))


def test_a_late_or_backward_cycle_breaks_the_continuity():
    from cob_icm_controller.core.guard import continuity_break, fresh_within
    assert continuity_break(0.05, 0.05) is None and continuity_break(0.1, 0.05) is None
    assert 'stall' in continuity_break(0.1001, 0.05)
    assert 'went back' in continuity_break(-0.001, 0.05)
    assert fresh_within([10, 20], 10 + 100_000_000, 0.05)
    assert not fresh_within([10, 20], 10 + 100_000_001, 0.05)
    assert not fresh_within([-1, 20], 20, 0.05)
