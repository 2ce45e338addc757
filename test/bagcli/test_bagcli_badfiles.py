"""Bad inputs for info, plot and replay: one line on stderr, status 1, input untouched."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import pytest

from bagcli_testlib import child_env, run_commands, write_sim_run
from cob_icm_controller.cli import main


@pytest.fixture(scope='module')
def bad_inputs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Return {kind: path} of unusable inputs, made from a valid run bag."""
    root = tmp_path_factory.mktemp('bad')
    good = root / 'good'
    write_sim_run(good, duration=0.5)
    data = (good / 'good_0.mcap').read_bytes()
    paths = {
        'cut in magic': (root / 'cut5.mcap', data[:5]),
        'cut in header': (root / 'cut30.mcap', data[:30]),
        'random bytes': (root / 'random.mcap', os.urandom(4096)),
        'text file': (root / 'notes.txt', b'not a bag at all\n'),
        'png file': (root / 'image.mcap', b'\x89PNG\r\n\x1a\n' + bytes(200)),
        'zero length': (root / 'empty.mcap', b''),
    }
    out = {}
    for kind, (path, content) in paths.items():
        path.write_bytes(content)
        out[kind] = path
    broken_dir = root / 'broken_bag'
    broken_dir.mkdir()
    (broken_dir / 'metadata.yaml').write_text('rosbag2_bagfile_information: [unclosed\n')
    out['bad metadata.yaml'] = broken_dir
    out['empty directory'] = root / 'nothing_here'
    out['empty directory'].mkdir()
    out['missing path'] = root / 'does_not_exist'
    return out


def _digest(path: Path) -> dict[str, str]:
    """Return {file: sha256} of a file or of every file in a directory."""
    if not path.exists():
        return {}
    files = [path] if path.is_file() else sorted(p for p in path.rglob('*') if p.is_file())
    return {str(p): hashlib.sha256(p.read_bytes()).hexdigest() for p in files}


COMMANDS = {
    'info': lambda bag, tmp: ['info', str(bag)],
    'info --json': lambda bag, tmp: ['info', '--json', str(bag)],
    'plot': lambda bag, tmp: ['plot', str(bag), '-o', str(tmp / 'figs')],
    'replay': lambda bag, tmp: ['replay', str(bag), '--delay', '0'],
    'replay --check': lambda bag, tmp: ['replay', '--check', str(bag)],
}


@pytest.mark.parametrize('command', sorted(COMMANDS))
def test_every_bad_input_is_one_line(bad_inputs, command, tmp_path, capsys):
    """Each command, each bad input: status 1, one 'cob-icm CMD: error:' line, nothing else."""
    for kind, path in bad_inputs.items():
        before = _digest(path)
        status = main(COMMANDS[command](path, tmp_path))
        captured = capsys.readouterr()
        assert status == 1, (kind, captured)
        assert captured.err.count('\n') == 1, (kind, captured.err)
        name = command.split()[0]
        assert captured.err.startswith(f'cob-icm {name}: error: '), (kind, captured.err)
        assert 'Traceback' not in captured.err and captured.out == '', (kind, captured)
        assert _digest(path) == before, kind
        assert not (tmp_path / 'figs').exists(), kind


@pytest.mark.parametrize('command, kind', [('info', 'random bytes'), ('plot', 'cut in header'),
                                           ('replay', 'png file')])
def test_bad_input_in_a_real_process(bad_inputs, command, kind, tmp_path):
    """The same in a process of its own: no traceback reaches the terminal."""
    path = bad_inputs[kind]
    before = _digest(path)
    result = run_commands(COMMANDS[command](path, tmp_path),
                          env=child_env(ROS_AUTOMATIC_DISCOVERY_RANGE='OFF'))
    assert result.returncode == 1, result
    assert result.stderr.count('\n') == 1 and 'Traceback' not in result.stderr, result.stderr
    assert result.stderr.startswith(f'cob-icm {command}: error: ')
    assert _digest(path) == before


def test_bad_arguments_are_one_line(tmp_path, capsys):
    """Argparse errors (bad rate, bad remap, missing -o): one line, status 2."""
    bag = tmp_path / 'x'
    for argv in (['replay', str(bag), '--rate', '0'], ['replay', str(bag), '--remap', 'a'],
                 ['plot', str(bag)], ['record'], ['info']):
        with pytest.raises(SystemExit) as exit_info:
            main(argv)
        assert exit_info.value.code == 2
        err = capsys.readouterr().err
        assert err.count('\n') == 1 and 'error:' in err, err
