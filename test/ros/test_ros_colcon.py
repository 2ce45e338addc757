"""A colcon-built install is found the way ``ros2 run`` looks: ament index -> lib/<pkg>/<exe>."""

from __future__ import annotations

import os
from pathlib import Path
import shutil
import subprocess
import sys

import pytest

from ros_testlib import REPO

PACKAGE = 'cob_icm_controller'
EXECUTABLES = ('icm_controller', 'fake_base', 'teleop_keyboard', 'teleop_joy',
               'scenario_player', 'foxglove_view', 'cob-icm')
COPY_IGNORE = shutil.ignore_patterns('.venv', '.git', 'runs', 'build', 'install', 'log',
                                     '__pycache__', '*.egg-info', '.pytest_cache',
                                     '.hypothesis', 'test', 'benchmarks', 'figs')


def _colcon() -> Path:
    colcon = Path(sys.executable).parent / 'colcon'
    if not colcon.exists():
        found = shutil.which('colcon')
        if found is None:
            pytest.skip('colcon is not installed (pip install colcon-core colcon-ros '
                        'colcon-python-setup-py colcon-bash ros-jazzy-ament-package)')
        colcon = Path(found)
    return colcon


@pytest.fixture(scope='module')
def install(tmp_path_factory) -> Path:
    """Colcon build a copy of the package into a workspace of its own; return install/."""
    colcon = _colcon()
    ws = tmp_path_factory.mktemp('colcon_ws')
    shutil.copytree(REPO, ws / 'src' / PACKAGE, ignore=COPY_IGNORE)
    env = dict(os.environ, PATH=f'{Path(sys.executable).parent}{os.pathsep}'
                                f'{os.environ.get("PATH", "")}')
    proc = subprocess.run([str(colcon), '--log-base', str(ws / 'log'), 'build',
                           '--base-paths', str(ws / 'src'), '--build-base', str(ws / 'build'),
                           '--install-base', str(ws / 'install')],
                          cwd=ws, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return ws / 'install'


def _sourced_env(install: Path) -> dict:
    """Return the environment after ``source install/setup.bash`` (venv kept in the index)."""
    venv = Path(sys.prefix)
    script = (f'export AMENT_PREFIX_PATH="{venv}"; source "{install}/setup.bash" >/dev/null; '
              'env -0')
    out = subprocess.run(['bash', '-c', script], capture_output=True, timeout=60,
                         env=dict(os.environ), check=True).stdout
    env = dict(item.split('=', 1) for item in out.decode().split('\0') if '=' in item)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'OFF'
    return env


def test_ament_index_finds_the_installed_executables(install):
    env = _sourced_env(install)
    probe = ('from ament_index_python.packages import get_package_prefix, '
             'get_package_share_directory\n'
             'import cob_icm_controller\n'
             f'print(get_package_prefix("{PACKAGE}"))\n'
             f'print(get_package_share_directory("{PACKAGE}"))\n'
             'print(cob_icm_controller.__file__)\n')
    out = subprocess.run([sys.executable, '-c', probe], env=env, capture_output=True,
                         text=True, timeout=60, cwd=install)      # not the source tree
    assert out.returncode == 0, out.stderr
    prefix, share, module = (Path(line) for line in out.stdout.split())
    assert prefix.is_relative_to(install)                   # the workspace, not the venv
    assert module.is_relative_to(install)                   # the installed code is imported
    assert (share / 'package.xml').is_file()
    assert (share / 'config' / 'cob3.yaml').is_file()
    for installed in ('urdf/cob3.urdf', 'launch/cob3.launch.py', 'foxglove/cob3_layout.json'):
        assert (share / installed).is_file(), installed
    assert (prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / PACKAGE).is_file()
    for exe in EXECUTABLES:                                 # what `ros2 run` executes
        assert os.access(prefix / 'lib' / PACKAGE / exe, os.X_OK), exe

    # and it runs: the installed controller refuses a bad parameter with its one line
    exe = prefix / 'lib' / PACKAGE / 'icm_controller'
    run = subprocess.run([str(exe), '--ros-args', '--params-file',
                          str(share / 'config' / 'cob3.yaml'), '-p', 'd_max:=0.0'],
                         env=env, capture_output=True, text=True, timeout=60, cwd=install)
    assert run.returncode == 1
    assert run.stderr.strip() == ('icm_controller: error: parameter d_max = 0.0 is out of '
                                  'range (0.0, 100.0]')
