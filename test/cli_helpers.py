"""Running the ``flexjoint`` command in tests: one command, or a run stopped by a signal."""

import re
import subprocess
import sys
import time

from run_helpers import env, REPO


def cli(*args, timeout=180):
    return subprocess.run([sys.executable, '-m', 'flexjoint_ros.tools.cli', *map(str, args)],
                          capture_output=True, text=True, timeout=timeout, cwd=REPO,
                          env=dict(env(), MPLBACKEND='Agg'))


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
