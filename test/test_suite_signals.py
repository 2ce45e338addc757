"""The suite runs as on a terminal also when started with SIGINT and SIGHUP ignored.

A script that starts the suite in the background hands it SIGINT ignored, nohup SIGHUP
ignored; test/conftest.py catches both in the test processes so that the processes the
tests start stop on them as on a terminal (a test that signals a child would otherwise
wait for it to the end of its time, or for ever), while the run itself still outlives them.
"""

import os
from pathlib import Path
import subprocess
import sys
import textwrap

import pytest

HERE = Path(__file__).resolve().parent

PROBE = textwrap.dedent("""
    import os, signal, subprocess, sys, time

    def ignores(pid, sig):
        with open(f'/proc/{pid}/status') as status:
            mask = next(int(line.split()[1], 16) for line in status if line.startswith('SigIgn'))
        return bool(mask >> (sig - 1) & 1)

    def test_probe():
        os.kill(os.getpid(), signal.SIGHUP)          # the run outlives its terminal
        os.kill(os.getpid(), signal.SIGINT)          # and a Ctrl-C meant for the script
        time.sleep(0.1)
        # Python ends on an uncaught KeyboardInterrupt by the signal itself, after the traceback
        for sig in (signal.SIGINT, signal.SIGHUP):
            child = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(30)'],
                                     stderr=subprocess.PIPE, text=True)
            time.sleep(0.5)
            child.send_signal(sig)
            assert child.wait(timeout=10) == -sig
            assert (sig != signal.SIGINT) or 'KeyboardInterrupt' in child.stderr.read()
        if os.environ.get('PYTEST_XDIST_WORKER'):    # pytest's main process: still ignored
            assert ignores(os.getppid(), signal.SIGINT) and ignores(os.getppid(), signal.SIGHUP)
""")

#: starts pytest with both signals ignored, as nohup and a background job of a script do
IGNORING = ('import os, signal, sys; signal.signal(signal.SIGINT, signal.SIG_IGN); '
            'signal.signal(signal.SIGHUP, signal.SIG_IGN); '
            'os.execv(sys.executable, [sys.executable, "-m", "pytest"] + sys.argv[1:])')


@pytest.mark.parametrize('workers', [['-p', 'no:xdist'], ['-n', '0'], ['-n', '1']])
def test_a_suite_started_ignoring_sigint_and_sighup_signals_its_children_as_on_a_terminal(
        tmp_path: Path, workers: list[str]) -> None:
    """In the test process (pytest's own or an xdist worker)."""
    (tmp_path / 'test_probe.py').write_text(PROBE)
    env = {'PYTHONPATH': str(HERE), 'PATH': os.environ.get('PATH', '/usr/bin:/bin')}
    run = subprocess.run(
        [sys.executable, '-c', IGNORING, '-c', '/dev/null', '-p', 'conftest', '-q',
         '-p', 'no:cacheprovider', *workers, str(tmp_path / 'test_probe.py')],
        capture_output=True, text=True, timeout=120, env=env, cwd=tmp_path)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    assert '1 passed' in run.stdout
