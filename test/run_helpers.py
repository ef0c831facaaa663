"""
Recording a run with the real runner, for the tests that need a bag.

Known issue (docs/results.md): on a heavily loaded 2-core machine a multi-process
run occasionally stalls (a node stops receiving; the plant names the silent
topic after reply_timeout_s). A run that ends that way (or whose recorder timed out draining a
topic that lost samples), and only that way, is
recorded again (at most three attempts) into a fresh directory, with a warning
in the test report:
what the tests check is the content of a completed run.
"""

import os
from pathlib import Path
import subprocess
import sys
import warnings

REPO = Path(__file__).resolve().parents[1]
# the signatures of a middleware delivery failure: a lockstep reply that never
# came, or a slow reader that lost samples (the recorder's drain timed out)
STALL = ('no reply on', 'drain timeout')
ATTEMPTS = 3


def env(**extra) -> dict:
    out = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               PYTHONPATH=str(REPO) + os.pathsep + os.environ.get('PYTHONPATH', ''))
    out.setdefault('FASTDDS_BUILTIN_TRANSPORTS', 'UDPv4')
    out.update(extra)
    return out


def record(bag: Path, duration_s: float, *extra, timeout_s: float = 260, check=True,
           environment: dict = None, attempts: int = None):
    """Run ``flexjoint run`` into ``bag``; return (bag actually written, CompletedProcess)."""
    attempts = attempts or ATTEMPTS
    for attempt in range(attempts):
        target = bag if attempt == 0 else bag.with_name(f'{bag.name}_retry{attempt}')
        cmd = [sys.executable, '-m', 'flexjoint_ros.tools.cli', 'run', '--bag', str(target),
               '--duration', str(duration_s), '--no-report', '--timeout', '200', *extra]
        result = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s,
                                env=environment or env(), cwd=REPO)
        stalled = any(sign in result.stderr for sign in STALL)
        if result.returncode == 0 or not stalled or attempt == attempts - 1:
            break
        warnings.warn(f'graph run into {target} stalled (known issue, docs/results.md); '
                      'recording it once more', stacklevel=2)
    if check:
        assert result.returncode == 0, result.stderr[-4000:]
    return target, result
