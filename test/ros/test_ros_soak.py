"""A shortened soak: the random scenario through both nodes on simulated time, recorded.

The whole 2-hour run is ``cob-icm demo --scenario random --duration 7200 --fast
--controller sphere`` (about 45 minutes here: the lockstep costs ~3.5 ms of wall time per
10 ms step); the test runs 60 s of it.
"""

from __future__ import annotations

import resource

import yaml

from cob_icm_controller.ros.demo import run_demo

DURATION = 60.0
CYCLE_TOPICS = ('/wheel_commands', '/icm_state', '/icm_target', '/cmd_vel_active',
                '/diagnostics', '/cmd_vel')
STEP_TOPICS = ('/joint_states', '/odom', '/wheel_slip', '/clock')


def _max_rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def test_random_soak_through_both_nodes(tmp_path):
    run_demo('random', duration=5.0, controller='sphere', out=tmp_path / 'warm', plot=False)
    rss_before = _max_rss_mib()
    result = run_demo('random', duration=DURATION, seed=3, controller='sphere',
                      out=tmp_path, plot=False)
    rss_growth = _max_rss_mib() - rss_before
    m = result.metrics
    assert m['cycles'] == int(DURATION * 20)
    assert m['steer_rate_violations'] == 0 and m['drive_rate_violations'] == 0
    assert m['max_slip'] < 0.05
    assert rss_growth < 10.0, f'resident memory grew by {rss_growth:.1f} MiB'
    meta = yaml.safe_load((result.bag / 'metadata.yaml').read_text())
    counts = {t['topic_metadata']['name']: t['message_count']
              for t in meta['rosbag2_bagfile_information']['topics_with_message_count']}
    # every message published was recorded: the topics published together have equal
    # counts, and the counts are those of the run's cycles and plant steps
    # (fig8's 10 s: 201 and 1006, one more cycle and half a cycle of steps than 10 s)
    assert {counts[t] for t in CYCLE_TOPICS} == {int(DURATION * 20) + 1}
    assert {counts[t] for t in STEP_TOPICS} == {int(round((DURATION + 0.05) * 100)) + 1}
    assert sum(counts.values()) == result.messages
    # and the independent reader opens it with the same topics and counts, and decodes
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore
    typestore = get_typestore(Stores.ROS2_JAZZY)
    with Reader(result.bag) as reader:
        assert {c.topic: c.msgcount for c in reader.connections} == counts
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
