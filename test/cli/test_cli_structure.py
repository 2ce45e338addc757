"""cob-icm's package: one module per group of subcommands, found by themselves, one way imports."""

from __future__ import annotations

import ast
import os
from pathlib import Path
import subprocess
import sys

import pytest

REPO = Path(__file__).resolve().parents[2]
PACKAGE = REPO / 'cob_icm_controller'


def _imports(path: Path) -> set[str]:
    """Return the package-absolute module names ``path`` imports (relative ones resolved)."""
    parts = list(path.relative_to(REPO).with_suffix('').parts)
    if parts[-1] == '__init__':
        parts = parts[:-1]
    else:
        parts = parts[:-1]
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = parts[:len(parts) - node.level + 1]
                name = '.'.join(base + ([node.module] if node.module else []))
                if not node.module:
                    out |= {f'{name}.{a.name}' for a in node.names}
                    continue
            else:
                name = node.module or ''
            out.add(name)
    return out


def test_no_subcommand_module_imports_another_and_nothing_below_imports_the_cli():
    cli = sorted((PACKAGE / 'cli').glob('*.py'))
    modules = {f'cob_icm_controller.cli.{p.stem}' for p in cli if p.stem != '__init__'}
    for path in cli:
        own = f'cob_icm_controller.cli.{path.stem}'
        others = {m for m in modules if m != own and m != 'cob_icm_controller.cli.common'}
        if path.stem == '__main__':
            others.discard('cob_icm_controller.cli')
        assert not (_imports(path) & others), f'{path.name} imports {_imports(path) & others}'
    assert not (PACKAGE / 'cli.py').exists() and not (PACKAGE / 'bag' / 'commands.py').exists()
    for layer in ('core', 'ros', 'bag'):
        for path in (PACKAGE / layer).rglob('*.py'):
            assert not any(m == 'cob_icm_controller.cli' or m.startswith('cob_icm_controller.cli.')
                           for m in _imports(path)), path


def test_cob_icm_has_every_subcommand_and_hides_the_generator(capsys):
    from cob_icm_controller.cli import build_parser
    parser = build_parser()
    with pytest.raises(SystemExit) as exc:
        parser.parse_args(['--help'])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for command in ('sim', 'bench', 'demo', 'record', 'replay', 'plot', 'info'):
        assert f'    {command} ' in out
    assert ' docs ' not in out and 'docs,' not in out
    assert parser.parse_args(['docs']).command == 'docs'


def test_a_new_subcommand_is_one_new_module(tmp_path, monkeypatch, capsys):
    import cob_icm_controller.cli as cli
    (tmp_path / 'extra.py').write_text(
        '"""A subcommand from outside."""\n'
        'ORDER = 50\n\n\n'
        'def register(sub):\n'
        '    p = sub.add_parser("extra", help="an extra subcommand")\n'
        '    p.add_argument("--n", type=int, default=1)\n'
        '    p.set_defaults(func=lambda args: print("extra", args.n) or 0)\n')
    monkeypatch.setattr(cli, '__path__', [*cli.__path__, str(tmp_path)])
    monkeypatch.delitem(sys.modules, 'cob_icm_controller.cli.extra', raising=False)
    try:
        assert cli.main(['extra', '--n', '3']) == 0
    finally:
        sys.modules.pop('cob_icm_controller.cli.extra', None)
    assert capsys.readouterr().out == 'extra 3\n'


def test_python_dash_m_runs_cob_icm():
    done = subprocess.run([sys.executable, '-m', 'cob_icm_controller.cli', 'info', '--help'],
                          capture_output=True, text=True, timeout=60, cwd=str(REPO),
                          env={**os.environ, 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'OFF'})
    assert done.returncode == 0 and done.stdout.startswith('usage: cob-icm info')


def test_the_generated_pages_are_what_the_code_gives(tmp_path, capsys):
    from cob_icm_controller.cli import main
    from cob_icm_controller.cli.docs import pages
    assert main(['docs', '--check', str(REPO / 'docs')]) == 0
    generated = pages()
    assert set(generated) == {'parameters.md', 'cli.md'}
    for name, text in generated.items():
        assert (REPO / 'docs' / name).read_text() == text
    (tmp_path / 'parameters.md').write_text(
        generated['parameters.md'].replace('wheel radius', 'radius of the wheel'))
    (tmp_path / 'cli.md').write_text(generated['cli.md'])
    assert main(['docs', '--check', str(tmp_path)]) == 1
    err = capsys.readouterr().err
    assert 'parameters.md' in err and 'cli.md' not in err.replace('cob-icm docs', '')
    assert main(['docs', '--write', str(tmp_path)]) == 0
    assert (tmp_path / 'parameters.md').read_text() == generated['parameters.md']


def test_the_command_line_page_holds_every_executable_and_subcommand():
    page = (REPO / 'docs' / 'cli.md').read_text()
    for prog in ('icm_controller', 'fake_base', 'scenario_player', 'teleop_keyboard',
                 'teleop_joy'):
        assert f'### {prog}\n' in page and f'usage: {prog} [-h]' in page
    for command in ('sim', 'bench', 'demo', 'record', 'replay', 'plot', 'info'):
        assert f'### cob-icm {command}\n' in page
    section = page.split('### cob-icm replay\n')[1].split('\n### ')[0]
    assert '| `--remap SRC:=DST` |' in section and '| `BAG` |' in section


def test_bad_ros_arguments_of_a_bag_command_are_one_plain_line(tmp_path, capsys):
    from cob_icm_controller.cli import main
    assert main(['record', '-o', str(tmp_path / 'bag'), 'cmd_vel',
                 '--ros-args', '--bogus']) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and '--bogus' in err[0] and "['" not in err[0]
    assert not (tmp_path / 'bag').exists()


def test_every_rclpy_init_of_the_command_layer_names_its_arguments():
    # rclpy.init() without args reads sys.argv: cob-icm's own arguments would become rcl's
    for path in [*(PACKAGE / 'cli').glob('*.py'), PACKAGE / 'ros' / 'demo.py']:
        for node in ast.walk(ast.parse(path.read_text())):
            if (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
                    and node.func.attr == 'init'
                    and isinstance(node.func.value, ast.Name) and node.func.value.id == 'rclpy'):
                assert any(k.arg == 'args' for k in node.keywords), f'{path.name}:{node.lineno}'


def test_a_defect_in_a_subcommand_is_one_line_not_a_traceback(monkeypatch, capsys):
    """An exception no subcommand expected: one line naming it, status 70, no traceback."""
    import cob_icm_controller.cli.sim as sim_module

    def broken(args):
        raise RuntimeError('the table\nis broken')

    monkeypatch.setattr(sim_module, 'cmd_sim', broken)
    monkeypatch.delenv('COB_ICM_TRACEBACK', raising=False)
    from cob_icm_controller.cli import main
    assert main(['sim', '--duration', '1']) == 70
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and 'Traceback' not in err
    assert 'RuntimeError: the table is broken' in err
