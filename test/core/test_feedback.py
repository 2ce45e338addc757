"""Joint feedback: partial JointStates merged by joint name, their age and staleness."""

import math

import numpy as np
import pytest

from cob_icm_controller.core.feedback import JointFeedback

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
