"""Joint feedback: partial JointStates merged by joint name, their age and staleness."""

import copy
import math
import time

import numpy as np
import pytest

from cob_icm_controller.core.feedback import (
    DISPUTE_S,
    QUIET_MIN_S,
    STAMP_LEAD_S,
    JointFeedback,
)

STEER = ('s0', 's1')
DRIVE = ('d0', 'd1')


def test_nothing_measured_at_first():
    feedback = JointFeedback(STEER, DRIVE)
    assert not feedback.complete
    assert np.all(np.isnan(feedback.position))
    np.testing.assert_array_equal(feedback.velocity, 0.0)
    np.testing.assert_array_equal(feedback.received_ns, -1)
    assert feedback.age(10**9) == math.inf
    assert feedback.stale(10**9, 0.5) == list(STEER + DRIVE)


def test_partial_messages_in_any_order_merge_into_a_complete_state():
    feedback = JointFeedback(STEER, DRIVE)
    assert feedback.update_values(('d1', 'elbow', 's0'), [4.0, 9.0, 1.0], [-4.0, 9.0, -1.0], 10)
    assert not feedback.complete
    assert not feedback.update_values(('elbow',), [9.0], [9.0], 20)     # no wheel joint
    assert feedback.update_values(('s1', 'd0'), [2.0, 3.0], [-2.0, -3.0], 30)
    assert feedback.complete
    state = feedback.state()
    np.testing.assert_array_equal(state.steer_angle, [1.0, 2.0])
    np.testing.assert_array_equal(state.steer_rate, [-1.0, -2.0])
    np.testing.assert_array_equal(state.drive_angle, [3.0, 4.0])
    np.testing.assert_array_equal(state.drive_rate, [-3.0, -4.0])
    np.testing.assert_array_equal(feedback.received_ns, [10, 30, 30, 10])


def test_a_repeated_name_takes_its_last_entry():
    feedback = JointFeedback(STEER, DRIVE)
    feedback.update_values(('s0', 's0'), [1.0, 2.0], [0.1, 0.2], 5)
    assert feedback.position[0] == 2.0 and feedback.velocity[0] == 0.2


def test_age_is_the_oldest_joint_and_stale_names_the_old_ones():
    feedback = JointFeedback(STEER, DRIVE)
    feedback.update_values(STEER + DRIVE, [0.0] * 4, [0.0] * 4, 0)
    feedback.update_values(('s1', 'd1'), [0.0] * 2, [0.0] * 2, 400_000_000)
    assert feedback.age(600_000_000) == pytest.approx(0.6, abs=1e-12)
    assert feedback.stale(600_000_000, 0.5) == ['s0', 'd0']
    assert feedback.stale(499_999_999, 0.5) == []
    assert feedback.stale(900_000_000, 0.5) == list(STEER + DRIVE)   # age == timeout: stale


def test_each_measurement_notes_the_steady_clock():
    feedback = JointFeedback(STEER, DRIVE)
    assert feedback.wall_ns == [-1] * 4
    feedback.update_values(('d0',), [0.0], [0.0], 7)
    assert feedback.wall_ns[2] > 0 and feedback.wall_ns[:2] == [-1, -1]


MS = 1_000_000                      # ns


def _limited() -> JointFeedback:
    """Steering 24.4 rad/s and 100 rad/s^2, drives 12.267 rad/s and 20 rad/s^2, 0.5 s hold."""
    feedback = JointFeedback(STEER, DRIVE)
    feedback.limit(24.4, 100.0, 12.267, 20.0, 0.5)
    return feedback


def test_states_a_wheel_can_reach_are_taken_at_full_acceleration():
    feedback = _limited()
    names = STEER + DRIVE
    v = 0.0
    for k in range(200):                           # 2 s at 100 Hz, drives at 20 rad/s^2
        v = min(v + 0.2, 12.267)
        assert feedback.update_values(names, [0.3, 0.3, 0.1 * k, 0.1 * k],
                                      [0.0, 0.0, v, v], k * 10 * MS)
    assert feedback.disagreeing == 0 and feedback.jumps == 0
    # a late delivery: the base's messages of 100 ms arrive at once
    for j in range(10):
        assert feedback.update_values(names, [0.3, 0.3, 20.0 + 0.12 * j, 20.0 + 0.12 * j],
                                      [0.0, 0.0, 12.267, 12.267], 2000 * MS + j)
    assert feedback.disagreeing == 0


def test_a_second_source_of_the_same_joints_is_refused_while_the_first_is_fresh():
    feedback = _limited()
    names = STEER + DRIVE
    real = ([0.3, -0.3, 40.0, 42.0], [0.0, 0.0, 8.0, 8.0])
    zeros = ([0.0] * 4, [0.0] * 4)                 # a joint_state_publisher: no velocity
    t = 0
    for k in range(50):
        t += 10 * MS
        assert feedback.update_values(names, *real, t)
        assert not feedback.update_values(names, *zeros, t + MS)
    assert feedback.disagreeing == 50
    assert feedback.disputed(time.monotonic_ns())
    assert not feedback.disputed(time.monotonic_ns() + int(DISPUTE_S * 1e9))
    np.testing.assert_array_equal(feedback.state().drive_rate, [8.0, 8.0])
    np.testing.assert_array_equal(feedback.received_ns[2:], [t, t])    # not refreshed
    # a message of one joint alone is judged on that joint
    assert not feedback.update_values(('d1',), [42.0], [0.0], t + 2 * MS)
    assert feedback.update_values(('elbow',), [0.0], [0.0], t + 3 * MS) is False
    assert feedback.disagreeing == 51


def test_after_the_hold_a_jump_is_taken_and_counted():
    feedback = JointFeedback(STEER, DRIVE)
    feedback.limit(24.4, 100.0, 12.267, 20.0, 0.1)          # a short hold: 0.1 s
    names = STEER + DRIVE
    assert feedback.update_values(names, [0.3, -0.3, 40.0, 42.0], [0.0, 0.0, 8.0, 8.0], 0)
    # the base gone 0.09 s: a restarted one at rest (8 rad/s less than 20 rad/s^2 allow
    # in 0.19 s) is still refused ...
    assert not feedback.update_values(names, [0.0] * 4, [0.0] * 4, 90 * MS)
    assert feedback.jumps == 0
    # ... from 0.1 s on it is the measurement, and the jump is counted
    assert feedback.update_values(names, [0.0] * 4, [0.0] * 4, 150 * MS)
    assert feedback.jumps == 1 and feedback.disagreeing == 1
    np.testing.assert_array_equal(feedback.state().drive_rate, [0.0, 0.0])
    # a clock that went back: nothing to judge the step by, so it is taken (the node
    # re-seeds on the clock jump)
    assert feedback.update_values(names, [1.0] * 4, [5.0] * 4, 100 * MS)


def _driving(feedback, period_ms: int, until_ms: int) -> int:
    """Feed one base at 12 rad/s every ``period_ms`` up to ``until_ms``; return its last time."""
    names = STEER + DRIVE
    t = 0
    while t <= until_ms * MS:
        angle = 40.0 + 12.0 * t * 1e-9
        assert feedback.update_values(names, [0.3, -0.3, angle, angle],
                                      [0.0, 0.0, 12.0, 12.0], t)
        t += period_ms * MS
    return t - period_ms * MS


@pytest.mark.parametrize('period_ms', [10, 100])
def test_a_base_restarted_within_the_hold_is_taken_once_the_old_one_is_quiet(period_ms):
    feedback = _limited()
    names = STEER + DRIVE
    last = _driving(feedback, period_ms, 1000)
    quiet = max(QUIET_MIN_S * 1e9, 3.0 * period_ms * MS)
    # the new base at rest, 12 rad/s below the old one's last state in less than the 0.6 s
    # 20 rad/s^2 need: refused while the old one may still speak ...
    t = last + 20 * MS
    while t < last + quiet - 10 * MS:
        assert not feedback.update_values(names, [0.0] * 4, [0.0] * 4, t)
        t += 10 * MS
    assert feedback.jumps == 0
    # ... then, the old one quiet for three of its intervals, the new one is the measurement
    t = last + quiet + 10 * MS
    assert feedback.update_values(names, [0.0] * 4, [0.0] * 4, t)
    assert feedback.jumps == 1
    np.testing.assert_array_equal(feedback.state().drive_rate, [0.0, 0.0])
    assert feedback.update_values(names, [0.0] * 4, [0.0] * 4, t + 10 * MS)
    assert feedback.jumps == 1


def test_the_first_messages_of_a_base_back_after_the_quiet_are_pending_until_three_agree():
    feedback = _limited()
    names = STEER + DRIVE
    last = _driving(feedback, 10, 1000)
    t = last + 150 * MS                        # quiet for 0.15 s: a base restarted
    assert not feedback.replacing(t)
    assert not feedback.update_values(names, [0.0] * 4, [0.0] * 4, t)
    assert feedback.replacing(t) and feedback.replacing(t + 50 * MS)
    assert not feedback.replacing(t + 100 * MS)     # unconfirmed that long: no longer
    assert not feedback.update_values(names, [0.0] * 4, [0.0] * 4, t + 10 * MS)
    assert feedback.replacing(t + 10 * MS) and feedback.jumps == 0
    assert feedback.disputed(time.monotonic_ns())          # two refused within a second
    assert feedback.update_values(names, [0.0] * 4, [0.0] * 4, t + 20 * MS)
    assert feedback.jumps == 1 and not feedback.replacing(t + 20 * MS)
    # the refused ones were the new base's: no dispute left to hold the commands back
    assert not feedback.disputed(time.monotonic_ns())
    # and the new base counts as one source: restarted again at once, it is taken as quickly
    last = t + 20 * MS
    for k in range(1, 40):
        assert feedback.update_values(names, [0.0] * 4, [0.0] * 4, last + k * 10 * MS)
    last += 39 * 10 * MS
    t = last + 150 * MS
    for k in range(3):
        feedback.update_values(names, [1.0, 1.0, 0.0, 0.0], [0.0, 0.0, 12.0, 12.0],
                               t + k * 10 * MS)
    assert feedback.jumps == 2


def test_three_refused_messages_that_do_not_agree_in_a_row_are_no_replacement():
    feedback = _limited()
    names = STEER + DRIVE
    last = _driving(feedback, 10, 1000)
    t = last + 150 * MS
    # a state far from both the old base and the zeros, then two zeros: the run starts anew
    assert not feedback.update_values(names, [2.0, 2.0, 0.0, 0.0], [0.0, 0.0, -12.0, -12.0], t)
    assert not feedback.update_values(names, [0.0] * 4, [0.0] * 4, t + 10 * MS)
    assert not feedback.update_values(names, [0.0] * 4, [0.0] * 4, t + 20 * MS)
    assert feedback.jumps == 0
    assert feedback.update_values(names, [0.0] * 4, [0.0] * 4, t + 30 * MS)     # the third
    assert feedback.jumps == 1


def test_no_command_is_held_back_for_a_joint_gone_stale_beside_a_living_one():
    """The steering's publisher alive, the drives' dead; whole messages of zeros beside."""
    feedback = _limited()
    t = 0
    while t <= 1000 * MS:
        angle = 40.0 + 12.0 * t * 1e-9
        assert feedback.update_values(DRIVE, [angle, angle], [12.0, 12.0], t)
        assert feedback.update_values(STEER, [3.0, 3.0], [0.0, 0.0], t + MS)
        t += 10 * MS
    last_drive = t - 10 * MS
    for k in range(100):              # the drives' publisher dead; steering and zeros go on
        now = t + k * 10 * MS
        assert feedback.update_values(STEER, [3.0, 3.0], [0.0, 0.0], now)
        feedback.update_values(STEER + DRIVE, [0.0] * 4, [0.0] * 4, now + 5 * MS)
        if now + 5 * MS - last_drive >= 500 * MS:       # the drives' hold is over
            assert not feedback.replacing(now + 5 * MS)


def test_a_second_source_beside_a_living_base_is_not_taken_in_a_gap_of_the_base():
    feedback = _limited()
    names = STEER + DRIVE
    t = 0
    while t <= 1000 * MS:                      # the base at 100 Hz, zeros 5 ms after each
        angle = 40.0 + 12.0 * t * 1e-9
        assert feedback.update_values(names, [0.3, -0.3, angle, angle],
                                      [0.0, 0.0, 12.0, 12.0], t)
        assert not feedback.update_values(names, [0.0] * 4, [0.0] * 4, t + 5 * MS)
        t += 10 * MS
    for k in range(15):                        # the base silent for 0.15 s, zeros go on
        assert not feedback.update_values(names, [0.0] * 4, [0.0] * 4, t + k * 10 * MS)
        assert not feedback.replacing(t + k * 10 * MS)
    assert feedback.jumps == 0
    np.testing.assert_array_equal(feedback.state().drive_rate, [12.0, 12.0])


def test_a_glitch_after_the_quiet_is_pending_until_the_base_speaks_again():
    feedback = _limited()
    names = STEER + DRIVE
    last = _driving(feedback, 10, 1000)
    t = last + 150 * MS
    angle = 40.0 + 12.0 * last * 1e-9 + 12.0 * 0.16
    assert not feedback.update_values(names, [0.0] * 4, [0.0] * 4, t)
    assert feedback.replacing(t)
    assert feedback.update_values(names, [0.3, -0.3, angle, angle], [0.0, 0.0, 12.0, 12.0],
                                  t + 10 * MS)
    assert not feedback.replacing(t + 10 * MS) and feedback.jumps == 0


def test_a_quiet_source_is_not_replaced_by_messages_that_disagree_among_themselves():
    feedback = _limited()
    names = STEER + DRIVE
    last = _driving(feedback, 10, 500)
    t = last + 200 * MS                        # quiet for 0.2 s, within the 0.5 s hold
    for k in range(20):                        # two other sources, interleaved
        values = [0.0] * 4 if k % 2 else [2.0, 2.0, 90.0, 90.0]
        rates = [0.0] * 4 if k % 2 else [0.0, 0.0, -8.0, -8.0]
        assert not feedback.update_values(names, values, rates, t + k * MS)
    assert feedback.jumps == 0


def test_a_slow_base_is_never_quiet_enough_for_a_fast_second_source():
    """Quiet is counted in the base's own intervals: 0.1 s is half of one here."""
    feedback = _limited()
    names = STEER + DRIVE
    t = 0
    for k in range(30):                        # the base at 5 Hz, zeros at 100 Hz beside it
        angle = 40.0 + 1.6 * k
        assert feedback.update_values(names, [0.3, -0.3, angle, angle], [0.0, 0.0, 8.0, 8.0],
                                      t)
        for j in range(1, 20):
            assert not feedback.update_values(names, [0.0] * 4, [0.0] * 4, t + j * 10 * MS)
        t += 200 * MS
    assert feedback.jumps == 0
    np.testing.assert_array_equal(feedback.state().drive_rate, [8.0, 8.0])


def test_within_the_hold_a_slower_return_is_what_the_wheels_can_do():
    feedback = _limited()
    names = STEER + DRIVE
    assert feedback.update_values(names, [0.3, -0.3, 40.0, 42.0], [0.0, 0.0, 8.0, 8.0], 0)
    assert not feedback.update_values(names, [0.3, -0.3, 40.0, 42.0], [0.0] * 4, 200 * MS)
    # 0.4 s: braking from 8 rad/s to rest is within 20 rad/s^2 (plus the slack)
    assert feedback.update_values(names, [0.3, -0.3, 40.0, 42.0], [0.0] * 4, 400 * MS)
    assert feedback.jumps == 0


def test_one_refused_message_alone_is_no_dispute():
    feedback = _limited()
    names = STEER + DRIVE
    real = ([0.3, -0.3, 40.0, 42.0], [0.0, 0.0, 8.0, 8.0])
    assert feedback.update_values(names, *real, 0)
    assert not feedback.update_values(names, [0.0] * 4, [0.0] * 4, MS)      # a glitch
    assert feedback.disagreeing == 1 and not feedback.disputed(time.monotonic_ns())
    assert feedback.update_values(names, *real, 10 * MS)
    assert not feedback.update_values(names, [0.0] * 4, [0.0] * 4, 11 * MS)  # and again
    assert feedback.disputed(time.monotonic_ns())


def test_without_limits_every_message_is_taken():
    feedback = JointFeedback(STEER, DRIVE)
    names = STEER + DRIVE
    assert feedback.update_values(names, [0.3, -0.3, 40.0, 42.0], [0.0, 0.0, 8.0, 8.0], 0)
    assert feedback.update_values(names, [0.0] * 4, [0.0] * 4, MS)
    assert feedback.disagreeing == 0 and feedback.jumps == 0
    assert not feedback.disputed(time.monotonic_ns())


@pytest.mark.parametrize('joint, value, velocity', [
    (2, 40.0 + 12.267 * 0.111 + 0.05, 8.0),        # a drive ahead of its rate limit
    (2, 40.0, 8.0 + 20.0 * 0.111 + 1.3),           # a drive rate beyond its acceleration
    (0, 0.3, 100.0 * 0.111 + 2.6),                 # a steering rate beyond its acceleration
])
def test_each_limit_alone_refuses(joint, value, velocity):
    feedback = _limited()
    names = STEER + DRIVE
    position, rates = [0.3, -0.3, 40.0, 42.0], [0.0, 0.0, 8.0, 8.0]
    assert feedback.update_values(names, position, rates, 0)
    position, rates = list(position), list(rates)
    position[joint], rates[joint] = value, velocity
    assert not feedback.update_values(names, position, rates, 11 * MS)
    assert feedback.disagreeing == 1


@pytest.mark.parametrize('period_ms', [10, 100])
def test_a_wheel_above_a_lowered_rate_limit_brakes_to_it_and_is_not_refused(period_ms):
    """The rate limits lowered at run time while the drives turn at 12 rad/s (a slow mode):
    the wheels keep their speed for the command delay, then brake to the new limit at the
    base's own deceleration.  Those states are the one base's; none is refused.
    """
    feedback = _limited()
    names = STEER + DRIVE
    angle, v, t = 40.0, 12.0, 0
    assert feedback.update_values(names, [0.3, 0.3, angle, angle], [0.0, 0.0, v, v], t)
    feedback.limit(24.4, 5.0, 4.0, 5.0, 0.5)     # drives now 4 rad/s and 5 rad/s^2
    for _ in range(2000 // period_ms):           # braking at 20 rad/s^2, then at 4 rad/s
        dt = period_ms * 1e-3
        new_v = max(v - 20.0 * dt, 4.0)
        angle += 0.5 * (v + new_v) * dt
        v, t = new_v, t + period_ms * MS
        assert feedback.update_values(names, [0.3, 0.3, angle, angle], [0.0, 0.0, v, v], t), v
    assert feedback.disagreeing == 0
    # the lowered limits still refuse a second source: zeros beside the base at 4 rad/s
    assert not feedback.update_values(names, [0.0] * 4, [0.0] * 4, t + MS)


def test_a_later_stamp_widens_the_bound_for_the_source_that_sends_it():
    """On simulated time after a stall the node clock can lag: the stamps tell the time."""
    feedback = _limited()
    names = STEER + DRIVE
    assert feedback.update_values(names, [0.3, -0.3, 40.0, 42.0], [0.0, 0.0, 2.0, 2.0], 0,
                                  5_000 * MS)
    # 0.3 s of the base's time later, the node clock 1 ms on: 6 rad/s more, within 20 rad/s^2
    moved = ([0.3, -0.3, 41.2, 43.2], [0.0, 0.0, 8.0, 8.0])
    assert not copy.deepcopy(feedback).update_values(names, *moved, MS)      # no stamp
    assert feedback.update_values(names, *moved, MS, 5_300 * MS)
    # a second source stamped close to the first (or not at all) is still refused
    assert not feedback.update_values(names, [0.0] * 4, [0.0] * 4, 2 * MS, 5_301 * MS)
    assert not feedback.update_values(names, [0.0] * 4, [0.0] * 4, 3 * MS, None)
    assert feedback.disagreeing == 2


def test_a_stamp_on_another_clock_widens_nothing():
    """A joint_state_publisher on the wall clock beside a base on simulated time: its zeros
    are stamped years ahead of the base's states, and would otherwise pass any bound.
    """
    feedback = _limited()
    names = STEER + DRIVE
    t = 100_000 * MS                                    # simulated time: 100 s
    for k in range(5):
        t += 10 * MS
        assert feedback.update_values(names, [0.3, -0.3, 0.08 * k, 0.08 * k],
                                      [0.0, 0.0, 8.0, 8.0], t, t)
    wall = 1_797_500_000 * 10**9
    assert not feedback.update_values(names, [0.0] * 4, [0.0] * 4, t + 2 * MS, wall)
    np.testing.assert_array_equal(feedback.state().drive_rate, [8.0, 8.0])
    # 8 -> 12 rad/s needs more than the node clock's 1 ms: a stamp ahead of the node clock
    # by less than the lead tells the time, one ahead by more does not
    faster = ([0.3, -0.3, 0.5, 0.5], [0.0, 0.0, 12.0, 12.0])
    now = t + MS
    lead = int(STAMP_LEAD_S * 1e9)
    assert copy.deepcopy(feedback).update_values(names, *faster, now, now + lead - 1000 * MS)
    assert not feedback.update_values(names, *faster, now, now + lead + 1000 * MS)
    assert feedback.disagreeing == 2
