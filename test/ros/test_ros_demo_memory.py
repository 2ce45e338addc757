"""The demo's long-run machinery: bounded memory (spills, their read-back), its own VmRSS
measurement, and the /clock resend that keeps lockstep going when a node missed a /clock.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock

from cob_icm_controller.ros import demo
from cob_icm_controller.ros.demo import ClockResend, RssMonitor, Spill, _by_stamp, rss_mib
from cob_icm_controller.ros.runtime import QOS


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


def test_clock_resend_brings_a_node_that_missed_its_clock_to_the_step(monkeypatch):
    ctx = Context()
    rclpy.init(args=[], context=ctx, signal_handler_options=SignalHandlerOptions.NO)
    executor = SingleThreadedExecutor(context=ctx)
    nodes = []
    try:
        source = Node('clock_source', context=ctx, start_parameter_services=False)
        nodes.append(source)
        clock_pub = source.create_publisher(Clock, '/clock', QOS)
        late = Node('late_node', context=ctx, start_parameter_services=False,
                    parameter_overrides=[Parameter('use_sim_time', value=True)])
        nodes.append(late)
        executor.add_node(late)
        deadline = time.monotonic() + 5.0
        while clock_pub.get_subscription_count() < 1:
            assert time.monotonic() < deadline, '/clock not matched'
            executor.spin_once(timeout_sec=0.01)
        monkeypatch.setattr(demo, 'CLOCK_RESEND_S', 0.0)
        resends = {}
        t = 5_000_000_000                 # a step whose /clock the node never got
        stage = ClockResend(lambda t_ns: late.get_clock().now().nanoseconds >= t_ns, late,
                            clock_pub, resends)
        assert not stage(t) and resends == {}        # first look: no resend yet
        assert not stage(t) and resends == {'late_node': 1}
        deadline = time.monotonic() + 5.0
        while not stage(t):
            assert time.monotonic() < deadline, 'the resent /clock did not arrive'
            executor.spin_once(timeout_sec=0.01)
        assert late.get_clock().now().nanoseconds == t
        assert stage(t + 0) and resends['late_node'] >= 1
        before = dict(resends)
        assert ClockResend(lambda t_ns: True, late, clock_pub, resends)(t + 10**9)
        assert resends == before                     # a settled stage resends nothing
    finally:
        executor.shutdown(timeout_sec=0.1)
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown(context=ctx)
