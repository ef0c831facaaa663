"""Recording a run with the real runner, for the tests that need a bag."""

import os
from pathlib import Path
import subprocess
import sys

from flexjoint_ros.ros import transport

REPO = Path(__file__).resolve().parents[1]


def env(**extra) -> dict:
    out = transport.graph_environment()
    out['PYTHONPATH'] = str(REPO) + os.pathsep + os.environ.get('PYTHONPATH', '')
    out.update(extra)
    return out


def record(bag: Path, duration_s: float, *extra, timeout_s: float = 260, check=True,
           environment: dict = None):
    """Run ``flexjoint run`` into ``bag``; return (bag, CompletedProcess)."""
    cmd = [sys.executable, '-m', 'flexjoint_ros.tools.cli', 'run', '--bag', str(bag),
           '--duration', str(duration_s), '--no-report', '--timeout', '200', *extra]
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s,
                            env=environment or env(), cwd=REPO)
    if check:
        assert result.returncode == 0, result.stderr[-4000:]
    return bag, result


_LEASES = []


def leased_domain_id() -> int:
    """
    Return a DDS domain id held by this test process until it exits (a runner lease).

    Ids computed from the pid collided with concurrent runs (another suite's runner
    or test): a recorder then heard another graph's plant.
    """
    from flexjoint_ros.tools.runner import free_domain_id
    lease = free_domain_id()
    _LEASES.append(lease)
    return lease.domain
