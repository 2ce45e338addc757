"""The demo's bounded memory: its spills, their read-back, and its own VmRSS measurement."""

from __future__ import annotations

import numpy as np
import pytest

from cob_icm_controller.ros.demo import _by_stamp, rss_mib, RssMonitor, Spill


def test_spill_reads_back_every_row_exactly():
    spill = Spill([('a', 2), ('b', 3)])
    rng = np.random.default_rng(1)
    rows = [(int(s), rng.normal(size=2), rng.normal(size=3))
            for s in rng.integers(-2**62, 2**62, size=500)]
    for stamp, a, b in rows:
        spill.append(stamp, a, b)
    got = spill.rows()
    spill.append(7, [1.0, 2.0], [3.0, 4.0, 5.0])         # appending after reading goes on
    again = spill.rows()
    spill.close()
    assert got.shape == (500,) and again.shape == (501,)
    assert got['stamp'].tolist() == [s for s, _, _ in rows]
    assert np.array_equal(got['a'], np.array([a for _, a, _ in rows]))
    assert np.array_equal(got['b'], np.array([b for _, _, b in rows]))
    assert again['stamp'][-1] == 7 and again['b'][-1].tolist() == [3.0, 4.0, 5.0]
    short = Spill([('a', 2)])
    with pytest.raises(ValueError, match='shape'):
        short.append(0, [1.0, 2.0, 3.0])
    short.close()


def test_rows_by_stamp_behave_as_a_dict_filled_in_arrival_order():
    spill = Spill([('vector', 3)])
    arrivals = [(30, 1.0), (10, 2.0), (30, 3.0), (20, 4.0), (10, 5.0)]
    as_dict = {}
    for stamp, x in arrivals:
        spill.append(stamp, [x, -x, 0.0])
        as_dict[stamp] = np.array([x, -x, 0.0])
    keys = np.array([10, 15, 20, 30, 40, 5], dtype=np.int64)
    found, vectors = _by_stamp(spill.rows(), keys)
    spill.close()
    assert found.tolist() == [int(k) in as_dict for k in keys]
    for k, ok, v in zip(keys.tolist(), found, vectors):
        if ok:
            assert v.tolist() == as_dict[k].tolist()
    empty = Spill([('vector', 3)])
    assert not _by_stamp(empty.rows(), keys)[0].any()
    empty.close()


@pytest.mark.skipif(rss_mib() is None, reason='no /proc/self/status')
def test_the_rss_monitor_sees_memory_the_run_keeps():
    monitor = RssMonitor(duration=100.0)
    monitor.sample(5.0)                       # still warming up: not sampled
    assert monitor.baseline is None and monitor.warmup_s == 10.0
    monitor.sample(10.0)
    kept = np.ones(40 * 2**20 // 8)           # 40 MiB, written: resident
    monitor.sample(10.5)                      # not due yet
    assert monitor.samples == 1
    monitor.sample(100.0, force=True)
    m = monitor.metrics()
    assert m['rss_growth_mib'] > 35.0 and m['rss_peak_growth_mib'] >= m['rss_growth_mib']
    del kept
