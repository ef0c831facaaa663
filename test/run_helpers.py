"""Running the real runner into a bag, and a node process to its exit, for the tests."""

import os
from pathlib import Path
import signal
import subprocess
import sys

import pytest

from flexjoint_ros.ros import transport

REPO = Path(__file__).resolve().parents[1]


def env(**extra) -> dict:
    out = transport.graph_environment()
    out['PYTHONPATH'] = str(REPO) + os.pathsep + os.environ.get('PYTHONPATH', '')
    out.update(extra)
    return out


# The node graph in one process (``flexjoint run --single-process``): the same node
# classes, talking only through DDS topics, on one executor. For the tests of a mode, not of
# processes: a run takes about a third of the multi-process run's CPU (docs/decisions.md).
# test_graph records the paper run both ways and shows the two bags equal.
SINGLE_PROCESS = ('--single-process',)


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


def run_node(node_name: str, args: list, domain_id: int,
             timeout_s: float = 20.0) -> subprocess.CompletedProcess:
    """
    Run ``flexjoint_ros.nodes.<node_name>`` with ``args``; it must exit by itself.

    A node still running after ``timeout_s`` is killed with its process group and the
    test fails naming it.
    """
    environment = dict(os.environ, ROS_DOMAIN_ID=str(domain_id),
                       PYTHONPATH=os.pathsep.join([str(REPO)] + [
                           p for p in os.environ.get('PYTHONPATH', '').split(os.pathsep) if p]))
    proc = subprocess.Popen([sys.executable, '-m', f'flexjoint_ros.nodes.{node_name}', *args],
                            cwd=REPO, env=environment, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        stdout, stderr = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        pytest.fail(f'{node_name} {args} still running after {timeout_s} s')
    return subprocess.CompletedProcess(proc.args, proc.returncode, stdout, stderr)


_LEASES = []


def leased_domain_id() -> int:
    """
    Return a DDS domain id held by this test process until it exits (a runner lease).

    Ids computed from the pid collided with concurrent runs (another suite's runner
    or test): a recorder then heard another graph's plant.
    """
    from flexjoint_ros.tools.domains import free_domain_id
    lease = free_domain_id()
    _LEASES.append(lease)
    return lease.domain
