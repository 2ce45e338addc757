"""./run: the project's entry point names the commands it knows when given another."""

from __future__ import annotations

from pathlib import Path
import subprocess

REPO = Path(__file__).resolve().parents[2]


def test_an_unknown_command_lists_the_commands():
    done = subprocess.run([str(REPO / 'run'), 'no_such_command'], capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 2
    last = done.stderr.strip().splitlines()[-1]
    assert last.startswith("run: unknown command 'no_such_command'; the commands are: demo test")
    for command in ('icm_controller', 'fake_base', 'teleop_keyboard', 'teleop_joy',
                    'scenario_player', 'cob-icm'):
        assert f' {command}' in last
