"""cob-icm demo: the scenario through both nodes, metrics measured on the topics."""

from __future__ import annotations

import json
import math
from pathlib import Path
import subprocess
import sys
import time

from mcap.reader import make_reader
import pytest
import yaml

from cob_icm_controller import cli
from cob_icm_controller.bag import BagReader
from cob_icm_controller.core.config import load_all
from cob_icm_controller.core.scenarios import make_scenario
from cob_icm_controller.core.sim import simulate
from cob_icm_controller.ros.demo import run_demo

TOPICS = {'/cmd_vel', '/wheel_commands', '/joint_states', '/odom', '/icm_state', '/icm_target',
          '/cmd_vel_active', '/wheel_slip', '/diagnostics', '/clock', '/cycle_inputs',
          '/fake_base/odom', '/icm_markers', '/tf', '/tf_static', '/robot_description'}


def test_fast_demo_reproduces_the_core_closed_loop_through_the_topics(tmp_path):
    """Lockstep makes the ROS run the core's loop: same commands, same metrics."""
    result = run_demo('fig8', out=tmp_path, fast=True, record=True)
    m = result.metrics
    assert m['cycles'] == 200 and m['sim_time'] == pytest.approx(10.0)
    assert m['steer_rate_violations'] == 0 and m['drive_rate_violations'] == 0
    base, ctrl, plant, _ = load_all(None)
    core = simulate(make_scenario('fig8'), 'paper', base=base, controller_config=ctrl,
                    plant_config=plant, guard=True).metrics
    for key, value in core.items():
        if key == 'wall_time' or key not in m:          # plant internals are not on topics
            continue
        if isinstance(value, float):
            assert m[key] == pytest.approx(value, rel=1e-6, abs=1e-12), key
        else:
            assert m[key] == value, key

    # the bag: a rosbag2 directory with every topic of the run
    bag = result.bag
    assert bag.parent == tmp_path and bag.name.startswith('demo_fig8_')
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    counts = {t['topic_metadata']['name']: t['message_count']
              for t in meta['topics_with_message_count']}
    assert set(counts) == TOPICS
    assert counts['/wheel_commands'] >= 200 and counts['/clock'] >= 1000
    with open(bag / meta['relative_file_paths'][0], 'rb') as f:
        messages = list(make_reader(f).iter_messages())
    assert len(messages) == meta['message_count'] == result.messages
    clock = [m.log_time for _, c, m in messages if c.topic == '/clock']
    assert clock == sorted(clock) and clock[1] - clock[0] == 10_000_000   # simulated time


def test_real_time_demo_takes_the_scenario_s_time(tmp_path):
    result = run_demo('fig8', duration=1.5, out=tmp_path, fast=False, record=False)
    m = result.metrics
    assert 1.4 <= m['wall_time'] <= 3.0
    assert 27 <= m['cycles'] <= 30                # 20 Hz on the wall clock
    assert m['steer_rate_violations'] == 0


def test_cli_demo_json_prints_only_the_json_object_on_stdout(tmp_path, capsys):
    status = cli.main(['demo', '--fast', '--json', '--duration', '2', '--scenario', 'fig8',
                       '--out', str(tmp_path)])
    captured = capsys.readouterr()
    assert status == 0
    data = json.loads(captured.out)                 # the whole of stdout is one object
    assert any('steer_rate_violations' in line for line in captured.err.splitlines())
    assert data['cycles'] == 40 and data['steer_rate_violations'] == 0
    assert data['cycles_planned'] == 40 and data['shortfalls'] == []
    assert data['messages_published'] == data['messages_recorded']
    assert data['scenario'] == 'fig8' and data['controller'] == 'paper'
    bag = Path(data['bag'])
    assert (bag / 'metadata.yaml').is_file()
    assert not math.isnan(data['rms_twist_error'])
    figures = {p.name for p in (bag / 'figures').glob('*.png')}
    # a 2 s run: the field and the Fig. 8 set; Fig. 9 is for long runs only
    assert {'fig7a_potential_cartesian.png', 'fig8a_icm_path.png', 'fig8b_setpoints.png',
            'fig8c_error_force_velocity.png', 'steer_rates.png'} <= figures
    assert not any(name.startswith('fig9') for name in figures)
    saved = json.loads((bag / 'figures' / 'metrics.json').read_text())
    assert saved['cycles'] == 40


@pytest.mark.parametrize('argv, status, text', [
    (['demo', '--scenario', 'nope'], 2, "invalid choice: 'nope'"),
    (['demo', '--config', '/no/such.yaml'], 1, 'does not exist'),
    (['demo', '--duration', '-1'], 2, 'must be a positive number'),
])
def test_cli_demo_answers_bad_arguments_with_one_line(argv, status, text, capsys, tmp_path):
    try:
        got = cli.main(argv + ['--out', str(tmp_path)])
    except SystemExit as exc:                           # argparse's own errors
        got = exc.code
    assert got == status
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and text in err[0]


def test_cli_demo_without_figures_writes_the_bag_only(tmp_path, capsys):
    status = cli.main(['demo', '--fast', '--json', '--no-figures', '--duration', '1',
                       '--out', str(tmp_path)])
    data = json.loads(capsys.readouterr().out)
    assert status == 0 and data['cycles'] == 20
    bag = Path(data['bag'])
    assert (bag / 'metadata.yaml').is_file()
    assert not (bag / 'figures').exists()


HANGING_DEMO_TEARDOWN = """
import sys, time
from cob_icm_controller import cli
from cob_icm_controller.ros import demo, runtime

def stuck(self):
    time.sleep(120)                  # the middleware's destroy that never comes back

runtime.TEARDOWN_S = 1.0
demo.RecorderNode.destroy_node = stuck
sys.exit(cli.main(['demo', '--fast', '--no-figures', '--duration', '1', '--out', sys.argv[1]]))
"""


def test_a_demo_whose_teardown_hangs_ends_with_the_bag_finished(tmp_path):
    """A destroy that never returns: exit 1 after the limit, the stacks said, the bag whole."""
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, '-c', HANGING_DEMO_TEARDOWN, str(tmp_path)],
                          capture_output=True, text=True, timeout=90)
    took = time.monotonic() - t0
    print(f'ended {took:.2f} s after start, status {proc.returncode}')
    assert proc.returncode == 1 and took < 60.0, proc.stderr[-3000:]
    assert 'Timeout (0:00:01)!' in proc.stderr and 'stuck' in proc.stderr
    (bag,) = [p.parent for p in tmp_path.glob('*/metadata.yaml')]
    reader = BagReader(bag)
    assert not reader.recovered and reader.message_count > 0
