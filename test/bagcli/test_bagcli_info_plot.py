"""``cob-icm info`` and ``cob-icm plot`` on a synthetic run bag (core sim, realistic topics)."""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import numpy as np
import pytest

from bagcli_testlib import twist, write_sim_run
from cob_icm_controller.bag import BagWriter
from cob_icm_controller.bag.reader import info
from cob_icm_controller.cli import main
from cob_icm_controller.cli.bag import format_info


@pytest.fixture(scope='module')
def sim_bag(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, object]:
    """Return a bag of a 4 s fig8 sim run (80 cycles from t = 5 s) and the sim result."""
    path = tmp_path_factory.mktemp('sim') / 'run'
    return path, write_sim_run(path, duration=4.0)


def _plot(path: Path, out: Path, *extra: str) -> list[str]:
    """Run ``cob-icm plot`` in this process; return the paths it printed."""
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(['plot', str(path), '-o', str(out), *extra]) == 0
    return buf.getvalue().split()


@pytest.fixture(scope='module')
def plotted(sim_bag, tmp_path_factory) -> tuple[list[str], dict]:
    """Return what ``cob-icm plot`` printed for the sim bag, and the bag's files before it."""
    path, _ = sim_bag
    before = {p: p.read_bytes() for p in path.iterdir()}
    return _plot(path, tmp_path_factory.mktemp('figs')), before


def test_info_prints_what_ros2_bag_info_prints(sim_bag, capsys):
    """Files, size, storage, duration, start/end, counts and one line per topic."""
    path, _ = sim_bag
    assert main(['info', str(path)]) == 0
    out = capsys.readouterr().out
    lines = out.splitlines()
    assert lines[0] == 'Files:             run_0.mcap'
    assert lines[1].startswith('Bag size:          ') and lines[1].endswith('KiB')
    assert 'Storage id:        mcap' in lines
    assert 'Duration:          4.000000000s' in lines
    assert lines[5].startswith('Start:') and lines[5].endswith('(5.000000000)')
    assert lines[6].startswith('End:') and lines[6].endswith('(9.000000000)')
    assert 'Messages:          400' in lines
    topic_lines = [line.strip().removeprefix('Topic information: ') for line in lines
                   if 'Topic: ' in line]
    assert topic_lines == [
        f'Topic: {name} | Type: {type_name} | Count: 80 | Serialization Format: cdr'
        for name, type_name in (('/cmd_vel', 'geometry_msgs/msg/Twist'),
                                ('/icm_state', 'geometry_msgs/msg/Vector3Stamped'),
                                ('/icm_target', 'geometry_msgs/msg/Vector3Stamped'),
                                ('/joint_states', 'sensor_msgs/msg/JointState'),
                                ('/wheel_commands', 'trajectory_msgs/msg/JointTrajectory'))]


def test_info_json_is_the_reader_summary(sim_bag, capsys):
    """--json: one JSON object, the same numbers as bag.reader.info."""
    path, _ = sim_bag
    assert main(['info', '--json', str(path)]) == 0
    data = json.loads(capsys.readouterr().out)
    expected = info(path)
    assert data == json.loads(json.dumps(expected))
    assert data['message_count'] == 400 and data['duration_ns'] == 4_000_000_000
    assert {t['name']: t['count'] for t in data['topics']}['/wheel_commands'] == 80


def test_info_text_of_a_multi_file_compressed_recovered_bag():
    """Several files, compression and recovery notes appear as their own lines."""
    text = format_info({
        'files': ['/x/a_0.mcap', '/x/a_1.mcap'], 'size': 5 * 1024 ** 2 + 1,
        'storage_identifier': 'mcap', 'ros_distro': '', 'duration_ns': 1_500_000_000,
        'start_ns': 0, 'end_ns': 1_500_000_000, 'message_count': 3, 'topics': [],
        'compression': 'zstd', 'problems': ['a_1.mcap: file has no summary (not closed)']})
    lines = text.splitlines()
    assert lines[:2] == ['Files:             a_0.mcap', '                   a_1.mcap']
    assert 'Bag size:          5.0 MiB' in lines and 'Duration:          1.500000000s' in lines
    assert 'Compression:       zstd (chunks)' in lines
    assert any(line.startswith('Warning:') and 'no summary' in line for line in lines)


def test_plot_writes_the_papers_figures(sim_bag, plotted):
    """The figures of a recorded run, from icm_state, icm_target, wheel_commands, joint_states."""
    path, _ = sim_bag
    printed, before = plotted
    names = sorted(Path(p).name for p in printed)
    # a 4 s run: the field (Fig. 7) and the Fig. 8 set, no Fig. 9
    assert names == sorted(['fig7a_potential_cartesian.png', 'fig7b_potential_plane.png',
                            'fig8a_icm_path.png', 'fig8b_setpoints.png',
                            'fig8c_error_force_velocity.png', 'steer_rates.png'])
    for p in printed:
        data = Path(p).read_bytes()
        assert data[:8] == b'\x89PNG\r\n\x1a\n' and len(data) > 5000
    assert {p: p.read_bytes() for p in path.iterdir()} == before      # the bag is untouched


def test_plot_measured_adds_the_measured_icm_to_8a_and_8b(sim_bag, plotted, tmp_path):
    """--measured draws the joint_states ICM into 8a and 8b; the other figures are unchanged."""
    path, _ = sim_bag
    figures = {name: {Path(p).name: Path(p).read_bytes() for p in printed} for name, printed in
               (('plain', plotted[0]), ('again', _plot(path, tmp_path / 'again')),
                ('measured', _plot(path, tmp_path / 'measured', '--measured')))}
    assert figures['plain'] == figures['again']          # the same run draws the same bytes
    plain, measured = figures['plain'], figures['measured']
    assert sorted(measured) == sorted(plain)
    changed = sorted(name for name in plain if measured[name] != plain[name])
    assert changed == ['fig8a_icm_path.png', 'fig8b_setpoints.png']


def test_plot_arrays_follow_the_recorded_run(sim_bag):
    """load_run maps joints by name and samples at the cycle stamps: the sim's own arrays."""
    from cob_icm_controller.bag.runlog import load_run
    from cob_icm_controller.core.base import BaseConfig
    path, result = sim_bag
    base = BaseConfig()
    run = load_run(path, list(base.steer_joints) + list(base.drive_joints))
    log = result.log
    np.testing.assert_array_equal(run.icm_state.values, log.icm)
    np.testing.assert_array_equal(run.icm_target.values, log.target_limited)
    np.testing.assert_array_equal(run.wheel_commands.velocity[:, :4], log.steer_rate_cmd)
    np.testing.assert_array_equal(run.wheel_commands.velocity[:, 4:], log.drive_rate_cmd)
    np.testing.assert_array_equal(run.joint_states.position[:, :4], log.steer_angle)
    assert np.all(np.diff(run.icm_state.stamp_ns) == 50_000_000)
    assert len(run.inputs) == 80 and run.input_topics == {'cmd_vel': '/cmd_vel'}


def test_plot_needs_the_controller_topics(tmp_path, capsys):
    """A bag without icm_state/icm_target/wheel_commands: one line naming them, no output."""
    path = tmp_path / 'inputs_only'
    with BagWriter(path) as bag:
        bag.add_topic('/cmd_vel', 'geometry_msgs/msg/Twist')
        bag.write('/cmd_vel', twist(0.1, 0, 0), 1)
    out = tmp_path / 'figs'
    assert main(['plot', str(path), '-o', str(out)]) == 1
    err = capsys.readouterr().err
    assert err.count('\n') == 1
    assert '/icm_state, /icm_target, /wheel_commands' in err
    assert not out.exists()


def test_plot_output_errors(sim_bag, tmp_path, capsys):
    """-o naming a file or the bag directory itself: one line, status 1."""
    path, _ = sim_bag
    a_file = tmp_path / 'file.txt'
    a_file.write_text('x')
    for target in (a_file, path):
        assert main(['plot', str(path), '-o', str(target)]) == 1
        err = capsys.readouterr().err
        assert err.count('\n') == 1 and err.startswith('cob-icm plot: error:'), err
    assert a_file.read_text() == 'x'


def test_plot_finds_a_namespaced_run(tmp_path, capsys):
    """Topics under /robot are found; two namespaces need --namespace."""
    from cob_icm_controller.bag import BagReader
    from cob_icm_controller.bag.runlog import load_run
    src = tmp_path / 'plain'
    write_sim_run(src, duration=0.5)
    both = tmp_path / 'both'
    topics = {t.name: t.type for t in BagReader(src).topic_info()}
    with BagWriter(both) as out, BagReader(src) as reader:
        for ns in ('/robot', '/other'):
            for name, type_name in topics.items():
                out.add_topic(ns + name, type_name)
        for topic, _, log_ns, publish_ns, data in reader.messages():
            for ns in ('/robot', '/other'):
                out.write(ns + topic, data, log_ns, publish_ns)
    assert main(['plot', str(both), '-o', str(tmp_path / 'f')]) == 1
    assert '--namespace' in capsys.readouterr().err
    run = load_run(both, [f'{j}' for j in _joints()], namespace='robot')
    assert run.wheel_commands.topic == '/robot/wheel_commands'
    assert len(run.wheel_commands.stamp_ns) == 10


def _joints() -> list[str]:
    from cob_icm_controller.core.base import BaseConfig
    base = BaseConfig()
    return list(base.steer_joints) + list(base.drive_joints)
