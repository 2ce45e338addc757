"""The node executables' command lines: --help, parameters they do not declare, bad ROS args.

run_main is called in-process with a node factory that fails loudly, so that a command line
which should be answered before any node is made shows it; the console scripts themselves
run as processes (their --help must not start ROS at all).
"""

from __future__ import annotations

import os
from pathlib import Path
import subprocess
import sys

import pytest

from cob_icm_controller.ros.controller_node import IcmControllerNode
from cob_icm_controller.ros.runtime import StartupError, run_main
from cob_icm_controller.ros.scenario_player import ScenarioPlayerNode

REPO = Path(__file__).resolve().parents[2]
CONFIG = REPO / 'config' / 'cob3.yaml'
BIN = Path(sys.executable).parent
PROGS = ('fake_base', 'icm_controller', 'scenario_player', 'teleop_joy', 'teleop_keyboard')


def never(context):
    """A node factory for command lines that must be answered before any node is made."""
    raise StartupError('a node was made')


@pytest.mark.parametrize('prog', PROGS)
@pytest.mark.parametrize('flag', ['-h', '--help'])
def test_help_lists_what_the_node_does_its_topics_and_parameters_and_makes_no_node(
        prog, flag, capsys):
    from cob_icm_controller.core.parameters import NODES
    status = run_main(prog, [prog, flag], never)
    out = capsys.readouterr()
    assert status == 0, out.err
    assert out.err == ''
    assert out.out.startswith(f'usage: {prog} [-h] [--ros-args')
    for param in NODES[prog]:
        line = next((ln for ln in out.out.splitlines() if ln.startswith(f'  {param.name} (')),
                    None)
        assert line is not None, f'{param.name} missing from the help'
        assert f'default {param.default_text()}' in line
        if param.unit:
            assert param.unit in line
    assert 'publishes:' in out.out


def test_help_names_the_controller_topics():
    from cob_icm_controller.ros.usage import help_text
    text = help_text('icm_controller')
    for topic in ('cmd_vel/joy', 'joint_states', 'wheel_commands', 'icm_state', 'icm_target',
                  'cmd_vel_active', 'diagnostics'):
        assert topic in text


@pytest.mark.parametrize('prog', PROGS)
def test_every_console_script_answers_help_without_starting(prog):
    # scenario_player without this drove the base with its scenario for 10 s
    script = BIN / prog
    if not script.exists():
        pytest.skip(f'{script} is not installed in this environment')
    done = subprocess.run([str(script), '--help'], capture_output=True, text=True,
                          timeout=30, stdin=subprocess.DEVNULL,
                          env={**os.environ, 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'OFF'})
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith(f'usage: {prog}')
    assert done.stderr == ''


def test_an_argument_outside_ros_args_is_one_line_and_status_2(capfd):
    status = run_main('icm_controller', ['icm_controller', '--bogus'], never)
    err = capfd.readouterr().err.strip().splitlines()
    assert status == 2
    assert len(err) == 1 and "'--bogus'" in err[0] and '--ros-args' in err[0]


@pytest.mark.parametrize('ros_args, word', [
    (['--bogus'], '--bogus'),
    (['-p'], '-p'),
    (['-r', 'a'], 'remap'),
    (['--params-file'], '--params-file'),
])
def test_bad_ros_arguments_are_one_plain_line_and_status_2(ros_args, word, capfd):
    status = run_main('icm_controller', ['icm_controller', '--ros-args', *ros_args], never)
    err = capfd.readouterr().err.strip().splitlines()
    assert status == 2
    assert len(err) == 1, err                   # rcl's own [ERROR] log line held back
    assert err[0].startswith('icm_controller: error: ') and word in err[0]
    assert "['" not in err[0] and '/project/src' not in err[0] and '.c:' not in err[0]


def _warnings(err: str) -> list[str]:
    return [line for line in err.splitlines() if 'is not a parameter of' in line]


def test_a_parameter_the_node_does_not_declare_is_warned_about_with_the_nearest_name(
        tmp_path, capfd):
    params = tmp_path / 'params.yaml'
    params.write_text('icm_controller:\n  ros__parameters:\n    k_pp: 3.0\n'
                      '/**:\n  ros__parameters:\n    wheel_radiuss: 0.1\n'
                      '    max_drive_rate: 12.0\n')
    argv = ['icm_controller', '--ros-args', '-p', 'controler:=sphere',
            '--params-file', str(params)]
    status = run_main('icm_controller', argv,
                      lambda context: [IcmControllerNode(context=context)],
                      done=lambda: True)
    warned = _warnings(capfd.readouterr().err)
    assert status == 0
    assert len(warned) == 3, warned
    assert any("'controler'" in w and "did you mean 'controller'" in w for w in warned)
    assert any("'k_pp'" in w and "did you mean 'k_p'" in w for w in warned)
    assert any("'wheel_radiuss'" in w and "did you mean 'wheel_radius'" in w for w in warned)


def test_the_shared_base_section_gives_no_warning_to_a_node_without_those_parameters(capfd):
    # the /** section holds the base geometry for icm_controller and fake_base; a
    # scenario_player started with the same file does not declare it and must not be told
    argv = ['scenario_player', '--ros-args', '--params-file', str(CONFIG),
            '-p', 'duraton:=1.0']
    status = run_main('scenario_player', argv,
                      lambda context: [ScenarioPlayerNode(context=context)],
                      done=lambda: True)
    warned = _warnings(capfd.readouterr().err)
    assert status == 0
    assert len(warned) == 1 and "'duraton'" in warned[0] and "'duration'" in warned[0]
