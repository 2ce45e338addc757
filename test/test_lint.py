"""The package, its tests and its benchmarks pass ruff (configured in ruff.toml)."""

from pathlib import Path
import shutil
import subprocess
import sys

import pytest

ROOT = Path(__file__).resolve().parent.parent
PATHS = ['cob_icm_controller', 'test', 'benchmarks', 'setup.py']


def _ruff():
    exe = Path(sys.executable).with_name('ruff')
    return str(exe) if exe.is_file() else shutil.which('ruff')


def test_ruff_finds_nothing():
    ruff = _ruff()
    if ruff is None:
        pytest.fail('ruff is not installed: pip install -e .[test]')
    result = subprocess.run([ruff, 'check', '--no-cache', '--output-format', 'concise', *PATHS],
                            cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stdout[-4000:] + result.stderr[-2000:]


def test_ruff_sees_a_finding(tmp_path):
    """The configuration is in force: an unused import in a file of the tree is reported."""
    ruff = _ruff()
    if ruff is None:
        pytest.fail('ruff is not installed: pip install -e .[test]')
    probe = tmp_path / 'probe.py'
    probe.write_text('"""A module."""\n\nimport os\n')
    result = subprocess.run([ruff, 'check', '--no-cache', '--config', str(ROOT / 'ruff.toml'),
                             str(probe)], capture_output=True, text=True, timeout=60)
    assert result.returncode == 1 and 'F401' in result.stdout, result.stdout
