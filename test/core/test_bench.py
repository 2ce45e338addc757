"""cob-icm bench: the grid, and the target-by-target comparison with the paper's controller."""

import numpy as np
import pytest

from cob_icm_controller.core.bench import format_table, run_bench
from cob_icm_controller.core.metrics import target_settle_times
from cob_icm_controller.core.scenarios import make_scenario
from cob_icm_controller.core.sim import simulate


def test_per_target_settle_times_are_the_ones_the_mean_counts():
    result = simulate(make_scenario('random', duration=20.0, seed=3), 'sphere')
    log = result.log
    settle = target_settle_times(result.model, t_actual=log.t + 0.05,
                                 steer_angle=log.steer_angle, steer_rate=log.steer_rate,
                                 drive_rate=log.drive_rate, target_limited=log.target_limited,
                                 target_index=log.target_index,
                                 target_times=result.scenario.times)
    assert len(settle) == len(result.scenario.times)
    assert np.isfinite(settle).sum() > 0
    assert np.nanmean(settle) == pytest.approx(result.metrics['mean_settle_time'], rel=1e-12)


def test_bench_pairs_every_controller_with_paper_on_the_same_targets():
    rows = run_bench(scenarios=('reversal', 'stop_go'), controllers=('paper', 'sphere'),
                     jobs=1, progress=False)
    by = {(r['scenario'], r['controller']): r for r in rows}
    assert set(by) == {(s, c) for s in ('reversal', 'stop_go') for c in ('paper', 'sphere')}
    assert 'paired_settle_ratio' not in by['reversal', 'paper']
    # in the reversals both settle every target: the pair is each one's own mean
    sphere, paper = by['reversal', 'sphere'], by['reversal', 'paper']
    assert paper['unsettled_targets'] == sphere['unsettled_targets'] == 0
    assert sphere['paired_settle_targets'] == len(make_scenario('reversal').times) - 1
    assert sphere['paired_settle_time'] == pytest.approx(sphere['mean_settle_time'])
    assert sphere['paired_settle_time_paper'] == pytest.approx(paper['mean_settle_time'])
    assert sphere['paired_settle_ratio'] == pytest.approx(
        sphere['mean_settle_time'] / paper['mean_settle_time'])
    # where paper leaves targets unsettled, fewer are paired than either settled
    go = by['stop_go', 'sphere']
    assert go['paired_settle_targets'] <= len(make_scenario('stop_go').times) \
        - by['stop_go', 'paper']['unsettled_targets']
    table = format_table(rows)
    assert len(table.splitlines()) == 2 + len(rows)
    header = [c.strip() for c in table.splitlines()[0].strip('|').split('|')]
    for name in ('settled', 'restr_s', 'median_s', 'ref_s', 'ref_settled', 'ratio'):
        assert name in header, name
    ratio = [c.strip() for c in table.splitlines()[2].strip('|').split('|')][
        header.index('ratio')]
    assert float(ratio) == pytest.approx(rows[0]['settle_ratio'], abs=0.006)
