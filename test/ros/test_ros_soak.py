"""A shortened soak: the random scenario through both nodes on simulated time, recorded.

The whole 2-hour run is ``./run demo --scenario random --duration 7200 --controller sphere
--json`` (about 45 minutes here: the lockstep costs ~3.5 ms of wall time per 10 ms step); the
test runs 30 s of it.  Both check the same: no limit violation, the demo's own measurement of
its resident-memory growth (VmRSS after the warm-up to the end of the run) under 10 MiB, and
every message published on a recorded topic in the bag.
"""

from __future__ import annotations

import resource

import yaml

from cob_icm_controller.ros.demo import run_demo

DURATION = 20.0
CYCLE_TOPICS = ('/wheel_commands', '/icm_state', '/icm_target', '/cmd_vel_active',
                '/diagnostics', '/cmd_vel')
STEP_TOPICS = ('/joint_states', '/fake_base/odom', '/wheel_slip', '/clock')


def _max_rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def test_random_soak_through_both_nodes(tmp_path):
    run_demo('random', duration=5.0, controller='sphere', out=tmp_path / 'warm')
    peak_before = _max_rss_mib()
    result = run_demo('random', duration=DURATION, seed=3, controller='sphere',
                      out=tmp_path)
    peak_growth = _max_rss_mib() - peak_before
    m = result.metrics
    assert m['cycles'] == int(DURATION * 20)
    assert m['steer_rate_violations'] == 0 and m['drive_rate_violations'] == 0
    assert m['max_slip'] < 0.05
    # the run's own resident memory, sampled once a simulated second from the end of the
    # warm-up (a tenth of the run) to the end of the run, before the metrics are computed
    assert m['rss_baseline_mib'] is not None, 'VmRSS was not sampled'
    assert m['rss_growth_mib'] < 10.0, f'resident memory grew by {m["rss_growth_mib"]:.1f} MiB'
    assert m['rss_peak_growth_mib'] < 10.0
    # and the process's peak, metrics included, past the warm-up run's
    assert peak_growth < 10.0, f'peak resident memory grew by {peak_growth:.1f} MiB'
    meta = yaml.safe_load((result.bag / 'metadata.yaml').read_text())
    counts = {t['topic_metadata']['name']: t['message_count']
              for t in meta['rosbag2_bagfile_information']['topics_with_message_count']}
    # every message published was recorded: the nodes' publish calls, counted per topic,
    # equal the recorder's and the bag's counts (beside what the recorder writes itself:
    # the transforms from odom and joint_states, one per odom message, and the URDF)
    derived = {t: counts.pop(t) for t in ('/tf', '/tf_static', '/robot_description')}
    assert derived == {'/tf': counts['/odom'], '/tf_static': 1, '/robot_description': 1}
    assert result.published == result.recorded == counts
    assert m['count_mismatch_topics'] == []
    assert m['messages_published'] == m['messages_recorded'] == sum(counts.values())
    # the topics published together have equal counts, those of the run's cycles and plant
    # steps (fig8's 10 s: 201 and 1006, one more cycle and half a cycle of steps than 10 s)
    assert {counts[t] for t in CYCLE_TOPICS} == {int(DURATION * 20) + 1}
    # (and /clock as often again as the demo had to resend it to a node that missed it)
    steps = int(round((DURATION + 0.05) * 100)) + 1
    assert {counts[t] for t in STEP_TOPICS if t != '/clock'} == {steps}
    assert counts['/clock'] == steps + m['clock_resends']
    assert sum(counts.values()) + sum(derived.values()) == result.messages
    # and the independent reader opens it with the same topics and counts, and decodes
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore
    typestore = get_typestore(Stores.ROS2_JAZZY)
    with Reader(result.bag) as reader:
        assert {c.topic: c.msgcount for c in reader.connections} == {**counts, **derived}
        commands = [typestore.deserialize_cdr(raw, conn.msgtype)
                    for conn, _, raw in reader.messages()
                    if conn.topic == '/wheel_commands']
    assert len(commands) == counts['/wheel_commands']
    # log times are simulated time, publish times the middleware's source timestamps
    from cob_icm_controller.bag.reader import BagReader
    times = [(log, pub) for _, _, log, pub, _ in BagReader(result.bag).messages(
        ['/wheel_commands'])]
    assert times[-1][0] < 10**12 < 10**18 < times[-1][1]
    assert all(len(c.points[0].velocities) == 8 for c in commands)
