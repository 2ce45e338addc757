"""benchmarks/coordinated_limit.py: its bounds, its transcription and its check on one pair."""

from pathlib import Path
import sys

import numpy as np
import pytest

from cob_icm_controller.core.base import BaseConfig, BaseModel

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / 'benchmarks'))
import coordinated_limit as cl  # noqa: E402


@pytest.fixture(scope='module')
def model():
    return BaseModel(BaseConfig())


@pytest.fixture(scope='module')
def pairs(model):
    return cl.make_pairs(model, 6)


def test_the_tolerance_bound_lies_below_the_exact_reference(model, pairs):
    # the tolerance's set of wheel states holds the target's own: never slower to enter
    for p in pairs:
        bound = cl.tolerance_bound(model, p)
        assert 0.0 < bound <= p['reference_raw'] + 1e-9


def test_a_solved_pair_passes_the_check_and_lies_between_its_bounds(model, pairs):
    pytest.importorskip('casadi')
    p = pairs[1]
    k = 20
    nlp = cl.Transcription(model, k, False)
    name, guess = next(cl.guesses(model, p, k, p['tempo_time']))
    assert name == 'tempo'
    status, t, xs, psi, rate = nlp.solve(p, guess, cl.T_MAX)
    assert status == 'Solve_Succeeded'
    figures = cl.check(model, p, (t, xs, psi, rate), k, False)
    assert cl.passes(figures, False)
    assert p['reference_raw'] - 1e-6 <= t < p['tempo_time']
    # the same motion 5 % faster breaks a limit the solution was using in full
    faster = cl.check(model, p, (0.95 * t, xs, psi, rate), k, False)
    assert not cl.passes(faster, False)
    assert max(faster['steer_accel'], faster['drive_accel']) > 1.05
    # and with one wheel turned off its rolling direction the wheels slip
    psi = psi.copy()
    psi[k // 2, 0] += 0.01
    turned = cl.check(model, p, (t, xs, psi, rate), k, False)
    assert not cl.passes(turned, False)
    assert turned['slip_knots'] > 1e-4


def test_the_table_rows_count_within_the_dwell():
    within, restricted, median = cl.summary([0.2, 0.5, 0.55, np.inf])
    assert within == 0.5
    assert restricted == pytest.approx((0.2 + 0.5 + 0.5 + 0.5) / 4)
    assert median == pytest.approx(0.525)


def test_the_check_refuses_each_limit_and_the_slip_alone():
    good = dict(steer_rate=0.8, steer_accel=1.0, drive_rate=1.0, drive_accel=1.0,
                lateral=1e-9, phase=1e-12, slip_knots=1e-9, slip_inside=1e-3, start=0.0,
                end=1e-12, end_rate=0.0)
    assert cl.passes(good, False)
    for name, bad in (('steer_rate', 1.01), ('steer_accel', 1.01), ('drive_rate', 1.01),
                      ('drive_accel', 1.01), ('lateral', 1e-4), ('slip_knots', 1e-4),
                      ('phase', 1e-6), ('end', 1e-3), ('end_rate', 1e-3)):
        assert not cl.passes({**good, name: bad}, False), name
    # into the tolerance: the end figure is the largest error over the tolerance
    assert cl.passes({**good, 'end': 0.99}, True)
    assert not cl.passes({**good, 'end': 1.01}, True)
