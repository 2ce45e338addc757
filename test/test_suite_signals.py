"""The suite runs as on a terminal also when started with SIGINT and SIGHUP ignored.

A script that starts the suite in the background hands it SIGINT ignored, nohup SIGHUP
ignored; test/conftest.py catches both in every test process so that the processes the
tests start see the signals as on a terminal (a test that signals a child would otherwise
wait for it to the end of its time, or for ever).
"""

from pathlib import Path
import signal
import subprocess
import sys
import textwrap

import pytest

HERE = Path(__file__).resolve().parent

PROBE = textwrap.dedent("""
    import signal, subprocess, sys

    CHILD = ('import signal; print(signal.getsignal(signal.SIGINT) is signal.default_int_handler,'
             ' signal.getsignal(signal.SIGHUP) is signal.SIG_DFL)')

    def test_probe():
        here = (signal.getsignal(signal.SIGINT) is signal.default_int_handler,
                signal.getsignal(signal.SIGHUP) not in (signal.SIG_IGN, signal.SIG_DFL))
        child = subprocess.run([sys.executable, '-c', CHILD], capture_output=True, text=True,
                               timeout=60).stdout.split()
        print('PROBE', here, child)
        assert here == (True, True) and child == ['True', 'True']
""")

#: starts pytest with both signals ignored, as nohup and a background job of a script do
IGNORING = ('import os, signal, sys; signal.signal(signal.SIGINT, signal.SIG_IGN); '
            'signal.signal(signal.SIGHUP, signal.SIG_IGN); '
            'os.execv(sys.executable, [sys.executable, "-m", "pytest"] + sys.argv[1:])')


@pytest.mark.parametrize('workers', [['-p', 'no:xdist'], ['-n', '1']])
def test_a_suite_started_ignoring_sigint_and_sighup_gives_its_children_the_defaults(
        tmp_path: Path, workers: list[str]) -> None:
    """In the test process (main or an xdist worker) and in a process a test starts."""
    (tmp_path / 'test_probe.py').write_text(PROBE)
    env = {'PYTHONPATH': str(HERE), 'PATH': '/usr/bin:/bin'}
    run = subprocess.run(
        [sys.executable, '-c', IGNORING, '-c', '/dev/null', '-p', 'conftest', '-q', '-s',
         '-p', 'no:cacheprovider', *workers, str(tmp_path / 'test_probe.py')],
        capture_output=True, text=True, timeout=120, env=env, cwd=tmp_path)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    assert signal.getsignal(signal.SIGINT) is not signal.SIG_IGN
