"""The shell blocks of README.md and docs/ marked runnable run as written.

A block is marked by the line ``<!-- runnable -->`` right before its ```bash fence. Each
runs with bash (``-euo pipefail``) in the repository root, where ``./run`` is, within a
time limit; only blocks that take seconds are marked.  A block that sets a ROS_DOMAIN_ID
holds that domain while it runs (test/ros_domains.py), so that no test of a parallel run
meets its processes.  A block made only of ``./run test`` commands names tests of this
suite, which the suite runs anyway: for it, the named tests are collected, not run again.
"""

import os
from pathlib import Path
import re
import shlex
import subprocess

import pytest
from ros_domains import held_domain_id

ROOT = Path(__file__).resolve().parent.parent
MARK = '<!-- runnable -->'
TIMEOUT = 180       # s for one block, the virtual environment's start-up included
FENCE = re.compile(r'^```bash\s*$')
DOMAIN = re.compile(r'\bROS_DOMAIN_ID=(\d+)')


def runnable_blocks(text: str):
    """Yield ``(line number, code)`` of each marked bash block of a markdown text."""
    lines = text.splitlines()
    for i, line in enumerate(lines):
        if line.strip() != MARK:
            continue
        if i + 1 >= len(lines) or not FENCE.match(lines[i + 1]):
            raise ValueError(f'line {i + 1}: {MARK} is not followed by a ```bash fence')
        body = []
        for j in range(i + 2, len(lines)):
            if lines[j].startswith('```'):
                break
            body.append(lines[j])
        else:
            raise ValueError(f'line {i + 2}: the bash block is not closed')
        yield i + 2, '\n'.join(body) + '\n'


def _documents():
    return [ROOT / 'README.md'] + sorted((ROOT / 'docs').glob('*.md'))


def _cases():
    for path in _documents():
        for line, code in runnable_blocks(path.read_text()):
            # a block on a ROS domain of its own runs processes at the wall clock's pace
            marks = [pytest.mark.multiprocess] if DOMAIN.search(code) else []
            yield pytest.param(code, id=f'{path.relative_to(ROOT)}:{line}', marks=marks)


def test_the_readme_has_runnable_blocks():
    assert len(list(runnable_blocks((ROOT / 'README.md').read_text()))) >= 2


def test_the_block_reader():
    text = f'a\n{MARK}\n```bash\necho one\necho two\n```\n```bash\nnot marked\n```\n'
    assert list(runnable_blocks(text)) == [(3, 'echo one\necho two\n')]
    with pytest.raises(ValueError, match='not followed'):
        list(runnable_blocks(f'{MARK}\ntext\n'))


def _suite_only(code: str) -> bool:
    """Return whether every command of a block is ``./run test ...``."""
    lines = [line for line in code.splitlines() if line.strip()]
    return bool(lines) and all(line.split()[:2] == ['./run', 'test'] for line in lines)


def test_the_suite_only_reader():
    assert _suite_only('./run test test/core -q\n\n./run test test/x.py\n')
    assert not _suite_only('./run test test/core\n./run demo\n')
    assert not _suite_only('')


@pytest.mark.parametrize('code', list(_cases()))
def test_runnable_block(code):
    if _suite_only(code):
        # the same tests without running them twice: each named path is collected
        code = ''.join(shlex.join(shlex.split(line) + ['--collect-only', '-q']) + '\n'
                       for line in code.splitlines() if line.strip())
    wanted = DOMAIN.search(code)
    with held_domain_id(int(wanted.group(1)) if wanted else None) as domain:
        env = None if wanted else dict(os.environ, ROS_DOMAIN_ID=str(domain))
        result = subprocess.run(['bash', '-euo', 'pipefail', '-c', code], cwd=ROOT,
                                capture_output=True, text=True, timeout=TIMEOUT,
                                stdin=subprocess.DEVNULL, env=env)
    assert result.returncode == 0, (
        f'exit {result.returncode}\n--- stdout\n{result.stdout[-3000:]}'
        f'\n--- stderr\n{result.stderr[-3000:]}')
