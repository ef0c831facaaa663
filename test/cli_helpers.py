"""Running the ``flexjoint`` command in tests: one command, or a run stopped by a signal."""

import contextlib
import os
from pathlib import Path
import re
import subprocess
import sys
import time
import warnings

from run_helpers import env, REPO


def cli(*args, timeout=180):
    return subprocess.run([sys.executable, '-m', 'flexjoint_ros.tools.cli', *map(str, args)],
                          capture_output=True, text=True, timeout=timeout, cwd=REPO,
                          env=dict(env(), MPLBACKEND='Agg'))


def cli_in_process(capfd, *args) -> subprocess.CompletedProcess:
    """
    Run ``flexjoint <args>`` in this process; return its exit status, stdout and stderr.

    For a test about a command's message and exit status, not about its process: a new
    interpreter costs about 1 s of imports (numpy, rclpy) before the command starts.
    ``capfd`` takes what C code writes to the file descriptors too (rcl's logger), so
    a test of "one stderr line" still counts every line. The command runs in the
    repository as :func:`cli` does, and the middleware environment that ``flexjoint run``
    puts into its own process (ros/transport.py) is taken back after it. A warning goes
    to stderr under a new interpreter's filters, not into pytest's record: a stray line
    still fails a one-line test.
    """
    from flexjoint_ros.tools import cli as flexjoint_cli
    saved = dict(os.environ)
    capfd.readouterr()                  # what came before is not this command's
    try:
        with contextlib.chdir(REPO), warnings.catch_warnings():
            _warnings_as_a_new_interpreter()
            code = flexjoint_cli.main([str(arg) for arg in args])
    except SystemExit as stop:          # argparse's usage errors
        code = stop.code
    finally:
        os.environ.clear()
        os.environ.update(saved)
    sys.stdout.flush()
    sys.stderr.flush()
    out, err = capfd.readouterr()
    return subprocess.CompletedProcess(['flexjoint', *map(str, args)],
                                       0 if code is None else code, out, err)


def draw_no_report_figures(monkeypatch) -> None:
    """
    Let this process's ``flexjoint report`` draw none of the paper's figures.

    For a test about a report's lines, directory or range, not its figures
    (test_report_and_replay draws and checks those): the figures are most of a report's
    time. The stand-in makes the directory, as ``report.write_figures`` does first.
    """
    from flexjoint_ros.tools import report

    def no_figures(history, scenario, estimates, windows, out_dir, **kwargs):
        Path(out_dir).mkdir(parents=True, exist_ok=True)
        return []

    monkeypatch.setattr(report, 'write_figures', no_figures)


def _warnings_as_a_new_interpreter() -> None:
    """Inside catch_warnings: Python's default filters, each warning printed to stderr."""
    warnings.resetwarnings()
    for category in (DeprecationWarning, PendingDeprecationWarning, ImportWarning,
                     ResourceWarning):
        warnings.simplefilter('ignore', category)

    def to_stderr(message, category, filename, lineno, file=None, line=None):
        sys.stderr.write(warnings.formatwarning(message, category, filename, lineno, line))
    warnings.showwarning = to_stderr


def interrupted_run(bag, signum, stop_at_s, timeout_s=200):
    """Start ``flexjoint run --duration 1``; send ``signum`` once sim time passes stop_at_s."""
    cmd = [sys.executable, '-m', 'flexjoint_ros.tools.cli', 'run', '--bag', str(bag),
           '--duration', '1.0', '--no-report']
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                            cwd=REPO, env=env())
    lines = []
    deadline = time.monotonic() + timeout_s
    for line in proc.stderr:          # progress: '  sim t   0.070 s  step 700 ...' every 2 s
        lines.append(line)
        match = re.match(r'\s+sim t\s+(\d+\.\d+) s', line)
        if (match and float(match.group(1)) >= stop_at_s) or time.monotonic() > deadline:
            break
    proc.send_signal(signum)
    _, rest = proc.communicate(timeout=60)
    return proc.returncode, ''.join(lines) + rest


class IdleExecutor:
    """Stands for an executor with nothing to run: what run_watch.watch spins."""

    class context:   # noqa: N801 - stands for rclpy's Context
        @staticmethod
        def ok():
            return True

    def spin_once(self, timeout_sec):
        pass


class IdleProgress:
    """Stands for the runner's progress node before any run_state."""

    state = {}

    def report(self, force=False):
        pass
